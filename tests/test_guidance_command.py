"""Guidance: the per-step command against the HCW maps it stands for, and the transfer's delta-v lower bound
against the primal programme it bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.guidance.guidance import Guidance, GuidanceConfig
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
        assert guidance._deviation_from_target(k, x) == pytest.approx(expected, abs=1e-8)  # |r| eps ~ 1e-9 m
    on_station = guidance.command(last, reference[last] + offset * 1e-3, np.eye(6) * 1e-4, model, HORIZON)
    assert guidance.plan is None and on_station.target_si is None
    assert guidance._deviation_from_target(last, reference[last] + offset * 1e-3) == pytest.approx(
        np.linalg.norm(offset[:3]) * 1e-3, abs=1e-8
    )
