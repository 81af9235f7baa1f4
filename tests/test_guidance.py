"""Guidance: the HCW kernel, the fuel-optimal transfer planner, the noise rule, the NMPC's target, and the
closed loop from off-axis offsets (issue 14)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers.guidance.guidance import noise_effort_scale
from controllers.guidance.transfer import TransferConfig, TransferError, plan_transfer
from controllers.kernel.relative_motion import from_hcw, hcw_discrete, to_hcw
from controllers.kernel.units import EARTH

RADIUS = EARTH.equatorial_radius + 250e3
N = math.sqrt(EARTH.mu / RADIUS**3)
U_MAX = 2e-4
DRAG = np.array([0.0, -4.2e-5, 0.0])  # the default study's drag at 250 km, RTN [m/s^2]


def _chief() -> np.ndarray:
    return np.array([RADIUS, 0.0, 0.0, 0.0, math.sqrt(EARTH.mu / RADIUS), 0.0])


def _two_body(state: np.ndarray, duration: float) -> np.ndarray:
    def rate(_t, y):
        r = y[:3]
        return np.concatenate([y[3:], -EARTH.mu * r / np.linalg.norm(r) ** 3])

    return solve_ivp(rate, (0.0, duration), state, rtol=1e-12, atol=1e-9).y[:, -1]


def test_hcw_coordinates_round_trip_and_agree_with_two_body_motion():
    chief = _chief()
    s0 = np.array([100.0, -300.0, 50.0, 0.05, -0.1, 0.02])  # a 300 m relative state
    deviation = from_hcw(s0, chief)[0]
    np.testing.assert_allclose(to_hcw(deviation, chief)[0], s0, rtol=0, atol=1e-12)
    # Propagate the deputy and the chief apart with the nonlinear two-body motion for a quarter orbit and
    # compare with the HCW state transition: the difference is the nonlinearity, O(|dr|^2 / r) ~ 0.1 m.
    period = 2.0 * math.pi / N
    chief_t = _two_body(chief, period / 4.0)
    deputy_t = _two_body(chief + deviation, period / 4.0)
    phi, _ = hcw_discrete(N, period / 4.0)
    predicted = phi @ s0
    measured = to_hcw(deputy_t - chief_t, chief_t)[0]
    assert np.linalg.norm(measured[:3] - predicted[:3]) < 0.5  # m, out of a ~500 m motion


def test_transfer_ends_on_station_within_the_bound_and_above_its_lower_bound():
    plan, messages = plan_transfer(0.0, np.array([-300.0, 0.0, 200.0, 0, 0, 0]), N, U_MAX, DRAG, TransferConfig())
    assert plan is not None and messages == []
    assert np.linalg.norm(plan.states[-1, :3]) < 1e-3  # m
    assert np.linalg.norm(plan.states[-1, 3:]) < 1e-6  # m/s
    assert np.linalg.norm(plan.thrust, axis=1).max() <= 0.8 * U_MAX * (1 + 1e-6)
    assert plan.delta_v_lower_bound <= plan.delta_v  # the full bound can only be cheaper than 80 % of it
    # 300 m below with the reference's angular rate is a semi-major axis 1.2 km low (4 x); raising it costs at
    # least the impulsive n da / 2 on top of cancelling the drag (an independent, analytic bound).
    drag_impulse = np.linalg.norm(DRAG) * plan.duration_s
    assert plan.delta_v_lower_bound - drag_impulse >= N * 1200.0 / 2.0 * (1 - 1e-2)


def test_drag_lowers_a_high_orbit_for_free():
    """300 m above is 1.2 km of excess semi-major axis: letting drag act (thrusting less) removes it, so the
    transfer costs little more than not cancelling the drag at all would."""
    plan, _ = plan_transfer(0.0, np.array([300.0, 0.0, 0.0, 0, 0, 0]), N, U_MAX, DRAG, TransferConfig())
    assert plan is not None
    drag_impulse = np.linalg.norm(DRAG) * plan.duration_s
    assert plan.delta_v < drag_impulse + 0.2 * (N * 1200.0 / 2.0)


def test_an_along_track_phasing_costs_only_the_drag():
    """The drag-cancelling thrust, redistributed in time, does the phasing: a free transfer (and a degenerate
    optimum, which the planner must still accept)."""
    plan, _ = plan_transfer(0.0, np.array([0.0, -2000.0, 0.0, 0, 0, 0]), N, U_MAX, DRAG, TransferConfig())
    assert plan is not None
    drag_impulse = np.linalg.norm(DRAG) * plan.duration_s
    assert plan.delta_v == pytest.approx(drag_impulse, rel=2e-3)


def test_cross_track_transfer_costs_at_least_the_impulsive_optimum():
    """Without drag, cancelling a cross-track oscillation of amplitude A costs at least n A (the impulsive
    optimum); a finite burn costs a little more."""
    amplitude = 1000.0
    plan, _ = plan_transfer(0.0, np.array([0.0, 0.0, amplitude, 0, 0, 0]), N, U_MAX, np.zeros(3), TransferConfig())
    assert plan is not None
    assert N * amplitude * (1 - 1e-3) <= plan.delta_v_lower_bound <= 1.2 * N * amplitude


def test_an_infeasible_transfer_is_stretched_and_says_so():
    # 2 km cross-track needs more than 6 h at 80 % of 20 mN on 100 kg (the amplitude falls at most 2a/(pi n) per s).
    plan, messages = plan_transfer(0.0, np.array([0.0, 0.0, 2000.0, 0, 0, 0]), N, U_MAX, DRAG, TransferConfig())
    assert plan is not None and plan.stretched and plan.duration_s > 6 * 3600.0
    assert any(m.startswith("no transfer in 6.00 h") for m in messages)
    assert any(m.startswith("transfer stretched") for m in messages)
    too_weak, messages = plan_transfer(
        0.0, np.array([0.0, 0.0, 2000.0, 0, 0, 0]), N, 1e-6, np.zeros(3), TransferConfig(max_duration_factor=1.0)
    )
    assert too_weak is None and messages


def test_planner_rejects_bad_inputs():
    with pytest.raises(TransferError, match="initial_state"):
        plan_transfer(0.0, np.array([np.nan] * 6), N, U_MAX, DRAG)
    with pytest.raises(TransferError, match="thrust_fraction"):
        TransferConfig(thrust_fraction=1.5)


def test_noise_rule_leaves_a_well_navigated_controller_alone_and_prices_noise_beyond_the_tolerance():
    small = np.diag([0.25] * 3 + [1e-6] * 3)  # 0.5 m, 1 mm/s per axis
    assert noise_effort_scale(small, 1.0, 0.05, 1.0) == 1.0
    large = np.diag([9.0] * 3 + [1e-6] * 3)  # 3 m per axis
    assert noise_effort_scale(large, 1.0, 0.05, 1.0) == pytest.approx(9.0)
    assert noise_effort_scale(large, 1.0, 0.05, 2.0) == pytest.approx(36.0)


@pytest.mark.slow
@pytest.mark.parametrize("offset", [[300.0, 0.0, 200.0], [0.0, 0.0, 1000.0]])
def test_off_axis_offsets_reach_and_keep_station(tmp_path, offset):
    """Issue 14: from a 300 m radial / 200 m cross-track or a 1 km cross-track offset, the planned transfer
    reaches station within a 6 h deadline (orbit.approach_h = 6) and the NMPC keeps it (the old along-track
    governor gave 601 m)."""
    import cosim

    result = cosim.run(
        "vleo-250km",
        mode="fixed",
        overrides={"orbit.initial_offset_rtn_m": offset, "orbit.approach_h": 6.0, "scenario.duration_h": 9.0},
        out_dir=tmp_path,
        progress=False,
        record=False,
        report=False,
        parallel=False,
    )
    m = result.metrics["fixed"]
    assert m.station_kept, m.station_kept_reason
    assert m.nmpc_failures == 0
    assert m.mean_position_error_after_approach_m < 5.0  # the fixed model's own station-keeping error is ~3 m
    g = m.guidance
    assert g["approach_complete"] and g["approach_end_h"] <= 6.0 + 1e-9
    # The world-side bound (the planning problem from the true state with the truth's drag) must really be a
    # lower bound of what was flown (up to the HCW model's approximation, well under 2 %).
    assert g["approach_delta_v_ratio"] >= 0.98


@pytest.mark.slow
def test_ten_metre_navigation_noise_costs_at_most_1_1_times_the_bound(tmp_path):
    """Issue 14's noise test: sigma_r = 10 m over 12 h, delta-v within 1.1x its bound after the approach, and
    the error after the approach within the navigation error + 1 m (its benchmark goal; measured 1.041x and
    2.78 m against 3.10 m of navigation error). With the DMC noise sized to the drag's size instead of its
    change (sigma_m = 2.5e-5) it was 1.40x at 7.05 m."""
    import cosim

    result = cosim.run(
        "vleo-250km",
        mode="adaptive",
        overrides={"sensor.sigma_position_m": 10.0, "sensor.sigma_velocity_m_s": 0.1, "scenario.duration_h": 12.0},
        out_dir=tmp_path,
        progress=False,
        record=False,
        report=False,
        parallel=False,
    )
    m = result.metrics["adaptive"]
    assert m.station_kept, m.station_kept_reason
    assert m.delta_v_ratio_after_approach <= 1.1
    assert m.mean_position_error_after_approach_m <= m.rms_navigation_position_error_m + 1.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("approach_h", "duration_h", "why"),
    [
        (1.0, 2.0, "more than the thrust bound gives in the 1 h budget (orbit.approach_h)"),
        (4.0, 5.0, "after the deadline orbit.approach_h = 4 h"),
    ],
)
def test_a_transfer_beyond_the_approach_is_named_in_the_verdict(tmp_path, approach_h, duration_h, why):
    """A 1 km radial offset (zero relative velocity: about 8 h of transfer at 20 mN) with a short deadline: no
    transfer exists within it, though it passes the feasibility check's necessary condition (2.3 m/s against
    the 2.9 m/s 4 h of 20 mN give). With 1 h it fails that condition (0.72 m/s): refused before flight, with
    the numbers; with 4 h the planner stretches one past the deadline (and the run's end): lost, and the
    verdict says why."""
    import cosim
    from cosim.master.feasibility import InfeasibleRunError

    def run():
        return cosim.run(
            "vleo-250km",
            mode="fixed",
            overrides={
                "orbit.initial_offset_rtn_m": [1000.0, 0.0, 0.0],
                "orbit.approach_h": approach_h,
                "scenario.duration_h": duration_h,
                "commissioning.samples": 600,
            },
            out_dir=tmp_path,
            progress=False,
            record=False,
            report=False,
            parallel=False,
        )

    if approach_h < 2.0:
        with pytest.raises(InfeasibleRunError, match=why.replace("(", r"\(").replace(")", r"\)")):
            run()
        assert not any(tmp_path.iterdir())  # refused before its folder exists
        return
    m = run().metrics["fixed"]
    assert m.station_kept is not True
    assert why in m.station_kept_reason, m.station_kept_reason
