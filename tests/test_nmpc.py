"""The NMPC: configuration checks, closed loops on the model and on the truth FMU, runtime parameters,
the compiled-code cache, and the failure path."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from controllers.control.nmpc import (
    Nmpc,
    NmpcCompilationWarning,
    NmpcConfig,
    NmpcFallbackWarning,
    NmpcModelMismatchError,
)
from controllers.control.nmpc_probe import NmpcProbe
from controllers.control.ocp import plan_thrust_function, rk4_step_function
from controllers.kernel.frames import rtn_matrices
from controllers.kernel.library import SindyModel, SpacecraftProperties, default_library
from controllers.kernel.units import EARTH

ALTITUDE = 250e3
RADIUS = EARTH.equatorial_radius + ALTITUDE
SCALE_HEIGHT = 45.546e3  # Vallado Table 8-4, 250 km band
DENSITY_250 = 7.248e-11
MASS, AREA, CD = 100.0, 1.0, 2.2
THRUST_BOUND = 2e-4  # 20 mN on 100 kg
STEP = 60.0


# These tests were tuned on the model plant with a light effort weight and a tight velocity tolerance, not
# with the scenario schema's defaults (NmpcConfig's own): stated here so that they do not move with those.
MODEL_PLANT_TUNING = {"effort_weight": 1e-2, "velocity_tolerance_m_s": 1e-3}


def _config(**fields) -> NmpcConfig:
    return NmpcConfig(**{**MODEL_PLANT_TUNING, **fields})


@pytest.fixture(scope="module")
def library():
    return default_library(RADIUS, SCALE_HEIGHT)


@pytest.fixture(scope="module")
def model(library):
    """Central gravity, J2 and drag at their theoretical values (the 'correct' model)."""
    spacecraft = SpacecraftProperties(ballistic_coefficient=CD * AREA / MASS, reference_density=DENSITY_250)
    theory = library.theoretical_coefficients(spacecraft=spacecraft)
    active = np.array([name in ("gravity", "j2", "drag") for name in library.term_names])
    return SindyModel(library, theory, active=active, label="theory")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("nmpc-cache")


@pytest.fixture(scope="module")
def default_nmpc(library, cache_dir):
    """The default configuration, compiled once for the module (a few seconds)."""
    return Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, cache_dir=cache_dir))


def circular_state(inclination_deg: float) -> np.ndarray:
    """A circular orbit at RADIUS on the x axis (two-body speed)."""
    v = math.sqrt(EARTH.mu / RADIUS)
    i = math.radians(inclination_deg)
    return np.array([RADIUS, 0.0, 0.0, 0.0, v * math.cos(i), v * math.sin(i)])


def along_track(state: np.ndarray, distance_m: float) -> np.ndarray:
    """The same orbit, ``distance_m`` further along track (r and v rotated about the orbit normal)."""
    r, v = state[:3], state[3:]
    h = np.cross(r, v) / np.linalg.norm(np.cross(r, v))
    angle = distance_m / np.linalg.norm(r)
    k = np.array([[0.0, -h[2], h[1]], [h[2], 0.0, -h[0]], [-h[1], h[0], 0.0]])
    rotation = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k
    return np.concatenate([rotation @ r, rotation @ v])


class ModelPlant:
    """The prediction model itself as the plant, integrated with a fine RK4 (1 s steps)."""

    def __init__(self, library, model):
        self.units = library.units
        self.model = model
        self.step_fn = rk4_step_function(library, self.units.time_to_canonical(STEP), 60)

    def step(self, x_si: np.ndarray, u_si: np.ndarray) -> np.ndarray:
        u = self.units
        x = self.step_fn(u.state_to_canonical(x_si), u.acceleration_to_canonical(u_si), self.model.coefficients)
        return u.state_to_si(np.asarray(x).ravel())

    def coast(self, x_si: np.ndarray, n_steps: int) -> np.ndarray:
        states = [np.asarray(x_si, dtype=float)]
        for _ in range(n_steps):
            states.append(self.step(states[-1], np.zeros(3)))
        return np.array(states)


def run_closed_loop(nmpc, plant, reference, x0, model, n_steps):
    """Closed loop; returns position errors after each step, applied thrust and the solutions."""
    n = nmpc.config.horizon_steps
    x = x0.copy()
    errors, thrusts, solutions = [], [], []
    for k in range(n_steps):
        solution = nmpc.solve(k * STEP, x, reference[k : k + n + 1], model)
        x = plant.step(x, solution.u_si)
        errors.append(np.linalg.norm(x[:3] - reference[k + 1, :3]))
        thrusts.append(solution.u_si)
        solutions.append(solution)
    return np.array(errors), np.array(thrusts), solutions


# --- configuration ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("max_thrust_accel", 0.0),
        ("max_thrust_accel", -2e-4),
        ("max_thrust_accel", math.inf),
        ("horizon_steps", 0),
        ("substeps", 0),
        ("step_s", -60.0),
        ("position_tolerance_m", 0.0),
        ("effort_weight", -1.0),
        ("bound", "sphere"),
        ("effort", "l3"),
        ("solver", "snopt"),
        ("qp_solver", "quadprog"),
        ("max_iter", -1),
        ("riccati_step", 1),
        ("effort_axis_weights", (1.0, 0.0, 1.0)),
        ("effort_axis_weights", (1.0, 1.0)),
    ],
)
def test_config_rejects_bad_fields_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        _config(**{field: value})


def test_config_reports_all_problems_at_once():
    with pytest.raises(ValueError, match=r"max_thrust_accel.*horizon_steps|horizon_steps.*max_thrust_accel"):
        _config(max_thrust_accel=0.0, horizon_steps=0)


# --- closed loop on the model itself ---------------------------------------------------------------
@pytest.mark.slow
def test_converges_from_1km_and_holds_to_centimetres_within_the_thrust_bound(library, model, default_nmpc):
    plant = ModelPlant(library, model)
    n_steps = 300  # 5 h: the 1 km phasing takes about 3 h at 2e-4 m/s^2
    reference = plant.coast(circular_state(51.6), n_steps + default_nmpc.config.horizon_steps)
    x0 = along_track(reference[0], 1000.0)
    default_nmpc.reset()
    errors, thrusts, solutions = run_closed_loop(default_nmpc, plant, reference, x0, model, n_steps)

    # Never above the bound, at any step (norm bound; 1e-9 relative is round-off).
    assert np.max(np.linalg.norm(thrusts, axis=1)) <= THRUST_BOUND * (1.0 + 1e-9)
    assert errors[0] > 900.0
    # Converged: the last hour (60 steps) stays within 3 cm of the reference.
    assert np.max(errors[-60:]) < 0.03, f"last-hour error {np.max(errors[-60:]):.4f} m"
    # Only the cold start may need the fallback (its SQP iterations continue on the next step).
    assert sum(s.fallback for s in solutions) <= 2
    assert all(s.primal_infeasibility <= default_nmpc.config.feasibility_tolerance for s in solutions if not s.fallback)
    # Delta-v: phasing 1 km within hours needs of order 1 m/s; more would mean fighting itself.
    delta_v = np.sum(np.linalg.norm(thrusts, axis=1)) * STEP
    print(f"1 km: final-hour max error {np.max(errors[-60:]):.4f} m, delta-v {delta_v:.3f} m/s")
    assert 0.1 < delta_v < 2.0, f"delta-v {delta_v:.3f} m/s"


def test_box_bound_is_respected_per_axis(library, model, cache_dir):
    config = _config(max_thrust_accel=THRUST_BOUND, bound="box", horizon_steps=10, jit=False)
    nmpc = Nmpc(library, config)
    plant = ModelPlant(library, model)
    reference = plant.coast(circular_state(51.6), 30 + config.horizon_steps)
    errors, thrusts, _ = run_closed_loop(nmpc, plant, reference, along_track(reference[0], 200.0), model, 30)
    # The box is per axis of the reference's local orbital frame (radial, along-track, cross-track).
    thrusts_rtn = np.einsum("kji,kj->ki", rtn_matrices(reference[: len(thrusts)]), thrusts)
    assert np.max(np.abs(thrusts_rtn)) <= THRUST_BOUND * (1.0 + 1e-9)
    # Saturated on some axis (a 200 m offset needs full thrust) and using more than the norm bound allows.
    assert np.max(np.abs(thrusts_rtn)) > 0.99 * THRUST_BOUND
    assert np.max(np.linalg.norm(thrusts, axis=1)) > 1.05 * THRUST_BOUND
    assert errors[-1] < errors[0]


@pytest.mark.parametrize("effort, effort_weight", [("l2", 1e-2), ("l1", 1e-1)])
def test_delta_v_is_close_to_the_minimum(library, model, effort, effort_weight):
    # A 2 cm/s out-of-plane velocity error: the out-of-plane oscillation it starts can only be removed
    # by at least 2 cm/s of out-of-plane delta-v, so 0.02 m/s is the minimum.
    plant = ModelPlant(library, model)
    n_steps, n = 60, 10
    reference = plant.coast(circular_state(51.6), n_steps + n)
    normal = np.cross(reference[0, :3], reference[0, 3:])
    x0 = reference[0] + np.concatenate([np.zeros(3), 0.02 * normal / np.linalg.norm(normal)])
    config = _config(
        max_thrust_accel=THRUST_BOUND, horizon_steps=n, effort=effort, effort_weight=effort_weight, jit=False
    )
    errors, thrusts, solutions = run_closed_loop(Nmpc(library, config), plant, reference, x0, model, n_steps)
    assert np.max(np.linalg.norm(thrusts, axis=1)) <= THRUST_BOUND * (1.0 + 1e-9)
    assert not any(s.fallback for s in solutions)
    assert errors[-1] < 0.1 * np.max(errors)
    delta_v = np.sum(np.linalg.norm(thrusts, axis=1)) * STEP
    print(f"{effort}: delta-v {delta_v:.5f} m/s (minimum 0.02)")
    assert 0.02 * (1 - 1e-3) < delta_v < 0.02 * 1.25, f"delta-v {delta_v:.4f} m/s (minimum 0.02)"


@pytest.mark.slow
def test_axis_weights_keep_navigation_noise_out_of_the_radial_and_cross_track_thrust(library, model):
    # Station keeping against drag on a drag-free reference, from estimates with GNSS-like noise
    # (1 m, 5 mm/s per axis). Drag is cancelled along track; thrust across it only answers the noise and
    # costs fuel at second order (|u| ~ u_T + u_perp^2 / 2 u_T). Weighting R and N ten times must cut
    # that part while the orbit is still held to metres.
    drag = np.array(library.term_names) == "drag"
    reference = ModelPlant(library, model.with_coefficients(np.where(drag, 0.0, model.coefficients))).coast(
        circular_state(51.6), 200
    )
    plant = ModelPlant(library, model)
    outcome = {}
    for weights in ((1.0, 1.0, 1.0), (10.0, 1.0, 10.0)):
        config = _config(
            max_thrust_accel=THRUST_BOUND,
            velocity_tolerance_m_s=0.05,
            effort_weight=300.0,
            effort_axis_weights=weights,
            prediction="differential",
            jit=False,
        )
        nmpc, rng, x = Nmpc(library, config), np.random.default_rng(7), reference[0].copy()
        n = config.horizon_steps
        thrust_rtn, errors = [], []
        for k in range(180):
            estimate = x + np.concatenate([rng.normal(0.0, 1.0, 3), rng.normal(0.0, 5e-3, 3)])
            solution = nmpc.solve(k * STEP, estimate, reference[k : k + n + 1], model)
            assert not solution.fallback
            thrust_rtn.append(rtn_matrices(reference[k : k + 1])[0].T @ solution.u_si)
            x = plant.step(x, solution.u_si)
            errors.append(np.linalg.norm(x[:3] - reference[k + 1, :3]))
        thrust_rtn = np.array(thrust_rtn)
        outcome[weights[0]] = (
            np.sum(np.linalg.norm(thrust_rtn, axis=1)) * STEP,
            np.sum(np.linalg.norm(thrust_rtn[:, [0, 2]], axis=1)) * STEP,
            np.mean(errors[60:]),
        )
    (dv_1, across_1, error_1), (dv_10, across_10, error_10) = outcome[1.0], outcome[10.0]
    print(
        f"delta-v {dv_1:.4f} -> {dv_10:.4f} m/s, across track {across_1:.4f} -> {across_10:.4f} m/s, "
        f"error {error_1:.2f} -> {error_10:.2f} m"
    )
    # Measured: across-track delta-v 0.34 -> 0.17 m/s, total 0.635 -> 0.581 m/s (the drag alone needs
    # ~0.45), mean error 1.2 -> 1.7 m. White 1 m noise every step is harsher than a filter's estimate.
    assert across_10 < across_1 / 1.5
    assert dv_10 < 0.95 * dv_1
    assert error_10 < 3.0


@pytest.mark.slow
def test_lqr_terminal_cost_lets_a_weak_thruster_hold_the_orbit(library, model):
    # GOCE-like authority: drag 5.5e-6 m/s^2 against a 2e-5 bound, and a prediction model without drag
    # (the commissioning model), so only feedback holds the orbit. A 20-minute horizon with 10 x the
    # stage weights at its end cannot see that an energy deficit becomes an along-track drift half an
    # orbit later; the HCW cost-to-go at its end can.
    drag = np.array(library.term_names) == "drag"
    weak_drag = model.with_coefficients(np.where(drag, 0.13 * model.coefficients, model.coefficients))
    gravity_only = model.with_coefficients(np.where(drag, 0.0, model.coefficients))
    n_steps = 360  # 6 h
    reference = ModelPlant(library, gravity_only).coast(circular_state(51.6), n_steps + 20)
    units = library.units
    drag_only = np.where(drag, weak_drag.coefficients, 0.0)
    floor = STEP * np.sum(
        np.linalg.norm(
            units.acceleration_to_si(library.acceleration(units.state_to_canonical(reference[:n_steps]), drag_only)),
            axis=1,
        )
    )
    outcome = {}
    for terminal in ("weighted", "lqr"):
        config = _config(
            max_thrust_accel=2e-5,
            velocity_tolerance_m_s=0.05,
            effort_weight=300.0,
            effort_axis_weights=(10.0, 1.0, 10.0),
            terminal_cost=terminal,
            prediction="differential",
            jit=False,
        )
        errors, thrusts, solutions = run_closed_loop(
            Nmpc(library, config), ModelPlant(library, weak_drag), reference, reference[0], gravity_only, n_steps
        )
        assert not any(s.fallback for s in solutions)
        outcome[terminal] = (np.mean(errors[n_steps // 2 :]), np.sum(np.linalg.norm(thrusts, axis=1)) * STEP)
    (error_w, dv_w), (error_lqr, dv_lqr) = outcome["weighted"], outcome["lqr"]
    print(f"mean error {error_w:.2f} -> {error_lqr:.2f} m, delta-v {dv_w:.4f} -> {dv_lqr:.4f} m/s (drag {floor:.4f})")
    # Measured: 33.5 m -> 3.9 m, 0.173 -> 0.130 m/s against a 0.127 m/s drag floor.
    assert error_lqr < 6.0 and error_lqr < 0.25 * error_w
    assert dv_lqr < min(dv_w, 1.1 * floor)


def test_lqr_cost_to_go_follows_the_reference_orbit_not_the_library_radius(model):
    """A library referenced at 900 km flying a 250 km reference: the terminal matrix is the HCW cost-to-go of
    the 250 km orbit (the reference's own rate), recomputed without a rebuild, not that of 900 km."""
    from controllers.control.ocp import hcw_cost_to_go

    high = default_library(EARTH.equatorial_radius + 900e3, SCALE_HEIGHT)
    high_model = SindyModel.from_terms(high, {"gravity": -1.0})
    config = _config(max_thrust_accel=THRUST_BOUND, terminal_cost="lqr", prediction="differential", jit=False)
    nmpc = Nmpc(high, config)
    reference = ModelPlant(high, high_model).coast(circular_state(51.6), config.horizon_steps + 1)
    nmpc.solve(0.0, reference[0], reference[: config.horizon_steps + 1], high_model)
    rate_250 = math.sqrt(EARTH.mu / RADIUS**3) * high.units.time_unit  # canonical
    probe = NmpcProbe(nmpc)
    expected = hcw_cost_to_go(high, config, probe.problem.scaling, mean_motion=rate_250)
    at_900 = hcw_cost_to_go(high, config, probe.problem.scaling)
    used = probe.lqr_cost_to_go
    np.testing.assert_allclose(used, expected, rtol=1e-8, atol=1e-12)
    # The two orbits' P differ by 3e-4 of the largest entry (60 s steps: the weights dominate the mean motion),
    # far beyond the agreement above, so the test tells them apart.
    assert np.abs(used - at_900).max() > 1e-5 * np.abs(at_900).max()
    assert nmpc.build_count == 1


def test_lqr_terminal_cost_needs_the_l2_effort():
    with pytest.raises(ValueError, match='terminal_cost: "lqr" needs effort = "l2"'):
        _config(terminal_cost="lqr", effort="l1")


def test_ipopt_reference_agrees_with_the_sqp_default(library, model, default_nmpc):
    plant = ModelPlant(library, model)
    n = default_nmpc.config.horizon_steps
    reference = plant.coast(circular_state(51.6), n)
    x0 = reference[0] + np.array([30.0, -20.0, 10.0, 0.01, 0.0, -0.01])
    default_nmpc.reset()
    sqp = default_nmpc.solve(0.0, x0, reference, model)
    ipopt = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, solver="ipopt", jit=False))
    ref = ipopt.solve(0.0, x0, reference, model)
    assert sqp.success and ref.success and not sqp.fallback and not ref.fallback
    # Same optimum: plans agree to 1e-5 of the thrust bound, predicted positions to a millimetre.
    assert np.max(np.abs(sqp.plan_u_si - ref.plan_u_si)) < 1e-5 * THRUST_BOUND
    assert np.max(np.abs(sqp.plan_x_si[:, :3] - ref.plan_x_si[:, :3])) < 1e-3


@pytest.mark.slow
def test_drag_above_the_thrust_bound_saturates_without_fallbacks(library, model, default_nmpc):
    # Ten times the drag (5e-4 m/s^2) against a 2e-4 bound: the thrust saturates over the whole horizon,
    # the hardest case for the SQP (it needed 11 iterations; a limit of 10 used to fall back 21 times in 60).
    heavy = model.with_coefficients(model.coefficients * np.where(np.array(library.term_names) == "drag", 10.0, 1.0))
    reference = ModelPlant(library, model).coast(circular_state(51.6), 60 + default_nmpc.config.horizon_steps)
    default_nmpc.reset()
    _, thrusts, solutions = run_closed_loop(
        default_nmpc, ModelPlant(library, heavy), reference, reference[0], heavy, 60
    )
    magnitude = np.linalg.norm(thrusts, axis=1)
    assert not any(s.fallback for s in solutions)
    assert np.max(magnitude) <= THRUST_BOUND * (1.0 + 1e-9)
    assert np.min(magnitude[1:]) > 0.999 * THRUST_BOUND  # saturated throughout


# --- runtime parameters ------------------------------------------------------------------------------
def test_new_coefficients_change_predictions_without_rebuilding(library, model, default_nmpc):
    plant = ModelPlant(library, model)
    n = default_nmpc.config.horizon_steps
    reference = plant.coast(circular_state(51.6), n)
    solver_before = default_nmpc.solver
    builds_before = default_nmpc.build_count
    # Three times the drag (1.5e-4 m/s^2, still below the 2e-4 thrust bound).
    heavy_drag = model.with_coefficients(
        model.coefficients * np.where(np.array(library.term_names) == "drag", 3.0, 1.0)
    )

    plan = np.zeros((n, 3))
    coast_nominal = default_nmpc.predict(reference[0], plan, model)
    coast_heavy = default_nmpc.predict(reference[0], plan, heavy_drag)
    # 1e-4 m/s^2 of extra drag over 20 min: a displacement of order 0.5 a t^2 = 72 m.
    along = np.linalg.norm(coast_heavy[-1, :3] - coast_nominal[-1, :3])
    assert 20.0 < along < 300.0, along
    # The nominal prediction (RK4, 20 s sub-steps) matches the 1 s RK4 plant to a few centimetres over
    # 20 min (measured 2.8 cm: the phase error of RK4 grows ~1.2 mm per control step).
    assert np.max(np.linalg.norm(coast_nominal[:, :3] - reference[:, :3], axis=1)) < 0.05

    default_nmpc.reset()
    nominal = default_nmpc.solve(0.0, reference[0], reference, model)
    heavy = default_nmpc.solve(0.0, reference[0], reference, heavy_drag)
    assert not nominal.fallback and not heavy.fallback
    # The reference is the nominal model's coast: no thrust needed; with 3x drag the NMPC pushes forward.
    assert np.linalg.norm(nominal.u_si) < 1e-3 * THRUST_BOUND
    velocity_direction = reference[0, 3:] / np.linalg.norm(reference[0, 3:])
    assert heavy.u_si @ velocity_direction > 0.1 * THRUST_BOUND
    assert default_nmpc.solver is solver_before
    assert default_nmpc.build_count == builds_before == 1


def test_model_of_another_library_is_rejected(model, default_nmpc):
    other = default_library(EARTH.equatorial_radius + 400e3, 60e3)
    reference = np.tile(circular_state(0.0), (default_nmpc.config.horizon_steps + 1, 1))
    with pytest.raises(NmpcModelMismatchError, match="does not match"):
        default_nmpc.solve(0.0, reference[0], reference, SindyModel(other, np.zeros(other.n_coefficients)))


def test_bad_reference_shape_is_rejected(model, default_nmpc):
    with pytest.raises(ValueError, match=r"reference_si must have shape \(21, 6\)"):
        default_nmpc.solve(0.0, circular_state(0.0), np.zeros((20, 6)), model)


# --- compiled code cache ---------------------------------------------------------------------------
@pytest.mark.slow
def test_compiled_library_is_cached_across_controllers(library, cache_dir, default_nmpc):
    assert default_nmpc.compiled is not None
    assert default_nmpc.compiled.library_path.parent == cache_dir
    again = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, cache_dir=cache_dir))
    assert again.compiled.cache_hit and again.compiled.compile_time_s == 0.0
    assert again.compiled.library_path == default_nmpc.compiled.library_path
    other = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, horizon_steps=5, substeps=1, cache_dir=cache_dir))
    assert other.compiled.library_path != default_nmpc.compiled.library_path


def test_without_a_compiler_it_warns_and_still_solves(library, model, monkeypatch, tmp_path):
    cache, empty = tmp_path / "cache", tmp_path / "bin"
    empty.mkdir()
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(empty))  # no C compiler to be found
    with pytest.warns(NmpcCompilationWarning, match="no C compiler"):
        nmpc = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, horizon_steps=5, cache_dir=cache))
    assert nmpc.compiled is None and not (cache.exists() and any(cache.iterdir()))
    reference = ModelPlant(library, model).coast(circular_state(0.0), 5)
    solution = nmpc.solve(0.0, reference[0] + np.array([5.0, 0, 0, 0, 0, 0]), reference, model)
    assert solution.success and not solution.fallback


# --- failure handling ---------------------------------------------------------------------------------
def test_forced_failure_applies_the_shifted_plan_then_recovers(library, model):
    config = _config(max_thrust_accel=THRUST_BOUND, horizon_steps=10, max_iter=3, jit=False)
    nmpc = Nmpc(library, config)
    plant = ModelPlant(library, model)
    reference = plant.coast(circular_state(51.6), 20)
    x = reference[0] + np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    good = None
    for k in range(3):
        good = nmpc.solve(k * STEP, x, reference[k : k + 11], model)
        assert not good.fallback
        x = plant.step(x, good.u_si)

    # A 300 km jump of the estimate cannot be solved in 3 SQP iterations: the solution must be rejected.
    jumped = x + np.array([3e5, 0.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.warns(NmpcFallbackWarning, match="rejected"):
        failed = nmpc.solve(3 * STEP, jumped, reference[3:14], model)
    assert failed.fallback and not failed.success
    np.testing.assert_allclose(failed.u_si, good.plan_u_si[1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(failed.plan_u_si[:-1], good.plan_u_si[1:], rtol=0, atol=1e-15)
    assert np.all(failed.plan_u_si[-1] == 0.0)  # zero thrust once the old plan runs out
    assert nmpc.events[-1].kind == "fallback" and nmpc.events[-1].t == 3 * STEP

    x = plant.step(x, failed.u_si)
    with warnings.catch_warnings():
        warnings.simplefilter("error", NmpcFallbackWarning)
        recovered = nmpc.solve(4 * STEP, x, reference[4:15], model)
    assert recovered.success and not recovered.fallback


@pytest.mark.parametrize("solver_call", ["buffer", "kwargs"])
def test_a_solution_over_the_thrust_bound_is_never_applied(library, model, solver_call):
    config = _config(max_thrust_accel=THRUST_BOUND, horizon_steps=5, jit=False, riccati_step=False)
    nmpc = Nmpc(library, config, solver_call=solver_call)
    probe = NmpcProbe(nmpc)
    layout = probe.problem.layout

    def overshoot(outputs):  # a solver that reports success on a wrong control
        outputs["x"][layout.n_dx : layout.n_dx + 3] = [1.5, 0.0, 0.0]

    probe.corrupt_solver(overshoot)
    reference = ModelPlant(library, model).coast(circular_state(0.0), 5)
    # A 5 m offset: the real solver converges (unsaturated), so only the injected control can be rejected.
    with pytest.warns(NmpcFallbackWarning):
        solution = nmpc.solve(0.0, reference[0] + np.array([5.0, 0, 0, 0, 0, 0]), reference, model)
    assert solution.fallback and solution.success
    assert np.all(solution.u_si == 0.0)  # no previous plan: zero thrust
    assert "thrust bound exceeded" in nmpc.events[-1].detail or "infeasibility" in nmpc.events[-1].detail


def test_a_non_finite_solution_is_rejected(library, model):
    nmpc = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, horizon_steps=5, jit=False, riccati_step=False))

    def not_a_number(outputs):
        outputs["x"][7] = np.nan

    NmpcProbe(nmpc).corrupt_solver(not_a_number)
    reference = ModelPlant(library, model).coast(circular_state(0.0), 5)
    with pytest.warns(NmpcFallbackWarning, match="non-finite"):
        solution = nmpc.solve(0.0, reference[0] + np.array([5.0, 0, 0, 0, 0, 0]), reference, model)
    assert solution.fallback and solution.primal_infeasibility == math.inf
    assert np.all(solution.u_si == 0.0)


# --- the Riccati step ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "fields, offset_m",
    [
        ({}, 0.0),  # holding: drag cancelled at about a quarter of the bound
        ({"terminal_cost": "lqr", "prediction": "differential", "effort_weight": 300.0}, 30.0),  # the study's form
        ({"bound": "box"}, 0.0),  # no inequality rows, only the variable box
    ],
)
def test_the_kept_riccati_step_is_the_step_sqpmethod_takes(library, model, cache_dir, fields, offset_m):
    """Same warm start, same parameters: the Riccati step and sqpmethod's QP step must agree to rounding,
    primal and dual, at every step of a closed loop where the Riccati step is kept."""
    config = _config(max_thrust_accel=THRUST_BOUND, cache_dir=cache_dir, **fields)
    nmpc = Nmpc(library, config)
    probe = NmpcProbe(nmpc)
    n = config.horizon_steps
    plant = ModelPlant(library, model)
    reference = plant.coast(circular_state(51.6), 40 + n)
    x = along_track(reference[0], offset_m)
    kept = 0
    for k in range(40):
        solution = nmpc.solve(k * STEP, x, reference[k : k + n + 1], model)
        assert solution.success and not solution.fallback
        if solution.method == "riccati":
            kept += 1
            riccati = {name: out.copy() for name, out in probe.outputs.items()}
            _, stats = probe.run_solver()  # sqpmethod from the same inputs, into the same arrays
            assert stats["iter_count"] == 1
            scale = np.abs(riccati["x"]).max()
            np.testing.assert_allclose(probe.outputs["x"], riccati["x"], rtol=0, atol=1e-10 * scale)
            lam_scale = np.abs(riccati["lam_g"]).max()
            np.testing.assert_allclose(probe.outputs["lam_g"], riccati["lam_g"], rtol=0, atol=1e-9 * lam_scale)
            np.testing.assert_array_equal(probe.outputs["lam_x"], 0.0)
        x = plant.step(x, solution.u_si)
    assert kept >= 35  # the comparison covered the steady state, not only the warm-up


def test_a_saturated_plan_is_left_to_sqpmethod(library, model, cache_dir):
    """1 km along track: the first plans saturate the thrust, which the Riccati step cannot represent; they
    must come from sqpmethod, and the Riccati step take over once the plan is inside the bound."""
    config = _config(max_thrust_accel=THRUST_BOUND, cache_dir=cache_dir)
    nmpc = Nmpc(library, config)
    n = config.horizon_steps
    plant = ModelPlant(library, model)
    reference = plant.coast(circular_state(51.6), 200 + n)
    x = along_track(reference[0], 1000.0)
    methods, peaks = [], []
    for k in range(200):
        solution = nmpc.solve(k * STEP, x, reference[k : k + n + 1], model)
        assert not solution.fallback
        methods.append(solution.method)
        peaks.append(np.linalg.norm(solution.plan_u_si, axis=1).max() / THRUST_BOUND)
        x = plant.step(x, solution.u_si)
    methods, peaks = np.array(methods), np.array(peaks)
    assert methods[0] == "sqpmethod" and peaks[0] > 1.0 - 1e-6  # a saturated first plan, from sqpmethod
    assert np.all(peaks[methods == "riccati"] < 1.0)  # the Riccati step only ever produced unsaturated plans
    assert np.all(methods[-50:] == "riccati")  # and holds the orbit once there


def test_a_riccati_step_over_the_bound_is_not_kept(library, model):
    """A Riccati step that breaks an inequality (here forced) is replaced by sqpmethod's solution, never applied."""
    nmpc = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, horizon_steps=5, jit=False))
    probe = NmpcProbe(nmpc)
    layout = probe.problem.layout

    def overshoot(outputs):
        outputs["x"][layout.n_dx : layout.n_dx + 3] = [1.5, 0.0, 0.0]

    probe.corrupt_riccati_step(overshoot)
    reference = ModelPlant(library, model).coast(circular_state(0.0), 5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", NmpcFallbackWarning)
        solution = nmpc.solve(0.0, reference[0] + np.array([5.0, 0, 0, 0, 0, 0]), reference, model)
    assert solution.method == "sqpmethod" and solution.success and not solution.fallback
    assert np.linalg.norm(solution.u_si) < THRUST_BOUND


def test_the_riccati_step_needs_the_l2_effort_and_sqp():
    assert _config().uses_riccati_step
    assert not _config(effort="l1").uses_riccati_step  # the fuel slacks are always active
    assert not _config(solver="ipopt").uses_riccati_step
    assert not _config(riccati_step=False).uses_riccati_step


# --- the buffered solver call ----------------------------------------------------------------------------
def test_solver_call_must_be_buffer_or_kwargs(library):
    with pytest.raises(ValueError, match="solver_call"):
        Nmpc(library, _config(horizon_steps=2, jit=False), solver_call="positional")


def test_buffered_call_gives_the_keyword_call_solution(library, model, cache_dir, default_nmpc):
    """Same solver, same inputs: Function.buffer() and solver(x0=..., ...) must return the same numbers."""
    config = default_nmpc.config
    buffered = Nmpc(library, config, solver_call="buffer")
    keyword = Nmpc(library, config, solver_call="kwargs")
    n = config.horizon_steps
    plant = ModelPlant(library, model)
    reference = plant.coast(circular_state(51.6), 30 + n)
    x = along_track(reference[0], 300.0)  # a cold start and a few multi-iteration steps, then holding
    iterations = []
    for k in range(30):
        a = buffered.solve(k * STEP, x, reference[k : k + n + 1], model)
        b = keyword.solve(k * STEP, x, reference[k : k + n + 1], model)
        for field in ("status", "success", "iterations", "fallback", "clipped"):
            assert getattr(a, field) == getattr(b, field), field
        for field in ("u_si", "plan_u_si", "plan_x_si"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12, atol=0.0, err_msg=field)
        np.testing.assert_allclose(a.primal_infeasibility, b.primal_infeasibility, rtol=1e-12, atol=1e-300)
        iterations.append(a.iterations)
        x = plant.step(x, a.u_si)
    assert max(iterations) > 1  # the comparison covered more than warm single-iteration steps

    # And the raw outputs of one call on identical inputs (the keyword path copies them into the same arrays).
    probe = NmpcProbe(buffered)
    probe.run_solver()
    first = {name: out.copy() for name, out in probe.outputs.items()}
    buffered.solver_call = "kwargs"
    probe.run_solver()
    for name, out in probe.outputs.items():
        np.testing.assert_allclose(out, first[name], rtol=1e-12, atol=0.0, equal_nan=True, err_msg=name)


def test_plan_thrust_function_is_the_numpy_rotation():
    """The thrust of a plan in one CasADi call equals the NumPy formula it replaced (to the last bit here)."""
    rng = np.random.default_rng(3)
    n, scale = 7, np.array([3.1e-5, 9.7])
    thrust = plan_thrust_function(n)
    for _ in range(20):
        reference = rng.normal(size=(n, 6)) * 10.0 ** rng.uniform(-2, 2)
        w = rng.uniform(-1.0, 1.0, size=(n, 3))
        expected = (np.einsum("kij,kj->ki", rtn_matrices(reference), w) * scale[0]) * scale[1]
        got = np.asarray(thrust(reference.T, w.T, scale)).T
        np.testing.assert_allclose(got, expected, rtol=1e-15, atol=0.0)


def test_warm_start_is_the_plan_shifted_by_the_elapsed_steps(library, model):
    nmpc = Nmpc(library, _config(max_thrust_accel=THRUST_BOUND, horizon_steps=5, jit=False))
    probe = NmpcProbe(nmpc)
    layout, d = probe.problem.layout, probe.problem.scaling.state
    reference = ModelPlant(library, model).coast(circular_state(0.0), 10)
    x = reference[0] + np.array([5.0, 0, 0, 0, 0, 0])
    nmpc.solve(0.0, x, reference[:6], model)
    plan = probe.plan
    assert plan is not None
    for age in (1, 3):
        x0_c, ref_c = probe.warm_start(age * STEP, x, reference[age : age + 6], model)
        z0 = probe.inputs["x0"]
        # 5 stages, 6 nodes: the first 5 - age stages and 6 - age nodes come from the plan, then the last
        # thrust is held and the tail's states are propagated with it.
        np.testing.assert_array_equal(layout.w(z0)[: 5 - age], plan.w[age:])
        np.testing.assert_array_equal(layout.w(z0)[5 - age :], np.repeat(plan.w[-1:], age, axis=0))
        dx = (plan.states_c[age:] - ref_c[: 6 - age]) / d
        np.testing.assert_array_equal(layout.dx(z0)[1 : 6 - age], dx[1:])
        dx0, w0 = layout.dx(z0), layout.w(z0)
        for k in range(5 - age, 5):
            step = probe.deviation_step(dx0[k], w0[k], ref_c[k], ref_c[k + 1], model.coefficients, np.zeros(3))
            np.testing.assert_array_equal(dx0[k + 1], np.asarray(step).ravel())
        np.testing.assert_array_equal(layout.dx(z0)[0], (x0_c - ref_c[0]) / d)
        lam_dx = layout.dx(plan.lam_x)
        np.testing.assert_array_equal(layout.dx(probe.inputs["lam_x0"]), lam_dx[np.minimum(np.arange(age, age + 6), 5)])
        lam_g = probe.inputs["lam_g0"]
        costates = plan.lam_g[:36].reshape(6, 6)
        np.testing.assert_array_equal(lam_g[:36].reshape(6, 6), costates[np.minimum(np.arange(age, age + 6), 5)])
        bound_rows = plan.lam_g[36:].reshape(5, -1)
        np.testing.assert_array_equal(lam_g[36:].reshape(5, -1), bound_rows[np.minimum(np.arange(age, age + 5), 4)])


# --- closed loop against the truth FMU ------------------------------------------------------------------
def test_holds_a_drag_free_reference_against_the_truth_fmu(truth_fmu3, library, model, default_nmpc):
    plant_module = pytest.importorskip("cosim.world.plant")
    x0 = circular_state(0.0)  # equatorial: the FMU's geodetic altitude equals the library's |r| - R
    x0[4] = math.sqrt(EARTH.mu / RADIUS * (1.0 + 1.5 * EARTH.j2 * (EARTH.equatorial_radius / RADIUS) ** 2))
    parameters = dict(
        r0=list(x0[:3]), v0=list(x0[3:]), mass0=MASS, drag_coefficient=CD, drag_area=AREA,
        gravity_degree=2, gravity_order=0, enable_srp=False, enable_third_body=False,
    )  # fmt: skip
    n_steps, n = 120, default_nmpc.config.horizon_steps
    with plant_module.FmuPlant(truth_fmu3, {**parameters, "enable_drag": False}) as free:
        history = free.propagate(n_steps + n, STEP)
    reference = np.hstack([history["r"], history["v"]])
    default_nmpc.reset()
    errors, thrusts = [], []
    with plant_module.FmuPlant(truth_fmu3, {**parameters, "enable_drag": True}) as plant:
        x = x0.copy()
        drag = []
        for k in range(n_steps):
            solution = default_nmpc.solve(k * STEP, x, reference[k : k + n + 1], model)
            out = plant.step(STEP, solution.u_si)
            x = np.concatenate([out.r, out.v])
            errors.append(np.linalg.norm(out.r - reference[k + 1, :3]))
            thrusts.append(solution.u_si)
            drag.append(np.linalg.norm(out.a_drag))
    errors, thrusts = np.array(errors), np.array(thrusts)
    assert np.max(np.linalg.norm(thrusts, axis=1)) <= THRUST_BOUND * (1.0 + 1e-9)
    # Stated accuracy: within 5 cm of the drag-free truth over 2 h (measured 1.4 cm; uncontrolled, drag
    # alone drifts the spacecraft by kilometres in that time).
    assert np.max(errors) < 0.05, f"max error {np.max(errors):.3f} m"
    # Delta-v within 1 % of the drag it has to cancel (measured 0.02 %).
    delta_v, drag_dv = np.sum(np.linalg.norm(thrusts, axis=1)) * STEP, np.sum(drag) * STEP
    print(f"FMU loop: max error {np.max(errors):.4f} m, delta-v {delta_v:.5f} m/s, drag {drag_dv:.5f} m/s")
    assert abs(delta_v / drag_dv - 1.0) < 0.01, (delta_v, drag_dv)


# --- a weak thruster: no along-track braking, thrust across the track priced by its fuel -------------------
def _weak_thruster_loop(library, model, steps: int, **fields):
    """GOCE-like authority (drag 5.5e-6 m/s^2, bound 2e-5) against a drag-free natural reference, from noisy
    estimates (0.3 m, 1 mm/s per axis), with the drag cancellation as the thrust target (guidance.feedforward).
    Returns the RTN thrust (steps, 3), the drag floor [m/s] and the solutions."""
    drag = np.array(library.term_names) == "drag"
    weak = model.with_coefficients(np.where(drag, 0.13 * model.coefficients, model.coefficients))
    reference = ModelPlant(library, weak.with_coefficients(np.where(drag, 0.0, weak.coefficients))).coast(
        circular_state(96.6), steps + 21
    )
    config = _config(
        max_thrust_accel=2e-5,
        velocity_tolerance_m_s=0.05,
        effort_weight=500.0,
        effort_axis_weights=(3.0, 1.0, 3.0),
        terminal_cost="lqr",
        prediction="differential",
        jit=False,
        **fields,
    )
    nmpc, plant, rng, x = Nmpc(library, config), ModelPlant(library, weak), np.random.default_rng(3), reference[0]
    units, n = library.units, config.horizon_steps
    drag_only = np.where(drag, weak.coefficients, 0.0)
    thrust_rtn, solutions, floor = [], [], 0.0
    for k in range(steps):
        window = reference[k : k + n + 1]
        frames = rtn_matrices(window[:-1])
        a_drag = units.acceleration_to_si(library.acceleration(units.state_to_canonical(window[:-1]), drag_only))
        target = -np.einsum("kji,kj->ki", frames, a_drag)  # the drag cancellation, RTN
        estimate = x + np.concatenate([rng.normal(0.0, 0.3, 3), rng.normal(0.0, 1e-3, 3)])
        solution = nmpc.solve(k * STEP, estimate, window, weak, thrust_target_rtn_si=target)
        solutions.append(solution)
        thrust_rtn.append(frames[0].T @ solution.u_si)
        floor += STEP * float(np.linalg.norm(a_drag[0]))
        x = plant.step(x, solution.u_si)
    return np.array(thrust_rtn), floor, solutions


def test_a_weak_thruster_without_along_track_braking_spends_the_drag_and_little_more(library, model):
    """With noisy estimates the along-track thrust swings by about its mean; every negative swing is fuel paid
    twice (to brake, then to cancel the drag again). Without braking the along-track thrust never reverses and
    its impulse is the drag's, and pricing the thrust across the track by its fuel keeps the rest small."""
    outcome = {}
    for label, fields in (("braking", {}), ("none", {"along_track_braking": False, "transverse_effort": "fuel"})):
        thrust, floor, solutions = _weak_thruster_loop(library, model, 180, **fields)
        assert not any(s.fallback for s in solutions)
        braking = -STEP * np.sum(np.minimum(thrust[:, 1], 0.0))
        outcome[label] = (STEP * np.sum(np.linalg.norm(thrust, axis=1)) / floor, braking / floor)
    print(
        f"delta-v / drag floor {outcome['braking'][0]:.3f} -> {outcome['none'][0]:.3f}, braking impulse / floor "
        f"{outcome['braking'][1]:.3f} -> {outcome['none'][1]:.2e}"
    )
    assert outcome["braking"][1] > 0.01  # the noise does make the controller brake
    assert outcome["none"][1] < 1e-6  # never (the bound is the solver's, to its tolerance)
    assert outcome["none"][0] < outcome["braking"][0] - outcome["braking"][1]


def test_fuel_priced_transverse_effort_follows_the_along_track_thrust(library, model):
    """transverse_effort='fuel': stage k's radial and cross-track effort multipliers are clip(w*_T / w_T, 1, max)
    of the warm start, the along-track one stays 1; with 'fixed' every multiplier is the effort scale."""
    _, _, solutions = _weak_thruster_loop(library, model, 3, transverse_effort="fuel", transverse_effort_max_scale=50.0)
    assert not any(s.fallback for s in solutions)
    fixed = Nmpc(library, _config(max_thrust_accel=2e-5, jit=False))
    assert np.all(NmpcProbe(fixed).effort_multipliers == 1.0)
    nmpc = Nmpc(library, _config(max_thrust_accel=2e-5, jit=False, transverse_effort="fuel"))
    warm = np.array([[0.0, w, 0.0] for w in (0.3, 0.15, 0.03, 0.0, 0.6)] * 4)
    effort = NmpcProbe(nmpc).transverse_effort_multipliers(warm, np.array([0.0, 0.3, 0.0]), 2.0)
    expected = np.tile([1.0, 2.0, 10.0, 100.0, 1.0], 4) * 2.0
    np.testing.assert_allclose(effort[:, 0], expected)
    np.testing.assert_allclose(effort[:, 2], expected)
    np.testing.assert_array_equal(effort[:, 1], 2.0)


def test_the_weak_thruster_options_are_checked():
    with pytest.raises(ValueError, match='transverse_effort: "fuel" needs effort = "l2"'):
        _config(transverse_effort="fuel", effort="l1")
    with pytest.raises(ValueError, match="along_track_braking"):
        _config(along_track_braking=1)
