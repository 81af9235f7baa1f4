"""The in-flight field estimator (controllers.identification.field_estimation) on synthetic fixes.

The truth is a deployed-like degree-4 model plus a known correction of degrees 2-4 and a constant
acceleration, integrated independently (scipy's DOP853 on the model's own NumPy evaluation and the harmonic
basis); the fixes are its positions every 10 s with 1 m of white noise. The batch must recover the correction
within its formal sigma, and its formal acceleration error must describe the true one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import chi2

from controllers.identification.field_estimation import (
    FieldEstimationConfig,
    FieldEstimationError,
    FieldEstimator,
)
from controllers.kernel.harmonics import (
    coefficient_list,
    field_basis,
    kaula_constant,
    kaula_omission_sigma,
    normalisation,
    rotate_z,
)
from controllers.kernel.library import SindyModel
from controllers.kernel.small_body_library import harmonic_field_constants, small_body_library, small_body_terms
from controllers.kernel.units import SmallBodyConstants

GM, R = 4.463e5, 16e3
OMEGA = 2 * math.pi / (5.27 * 3600)
THETA0 = 0.4
STEP = 10.0
BODY = SmallBodyConstants(
    mu=GM,
    equatorial_radius=R,
    c20=-0.10,
    c22=0.045,
    rotation_rate=OMEGA,
    c40=0.02,
    c42=-1e-3,
    c44=2e-4,
    rotation_angle0=THETA0,
)
TERMS = ("gravity", "c20", "c22", "c40", "c42", "c44")


def _model() -> SindyModel:
    lib = small_body_library(BODY, terms=small_body_terms(TERMS))
    return SindyModel(lib, lib.theoretical_coefficients(BODY))


def _truth(model: SindyModel, delta: np.ndarray, a_c: np.ndarray, hours: float, seed: int):
    coefficients = coefficient_list(4)

    def rate(t, x):
        a = model.predict_si(x[None, :], np.array([t]))[0]
        theta = THETA0 + OMEGA * t
        rb = rotate_z(np.array([-theta]), x[None, :3, None])[:, :, 0]
        b = rotate_z(np.array([theta]), field_basis(rb, coefficients, GM, R))[0]
        return np.concatenate([x[3:], a + b @ delta + a_c])

    r0 = 30e3
    v0 = math.sqrt(GM / r0)
    inc = math.radians(70.0)
    x0 = np.array([r0, 0.0, 0.0, 0.0, v0 * math.cos(inc), v0 * math.sin(inc)])
    n = round(hours * 3600 / STEP)
    times = STEP * np.arange(n + 1)
    sol = solve_ivp(rate, (0.0, times[-1]), x0, method="DOP853", t_eval=times, rtol=1e-11, atol=1e-6)
    states = sol.y.T
    rng = np.random.default_rng(seed)
    fixes = states[:, :3] + rng.normal(size=(n + 1, 3))
    return times, states, fixes, rate


@pytest.fixture(scope="module")
def solved():
    model = _model()
    coefficients = coefficient_list(4)
    # a correction of the degree-2 and -4 terms the model has, and degree 3 it lacks, within the Kaula prior
    k = 0.1
    rng = np.random.default_rng(1)
    delta = np.array([normalisation(n, m) * k / n**2 * rng.normal() * 0.5 for _, n, m in coefficients])
    a_c = np.array([3e-8, -2e-8, 4e-8])
    times, states, fixes, rate = _truth(model, delta, a_c, hours=6.0, seed=2)
    est = FieldEstimator(FieldEstimationConfig(degree=4, kaula_k=k), step_s=STEP)
    # the a priori state: off by 5 m and 5 mm/s, as a navigation handover might be
    est.start(times[0], states[0] + np.array([5.0, -5.0, 3.0, 5e-3, -3e-3, 2e-3]))
    for i in range(1, len(times)):
        fix = None if i % 50 == 7 else fixes[i]  # some dropouts
        est.record(times[i], fix, np.ones(3), np.zeros(3))
    solution = est.solve(model, harmonic_field_constants(model))
    return solution, delta, a_c, states, times, rate


def test_the_batch_recovers_the_field_correction_within_its_formal_sigma(solved):
    solution, delta, a_c, *_ = solved
    sigma = np.sqrt(np.diag(solution.covariance))
    z_field = (solution.delta_c - delta) / sigma[9:]
    z_const = (solution.constant_acceleration - a_c) / sigma[6:9]
    assert solution.converged
    assert np.max(np.abs(z_field)) < 4.0, z_field
    assert np.max(np.abs(z_const)) < 4.0, z_const
    # jointly, with the correlations: the Mahalanobis distance is a chi-square sample (it tells 1 % of the
    # correction: 190 against 15 here)
    error = np.concatenate([solution.constant_acceleration - a_c, solution.delta_c - delta])
    cov = solution.covariance[6:, 6:]
    assert float(error @ np.linalg.solve(cov, error)) < chi2.ppf(0.999, error.size)
    # the normalised errors look like a unit normal sample (rms within a loose band)
    assert 0.4 < float(np.sqrt(np.mean(z_field**2))) < 1.8
    # the data, not the prior, determined the coefficients: the posterior is much tighter than the prior
    prior = np.array([normalisation(n, m) * 0.1 / n**2 for _, n, m in solution.coefficients])
    assert np.median(sigma[9:] / prior) < 0.2
    assert 0.8 < solution.residual_rms < 1.2


def test_the_formal_acceleration_error_bounds_the_true_one(solved):
    solution, delta, _, states, times, _ = solved
    coefficients = coefficient_list(4)
    theta = THETA0 + OMEGA * times
    rb = rotate_z(-theta, states[:, :3, None])[:, :, 0]
    true = np.einsum("kip,p->ki", rotate_z(theta, field_basis(rb, coefficients, GM, R)), delta)
    err = solution.acceleration(times, states[:, :3]) - true
    formal = solution.formal_sigma(times, states[:, :3])
    rms_err = float(np.sqrt(np.mean(err**2)))
    rms_formal = float(np.sqrt(np.mean(formal**2)))
    # the correction is 1e-6 m/s^2 class; its error is far smaller and of the size its formal sigma says
    assert float(np.sqrt(np.mean(true**2))) > 10 * rms_err
    assert rms_err < 3.0 * rms_formal
    assert rms_err > 0.1 * rms_formal


def test_too_few_fixes_and_irregular_fixes_are_refused():
    est = FieldEstimator(FieldEstimationConfig(degree=4, kaula_k=0.1, min_fixes=10), step_s=STEP)
    est.start(0.0, np.array([30e3, 0, 0, 0, 3.8, 0]))
    est.record(10.0, np.array([30e3, 38.0, 0.0]), np.ones(3), np.zeros(3))
    with pytest.raises(FieldEstimationError, match="fewer than"):
        est.solve(_model(), harmonic_field_constants(_model()))
    with pytest.raises(FieldEstimationError, match="every 10 s"):
        est.record(25.0, None, np.ones(3), np.zeros(3))


def test_kaula_constant_and_omission():
    # one degree-2 coefficient: sigma_2 = |C̄22| / sqrt(5), K = 4 sigma_2
    c22 = 0.05
    k = kaula_constant({("C", 2, 2): c22})
    assert k == pytest.approx(4 * abs(c22 / normalisation(2, 2)) / math.sqrt(5))
    frame = harmonic_field_constants(_model())
    assert frame.gm == pytest.approx(GM, rel=1e-12) and frame.radius == pytest.approx(R, rel=1e-12)
    assert frame.rotation_rate == pytest.approx(OMEGA, rel=1e-12) and frame.rotation_angle0 == THETA0
    assert frame.known[("C", 4, 2)] == pytest.approx(BODY.c42, rel=1e-9)
    assert kaula_constant(dict(frame.known)) > 0.0
    # the omission error falls with the degree and with the distance
    assert kaula_omission_sigma(0.1, 8, GM, R, 30e3) < kaula_omission_sigma(0.1, 6, GM, R, 30e3)
    assert kaula_omission_sigma(0.1, 8, GM, R, 40e3) < kaula_omission_sigma(0.1, 8, GM, R, 30e3)
