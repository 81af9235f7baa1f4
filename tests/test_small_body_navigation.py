"""Navigation around the rotating small body: the filter's time seam, landmark fixes, and a consistent run.

* the time-dependent filter's prediction is an RK4 step of the library model evaluated at the right epochs
  (t0, t0 + h/2, t0 + h since the library epoch), and its natural acceleration is the model's at the epoch;
* the start from an a priori state, and the plausibility check of a complete fix in the body's units;
* the landmark sensor's statistics (white noise, Gauss-Markov bias, dropouts, darkness, seeding) and the
  body-to-inertial conversion against the FMU's own r_bf;
* a 12 h run around the polyhedron FMU on landmark fixes whose position errors are consistent with the
  filter's covariance (NEES).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

from controllers.kernel.library import SindyModel
from controllers.kernel.small_body_library import small_body_library, small_body_terms
from controllers.kernel.units import SmallBodyConstants
from controllers.navigation import NavigationConfig, NavigationError, NavigationFilter
from controllers.navigation.measurements import BodyRotation, GnssFix, LandmarkFix, landmark_to_inertial
from controllers.navigation.smoother import rts_smooth
from cosim.world.landmark_sensor import LandmarkSensor, LandmarkSensorConfig
from cosim.world.plant import FmuPlant
from fmu.tools import polyhedron as P

OMEGA = 2.0 * math.pi / P.EROS_ROTATION_PERIOD
QUIET = {"enable_srp": False, "enable_third_body": False}
BODY = SmallBodyConstants(
    mu=P.EROS_GM, equatorial_radius=16e3, c20=-0.10, c22=0.05, rotation_rate=OMEGA, rotation_angle0=0.4
)


def _circular(radius: float, inclination_deg: float) -> tuple[np.ndarray, np.ndarray]:
    speed = math.sqrt(P.EROS_GM / radius)
    inc = math.radians(inclination_deg)
    return np.array([radius, 0.0, 0.0]), np.array([0.0, speed * math.cos(inc), speed * math.sin(inc)])


def _degree2_model() -> SindyModel:
    lib = small_body_library(BODY, terms=small_body_terms(("gravity", "c20", "c22")))
    theory = lib.theoretical_coefficients(BODY)
    return SindyModel.from_terms(lib, {n: float(theory[lib.index(n)]) for n in lib.term_names})


def _prior_filter(model: SindyModel, t0: float, x0: np.ndarray, epoch: float = 0.0, **config) -> NavigationFilter:
    nav = NavigationFilter(NavigationConfig(unmodelled_acceleration_sigma=1e-5, **config), model, library_epoch=epoch)
    nav.initialize_from_prior(t0, x0, np.diag([100.0**2] * 3 + [0.05**2] * 3))
    return nav


# --- the time seam --------------------------------------------------------------------------------------
def test_time_dependent_prediction_is_rk4_of_the_library_model_at_the_epochs():
    """Two RK4 steps of 30 s from t = 1000 s with the library epoch at filter time 250 s: the stages see the
    body at 750, 765, 765, 780 s (then 780 ... 810 s) since the epoch; a wrong epoch is visibly different."""
    model = _degree2_model()
    assert model.library.time_dependent
    r0, v0 = _circular(40e3, 70.0)
    x0 = np.concatenate([r0, v0])
    nav = _prior_filter(model, 1000.0, x0, epoch=250.0, max_integration_step=30.0)
    nav.predict(1060.0)

    def rate(x, t_lib):  # w = 0 stays 0 (random walk, no noise in the mean): dx/dt = [v, a_model(r, t)]
        return np.concatenate([x[3:], model.predict_si(x[None, :], np.array([t_lib]))[0]])

    def rk4(x, t, h):
        k1 = rate(x, t)
        k2 = rate(x + 0.5 * h * k1, t + 0.5 * h)
        k3 = rate(x + 0.5 * h * k2, t + 0.5 * h)
        k4 = rate(x + h * k3, t + h)
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    expected = rk4(rk4(x0, 750.0, 30.0), 780.0, 30.0)
    np.testing.assert_allclose(nav.state[:6], expected, rtol=0, atol=1e-9)
    wrong_epoch = rk4(rk4(x0, 1000.0, 30.0), 1030.0, 30.0)
    # The epoch matters at this tolerance: 250 s of rotation moves the end of the step by 6 mm (measured).
    assert np.linalg.norm(wrong_epoch[:3] - expected[:3]) > 1e-3
    # The natural acceleration is the model's at the estimate's epoch (w = 0), and natural_at needs the epoch.
    a_nat = nav.current_estimate().a_natural
    np.testing.assert_allclose(a_nat, model.predict_si(nav.state[None, :6], np.array([810.0]))[0], rtol=1e-12)
    with pytest.raises(NavigationError, match="time-dependent"):
        nav.natural_at(nav.scaled_state, nav.scaled_covariance)
    at_t, _, _ = nav.natural_at(nav.scaled_state, nav.scaled_covariance, t=1060.0)
    np.testing.assert_array_equal(at_t, a_nat)


def test_only_a_time_dependent_library_gets_the_epoch_input():
    """The Earth filter's compiled functions keep their inputs (the graph before the seam); a rotating-body
    library's take t0 / t, and the two never share a cache entry."""
    earth = NavigationFilter().compiled_functions
    assert earth.predict.n_in() == 7 and earth.natural.n_in() == 3
    body = _prior_filter(_degree2_model(), 0.0, np.ones(6)).compiled_functions
    assert body.predict.n_in() == 8 and body.predict.name_in(7) == "t0"
    assert body.natural.n_in() == 4 and body.natural.name_in(3) == "t"
    assert body.predict.name() != earth.predict.name()  # their own cache entries
    zonal = small_body_library(BODY, terms=small_body_terms(("gravity", "c20")))  # no C22: time-free
    zonal_nav = NavigationFilter(force_model=SindyModel.from_terms(zonal, {"gravity": -1.0}))
    assert zonal_nav.compiled_functions.predict.n_in() == 7


def test_smoother_evaluates_the_rotating_model_at_each_epoch():
    """rts_smooth's a_natural at the last epoch (smoothed = filtered there) equals the filter's estimate."""
    model = _degree2_model()
    r0, v0 = _circular(40e3, 70.0)
    nav = _prior_filter(model, 0.0, np.concatenate([r0, v0]), max_integration_step=60.0)
    nav.record_history()
    sigma = np.array([1.0, 1.0, 1.0, np.nan, np.nan, np.nan])
    estimate = None
    for k in range(1, 11):
        nav.predict(60.0 * k - 1e-9)
        estimate = nav.step(GnssFix(60.0 * k, np.concatenate([nav.state[:3], np.full(3, np.nan)]), sigma))
    smoothed = rts_smooth(nav)
    assert estimate is not None and estimate.accepted
    np.testing.assert_allclose(smoothed.a_natural[-1], estimate.a_natural, rtol=1e-12)


# --- starting the filter ----------------------------------------------------------------------------
def test_prior_initialisation_then_position_only_updates():
    model = _degree2_model()
    nav = NavigationFilter(NavigationConfig(unmodelled_acceleration_sigma=1e-5), model)
    fix = GnssFix(0.0, np.array([40e3, 0.0, 0.0, np.nan, np.nan, np.nan]), np.array([1.0] * 3 + [np.nan] * 3))
    assert not nav.step(fix).initialized  # a position-only fix cannot start the filter
    r0, v0 = _circular(40e3, 70.0)
    p0 = np.diag([100.0**2] * 3 + [0.05**2] * 3)
    nav.initialize_from_prior(0.0, np.concatenate([r0, v0]), p0, empirical_sigma=2e-5)
    np.testing.assert_allclose(nav.covariance[:6, :6], p0, rtol=1e-14)
    np.testing.assert_allclose(np.diag(nav.covariance)[6:9], (2e-5) ** 2, rtol=1e-14)
    assert [e.kind for e in nav.current_estimate().events][-1] == "initialized"
    estimate = nav.step(GnssFix(60.0, np.concatenate([nav.state[:3], np.full(3, np.nan)]), fix.sigma))
    assert estimate.accepted and estimate.measured_components == 3 and nav.counters.updates == 1
    with pytest.raises(NavigationError, match="positive definite"):
        nav.initialize_from_prior(0.0, np.concatenate([r0, v0]), -p0)
    with pytest.raises(NavigationError, match=r"\(6,\)"):
        nav.initialize_from_prior(0.0, r0, p0)


@pytest.mark.parametrize(
    "r, v, starts",
    [(40e3, 3.3, True), (1.0e3, 3.3, False), (40e3, 10.0, False)],
    ids=["orbit-40km", "inside-0.1DU", "hyperbolic"],
)
def test_a_complete_fix_is_judged_in_the_bodys_units(r, v, starts):
    """GM 4.46e5, DU 16 km: 40 km at 3.3 m/s is an orbit (escape 4.7 m/s); 1 km (< 0.1 DU) or 10 m/s is not."""
    nav = NavigationFilter(NavigationConfig(unmodelled_acceleration_sigma=1e-5), _degree2_model())
    fix = GnssFix(0.0, np.array([r, 0.0, 0.0, 0.0, v, 0.0]), np.array([1.0] * 3 + [1e-3] * 3))
    assert nav.step(fix).initialized is starts
    assert nav.counters.refused_initializations == (0 if starts else 1)


# --- the landmark sensor ----------------------------------------------------------------------------
def _fixes(config: LandmarkSensorConfig, n: int, seed: int = 3, r=(30e3, 10e3, 5e3), sun=None):
    sensor = LandmarkSensor(config, seed=seed)
    return sensor, [sensor.measure(60.0 * k, r, sun) for k in range(n)]


def test_landmark_white_noise_bias_and_dropouts_have_their_statistics():
    n, truth = 4000, np.array([30e3, 10e3, 5e3])
    _, fixes = _fixes(LandmarkSensorConfig(position_sigma=(1.0, 2.0, 0.5)), n)
    err = np.array([f.r_body for f in fixes]) - truth
    # Sample std of n normal draws: relative 1-sigma 1/sqrt(2n) = 1.1 %; 5 sigma.
    np.testing.assert_allclose(err.std(axis=0), [1.0, 2.0, 0.5], rtol=5.0 / math.sqrt(2 * n))
    assert np.all(np.abs(err.mean(axis=0)) < 5.0 * np.array([1.0, 2.0, 0.5]) / math.sqrt(n))

    tau = 1800.0
    cfg = LandmarkSensorConfig(white_noise=False, bias=True, bias_sigma=2.0, bias_correlation_time=tau)
    _, fixes = _fixes(cfg, n)
    bias = np.array([f.r_body for f in fixes]) - truth
    rho = math.exp(-60.0 / tau)
    lag1 = np.mean(bias[1:] * bias[:-1]) / np.mean(bias * bias)
    assert lag1 == pytest.approx(rho, abs=0.02)
    # The std of a Gauss-Markov sample mean over n steps: effective n_eff = n (1 - rho)/(1 + rho).
    n_eff = n * (1 - rho) / (1 + rho)
    assert np.sqrt(np.mean(bias * bias)) == pytest.approx(2.0, rel=5.0 / math.sqrt(2 * n_eff))
    np.testing.assert_allclose(fixes[0].sigma, 2.0)  # the stationary bias enters the reported sigma

    sensor, fixes = _fixes(LandmarkSensorConfig(dropout_probability=0.1), n)
    missing = sum(not f.available for f in fixes)
    assert missing == sensor.counters.dropouts and sensor.counters.delivered == n - missing
    assert missing / n == pytest.approx(0.1, abs=5.0 * math.sqrt(0.1 * 0.9 / n))
    assert all(np.all(np.isnan(f.r_body)) for f in fixes if not f.available)


def test_landmark_fixes_are_reproducible_and_sources_do_not_share_draws():
    a = [f.r_body for f in _fixes(LandmarkSensorConfig(), 50, seed=7)[1]]
    b = [f.r_body for f in _fixes(LandmarkSensorConfig(), 50, seed=7)[1]]
    c = [f.r_body for f in _fixes(LandmarkSensorConfig(), 50, seed=8)[1]]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # Dropouts switched on: the delivered fixes keep the noise they had without them.
    d = _fixes(LandmarkSensorConfig(dropout_probability=0.5), 50, seed=7)[1]
    for with_drop, without in zip(d, a, strict=True):
        if with_drop.available:
            np.testing.assert_array_equal(with_drop.r_body, without)


def test_no_landmark_fix_over_the_dark_side():
    cfg = LandmarkSensorConfig(daylight_only=True)
    sensor = LandmarkSensor(cfg, seed=1)
    assert sensor.measure(0.0, [40e3, 0.0, 0.0], [1.0, 0.0, 0.0]).available
    assert not sensor.measure(60.0, [-40e3, 0.0, 0.0], [1.0, 0.0, 0.0]).available
    assert sensor.counters.dark_fixes == 1
    with pytest.raises(ValueError, match="Sun direction"):
        sensor.measure(120.0, [40e3, 0.0, 0.0])


def test_landmark_fix_to_inertial_uses_the_known_rotation(smallbody_fmu3):
    """The FMU's r_bf, turned by the flight side's theta0 + omega t, is the FMU's inertial r."""
    r0, v0 = _circular(40e3, 30.0)
    with FmuPlant(smallbody_fmu3, {**QUIET, "r0": list(r0), "v0": list(v0), "rotation_angle0": 0.7}) as plant:
        rotation = BodyRotation(0.7, float(plant.read("rotation_rate")))
        for _ in range(4):
            out = plant.step(900.0)
            fix = LandmarkFix(out.time, np.asarray(plant.read("r_bf")), np.array([1.0, 2.0, 0.5]))
            gnss = landmark_to_inertial(fix, rotation)
            np.testing.assert_allclose(gnss.z[:3], out.state[:3], rtol=0, atol=1e-8)
            assert np.all(np.isnan(gnss.z[3:])) and not gnss.available
            np.testing.assert_array_equal(gnss.sigma[:3], [2.0, 2.0, 0.5])  # max(s_x, s_y): exact for x = y
    missing = landmark_to_inertial(LandmarkFix(5.0, np.full(3, np.nan), np.ones(3)), rotation)
    assert np.all(np.isnan(missing.z))
    assert BodyRotation.of(BODY, epoch=10.0).angle(10.0) == BODY.rotation_angle0


# --- a consistent run around the polyhedron ---------------------------------------------------------
def test_landmark_navigation_around_the_polyhedron_is_consistent(smallbody_fmu3):
    """12 h at 40 km on 1 m landmark fixes every 60 s (2 % dropouts), a point-mass model with GM 1 % off:
    the position NEES (3 dof) averages near 3, and few epochs exceed the 99.9 % chi-square bound."""
    r0, v0 = _circular(40e3, 70.0)
    sensor = LandmarkSensor(LandmarkSensorConfig(dropout_probability=0.02), seed=5)
    wrong_gm = SmallBodyConstants(mu=P.EROS_GM * 1.01, equatorial_radius=16e3, c20=0.0, c22=0.0, rotation_rate=OMEGA)
    lib = small_body_library(wrong_gm, terms=small_body_terms(("gravity", "c20", "c22")))
    model = SindyModel.from_terms(lib, {"gravity": -1.0})
    # sigma_m: a point mass misses ~ |a| 3 C (R/r)^2 / sqrt(3) for C ~ 0.1 (7.8e-6 m/s^2 at 40 km); tau_m a
    # quarter of C22's apparent period (docs/small_body.md, "Navigation").
    config = dict(unmodelled_correlation_time=3176.0, max_integration_step=60.0)
    nees, errors = [], []
    with FmuPlant(smallbody_fmu3, {**QUIET, "r0": list(r0), "v0": list(v0)}) as plant:
        rotation = BodyRotation(float(plant.read("rotation_angle")), float(plant.read("rotation_rate")))
        x0 = np.concatenate([r0, v0]) + np.array([100.0, -80.0, 60.0, 0.03, -0.04, 0.02])
        nav = NavigationFilter(NavigationConfig(unmodelled_acceleration_sigma=7.8e-6, **config), model)
        nav.initialize_from_prior(0.0, x0, np.diag([100.0**2] * 3 + [0.05**2] * 3))
        for _ in range(720):
            out = plant.step(60.0)
            estimate = nav.step(landmark_to_inertial(sensor.measure(out.time, plant.read("r_bf")), rotation))
            if out.time > 3 * 3600.0:
                e = estimate.x[:3] - out.state[:3]
                errors.append(np.linalg.norm(e))
                nees.append(float(e @ np.linalg.solve(estimate.P[:3, :3], e)))
    nees_arr = np.array(nees)
    assert nav.counters.resets == 0 and nav.counters.rejected <= 2
    assert np.sqrt(np.mean(np.square(errors))) < 2.0  # metres, from 1 m fixes
    # Consecutive epochs are strongly correlated (the errors wander over tau ~ an hour), so the mean of the
    # 540 NEES values has far fewer than 540 independent samples: a factor-of-two band around 3.
    assert 1.5 < nees_arr.mean() < 6.0
    assert np.mean(nees_arr > chi2.ppf(0.999, 3)) < 0.02


# --- restart from position-only fixes ---------------------------------------------------------------
# The truth: the rotating degree-2 field the filter flies (so what is tested is the restart, not the model),
# from a circular 40 km orbit, a known inertial thrust of 1e-3 m/s^2 throughout (ignoring it in the restart's
# fit would put 7 m into the fixes' 120 s arc; ignoring gravity, 2 m), and at t = 1800 s an unknown kick of
# 0.2 m/s along-track (12 m after one fix interval against a 1 m fix: the filter gates the fixes out and
# declares divergence after six). Fixes every 60 s, 1 m per axis, position only.
_RESTART_DT, _RESTART_FIXES, _KICK_FIX = 60.0, 90, 30
_THRUST = np.array([1e-3, 0.0, 0.0])


@pytest.fixture(scope="module")
def kicked_truth():
    from scipy.integrate import solve_ivp

    model = _degree2_model()

    def rate(t, x):
        return np.concatenate([x[3:], model.predict_si(x[None, :], np.array([t]))[0] + _THRUST])

    r0, v0 = _circular(40e3, 70.0)
    t_kick = _KICK_FIX * _RESTART_DT
    times = _RESTART_DT * np.arange(_RESTART_FIXES + 1)
    before = times[times <= t_kick]
    first = solve_ivp(rate, (0.0, t_kick), np.concatenate([r0, v0]), "DOP853", before, rtol=1e-12, atol=1e-9)
    x_kick = first.y[:, -1].copy()
    x_kick[3:] += 0.2 * x_kick[3:] / np.linalg.norm(x_kick[3:])
    after = times[times > t_kick]
    second = solve_ivp(rate, (t_kick, times[-1]), x_kick, "DOP853", after, rtol=1e-12, atol=1e-9)
    return model, times, np.concatenate([first.y.T, second.y.T])


def _kicked_run(model, times, truth, seed: int, outlier: tuple[int, float] | None = None, drop=()):
    """Fly the filter on noisy position-only fixes of the kicked truth; an outlier (fix index, metres) is
    added along x after the divergence; ``drop``: fix indices delivered as missing (all NaN)."""
    rng = np.random.default_rng(seed)
    nav = NavigationFilter(NavigationConfig(unmodelled_acceleration_sigma=1e-5, max_integration_step=60.0), model)
    p0 = np.diag([10.0**2] * 3 + [0.01**2] * 3)
    nav.initialize_from_prior(0.0, truth[0] + rng.multivariate_normal(np.zeros(6), p0), p0)
    sigma = np.array([1.0] * 3 + [np.nan] * 3)
    estimates = []
    for k in range(1, len(times)):
        z = truth[k, :3] + rng.normal(0.0, 1.0, 3)
        if outlier is not None and k == outlier[0]:
            z = z + np.array([outlier[1], 0.0, 0.0])
        z6 = np.full(6, np.nan) if k in drop else np.concatenate([z, np.full(3, np.nan)])
        estimates.append(nav.step(GnssFix(times[k], z6, sigma), _THRUST))
    return nav, estimates


def _kinds(estimate) -> list[str]:
    return [e.kind for e in estimate.events]


def _nees(estimate, truth_k) -> float:
    err = estimate.x - truth_k
    return float(err @ np.linalg.solve(estimate.P, err))


@pytest.mark.filterwarnings("ignore::controllers.navigation.estimate.NavigationDivergenceWarning")
def test_a_diverged_filter_restarts_from_three_position_only_fixes(kicked_truth):
    """After the kick the filter declares divergence on the sixth gated-out fix and restarts from it and the
    next two (their fit's velocity under the model's gravity and the known thrust). Over 200 noise draws the
    restart's NEES (6 dof) has the chi-square mean 6: the fit's covariance is the error's (4-sigma band of the
    mean of 200 draws, +-4 sqrt(12/200) = 0.98). Thirty fixes later the filter's position error is below a
    fix's own (sqrt(3) m rms) and the state still consistent."""
    model, times, truth = kicked_truth
    at_restart, later, position_rms = [], [], []
    for seed in range(200):
        nav, estimates = _kicked_run(model, times, truth, seed)
        diverged = [i for i, e in enumerate(estimates) if "divergence_reset" in _kinds(e)]
        restarted = [i for i, e in enumerate(estimates[1:], 1) if "initialized" in _kinds(e)]
        assert len(diverged) == 1 and nav.counters.resets == 1
        assert diverged[0] == _KICK_FIX + 5  # estimates[i] is fix i + 1: the 6th fix after the kick
        assert restarted == [diverged[0] + 2]  # the third position-only fix, counting the divergence's own
        r = restarted[0]
        assert estimates[r].initialized and estimates[r].accepted
        assert not estimates[r - 1].initialized and np.all(np.isnan(estimates[r - 1].x))
        assert "re-initialised from 3 position-only fixes" in estimates[r].events[-1].message
        at_restart.append(_nees(estimates[r], truth[r + 1]))
        later.append(_nees(estimates[r + 30], truth[r + 31]))
        errors = [np.linalg.norm(e.x[:3] - truth[i + 1, :3]) for i, e in enumerate(estimates[r + 20 : r + 31], r + 20)]
        position_rms.append(np.sqrt(np.mean(np.square(errors))))
        assert all(e.initialized for e in estimates[r:])
    assert np.mean(at_restart) == pytest.approx(6.0, abs=4.0 * math.sqrt(12.0 / 200))
    # Later the DMC (sigma_m 1e-5 for a truth without unmodelled force) is conservative: NEES <= its dof.
    assert np.mean(later) < 6.0 + 4.0 * math.sqrt(12.0 / 200)
    assert np.sqrt(np.mean(np.square(position_rms))) < math.sqrt(3.0)


@pytest.mark.filterwarnings("ignore::controllers.navigation.estimate.NavigationDivergenceWarning")
def test_no_restart_from_position_only_fixes_that_disagree(kicked_truth):
    """A 30 m outlier in the second fix after the divergence: the two sets of three that contain it fail the
    fit's chi-square (3 dof) and are refused; the filter restarts from the first three without it, with a
    consistent state. Two fixes alone never restart it (then dropouts: no estimate)."""
    model, times, truth = kicked_truth
    d = _KICK_FIX + 5  # index in the estimates of the divergence (fix d + 1)
    nav, estimates = _kicked_run(model, times, truth, seed=1, outlier=(d + 2, 30.0))
    refused = [i for i, e in enumerate(estimates) if "initialization_refused" in _kinds(e)]
    restarted = [i for i, e in enumerate(estimates[1:], 1) if "initialized" in _kinds(e)]
    assert refused == [d + 2, d + 3] and restarted == [d + 4]
    assert all("disagree" in e.message for i in refused for e in estimates[i].events if e.kind != "outlier_rejected")
    assert _nees(estimates[d + 4], truth[d + 5]) < chi2.ppf(0.999, 6)

    nav, estimates = _kicked_run(model, times, truth, seed=1, drop=range(d + 3, d + 13))
    assert not any(e.initialized for e in estimates[d : d + 12])
    assert nav.counters.refused_initializations == 0


def test_periodic_harmonics_in_the_body_longitude():
    """``periodic_phase = "body-longitude"``: the empirical acceleration's periodic part is
    C (c_k cos(k lambda) + s_k sin(k lambda)) with lambda the spacecraft's longitude in the body frame at the
    estimate's epoch, theta = theta0 + omega (t - library epoch), computed here independently; a time-free
    library (no epoch in the filter's functions) refuses the phase."""
    from controllers.kernel.frames import rtn_basis

    model = _degree2_model()
    theta0 = 0.4
    config = NavigationConfig(
        unmodelled_acceleration_sigma=1e-5,
        periodic_harmonics=2,
        periodic_phase="body-longitude",
        body_rotation=(theta0, OMEGA),
    )
    nav = NavigationFilter(config, model, library_epoch=100.0)
    r0, v0 = _circular(40e3, 70.0)
    t = 2500.0
    nav.initialize_from_prior(t, np.concatenate([r0 @ _rot_z(0.3).T, v0 @ _rot_z(0.3).T]), np.eye(6))
    coefficients = np.array([[[1e-6, -2e-6, 3e-7], [4e-7, 5e-7, -6e-7]], [[-7e-7, 8e-7, 9e-7], [1e-6, 2e-7, -3e-7]]])
    state = nav.scaled_state
    state[config.periodic_slice] = coefficients.reshape(-1) / nav.state_scale[config.periodic_slice]
    nav.inject_scaled_state(state)
    estimate = nav.current_estimate()
    x = nav.state[:6]
    theta = theta0 + OMEGA * (t - 100.0)
    r_body = _rot_z(-theta) @ x[:3]
    lam = math.atan2(r_body[1], r_body[0])
    k = np.arange(1, 3)[:, None]
    rtn = np.sum(coefficients[:, 0] * np.cos(k * lam) + coefficients[:, 1] * np.sin(k * lam), axis=0)
    expected = rtn_basis(x[:3], x[3:]).T @ rtn
    np.testing.assert_allclose(estimate.empirical_acceleration, expected, rtol=1e-12, atol=1e-20)
    np.testing.assert_array_equal(estimate.periodic_coefficients, coefficients)
    # The argument of latitude gives another acceleration from the same coefficients.
    default = NavigationFilter(replace(config, periodic_phase="argument-of-latitude", body_rotation=None), model)
    default.initialize_from_prior(t, x, np.eye(6))
    state = default.scaled_state
    state[config.periodic_slice] = nav.scaled_state[config.periodic_slice]
    default.inject_scaled_state(state)
    assert np.linalg.norm(default.current_estimate().empirical_acceleration - expected) > 1e-7
    zonal = small_body_library(BODY, terms=small_body_terms(("gravity", "c20")))  # no C22: time-free
    with pytest.raises(NavigationError, match="time-dependent"):
        NavigationFilter(config, SindyModel.from_terms(zonal, {"gravity": -1.0}))
    with pytest.raises(ValueError, match="body_rotation"):
        NavigationConfig(periodic_harmonics=1, periodic_phase="body-longitude")


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_without_a_prior_the_filter_starts_from_three_position_only_fixes(kicked_truth):
    """No approach orbit determination: the filter starts on the third landmark fix (their fit under the
    force model and the known thrust), and its covariance is its error's (NEES mean 6 for 6 dof over 200
    draws, 4-sigma band); with the start turned off (``position_restart_fixes = 0``) it never starts."""
    model, times, truth = kicked_truth
    sigma = np.array([1.0] * 3 + [np.nan] * 3)
    nees = []
    for seed in range(200):
        rng = np.random.default_rng(seed)
        nav = NavigationFilter(NavigationConfig(unmodelled_acceleration_sigma=1e-5, max_integration_step=60.0), model)
        estimates = []
        for k in range(1, 6):
            z = np.concatenate([truth[k, :3] + rng.normal(0.0, 1.0, 3), np.full(3, np.nan)])
            estimates.append(nav.step(GnssFix(times[k], z, sigma), _THRUST))
        assert [e.initialized for e in estimates] == [False, False, True, True, True]
        assert "filter initialised from 3 position-only fixes" in estimates[2].events[-1].message
        assert nav.counters.resets == 0
        nees.append(_nees(estimates[2], truth[3]))
    assert np.mean(nees) == pytest.approx(6.0, abs=4.0 * math.sqrt(12.0 / 200))
    off = NavigationFilter(NavigationConfig(max_integration_step=60.0, position_restart_fixes=0), model)
    for k in range(1, 6):
        estimate = off.step(GnssFix(times[k], np.concatenate([truth[k, :3], np.full(3, np.nan)]), sigma), _THRUST)
    assert not estimate.initialized
