"""Orbit navigation: an extended Kalman filter with dynamic model compensation (DMC).

State (9): position r [m], velocity v [m/s] and an empirical acceleration w [m/s^2] modelled as a
first-order Gauss-Markov process per axis of the RTN frame (or ECI) (Tapley, Schutz & Born, *Statistical
Orbit Determination*, sec. 4.9):

    dr/dt = v
    dv/dt = a_model(r, v) + C(r, v) w + u  u: commanded thrust acceleration, known, piecewise constant
    dw/dt = -w / tau + eta,                eta: white noise of PSD q; C: RTN -> ECI (or identity)

q = 2 sigma_m^2 / tau_m comes from the size sigma_m and correlation time tau_m of the acceleration the force
model misses; tau (one orbit) is longer than tau_m so that the orbit-mean part (drag) is not shrunk toward
zero (see :class:`NavigationConfig` and ``docs/navigation.md``).

``a_model`` is a :class:`controllers.kernel.library.SindyModel` - by default two-body + J2 with the theoretical
coefficients, or the currently deployed identified model (:meth:`NavigationFilter.set_force_model`). Its
CasADi expression comes from the library's term definitions, and CasADi differentiates one RK4 step to
give the state transition matrix, so no force model is written twice.

The filter is filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` (Joseph-form update), driven by
:class:`NavigationFilter`, which adds what a flight filter needs: a chi-square innovation gate,
prediction-only steps for missing (NaN) fixes, covariance repair, divergence detection with
re-initialisation, and :class:`NavigationEvent` records for the recorder.

The natural acceleration handed to identification is ``a_natural = a_model(x) + C w`` (no thrust), with
its covariance propagated through its Jacobian.

Internally the state is scaled (m, mm/s, um/s^2) so that the covariance entries are of order one;
everything public is SI.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import casadi as ca
import numpy as np
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from controllers.kernel.library import CandidateLibrary, SindyModel, default_library
from controllers.kernel.units import EARTH, PlanetConstants
from controllers.kernel.frames import rtn_basis
from controllers.navigation.measurements import GnssFix

__all__ = [
    "NavigationError",
    "NavigationDivergenceWarning",
    "NavigationConfig",
    "NavigationEvent",
    "NavigationEstimate",
    "NavigationCounters",
    "NavigationFilter",
    "two_body_j2_model",
    "dmc_process_noise",
]

# SI value of one internal unit for [r, v, w]: m, mm/s, um/s^2.
_STATE_SCALE = np.array([1.0] * 3 + [1e-3] * 3 + [1e-6] * 3)
_N_STATES = 9
_N_MEAS = 6


class NavigationError(RuntimeError):
    """Misuse of the navigation filter (e.g. time running backwards)."""


class NavigationDivergenceWarning(UserWarning):
    """The filter was declared diverged and will re-initialise from the next fix."""


@dataclass(frozen=True)
class NavigationConfig:
    """Tuning of the navigation filter (SI units). Defaults: see ``docs/navigation.md`` for the reasoning.

    The DMC process noise comes from what the force model misses, described by two numbers, and is not
    tuned to the sensor: its driving-noise PSD is q = 2 sigma_m^2 / tau_m. The Gauss-Markov decay time is a
    separate, longer constant so that slowly varying parts of the missed acceleration (drag's orbit mean)
    are not shrunk toward zero.

    Attributes:
        unmodelled_acceleration_sigma: sigma_m, RMS per axis of the acceleration the navigation force model
            misses [m/s^2] (two-body + J2 against a degree-8 field + drag at 250 km: about 1e-4).
        unmodelled_correlation_time: tau_m, the 1/e correlation time of that acceleration [s] (about 300 s:
            harmonics up to degree 8 change sign several times per orbit).
        time_constant: Gauss-Markov decay time of the DMC states [s]; one orbit by default.
        dmc_frame: ``"rtn"`` (radial, along-track, cross-track: drag is nearly constant there) or
            ``"inertial"``.
        gate_probability: the innovation gate accepts NIS below the chi-square quantile of this
            probability (dof = number of measured components).
        max_consecutive_rejections: this many gated fixes in a row declare divergence.
        divergence_window: number of accepted fixes over which the mean NIS is watched.
        divergence_nis_ratio: mean NIS / dof above this over a full window declares divergence.
        max_integration_step: longest RK4 step [s]; longer intervals are split.
        initial_acceleration_sigma: initial 1-sigma of the DMC states [m/s^2]; default sigma_m.
        measurement_sigma_floor: smallest 1-sigma used for a position / velocity component [m, m/s], so a
            receiver claiming zero noise cannot make the innovation covariance singular.
    """

    unmodelled_acceleration_sigma: float = 1.0e-4
    unmodelled_correlation_time: float = 300.0
    time_constant: float = 5400.0
    dmc_frame: str = "rtn"
    gate_probability: float = 0.9999
    max_consecutive_rejections: int = 6
    divergence_window: int = 30
    divergence_nis_ratio: float = 5.0
    max_integration_step: float = 10.0
    initial_acceleration_sigma: float | None = None
    measurement_sigma_floor: tuple[float, float] = (1e-3, 1e-6)

    def __post_init__(self) -> None:
        positive = (
            "unmodelled_acceleration_sigma", "unmodelled_correlation_time", "time_constant",
            "max_integration_step", "divergence_nis_ratio",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if self.dmc_frame not in ("rtn", "inertial"):
            raise ValueError(f"dmc_frame must be 'rtn' or 'inertial', got {self.dmc_frame!r}")
        if not (0.0 < self.gate_probability < 1.0):
            raise ValueError(f"gate_probability must be in (0, 1), got {self.gate_probability!r}")
        for name in ("max_consecutive_rejections", "divergence_window"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.initial_acceleration_sigma is not None and not self.initial_acceleration_sigma > 0.0:
            raise ValueError(f"initial_acceleration_sigma must be positive, got {self.initial_acceleration_sigma!r}")
        if len(self.measurement_sigma_floor) != 2 or not all(s > 0.0 for s in self.measurement_sigma_floor):
            raise ValueError(f"measurement_sigma_floor must be two positive sigmas, got {self.measurement_sigma_floor!r}")

    @property
    def process_noise_psd(self) -> float:
        """PSD q of the DMC driving noise [m^2/s^5]: q = 2 sigma_m^2 / tau_m."""
        return 2.0 * self.unmodelled_acceleration_sigma**2 / self.unmodelled_correlation_time

    @property
    def stationary_acceleration_sigma(self) -> float:
        """Stationary 1-sigma of a DMC state [m/s^2]: sqrt(q tau / 2) = sigma_m sqrt(tau / tau_m)."""
        return math.sqrt(0.5 * self.process_noise_psd * self.time_constant)


@dataclass(frozen=True)
class NavigationEvent:
    """Something the recorder should show: time [s], kind (short identifier) and a readable message.

    Kinds: ``initialized``, ``outlier_rejected``, ``covariance_repaired``, ``divergence_reset``,
    ``force_model_changed``.
    """

    time_s: float
    kind: str
    message: str


@dataclass(frozen=True)
class NavigationEstimate:
    """The filter output at one fix epoch (SI units).

    Attributes:
        t: epoch [s].
        x: position and velocity (6,) [m, m/s] (NaN before initialisation).
        P: covariance of ``x`` (6, 6).
        a_natural: natural (non-thrust) acceleration a_model(x) + C w (3,) [m/s^2], ECI, for identification.
        P_a: covariance of ``a_natural`` (3, 3).
        nis: normalised innovation squared of this fix (NaN when no fix was processed).
        accepted: the fix was used (initialisation or update).
        events: what happened since the previous estimate.
        empirical_acceleration: the DMC acceleration C w (3,) [m/s^2], rotated to ECI.
        P_full: covariance of [r, v, w] (9, 9), w in the DMC frame (RTN by default).
        measured_components: number of finite fix components (0 for a missing fix); the NIS dof.
        initialized: False until the first complete fix.
    """

    t: float
    x: np.ndarray
    P: np.ndarray
    a_natural: np.ndarray
    P_a: np.ndarray
    nis: float
    accepted: bool
    events: tuple[NavigationEvent, ...]
    empirical_acceleration: np.ndarray
    P_full: np.ndarray
    measured_components: int
    initialized: bool


@dataclass
class NavigationCounters:
    """Running totals for reports and tests."""

    updates: int = 0
    rejected: int = 0
    missing: int = 0
    resets: int = 0
    covariance_repairs: int = 0


def two_body_j2_model(
    library: CandidateLibrary | None = None, body: PlanetConstants = EARTH, include_j2: bool = True
) -> SindyModel:
    """The fixed navigation force model: central gravity and J2 with their theoretical coefficients.

    Args:
        library: the library to express it in (default: the default library with a 250 km drag reference,
            which does not matter here because drag is inactive).
        body: planet constants for the theoretical coefficients.
        include_j2: False gives the two-body model, for a plant whose field is a point mass.
    """
    lib = library or default_library(reference_radius=body.equatorial_radius + 250e3, scale_height=45.546e3, body=body)
    theory = lib.theoretical_coefficients(body)
    names = ("gravity", "j2") if include_j2 else ("gravity",)
    values = {name: float(theory.reshape(lib.n_terms, -1)[lib.index(name)][0]) for name in names}
    return SindyModel.from_terms(lib, values, theory=theory, label="two-body + J2" if include_j2 else "two-body")


@lru_cache(maxsize=64)
def _dmc_process_noise_cached(dt: float, time_constant: float, psd: float) -> np.ndarray:
    beta = 1.0 / time_constant
    a = np.zeros((3, 3))
    a[0, 1] = a[1, 2] = 1.0
    a[2, 2] = -beta
    g = np.array([[0.0], [0.0], [1.0]])
    # Van Loan (1978): expm([[-A, G q G^T], [0, A^T]] dt) = [[., Phi^-1 Q], [0, Phi^T]].
    m = np.zeros((6, 6))
    m[:3, :3] = -a
    m[:3, 3:] = psd * (g @ g.T)
    m[3:, 3:] = a.T
    e = scipy.linalg.expm(m * dt)
    phi = e[3:, 3:].T
    q = phi @ e[:3, 3:]
    q = 0.5 * (q + q.T)
    q.setflags(write=False)
    return q


def dmc_process_noise(dt: float, time_constant: float, psd: float) -> np.ndarray:
    """Discrete process noise of one axis' [r, v, w] over ``dt`` from the continuous DMC model (3, 3), SI.

    Exact for r' = v, v' = w, w' = -w/tau + eta with E[eta eta] = psd * delta (Van Loan's method); the
    gravity gradient's contribution over a fix interval is neglected, as usual for DMC.

    Args:
        dt: interval [s].
        time_constant: Gauss-Markov decay time tau [s].
        psd: q [m^2/s^5].
    """
    return _dmc_process_noise_cached(float(dt), float(time_constant), float(psd))


class _BufferedFunction:
    """Calls a dense CasADi function through its buffer interface (~1 us instead of ~20 us per call).

    Outputs are returned as fresh arrays, matrices in their (rows, cols) shape.
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self._buffer, self._evaluate = function.buffer()
        self._inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._shapes = [function.size_out(i) for i in range(function.n_out())]
        for i, arr in enumerate(self._inputs):
            self._buffer.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self._outputs):
            self._buffer.set_res(i, memoryview(arr))

    def __call__(self, *args) -> list[np.ndarray]:
        for arr, value in zip(self._inputs, args):
            arr[:] = value
        self._evaluate()
        # CasADi stores matrices column-major.
        return [out.reshape(shape, order="F").copy() for out, shape in zip(self._outputs, self._shapes)]


class _DmcExtendedKalmanFilter(ExtendedKalmanFilter):
    """filterpy's EKF with the prediction of x (and F = the STM) done by a CasADi RK4 step."""

    def __init__(self, step_function: _BufferedFunction) -> None:
        super().__init__(dim_x=_N_STATES, dim_z=_N_MEAS)
        self.x = np.zeros(_N_STATES)
        self.step_function = step_function
        self.step_inputs: tuple = ()

    def predict_x(self, u=0) -> None:
        # filterpy's predict() calls this first, then P = F P F^T + Q with the F set here.
        x_next, phi = self.step_function(self.x, *self.step_inputs)
        self.x = x_next.reshape(-1)
        self.F = phi


def _rtn_to_eci(x_si):
    """Matrix whose columns are the radial, along-track and cross-track unit vectors of the state."""
    r, v = x_si[0:3], x_si[3:6]
    e_r = r / ca.norm_2(r)
    h = ca.cross(r, v)
    e_n = h / ca.norm_2(h)
    e_t = ca.cross(e_n, e_r)
    return ca.horzcat(e_r, e_t, e_n)


@lru_cache(maxsize=16)
def _build_functions(
    library: CandidateLibrary, active: tuple[bool, ...], frame: str
) -> tuple[ca.Function, ca.Function]:
    """CasADi functions on the scaled state: one RK4 step with its Jacobian, and a_natural with its Jacobian.

    step(s, u_si, xi, h, tau) -> (s_next, d s_next / d s);
    natural(s, xi) -> (a_natural_si, d a_natural / d s, empirical acceleration in ECI).
    Inactive terms get a constant zero coefficient, so CasADi drops them from the graph (the step costs
    about half as much for two-body + J2 as with all five default terms); ``xi`` keeps its full length.
    """
    units = library.units
    scale = ca.DM(_STATE_SCALE)
    s = ca.SX.sym("s", _N_STATES)
    u = ca.SX.sym("u", 3)
    xi_full = ca.SX.sym("xi", library.n_coefficients)
    per_term = library.n_coefficients // library.n_terms
    mask = ca.DM(np.repeat(np.asarray(active, dtype=float), per_term))
    xi_used = xi_full * mask
    h = ca.SX.sym("h")
    tau = ca.SX.sym("tau")

    def model_acceleration(x_si):
        x_c = ca.vertcat(x_si[0:3] / units.length_unit, x_si[3:6] / units.velocity_unit)
        return library.casadi_acceleration(x_c, xi_used) * units.acceleration_unit

    def empirical_eci(x_si):
        return _rtn_to_eci(x_si) @ x_si[6:9] if frame == "rtn" else x_si[6:9]

    def rhs(s_):
        x_si = s_ * scale
        a = model_acceleration(x_si) + empirical_eci(x_si) + u
        dx_si = ca.vertcat(x_si[3:6], a, -x_si[6:9] / tau)
        return dx_si / scale

    k1 = rhs(s)
    k2 = rhs(s + 0.5 * h * k1)
    k3 = rhs(s + 0.5 * h * k2)
    k4 = rhs(s + h * k3)
    s_next = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    stm = ca.densify(ca.jacobian(s_next, s))  # exact derivative of the discrete RK4 map
    step = ca.Function("dmc_rk4_step", [s, u, xi_full, h, tau], [s_next, stm], {"cse": True})

    x_si = s * scale
    w_eci = empirical_eci(x_si)
    a_nat = model_acceleration(x_si) + w_eci
    natural = ca.Function(
        "dmc_natural_acceleration", [s, xi_full], [a_nat, ca.densify(ca.jacobian(a_nat, s)), w_eci], {"cse": True}
    )
    return step, natural


class NavigationFilter:
    """EKF with dynamic model compensation on GNSS position/velocity fixes.

    Typical loop (``u`` is the thrust acceleration commanded over the interval ending at the fix)::

        nav = NavigationFilter()
        for fix, u in ...:
            estimate = nav.step(fix, u)

    Args:
        config: tuning.
        force_model: the navigation force model (default :func:`two_body_j2_model`).
    """

    def __init__(self, config: NavigationConfig = NavigationConfig(), force_model: SindyModel | None = None) -> None:
        self.config = config
        self.counters = NavigationCounters()
        self._model = force_model or two_body_j2_model()
        self._step_fn, self._natural_fn = self._functions_for(self._model, config.dmc_frame)
        self._xi = np.asarray(self._model.coefficients, dtype=float)
        self._ekf = _DmcExtendedKalmanFilter(self._step_fn)
        self._t: float | None = None
        self._initialized = False
        self._consecutive_rejections = 0
        self._nis_window: deque[float] = deque(maxlen=config.divergence_window)
        self._pending_events: list[NavigationEvent] = []
        self._gate_bounds = {k: float(chi2.ppf(config.gate_probability, k)) for k in range(1, _N_MEAS + 1)}
        self._q_scale = np.outer(1.0 / _STATE_SCALE, 1.0 / _STATE_SCALE)
        self._q_cache: dict[float, np.ndarray] = {}

    # --- properties ----------------------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        return self._initialized

    @property
    def t(self) -> float | None:
        """Epoch of the current estimate [s] (None before the first fix)."""
        return self._t

    @property
    def force_model(self) -> SindyModel:
        return self._model

    @property
    def state(self) -> np.ndarray:
        """[r, v, w] (9,) in SI; w in the DMC frame (``config.dmc_frame``)."""
        return self._ekf.x * _STATE_SCALE

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of [r, v, w] (9, 9) in SI; w in the DMC frame."""
        return self._ekf.P * np.outer(_STATE_SCALE, _STATE_SCALE)

    def gate_bound(self, dof: int = _N_MEAS) -> float:
        """The NIS acceptance bound for ``dof`` measured components."""
        return self._gate_bounds[dof]

    # --- model ---------------------------------------------------------------------------------------
    def set_force_model(self, model: SindyModel, t: float | None = None) -> None:
        """Navigate with ``model`` from now on (e.g. the newly deployed identified model).

        The empirical acceleration is shifted by the change of the model acceleration at the current state,
        so that a_natural stays continuous and the DMC state keeps meaning "what the model misses".
        """
        a_old = self._model_acceleration_si() if self._initialized else None
        self._step_fn, self._natural_fn = self._functions_for(model, self.config.dmc_frame)
        self._ekf.step_function = self._step_fn
        self._model = model
        self._xi = np.asarray(model.coefficients, dtype=float)
        if a_old is not None:
            shift = a_old - self._model_acceleration_si()
            if self.config.dmc_frame == "rtn":
                x = self.state
                shift = rtn_basis(x[:3], x[3:6]) @ shift
            self._ekf.x[6:9] += shift / _STATE_SCALE[6:9]
        when = self._t if t is None else float(t)
        self._event(when if when is not None else math.nan, "force_model_changed", f"navigation model: {model.label}")

    # --- filter steps --------------------------------------------------------------------------------
    def initialize(self, fix: GnssFix) -> None:
        """Start from a complete fix: x = z, w = 0, P from the fix sigmas and the DMC prior."""
        if not fix.available:
            raise NavigationError(f"cannot initialise from an incomplete fix at t = {fix.t} s")
        sigma_w = self.config.initial_acceleration_sigma or self.config.unmodelled_acceleration_sigma
        sigma = np.concatenate([self._measurement_sigma(fix), np.full(3, sigma_w)]) / _STATE_SCALE
        self._ekf.x = np.concatenate([np.asarray(fix.z, float), np.zeros(3)]) / _STATE_SCALE
        self._ekf.P = np.diag(sigma**2)
        self._t = float(fix.t)
        self._initialized = True
        self._consecutive_rejections = 0
        self._nis_window.clear()
        self._event(fix.t, "initialized", "filter initialised from a GNSS fix")

    def predict(self, t: float, thrust_acceleration: Sequence[float] | None = None) -> None:
        """Propagate state and covariance to ``t`` [s] under a constant thrust acceleration [m/s^2]."""
        if not self._initialized:
            raise NavigationError("predict() before the filter was initialised")
        dt = float(t) - self._t
        if dt < 0.0:
            raise NavigationError(f"time runs backwards: estimate at {self._t} s, asked for {t} s")
        if dt == 0.0:
            return
        u = np.zeros(3) if thrust_acceleration is None else np.asarray(thrust_acceleration, float).reshape(3)
        n_sub = max(1, math.ceil(dt / self.config.max_integration_step - 1e-9))
        h = dt / n_sub
        self._ekf.Q = self._process_noise(h)
        self._ekf.step_inputs = (u, self._xi, h, self.config.time_constant)
        for _ in range(n_sub):
            self._ekf.predict()
        self._t = float(t)

    def step(self, fix: GnssFix, thrust_acceleration: Sequence[float] | None = None) -> NavigationEstimate:
        """Process one fix epoch: propagate to ``fix.t``, then gate and update with the finite components.

        Never raises for bad data: a missing fix is a prediction-only step, an outlier is gated out, and a
        diverged filter restarts from the next complete fix.
        """
        if not self._initialized:
            if fix.available:
                self.initialize(fix)
                return self._estimate(math.nan, True, _N_MEAS)
            self._t = float(fix.t) if self._t is None else max(self._t, float(fix.t))
            return self._estimate(math.nan, False, int(np.isfinite(fix.z).sum()))

        self.predict(fix.t, thrust_acceleration)
        measured = np.flatnonzero(np.isfinite(fix.z))
        if measured.size == 0:
            self.counters.missing += 1
            self._check_covariance()
            return self._estimate(math.nan, False, 0)
        nis, accepted = self._gated_update(fix, measured)
        return self._estimate(nis, accepted, measured.size)

    def current_estimate(self) -> NavigationEstimate:
        """The estimate at the current epoch without new data (pending events are handed out with it)."""
        return self._estimate(math.nan, False, 0)

    # --- internals -----------------------------------------------------------------------------------
    @staticmethod
    def _functions_for(model: SindyModel, frame: str) -> tuple[_BufferedFunction, _BufferedFunction]:
        # Buffers are per filter instance (they hold the argument arrays); the graphs are cached.
        step, natural = _build_functions(model.library, tuple(bool(a) for a in model.active), frame)
        return _BufferedFunction(step), _BufferedFunction(natural)

    def _gated_update(self, fix: GnssFix, measured: np.ndarray) -> tuple[float, bool]:
        ekf = self._ekf
        h = np.zeros((measured.size, _N_STATES))
        h[np.arange(measured.size), measured] = 1.0
        z = np.asarray(fix.z, float)[measured] / _STATE_SCALE[measured]
        r = np.diag((self._measurement_sigma(fix)[measured] / _STATE_SCALE[measured]) ** 2)
        # Innovation y = z - H x and its covariance S = H P H^T + R, checked before filterpy updates.
        y = z - ekf.x[measured]
        s = ekf.P[np.ix_(measured, measured)] + r
        nis = float(y @ np.linalg.solve(s, y))
        if nis > self._gate_bounds[measured.size]:
            self._check_covariance()
            self._reject(fix, nis, measured.size)
            return nis, False
        ekf.update(z, HJacobian=lambda _x: h, Hx=lambda x: h @ x, R=r)
        self.counters.updates += 1
        self._consecutive_rejections = 0
        self._check_covariance()
        self._watch_nis(fix, nis / measured.size)
        return nis, True

    def _reject(self, fix: GnssFix, nis: float, dof: int) -> None:
        self.counters.rejected += 1
        self._consecutive_rejections += 1
        bound = self._gate_bounds[dof]
        self._event(fix.t, "outlier_rejected", f"fix gated out: NIS {nis:.3g} > {bound:.3g} (dof {dof})")
        if self._consecutive_rejections >= self.config.max_consecutive_rejections:
            self._declare_divergence(fix, f"{self._consecutive_rejections} consecutive fixes gated out")

    def _watch_nis(self, fix: GnssFix, nis_per_dof: float) -> None:
        self._nis_window.append(nis_per_dof)
        if len(self._nis_window) == self._nis_window.maxlen:
            mean = sum(self._nis_window) / len(self._nis_window)
            if mean > self.config.divergence_nis_ratio:
                self._declare_divergence(fix, f"mean NIS/dof {mean:.3g} over {len(self._nis_window)} fixes")

    def _declare_divergence(self, fix: GnssFix, reason: str) -> None:
        """Drop the state; restart from this fix if it is complete (the filter, not the fixes, is off), else
        from the next complete one (estimates are NaN until then)."""
        self.counters.resets += 1
        self._initialized = False
        source = "this fix" if fix.available else "the next complete fix"
        message = f"filter diverged ({reason}); re-initialising from {source}"
        self._event(fix.t, "divergence_reset", message)
        if self.counters.resets == 1:  # later resets are reported as events only, not as a warning storm
            warnings.warn(f"t = {fix.t:.1f} s: {message}", NavigationDivergenceWarning, stacklevel=4)
        if fix.available:
            self.initialize(fix)

    def _check_covariance(self) -> None:
        """Symmetrise P; if it lost symmetry beyond round-off or is not positive definite, repair and report."""
        p = self._ekf.P
        asymmetry = float(np.max(np.abs(p - p.T)) / max(np.max(np.abs(np.diag(p))), 1e-300))
        p = 0.5 * (p + p.T)
        problem = f"asymmetry {asymmetry:.2e}" if asymmetry > 1e-8 else None
        try:
            np.linalg.cholesky(p)
        except np.linalg.LinAlgError:
            eigenvalues, vectors = np.linalg.eigh(p)
            floor = 1e-12 * max(float(eigenvalues.max()), 1e-300)
            p = (vectors * np.maximum(eigenvalues, floor)) @ vectors.T
            problem = f"not positive definite (smallest eigenvalue {eigenvalues.min():.2e})"
        self._ekf.P = p
        if problem is not None:
            self.counters.covariance_repairs += 1
            self._event(self._t, "covariance_repaired", f"covariance repaired: {problem}")

    def _process_noise(self, h: float) -> np.ndarray:
        """Q over one RK4 step in scaled units: the per-axis DMC block placed on the x, y, z triples."""
        q = self._q_cache.get(h)
        if q is None:
            if len(self._q_cache) > 64:
                self._q_cache.clear()
            q = self._q_cache[h] = self._assemble_process_noise(h)
        return q

    def _assemble_process_noise(self, h: float) -> np.ndarray:
        q_axis = dmc_process_noise(h, self.config.time_constant, self.config.process_noise_psd)
        q = np.zeros((_N_STATES, _N_STATES))
        for axis in range(3):
            idx = [axis, axis + 3, axis + 6]
            q[np.ix_(idx, idx)] = q_axis
        return q * self._q_scale

    def _measurement_sigma(self, fix: GnssFix) -> np.ndarray:
        floor = np.repeat(np.asarray(self.config.measurement_sigma_floor, float), 3)
        sigma = np.asarray(fix.sigma, float).reshape(_N_MEAS)
        return np.maximum(np.where(np.isfinite(sigma), sigma, floor), floor)

    def _model_acceleration_si(self) -> np.ndarray:
        a_nat, _, w_eci = self._natural_si(self._ekf.x)
        return a_nat - w_eci

    def _natural_si(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """a_natural (3,), its Jacobian on the scaled state (3, 9) and the empirical acceleration in ECI (3,)."""
        a, jac, w_eci = self._natural_fn(s, self._xi)
        return a.reshape(3), jac, w_eci.reshape(3)

    def _event(self, t: float | None, kind: str, message: str) -> None:
        self._pending_events.append(NavigationEvent(math.nan if t is None else float(t), kind, message))

    def _estimate(self, nis: float, accepted: bool, measured_components: int) -> NavigationEstimate:
        events, self._pending_events = tuple(self._pending_events), []
        t = math.nan if self._t is None else self._t
        if not self._initialized:
            nan6, nan3 = np.full(6, np.nan), np.full(3, np.nan)
            return NavigationEstimate(
                t, nan6, np.full((6, 6), np.nan), nan3, np.full((3, 3), np.nan), nis, accepted, events,
                nan3.copy(), np.full((9, 9), np.nan), measured_components, False,
            )
        x = self.state
        p_full = self.covariance
        a_nat, jac_scaled, w_eci = self._natural_si(self._ekf.x)
        # P_a = J P J^T with J = d a_natural / d s on the scaled state.
        p_a = jac_scaled @ self._ekf.P @ jac_scaled.T
        return NavigationEstimate(
            t, x[:6], p_full[:6, :6], a_nat, 0.5 * (p_a + p_a.T), nis, accepted, events,
            w_eci, p_full, measured_components, True,
        )
