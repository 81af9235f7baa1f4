"""The time seam's consumers: the NMPC and RSINDy on a rotating small body (C22 turns with the body).

The truth here is written independently of the library: the degree-2 potential in the body frame,
U = GM/r [1 + (R/r)^2 (C20 P20(sin phi) + C22 P22(sin phi) cos 2 lambda)], differentiated by complex step,
rotated by theta(t) = theta0 + omega t (t since the library epoch). Every check starts well after the epoch,
with a library epoch that is not zero, so a wrong time offset fails.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers.control.nmpc import Nmpc, NmpcConfig
from controllers.control.nmpc_probe import NmpcProbe
from controllers.control.ocp import build_ocp, hcw_cost_to_go, rk4_step_function
from controllers.identification.recursive import RecursiveSindy, RlsConfig, rls_step_function
from controllers.identification.supervisor import SupervisorConfig, UpdateSupervisor
from controllers.kernel.library import SindyModel, TimeRequiredError, default_library
from controllers.kernel.small_body_library import small_body_library, small_body_terms
from controllers.kernel.units import EARTH
from cosim.world.small_body import mesh_constants

EPOCH = 500.0  # the solve (sample) time of the library epoch [s]
T_SOLVE = EPOCH + 1.3 * 3600.0  # 1.3 h after the epoch
STEP = 60.0
HORIZON = 20
RADIUS = 40e3


@pytest.fixture(scope="module")
def body():
    return mesh_constants(rotation_angle0=0.7)


@pytest.fixture(scope="module")
def library(body):
    return small_body_library(body, terms=small_body_terms(["gravity", "c20", "c22"]))


@pytest.fixture(scope="module")
def model(library, body):
    return SindyModel(library, library.theoretical_coefficients(body), label="theory")


@pytest.fixture(scope="module")
def nmpc(library, tmp_path_factory):
    config = NmpcConfig(
        horizon_steps=HORIZON,
        step_s=STEP,
        max_thrust_accel=1e-5,
        terminal_cost="lqr",
        cache_dir=tmp_path_factory.mktemp("nmpc-small-body"),
    )
    return Nmpc(library, config, library_epoch=EPOCH)


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _gradient_body(body, r_b: np.ndarray) -> np.ndarray:
    """grad U in the body frame by complex step (exact to rounding), U in spherical form."""
    grad = np.zeros(3)
    h = 1e-20
    for i in range(3):
        q = r_b.astype(complex)
        q[i] += 1j * h
        x, y, z = q
        r = np.sqrt(x * x + y * y + z * z)
        s = z / r
        cos_2lambda = (x * x - y * y) / (x * x + y * y)
        p20, p22 = 0.5 * (3.0 * s * s - 1.0), 3.0 * (1.0 - s * s)
        u = body.mu / r * (1.0 + (body.equatorial_radius / r) ** 2 * (body.c20 * p20 + body.c22 * p22 * cos_2lambda))
        grad[i] = u.imag / h
    return grad


def truth_acceleration(body, t_lib: float, r_n: np.ndarray) -> np.ndarray:
    """The rotating degree-2 field at inertial r_n [m] and t_lib [s since the library epoch], m/s^2."""
    theta = body.rotation_angle0 + body.rotation_rate * t_lib
    return _rz(theta) @ _gradient_body(body, _rz(-theta) @ r_n)


def truth_propagation(body, x0: np.ndarray, t_lib0: float, thrust: np.ndarray) -> np.ndarray:
    """States (N+1, 6) under a piecewise-constant inertial thrust (N, 3), from t_lib0 [s since the epoch]."""
    states, x, t = [x0], np.asarray(x0, dtype=float), t_lib0
    for u in thrust:
        sol = solve_ivp(
            lambda tt, s, u=u: np.concatenate([s[3:], truth_acceleration(body, tt, s[:3]) + u]),
            (t, t + STEP),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-10,
        )
        x, t = sol.y[:, -1], t + STEP
        states.append(x)
    return np.array(states)


def circular_state(body, inclination: float = 1.2) -> np.ndarray:
    v = math.sqrt(body.mu / RADIUS)
    return np.array([RADIUS, 0.0, 0.0, 0.0, v * math.cos(inclination), v * math.sin(inclination)])


# --- NMPC -----------------------------------------------------------------------------------------------


def test_nmpc_prediction_follows_the_rotating_field_at_the_solve_time(nmpc, library, model, body):
    x0 = circular_state(body)
    truth = truth_propagation(body, x0, T_SOLVE - EPOCH, np.zeros((HORIZON, 3)))
    predicted = nmpc.predict(x0, np.zeros((HORIZON, 3)), model, t=T_SOLVE)
    error = np.abs(predicted - truth)[:, :3].max()
    # The RK4 truncation error of 3 substeps of 20 s (measured 9.5e-10 m over 20 min): with twice the substeps
    # the same rollout (the library's shooting function, uncompiled) is 2^4 closer or better.
    units = library.units
    fine = rk4_step_function(library, float(units.time_to_canonical(STEP)), 6).mapaccum(HORIZON)
    times = (T_SOLVE - EPOCH) + np.arange(HORIZON) * STEP
    xs = fine(
        units.state_to_canonical(x0),
        np.zeros((3, HORIZON)),
        np.repeat(model.coefficients[:, None], HORIZON, 1),
        times[None, :],
    )
    fine_error = np.abs(units.state_to_si(np.asarray(xs).T) - truth[1:])[:, :3].max()
    assert error < 1e-8
    assert fine_error < error / 8.0
    # A wrong time offset (the epoch ignored) misses the turning C22 by metres.
    wrong = nmpc.predict(x0, np.zeros((HORIZON, 3)), model, t=T_SOLVE - EPOCH)
    assert np.abs(wrong - truth)[:, :3].max() > 1.0
    with pytest.raises(TimeRequiredError):
        nmpc.predict(x0, np.zeros((HORIZON, 3)), model)


def test_nmpc_solves_on_the_rotating_field_and_the_time_is_a_runtime_parameter(nmpc, model, body):
    x0 = circular_state(body)
    reference = truth_propagation(body, x0, T_SOLVE - EPOCH, np.zeros((HORIZON, 3)))  # natural at T_SOLVE
    start = x0 + np.array([5.0, -3.0, 2.0, 1e-3, 0.0, 0.0])
    solver = nmpc.solver
    quarter = 0.25 * 2.0 * math.pi / body.rotation_rate
    plans = []
    for t in (T_SOLVE, T_SOLVE + quarter):
        nmpc.reset()
        solution = nmpc.solve(t, start, reference, model)
        assert not solution.fallback and solution.success
        # The plan's states are the field's own motion under the plan's thrust, at this solve's time.
        flown = truth_propagation(body, start, t - EPOCH, solution.plan_u_si)
        assert np.abs(flown - solution.plan_x_si)[:, :3].max() < 1e-5
        plans.append(solution.plan_u_si)
    # A quarter turn later the reference is no longer natural: the plan changes (by the thrust bound's order).
    assert np.abs(plans[1] - plans[0]).max() > 1e-6
    assert nmpc.solver is solver and nmpc.build_count == 1
    probe = NmpcProbe(nmpc)
    assert probe.problem.layout.timed and probe.inputs["p"].size == probe.problem.layout.n_p


def test_the_hcw_cost_to_go_needs_a_mean_motion_without_a_reference_orbit(nmpc, library):
    with pytest.raises(ValueError, match="mean_motion"):
        hcw_cost_to_go(library, nmpc.config, NmpcProbe(nmpc).problem.scaling)
    n = float(library.units.rate_to_canonical(math.sqrt(library.units.mu / RADIUS**3)))
    p = hcw_cost_to_go(library, nmpc.config, NmpcProbe(nmpc).problem.scaling, mean_motion=n)
    assert np.all(np.isfinite(p)) and np.all(np.linalg.eigvalsh(p) > 0.0)


def test_the_earth_problem_keeps_its_parameter_layout_and_signatures():
    library = default_library(EARTH.equatorial_radius + 250e3, 45.546e3)
    assert not library.time_dependent
    problem = build_ocp(library, NmpcConfig(horizon_steps=HORIZON, jit=False))
    n = HORIZON
    before_the_seam = 6 + 2 * 6 * (n + 1) + library.n_coefficients + 3 * 3 * n + 36  # 479
    assert problem.layout.n_p == before_the_seam == problem.nlp.nnz_in(1)
    assert problem.shooting.n_in() == 3 and problem.deviation_step.n_in() == 6
    assert rls_step_function(library, (0, 2)).n_in() == 9


# --- RSINDy ---------------------------------------------------------------------------------------------


def _samples(body, n: int = 600, seed: int = 3):
    """Random states on 35-45 km shells and sample times [s] over two rotations after the epoch."""
    rng = np.random.default_rng(seed)
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    r = directions * rng.uniform(35e3, 45e3, (n, 1))
    states = np.hstack([r, rng.normal(0.0, 3.0, (n, 3))])
    times = EPOCH + np.sort(rng.uniform(0.0, 4.0 * math.pi / body.rotation_rate, n))
    accel = np.array([truth_acceleration(body, t - EPOCH, x[:3]) for t, x in zip(times, states, strict=True)])
    return states, accel, times


def _estimator(library, model):
    prior = model.with_coefficients(model.coefficients * np.array([1.0, 0.95, 1.1]))  # C20 -5 %, C22 +10 %
    config = RlsConfig(forgetting_factor=1.0, measurement_sigma=1e-10, gate_probability=None)
    return RecursiveSindy.from_prior_sigma(prior, {"gravity": 1e-3, "c20": 1e-2, "c22": 1e-2}, config, EPOCH)


def test_rsindy_recovers_the_rotating_c22_from_timed_samples(library, model, body):
    states, accel, times = _samples(body)
    right, wrong = _estimator(library, model), _estimator(library, model)
    for x, a, t in zip(states, accel, times, strict=True):
        assert right.update(x, a, t)
        wrong.update(x, a, EPOCH)  # every sample at the epoch: the body never turns
    truth = model.coefficients
    np.testing.assert_allclose(right.coefficients, truth, rtol=1e-9)  # measured 1e-12
    assert abs(wrong.coefficients[2] / truth[2] - 1.0) > 0.5  # measured -99 %: C22 averages out
    with pytest.raises(TimeRequiredError):
        right.update(states[0], accel[0])


def test_the_supervisor_feeds_rsindy_the_sample_times(library, model, body):
    states, accel, times = _samples(body, n=300)
    rsindy = _estimator(library, model)
    supervisor = UpdateSupervisor(SupervisorConfig(stability_window=50, comparison_window=50), rsindy)
    decisions = [supervisor.step(t, x, a, 0.0, model) for x, a, t in zip(states, accel, times, strict=True)]
    np.testing.assert_allclose(rsindy.coefficients, model.coefficients, rtol=1e-6)
    # The supervisor's gap uses the fields RSINDy evaluated at the sample times: the true model (deployed here)
    # fits them at every check (NaN until the candidate is stable and the window full).
    errors = np.array([d.deployed_error for d in decisions])
    checked = errors[np.isfinite(errors)]
    assert checked.size > 0 and checked.max() < 1e-12


# --- guidance -------------------------------------------------------------------------------------------


def test_the_guidance_evaluates_the_rotating_gradient_at_the_node_times(library, model, body):
    from controllers.guidance.guidance import gravity_gradient_rtn

    states = truth_propagation(body, circular_state(body), 0.0, np.zeros((3, 3)))
    times = T_SOLVE - EPOCH + np.arange(len(states)) * STEP
    with pytest.raises(TimeRequiredError):
        gravity_gradient_rtn(library, model.coefficients, states)
    now = gravity_gradient_rtn(library, model.coefficients, states, times)
    later = gravity_gradient_rtn(library, model.coefficients, states, times + 0.25 * 2.0 * math.pi / body.rotation_rate)
    # C22's gradient, 3 C22 (R/r)^2 ~ 8 % of the point mass's, flips sign over a quarter turn.
    assert np.abs(later - now).max() > 0.05 * np.abs(now).max()
