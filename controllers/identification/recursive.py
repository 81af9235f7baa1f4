"""Recursive SINDy: recursive least squares with forgetting on the candidate library.

Each sample gives a vector measurement: the three components of the natural acceleration,
``y = H(x) theta + e`` with ``H = Theta(x)`` (3 x n) restricted to the estimated coefficients, and
``e ~ N(0, sigma^2 I)``. The estimator is the Kalman form of exponentially weighted least squares:

    forgetting (time update):  P- = P / lambda_eff
    innovation:                nu = y - H theta,  S = H P- H^T + R
    gain:                      K = P- H^T S^-1
    state:                     theta += K nu
    covariance (Joseph form):  P = (I - K H) P- (I - K H)^T + K R K^T,  then symmetrised.

With ``lambda_eff = lambda_f`` this is exactly the minimiser of
``sum_i lambda^(n-i) |y_i - H_i theta|^2 / sigma^2 + lambda^n |theta - theta_0|^2_{P_0^-1}``; with
``lambda_f = 1`` it is batch least squares with a prior.

Numerical soundness. Coefficients differ by six orders of magnitude (gravity ~1, drag ~5e-6 in canonical
units), so the filter runs on coefficients normalised by their prior standard deviations: the normalised
prior covariance is the identity and all its entries are of order one. The Joseph form keeps P positive
semi-definite against round-off, and explicit symmetrisation removes the drift of the skew part.

Wind-up guard (bounded-trace forgetting). With ``lambda_f < 1`` and poor excitation (a circular orbit
hardly excites the gravity/J2 split, see docs/identification.md) the forgetting inflates P without bound
in the unexcited directions, until one sample causes a large, noise-driven jump. We therefore forget only
while the trace of the *normalised* covariance stays below ``max_normalized_trace`` (default: the prior's
trace, i.e. the filter never becomes less certain than it was at start):

    lambda_eff = max(lambda_f, trace(P) / max_normalized_trace),  capped at 1.

When excitation is rich the bound is inactive and the estimator is exact exponentially weighted least
squares; when it is poor, forgetting stops rather than winding up.

Outlier gate. The normalised innovation squared ``nu^T S^-1 nu`` is chi-square with 3 degrees of freedom
when the model and ``measurement_sigma`` are right. A sample above the ``1 - gate_probability`` quantile
is rejected (theta and P are left untouched) and counted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from controllers.kernel.library import SindyModel

__all__ = ["RlsConfig", "RecursiveSindy"]


@dataclass(frozen=True)
class RlsConfig:
    """Settings of :class:`RecursiveSindy`.

    Attributes:
        forgetting_factor: lambda_f in (0, 1]; the memory is about 1/(1 - lambda_f) samples.
        measurement_sigma: standard deviation of each acceleration component's residual [m/s^2]:
            the measurement noise, plus (in quadrature) any acceleration the library cannot represent.
        gate_probability: a sample whose normalised innovation squared exceeds the chi-square(3) quantile
            of ``1 - gate_probability`` is rejected. None disables the gate.
        max_normalized_trace: wind-up bound on trace(P) in prior-normalised coefficients. None: the
            prior's trace (the number of estimated coefficients for a diagonal prior).
    """

    forgetting_factor: float = 0.9995
    measurement_sigma: float = 1e-7
    gate_probability: float | None = 1e-6
    max_normalized_trace: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.forgetting_factor <= 1.0:
            raise ValueError(f"forgetting_factor must be in (0, 1], got {self.forgetting_factor!r}")
        if not (self.measurement_sigma > 0.0 and math.isfinite(self.measurement_sigma)):
            raise ValueError(
                f"measurement_sigma must be a positive acceleration [m/s^2], got {self.measurement_sigma!r}"
            )
        if self.gate_probability is not None and not 0.0 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0, 1) or None, got {self.gate_probability!r}")
        if self.max_normalized_trace is not None and not self.max_normalized_trace > 0.0:
            raise ValueError(f"max_normalized_trace must be positive or None, got {self.max_normalized_trace!r}")


class RecursiveSindy:
    """RLS with forgetting on a subset of a model's coefficients (the others stay fixed).

    Args:
        model: the initial (batch) model; its library defines the regressors and its coefficients the
            initial estimate. Coefficients that are not estimated keep the model's value and are moved
            to the measurement side.
        terms: names of the terms to estimate (one coefficient each, or three in the per-axis library).
        prior_covariance: prior covariance of the estimated coefficients in canonical units, either the
            variances (n,) or a full symmetric positive-definite matrix (n, n).
        config: forgetting, noise and gate settings.

    Use :meth:`from_prior_sigma` to give one prior standard deviation per term.
    """

    def __init__(
        self,
        model: SindyModel,
        terms: Sequence[str],
        prior_covariance: np.ndarray,
        config: RlsConfig = RlsConfig(),
    ) -> None:
        library = model.library
        if not terms:
            raise ValueError("terms must name at least one term to estimate")
        self._library = library
        self._initial_model = model
        self.terms = tuple(terms)
        self.config = config
        term_idx = [library.index(t) for t in self.terms]
        self._term_idx = np.asarray(term_idx, dtype=int)
        per = 3 if library.per_axis else 1
        self._coef_idx = np.asarray([per * k + i for k in term_idx for i in range(per)], dtype=int)
        n = self._coef_idx.size

        p0 = np.asarray(prior_covariance, dtype=float)
        if p0.shape == (n,):
            p0 = np.diag(p0)
        if p0.shape != (n, n):
            raise ValueError(f"prior_covariance must have shape ({n},) or ({n}, {n}), got {p0.shape}")
        if not np.allclose(p0, p0.T, rtol=1e-12, atol=0.0) or np.any(np.linalg.eigvalsh(p0) <= 0.0):
            raise ValueError("prior_covariance must be symmetric positive definite")
        # Normalise by the prior standard deviations: theta = scale * theta_n, P = D P_n D.
        self._scale = np.sqrt(np.diag(p0))
        self._p = p0 / np.outer(self._scale, self._scale)
        self._theta_n = model.coefficients[self._coef_idx] / self._scale
        fixed = np.ones(library.n_coefficients, dtype=bool)
        fixed[self._coef_idx] = False
        self._fixed_coefficients = np.where(fixed, model.coefficients, 0.0)

        units = library.units
        self._pos_scale = 1.0 / units.length_unit
        self._vel_scale = 1.0 / units.velocity_unit
        self._acc_scale = 1.0 / units.acceleration_unit
        sigma_c = config.measurement_sigma * self._acc_scale
        self._r_var = sigma_c * sigma_c
        self._gate = math.inf if config.gate_probability is None else float(chi2.isf(config.gate_probability, 3))
        bound = config.max_normalized_trace
        self._trace_bound = float(self._p.trace()) if bound is None else float(bound)
        self._lambda = config.forgetting_factor
        self._eye = np.eye(n)
        self.n_accepted = 0
        self.n_rejected = 0
        self.last_nis = math.nan
        self.last_fields: np.ndarray | None = None  # (n_terms, 3) canonical fields of the last sample

    @classmethod
    def from_prior_sigma(
        cls, model: SindyModel, prior_sigma: Mapping[str, float], config: RlsConfig = RlsConfig()
    ) -> RecursiveSindy:
        """Estimate the terms named in ``prior_sigma``, each with that prior standard deviation (canonical)."""
        per = 3 if model.library.per_axis else 1
        variances = []
        for name, sigma in prior_sigma.items():
            if not (sigma > 0.0 and math.isfinite(sigma)):
                raise ValueError(f"prior_sigma[{name!r}] must be positive and finite, got {sigma!r}")
            variances.extend([sigma * sigma] * per)
        return cls(model, tuple(prior_sigma), np.asarray(variances), config)

    # --- state ------------------------------------------------------------------------------------
    @property
    def coefficients(self) -> np.ndarray:
        """Current full-length coefficient vector (canonical units)."""
        c = self._fixed_coefficients.copy()
        c[self._coef_idx] = self._theta_n * self._scale
        return c

    @property
    def estimated_coefficients(self) -> np.ndarray:
        """Current estimates of the estimated coefficients only (canonical units)."""
        return self._theta_n * self._scale

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of the estimated coefficients (canonical units)."""
        return self._p * np.outer(self._scale, self._scale)

    @property
    def covariance_trace(self) -> float:
        """trace(P) in canonical units (dominated by the largest-magnitude coefficients)."""
        return float(np.dot(np.diag(self._p), self._scale * self._scale))

    @property
    def normalized_covariance_trace(self) -> float:
        """trace(P) of the prior-normalised coefficients (the quantity the wind-up guard bounds)."""
        return float(self._p.trace())

    @property
    def coefficient_sigma(self) -> np.ndarray:
        """Posterior standard deviations of the estimated coefficients (canonical units)."""
        return np.sqrt(np.diag(self._p)) * self._scale

    def model(self, label: str = "RSINDy") -> SindyModel:
        """The current estimate as a model (estimated terms active, others as in the initial model)."""
        active = self._initial_model.active.copy()
        active[self._term_idx] = True
        return SindyModel(self._library, self.coefficients, active=active, label=label)

    # --- update -----------------------------------------------------------------------------------
    def update(self, state_si: Sequence[float], accel_si: Sequence[float]) -> bool:
        """Assimilate one sample.

        Args:
            state_si: [x, y, z, vx, vy, vz] in m and m/s.
            accel_si: natural acceleration (measured minus known thrust) [m/s^2], shape (3,).

        Returns:
            True if the sample was accepted, False if the chi-square gate rejected it.
        """
        ps, vs = self._pos_scale, self._vel_scale
        state_c = (
            state_si[0] * ps, state_si[1] * ps, state_si[2] * ps,
            state_si[3] * vs, state_si[4] * vs, state_si[5] * vs,
        )  # fmt: skip
        fields = self._library.evaluate_one(state_c)  # (n_terms, 3)
        self.last_fields = fields
        # Natural acceleration minus the fixed terms' contribution, canonical units.
        rows = self._regressor_rows(fields)
        y = np.asarray(accel_si, dtype=float) * self._acc_scale - rows @ self._fixed_coefficients
        return self._assimilate(rows[:, self._coef_idx] * self._scale, y)

    def _regressor_rows(self, fields: np.ndarray) -> np.ndarray:
        """The three rows of the regression matrix for one sample, (3, n_coefficients)."""
        if not self._library.per_axis:
            return fields.T
        h = np.zeros((3, 3 * fields.shape[0]))
        for i in range(3):
            h[i, i::3] = fields[:, i]
        return h

    def _assimilate(self, h: np.ndarray, y: np.ndarray) -> bool:
        """One Kalman-form RLS step on normalised coefficients; h (3, n), y (3,) canonical."""
        # Forgetting with the bounded-trace wind-up guard: P- = P / lambda_eff.
        trace = self._p.trace()
        lam = min(1.0, max(self._lambda, trace / self._trace_bound))
        p_prior = self._p if lam == 1.0 else self._p * (1.0 / lam)
        ph = p_prior @ h.T  # P- H^T, (n, 3)
        s = h @ ph  # S = H P- H^T + R
        s.flat[::4] += self._r_var
        nu = y - h @ self._theta_n
        s_inv = np.linalg.inv(s)
        w = s_inv @ nu
        nis = float(nu @ w)  # normalised innovation squared, chi-square(3)
        self.last_nis = nis
        if not nis <= self._gate:  # also rejects NaN
            self.n_rejected += 1
            return False
        gain = ph @ s_inv  # K = P- H^T S^-1
        self._theta_n = self._theta_n + ph @ w  # theta += K nu
        # Joseph form: P = (I - K H) P- (I - K H)^T + K R K^T, then symmetrised.
        a = self._eye - gain @ h
        p = a @ p_prior @ a.T + self._r_var * (gain @ gain.T)
        self._p = 0.5 * (p + p.T)
        self.n_accepted += 1
        return True
