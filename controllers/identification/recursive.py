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

Speed. A step is one CasADi function of the sample, theta and P (the library's fields, the innovation and
the Joseph-form update), called through its buffer interface on arrays bound once: about 2 us a sample,
where the field evaluation with ``math`` and two dozen NumPy operations on 3 x 3 matrices took about 34.
The equations are the same, but S^-1 comes from CasADi's symbolic L D L^T factorisation rather than
LAPACK's LU, and the sums run in another order, so the results differ by round-off, which the conditioning
of the problem (a near-circular orbit hardly excites the gravity/J2 split) amplifies to 5e-8 relative in
the least determined coefficient of the default study. The function runs in CasADi's virtual machine:
compiled to C it would save under 1 us a call, not worth a compiler and a cache.

Time-dependent libraries (the time seam of :mod:`controllers.kernel.library`: a rotating body's C22, the Sun
line of SRP). Their fields need the sample's time: the step function then has one more input, the time in SI
seconds since the library epoch (converted to TU inside), and :meth:`RecursiveSindy.update` takes the sample
time ``t_s``, from which it subtracts ``library_epoch`` (the estimator's time of that epoch, as the navigation
filter's). A time-free (Earth) library keeps the function's nine inputs and ignores the time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.stats import chi2

from controllers.kernel.library import CandidateLibrary, SindyModel, TimeRequiredError

__all__ = ["RlsConfig", "RecursiveSindy", "rls_step_function"]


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


@lru_cache(maxsize=16)
def rls_step_function(library: CandidateLibrary, coef_idx: tuple[int, ...]) -> ca.Function:
    """One sample's RLS step (the module docstring's equations) as a CasADi function, for the estimated
    coefficients ``coef_idx`` (their indices in the library's vector); what :class:`RecursiveSindy` evaluates.

    (state_si, accel_si, theta, P^T, scale, fixed, r_var, forgetting, bound[, t_si]) -> (nis, theta+, P+^T,
    fields): the sample [m, m/s, m/s^2]; theta and P normalised; the prior standard deviations; the full
    coefficient vector with zeros at the estimated entries; sigma^2 (canonical); lambda_f and the trace bound;
    for a time-dependent library (only) the sample's time [s since the library epoch]. The caller keeps theta+
    and P+ only if the gate passes. ``fields`` (3, n_terms) are the sample's canonical term fields, column k
    term k's. The cache key, the library, fixes whether the time is an input (``library.time_dependent``).

    Arrays bound to the buffer are C-ordered, so a (rows, cols) array is the column-major storage of its
    transpose: P is passed as P^T (the same matrix, as P is symmetric, but the prior need only be so to
    round-off), and ``fields`` reads as the (n_terms, 3) array of :meth:`CandidateLibrary.evaluate`.
    """
    units = library.units
    n = len(coef_idx)
    state = ca.SX.sym("state_si", 6)
    accel = ca.SX.sym("accel_si", 3)
    theta = ca.SX.sym("theta", n)
    p = ca.SX.sym("p_t", n, n).T
    scale = ca.SX.sym("scale", n)
    fixed = ca.SX.sym("fixed", library.n_coefficients)
    r_var = ca.SX.sym("r_var")
    forgetting = ca.SX.sym("forgetting")
    bound = ca.SX.sym("bound")
    timed = library.time_dependent
    t_si = ca.SX.sym("t_si")
    fields = library.casadi_fields(
        ca.vertcat(state[:3] * (1.0 / units.length_unit), state[3:] * (1.0 / units.velocity_unit)),
        t_si * (1.0 / units.time_unit) if timed else None,
    )
    # The three rows of the regression matrix; per axis, coefficient 3k + i multiplies f_k,i on axis i only.
    rows = ca.horzcat(*(ca.diag(fields[:, k]) for k in range(library.n_terms))) if library.per_axis else fields
    y = accel * (1.0 / units.acceleration_unit) - rows @ fixed  # minus the fixed terms' contribution
    h = rows[:, list(coef_idx)] @ ca.diag(scale)  # regressors of the normalised coefficients
    lam = ca.fmin(1.0, ca.fmax(forgetting, ca.trace(p) / bound))  # lambda_eff, the wind-up guard
    p_prior = p * (1.0 / lam)
    ph = p_prior @ h.T
    nu = y - h @ theta
    # S^-1 = L^-T D^-1 L^-1 from S = L D L^T (unit lower L, no reordering, no square roots). S is positive
    # definite in exact arithmetic, but round-off in a poorly excited P can make it slightly indefinite: a
    # Cholesky factor then does not exist and the filter stalls, while LDL^T, like LU, carries on.
    d, l_t, _ = ca.ldl(h @ ph + r_var * ca.SX.eye(3), False)  # False: no AMD reordering; l_t: L^T - I
    low = l_t.T + ca.SX.eye(3)
    s_inv = ca.solve(low.T, ca.diag(1.0 / d) @ ca.solve(low, ca.SX.eye(3)))
    w = s_inv @ nu
    gain = ph @ s_inv
    a = ca.SX.eye(n) - gain @ h
    p_next = a @ p_prior @ a.T + r_var * (gain @ gain.T)
    inputs = [state, accel, theta, p.T, scale, fixed, r_var, forgetting, bound]
    names = ["state_si", "accel_si", "theta", "p_t", "scale", "fixed", "r_var", "forgetting", "bound"]
    if timed:
        inputs, names = [*inputs, t_si], [*names, "t_si"]
    return ca.Function(
        "rsindy_step",
        inputs,
        [ca.dot(nu, w), theta + ph @ w, (0.5 * (p_next + p_next.T)).T, fields],
        names,
        ["nis", "theta_next", "p_next_t", "fields"],
        {"cse": True},
    )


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
        library_epoch: the sample time [s] of the library's epoch (where theta = theta0 for a rotating body),
            as the navigation filter's; only a time-dependent library uses it.

    Use :meth:`from_prior_sigma` to give one prior standard deviation per term.
    """

    def __init__(
        self,
        model: SindyModel,
        terms: Sequence[str],
        prior_covariance: np.ndarray,
        config: RlsConfig = RlsConfig(),
        library_epoch: float = 0.0,
    ) -> None:
        library = model.library
        if not terms:
            raise ValueError("terms must name at least one term to estimate")
        if not math.isfinite(library_epoch):
            raise ValueError(f"library_epoch must be a finite time in seconds, got {library_epoch!r}")
        self.library_epoch = float(library_epoch)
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

        sigma_c = config.measurement_sigma * (1.0 / library.units.acceleration_unit)
        self._gate = math.inf if config.gate_probability is None else float(chi2.isf(config.gate_probability, 3))
        bound = config.max_normalized_trace
        trace_bound = float(self._p.trace()) if bound is None else float(bound)
        # The step's arguments and results, bound once to its buffer, which reads and writes these arrays'
        # memory (so they live as long as it does): theta_n and P are the estimator's state and the step's
        # inputs at once. A call copies the sample in and, if the gate passes, theta and P out.
        self._state_in, self._accel_in = np.zeros(6), np.zeros(3)
        state = [self._state_in, self._accel_in, self._theta_n, self._p, self._scale, self._fixed_coefficients]
        constants = [np.array([v]) for v in (sigma_c * sigma_c, config.forgetting_factor, trace_bound)]
        # A time-dependent library's step reads the sample time [s since the library epoch] from here.
        self._time_in: np.ndarray | None = np.zeros(1) if library.time_dependent else None
        self._step_args = state + constants + ([self._time_in] if self._time_in is not None else [])
        self._nis, self._theta_next, self._p_next = np.zeros(1), np.zeros(n), np.zeros((n, n))
        self._fields_out = np.zeros((library.n_terms, 3))
        self._step_results = [self._nis, self._theta_next, self._p_next, self._fields_out]
        self._step_buffer, self._step = rls_step_function(library, tuple(int(i) for i in self._coef_idx)).buffer()
        for i, arr in enumerate(self._step_args):
            self._step_buffer.set_arg(i, arr.data)  # type: ignore[call-arg]  # casadi's stub lists the size the buffer carries
        for i, arr in enumerate(self._step_results):
            self._step_buffer.set_res(i, arr.data)  # type: ignore[call-arg]
        self.n_accepted = 0
        self.n_rejected = 0
        self.last_nis = math.nan
        self.last_fields: np.ndarray | None = None  # (n_terms, 3) canonical fields of the last sample

    @classmethod
    def from_prior_sigma(
        cls,
        model: SindyModel,
        prior_sigma: Mapping[str, float],
        config: RlsConfig = RlsConfig(),
        library_epoch: float = 0.0,
    ) -> RecursiveSindy:
        """Estimate the terms named in ``prior_sigma``, each with that prior standard deviation (canonical)."""
        per = 3 if model.library.per_axis else 1
        variances = []
        for name, sigma in prior_sigma.items():
            if not (sigma > 0.0 and math.isfinite(sigma)):
                raise ValueError(f"prior_sigma[{name!r}] must be positive and finite, got {sigma!r}")
            variances.extend([sigma * sigma] * per)
        return cls(model, tuple(prior_sigma), np.asarray(variances), config, library_epoch)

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
    def update(
        self, state_si: Sequence[float] | np.ndarray, accel_si: Sequence[float] | np.ndarray, t_s: float | None = None
    ) -> bool:
        """Assimilate one sample.

        Args:
            state_si: [x, y, z, vx, vy, vz] in m and m/s.
            accel_si: natural acceleration (measured minus known thrust) [m/s^2], shape (3,).
            t_s: the sample's time [s] (the fields are evaluated at ``t_s - library_epoch``); required for a
                time-dependent library, ignored otherwise.

        Returns:
            True if the sample was accepted, False if the chi-square gate rejected it.
        """
        if self._time_in is not None:
            if t_s is None:
                raise TimeRequiredError(
                    "RecursiveSindy.update: the library is time-dependent; pass t_s, the sample time [s] "
                    f"(the fields take t_s - library_epoch, library_epoch = {self.library_epoch} s)"
                )
            self._time_in[0] = float(t_s) - self.library_epoch
        self._state_in[...] = state_si
        self._accel_in[...] = accel_si
        self._step()
        self.last_fields = self._fields_out.copy()
        nis = float(self._nis[0])  # normalised innovation squared, chi-square(3)
        self.last_nis = nis
        if not nis <= self._gate:  # also rejects NaN
            self.n_rejected += 1
            return False
        self._theta_n[...] = self._theta_next
        self._p[...] = self._p_next
        self.n_accepted += 1
        return True
