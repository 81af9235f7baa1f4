"""The static report: the saved series round-trip, and each figure holds the series it should (data, not pixels)."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest

from benchmarks.recording_cost import COEFFICIENT_NAMES, THEORETICAL_COEFFICIENTS, synthetic_signals
from cosim.cli import main
from cosim.master.step import ModeSeries, RunEvent
from cosim.outputs.judging import RunContext
from cosim.outputs.metrics import ModeMetrics, compute_metrics, metrics_from_json, write_metrics_json
from cosim.outputs.report import FIGURES, REPORT_FILE, make_report, write_report
from cosim.outputs.series_io import SERIES_FILE, RunSeries, load_series, save_series
from cosim.runner import ConsoleProgress

MODES = ("adaptive", "fixed")
N_STEPS, STEP_S, APPROACH_S, BOUND = 240, 60.0, 1800.0, 2e-4
UPDATES_S = (3000.0, 9000.0)


def _series() -> dict[str, ModeSeries]:
    rng = np.random.default_rng(3)
    series = {m: ModeSeries(m) for m in MODES}
    for k in range(N_STEPS):
        for i, mode in enumerate(MODES):
            series[mode].on_step(mode, synthetic_signals(rng, i, k, plan_nodes=3, adaptive=mode == "adaptive"))
    for n, t in enumerate(UPDATES_S):
        coefficients = THEORETICAL_COEFFICIENTS * (1 + 0.01 * n)
        series["adaptive"].on_event(
            RunEvent(
                "adaptive", int(t / STEP_S), t, "model_update", f"model update #{n + 1}", coefficients=coefficients
            )
        )
    return series


def _run_series(series) -> RunSeries:
    return RunSeries.from_series(
        series,
        coefficient_names=COEFFICIENT_NAMES,
        theory=THEORETICAL_COEFFICIENTS,
        approach_s=APPROACH_S,
        max_thrust_acceleration=BOUND,
        max_error_after_approach_m=50.0,
        scenario="synthetic",
    )


def _metrics(series) -> dict[str, ModeMetrics]:
    context = RunContext(APPROACH_S, COEFFICIENT_NAMES)
    return {m: compute_metrics(s, context, complete=True, wall_time_s=1.0) for m, s in series.items()}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    series = _series()
    save_series(folder / SERIES_FILE, _run_series(series))
    write_metrics_json(folder / "metrics.json", _metrics(series), {"complete": True})
    return folder, series, write_report(folder)


def test_series_round_trip(synthetic):
    folder, series, _ = synthetic
    saved = load_series(folder / SERIES_FILE)
    assert saved.modes == MODES and saved.coefficient_names == tuple(COEFFICIENT_NAMES)
    assert saved.approach_s == APPROACH_S and saved.max_thrust_acceleration == BOUND
    np.testing.assert_array_equal(saved.theory, THEORETICAL_COEFFICIENTS)
    for mode in MODES:
        arrays = series[mode].arrays()
        for name, values in arrays.items():
            np.testing.assert_array_equal(saved.signals[mode][name], values, err_msg=f"{mode} {name}")
    candidate = saved.signals["adaptive"]["candidate_coefficients"]
    np.testing.assert_array_equal(candidate, [r.candidate_coefficients for r in series["adaptive"].records])
    assert np.isnan(saved.signals["fixed"]["candidate_coefficients"]).all()
    np.testing.assert_array_equal(saved.update_times_s["adaptive"], UPDATES_S)
    assert saved.update_times_s["fixed"].size == 0 and saved.update_coefficients["fixed"].shape == (0, 5)
    assert [e["kind"] for e in saved.events["adaptive"]] == ["model_update", "model_update"]


def test_series_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no saved series"):
        load_series(tmp_path / SERIES_FILE)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a series file"):
        load_series(tmp_path / "other.npz")


def test_every_figure_and_the_page_exist(synthetic):
    folder, _, report = synthetic
    assert set(report.figures) == set(FIGURES)
    for figure in report.figures.values():
        assert figure.path == folder / f"{figure.name}.png"
        assert figure.path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (folder / REPORT_FILE).read_text()
    for name in FIGURES:
        assert f"({name}.png)" in page
    assert "| Mean pos. error after approach [m] |" in page
    assert page.index("after approach") < page.index("| Delta-v [m/s] |")  # the after-approach rows lead
    assert "t = 0.83 h" in page and "t = 2.50 h" in page  # the model updates, listed


def test_tracking_holds_the_error_and_the_rtn_after_the_approach(synthetic):
    _, series, report = synthetic
    lines = report.figures["tracking"].lines
    for mode in MODES:
        a = series[mode].arrays()
        x, y = lines[f"error/{mode}"]
        np.testing.assert_allclose(x, a["time_s"] / 3600.0)
        np.testing.assert_allclose(y, np.maximum(a["position_error_m"], 1e-3))
        after = a["time_s"] >= APPROACH_S
        for k, component in enumerate(("radial", "along-track", "normal")):
            x, y = lines[f"rtn_{mode}/{component}"]
            np.testing.assert_allclose(x, a["time_s"][after] / 3600.0)
            np.testing.assert_array_equal(y, a["position_error_rtn"][after, k])
    np.testing.assert_allclose(report.figures["tracking"].markers["adaptive"], np.array(UPDATES_S) / 3600.0)
    assert report.figures["tracking"].markers["fixed"].size == 0


def test_cost_holds_the_excess_the_ratio_and_the_thrust_with_its_bound(synthetic):
    _, series, report = synthetic
    lines = report.figures["cost"].lines
    for mode in MODES:
        a = series[mode].arrays()
        _, excess = lines[f"excess/{mode}"]
        np.testing.assert_allclose(excess, a["delta_v"] - a["delta_v_lower_bound"])
        _, ratio = lines[f"ratio/{mode} whole run"]
        after = a["time_s"] >= APPROACH_S
        np.testing.assert_allclose(ratio, a["delta_v"][after] / a["delta_v_lower_bound"][after])
        _, since = lines[f"ratio/{mode} after the approach"]
        np.testing.assert_allclose(since[-1], _metrics(series)[mode].delta_v_ratio_after_approach)
        # thrust as acceleration in um/s^2 (the axis' unit), the bound written as a number in the title
        for k, component in enumerate(("radial", "along-track", "normal")):
            np.testing.assert_allclose(lines[f"thrust_{mode}/{component}"][1], a["thrust_rtn"][:, k] * 1e6)
        np.testing.assert_array_equal(lines[f"thrust_{mode}/bound"][1], [BOUND * 1e6, BOUND * 1e6])
        assert any(t.startswith(f"{mode}: thrust acceleration") and f"<= {BOUND * 1e6:.0f} µm/s²" in t
                   for t in report.figures["cost"].titles)  # fmt: skip


def test_learning_holds_the_coefficients_the_theory_and_the_gap(synthetic):
    _, series, report = synthetic
    lines = report.figures["learning"].lines
    a = series["adaptive"].arrays()
    figure = report.figures["learning"]
    assert figure.panels, "no term panel"
    for name in COEFFICIENT_NAMES:  # a panel, or a reason for none
        assert (name in figure.panels) != (name in figure.omitted), name
    for name in figure.panels:
        j = COEFFICIENT_NAMES.index(name)
        for mode in MODES:
            np.testing.assert_array_equal(
                lines[f"{name}/deployed {mode}"][1], series[mode].arrays()["coefficients"][:, j]
            )
        candidate = np.array([r.candidate_coefficients[j] for r in series["adaptive"].records])
        np.testing.assert_array_equal(lines[f"{name}/estimate adaptive"][1], candidate[np.isfinite(candidate)])
        assert f"{name}/estimate fixed" not in lines  # the fixed mode has no candidate
    for key, values in (("gap adaptive", a["prediction_gap"]), ("threshold adaptive", a["prediction_gap_threshold"])):
        drawn = np.isfinite(values) & (values > 0)  # a log axis: the positive values
        np.testing.assert_array_equal(lines[f"gap/{key}"][1], values[drawn])
    assert "gap/gap fixed" not in lines
    np.testing.assert_allclose(report.figures["learning"].markers["adaptive"], np.array(UPDATES_S) / 3600.0)


def test_figures_drawn_in_processes_hold_the_same_data(synthetic, tmp_path):
    folder, _, report = synthetic
    again = make_report(load_series(folder / SERIES_FILE), None, tmp_path, processes=2)
    for name in FIGURES:
        assert again.figures[name].path.is_file()
        assert again.figures[name].lines.keys() == report.figures[name].lines.keys()
        for key, (_, y) in report.figures[name].lines.items():
            np.testing.assert_array_equal(again.figures[name].lines[key][1], y, err_msg=key)
    assert "| Metric |" not in (tmp_path / REPORT_FILE).read_text()  # no metrics given: no table


def test_report_command_regenerates_from_the_folder_alone(synthetic, tmp_path, capsys):
    folder, _, _ = synthetic
    out = tmp_path / "again"
    assert main(["report", str(folder), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in FIGURES:
        assert (out / f"{name}.png").is_file() and str(out / f"{name}.png") in printed
    assert (out / REPORT_FILE).read_text() == (folder / REPORT_FILE).read_text()
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no run folder" in capsys.readouterr().err


def test_metrics_json_reads_back(synthetic):
    folder, series, _ = synthetic
    back = metrics_from_json(json.loads((folder / "metrics.json").read_text()))
    assert back["adaptive"].mean_position_error_after_approach_m == pytest.approx(
        _metrics(series)["adaptive"].mean_position_error_after_approach_m
    )
    assert np.isnan(back["fixed"].nmpc_time_p99_ms) or back["fixed"].nmpc_time_p99_ms > 0


def test_console_prints_each_model_update_with_time_and_coefficients():
    stream = io.StringIO()
    progress = ConsoleProgress(True, None, N_STEPS, COEFFICIENT_NAMES)
    with redirect_stderr(stream):
        for event in _series()["adaptive"].events:
            progress.on_event(event)
        progress.on_event(RunEvent("fixed", 3, 180.0, "nmpc_fallback", "fallback"))
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2
    assert "adaptive model update #1 at t =   0.83 h: gravity = " in lines[0]
    assert "model update #2 at t =   2.50 h" in lines[1] and "drag = " in lines[1]


def test_progress_lines_have_an_eta():
    stream = io.StringIO()
    progress = ConsoleProgress(True, None, N_STEPS, COEFFICIENT_NAMES)
    with redirect_stderr(stream):
        for record in _series()["fixed"].records[: N_STEPS // 2 + 1]:
            progress.on_step("fixed", record)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11 and all("ETA" in line for line in lines)


def test_a_real_run_writes_its_report(tmp_path, truth_fmu3):
    short = Path(__file__).parent / "data" / "short-250km.toml"
    stream = io.StringIO()
    import cosim

    with redirect_stderr(stream):
        result = cosim.run(short, mode="fixed", plant=truth_fmu3, duration_h=0.6, out_dir=tmp_path, record=False)
    folder = result.metrics_path.parent
    assert result.report_path == folder / REPORT_FILE
    for name in (SERIES_FILE, REPORT_FILE, *(f"{n}.png" for n in FIGURES)):
        assert (folder / name).is_file(), name
    saved = load_series(folder / SERIES_FILE)
    np.testing.assert_array_equal(
        saved.signals["fixed"]["position_error_m"], result.series["fixed"].column("position_error")
    )
    console = stream.getvalue()
    assert "commissioning  20.0 %" in console and "ETA" in console
    assert "report: 3 figures" in console


def test_events_command_prints_the_runs_events_as_a_table(synthetic, capsys):
    folder, _, _ = synthetic
    assert main(["events", str(folder), "--key"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["t", "[h]", "mode", "level", "kind", "message"]
    updates = [line for line in out if "model_update" in line]
    assert [line.split()[0] for line in updates] == ["0.83", "2.50"] and all("adaptive" in u for u in updates)
    assert out[-1] == "2 events (key events only)"
    assert main(["events", str(folder), "--mode", "cruise"]) == 2
    assert "--mode cruise: the run has the modes adaptive, fixed" in capsys.readouterr().err
