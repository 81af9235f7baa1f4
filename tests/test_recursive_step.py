"""Recursive SINDy's CasADi step against the module docstring's equations written out in NumPy."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.identification.recursive import RecursiveSindy, RlsConfig
from controllers.kernel.library import SindyModel, default_library
from controllers.kernel.units import EARTH

R_250 = EARTH.equatorial_radius + 250e3
H_250 = 45.546e3


def reference_step(h, y, theta, p, r_var, forgetting, bound):
    """Kalman-form RLS with bounded-trace forgetting and the Joseph form, as in the module docstring."""
    p_prior = p / min(1.0, max(forgetting, np.trace(p) / bound))
    s = h @ p_prior @ h.T + r_var * np.eye(3)
    gain = p_prior @ h.T @ np.linalg.inv(s)
    nu = y - h @ theta
    a = np.eye(theta.size) - gain @ h
    p_next = a @ p_prior @ a.T + r_var * gain @ gain.T
    return theta + gain @ nu, 0.5 * (p_next + p_next.T), float(nu @ np.linalg.solve(s, nu))


@pytest.mark.parametrize("per_axis", [False, True])
def test_step_follows_the_documented_equations_and_records_the_fields(rng, per_axis):
    library = default_library(R_250, H_250, per_axis=per_axis)
    model = SindyModel.from_terms(library, {"gravity": -1.0, "j2": 1.6e-3, "j3": -2.5e-6})
    # A forgetting factor far from 1 and a low trace bound, so that both branches of lambda_eff occur.
    config = RlsConfig(forgetting_factor=0.9, measurement_sigma=1e-4, gate_probability=None, max_normalized_trace=2.0)
    rls = RecursiveSindy.from_prior_sigma(model, {"gravity": 1e-2, "j2": 1e-3, "drag": 1e-4}, config)
    units = library.units
    per = 3 if per_axis else 1
    estimated = np.concatenate([np.arange(per * k, per * (k + 1)) for k in (0, 1, 2)])
    fixed = model.coefficients.copy()
    fixed[estimated] = 0.0
    scale = np.repeat([1e-2, 1e-3, 1e-4], per)
    theta, p = model.coefficients[estimated] / scale, np.eye(estimated.size)
    r_var = (1e-4 / units.acceleration_unit) ** 2
    for _ in range(50):
        r = rng.standard_normal(3)
        x_c = np.concatenate([r / np.linalg.norm(r) * rng.uniform(1.02, 1.1), 0.8 * rng.standard_normal(3)])
        accel_si = units.acceleration_to_si(model.predict(x_c[None])[0]) + 1e-4 * rng.standard_normal(3)
        assert rls.update(units.state_to_si(x_c), accel_si)

        fields = library.evaluate(x_c)[0]
        np.testing.assert_allclose(rls.last_fields, fields, rtol=1e-13, atol=1e-300)
        rows = library.regression_matrix(x_c[None])  # (3, n_coefficients)
        y = units.acceleration_to_canonical(accel_si) - rows @ fixed
        theta, p, nis = reference_step(rows[:, estimated] * scale, y, theta, p, r_var, 0.9, 2.0)
        # The filter's own (prior-normalised) coordinates, where every entry is of order one.
        np.testing.assert_allclose(rls.estimated_coefficients / scale, theta, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(rls.covariance / np.outer(scale, scale), p, rtol=0.0, atol=1e-10)
        assert rls.last_nis == pytest.approx(nis, rel=1e-7)
