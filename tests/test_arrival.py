"""The planned arrival, the verdict's three states, feasibility before flight and the delta-v lower bound.

Issue 26: station is judged from the guidance's actual arrival (``orbit.approach_h = "auto"``), a run that ends
before it is not judged (exit 0), a run that no controller within the thrust bound can fly is refused before
flight (exit 2, nothing in --out), and the reported delta-v lower bound is one that no run undercuts (every run
of the test suite is checked by tests/conftest.py; here its maths on known motions).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.master.bound import energy_bound, impulsive_minimum, window_bounds
from cosim.outputs.judging import verdict

SHORT = Path(__file__).parent / "data" / "short-250km.toml"
N = 1.1684e-3  # the mean motion at 250 km [rad/s]
MU = 3.986004418e14


# --- the bound's maths -------------------------------------------------------------------------------
def _two_body(x0: np.ndarray, thrust, drag: float, step: float, count: int):
    """RK4 of two-body motion with a thrust law u(x) and a drag -drag * v/|v| [m/s^2]; the velocities, the
    natural forces' work W (trapezoidal at the step) and the flown delta-v at every step."""

    def natural(x):
        r, v = x[:3], x[3:]
        return -MU * r / np.linalg.norm(r) ** 3 - drag * v / np.linalg.norm(v)

    x, vs, work, dv = x0.copy(), [x0[3:].copy()], [0.0], [0.0]
    for _ in range(count):
        u = thrust(x)  # held over the step, as the loop holds the NMPC's

        def rate(x, u=u):
            return np.concatenate([x[3:], natural(x) + u])

        p0 = float(x[3:] @ natural(x))
        k1 = rate(x)
        k2 = rate(x + 0.5 * step * k1)
        k3 = rate(x + 0.5 * step * k2)
        k4 = rate(x + step * k3)
        x = x + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        vs.append(x[3:].copy())
        work.append(work[-1] + 0.5 * step * (p0 + float(x[3:] @ natural(x))))
        dv.append(dv[-1] + float(np.linalg.norm(u)) * step)
    return np.array(vs), np.array(work), np.array(dv)


def _circular(radius: float) -> np.ndarray:
    return np.array([radius, 0.0, 0.0, 0.0, math.sqrt(MU / radius), 0.0])


def test_cancelling_drag_costs_the_bound_and_braking_costs_more():
    """Thrust that cancels the drag puts back what the drag takes: delta-v equals the bound (to the quadrature);
    thrust that also brakes and re-accelerates spends more than the bound, which stays below it."""
    x0, drag = _circular(6.628e6), 4.2e-5

    def cancel(x):
        return drag * x[3:] / np.linalg.norm(x[3:])

    v, work, dv = _two_body(x0, cancel, drag, 10.0, 540)
    bound = window_bounds(v, work, 0)
    # (the thrust is held over each 10 s step while the velocity turns by n h = 0.0116 rad: cos of half of it
    # is 1 - 1.7e-5 of the fuel that does no work)
    assert bound[-1] == pytest.approx(dv[-1], rel=5e-5)
    assert np.all(bound[1:] <= dv[1:] * (1 + 1e-9))

    def wasteful(x):  # twice the drag for a quarter of the time, then none: the same net, more fuel
        return cancel(x) * (1.0 + np.sign(math.sin(math.atan2(x[1], x[0]) * 8.0)))

    v, work, dv = _two_body(x0, wasteful, drag, 10.0, 540)
    bound = window_bounds(v, work, 0)
    assert np.all(bound[1:] <= dv[1:] + 1e-9) and bound[-1] < dv[-1]


def test_drag_doing_the_work_lowers_the_bound_below_the_drag_impulse():
    """A spacecraft that coasts (no thrust) while the drag lowers it: delta-v zero and the bound zero, though
    the drag impulse is not: the old 'lower bound' int |a_drag| dt was no bound here."""
    x0, drag = _circular(6.628e6), 4.2e-5
    v, work, dv = _two_body(x0, lambda x: np.zeros(3), drag, 10.0, 360)
    bound = window_bounds(v, work, 0)
    assert dv[-1] == 0.0 and bound[-1] < 1e-6 < drag * 3600.0


def test_energy_bound_of_a_window_and_a_resting_spacecraft():
    assert energy_bound(0.0, 10.0, 2.0, 4.0) == pytest.approx(2.0, rel=1e-5)
    assert energy_bound(0.0, 10.0, 2.0, 0.0) == 0.0
    assert np.isnan(window_bounds(np.zeros((3, 3)), np.zeros(3), 1)[0])


@pytest.mark.parametrize(
    ("dr", "dv", "expected_bound", "expected_sum"),
    [
        ([1000.0, 0.0, 0.0], [0.0, 0.0, 0.0], 2 * N * 1000.0, 2 * N * 1000.0),  # radial: x_c = 4x
        ([0.0, -2000.0, 0.0], [0.0, 0.0, 0.0], 0.0, 0.0),  # a phasing is free
        ([0.0, 0.0, 2000.0], [0.0, 0.0, 0.0], N * 2000.0, N * 2000.0),  # a plane change
        ([1000.0, 0.0, 1000.0], [0.0, 0.0, 0.0], math.hypot(2 * N * 1000.0, N * 1000.0), 3 * N * 1000.0),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.5], 0.5, 0.5),
    ],
)
def test_impulsive_minimum_in_hills_frame(dr, dv, expected_bound, expected_sum):
    bound, total = impulsive_minimum(np.array(dr), np.array(dv), N)
    assert bound == pytest.approx(expected_bound, abs=1e-12)
    assert total == pytest.approx(expected_sum, abs=1e-12)


# --- the planned arrival -------------------------------------------------------------------------------
def test_the_arrival_is_the_earliest_within_the_fuel_tolerance():
    """A 2 km phasing is nearly free at any duration above its minimum: the arrival comes hours before the
    budget's end, within 2 % of the budget's fuel optimum, and one planning step earlier is not within it."""
    from dataclasses import replace

    from controllers.guidance.transfer import TransferConfig, plan_arrival, plan_transfer

    d = np.array([0.0, -4.2e-5, 0.0])
    config = TransferConfig(duration_s=8 * 3600.0, thrust_fraction=0.9)
    s0 = np.array([0.0, -2000.0, 0.0, 0.0, 0.0, 0.0])
    plan, messages = plan_arrival(0.0, s0, N, 2e-4, d, config, None, 0.02)
    assert plan is not None and not plan.stretched and any(m.startswith("arrival chosen") for m in messages)
    m = len(plan.thrust)
    assert plan.duration_s < 4 * 3600.0
    hold = float(np.linalg.norm(d)) * config.plan_step_s
    # The transfers of exactly 96 steps (the budget) and of m - 1 steps (never stretched: None if infeasible).
    budget, _ = plan_transfer(0.0, s0, N, 2e-4, d, replace(config, max_duration_factor=1.0))
    assert budget is not None and len(budget.thrust) == 96
    optimum = budget.delta_v
    assert plan.delta_v + hold * (96 - m) <= 1.02 * optimum + 1e-9
    shorter = replace(config, duration_s=(m - 1) * config.plan_step_s, max_duration_factor=1.0)
    earlier, _ = plan_transfer(0.0, s0, N, 2e-4, d, shorter)
    assert earlier is None or len(earlier.thrust) == m - 1
    assert earlier is None or earlier.delta_v + hold * (96 - m + 1) > 1.02 * optimum
    assert np.allclose(plan.states[-1], 0.0, atol=1e-3 * 2000.0)


# --- the verdict's three states ------------------------------------------------------------------------
def test_verdict_kept_lost_and_not_judged():
    assert verdict(True, 3.0, 10, 50.0, 3600.0)[0] is True
    kept, why = verdict(True, 80.0, 10, 50.0, 3600.0)
    assert kept is False and "80 m" in why
    kept, why = verdict(True, math.nan, 0, 50.0, math.nan, None, 7200.0)
    assert kept is None and why.startswith("not judged: the run ended before arrival") and "2.00 h" in why
    kept, why = verdict(True, 1.0, 10, 50.0, 9000.0, 7200.0)
    assert kept is False and "after the deadline orbit.approach_h = 2 h" in why
    kept, why = verdict(True, math.nan, 0, 50.0, math.nan, 7200.0, 9000.0)
    assert kept is False and "plans to arrive at 2.50 h, after the deadline" in why
    assert verdict(False, 1.0, 10, 50.0, 0.0)[0] is False


def test_a_run_that_ends_before_arrival_is_not_judged_and_exits_0(tmp_path, truth_fmu3, capsys):
    """Issue 26: `orbit-cosim run --duration 1` exited 3 ("STATION LOST ... the run ended before the approach
    did"); it is not judged now. Here the short scenario from 2 km behind, "auto", for 0.5 h."""
    import json

    args = ["run", str(SHORT), "--mode", "fixed", "--duration", "0.5", "--plant", str(truth_fmu3), "--quiet"]
    args += ["--set", "orbit.approach_h=auto", "--set", "orbit.initial_offset_rtn_m=[0, -2000, 0]"]
    assert main([*args, "--no-report", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "not judged: the run ended before arrival" in out and "STATION LOST" not in out
    (folder,) = tmp_path.iterdir()
    doc = json.loads((folder / "metrics.json").read_text())
    assert doc["fixed"]["station_kept"] is None
    assert doc["fixed"]["station_kept_reason"].startswith("not judged: the run ended before arrival")


def test_station_is_judged_from_the_actual_arrival(tmp_path, truth_fmu3):
    """ "auto" from 60 m behind: the guidance arrives within minutes, says so, and the metrics count from there."""
    import cosim

    result = cosim.run(
        SHORT,
        mode="fixed",
        plant=truth_fmu3,
        duration_h=1.5,
        overrides={"orbit.approach_h": "auto", "guidance.max_approach_h": 1.0},
        out_dir=tmp_path,
        progress=False,
        record=False,
        report=False,
        parallel=False,
    )
    m, series = result.metrics["fixed"], result.series["fixed"]
    (first, *_) = series.arrivals
    assert m.arrival_h == pytest.approx(first["arrival_s"] / 3600.0) and m.arrival_h < 1.0
    # the planned arrival is that of the last plan made before it (the first, or its refinement)
    planned = [p for p in series.transfers if p["t0_s"] < first["arrival_s"]][-1]["t_end_s"]
    assert m.planned_arrival_h == pytest.approx(planned / 3600.0) == pytest.approx(m.arrival_h)
    after = series.time_s >= first["arrival_s"]
    assert m.mean_position_error_after_approach_m == pytest.approx(np.mean(series.column("position_error")[after]))
    assert m.station_kept is True and m.delta_v_bound_margin_m_s >= 0.0
    assert m.delta_v_lower_bound_m_s <= m.delta_v_m_s


def test_a_density_step_does_not_take_the_bound_below_the_flown_delta_v(tmp_path, truth_fmu3):
    """A space-weather scale from t = 0 (the dispersions campaign's drag scale): the plant's outputs at a step's
    start were made with the old density, so the trapezoids of W and of the floor must start from the new one.
    They started from the old, and 83 of 100 dispersions runs went under their bound, by up to 1.2e-4 m/s at
    x1.58 (half a 10 s substep of the change in drag power). The margin is now the quadrature's, far below."""
    import cosim

    for scale in (1.6, 0.6):
        result = cosim.run(
            SHORT,
            mode="fixed",
            plant=truth_fmu3,
            duration_h=0.5,
            overrides={"space_weather": [{"start_h": 0.0, "end_h": 0.25, "density_scale": scale}]},
            progress=False,
            record=False,
            report=False,
            parallel=False,
            out_dir=tmp_path,
        )
        m = result.metrics["fixed"]
        # the step at 0.25 h back to 1 is a second density change, inside the run
        assert m.delta_v_bound_margin_m_s >= -1e-6, (scale, m.delta_v_bound_margin_m_s)


# --- feasibility before flight -------------------------------------------------------------------------
def test_an_infeasible_run_is_refused_before_flight_and_leaves_nothing(tmp_path, truth_fmu3, capsys):
    """3 mN on 100 kg cannot cancel the 4.2 mN drag at 250 km: exit 2 with the reason and the numbers, and no
    folder in --out."""
    out = tmp_path / "out"
    args = ["run", str(SHORT), "--plant", str(truth_fmu3), "--quiet", "--out", str(out)]
    assert main([*args, "--set", "spacecraft.max_thrust_n=0.003"]) == 2
    err = capsys.readouterr().err
    assert "infeasible run" in err and "cannot cancel the largest drag along the reference" in err
    assert "3e-05 m/s^2" in err and "4.2" in err
    assert not out.exists() or not any(out.iterdir())


def test_a_transfer_beyond_the_budget_is_infeasible():
    """The transfer's minimum against thrust x budget: 5 km radial needs 2 n x = 11.7 m/s (less the drag's help
    below, none above); 20 mN gives 0.72 m/s in an hour."""
    from cosim.config import load_scenario
    from cosim.master.feasibility import assess

    sc = load_scenario(SHORT).replace({"orbit.initial_offset_rtn_m": [-5000.0, 0.0, 0.0], "orbit.approach_h": 1.0})
    radius = 6.378137e6 + 250e3
    nodes = np.arange(0.0, 7200.0, 60.0)
    speed = math.sqrt(MU / radius)
    angle = speed / radius * nodes
    states = np.column_stack(
        [
            radius * np.cos(angle),
            radius * np.sin(angle),
            0 * angle,
            -speed * np.sin(angle),
            speed * np.cos(angle),
            0 * angle,
        ]
    )
    result = assess(sc, states)
    assert not result.feasible and "orbit.approach_h" in result.reason
    assert result.numbers["transfer_minimum_delta_v_m_s"] > 11.0
    assert result.numbers["thrust_times_budget_m_s"] == pytest.approx(0.72)
    assert assess(sc.replace({"orbit.initial_offset_rtn_m": [0.0, -60.0, 0.0]}), states).feasible
