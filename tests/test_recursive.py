"""Recursive SINDy: exactness against (exponentially weighted) least squares, soundness, gate, convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.identification.recursive import RecursiveSindy, RlsConfig
from controllers.identification.sindy import TermProjection
from controllers.kernel.library import SindyModel, default_library
from controllers.kernel.units import EARTH
from tests.truth_data import propagate

R = EARTH.equatorial_radius
R_250 = R + 250e3
H_250 = 45.546e3  # Vallado Table 8-4 scale height of the 250 km band [m]
STEP = 10.0
NOISE_SIGMA = 1e-7  # m/s^2 per axis, white: navigation-filter level
# What RSINDy must expect per axis: the noise and, far larger, what the library cannot represent (one
# exponential against the truth's piecewise density bands). With the library's first, spherical-altitude
# drag shape the residual at 51.6 deg was ~3e-6 m/s^2 per axis; the oblate-Earth shape leaves less, so this
# sigma is conservative.
RESIDUAL_SIGMA = 3e-6  # m/s^2
ESTIMATED = ("gravity", "j2", "drag")


def random_samples(library, rng, n):
    """Well-excited random canonical states around 1.05 DU and accelerations of a known model + noise."""
    direction = rng.standard_normal((n, 3))
    r = direction / np.linalg.norm(direction, axis=1)[:, None] * rng.uniform(1.02, 1.2, (n, 1))
    v = 0.5 * rng.standard_normal((n, 3))
    states_c = np.hstack([r, v])
    truth = np.zeros(library.n_coefficients)
    truth[: 3 * (3 if library.per_axis else 1)] = np.repeat([-1.0, 1.6e-3, -5e-6], 3 if library.per_axis else 1)
    units = library.units
    sigma_si = 1e-3  # large noise so that the fit is far from the truth and the comparison is meaningful
    accel_si = units.acceleration_to_si(library.acceleration(states_c, truth)) + sigma_si * rng.standard_normal((n, 3))
    return units.state_to_si(states_c), accel_si, sigma_si


def exponentially_weighted_ls(library, states_si, accel_si, sigma_si, lam, theta0, p0, n_est):
    """Closed-form minimiser of sum lam^(n-i) |y_i - H_i th|^2 / sigma^2 + lam^n |th - th0|^2_{P0^-1}."""
    units = library.units
    theta = library.regression_matrix(units.state_to_canonical(states_si))[:, :n_est]
    y = units.acceleration_to_canonical(accel_si).reshape(-1)
    n = states_si.shape[0]
    weights = np.repeat(lam ** (n - 1 - np.arange(n)), 3) / (sigma_si / units.acceleration_unit) ** 2
    p0_inv = np.linalg.inv(p0)
    info = lam**n * p0_inv + theta.T @ (weights[:, None] * theta)
    rhs = lam**n * p0_inv @ theta0 + theta.T @ (weights * y)
    return np.linalg.solve(info, rhs), np.linalg.inv(info)


@pytest.mark.parametrize("per_axis", [False, True])
@pytest.mark.parametrize("forgetting_factor", [1.0, 0.98])
def test_rls_equals_exponentially_weighted_least_squares(rng, per_axis, forgetting_factor):
    library = default_library(R_250, H_250, per_axis=per_axis)
    states, accel, sigma = random_samples(library, rng, 400)
    per = 3 if per_axis else 1
    n_est = 3 * per
    initial = SindyModel.from_terms(library, {"gravity": -0.99})
    prior_sigma = np.repeat([1e-2, 1e-3, 1e-5], per)
    config = RlsConfig(
        forgetting_factor=forgetting_factor, measurement_sigma=sigma, gate_probability=None, max_normalized_trace=1e30
    )
    rls = RecursiveSindy(initial, ESTIMATED, prior_sigma**2, config)
    for x, a in zip(states, accel, strict=True):
        assert rls.update(x, a)
    expected, expected_cov = exponentially_weighted_ls(
        library, states, accel, sigma, forgetting_factor, initial.coefficients[:n_est], np.diag(prior_sigma**2), n_est
    )
    np.testing.assert_allclose(rls.estimated_coefficients, expected, rtol=1e-9, atol=0)
    np.testing.assert_allclose(rls.covariance, expected_cov, rtol=1e-7, atol=1e-9 * np.abs(expected_cov).max())
    assert rls.n_accepted == 400 and rls.n_rejected == 0


def test_rls_with_diffuse_prior_equals_plain_least_squares(rng):
    library = default_library(R_250, H_250)
    states, accel, sigma = random_samples(library, rng, 300)
    config = RlsConfig(forgetting_factor=1.0, measurement_sigma=sigma, gate_probability=None, max_normalized_trace=1e30)
    rls = RecursiveSindy(SindyModel.from_terms(library, {"gravity": -1.0}), ESTIMATED, [1e4, 1e4, 1e4], config)
    for x, a in zip(states, accel, strict=True):
        rls.update(x, a)
    units = library.units
    theta = library.regression_matrix(units.state_to_canonical(states))[:, :3]
    y = units.acceleration_to_canonical(accel).reshape(-1)
    plain, *_ = np.linalg.lstsq(theta, y, rcond=None)
    # A prior variance of 1e4 against data information ~1e12: the prior's pull is ~1e-16 relative.
    np.testing.assert_allclose(rls.estimated_coefficients, plain, rtol=1e-9)


@pytest.mark.slow
def test_covariance_stays_symmetric_positive_definite_and_bounded_over_1e5_updates():
    """One repeated sample excites only 2 of 3 directions (gravity and J2 are collinear there)."""
    library = default_library(R_250, H_250)
    model = SindyModel.from_terms(library, {"gravity": -1.0, "j2": 1.6239e-3, "drag": -5e-6})
    x = np.array([R_250, 0.0, 0.0, 0.0, 7.75e3, 0.0])
    a = model.predict_si(x[None])[0]
    config = RlsConfig(forgetting_factor=0.999, measurement_sigma=NOISE_SIGMA, gate_probability=None)
    guarded = RecursiveSindy(model, ESTIMATED, [1e-4, 1e-6, 1e-10], config)
    unguarded = RecursiveSindy(
        model, ESTIMATED, [1e-4, 1e-6, 1e-10], RlsConfig(0.999, NOISE_SIGMA, None, max_normalized_trace=1e30)
    )
    for i in range(100_000):
        guarded.update(x, a)
        if i < 20_000:
            unguarded.update(x, a)
    scale = np.sqrt([1e-4, 1e-6, 1e-10])  # the prior standard deviations D
    p = guarded.covariance / np.outer(scale, scale)  # the normalised covariance D^-1 P D^-1 the filter propagates
    assert np.array_equal(p, p.T)
    assert np.linalg.eigvalsh(p).min() > 0.0
    # The bound (the prior's trace, 3) holds up to the Joseph form's round-off (~1e-10 relative here).
    assert guarded.normalized_covariance_trace <= 3.0 * (1 + 1e-8)
    # Without the guard the unexcited direction grows like 0.999^-n: by ~e^20 after 2e4 samples.
    assert unguarded.normalized_covariance_trace > 1e6
    np.testing.assert_allclose(guarded.coefficients, model.coefficients, rtol=1e-9)


def test_gate_rejects_outlier_and_counts_it(rng):
    library = default_library(R_250, H_250)
    model = SindyModel.from_terms(library, {"gravity": -1.0, "j2": 1.6239e-3, "drag": -5e-6})
    rls = RecursiveSindy.from_prior_sigma(model, {"gravity": 1e-6, "j2": 1e-6, "drag": 1e-8}, RlsConfig())
    x = np.array([R_250, 0.0, 0.0, 0.0, 7.75e3, 0.0])
    a = model.predict_si(x[None])[0]
    for _ in range(50):
        assert rls.update(x, a + NOISE_SIGMA * rng.standard_normal(3))
    before = rls.coefficients
    assert not rls.update(x, a + np.array([0.0, 1e-4, 0.0]))  # a 1e-4 m/s^2 jump: ~1000 sigma
    assert rls.n_rejected == 1 and rls.n_accepted == 50
    assert rls.last_nis > 1e5
    np.testing.assert_array_equal(rls.coefficients, before)


@pytest.fixture(scope="module")
def orbit_250km(truth_fmu3):
    """Truth at 250 km, 51.6 deg, J2-only gravity + Vallado exponential drag; 6000 samples of 10 s."""
    v = math.sqrt(EARTH.mu / R_250)
    inc = math.radians(51.6)
    d = propagate(truth_fmu3, [R_250, 0.0, 0.0], [0.0, v * math.cos(inc), v * math.sin(inc)], 6000, STEP)
    return np.hstack([d["r"], d["v"]]), d["a_natural"], d["a_drag"]


ORBIT_PERIOD = 2 * math.pi * math.sqrt(R_250**3 / EARTH.mu)  # ~5370 s
CONVERGED_AFTER_ORBITS = 2


def test_rsindy_converges_to_j2_and_drag_from_gravity_only(orbit_250km):
    states, accel, drag = orbit_250km
    library = default_library(R_250, H_250)
    theory = library.theoretical_coefficients()
    accel = accel + NOISE_SIGMA * np.random.default_rng(11).standard_normal(accel.shape)
    config = RlsConfig(forgetting_factor=0.9995, measurement_sigma=RESIDUAL_SIGMA)
    gravity_only = SindyModel.from_terms(library, {"gravity": -1.00125})
    rls = RecursiveSindy.from_prior_sigma(gravity_only, {"gravity": 1e-2, "j2": 1e-2, "drag": 1e-4}, config)
    start = int(CONVERGED_AFTER_ORBITS * ORBIT_PERIOD / STEP)
    worst_j2 = worst_drag = 0.0
    lam_powers = config.forgetting_factor ** np.arange(states.shape[0])[::-1]
    for i, (x, a) in enumerate(zip(states, accel, strict=True)):
        rls.update(x, a)
        if i >= start and i % 250 == 0:
            # Reference: the RLS-weighted projection of the truth's drag onto the drag shape up to now.
            w = lam_powers[-(i + 1) :]
            reference = TermProjection.of(library, "drag", states[: i + 1], drag[: i + 1], weights=w).coefficient
            c = rls.coefficients
            worst_j2 = max(worst_j2, abs(c[1] / theory[1] - 1.0))
            worst_drag = max(worst_drag, abs(c[2] / reference - 1.0))
    assert worst_j2 < 0.005, worst_j2
    assert worst_drag < 0.05, worst_drag
    assert rls.n_rejected == 0, rls.n_rejected


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"forgetting_factor": 0.0}, "forgetting_factor"),
        ({"forgetting_factor": 1.01}, "forgetting_factor"),
        ({"measurement_sigma": 0.0}, "measurement_sigma"),
        ({"gate_probability": 1.0}, "gate_probability"),
        ({"max_normalized_trace": -1.0}, "max_normalized_trace"),
    ],
)
def test_rls_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RlsConfig(**kwargs)


def test_prior_covariance_must_match_and_be_positive_definite():
    library = default_library(R_250, H_250)
    model = SindyModel.from_terms(library, {"gravity": -1.0})
    with pytest.raises(ValueError, match="shape"):
        RecursiveSindy(model, ESTIMATED, [1.0, 1.0])
    with pytest.raises(ValueError, match="positive definite"):
        RecursiveSindy(model, ESTIMATED, [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(KeyError, match="no term"):
        RecursiveSindy.from_prior_sigma(model, {"gravity": 1.0, "srp": 1.0})
