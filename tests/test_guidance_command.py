"""Guidance: the per-step command against the HCW maps it stands for, and the transfer's delta-v lower bound
against the primal programme it bounds."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controllers.guidance.guidance import Guidance, GuidanceConfig, plan_thrust_fraction
from controllers.guidance.transfer import TransferConfig, plan_transfer
from controllers.kernel.frames import rtn_basis
from controllers.kernel.library import SindyModel, SpacecraftProperties, default_library
from controllers.kernel.relative_motion import from_curvilinear
from controllers.kernel.units import EARTH

RADIUS = EARTH.equatorial_radius + 250e3
N = math.sqrt(EARTH.mu / RADIUS**3)
U_MAX = 2e-4
DRAG = np.array([0.0, -4.2e-5, 0.0])
STEP = 60.0
HORIZON = 20


@pytest.mark.parametrize(
    "offset",
    [[-300.0, 0.0, 200.0, 0.0, 0.0, 0.0], [0.0, -2000.0, 0.0, 0.0, 0.0, 0.0], [-150.0, 80.0, 40.0, 0.02, -0.01, 0.03]],
)
def test_lower_bound_sits_just_below_the_full_thrust_programme(offset):
    """The dual value is below any transfer within the full bound (weak duality), here IPOPT's solution of the
    same programme as a plan (f = 1, no smoothing), and meets it at the optimum (to IPOPT's accuracy there)."""
    config = TransferConfig(thrust_fraction=1.0, smoothness=0.0)
    plan, _ = plan_transfer(0.0, np.array(offset), N, U_MAX, DRAG, config)
    assert plan is not None and math.isfinite(plan.delta_v_lower_bound)
    assert plan.delta_v_lower_bound <= plan.delta_v
    assert plan.delta_v_lower_bound == pytest.approx(plan.delta_v, rel=1e-3)


@pytest.fixture(scope="module")
def model():
    library = default_library(RADIUS, 45.546e3)
    spacecraft = SpacecraftProperties(ballistic_coefficient=2.2 / 100.0, reference_density=7.248e-11)
    active = np.array([name in ("gravity", "j2", "drag") for name in library.term_names])
    return SindyModel(library, library.theoretical_coefficients(spacecraft=spacecraft), active=active)


def _reference(count: int) -> np.ndarray:
    """A circular, inclined reference at the control nodes (the transfer's frames then turn in 3-D)."""
    t = np.arange(count) * STEP
    c, s, i = np.cos(N * t), np.sin(N * t), math.radians(97.0)
    v = N * RADIUS
    position = RADIUS * np.stack([c, s * math.cos(i), s * math.sin(i)], axis=1)
    velocity = v * np.stack([-s, c * math.cos(i), c * math.sin(i)], axis=1)
    return np.hstack([position, velocity])


def test_the_transfer_target_and_the_replan_distance_are_the_curvilinear_maps_of_the_plan(model):
    """The NMPC's target over each window is from_curvilinear of the plan's states at its nodes (zero past the
    plan's end), its thrust the plan's, its disturbance the plan's beyond the model's, and the replan check
    measures the distance to the planned position."""
    duration, count = 7200.0, 200
    reference = _reference(count)
    config = GuidanceConfig(transfer=TransferConfig(duration_s=duration), settle_s=0.0, refine_after_s=1e9)
    guidance = Guidance(config, U_MAX, reference, STEP)
    offset = from_curvilinear(np.array([60.0, -300.0, 40.0, 0.02, 0.05, -0.01]), reference[0])[0]
    empirical = np.array([1e-6, -1e-5, 2e-6])  # what the navigation sees beyond the model, inertial [m/s^2]
    first = guidance.command(0, reference[0] + offset, np.eye(6) * 1e-4, model, HORIZON, empirical)
    plan = guidance.plan
    assert plan is not None and [e.kind for e in first.events] == ["transfer_planned"]
    rng = np.random.default_rng(5)
    last = round(plan.t_end / STEP)
    for k in (1, 17, last - HORIZON // 2, last - 1):
        times = k * STEP + STEP * np.arange(HORIZON + 1)
        window = reference[k : k + HORIZON + 1]
        x = reference[k] + from_curvilinear(plan.states_at(times[:1]), reference[k : k + 1])[0] + rng.normal(0, 5, 6)
        command = guidance.command(k, x, np.eye(6) * 1e-4, model, HORIZON)
        assert command.target_si is not None and command.thrust_target_rtn is not None
        np.testing.assert_allclose(
            command.target_si, from_curvilinear(plan.states_at(times), window), rtol=0, atol=1e-9
        )
        assert not command.target_si[times >= plan.t_end].any()
        np.testing.assert_array_equal(command.thrust_target_rtn[times[:-1] >= plan.t_end], 0.0)
        j = int((k * STEP - plan.t0) // plan.step_s)  # the planning step of node k
        np.testing.assert_array_equal(command.thrust_target_rtn[0], plan.thrust[j])
        assert command.disturbance_rtn is not None  # the plan's disturbance beyond the model's: the empirical
        beyond = rtn_basis(reference[0, :3], reference[0, 3:]) @ empirical
        inside = times[:-1] < plan.t_end
        np.testing.assert_allclose(
            command.disturbance_rtn[inside], np.tile(beyond, (inside.sum(), 1)), rtol=0, atol=1e-15
        )
        np.testing.assert_array_equal(command.disturbance_rtn[~inside], 0.0)
        planned = from_curvilinear(plan.states_at(times[:1]), reference[k : k + 1])[0, :3]
        expected = np.linalg.norm(x[:3] - reference[k, :3] - planned)
        assert guidance.deviation_from_target(k, x) == pytest.approx(expected, abs=1e-8)  # |r| eps ~ 1e-9 m
    on_station = guidance.command(last, reference[last] + offset * 1e-3, np.eye(6) * 1e-4, model, HORIZON)
    assert guidance.plan is None and on_station.target_si is None
    assert guidance.deviation_from_target(last, reference[last] + offset * 1e-3) == pytest.approx(
        np.linalg.norm(offset[:3]) * 1e-3, abs=1e-8
    )


def test_the_thrust_margin_is_k_sigma_of_what_the_plan_does_not_know():
    """a_m = k (sqrt(tr P_a + 3 q T) + sigma_v / horizon), f = 1 - a_m / u_max within [least, 1]."""
    p_a = np.diag([(0.9e-6) ** 2, (0.5e-6) ** 2, (0.4e-6) ** 2])  # the converged filter at 40 min [m^2/s^4]
    covariance = np.diag([0.03] * 3 + [(4e-4) ** 2] * 3)  # 4e-4 m/s per axis
    q, duration, horizon = 1.85e-16, 33600.0, 1200.0
    fraction, margin = plan_thrust_fraction(0.8, 3.0, U_MAX, p_a, q, duration, covariance, horizon)
    expected = 3.0 * (math.sqrt(np.trace(p_a) + 3 * q * duration) + math.sqrt(3) * 4e-4 / horizon)
    assert margin == pytest.approx(expected, rel=1e-12)
    assert margin == pytest.approx(1.51e-5, rel=0.01)  # the random walk's drift over the transfer dominates
    assert fraction == pytest.approx(1.0 - expected / U_MAX, rel=1e-12)
    # An unconverged filter (1e-5 m/s^2 per axis, at 10 min) asks for more than the largest margin: the least.
    assert plan_thrust_fraction(0.8, 3.0, U_MAX, np.eye(3) * 1e-10, q, duration, covariance, horizon)[0] == 0.8
    assert plan_thrust_fraction(0.8, 3.0, U_MAX, np.zeros((3, 3)), 0.0, duration, np.zeros((6, 6)), horizon)[0] == 1
    assert plan_thrust_fraction(0.8, 0.0, U_MAX, p_a, q, duration, covariance, horizon) == (0.8, pytest.approx(4e-5))
    assert plan_thrust_fraction(0.8, 3.0, U_MAX, None, q, duration, covariance, horizon)[0] == 0.8


def test_near_the_minimum_time_the_fixed_margin_costs_a_quarter_more_than_the_bound():
    """1 km radial with 9.83 h left (the minimum is 7.9 h at the full bound): the fixed 20 % margin costs 1.29x
    the lower bound, the converged navigation's 7.6 % margin 1.06x."""
    config = TransferConfig(duration_s=9.83 * 3600.0, max_duration_factor=1.0)
    s0 = np.array([1000.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    fixed, _ = plan_transfer(0.0, s0, N, U_MAX, DRAG, config)
    derived, _ = plan_transfer(0.0, s0, N, U_MAX, DRAG, replace(config, thrust_fraction=1.0 - 1.51e-5 / U_MAX))
    assert fixed is not None and derived is not None
    assert fixed.delta_v_lower_bound == pytest.approx(derived.delta_v_lower_bound, rel=1e-9)
    assert fixed.delta_v / fixed.delta_v_lower_bound == pytest.approx(1.29, abs=0.01)
    assert derived.delta_v / derived.delta_v_lower_bound == pytest.approx(1.06, abs=0.01)


def test_coast_arcs_are_tracked_to_what_the_margin_removes_in_a_horizon(model):
    """On a coast arc of the plan lasting two horizons ahead, the effort scale is (a_m tau^2 / 2 / tol_r)^2;
    on a burn, and in the horizons before one, it is the noise rule's (1 here)."""
    duration, count = 10 * 3600.0, 700
    reference = _reference(count)
    config = GuidanceConfig(
        transfer=TransferConfig(duration_s=duration),
        settle_s=0.0,
        refine_after_s=1e9,
        margin_sigma_multiple=3.0,
        disturbance_drift_psd=1.85e-16,
        coast_relaxation=True,
    )
    guidance = Guidance(config, U_MAX, reference, STEP)
    offset = from_curvilinear(np.array([300.0, 0.0, 200.0, 0.0, 0.0, 0.0]), reference[0])[0]
    covariance = np.diag([0.03] * 3 + [(4e-4) ** 2] * 3)
    p_a = np.eye(3) * (0.6e-6) ** 2
    first = guidance.command(0, reference[0] + offset, covariance, model, HORIZON, np.zeros(3), p_a)
    assert [e.kind for e in first.events] == ["transfer_planned"], first.events
    values = first.events[0].values
    assert values is not None and guidance.plan is not None
    margin = values["tracking_margin_m_s2"]
    assert values["thrust_fraction"] == pytest.approx(1.0 - margin / U_MAX)
    plan = guidance.plan
    thrust = np.repeat(plan.thrust, round(plan.step_s / STEP), axis=0)  # the plan's, over each control step
    coast = np.abs(thrust).max(axis=1) <= 1e-3 * U_MAX
    assert coast.mean() > 0.5  # the optimum coasts for hours (drag lowers the orbit, then a burn)
    expected = (0.5 * margin * (HORIZON * STEP) ** 2) ** 2
    assert expected == pytest.approx(124.5, rel=0.01)  # 11.2 m of tolerance on the arc (a_m = 1.55e-5 m/s^2)
    checked = set()
    for k in range(1, len(coast) - 2 * HORIZON, 7):
        x = reference[k] + from_curvilinear(guidance.plan.states_at(np.array([k * STEP])), reference[k : k + 1])[0]
        scale = guidance.command(k, x, covariance, model, HORIZON).effort_scale
        long_coast = bool(coast[k : k + 2 * HORIZON].all())
        assert scale == (pytest.approx(expected) if long_coast else 1.0)
        checked.add(long_coast)
    assert checked == {True, False}


@pytest.mark.parametrize("includes_model", [True, False])
@pytest.mark.parametrize("prediction", ["off", "constant"])
def test_station_keeping_counts_the_drag_once(model, includes_model, prediction):
    """The feedforward target cancels the true drag once, whatever the filter's force model holds: a filter
    without the deployed model's drag estimates all of it (1.1 x the model's here), one flying the deployed
    model only the missed 10 %. With the prediction the missed 10 % is the NMPC's disturbance, so that thrust,
    disturbance and the model's drag sum to zero along track: following the target predicts no drift."""
    states = _reference(HORIZON + 1)
    config = GuidanceConfig(
        plan_transfer=False,
        feedforward=True,
        empirical_prediction=prediction,
        empirical_includes_model=includes_model,
        noise_aware=False,
    )
    guidance = Guidance(config, U_MAX, states, STEP)
    basis = rtn_basis(states[0, :3], states[0, 3:])
    lib = model.library
    xi = np.where(lib.gravitational_mask, 0.0, model.coefficients)
    drag_si = lib.units.acceleration_to_si(lib.acceleration(lib.units.state_to_canonical(states[:1]), xi))[0]
    drag_t = float(basis[1] @ drag_si)
    assert drag_t < -1e-6  # the model's drag at 250 km, along track
    empirical = (1.1 if includes_model else 0.1) * drag_si
    command = guidance.command(0, states[0], np.eye(6), model, HORIZON, empirical)
    assert command.thrust_target_rtn[0, 1] == pytest.approx(-1.1 * drag_t, rel=1e-9)
    if prediction == "off":
        assert command.disturbance_rtn is None
    else:
        assert command.disturbance_rtn[:, 1] == pytest.approx(np.full(HORIZON, 0.1 * drag_t), rel=1e-9)
        assert command.thrust_target_rtn[0, 1] + command.disturbance_rtn[0, 1] + drag_t == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("forecast", [True, False])
def test_station_keeping_carries_the_periodic_empirical_acceleration_along_the_horizon(model, forecast):
    """With ``periodic_forecast`` the along-track acceleration the model misses, at stage j of the horizon, is
    the estimate now plus how its periodic part changes from the argument of latitude now (u_0 = 0 on this
    reference) to the stage's, u_j = n t_j: sum_k c_k (cos k u_j - 1) + s_k sin k u_j, in both the feedforward
    target and the prediction's disturbance. Without it (or without coefficients) the estimate is held."""
    states = _reference(HORIZON + 1)
    config = GuidanceConfig(
        plan_transfer=False,
        feedforward=True,
        empirical_prediction="constant",
        periodic_forecast=forecast,
        noise_aware=False,
    )
    guidance = Guidance(config, U_MAX, states, STEP)
    basis = rtn_basis(states[0, :3], states[0, 3:])
    missed_now = np.array([0.0, 3e-7, 0.0])
    coefficients = np.zeros((2, 2, 3))
    coefficients[:, :, 1] = [[1e-6, -5e-7], [3e-7, 2e-7]]  # along track: (c_1, s_1), (c_2, s_2)
    coefficients[:, :, 0] = 9e-6  # radial: not flown
    command = guidance.command(0, states[0], np.eye(6), model, HORIZON, basis.T @ missed_now, None, coefficients)
    u = N * np.arange(HORIZON) * STEP
    change = 1e-6 * (np.cos(u) - 1.0) - 5e-7 * np.sin(u) + 3e-7 * (np.cos(2 * u) - 1.0) + 2e-7 * np.sin(2 * u)
    expected = missed_now[1] + (change if forecast else 0.0)
    assert command.disturbance_rtn[:, 1] == pytest.approx(expected, rel=1e-6, abs=1e-13)
    assert not np.any(command.disturbance_rtn[:, [0, 2]])
    held = guidance.command(0, states[0], np.eye(6), model, HORIZON, basis.T @ missed_now)
    assert command.thrust_target_rtn[:, 1] - held.thrust_target_rtn[:, 1] == pytest.approx(
        -(expected - missed_now[1]), rel=1e-6, abs=1e-13
    )


@pytest.mark.parametrize("chooses", [True, False])
def test_the_refinement_chooses_the_arrival_again_once_the_drag_is_known(chooses):
    """The first plan (from 2 km behind) is made before the navigation knows the drag: without drag a phasing
    costs more the sooner it ends, so it arrives near the budget's end. The refinement 30 min later, with the
    navigation's drag (its empirical acceleration), arrives much earlier, where phasing with the drag costs no
    more (vleo-storm at sigma_r = 10 m: 12 h -> 2.67 h); with a deadline (chooses=False) it keeps the arrival."""
    library = default_library(RADIUS, 45.546e3)
    no_drag = SindyModel(
        library, library.theoretical_coefficients(), active=np.isin(library.term_names, ["gravity", "j2"])
    )
    budget, count = 6 * 3600.0, 400
    reference = _reference(count)
    config = GuidanceConfig(
        transfer=TransferConfig(duration_s=budget),
        arrival_fuel_tolerance=0.02,
        settle_s=0.0,
        refine_after_s=1800.0,
        refine_chooses_arrival=chooses,
    )
    guidance = Guidance(config, U_MAX, reference, STEP)
    behind = from_curvilinear(np.array([0.0, -2000.0, 0.0, 0.0, 0.0, 0.0]), reference[0])[0]
    guidance.command(0, reference[0] + behind, np.eye(6) * 1e-4, no_drag, HORIZON)
    first_arrival = guidance.planned_arrival_s
    assert first_arrival > 0.75 * budget  # without drag: late
    k = round(1800.0 / STEP)
    planned = from_curvilinear(guidance.plan.states_at(np.array([k * STEP])), reference[k : k + 1])[0]
    drag = rtn_basis(reference[k, :3], reference[k, 3:]).T @ DRAG  # the navigation's empirical drag, inertial
    command = guidance.command(k, reference[k] + planned, np.eye(6) * 1e-4, no_drag, HORIZON, drag)
    assert "transfer_planned" in [e.kind for e in command.events]
    if chooses:
        assert guidance.planned_arrival_s < 0.5 * first_arrival, (guidance.planned_arrival_s, first_arrival)
    else:
        assert guidance.planned_arrival_s == pytest.approx(first_arrival)
