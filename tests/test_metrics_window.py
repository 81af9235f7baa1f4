"""The judged window (orbit.judge_from_h) and the absolute excess delta-v per day over the floor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks.recording_cost import COEFFICIENT_NAMES, synthetic_signals
from cosim.config import ScenarioError, load_scenario
from cosim.master.step import ModeSeries
from cosim.outputs.judging import RunContext
from cosim.outputs.metrics import (
    compute_metrics,
    format_markdown_table,
    format_table,
    metrics_from_json,
    write_metrics_json,
)

N_STEPS, STEP_S, APPROACH_S = 240, 60.0, 1800.0


def _series() -> ModeSeries:
    rng = np.random.default_rng(5)
    series = ModeSeries("adaptive")
    for k in range(N_STEPS):
        series.on_step("adaptive", synthetic_signals(rng, 0, k, plan_nodes=3, adaptive=True))
    return series


def _metrics(series: ModeSeries, judge_from_s: float | None):
    context = RunContext(APPROACH_S, COEFFICIENT_NAMES, judge_from_s=judge_from_s)
    return compute_metrics(series, context, complete=True, wall_time_s=1.0)


def test_the_judged_window_counts_from_its_hour():
    """Its figures are those of the nodes t >= judge_from (by hand from the series), apart from the approach's."""
    series = _series()
    start = 2.5 * 3600.0
    m = _metrics(series, start)
    t, err = series.column("time_s"), series.column("position_error")
    dv, lb = series.column("delta_v"), series.column("delta_v_floor")
    inside = t >= start
    i0 = int(np.argmax(inside))
    w = m.judged_window
    assert w["from_h"] == 2.5 and w["to_h"] == pytest.approx(t[-1] / 3600.0)
    assert w["mean_position_error_m"] == pytest.approx(np.mean(err[inside]), rel=1e-12)
    assert w["max_position_error_m"] == pytest.approx(np.max(err[inside]), rel=1e-12)
    assert w["delta_v_m_s"] == pytest.approx(dv[-1] - dv[i0], rel=1e-12)
    assert w["delta_v_ratio"] == pytest.approx((dv[-1] - dv[i0]) / (lb[-1] - lb[i0]), rel=1e-12)
    per_day = ((dv[-1] - dv[i0]) - (lb[-1] - lb[i0])) * 86400.0 / (t[-1] - t[i0])
    assert w["excess_delta_v_per_day_m_s"] == pytest.approx(per_day, rel=1e-12)
    assert w["mean_position_error_m"] != pytest.approx(m.mean_position_error_after_approach_m, rel=1e-3)
    # the after-approach excess per day, for every run
    j0 = int(np.argmax(t >= APPROACH_S))
    after = ((dv[-1] - dv[j0]) - (lb[-1] - lb[j0])) * 86400.0 / (t[-1] - t[j0])
    assert m.excess_delta_v_per_day_after_approach_m_s == pytest.approx(after, rel=1e-12)
    # no judged window unless asked for
    assert _metrics(series, None).judged_window == {}


def test_the_tables_show_the_judged_window_and_the_excess(tmp_path):
    series = _series()
    m = _metrics(series, 2.5 * 3600.0)
    table = format_table({"adaptive": m})
    assert "Excess delta-v per day after approach [mm/s]" in table
    row = next(line for line in table.splitlines() if line.startswith("Delta-v / floor, judged window"))
    assert "(from 2.5 h)" in row and f"{m.judged_window['delta_v_ratio']:.4f}" in row
    assert "Mean pos. error, judged window (from 2.5 h) [m]" in format_markdown_table({"adaptive": m})
    # metrics.json keeps SI (m/s per day) and comes back to the same table
    path = write_metrics_json(tmp_path / "metrics.json", {"adaptive": m})
    doc = json.loads(path.read_text())
    assert doc["adaptive"]["judged_window"]["excess_delta_v_per_day_m_s"] == pytest.approx(
        m.judged_window["excess_delta_v_per_day_m_s"]
    )
    assert format_table(metrics_from_json(doc)) == table
    # without a judged window the table has no such rows
    assert "judged window" not in format_table({"adaptive": _metrics(series, None)})


def test_an_empty_judged_window_says_so():
    """A run shorter than the window's start (--duration 2 of a 48 h scenario) reports no numbers, and why."""
    m = _metrics(_series(), 10 * 3600.0)
    assert np.isnan(m.judged_window["mean_position_error_m"])
    assert "before the judged window's start" in m.judged_window["note"]
    assert "JUDGED WINDOW (adaptive): empty: the run ended at" in format_table({"adaptive": m})


def test_a_judged_window_within_the_approach_is_refused():
    sc = load_scenario("eros-terminator")
    assert sc.orbit.judge_from_h == 24.0 and sc.scenario.duration_h == 48.0
    with pytest.raises(ScenarioError, match=r"orbit.judge_from_h: 3 h is within the approach \(orbit.approach_h = 6"):
        sc.replace({"orbit.judge_from_h": 3.0})
    with pytest.raises(ScenarioError, match=r"orbit.judge_from_h: -1.0 is below the minimum 0"):
        sc.replace({"orbit.judge_from_h": -1.0})
