"""filterpy's extended Kalman filter driven by the compiled functions (:mod:`controllers.navigation.compiled`).

Each function is bound, through CasADi's buffer interface, to NumPy arrays that live as long as the filter
(:class:`Buffered`), so a step is a handful of copies and four C calls (about 20 us) with no conversion and
no allocation. The filter object stays filterpy's state holder (x, P, F, Q and the prior and posterior
copies), with filterpy's Joseph-form update as the fallback for a covariance the compiled update refuses.
"""

from __future__ import annotations

import math
from typing import Protocol, cast

import casadi as ca
import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from controllers.kernel.library import SindyModel
from controllers.navigation.compiled import FilterFunctions, filter_functions
from controllers.navigation.config import N_MEAS, N_STATES, STATE_SCALE, NavigationConfig
from controllers.navigation.measurements import GnssFix

__all__ = ["Buffered", "FunctionBuffers", "DmcExtendedKalmanFilter", "MeasurementNoise"]


class _BufferBinding(Protocol):
    """The binding half of ``ca.FunctionBuffer`` as it is called at runtime.

    The SWIG binding takes the size from the buffer itself: ``set_arg(i, memoryview)``. casadi's stub lists the
    size as a separate argument, which the binding refuses, so the buffer is typed by this protocol instead.
    """

    def set_arg(self, i: int, a: memoryview, /) -> None: ...

    def set_res(self, i: int, a: memoryview, /) -> None: ...


class Buffered:
    """One CasADi function bound, through its buffer interface, to arrays that live as long as it does.

    Callers write the inputs in place, call, and read the outputs in place: no conversion and no allocation
    per call. The arrays are C-ordered, i.e. a (n, m) array is the column-major storage of its transpose, so
    the filter's functions take and return transposed matrices (:mod:`controllers.navigation.compiled`).
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.args = [np.zeros(_shape(function.size_in(i))) for i in range(function.n_in())]
        self.results = [np.zeros(_shape(function.size_out(i))) for i in range(function.n_out())]
        buffer, self._evaluate = function.buffer()
        self._buffer = cast(_BufferBinding, buffer)
        for i, arr in enumerate(self.args):
            self._buffer.set_arg(i, arr.data)  # arr.data: the memoryview of the array's own memory
        for i, arr in enumerate(self.results):
            self._buffer.set_res(i, arr.data)

    def __call__(self) -> None:
        self._evaluate()


def _shape(size: tuple[int, int]) -> tuple[int, ...]:
    """NumPy shape of a dense CasADi argument: vectors 1-D, matrices (cols, rows) (C order = transposed)."""
    rows, cols = size
    return (rows * cols,) if 1 in (rows, cols) else (cols, rows)


class FunctionBuffers:
    """A filter instance's buffers of its four functions (``functions``, shared by every filter of the same
    model and state layout: :func:`controllers.navigation.compiled.filter_functions`).

    The inputs that change per call are written by the caller; ``xi`` (both copies) and ``tau`` when the
    functions are bound, and the measurement mask only when the set of measured components changes.
    """

    def __init__(self, functions: FilterFunctions) -> None:
        self.functions = functions
        self.predict, self.update, self.check, self.natural = (Buffered(f) for f in functions)
        self.s, self.p, self.u, self.xi, self.h, self.tau, self.q = self.predict.args[:7]
        # A time-dependent force model's functions take one more input, the epoch [s since the library epoch]:
        # the start of the RK4 step (predict) and the estimate's epoch (natural). None for a time-free model.
        self.time_dependent = self.predict.function.n_in() == 8
        self.t0: np.ndarray | None = self.predict.args[7] if self.time_dependent else None
        self.s_next, self.f, self.p_next = self.predict.results
        self.update_s, self.update_p, self.z, self.r, self.mask = self.update.args
        self.nis, self.gain_valid, self.s_post, self.p_post, self.log_det_s = self.update.results
        self.mask.fill(1.0)
        self.mask_full = True
        (self.check_p,) = self.check.args
        self.p_symmetric, self.asymmetry, self.positive_definite = self.check.results
        self.natural_s, self.natural_p, self.natural_xi = self.natural.args[:3]
        self.natural_t: np.ndarray | None = self.natural.args[3] if self.time_dependent else None
        self.a_natural, self.w_eci, self.p_a = self.natural.results

    @classmethod
    def for_model(cls, model: SindyModel, config: NavigationConfig) -> FunctionBuffers:
        """Buffers of the functions for ``model`` and the state layout of ``config``, with the coefficients and
        tau written in. Buffers are per filter instance (they hold the argument arrays); the functions are
        shared."""
        functions = cls(
            filter_functions(
                model.library,
                tuple(bool(a) for a in model.active),
                config.dmc_frame,
                config.has_bias,
                config.periodic_harmonics,
                config.periodic_phase_rotation,
            )
        )
        functions.xi[:] = functions.natural_xi[:] = np.asarray(model.coefficients, dtype=float)
        functions.tau[0] = config.gauss_markov_time_constant
        return functions

    def natural_of(self, x: np.ndarray, p: np.ndarray, t_library: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """a_natural (3,) and the empirical acceleration in ECI (3,) [m/s^2] and P_a (3, 3) [m^2/s^4] of the
        scaled state ``x`` with covariance ``p``, at ``t_library`` [s since the library epoch; used only by a
        time-dependent model]; fresh arrays."""
        if self.natural_t is not None:
            self.natural_t[0] = t_library
        np.copyto(self.natural_s, x)
        np.copyto(self.natural_p, p)
        self.natural()
        return self.a_natural.copy(), self.w_eci.copy(), self.p_a.copy()


class DmcExtendedKalmanFilter(ExtendedKalmanFilter):
    """filterpy's EKF with its prediction and its measurement update each done by one compiled CasADi call.

    The filter object stays the state holder: ``x``, ``P``, ``F``, ``Q``, ``z`` and the prior / posterior
    copies are filterpy's attributes, updated in place. :meth:`predict` is filterpy's (x = f(x), F = df/dx,
    P = F P F^T + Q); :meth:`innovate` + :meth:`accept` are filterpy's Joseph-form :meth:`update` for an H
    that selects the measured components of a GNSS fix, split so that the caller can gate on the NIS
    before the posterior is taken. filterpy's own :meth:`update` remains for a non-positive-definite S.
    """

    P: np.ndarray
    _fallback: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (idx, z, R) of filterpy's update

    def __init__(self, functions: FunctionBuffers, n_states: int = N_STATES) -> None:
        super().__init__(dim_x=n_states, dim_z=N_MEAS)
        self.x = np.zeros(n_states)
        self.x_prior, self.x_post = np.zeros(n_states), np.zeros(n_states)
        self.functions = functions

    def predict(self, u=0) -> None:
        """x = f(x), F = df/dx and P = F P F^T + Q from one CasADi call (the RK4 step and its STM).

        The thrust, coefficients and step are the inputs already written to ``functions`` (``u`` unused).
        """
        self.predict_x(u)
        np.copyto(self.P, self.functions.p_next)
        np.copyto(self.x_prior, self.x)
        np.copyto(self.P_prior, self.P)

    def predict_x(self, u=0) -> None:
        """x = f(x) and F = df/dx (filterpy's hook); the same call also leaves F P F^T + Q in ``p_next``."""
        fn = self.functions
        np.copyto(fn.s, self.x)
        np.copyto(fn.p, self.P)
        np.copyto(fn.q, self.Q)
        fn.predict()
        np.copyto(self.x, fn.s_next)
        np.copyto(self.F, fn.f)

    def innovate(self, z_si: np.ndarray, measured: np.ndarray | None, r: np.ndarray) -> tuple[float, float]:
        """NIS and log det S of the fix ``z_si`` (SI, NaN where not measured), with the posterior it would give,
        not yet taken. log det S is NaN where the NIS is not finite.

        ``measured``: boolean mask of the finite components, None for a complete fix; ``r``: the diagonal of R
        (scaled units, all six components). Where the compiled update finds S = H P H^T + R not positive
        definite (a broken P, repaired after the update), the NIS is y^T S^-1 y by a linear solve and
        :meth:`accept` is filterpy's update.
        """
        fn = self.functions
        if measured is None:
            np.copyto(fn.z, z_si)
            if not fn.mask_full:
                fn.mask.fill(1.0)
                fn.mask_full = True
        else:
            np.copyto(fn.z, np.where(measured, z_si, 0.0))
            np.copyto(fn.mask, measured)
            fn.mask_full = False
        np.copyto(fn.r, r)
        np.copyto(fn.update_s, self.x)
        np.copyto(fn.update_p, self.P)
        fn.update()
        if fn.gain_valid[0] == 1.0:
            self._fallback = None
            nis = float(fn.nis[0])
            return nis, float(fn.log_det_s[0]) if math.isfinite(nis) else math.nan
        idx = np.arange(N_MEAS) if measured is None else np.flatnonzero(measured)
        z = z_si[idx] / STATE_SCALE[idx]
        r_matrix = np.diag(r[idx])
        y = z - self.x[idx]
        nis = float(y @ np.linalg.solve(self.P[np.ix_(idx, idx)] + r_matrix, y))
        self._fallback = (idx, z, r_matrix)
        if not math.isfinite(nis):
            return nis, math.nan
        return nis, float(np.linalg.slogdet(self.P[np.ix_(idx, idx)] + r_matrix)[1])

    def accept(self, z_si: np.ndarray) -> None:
        """Take the posterior of the last :meth:`innovate` of ``z_si`` (kept as ``z``, SI):
        x = x + K y, P = (I - K H) P (I - K H)^T + K R K^T."""
        if self._fallback is not None:
            idx, z, r_matrix = self._fallback
            h = np.eye(self.dim_x)[idx]
            self.update(z, HJacobian=lambda _x: h, Hx=lambda x: h @ x, R=r_matrix)
            return
        fn = self.functions
        np.copyto(self.x, fn.s_post)
        np.copyto(self.P, fn.p_post)
        self._log_likelihood = self._likelihood = self._mahalanobis = None
        self.z = z_si
        np.copyto(self.x_post, self.x)
        np.copyto(self.P_post, self.P)

    def repair_covariance(self) -> str | None:
        """Symmetrise P; if it lost symmetry beyond round-off or is not positive definite, repair it (its
        eigenvalues floored at 1e-12 of the largest). Returns what was wrong, or None."""
        fn, p = self.functions, self.P
        np.copyto(fn.check_p, p)
        fn.check()  # max|P - P^T| / max|diag P|, (P + P^T) / 2 and whether its Cholesky factorisation exists
        asymmetry = float(fn.asymmetry[0])
        np.copyto(p, fn.p_symmetric)
        problem = f"asymmetry {asymmetry:.2e}" if asymmetry > 1e-8 else None
        if fn.positive_definite[0] != 1.0:
            eigenvalues, vectors = np.linalg.eigh(p)
            floor = 1e-12 * max(float(eigenvalues.max()), 1e-300)
            p = (vectors * np.maximum(eigenvalues, floor)) @ vectors.T
            problem = f"not positive definite (smallest eigenvalue {eigenvalues.min():.2e})"
        self.P = p
        return problem


class MeasurementNoise:
    """The 1-sigmas and the diagonal of R the filter gives a fix: the receiver's own sigmas, floored, so that a
    receiver claiming zero noise cannot make the innovation covariance singular.

    Args:
        floor: the smallest position and velocity 1-sigma [m, m/s] (``NavigationConfig.measurement_sigma_floor``).
    """

    def __init__(self, floor: tuple[float, float]) -> None:
        self._floor = np.repeat(np.asarray(floor, float), 3)
        self._cache: dict[bytes, np.ndarray] = {}

    def sigma(self, fix: GnssFix) -> np.ndarray:
        """The 1-sigmas (6,) SI of the fix's components (the floor where the receiver gives none)."""
        floor = self._floor
        sigma = np.asarray(fix.sigma, float).reshape(N_MEAS)
        return np.maximum(np.where(np.isfinite(sigma), sigma, floor), floor)

    def diagonal(self, fix: GnssFix) -> np.ndarray:
        """The diagonal of R (6,) in scaled units for all six components; cached per sigma (a receiver reports
        the same sigmas fix after fix). Read-only."""
        key = np.asarray(fix.sigma, float).tobytes()
        r = self._cache.get(key)
        if r is None:
            if len(self._cache) > 64:
                self._cache.clear()
            r = self._cache[key] = (self.sigma(fix) / STATE_SCALE[:N_MEAS]) ** 2
            r.setflags(write=False)
        return r
