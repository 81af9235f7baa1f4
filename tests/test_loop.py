"""The closed loop end to end, on a short version of the thesis scenario."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import zipfile
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

import cosim
import cosim.master.assembly
from cosim.config import load_scenario
from cosim.runner import ProgressInfo
from cosim.world.plant import FmuInterfaceError

SHORT = Path(__file__).parent / "data" / "short-250km.toml"


@pytest.fixture(scope="module")
def both(tmp_path_factory, truth_fmu3):
    out = tmp_path_factory.mktemp("both")
    console = io.StringIO()
    with redirect_stderr(console):  # the progress display prints to stderr; keep it for the console test
        result = cosim.run(SHORT, mode="both", plant=truth_fmu3, out_dir=out, progress=True)
    result.console = console.getvalue()
    return result


def test_console_prints_a_line_for_each_model_update(both):
    from cosim.outputs.report import format_coefficients

    names = cosim.master.assembly.Mission.assemble(both.scenario, Path("unused.fmu")).library.coefficient_names
    lines = [line for line in both.console.splitlines() if "model update #" in line]
    updates = both.series["adaptive"].model_updates
    assert len(updates) >= 1 and len(lines) == len(updates)
    for n, ((t, coefficients), line) in enumerate(zip(updates, lines, strict=True), start=1):
        assert f"adaptive model update #{n} at t = {t / 3600:6.2f} h: " in line
        assert line.endswith(format_coefficients(names, coefficients))
    assert "commissioning  20.0 %" in both.console and "ETA" in both.console


def _scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    steps: list[int] = []
    values: list[float] = []
    stream = RrdReader(path).stream().filter(content=entity, is_static=False, components="Scalars:scalars")
    for chunk in stream.to_chunks():
        batch = chunk.to_record_batch()
        steps.extend(batch.column("step").to_pylist())
        values.extend(np.concatenate([np.atleast_1d(v) for v in batch.column("Scalars:scalars").to_pylist()]))
    order = np.argsort(steps)
    return np.asarray(steps)[order], np.array(values, dtype=np.float64)[order]


def test_both_modes_run_and_hold_station(both):
    sc = load_scenario(SHORT)
    n_steps = int(sc.scenario.duration_h * 3600 / sc.control.interval_s)
    assert both.complete
    assert set(both.metrics) == {"adaptive", "fixed"}
    for mode, m in both.metrics.items():
        a = both.series[mode].arrays()
        assert a["time_s"].shape == (n_steps + 1,)
        # Thrust never exceeds the bound (norm bound, 20 mN on 100 kg).
        assert np.max(np.linalg.norm(a["thrust_rtn"], axis=1)) <= sc.max_thrust_acceleration * (1 + 1e-6)
        # The 60 m along-track offset is removed within the half-hour approach and stays below 20 m.
        assert m.max_position_error_after_approach_m < 20.0, mode
        # Delta-v cannot be far below the drag it must cancel (the plant's own lower bound) ...
        assert m.delta_v_m_s > 0.8 * m.delta_v_lower_bound_m_s
        assert m.nmpc_failures == 0
        assert m.rms_navigation_position_error_m < 2.0  # sigma_r = 1 m fixes, filtered
    # The same commissioning model starts both modes.
    assert both.metrics["adaptive"].dataset_size_samples == 3000


def test_adaptive_mode_learns_the_drag_and_tracks_better(both):
    adaptive, fixed = both.metrics["adaptive"], both.metrics["fixed"]
    assert fixed.accepted_model_updates == 0
    assert adaptive.accepted_model_updates >= 1
    # The deployed model gained a drag term of the right sign and size: the theory at 250 km is
    # -0.5 rho (Cd A/m) DU = -5.09e-6 (canonical); the orbit-mean projection differs by a few per cent.
    drag = adaptive.final_coefficients["drag"]
    assert -7e-6 < drag < -3.5e-6
    # Feedforward of the learned drag beats feedback on the unmodelled drag.
    assert adaptive.mean_position_error_after_approach_m < 0.8 * fixed.mean_position_error_after_approach_m


def test_headline_compares_the_modes_after_the_approach(both):
    headline = both.headline()
    adaptive, fixed = both.metrics["adaptive"], both.metrics["fixed"]
    arrivals = f"{adaptive.arrival_h:.2f} vs {fixed.arrival_h:.2f} h"
    assert headline.startswith(f"adaptive vs fixed after the arrival at {arrivals}: mean error ")
    assert (
        f"{adaptive.mean_position_error_after_approach_m:.2f} vs {fixed.mean_position_error_after_approach_m:.2f} m"
        in headline
    )
    assert "Table 1" not in headline  # only the commissioning scenario shows the selection


def test_commissioning_headline_shows_table_1_against_table_2(both):
    # The selection is the headline of the commissioning scenario, told by its name.
    named = both.scenario.replace({"scenario.name": "commissioning-900km"})
    text = dataclasses.replace(both, scenario=named).headline()
    assert "Table 1, full library (gravity+j2+drag+j3+dummy)" in text
    selected = both.commissioning.selection.selected
    assert f"Table 2, selected ({'+'.join(selected.terms)})" in text
    assert f"cond {selected.condition_number:9.3g}" in text


def test_the_run_folder_holds_the_report_and_the_series(both):
    from cosim.outputs.report import FIGURES
    from cosim.outputs.series_io import load_series

    folder = both.metrics_path.parent
    assert both.report_path == folder / "report.md"
    assert all((folder / f"{name}.png").is_file() for name in FIGURES)
    saved = load_series(folder / "series.npz")
    for mode in ("adaptive", "fixed"):
        np.testing.assert_array_equal(
            saved.signals[mode]["position_error_m"], both.series[mode].column("position_error")
        )
    np.testing.assert_array_equal(
        saved.update_times_s["adaptive"], [t for t, _ in both.series["adaptive"].model_updates]
    )


def test_metrics_json_has_one_object_per_mode_in_si_units(both):
    doc = json.loads(both.metrics_path.read_text())
    assert {"adaptive", "fixed", "run"} <= set(doc)
    for mode in ("adaptive", "fixed"):
        for key in (
            "delta_v_m_s",
            "mean_position_error_after_approach_m",
            "max_position_error_m",
            "nmpc_time_median_ms",
            "wall_time_s",
            "accepted_model_updates",
        ):
            assert key in doc[mode]
        assert doc[mode]["complete"] is True
        assert doc[mode]["delta_v_m_s"] == pytest.approx(both.metrics[mode].delta_v_m_s)


def test_recording_has_one_row_per_step_for_both_modes(both):
    n = len(both.series["adaptive"].time_s)
    for mode in ("adaptive", "fixed"):
        steps, values = _scalars(both.recording_path, f"/metrics/position_error/norm/{mode}")
        assert steps.tolist() == list(range(n))
        np.testing.assert_allclose(values, both.series[mode].arrays()["position_error_m"], rtol=1e-12)
        steps, _dv = _scalars(both.recording_path, f"/control/delta_v/actual/{mode}")
        assert len(steps) == n
    entities = {c.entity_path for c in RrdReader(both.recording_path).stream().to_chunks()}
    for expected in (
        "/world/earth",
        "/world/adaptive/truth",
        "/world/fixed/plan",
        "/nmpc/solve_time/adaptive",
        "/model/coefficients/drag/deployed/adaptive",
        "/model/covariance_trace/adaptive",
        "/events/adaptive",
        "/scenario",
    ):
        assert expected in entities


@pytest.mark.slow
def test_render_of_the_run_is_not_blank(both, tmp_path):
    pytest.importorskip("PIL")
    from PIL import Image

    from cosim.outputs.render import GraphicsUnavailableError, render_recording

    try:
        png = render_recording(both.recording_path, tmp_path / "run.png")
    except GraphicsUnavailableError as exc:
        if __import__("os").environ.get("ORBIT_COSIM_REQUIRE_VIEWER") == "1":
            raise
        pytest.skip(f"no Vulkan renderer: {exc}")
    image = np.asarray(Image.open(png).convert("RGB"), dtype=float)
    assert image.shape[0] > 100 and image.shape[1] > 100
    assert image.std() > 10.0
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50


def test_fmi2_plant_gives_the_fmi3_trajectory(tmp_path, truth_fmu2, truth_fmu3):
    runs = {}
    for version, path in (("fmi3", truth_fmu3), ("fmi2", truth_fmu2)):
        runs[version] = cosim.run(
            SHORT, mode="fixed", plant=path, duration_h=0.5, out_dir=tmp_path / version, progress=False, record=False
        )
    r3 = runs["fmi3"].series["fixed"].arrays()["r_true"]
    r2 = runs["fmi2"].series["fixed"].arrays()["r_true"]
    assert r3.shape == r2.shape
    assert np.max(np.abs(r3 - r2)) < 1e-6  # metres: the same C core behind both interfaces


def _incomplete_fmu(source: Path, target: Path, drop: str) -> Path:
    """A copy of the FMI 3.0 truth FMU whose modelDescription.xml lacks the output ``drop``.

    The variable and its ModelStructure entry are removed together, as in an FMU that never had it.
    """
    import re

    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                pattern = rf'<Float64 name="{drop}"[^>]*?valueReference="(\d+)"[^>]*?(/>|>.*?</Float64>)'
                match = re.search(pattern, text, flags=re.S)
                assert match, f"could not find {drop} in the model description"
                text = text.replace(match.group(0), "")
                text = re.sub(rf'<(Output|InitialUnknown)[^>]*valueReference="{match.group(1)}"[^>]*/>', "", text)
                data = text.encode()
            zout.writestr(item, data)
    return target


def test_incomplete_fmu_is_refused_before_the_run(tmp_path, truth_fmu3):
    bad = _incomplete_fmu(truth_fmu3, tmp_path / "incomplete.fmu", "a_drag")
    with pytest.raises(FmuInterfaceError, match="a_drag"):
        cosim.run(SHORT, mode="fixed", plant=bad, out_dir=tmp_path / "out", progress=False)
    assert not list((tmp_path / "out").rglob("*.rrd"))


def test_interrupted_run_leaves_a_readable_recording(tmp_path, truth_fmu3):
    def stop_at_step_25(info: ProgressInfo) -> None:
        if info.mode == "adaptive" and info.step == 25:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        cosim.run(SHORT, mode="both", plant=truth_fmu3, out_dir=tmp_path, progress=False, callback=stop_at_step_25)
    notes = " ".join(getattr(info.value, "__notes__", []))
    assert "partial metrics" in notes
    run_dir = next(tmp_path.iterdir())
    doc = json.loads((run_dir / "metrics.json").read_text())
    assert doc["run"]["complete"] is False
    # The modes fly side by side, so the fixed mode may have flown some steps too: every mode that did is
    # marked incomplete, and what it flew is in the recording, in order, with nothing after the stop.
    assert doc["adaptive"]["complete"] is False
    steps, _ = _scalars(run_dir / "recording.rrd", "/metrics/position_error/norm/adaptive")
    assert steps.tolist() == list(range(26))
    assert math.isfinite(doc["adaptive"]["delta_v_m_s"])
    if "fixed" in doc:
        assert doc["fixed"]["complete"] is False
        steps, _ = _scalars(run_dir / "recording.rrd", "/metrics/position_error/norm/fixed")
        assert steps.tolist() == list(range(len(steps)))
        assert doc["fixed"]["simulated_time_h"] == pytest.approx((len(steps) - 1) * 60.0 / 3600.0)


def test_modes_in_parallel_processes_give_the_sequential_run(tmp_path, truth_fmu3):
    """The same run flown with the modes in forked processes and one after the other, record for record."""
    runs = {
        flag: cosim.run(
            SHORT,
            mode="both",
            plant=truth_fmu3,
            duration_h=1.0,
            out_dir=tmp_path / str(flag),
            progress=False,
            record=False,
            parallel=flag,
        )
        for flag in (True, False)
    }
    for mode in ("adaptive", "fixed"):
        parallel, sequential = (runs[flag].series[mode].arrays() for flag in (True, False))
        for name in ("r_true", "r_estimate", "thrust_rtn", "delta_v", "coefficients"):
            np.testing.assert_array_equal(parallel[name], sequential[name], err_msg=f"{mode} {name}")
        assert runs[True].metrics[mode].accepted_model_updates == runs[False].metrics[mode].accepted_model_updates


def test_reference_gravity_lets_the_filter_fly_the_full_field(tmp_path, truth_fmu3):
    # A polar orbit in the degree-8 field with Sun and Moon: the filter's two-body + J2 model misses up to
    # 1e-4 m/s^2. Absorbed by the empirical accelerations (sigma 1e-4 m/s^2, 300 s) it leaves ~4 mm/s of
    # velocity error; fed to the filter from the natural reference, only the drag is left to absorb
    # (sigma 1e-5 m/s^2, 2700 s).
    base = load_scenario(SHORT).replace(
        {
            "plant.gravity_degree": 8,
            "plant.gravity_order": 8,
            "plant.enable_third_body": True,
            "orbit.inclination_deg": 96.6,
        }
    )
    velocity_error = {}
    for name, nav in (
        (
            "absorbed",
            {
                "navigation.known_field_degree": 2,
                "navigation.known_field_order": 0,
                "navigation.unmodelled_acceleration_sigma_m_s2": 1e-4,
                "navigation.unmodelled_correlation_time_s": 300.0,
            },
        ),
        (
            "fed",
            {"navigation.unmodelled_acceleration_sigma_m_s2": 1e-5, "navigation.unmodelled_correlation_time_s": 2700.0},
        ),
    ):
        result = cosim.run(
            base.replace({**nav, "scenario.name": name}),
            mode="fixed",
            plant=truth_fmu3,
            duration_h=1.5,
            out_dir=tmp_path,
            progress=False,
            record=False,
        )
        a = result.series["fixed"].arrays()
        dv = (a["v_true"] - a["v_estimate"])[30:]  # after the first half hour
        velocity_error[name] = float(np.sqrt(np.mean(np.sum(dv**2, axis=1))))
    print({k: f"{1e3 * v:.2f} mm/s" for k, v in velocity_error.items()})
    assert velocity_error["fed"] < 0.5 * velocity_error["absorbed"]
    assert velocity_error["fed"] < 3e-3


@pytest.mark.slow
def test_circular_reference_is_held_in_a_point_mass_field(tmp_path, truth_fmu3):
    # The Keplerian circle is a natural orbit only of a point-mass field (against J2 it would need 70 times
    # the thrust bound, which the scenario check refuses). There it is the same orbit as the natural
    # reference, so the circular path (absolute prediction, all terms judged) must hold it as well as the
    # natural one (differential prediction, drag judged).
    point_mass = load_scenario(SHORT).replace(
        {
            "plant.gravity_degree": 0,
            "plant.gravity_order": 0,
            "commissioning.gravity_degree": 0,
            "commissioning.gravity_order": 0,
        }
    )
    metrics = {}
    for kind in ("natural", "circular"):
        result = cosim.run(
            point_mass.replace({"reference.kind": kind}),
            mode="adaptive",
            plant=truth_fmu3,
            out_dir=tmp_path / kind,
            progress=False,
            record=False,
        )
        metrics[kind] = result.metrics["adaptive"]
    natural, circular = metrics["natural"], metrics["circular"]
    print(
        f"natural {natural.mean_position_error_after_approach_m:.2f} m, {natural.delta_v_ratio:.3f}; "
        f"circular {circular.mean_position_error_after_approach_m:.2f} m, {circular.delta_v_ratio:.3f}"
    )
    assert circular.nmpc_failures == 0
    assert circular.mean_position_error_after_approach_m < 1.5 * natural.mean_position_error_after_approach_m + 0.5
    assert circular.delta_v_ratio < natural.delta_v_ratio + 0.05


def test_metrics_say_what_was_learned_and_what_was_given(both):
    """Each deployed coefficient is held against the truth's own acceleration along the flown trajectory,
    and flagged as given when the navigation prior contains it (two-body + J2 and the reference's field)."""
    doc = json.loads(both.metrics_path.read_text())
    for mode in ("adaptive", "fixed"):
        terms = doc[mode]["identification"]["terms"]
        assert terms["gravity"]["learned_from_data"] is False
        assert terms["gravity"]["theory"] == pytest.approx(-1.0)
    drag = doc["adaptive"]["identification"]["terms"]["drag"]
    assert drag["learned_from_data"] is True
    # The truth's drag comes from the same exponential density as the theory, so its projection lies within
    # a per cent of it; the deployed value is measured against that projection (the DMC's bias shows here).
    assert drag["truth_projection"] == pytest.approx(drag["theory"], rel=0.01)
    assert drag["identified"] == pytest.approx(drag["truth_projection"], rel=0.15)
    assert "drag" not in doc["fixed"]["identification"]["terms"]  # the commissioning model has no drag term
    # the adaptive mode learns from the fixes and says so; the fixed mode's gravity is the prior's
    assert drag["source"] == "learned from the fixes"
    assert "learned from the fixes" in both.table() and "given by the navigation prior" in both.table()
