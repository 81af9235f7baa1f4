"""Navigation filter: consistency against the truth FMU, robustness (outliers, NaN, outage, divergence),
process noise, thrust input and force-model switching.

Two truths: the OrbitTruth FMU (degree-8 gravity + drag, richer than the filter's two-body + J2 model, so
the DMC states have about 1e-4 m/s^2 per axis to pick up) for consistency and robustness, and a SciPy
two-body + J2 integration (the filter's own model, with a known thrust arc) for the filter mechanics.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from scipy.integrate import solve_ivp
from scipy.stats import chi2

from benchmarks.navigation_accuracy import (
    ORBIT_PERIOD_250KM,
    fmu_truth,
    orbit_averaged_along_track_rms,
    run_filter,
    sensor_config,
)
from controllers.kernel.frames import rtn_basis
from controllers.kernel.integrators import rk4_step
from controllers.kernel.library import SindyModel
from controllers.kernel.orbits import circular_state
from controllers.kernel.periodic import periodic_harmonics
from controllers.navigation import (
    EMPIRICAL_MODELS,
    NavigationCompilationWarning,
    NavigationConfig,
    NavigationDivergenceWarning,
    NavigationError,
    NavigationFilter,
    dmc_bias_process_noise,
    dmc_process_noise,
    two_body_j2_model,
)
from controllers.navigation.compiled import clear_function_cache
from cosim.world.sensor import GnssFix, GnssSensor, SensorConfig

FIX_INTERVAL = 10.0
MONTE_CARLO_RUNS = 8


@pytest.fixture(scope="module")
def fmu_truth_two_orbits(truth_fmu3):
    """Two orbits (about 3 h) at 250 km, 51.6 deg, degree-8 gravity and drag, sampled every 10 s."""
    return fmu_truth(truth_fmu3, duration=2.0 * ORBIT_PERIOD_250KM, fix_interval=FIX_INTERVAL)


@pytest.fixture(scope="module")
def two_body_j2_truth():
    """One orbit (5,400 s) at 250 km, 51.6 deg, two-body + J2 with a 2e-5 m/s^2 along-track thrust after 1 h."""
    model = two_body_j2_model()
    thrust = 2e-5

    def thrust_acceleration(t, v):
        return thrust * v / np.linalg.norm(v) if t >= 3600.0 else np.zeros(3)

    def rhs(t, y):
        a = model.predict_si(y[None, :])[0]
        return np.concatenate([y[3:], a + thrust_acceleration(t, y[3:])])

    t = np.arange(0.0, 5400.0 + 1e-9, FIX_INTERVAL)
    y0 = circular_state(250e3, inclination_deg=51.6)
    # The thrust switches on exactly at a fix epoch; integrate the two pieces separately.
    parts = []
    for lo, hi in ((0.0, 3600.0), (3600.0, t[-1])):
        ts = t[(t >= lo) & (t <= hi)]
        sol = solve_ivp(rhs, (lo, hi), y0, t_eval=ts, method="DOP853", rtol=1e-12, atol=1e-7, first_step=1.0)
        parts.append(sol.y.T if not parts else sol.y.T[1:])
        y0 = sol.y[:, -1]
    x = np.vstack(parts)
    u = np.array([thrust_acceleration(tk, vk) for tk, vk in zip(t, x[:, 3:], strict=True)])
    return t, x, u


def _run(nav: NavigationFilter, sensor: GnssSensor, t, x, u=None, fixes=None):
    """Run the filter over the truth; u[k] is the thrust applied over (t[k-1], t[k]]."""
    estimates = []
    for k, (tk, xk) in enumerate(zip(t, x, strict=True)):
        fix = fixes[k] if fixes is not None else sensor.measure(tk, xk[:3], xk[3:])
        estimates.append(nav.step(fix, None if u is None else u[k]))
    return estimates


def _position_errors(estimates, x):
    return np.array([np.linalg.norm(e.x[:3] - xk[:3]) for e, xk in zip(estimates, x, strict=True)])


# --- consistency against the truth FMU ------------------------------------------------------------------
@pytest.mark.parametrize("position_sigma", [0.1, 1.0, 10.0])
def test_consistent_against_truth_fmu_with_one_tuning(fmu_truth_two_orbits, position_sigma):
    """Default tuning, 8 noise seeds, sigma_v = sigma_r / 100 s: NEES and NIS inside their 95 % bounds.

    Bounds: the run-averaged NEES (NIS) at one epoch is chi2(6 M) / M for a consistent filter; its time
    average is checked against the same bounds (conservative for the time average, since errors are
    correlated in time), and the run-averaged NIS must sit inside them at >= 90 % of the epochs (95 %
    expected for white innovations).
    """
    truth = fmu_truth_two_orbits
    m = MONTE_CARLO_RUNS
    runs = [run_filter(truth, GnssSensor(sensor_config(position_sigma), seed=1000 + i)) for i in range(m)]
    lo, hi = chi2.ppf([0.025, 0.975], 6 * m) / m
    nees = np.mean([r.nees for r in runs], axis=0)
    nis = np.nanmean([r.nis for r in runs], axis=0)
    assert lo < nees.mean() < hi, f"mean NEES {nees.mean():.2f} outside [{lo:.2f}, {hi:.2f}]"
    assert lo < nis.mean() < hi, f"mean NIS {nis.mean():.2f} outside [{lo:.2f}, {hi:.2f}]"
    assert np.mean((nis > lo) & (nis < hi)) >= 0.90
    # Accuracy: better than a single fix (sigma_r sqrt(3) in 3D), and a_natural closer to the truth than the
    # navigation force model alone, i.e. the DMC states do real work.
    r_rms = np.sqrt(np.mean([np.sum(r.position_error**2, axis=1) for r in runs]))
    assert r_rms < math.sqrt(3.0) * position_sigma
    idx = np.searchsorted(truth.t, runs[0].t)
    missed = truth.a_natural[idx] - two_body_j2_model().predict_si(truth.x[idx])
    a_rms = np.sqrt(np.mean([np.sum(r.acceleration_error**2, axis=1) for r in runs]))
    if position_sigma < 10.0:
        assert a_rms < np.sqrt(np.mean(np.sum(missed**2, axis=1)))
    else:
        # At 10 m the instantaneous estimate is about as good as the force model alone (the random walk:
        # 1 % worse over these 2 orbits, the one-orbit Gauss-Markov model 1 % better); what the DMC states do
        # there is remove the orbit-mean part (drag) that identification regresses on.
        along = [orbit_averaged_along_track_rms(truth, r.t, r.acceleration_error) for r in runs]
        assert np.mean(along) < 0.5 * orbit_averaged_along_track_rms(truth, runs[0].t, missed)


def test_outlier_nan_and_outage_against_truth_fmu(fmu_truth_two_orbits):
    """A 1 km outlier, NaN fixes and a 10-minute outage on the FMU truth: no exception, outlier rejected,
    outage bridged within the filter's own 3-sigma, and back to normal accuracy within 2 minutes."""
    truth = fmu_truth_two_orbits
    t, x = truth.t, truth.x
    sensor = GnssSensor(SensorConfig(scheduled_gaps=((4800.0, 5400.0),)), seed=31)
    fixes = [sensor.measure(tk, xk[:3], xk[3:]) for tk, xk in zip(t, x, strict=True)]
    for k in np.searchsorted(t, [3000.0, 3600.0, 3610.0]):
        fixes[k] = GnssFix(fixes[k].t, np.full(6, np.nan), fixes[k].sigma)
    k_outlier = int(np.searchsorted(t, 4000.0))
    fixes[k_outlier] = GnssFix(
        fixes[k_outlier].t, fixes[k_outlier].z + np.r_[0.0, 0.0, 1000.0, 0, 0, 0], fixes[k_outlier].sigma
    )
    nav = NavigationFilter()
    estimates = _run(nav, sensor, t, x, fixes=fixes)
    err = _position_errors(estimates, x)
    normal = np.percentile(err[(t > 1800.0) & (t < 2900.0)], 99)

    assert nav.counters.rejected == 1 and not estimates[k_outlier].accepted
    assert err[k_outlier] < normal
    gap = (t >= 4800.0) & (t <= 5400.0)
    assert nav.counters.missing == gap.sum() + 3
    k_end = int(np.flatnonzero(gap)[-1])
    # Missed acceleration ~1e-4 m/s^2 over 600 s drifts the prediction by metres to tens of metres...
    assert err[k_end] < 3.0 * math.sqrt(np.trace(estimates[k_end].P[:3, :3]))
    # ...the first fix after the outage is accepted (not gated) and accuracy is back within 2 minutes.
    assert estimates[k_end + 1].accepted
    assert err[k_end + 13 : k_end + 100].max() < normal * 1.5


# --- configuration and process noise -------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("unmodelled_acceleration_sigma", 0.0),
        ("unmodelled_correlation_time", -1.0),
        ("time_constant", math.inf),
        ("dmc_frame", "body"),
        ("gate_probability", 1.0),
        ("max_consecutive_rejections", 0),
        ("max_integration_step", math.nan),
        ("empirical_model", "first-order"),
        ("bias_change_time", 0.0),
        ("initial_bias_sigma", -1e-5),
        ("periodic_harmonics", 5),
        ("periodic_harmonics", -1),
        ("periodic_phase", "mean-anomaly"),
        ("position_restart_fixes", 2),
        ("position_restart_fixes", 11),
        ("periodic_change_sigma", 0.0),
        ("periodic_change_time", -1.0),
        ("periodic_initial_sigma", math.inf),
    ],
)
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        NavigationConfig(**{field: value})


def test_process_noise_matches_the_analytic_dmc_formulas():
    """Van Loan's Q against the closed form of Tapley, Schutz & Born (2004), eq. 4.9.51 (one axis)."""
    dt, tau, q = 10.0, 450.0, 2.0 * (6e-5) ** 2 / 450.0
    b = 1.0 / tau
    e1, e2 = math.exp(-b * dt), math.exp(-2.0 * b * dt)
    expected = np.empty((3, 3))
    expected[0, 0] = q * (dt**3 / (3 * b**2) - dt**2 / b**3 + dt / b**4 * (1 - 2 * e1) + (1 - e2) / (2 * b**5))
    expected[0, 1] = q * (dt**2 / (2 * b**2) - dt / b**3 * (1 - e1) + (1 - e1) / b**4 - (1 - e2) / (2 * b**4))
    expected[0, 2] = q * ((1 - e2) / (2 * b**3) - dt / b**2 * e1)
    expected[1, 1] = q * (dt / b**2 - 2 / b**3 * (1 - e1) + (1 - e2) / (2 * b**3))
    expected[1, 2] = q * ((1 + e2) / (2 * b**2) - e1 / b**2)
    expected[2, 2] = q / (2 * b) * (1 - e2)
    expected = np.triu(expected) + np.triu(expected, 1).T
    np.testing.assert_allclose(dmc_process_noise(dt, tau, q), expected, rtol=1e-6)


def test_random_walk_model_takes_no_time_constant():
    with pytest.raises(ValueError, match="time_constant"):
        NavigationConfig(empirical_model="random-walk", time_constant=5400.0)
    assert NavigationConfig().gauss_markov_time_constant == math.inf
    assert NavigationConfig(empirical_model="gauss-markov").gauss_markov_time_constant == 5400.0
    assert NavigationConfig(empirical_model="bias+gauss-markov", unmodelled_correlation_time=450.0).n_states == 12


def test_bias_and_random_walk_process_noise_match_the_closed_forms():
    """The random walk (tau = inf) of :func:`dmc_process_noise` and the bias block of
    :func:`dmc_bias_process_noise` against the closed form of white noise through three integrators, and the
    Gauss-Markov block of the latter against :func:`dmc_process_noise`."""
    dt, q, tau = 10.0, 3e-13, 450.0
    walk = q * np.array(
        [[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]]
    )
    np.testing.assert_allclose(dmc_process_noise(dt, math.inf, q), walk, rtol=1e-9)
    q4 = dmc_bias_process_noise(dt, tau, 0.0, q)
    np.testing.assert_allclose(q4[np.ix_([0, 1, 3], [0, 1, 3])], walk, rtol=1e-9)
    np.testing.assert_allclose(q4[2], 0.0, rtol=0, atol=1e-12 * walk.max())
    q4 = dmc_bias_process_noise(dt, tau, q, 0.0)
    np.testing.assert_allclose(q4[:3, :3], dmc_process_noise(dt, tau, q), rtol=1e-9)
    np.testing.assert_allclose(q4[3], 0.0, rtol=0, atol=1e-12 * walk.max())


def test_two_body_j2_model_has_theoretical_coefficients():
    model = two_body_j2_model()
    assert model.coefficient("gravity") == -1.0
    assert model.coefficient("j2") == pytest.approx(1.6239e-3, rel=1e-4)
    assert list(model.library.term_names[i] for i in np.flatnonzero(model.active)) == ["gravity", "j2"]


# --- nominal behaviour on a perfect force model --------------------------------------------------------
def test_known_thrust_is_not_absorbed_by_the_empirical_acceleration(two_body_j2_truth):
    t, x, u = two_body_j2_truth
    with_input = _run(NavigationFilter(), GnssSensor(SensorConfig(), seed=11), t, x, u)
    without_input = _run(NavigationFilter(), GnssSensor(SensorConfig(), seed=11), t, x, None)
    burn = t > 4500.0  # 15 min into the burn, after the DMC state has settled
    along = u[burn] / np.linalg.norm(u[burn], axis=1, keepdims=True)
    w_with = np.mean([e.empirical_acceleration @ d for e, d in zip(np.array(with_input)[burn], along, strict=True)])
    w_without = np.mean(
        [e.empirical_acceleration @ d for e, d in zip(np.array(without_input)[burn], along, strict=True)]
    )
    # Thrust fed in: the DMC sees nothing (|w| << 2e-5). Thrust not fed in: DMC absorbs most of the 2e-5.
    assert abs(w_with) < 4e-6
    assert w_without == pytest.approx(2e-5, abs=6e-6)
    # a_natural excludes the thrust when it is known: no along-track bias, and errors within P_a.
    a_truth = two_body_j2_model().predict_si(x[burn])
    estimates = np.array(with_input)[burn]
    a_err = np.array([e.a_natural for e in estimates]) - a_truth
    assert abs(np.mean(np.sum(a_err * along, axis=1))) < 4e-6
    nees_a = np.mean([ea @ np.linalg.solve(e.P_a, ea) for ea, e in zip(a_err, estimates, strict=True)])
    assert 0.3 < nees_a < 3.0 * 1.3


def test_perfect_model_estimates_are_accurate_and_consistent(two_body_j2_truth):
    t, x, u = two_body_j2_truth
    estimates = _run(NavigationFilter(), GnssSensor(SensorConfig(), seed=5), t, x, u)
    settled = t > 1200.0
    err = np.array([e.x - xk for e, xk in zip(estimates, x, strict=True)])[settled]
    nees = np.array([ek @ np.linalg.solve(e.P, ek) for ek, e in zip(err, np.array(estimates)[settled], strict=True)])
    # With 1 m / 1 cm/s fixes every 10 s, the filter smooths position to well below the 1.7 m 3D fix noise.
    assert np.sqrt(np.mean(np.sum(err[:, :3] ** 2, axis=1))) < 1.0
    assert np.sqrt(np.mean(np.sum(err[:, 3:] ** 2, axis=1))) < 0.01
    # The DMC tuning expects up to 6e-5 m/s^2 of missing acceleration; with none missing it is conservative.
    assert 1.0 < nees.mean() < 6.0 * 1.1


# --- the compiled prediction and update against their definitions ------------------------------------
def _settled_filter(two_body_j2_truth, n_fixes=40, config=None):
    """A filter after ``n_fixes`` fixes (a realistic, non-diagonal P), recording its history, its sensor, and
    the truth."""
    t, x, u = two_body_j2_truth
    nav, sensor = NavigationFilter(config or NavigationConfig()), GnssSensor(SensorConfig(), seed=6)
    history = nav.record_history()
    _run(nav, sensor, t[:n_fixes], x[:n_fixes], u[:n_fixes])
    return nav, sensor, history, (t, x, u)


@pytest.mark.parametrize("empirical_model", EMPIRICAL_MODELS)
def test_prediction_is_an_rk4_step_with_its_stm_and_covariance(two_body_j2_truth, empirical_model):
    """One compiled call gives x = RK4 step of the DMC dynamics, F = its STM and P = F P F^T + Q: the
    filter's record of one step (the posterior before it, the prior after it and the step's transition
    matrix) against the dynamics written here in NumPy."""
    config = NavigationConfig(empirical_model=empirical_model)
    nav, sensor, history, (t, x, u) = _settled_filter(two_body_j2_truth, config=config)
    k = 40
    s0, p0 = history.x[-1], history.p[-1]  # the posterior at t[k - 1], scaled
    n = s0.size
    assert n == config.n_states == (12 if empirical_model == "bias+gauss-markov" else 9)
    h = t[k] - t[k - 1]
    assert h == config.max_integration_step  # one RK4 step
    nav.step(sensor.measure(t[k], x[k, :3], x[k, 3:]), u[k])
    assert history.linked[-1]
    s1, p1, f = history.x_prior[-1], history.p_prior[-1], history.transition[-1]
    scale, tau = nav.state_scale, config.gauss_markov_time_constant
    model = nav.force_model

    def rate(s):  # the DMC dynamics in NumPy, on the scaled state (RTN empirical acceleration w (+ bias b))
        y = s * scale
        w = y[6:9] + (y[9:12] if n == 12 else 0.0)
        a = model.predict_si(y[None, :6])[0] + rtn_basis(y[:3], y[3:6]).T @ w + u[k]
        return np.concatenate([y[3:6], a, -y[6:9] / tau, np.zeros(n - 9)]) / scale

    np.testing.assert_allclose(s1, rk4_step(rate, s0, h), rtol=1e-13, atol=1e-9)
    # Q's per-axis blocks act on (M^T r, M^T v, w) with w in RTN: T = diag(M, M, I) maps them to ECI, with
    # M = [R T N] at the start of the step (the noise driving radial w enters r and v radially).
    y0 = s0 * scale
    frame = np.eye(n)
    frame[0:3, 0:3] = frame[3:6, 3:6] = rtn_basis(y0[:3], y0[3:6]).T
    q = nav.process_noise(h)
    tau_q, psd = config.gauss_markov_time_constant, config.process_noise_psd
    block = (
        dmc_bias_process_noise(h, tau_q, psd, config.bias_process_noise_psd)
        if config.has_bias
        else dmc_process_noise(h, tau_q, psd)
    )
    for axis in range(3):  # Q: the per-axis DMC block on the [r, v, w(, b)] of each axis, nothing across axes
        idx = np.arange(axis, n, 3)
        np.testing.assert_allclose(q[np.ix_(idx, idx)] * np.outer(scale[idx], scale[idx]), block, rtol=1e-12)
        others = np.setdiff1d(np.arange(n), idx)
        assert not q[np.ix_(idx, others)].any()
    expected_p = f @ p0 @ f.T + frame @ q @ frame.T
    np.testing.assert_allclose(p1, expected_p, rtol=0, atol=1e-13 * np.abs(expected_p).max())
    # F is the STM of the step (not its transpose): central differences of the compiled step itself, with
    # steps of one internal unit (1 m, 1 mm/s, 1 um/s^2), each from a filter set to the perturbed state.
    columns = []
    for i in range(n):
        ds = np.zeros(n)
        ds[i] = 1.0
        ends = []
        for sign in (1.0, -1.0):
            probe = NavigationFilter(config)
            probe.initialize_from_prior(t[k - 1], y0[:6], np.eye(6))
            probe.inject_scaled_state(s0 + sign * ds, p0)
            probe.predict(t[k], u[k])
            ends.append(probe.scaled_state)
        columns.append((ends[0] - ends[1]) / (2.0 * ds[i]))
    np.testing.assert_allclose(f, np.array(columns).T, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("measured", [None, (0, 1, 2), (0, 2, 3, 5), (4,)])
def test_measurement_update_is_filterpys_joseph_update(two_body_j2_truth, measured):
    """The compiled update (complete or partial fix) against filterpy's own ExtendedKalmanFilter.update with
    H = the selected rows of the identity, and its NIS against y^T S^-1 y by a linear solve: from the
    filter's recorded prior at the fix to its recorded posterior."""
    nav, sensor, history, (t, x, u) = _settled_filter(two_body_j2_truth)
    k = 40
    fix = sensor.measure(t[k], x[k, :3], x[k, 3:])
    mask = None if measured is None else np.isin(np.arange(6), measured)
    z_si = fix.z if mask is None else np.where(mask, fix.z, np.nan)
    idx = np.arange(6) if mask is None else np.flatnonzero(mask)
    estimate = nav.step(GnssFix(fix.t, z_si, fix.sigma), u[k])
    assert estimate.accepted and estimate.measured_components == idx.size
    x_prior, p_prior = history.x_prior[-1], history.p_prior[-1]
    scale = nav.state_scale
    floor = np.repeat(NavigationConfig().measurement_sigma_floor, 3)
    r = (np.maximum(fix.sigma, floor) / scale[:6]) ** 2  # R: the receiver's sigmas, floored, in scaled units
    n = x_prior.size
    reference = ExtendedKalmanFilter(dim_x=n, dim_z=idx.size)
    reference.x, reference.P = x_prior.copy(), p_prior.copy()
    h, z, r_matrix = np.eye(n)[idx], z_si[idx] / scale[idx], np.diag(r[idx])
    y = z - x_prior[idx]
    nis_expected = y @ np.linalg.solve(p_prior[np.ix_(idx, idx)] + r_matrix, y)
    reference.update(z, HJacobian=lambda _x: h, Hx=lambda s: h @ s, R=r_matrix)

    assert estimate.nis == pytest.approx(nis_expected, rel=1e-12)
    np.testing.assert_allclose(history.x[-1], reference.x, rtol=1e-14, atol=1e-12)
    # The filter then symmetrises P (P + P^T) / 2: a round-off change, far inside this tolerance.
    np.testing.assert_allclose(history.p[-1], reference.P, rtol=0, atol=1e-13 * np.abs(reference.P).max())


def test_without_a_compiler_the_same_functions_run_uncompiled(two_body_j2_truth, monkeypatch, tmp_path):
    t, x, u = two_body_j2_truth
    n = 120
    compiled = _run(NavigationFilter(), GnssSensor(SensorConfig(), seed=9), t[:n], x[:n], u[:n])
    clear_function_cache()
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # no C compiler to be found
    try:
        with pytest.warns(NavigationCompilationWarning, match="uncompiled"):
            nav = NavigationFilter()
        uncompiled = _run(nav, GnssSensor(SensorConfig(), seed=9), t[:n], x[:n], u[:n])
    finally:
        clear_function_cache()  # no uncompiled functions left for later tests
    for a, b in zip(compiled, uncompiled, strict=True):
        np.testing.assert_allclose(b.x, a.x, rtol=1e-14)
        np.testing.assert_allclose(b.P_full, a.P_full, rtol=0, atol=1e-13 * np.abs(a.P_full).max())
        np.testing.assert_allclose(b.a_natural, a.a_natural, rtol=1e-13)
        np.testing.assert_allclose(b.P_a, a.P_a, rtol=0, atol=1e-13 * np.abs(a.P_a).max())
        assert b.nis == pytest.approx(a.nis, rel=1e-12, nan_ok=True)


def test_filters_sharing_the_compiled_functions_do_not_interfere(two_body_j2_truth):
    """Each filter binds its own buffers to the shared functions: interleaved steps give the same estimates
    as filters run one after the other."""
    t, x, u = two_body_j2_truth
    n = 60
    alone = [_run(NavigationFilter(), GnssSensor(SensorConfig(), seed=s), t[:n], x[:n], u[:n]) for s in (12, 13)]
    navs, sensors = [NavigationFilter(), NavigationFilter()], [GnssSensor(SensorConfig(), seed=s) for s in (12, 13)]
    for k in range(n):
        for nav, sensor, expected in zip(navs, sensors, alone, strict=True):
            estimate = nav.step(sensor.measure(t[k], x[k, :3], x[k, 3:]), u[k])
            np.testing.assert_array_equal(estimate.x, expected[k].x)
            np.testing.assert_array_equal(estimate.P_full, expected[k].P_full)
            np.testing.assert_array_equal(estimate.P_a, expected[k].P_a)


# --- robustness ---------------------------------------------------------------------------------------
def test_outlier_nan_and_outage_are_rejected_or_bridged(two_body_j2_truth):
    t, x, u = two_body_j2_truth
    sensor = GnssSensor(SensorConfig(scheduled_gaps=((2400.0, 3000.0),)), seed=21)
    fixes = [sensor.measure(tk, xk[:3], xk[3:]) for tk, xk in zip(t, x, strict=True)]
    k_outlier = int(np.searchsorted(t, 1500.0))
    jump = np.array([600.0, -500.0, 624.5])  # |jump| = 1 km
    fixes[k_outlier] = GnssFix(fixes[k_outlier].t, fixes[k_outlier].z + np.r_[jump, 0, 0, 0], fixes[k_outlier].sigma)
    k_nan = int(np.searchsorted(t, 1800.0))
    fixes[k_nan] = GnssFix(fixes[k_nan].t, np.full(6, np.nan), fixes[k_nan].sigma)
    k_partial = k_nan + 3
    fixes[k_partial] = GnssFix(
        fixes[k_partial].t, np.r_[fixes[k_partial].z[:3], np.full(3, np.nan)], fixes[k_partial].sigma
    )

    nav = NavigationFilter()
    estimates = _run(nav, sensor, t, x, u, fixes)
    err = _position_errors(estimates, x)

    assert nav.counters.rejected == 1 and not estimates[k_outlier].accepted
    assert [ev.kind for ev in estimates[k_outlier].events] == ["outlier_rejected"]
    assert err[k_outlier] < 3.0  # the 1 km jump never reached the state
    assert estimates[k_nan].measured_components == 0 and math.isnan(estimates[k_nan].nis)
    assert estimates[k_partial].accepted and estimates[k_partial].measured_components == 3
    gap = (t >= 2400.0) & (t <= 3000.0)
    assert nav.counters.missing == gap.sum() + 1
    # 10-min outage on a perfect model: the prediction drifts by at most a few metres, the covariance knows it,
    # and the first fixes after the outage pull it back within 60 s.
    k_end = int(np.flatnonzero(gap)[-1])
    p_end = estimates[k_end].P[:3, :3]
    assert err[k_end] < 3.0 * math.sqrt(np.trace(p_end))
    after = (t > 3060.0) & (t < 3600.0)
    assert err[after].max() < 2.5


def test_wrong_initialisation_triggers_divergence_reset_and_recovery(two_body_j2_truth):
    """The first fix is a 1 km outlier, so the filter starts 1 km off and gates out every good fix after it:
    at the ``max_consecutive_rejections``-th it declares divergence. It does not restart from that gated-out
    fix alone (it might be the outlier): the next fix must agree with it, and the filter restarts from that."""
    t, x, u = two_body_j2_truth
    sensor = GnssSensor(SensorConfig(), seed=8)
    fixes = [sensor.measure(tk, xk[:3], xk[3:]) for tk, xk in zip(t, x, strict=True)]
    fixes[0] = GnssFix(fixes[0].t, fixes[0].z + np.r_[0.0, 1000.0, 0.0, 0.0, 0.0, 0.0], fixes[0].sigma)
    nav = NavigationFilter()
    with pytest.warns(NavigationDivergenceWarning, match="diverged"):
        estimates = _run(nav, sensor, t, x, u, fixes)
    kinds = [ev.kind for e in estimates for ev in e.events]
    n_gate = NavigationConfig().max_consecutive_rejections
    assert kinds.count("divergence_reset") == 1 and nav.counters.resets == 1
    assert kinds.count("initialized") == 2
    assert nav.counters.rejected == n_gate
    assert [ev.kind for ev in estimates[n_gate].events] == ["outlier_rejected", "divergence_reset"]
    assert not estimates[n_gate].initialized  # one epoch without an estimate, rather than trust a refused fix
    assert [ev.kind for ev in estimates[n_gate + 1].events] == ["initialized"]
    assert all(e.initialized for i, e in enumerate(estimates) if i != n_gate)
    err = _position_errors(estimates, x)
    assert err[1:n_gate].min() > 900.0  # stuck on the outlier until the reset...
    assert err[n_gate + 1] < 5.0  # ...then restarted from two good fixes that agree (1 m per axis)
    assert err[n_gate + 12 :].max() < 3.0  # and tracking normally within 2 minutes


@pytest.mark.parametrize("offset", [1e9, 1e300])
def test_wild_fixes_never_become_the_estimate(two_body_j2_truth, offset):
    """A run of huge outliers (1e9 m, or 1e300 m whose NIS overflows) is gated out, declares divergence, and
    is never taken as a starting point: the estimate stays near the truth or undefined, never at the outlier."""
    t, x, u = two_body_j2_truth
    sensor = GnssSensor(SensorConfig(), seed=4)
    fixes = [sensor.measure(tk, xk[:3], xk[3:]) for tk, xk in zip(t, x, strict=True)]
    for k in range(20, 40):
        fixes[k] = GnssFix(fixes[k].t, fixes[k].z + np.r_[offset, 0.0, 0.0, 0.0, 0.0, 0.0], fixes[k].sigma)
    nav = NavigationFilter()
    with pytest.warns(NavigationDivergenceWarning):
        estimates = _run(nav, sensor, t, x, u, fixes)
    err = _position_errors(estimates, x)
    finite = err[np.isfinite(err)]
    assert finite.max() < 1e3, "an outlier became the estimate"
    assert nav.counters.refused_initializations > 0
    assert estimates[-1].initialized and err[-1] < 3.0  # and it recovers on the good fixes that follow


def test_broken_covariance_is_repaired_and_reported(two_body_j2_truth):
    t, x, u = two_body_j2_truth
    sensor = GnssSensor(SensorConfig(), seed=3)
    nav = NavigationFilter()
    _run(nav, sensor, t[:20], x[:20], u[:20])
    # Fault injection: corrupt the internal covariance the way round-off or a bad Q would (negative eigenvalue).
    p = nav.scaled_covariance
    p[0, 1] += 5.0
    p[2, 2] = -1.0
    nav.inject_scaled_state(p=p)
    estimate = nav.step(sensor.measure(t[20], x[20, :3], x[20, 3:]), u[20])
    assert "covariance_repaired" in [ev.kind for ev in estimate.events]
    assert nav.counters.covariance_repairs >= 1
    assert np.all(np.linalg.eigvalsh(estimate.P_full) > 0.0)
    np.testing.assert_allclose(estimate.P_full, estimate.P_full.T, rtol=0, atol=1e-12)
    later = _run(nav, sensor, t[21:120], x[21:120], u[21:120])
    assert _position_errors(later[-10:], x[110:120]).max() < 3.0


def test_missing_fixes_before_initialisation_and_time_order():
    nav = NavigationFilter()
    empty = nav.step(GnssFix(0.0, np.full(6, np.nan), np.ones(6)))
    assert not empty.initialized and np.all(np.isnan(empty.x))
    r, v = circular_state(250e3)[:3], circular_state(250e3)[3:]
    first = nav.step(GnssFix(10.0, np.r_[r, v], SensorConfig().sigma))
    assert first.initialized and first.accepted and first.events[0].kind == "initialized"
    with pytest.raises(NavigationError, match="backwards"):
        nav.predict(5.0)


@pytest.mark.parametrize("empirical_model", ["random-walk", "bias+gauss-markov"])
def test_set_force_model_keeps_the_natural_acceleration_continuous(two_body_j2_truth, empirical_model):
    t, x, u = two_body_j2_truth
    nav = NavigationFilter(NavigationConfig(empirical_model=empirical_model))
    before = _run(nav, GnssSensor(SensorConfig(), seed=4), t[:60], x[:60], u[:60])[-1]
    base = two_body_j2_model()
    with_drag = SindyModel.from_terms(
        base.library, {"gravity": -1.0, "j2": base.coefficient("j2"), "drag": -2e-3}, label="identified"
    )
    nav.set_force_model(with_drag)
    after = nav.current_estimate()  # same epoch, no new data
    np.testing.assert_allclose(after.a_natural, before.a_natural, rtol=0, atol=1e-12)
    drag_si = with_drag.predict_si(before.x[None, :])[0] - base.predict_si(before.x[None, :])[0]
    np.testing.assert_allclose(after.empirical_acceleration, before.empirical_acceleration - drag_si, atol=1e-12)
    assert after.events[0].kind == "force_model_changed" and "identified" in after.events[0].message
    assert nav.force_model is with_drag


# --- the empirical acceleration: no shrinking of a constant force, a consistent P_a ---------------------
def _truth_with_rtn_acceleration(duration, acceleration_rtn):
    """Two-body + J2 at 250 km, 51.6 deg, plus an acceleration given in RTN: ``acceleration_rtn(t)`` (3,)."""
    model = two_body_j2_model()

    def rhs(t, y):
        return np.concatenate(
            [y[3:], model.predict_si(y[None, :])[0] + rtn_basis(y[:3], y[3:]).T @ acceleration_rtn(t)]
        )

    t = np.arange(0.0, duration + 1e-9, FIX_INTERVAL)
    y0 = circular_state(250e3, inclination_deg=51.6)
    sol = solve_ivp(rhs, (0.0, t[-1]), y0, t_eval=t, method="DOP853", rtol=1e-11, atol=1e-6, first_step=1.0)
    x = sol.y.T
    a_natural = np.array(
        [
            model.predict_si(xk[None, :])[0] + rtn_basis(xk[:3], xk[3:]).T @ acceleration_rtn(tk)
            for tk, xk in zip(t, x, strict=True)
        ]
    )
    return t, x, a_natural


# The shipped VLEO tuning's correlation time; sigma_m the size of the force the model misses (the rule).
_CONSTANT_FORCE = 5e-6  # m/s^2 along track: drag at 250 km for a dense spacecraft
_CONSTANT_FORCE_CONFIG = NavigationConfig(
    unmodelled_acceleration_sigma=_CONSTANT_FORCE, unmodelled_correlation_time=2700.0
)


@pytest.fixture(scope="module")
def constant_force_truth():
    """24 h of two-body + J2 with a constant 5e-6 m/s^2 along-track force the filter's model lacks."""
    return _truth_with_rtn_acceleration(86400.0, lambda _t: np.array([0.0, _CONSTANT_FORCE, 0.0]))


@pytest.mark.slow
def test_a_constant_force_is_recovered_without_shrinking(constant_force_truth):
    """1 m / 1 cm/s fixes every 10 s: the mean along-track a_natural error over the last 12 h, averaged over
    8 seeds (the noise of one 12-h mean is about 1 % of the force), is below 1 % of the force. The
    Gauss-Markov model (tau = one orbit) shrinks the same force by several per cent, which the test sees."""
    t, x, a_natural = constant_force_truth
    last = t >= 43200.0
    along = rtn_basis(x[last, :3], x[last, 3:])[:, 1, :]

    def relative_bias(empirical_model: str) -> float:
        config = dataclasses.replace(_CONSTANT_FORCE_CONFIG, empirical_model=empirical_model)
        means = []
        for seed in range(1, 9):
            estimates = _run(NavigationFilter(config), GnssSensor(SensorConfig(), seed=seed), t, x)
            err = np.array([e.a_natural for e in np.array(estimates)[last]]) - a_natural[last]
            means.append(np.mean(np.einsum("nj,nj->n", along, err)))
        return float(np.mean(means)) / _CONSTANT_FORCE

    assert abs(relative_bias("random-walk")) < 0.01
    assert relative_bias("gauss-markov") < -0.05


@pytest.mark.slow
def test_acceleration_covariance_is_consistent_when_the_force_follows_the_model():
    """The missed acceleration is a random walk of the PSD the filter assumes (sigma_m = 2.5e-5 m/s^2,
    tau_m = 2700 s, as in the VLEO scenarios) on top of a constant: the acceleration NEES (3 dof), averaged
    over 12 h (after 1 h) and 2 seeds, is within [0.8, 1.25] x 3. The samples are correlated over a few
    hundred seconds, so the run holds about 100-200 independent ones: the chi-square 95 % bounds of their
    mean are about [0.85, 1.2] x 3, and the bounds used here are a little looser."""
    config = NavigationConfig(unmodelled_acceleration_sigma=2.5e-5, unmodelled_correlation_time=2700.0)
    rng = np.random.default_rng(7)
    nodes = np.arange(0.0, 43200.0 + FIX_INTERVAL, FIX_INTERVAL)
    walk = np.cumsum(rng.normal(0.0, math.sqrt(config.process_noise_psd * FIX_INTERVAL), (nodes.size, 3)), axis=0)
    walk += np.array([2e-6, -4e-5, 1e-6])

    def acceleration_rtn(t):
        return np.array([np.interp(t, nodes, walk[:, i]) for i in range(3)])

    t, x, a_natural = _truth_with_rtn_acceleration(43200.0, acceleration_rtn)
    settled = t >= 3600.0
    nees = []
    for seed in (1, 2):
        estimates = np.array(_run(NavigationFilter(config), GnssSensor(SensorConfig(), seed=seed), t, x))[settled]
        err = np.array([e.a_natural for e in estimates]) - a_natural[settled]
        nees.append([ek @ np.linalg.solve(e.P_a, ek) for ek, e in zip(err, estimates, strict=True)])
    mean_nees = float(np.mean(nees))
    assert 0.8 * 3.0 < mean_nees < 1.25 * 3.0, f"mean acceleration NEES {mean_nees:.2f} (3 expected)"


# --- change detection: a shadow filter and a CUSUM on the likelihood ratio ------------------------------
_DRAG = 4.2e-5  # m/s^2 along track: the default study's drag at 250 km
_STEP_AT = 7200.0


def _quiet_config(**kw) -> NavigationConfig:
    """vleo-250km's navigation: sigma_m sized to a quiet drag (2.4 % an orbit), the drag's size at the start."""
    return NavigationConfig(
        unmodelled_acceleration_sigma=5e-7,
        unmodelled_correlation_time=2700.0,
        initial_acceleration_sigma=5e-5,
        **kw,
    )


@pytest.fixture(scope="module")
def density_step_truth():
    """4 h of two-body + J2 with a drag-like along-track force that doubles after 2 h (a density storm)."""
    return _truth_with_rtn_acceleration(
        4 * 3600.0, lambda t: np.array([0.0, -_DRAG * (2.0 if t >= _STEP_AT else 1.0), 0.0])
    )


def test_a_density_step_is_detected_and_followed_without_a_restart(density_step_truth):
    """1 m fixes. With sigma_m sized to quiet conditions alone the filter cannot follow a doubling of the drag:
    it gates fixes out and restarts. With the shadow (sigma_m 2e-6) the CUSUM detects the change within
    10 minutes, never before it, and the filter follows it without a restart."""
    t, x, a_natural = density_step_truth
    plain = NavigationFilter(_quiet_config())
    with pytest.warns(NavigationDivergenceWarning):
        _run(plain, GnssSensor(SensorConfig(), seed=3), t, x)
    assert plain.counters.resets >= 1  # it lost the state
    assert plain.counters.changes_detected == 0

    nav = NavigationFilter(_quiet_config(change_detection_sigma=2e-6))
    estimates = _run(nav, GnssSensor(SensorConfig(), seed=3), t, x)
    detections = [ev.time_s for e in estimates for ev in e.events if ev.kind == "force_change_detected"]
    assert detections and _STEP_AT < detections[0] < _STEP_AT + 600.0, detections
    assert nav.counters.resets == 0
    # An orbit after the detection the along-track acceleration is within 10 % of the doubled drag.
    late = t >= detections[0] + 5400.0
    err = np.array([e.a_natural for e in np.array(estimates)[late]]) - a_natural[late]
    along = np.einsum("nj,nj->n", rtn_basis(x[late, :3], x[late, 3:])[:, 1, :], err)
    assert np.max(np.abs(along)) < 0.1 * 2.0 * _DRAG
    assert np.max(_position_errors(estimates, x)[t >= _STEP_AT]) < 5.0


@pytest.mark.parametrize("position_sigma", [1.0, 10.0])
def test_change_detection_raises_no_false_alarm_in_quiet_flight(constant_force_truth, position_sigma):
    """A constant force for 24 h, at 1 m and 10 m fixes: the CUSUM never alarms (threshold 10 nats), and the
    estimate is the plain filter's to the bit (the shadow only listens)."""
    t, x, _ = constant_force_truth
    sensor = SensorConfig(position_sigma=position_sigma, velocity_sigma=0.01 * position_sigma)
    plain = _run(NavigationFilter(_quiet_config()), GnssSensor(sensor, seed=4), t, x)
    nav = NavigationFilter(_quiet_config(change_detection_sigma=2e-6))
    shadowed = _run(nav, GnssSensor(sensor, seed=4), t, x)
    assert nav.counters.changes_detected == 0
    assert all(np.array_equal(a.x, b.x) for a, b in zip(plain, shadowed, strict=True))


# --- periodic (once-per-revolution) empirical accelerations -------------------------------------------------
def test_periodic_harmonics_are_those_of_the_argument_of_latitude():
    """cos/sin(k u) of circular orbits placed at a known argument of latitude, inclined and equatorial (the
    equatorial fallback's inertial-x part of the node direction moves u by about 1e-9 rad)."""
    for inclination, raan in ((96.6, 40.0), (51.6, -120.0), (0.0, 0.0)):
        for u_deg in (0.0, 30.0, 135.0, -100.0):
            state = circular_state(255e3, inclination, raan, u_deg)
            got = periodic_harmonics(state[None, :3], state[None, 3:], 3)[0]
            u = math.radians(u_deg) + (math.radians(raan) if inclination == 0.0 else 0.0)
            expected = [[math.cos(k * u), math.sin(k * u)] for k in (1, 2, 3)]
            np.testing.assert_allclose(got, expected, atol=1e-8)


# A drag-like along-track force with a day-night swing once per revolution (vleo-sso's: mean 5.6e-6 m/s^2,
# a swing of 2e-6 in amplitude, 1.4e-6 rms), at 255 km and 96.6 deg.
_SWING_MEAN, _SWING, _SWING_PHASE = -5.6e-6, 2.0e-6, 0.7


@pytest.fixture(scope="module")
def once_per_rev_truth():
    """Four orbits of two-body + J2 with the swinging along-track force above, a function of the truth's own
    argument of latitude u: a_T = mean + swing cos(u - phase)."""
    model = two_body_j2_model()

    def along(y):
        cos_u, sin_u = periodic_harmonics(y[None, :3], y[None, 3:], 1)[0, 0]
        return _SWING_MEAN + _SWING * (cos_u * math.cos(_SWING_PHASE) + sin_u * math.sin(_SWING_PHASE))

    def rhs(_t, y):
        return np.concatenate([y[3:], model.predict_si(y[None, :])[0] + rtn_basis(y[:3], y[3:])[1] * along(y)])

    t = np.arange(0.0, 4.0 * 5400.0 + 1e-9, FIX_INTERVAL)
    y0 = circular_state(255e3, inclination_deg=96.6)
    sol = solve_ivp(rhs, (0.0, t[-1]), y0, t_eval=t, method="DOP853", rtol=1e-11, atol=1e-6, first_step=1.0)
    x = sol.y.T
    return t, x, np.array([along(xk) for xk in x])


def test_periodic_empirical_acceleration_follows_a_once_per_rev_force(once_per_rev_truth):
    """1 m / 1 cm/s fixes every 10 s. The plain random walk, with vleo-sso's former sigma_m = 4.5e-6 sized to
    follow the swing, misses the along-track force by about the swing's own rms (1.4e-6 m/s^2) over the
    last two orbits: it lags and it is noisy. With one harmonic, sigma_m sized to the slow part (5e-7) and
    coefficients that may drift by 3e-7 an orbit, the error is below a quarter of the swing's rms and below
    a third of the plain filter's, and the coefficients give the swing's amplitude and phase within 10 %
    and 0.1 rad."""
    t, x, truth_along = once_per_rev_truth
    late = t >= 2.0 * 5400.0
    basis = rtn_basis(x[:, :3], x[:, 3:])
    plain = NavigationConfig(unmodelled_acceleration_sigma=4.5e-6, unmodelled_correlation_time=2700.0)
    periodic = dataclasses.replace(
        plain,
        unmodelled_acceleration_sigma=5e-7,
        initial_acceleration_sigma=1e-5,
        periodic_harmonics=1,
        periodic_change_sigma=3e-7,
        periodic_initial_sigma=4.5e-6,
    )

    def along_track_error(config):
        estimates = _run(NavigationFilter(config), GnssSensor(SensorConfig(), seed=3), t, x)
        along = np.array([b[1] @ e.empirical_acceleration for b, e in zip(basis, estimates, strict=True)])
        return float(np.sqrt(np.mean((along[late] - truth_along[late]) ** 2))), np.array(estimates)[late]

    swing_rms = _SWING / math.sqrt(2.0)
    plain_error, _ = along_track_error(plain)
    periodic_error, estimates = along_track_error(periodic)
    print(f"along-track error: plain {plain_error:.2e}, periodic {periodic_error:.2e} m/s^2")
    assert plain_error > 0.7 * swing_rms, f"plain DMC along-track error {plain_error:.2e} m/s^2"
    assert periodic_error < 0.25 * swing_rms, f"periodic along-track error {periodic_error:.2e} m/s^2"
    assert periodic_error < plain_error / 3.0
    # The along-track axis's cos and sin coefficients, averaged over the last two orbits.
    c, s = np.mean([e.periodic_coefficients[0, :, 1] for e in estimates], axis=0)
    print(f"swing amplitude {math.hypot(c, s):.3e} m/s^2, phase {math.atan2(s, c):.3f} rad")
    assert abs(math.hypot(c, s) - _SWING) < 0.1 * _SWING
    assert abs(math.atan2(s, c) - _SWING_PHASE) < 0.1


# --- the seams of an in-flight field estimate: sigma_m and the empirical state's shift ------------------
def test_a_changed_sigma_sets_the_random_walk_and_the_same_sigma_changes_nothing(two_body_j2_truth):
    t, x, u = two_body_j2_truth
    config = NavigationConfig()
    runs = []
    for sigma in (None, config.unmodelled_acceleration_sigma, 0.1 * config.unmodelled_acceleration_sigma):
        nav = NavigationFilter(config)
        sensor = GnssSensor(SensorConfig(), seed=3)
        _run(nav, sensor, t[:30], x[:30], u[:30])
        if sigma is not None:
            nav.set_unmodelled_acceleration_sigma(sigma)
        runs.append((nav, _run(nav, sensor, t[30:60], x[30:60], u[30:60])[-1]))
    (_, base), (same_nav, same), (low_nav, low) = runs
    np.testing.assert_array_equal(same.x, base.x)  # bit-identical
    np.testing.assert_array_equal(same.P, base.P)
    assert low_nav.config.unmodelled_acceleration_sigma == pytest.approx(0.1 * config.unmodelled_acceleration_sigma)
    # the process noise of a step follows sigma_m^2: a hundredth of it
    h = FIX_INTERVAL
    q_same, q_low = same_nav.process_noise(h), low_nav.process_noise(h)
    np.testing.assert_allclose(q_low, 0.01 * q_same, rtol=1e-12, atol=0)
    assert np.trace(low.P_a) < np.trace(same.P_a)  # less process noise: a tighter empirical acceleration
    with pytest.raises(NavigationError):
        low_nav.set_unmodelled_acceleration_sigma(0.0)


@pytest.mark.parametrize("empirical_model", EMPIRICAL_MODELS)
def test_shifting_the_empirical_acceleration_moves_it_by_the_shift(two_body_j2_truth, empirical_model):
    t, x, u = two_body_j2_truth
    nav = NavigationFilter(NavigationConfig(empirical_model=empirical_model))
    before = _run(nav, GnssSensor(SensorConfig(), seed=4), t[:60], x[:60], u[:60])[-1]
    shift = np.array([1e-6, -2e-6, 3e-7])
    nav.shift_empirical_acceleration(shift)
    after = nav.current_estimate()
    np.testing.assert_allclose(after.empirical_acceleration, before.empirical_acceleration + shift, atol=1e-15)
    np.testing.assert_allclose(after.a_natural, before.a_natural + shift, atol=1e-15)
    np.testing.assert_array_equal(after.x, before.x)
