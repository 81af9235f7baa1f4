"""Orbit navigation: an extended Kalman filter with dynamic model compensation (DMC).

State (9): position r [m], velocity v [m/s] and an empirical acceleration w [m/s^2] per axis of the RTN
frame (or ECI), dynamic model compensation (Tapley, Schutz & Born, *Statistical Orbit Determination*,
sec. 4.9):

    dr/dt = v
    dv/dt = a_model(r, v) + C(r, v) w + u  u: commanded thrust acceleration, known, piecewise constant
    dw/dt = eta                            eta: white noise of PSD q; C: RTN -> ECI (or identity)

q = 2 sigma_m^2 / tau_m comes from the size sigma_m and correlation time tau_m of the acceleration the force
model misses. By default w is a random walk: nothing pulls it toward zero, so a constant or orbit-mean force
(drag) is not shrunk, as it was by the Gauss-Markov decay dw/dt = -w / tau + eta (``empirical_model =
"gauss-markov"``, tau one orbit: -6.7 % on the default study's drag coefficient). ``"bias+gauss-markov"``
(12 states) models w as Gauss-Markov with tau = tau_m plus a random-walk bias b, a_emp = C (w + b). See
:class:`NavigationConfig` and ``docs/navigation.md`` for the measured trade.

``a_model`` is a :class:`controllers.kernel.library.SindyModel` - by default two-body + J2 with the theoretical
coefficients, or the currently deployed identified model (:meth:`NavigationFilter.set_force_model`). Its
CasADi expression comes from the library's term definitions, and CasADi differentiates one RK4 step to
give the state transition matrix, so no force model is written twice. A time-dependent library (a rotating
small body's C22, :mod:`controllers.kernel.small_body_library`) is evaluated at the epochs of each RK4 stage.

The filter is filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` (Joseph-form update), driven by
:class:`NavigationFilter`, which adds what a flight filter needs: a chi-square innovation gate,
prediction-only steps for missing (NaN) fixes, covariance repair, divergence detection with
re-initialisation, and :class:`NavigationEvent` records for the recorder.

Speed: the filter's arithmetic is four CasADi functions compiled to C once (the project's compile cache,
:func:`controllers.control.ocp_cache.compile_cached`): the prediction (RK4 step, STM and P = F P F^T + Q in
one call), the Joseph-form update with its NIS, the covariance check and a_natural with its covariance.
They are called through their buffer interface on arrays bound once, so a step is a handful of copies and
four C calls (about 20 us); without a C compiler they run uncompiled, with the same results.

The natural acceleration handed to identification is ``a_natural = a_model(x) + C w`` (+ C b; no thrust),
with its covariance propagated through its Jacobian.

Internally the state is scaled (m, mm/s, um/s^2, and um/s^2 for b) so that the covariance entries are of
order one;
everything public is SI.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from itertools import pairwise
from typing import Protocol, cast

import casadi as ca
import numpy as np
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from controllers.control.ocp_cache import NmpcCompilationWarning, compile_cached, default_cache_dir
from controllers.kernel.frames import rtn_basis, rtn_matrix
from controllers.kernel.integrators import rk4_step, rk4_step_timed
from controllers.kernel.library import CandidateLibrary, SindyModel, default_library
from controllers.kernel.units import EARTH, PlanetConstants
from controllers.navigation.measurements import GnssFix

__all__ = [
    "NavigationError",
    "NavigationDivergenceWarning",
    "NavigationCompilationWarning",
    "NavigationConfig",
    "NavigationEvent",
    "NavigationEstimate",
    "NavigationCounters",
    "NavigationFilter",
    "FilterHistory",
    "two_body_j2_model",
    "dmc_process_noise",
    "dmc_bias_process_noise",
    "EMPIRICAL_MODELS",
    "periodic_harmonics",
    "PERIODIC_PHASES",
]

# Empirical-acceleration models (NavigationConfig.empirical_model) and their state dimensions.
EMPIRICAL_MODELS = ("random-walk", "bias+gauss-markov", "gauss-markov")
_N_STATES = 12  # [r, v, w, b]: the "bias+gauss-markov" model
_N_STATES_GAUSS_MARKOV = 9  # [r, v, w]: the "random-walk" and "gauss-markov" models
_MAX_HARMONICS = 4  # periodic_harmonics: at most 4 per revolution (6 x 4 = 24 more states)
PERIODIC_PHASES = ("argument-of-latitude", "body-longitude")  # NavigationConfig.periodic_phase
# SI value of one internal unit for [r, v, w, b, c_1, s_1, ...]: m, mm/s, then um/s^2 for every empirical
# state (a 9-state filter uses the first 9; the periodic coefficients follow w, or b with the bias).
_STATE_SCALE = np.array([1.0] * 3 + [1e-3] * 3 + [1e-6] * (6 + 6 * _MAX_HARMONICS))
_N_MEAS = 6
_MAX_RADIUS_M = 1.0e8  # a fix farther than this from the body's centre is not a starting point for an orbit
_STATE_SCALE_OUTER = np.outer(_STATE_SCALE, _STATE_SCALE)
_ONE_ORBIT_S = 5400.0  # the Gauss-Markov time constant of the "gauss-markov" model when none is given
_SHADOW_RATIO = 4.0  # a change-detection shadow's sigma_m is at least this many times its filter's


def _phase_rotation(config: NavigationConfig) -> tuple[float, float] | None:
    """The body rotation of the periodic harmonics' phase, None for the argument of latitude (or none)."""
    if config.periodic_harmonics == 0 or config.periodic_phase != "body-longitude" or config.body_rotation is None:
        return None
    return (float(config.body_rotation[0]), float(config.body_rotation[1]))


def _position_only(fix: GnssFix) -> bool:
    """A fix with a finite position and no (complete) velocity: a landmark-derived position."""
    z = np.asarray(fix.z, float)
    return bool(np.all(np.isfinite(z[:3])) and not np.all(np.isfinite(z[3:6])))


def _n_states(empirical_model: str, harmonics: int = 0) -> int:
    base = _N_STATES if empirical_model == "bias+gauss-markov" else _N_STATES_GAUSS_MARKOV
    return base + 6 * harmonics


class NavigationError(RuntimeError):
    """Misuse of the navigation filter (e.g. time running backwards)."""


class NavigationDivergenceWarning(UserWarning):
    """The filter was declared diverged and will re-initialise from the next fix."""


@dataclass(frozen=True)
class NavigationConfig:
    """Tuning of the navigation filter (SI units). Defaults: see ``docs/navigation.md`` for the reasoning.

    The empirical acceleration w (what the force model misses, per axis) is driven by white noise of PSD
    q = 2 sigma_m^2 / tau_m, from the size sigma_m and correlation time tau_m of the missed acceleration, not
    tuned to the sensor. ``empirical_model`` chooses how w behaves between fixes:

    * ``"random-walk"`` (default, 9 states): dw/dt = eta. Nothing pulls w toward zero, so a constant or
      orbit-mean force is not shrunk (a Gauss-Markov tau of one orbit shrank the default study's drag
      coefficient by -6.7 %; this model: within the identification window's noise, see docs/navigation.md).
    * ``"gauss-markov"`` (9 states): dw/dt = -w / tau + eta, the model before; tau defaults to one orbit.
    * ``"bias+gauss-markov"`` (12 states): w Gauss-Markov with tau = tau_m (stationary RMS sigma_m) plus a
      random-walk bias b for what persists, db/dt = eta_b, PSD q_b = bias_change_sigma^2 / bias_change_time.
      Its P_a is closer to the error where the missed acceleration is Gauss-Markov, but it follows
      orbit-scale variations less well (docs/navigation.md has the measured trade).

    Attributes:
        unmodelled_acceleration_sigma: sigma_m, RMS per axis of the acceleration the navigation force model
            misses [m/s^2] (two-body + J2 against a degree-8 field + drag at 250 km: about 1e-4).
        unmodelled_correlation_time: tau_m, the 1/e correlation time of that acceleration [s] (about 300 s:
            harmonics up to degree 8 change sign several times per orbit).
        empirical_model: ``"random-walk"``, ``"gauss-markov"`` or ``"bias+gauss-markov"`` (see above).
        time_constant: Gauss-Markov decay time tau of w [s] (not for ``"random-walk"``). Default (None): tau_m
            with the bias (w then has the stationary RMS sigma_m the rule describes), one orbit (5,400 s)
            without it.
        bias_change_sigma: RMS change of the bias over ``bias_change_time`` [m/s^2]; default sigma_m.
        bias_change_time: the time over which the bias may change by ``bias_change_sigma`` [s] (one day).
        initial_bias_sigma: initial 1-sigma of the bias [m/s^2]; default sigma_m.
        dmc_frame: ``"rtn"`` (radial, along-track, cross-track: drag is nearly constant there) or
            ``"inertial"``.
        gate_probability: the innovation gate accepts NIS below the chi-square quantile of this
            probability (dof = number of measured components).
        max_consecutive_rejections: this many gated fixes in a row declare divergence.
        divergence_window: number of accepted fixes over which the mean NIS is watched.
        divergence_nis_ratio: mean NIS / dof above this over a full window declares divergence.
        max_integration_step: longest RK4 step [s]; longer intervals are split.
        initial_acceleration_sigma: initial 1-sigma of the Gauss-Markov states [m/s^2]; default sigma_m.
        measurement_sigma_floor: smallest 1-sigma used for a position / velocity component [m, m/s], so a
            receiver claiming zero noise cannot make the innovation covariance singular.
        change_detection_sigma: sigma_m of a second, *shadow* filter that flies beside this one with a
            larger DMC noise (None: no shadow). A CUSUM on the log-likelihood ratio of the two filters' fixes
            (Page 1954; Basseville & Nikiforov 1993, Sec. 2.2) says when the missed force has changed faster
            than sigma_m allows (a density storm): the estimate is then taken from the shadow, which has been
            following the change, and the filter goes on with its own sigma_m. So sigma_m can be sized to
            quiet conditions without losing a sudden change.
        change_detection_threshold: h of that CUSUM [nats] (the false-alarm rate falls as exp(-h)).
        periodic_harmonics: H, the number of once-per-revolution harmonics of the empirical acceleration
            (0: none). With H >= 1 the empirical acceleration per DMC axis is
            w + sum_k (c_k cos(k u) + s_k sin(k u)), k = 1..H, u the argument of latitude of the estimated
            state, with the coefficients c_k, s_k random walks (6 H more states): the "once-per-revolution
            empirical accelerations" of precise orbit determination (Colombo 1986; the GRACE and GOCE
            reduced-dynamic orbits, Jaggi et al. 2006), here as Kalman states. A force that swings once per
            orbit (the day-night density bulge) is then a slowly changing state, not something w must chase.
        periodic_change_sigma: RMS change of each coefficient over ``periodic_change_time`` [m/s^2]; default
            sigma_m.
        periodic_change_time: the time over which a coefficient may change by ``periodic_change_sigma`` [s]
            (one orbit, 5,400 s): PSD q_p = periodic_change_sigma^2 / periodic_change_time.
        periodic_initial_sigma: initial 1-sigma of the coefficients [m/s^2]; default sigma_m.
        periodic_phase: the angle of the periodic harmonics: ``"argument-of-latitude"`` u (the default; the
            Earth's day-night swing), or ``"body-longitude"``, the spacecraft's longitude in the frame of a
            rotating body, lambda = atan2(y_B, x_B) with r_B = R_z(-theta(t)) r, theta(t) = theta0 + omega t
            (``body_rotation``): around a small body what the force model misses is a field fixed in the body,
            which the orbit sees at the body's rotation relative to it (docs/small_body.md). Needs a
            time-dependent force-model library (the filter's functions then have the epoch).
        body_rotation: (theta0 [rad] at the library epoch, omega [rad/s]) for ``"body-longitude"``.
        position_restart_fixes: N, the number of consecutive position-only fixes (velocity NaN: landmark
            fixes) from which the filter starts without a prior, and restarts after a divergence (0: never;
            else 3 to 10). Their least-squares fit of
            [r, v] at the last fix under the force model's acceleration and the known thrust must pass a
            chi-square test of its 3 (N - 2) residual degrees of freedom at ``gate_probability``, so one
            outlier among them refuses the restart (docs/navigation.md, "Restart from position-only fixes").
    """

    unmodelled_acceleration_sigma: float = 1.0e-4
    unmodelled_correlation_time: float = 300.0
    empirical_model: str = "random-walk"
    time_constant: float | None = None
    bias_change_sigma: float | None = None
    bias_change_time: float = 86400.0
    initial_bias_sigma: float | None = None
    dmc_frame: str = "rtn"
    gate_probability: float = 0.9999
    max_consecutive_rejections: int = 6
    divergence_window: int = 30
    divergence_nis_ratio: float = 5.0
    max_integration_step: float = 10.0
    initial_acceleration_sigma: float | None = None
    measurement_sigma_floor: tuple[float, float] = (1e-3, 1e-6)
    change_detection_sigma: float | None = None
    change_detection_threshold: float = 10.0
    periodic_harmonics: int = 0
    periodic_change_sigma: float | None = None
    periodic_change_time: float = _ONE_ORBIT_S
    periodic_initial_sigma: float | None = None
    position_restart_fixes: int = 3
    periodic_phase: str = "argument-of-latitude"
    body_rotation: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        positive = (
            "unmodelled_acceleration_sigma",
            "unmodelled_correlation_time",
            "bias_change_time",
            "max_integration_step",
            "divergence_nis_ratio",
            "change_detection_threshold",
            "periodic_change_time",
        )
        optional_positive = (
            "periodic_change_sigma",
            "periodic_initial_sigma",
            "time_constant",
            "bias_change_sigma",
            "initial_bias_sigma",
            "initial_acceleration_sigma",
            "change_detection_sigma",
        )
        for name in positive + optional_positive:
            value = getattr(self, name)
            if value is None and name in optional_positive:
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if self.empirical_model not in EMPIRICAL_MODELS:
            raise ValueError(f"empirical_model must be one of {EMPIRICAL_MODELS}, got {self.empirical_model!r}")
        if self.empirical_model == "random-walk" and self.time_constant is not None:
            raise ValueError("time_constant is the Gauss-Markov decay time: the random-walk model has none")
        if self.dmc_frame not in ("rtn", "inertial"):
            raise ValueError(f"dmc_frame must be 'rtn' or 'inertial', got {self.dmc_frame!r}")
        if not (0.0 < self.gate_probability < 1.0):
            raise ValueError(f"gate_probability must be in (0, 1), got {self.gate_probability!r}")
        if not (isinstance(self.periodic_harmonics, int) and 0 <= self.periodic_harmonics <= _MAX_HARMONICS):
            raise ValueError(
                f"periodic_harmonics must be an integer in [0, {_MAX_HARMONICS}], got {self.periodic_harmonics!r}"
            )
        if not (
            isinstance(self.position_restart_fixes, int)
            and (self.position_restart_fixes == 0 or 3 <= self.position_restart_fixes <= 10)
        ):
            raise ValueError(
                f"position_restart_fixes must be 0 (off) or an integer in [3, 10], got {self.position_restart_fixes!r}"
            )
        if self.periodic_phase not in PERIODIC_PHASES:
            raise ValueError(f"periodic_phase must be one of {PERIODIC_PHASES}, got {self.periodic_phase!r}")
        if self.periodic_phase == "body-longitude" and (
            self.body_rotation is None
            or len(self.body_rotation) != 2
            or not all(math.isfinite(float(x)) for x in self.body_rotation)
        ):
            raise ValueError(
                'periodic_phase = "body-longitude" needs body_rotation = (theta0 [rad], omega [rad/s]), finite, '
                f"got {self.body_rotation!r}"
            )
        for name in ("max_consecutive_rejections", "divergence_window"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if len(self.measurement_sigma_floor) != 2 or not all(s > 0.0 for s in self.measurement_sigma_floor):
            raise ValueError(
                f"measurement_sigma_floor must be two positive sigmas, got {self.measurement_sigma_floor!r}"
            )

    @property
    def has_bias(self) -> bool:
        """The empirical acceleration has the random-walk bias states (``empirical_model``)."""
        return self.empirical_model == "bias+gauss-markov"

    @property
    def n_states(self) -> int:
        """Filter state dimension: 12 (r, v, w, b) with the bias, 9 (r, v, w) without, and 6 more per periodic
        harmonic (c_k, s_k per axis)."""
        return _n_states(self.empirical_model, self.periodic_harmonics)

    @property
    def periodic_slice(self) -> slice:
        """Where the periodic coefficients [c_1, s_1, c_2, s_2, ...] (3 each) sit in the state."""
        start = _n_states(self.empirical_model)
        return slice(start, start + 6 * self.periodic_harmonics)

    @property
    def periodic_process_noise_psd(self) -> float:
        """PSD q_p of each periodic coefficient's random walk [m^2/s^5] (0 without harmonics)."""
        if self.periodic_harmonics == 0:
            return 0.0
        sigma = self.periodic_change_sigma
        if sigma is None:
            sigma = self.unmodelled_acceleration_sigma
        return sigma**2 / self.periodic_change_time

    @property
    def gauss_markov_time_constant(self) -> float:
        """tau [s]: infinite for the random walk, else ``time_constant`` or its default (tau_m with the bias,
        one orbit without)."""
        if self.empirical_model == "random-walk":
            return math.inf
        if self.time_constant is not None:
            return self.time_constant
        return self.unmodelled_correlation_time if self.has_bias else _ONE_ORBIT_S

    @property
    def process_noise_psd(self) -> float:
        """PSD q of the Gauss-Markov driving noise [m^2/s^5]: q = 2 sigma_m^2 / tau_m."""
        return 2.0 * self.unmodelled_acceleration_sigma**2 / self.unmodelled_correlation_time

    @property
    def bias_process_noise_psd(self) -> float:
        """PSD q_b of the bias's random walk [m^2/s^5]: bias_change_sigma^2 / bias_change_time (0 without)."""
        if not self.has_bias:
            return 0.0
        sigma = self.bias_change_sigma if self.bias_change_sigma is not None else self.unmodelled_acceleration_sigma
        return sigma**2 / self.bias_change_time

    @property
    def stationary_acceleration_sigma(self) -> float:
        """Stationary 1-sigma of a Gauss-Markov state [m/s^2]: sqrt(q tau / 2) = sigma_m sqrt(tau / tau_m)."""
        return math.sqrt(0.5 * self.process_noise_psd * self.gauss_markov_time_constant)


@dataclass(frozen=True)
class NavigationEvent:
    """Something the recorder should show: time [s], kind (short identifier) and a readable message.

    Kinds: ``initialized``, ``outlier_rejected``, ``covariance_repaired``, ``divergence_reset``,
    ``force_model_changed``, ``force_change_detected``.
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
        a_natural: natural (non-thrust) acceleration a_model(x) + C (w + b) (3,) [m/s^2], ECI, for
            identification.
        P_a: covariance of ``a_natural`` (3, 3).
        nis: normalised innovation squared of this fix (NaN when no fix was processed).
        accepted: the fix was used (initialisation or update).
        events: what happened since the previous estimate.
        empirical_acceleration: the DMC acceleration C (w + b) (3,) [m/s^2], rotated to ECI (b = 0 without
            the bias states).
        P_full: covariance of the filter state [r, v, w, b] (12, 12), or [r, v, w] (9, 9) for the
            ``"gauss-markov"`` model; w and b in the DMC frame (RTN by default).
        measured_components: number of finite fix components (0 for a missing fix); the NIS dof.
        initialized: False until the first complete fix, prior, or N consecutive position-only fixes that agree.
        periodic_coefficients: the periodic empirical acceleration's coefficients (H, 2, 3) [m/s^2], [k-1, 0]
            = c_k and [k-1, 1] = s_k per DMC axis (RTN by default), or None without harmonics
            (``NavigationConfig.periodic_harmonics``). Their part of ``empirical_acceleration`` at the state's
            argument of latitude u is sum_k c_k cos(k u) + s_k sin(k u) (:func:`periodic_harmonics`).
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
    periodic_coefficients: np.ndarray | None = None


@dataclass
class NavigationCounters:
    """Running totals for reports and tests."""

    updates: int = 0
    rejected: int = 0
    missing: int = 0
    resets: int = 0
    covariance_repairs: int = 0
    refused_initializations: int = 0
    changes_detected: int = 0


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


@lru_cache(maxsize=64)
def _dmc_bias_process_noise_cached(dt: float, time_constant: float, psd: float, bias_psd: float) -> np.ndarray:
    beta = 1.0 / time_constant
    a = np.zeros((4, 4))  # [r, v, w, b]: r' = v, v' = w + b, w' = -beta w + eta, b' = eta_b
    a[0, 1] = a[1, 2] = a[1, 3] = 1.0
    a[2, 2] = -beta
    noise = np.diag([0.0, 0.0, psd, bias_psd])
    m = np.zeros((8, 8))
    m[:4, :4] = -a
    m[:4, 4:] = noise
    m[4:, 4:] = a.T
    e = scipy.linalg.expm(m * dt)
    q = e[4:, 4:].T @ e[:4, 4:]
    q = 0.5 * (q + q.T)
    q.setflags(write=False)
    return q


def dmc_bias_process_noise(dt: float, time_constant: float, psd: float, bias_psd: float) -> np.ndarray:
    """Discrete process noise of one axis' [r, v, w, b] over ``dt`` (4, 4), SI: the DMC model of
    :func:`dmc_process_noise` with a random-walk bias added to the acceleration, v' = w + b, b' = eta_b,
    E[eta_b eta_b] = bias_psd * delta, independent of eta (Van Loan's method).

    Args:
        dt: interval [s].
        time_constant: Gauss-Markov decay time tau [s].
        psd: q of the Gauss-Markov part [m^2/s^5].
        bias_psd: q_b of the bias [m^2/s^5].
    """
    return _dmc_bias_process_noise_cached(float(dt), float(time_constant), float(psd), float(bias_psd))


# A tiny inertial-x part of the node direction keeps the argument of latitude defined (as the true longitude)
# on an equatorial orbit, where the node line is not; at the 96.6 deg of vleo-sso it moves u by 1e-9 rad.
_NODE_FALLBACK = 1e-9


def periodic_harmonics(r: np.ndarray, v: np.ndarray, harmonics: int) -> np.ndarray:
    """cos(k u) and sin(k u), k = 1..H, of the argument of latitude u of states (r, v) (n, 3) [m, m/s]:
    (n, H, 2). u is measured in the orbit plane from the ascending node (from inertial x on an equatorial
    orbit), as the filter's periodic empirical accelerations (``NavigationConfig.periodic_harmonics``)."""
    r = np.atleast_2d(np.asarray(r, dtype=float))
    v = np.atleast_2d(np.asarray(v, dtype=float))
    h = np.cross(r, v)
    h_norm = np.linalg.norm(h, axis=1, keepdims=True)
    node = np.stack([-h[:, 1] + _NODE_FALLBACK * h_norm[:, 0], h[:, 0], np.zeros(len(h))], axis=1)
    p = node / np.linalg.norm(node, axis=1, keepdims=True)
    q = np.cross(h / h_norm, p)
    r_norm = np.linalg.norm(r, axis=1)
    c1, s1 = np.einsum("ij,ij->i", r, p) / r_norm, np.einsum("ij,ij->i", r, q) / r_norm
    out = np.zeros((len(r), harmonics, 2))
    c, sn = c1, s1
    for k in range(harmonics):
        out[:, k, 0], out[:, k, 1] = c, sn
        c, sn = c * c1 - sn * s1, sn * c1 + c * s1
    return out


def _body_longitude_harmonics_sx(
    x_si: ca.SX, t_si: ca.SX, harmonics: int, rotation: tuple[float, float]
) -> list[tuple[ca.SX, ca.SX]]:
    """[(cos k lambda, sin k lambda)], k = 1..H, of the body-fixed longitude lambda of the position of one
    symbolic state at t_si [s since the library epoch]: r_B = R_z(-theta) r, theta = theta0 + omega t."""
    theta = rotation[0] + rotation[1] * t_si
    c, sn = ca.cos(theta), ca.sin(theta)
    x_b = c * x_si[0] + sn * x_si[1]
    y_b = -sn * x_si[0] + c * x_si[1]
    rho = ca.sqrt(x_b * x_b + y_b * y_b)
    c1, s1 = x_b / rho, y_b / rho
    out, c, sn = [], c1, s1
    for _ in range(harmonics):
        out.append((c, sn))
        c, sn = c * c1 - sn * s1, sn * c1 + c * s1
    return out


def _periodic_harmonics_sx(x_si: ca.SX, harmonics: int) -> list[tuple[ca.SX, ca.SX]]:
    """:func:`periodic_harmonics` of one symbolic state [r, v] (SI): [(cos k u, sin k u)], k = 1..H."""
    r, v = x_si[0:3], x_si[3:6]
    h = ca.cross(r, v)
    h_norm = ca.norm_2(h)
    node = ca.vertcat(-h[1] + _NODE_FALLBACK * h_norm, h[0], 0.0)
    p = node / ca.norm_2(node)
    q = ca.cross(h / h_norm, p)
    r_norm = ca.norm_2(r)
    c1, s1 = ca.dot(r, p) / r_norm, ca.dot(r, q) / r_norm
    out, c, sn = [], c1, s1
    for _ in range(harmonics):
        out.append((c, sn))
        c, sn = c * c1 - sn * s1, sn * c1 + c * s1
    return out


class NavigationCompilationWarning(RuntimeWarning):
    """The filter's CasADi functions could not be compiled; they run in CasADi's virtual machine (slower)."""


class _BufferBinding(Protocol):
    """The binding half of ``ca.FunctionBuffer`` as it is called at runtime.

    The SWIG binding takes the size from the buffer itself: ``set_arg(i, memoryview)``. casadi's stub lists the
    size as a separate argument, which the binding refuses, so the buffer is typed by this protocol instead.
    """

    def set_arg(self, i: int, a: memoryview, /) -> None: ...

    def set_res(self, i: int, a: memoryview, /) -> None: ...


class _Buffered:
    """One CasADi function bound, through its buffer interface, to arrays that live as long as it does.

    Callers write the inputs in place, call, and read the outputs in place: no conversion and no allocation
    per call. The arrays are C-ordered, i.e. a (n, m) array is the column-major storage of its transpose, so
    the functions built here take and return transposed matrices (:func:`_build_functions`).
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


class _FilterFunctions:
    """A filter instance's buffers of the four compiled functions of :func:`_build_functions`.

    The inputs that change per call are written by the caller; ``xi`` (both copies) and ``tau`` when the
    functions are bound, and the measurement mask only when the set of measured components changes.
    """

    def __init__(self, functions: Sequence[ca.Function]) -> None:
        self.predict, self.update, self.check, self.natural = (_Buffered(f) for f in functions)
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


class _DmcExtendedKalmanFilter(ExtendedKalmanFilter):
    """filterpy's EKF with its prediction and its measurement update each done by one compiled CasADi call.

    The filter object stays the state holder: ``x``, ``P``, ``F``, ``Q``, ``z`` and the prior / posterior
    copies are filterpy's attributes, updated in place. :meth:`predict` is filterpy's (x = f(x), F = df/dx,
    P = F P F^T + Q); :meth:`innovate` + :meth:`accept` are filterpy's Joseph-form :meth:`update` for an H
    that selects the measured components of a GNSS fix, split so that the caller can gate on the NIS
    before the posterior is taken. filterpy's own :meth:`update` remains for a non-positive-definite S.
    """

    def __init__(self, functions: _FilterFunctions, n_states: int = _N_STATES) -> None:
        super().__init__(dim_x=n_states, dim_z=_N_MEAS)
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

    def innovate(self, z_si: np.ndarray, measured: np.ndarray | None, r: np.ndarray) -> float | None:
        """NIS of the fix ``z_si`` (SI, NaN where not measured) and the posterior it would give, not yet taken.

        ``measured``: boolean mask of the finite components, None for a complete fix; ``r``: the diagonal of R
        (scaled units, all six components). Returns None if S = H P H^T + R is not positive definite.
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
        return float(fn.nis[0]) if fn.gain_valid[0] == 1.0 else None

    def accept(self, z_si: np.ndarray) -> None:
        """Take the posterior of the last :meth:`innovate` of ``z_si`` (kept as ``z``, SI):
        x = x + K y, P = (I - K H) P (I - K H)^T + K R K^T."""
        fn = self.functions
        np.copyto(self.x, fn.s_post)
        np.copyto(self.P, fn.p_post)
        self._log_likelihood = self._likelihood = self._mahalanobis = None
        self.z = z_si
        np.copyto(self.x_post, self.x)
        np.copyto(self.P_post, self.P)


def _cholesky_sx(a: ca.SX) -> tuple[list[list[ca.SX]], list[ca.SX]]:
    """Cholesky factor L (rows of SX, lower triangle) of a symmetric SX matrix and the pivots d_j = L_jj^2.

    The matrix is positive definite iff every pivot is > 0 (a NaN pivot counts as not), as in LAPACK's
    potrf, which reads the same lower triangle.
    """
    n = a.shape[0]
    low = [[ca.SX(0.0)] * n for _ in range(n)]  # the upper triangle stays zero
    pivots = []
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d = d - low[j][k] * low[j][k]
        pivots.append(d)
        low[j][j] = ca.sqrt(d)
        for i in range(j + 1, n):
            e = a[i, j]
            for k in range(j):
                e = e - low[i][k] * low[j][k]
            low[i][j] = e / low[j][j]
    return low, pivots


def _cholesky_solve_sx(low: list[list[ca.SX]], b: ca.SX) -> ca.SX:
    """X with L L^T X = B, by forward and back substitution."""
    n = len(low)
    w = [ca.SX(0.0)] * n
    for i in range(n):
        e = b[i, :]
        for k in range(i):
            e = e - low[i][k] * w[k]
        w[i] = e / low[i][i]
    x = [ca.SX(0.0)] * n
    for i in reversed(range(n)):
        e = w[i]
        for k in range(i + 1, n):
            e = e - low[k][i] * x[k]
        x[i] = e / low[i][i]
    return ca.vertcat(*x)


def _all_positive(values: Sequence[ca.SX]) -> ca.SX:
    """1 if every value is > 0, else 0 (NaN -> 0)."""
    flag = ca.SX(1.0)
    for v in values:
        flag = flag * (v > 0.0)
    return flag


_FUNCTION_CACHE: dict[tuple, tuple[ca.Function, ...]] = {}


def _no_estimate(nis: float, accepted: bool, measured_components: int) -> None:
    """What a shadow filter's step builds instead of an estimate (see ``NavigationConfig.change_detection_sigma``)."""
    return None


def _filter_functions(
    library: CandidateLibrary,
    active: tuple[bool, ...],
    frame: str,
    bias: bool = True,
    harmonics: int = 0,
    body_rotation: tuple[float, float] | None = None,
) -> tuple[ca.Function, ...]:
    """:func:`_build_functions`, once per process for each model expression, active set, DMC frame and
    empirical model (with or without the bias states).

    The key is the library's serialised CasADi acceleration (and its units), not the library object, so that
    libraries built alike (every :func:`two_body_j2_model` call builds a new one) share the functions, and
    whether the library is time-dependent (the functions then take the epoch as one more input), and the
    number of periodic harmonics.
    """
    key = (
        library.casadi_function().serialize(),
        library.units,
        active,
        frame,
        bias,
        library.time_dependent,
        harmonics,
        body_rotation,
    )
    functions = _FUNCTION_CACHE.get(key)
    if functions is None:
        if len(_FUNCTION_CACHE) >= 16:
            _FUNCTION_CACHE.clear()
        functions = _FUNCTION_CACHE[key] = _build_functions(library, active, frame, bias, harmonics, body_rotation)
    return functions


def _frame_process_noise(q: ca.SX, x_si: ca.SX, frame: str, n: int) -> ca.SX:
    """The discrete process noise with the empirical acceleration in its own frame: T Q T^T.

    Q (:meth:`NavigationFilter._assemble_process_noise`) places the per-axis DMC block on the triples
    (r_i, v_i, w_i), which is exact when w is inertial. With w in RTN, the noise that drives w along the
    radial axis enters r and v along the radial direction, not along inertial x: in the coordinates
    (M^T r, M^T v, w) the per-axis blocks are exact, and T = diag(M, M, I) maps them back, M = [R T N] the
    frame at the start of the step (it turns 0.6 deg in 10 s at 250 km; held constant, as the Van Loan
    block already neglects the gravity gradient). The r-r and v-v blocks are isotropic and do not change;
    the r-w and v-w cross-covariances do. Without this the filter's constant along-track acceleration was
    biased by 2e-5 m/s^2 (40 % of the drag) with a two-body prior (docs/navigation.md).
    """
    if frame != "rtn":
        return q
    frame_matrix = rtn_matrix(x_si[0:6])  # the per-block scales are isotropic, so T acts on scaled states too
    t = ca.SX.eye(n)
    t[0:3, 0:3] = frame_matrix
    t[3:6, 3:6] = frame_matrix
    return ca.mtimes(ca.mtimes(t, q), t.T)


def _build_functions(
    library: CandidateLibrary,
    active: tuple[bool, ...],
    frame: str,
    bias: bool = True,
    harmonics: int = 0,
    body_rotation: tuple[float, float] | None = None,
) -> tuple[ca.Function, ...]:
    """The filter's four CasADi functions on the scaled state s = [r, v, w, b] (or [r, v, w] without the
    bias; then, with ``harmonics`` H >= 1, the periodic coefficients [c_1, s_1, ..., c_H, s_H], 3 each, whose
    empirical acceleration is sum_k c_k cos(k u) + s_k sin(k u) at the state's argument of latitude u and whose
    rate is zero), compiled (:func:`_compiled`).

    * predict(s, P^T, u_si, xi, h, tau, Q^T) -> (s_next, F^T, (F P F^T + T Q T^T)^T): one RK4 step, its exact
      derivative F (the STM) and the covariance propagation (T: :func:`_frame_process_noise`), in one call.
      A time-dependent library (``library.time_dependent``, e.g. a rotating body's C22) adds an input t0, the
      step's start in SI seconds since the library epoch: the RK4 stages evaluate the model at t0, t0 + h/2
      and t0 + h (:func:`~controllers.kernel.integrators.rk4_step_timed`), the time converted to TU inside.
    * update(s, P^T, z_si, r, mask) -> (nis, S positive definite, s_post, P_post^T, log det S): the Joseph-form EKF
      update for H = the rows of the identity selected by ``mask`` (1 = measured; z must be finite there
      and is ignored elsewhere), R = diag(r): S = H P H^T + R, K = P H^T S^-1 (by Cholesky), y = z - H x,
      nis = y^T S^-1 y, s_post = s + K y, P_post = (I - K H) P (I - K H)^T + K R K^T. Unmeasured
      components enter as a unit block of S and zero columns of K, which is exactly the smaller update.
    * check(P^T) -> ((P + P^T)^T / 2, max|P - P^T| / max|diag P|, (P + P^T)/2 positive definite).
    * natural(s, P^T, xi[, t]) -> (a_natural_si, empirical acceleration in ECI, P_a^T), P_a = J P J^T
      symmetrised, J = d a_natural / d s; t (SI, since the library epoch) only for a time-dependent library.

    Matrices are passed transposed because the buffers are C-ordered (:class:`_Buffered`). Inactive terms get
    a constant zero coefficient, so CasADi drops them from the graph; ``xi`` keeps its full length.
    """
    n_base = _N_STATES if bias else _N_STATES_GAUSS_MARKOV
    n = n_base + 6 * harmonics
    units = library.units
    scale = ca.DM(_STATE_SCALE[:n])
    s = ca.SX.sym("s", n)
    p = ca.SX.sym("p_t", n, n).T
    q = ca.SX.sym("q_t", n, n).T
    u = ca.SX.sym("u", 3)
    xi_full = ca.SX.sym("xi", library.n_coefficients)
    per_term = library.n_coefficients // library.n_terms
    mask = ca.DM(np.repeat(np.asarray(active, dtype=float), per_term))
    xi_used = xi_full * mask
    h = ca.SX.sym("h")
    tau = ca.SX.sym("tau")
    timed = library.time_dependent
    t0 = ca.SX.sym("t0")  # SI seconds since the library epoch (used only by a time-dependent library)
    tag = "_".join([frame + ("_bias" if bias else ""), "".join("1" if a else "0" for a in active)])
    tag += "_t" if timed else ""
    tag += f"_h{harmonics}" if harmonics else ""
    if body_rotation is not None:  # the periodic harmonics' phase is the body-fixed longitude (needs the epoch)
        if not timed:
            raise NavigationError(
                'periodic_phase = "body-longitude" needs a time-dependent force-model library (a rotating body\'s)'
            )
        tag += "_lon"

    def model_acceleration(x_si, t_si=None):
        x_c = ca.vertcat(x_si[0:3] / units.length_unit, x_si[3:6] / units.velocity_unit)
        t_c = None if t_si is None else t_si / units.time_unit
        return library.casadi_acceleration(x_c, xi_used, t_c) * units.acceleration_unit

    def empirical_eci(x_si, t_si=None):
        w = x_si[6:9] + x_si[9:12] if bias else x_si[6:9]  # Gauss-Markov part + random-walk bias
        phases = (
            _periodic_harmonics_sx(x_si, harmonics)
            if body_rotation is None
            else _body_longitude_harmonics_sx(x_si, t_si, harmonics, body_rotation)
        )
        for k, (cos_ku, sin_ku) in enumerate(phases):
            start = n_base + 6 * k
            w = w + x_si[start : start + 3] * cos_ku + x_si[start + 3 : start + 6] * sin_ku
        return rtn_matrix(x_si) @ w if frame == "rtn" else w

    def rate(s_, t_si=None):
        x_si = s_ * scale
        a = model_acceleration(x_si, t_si) + empirical_eci(x_si, t_si) + u
        parts = [x_si[3:6], a, -x_si[6:9] / tau] + ([ca.SX.zeros(3)] if bias else [])
        parts += [ca.SX.zeros(6 * harmonics)] if harmonics else []
        return ca.vertcat(*parts) / scale

    # A time-free model keeps the autonomous step (and so the very same expression graph as before the seam).
    s_next = rk4_step_timed(rate, s, t0, h) if timed else rk4_step(rate, s, h)
    stm = ca.densify(ca.jacobian(s_next, s))  # exact derivative of the discrete RK4 map
    p_next = ca.mtimes(ca.mtimes(stm, p), stm.T) + _frame_process_noise(q, s * scale, frame, n)
    predict_in, predict_names = [s, p.T, u, xi_full, h, tau, q.T], ["s", "p_t", "u", "xi", "h", "tau", "q_t"]
    if timed:
        predict_in, predict_names = [*predict_in, t0], [*predict_names, "t0"]
    predict = ca.Function(
        f"nav_predict_{tag}",
        predict_in,
        [s_next, stm.T, p_next.T],
        predict_names,
        ["s_next", "f_t", "p_next_t"],
        {"cse": True},
    )

    m = _N_MEAS
    z = ca.SX.sym("z", m)
    r = ca.SX.sym("r", m)
    sel = ca.SX.sym("mask", m)
    unmeasured = ca.diag(1.0 - sel)
    s_mat = ca.diag(sel) @ (p[:m, :m] + ca.diag(r)) @ ca.diag(sel) + unmeasured  # H P H^T + R, padded
    low, pivots = _cholesky_sx(s_mat)
    y = sel * (z / scale[:m] - s[:m])
    pht = p[:, :m] @ ca.diag(sel)
    solved = _cholesky_solve_sx(low, ca.horzcat(pht.T, y))  # S^-1 [H P, y]
    gain = solved[:, :n].T
    nis = ca.dot(y, solved[:, n])
    i_kh = ca.SX.eye(n) - ca.horzcat(gain, ca.SX.zeros(n, n - m))
    p_post = ca.mtimes(ca.mtimes(i_kh, p), i_kh.T) + ca.mtimes(gain @ ca.diag(r), gain.T)
    update = ca.Function(
        f"nav_update_{tag}",
        [s, p.T, z, r, sel],
        [nis, _all_positive(pivots), s + gain @ y, p_post.T, sum(ca.log(d) for d in pivots)],
        ["s", "p_t", "z", "r", "mask"],
        ["nis", "gain_valid", "s_post", "p_post_t", "log_det_s"],
        {"cse": True},
    )

    p_sym = 0.5 * (p + p.T)
    asymmetry = ca.mmax(ca.fabs(p - p.T)) / ca.fmax(ca.mmax(ca.fabs(ca.diag(p))), 1e-300)
    check = ca.Function(
        f"nav_check_{tag}",
        [p.T],
        [p_sym.T, asymmetry, _all_positive(_cholesky_sx(p_sym)[1])],
        ["p_t"],
        ["p_sym_t", "asymmetry", "positive_definite"],
        {"cse": True},
    )

    x_si = s * scale
    w_eci = empirical_eci(x_si, t0 if timed else None)
    a_nat = model_acceleration(x_si, t0 if timed else None) + w_eci
    jac = ca.densify(ca.jacobian(a_nat, s))
    p_a = ca.mtimes(ca.mtimes(jac, p), jac.T)
    p_a = 0.5 * (p_a + p_a.T)
    natural_in, natural_names = [s, p.T, xi_full], ["s", "p_t", "xi"]
    if timed:
        natural_in, natural_names = [*natural_in, t0], [*natural_names, "t"]
    natural = ca.Function(
        f"nav_natural_{tag}",
        natural_in,
        [a_nat, w_eci, p_a.T],
        natural_names,
        ["a_natural", "w_eci", "p_a_t"],
        {"cse": True},
    )
    return _compiled(predict, update, check, natural)


def _compiled(*functions: ca.Function) -> tuple[ca.Function, ...]:
    """The functions compiled to C with the project's compile cache, or as they are without a compiler."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NmpcCompilationWarning)  # its text is about the NMPC; ours follows
        compiled = compile_cached(functions, cache_dir=default_cache_dir().parent / "navigation", prefix="navigation")
    if compiled is None:
        warnings.warn(
            "could not compile the navigation filter's CasADi functions (no C compiler, or it failed); "
            "running them uncompiled: the same results, slower",
            NavigationCompilationWarning,
            stacklevel=5,
        )
        return functions
    return tuple(compiled.functions[f.name()] for f in functions)


class FilterHistory:
    """The filter's record, epoch by epoch, of what a fixed-interval smoother needs (scaled units).

    One entry per :meth:`NavigationFilter.step`: the prior (after the prediction to the fix epoch) and the
    transition matrix Phi of that prediction (the product of the RK4 steps' STMs since the previous epoch),
    the posterior, and the force model. ``linked[k]`` is False where epoch k does not follow from epoch k-1
    by the filter's dynamics: the first epoch, a (re)initialisation, a step without an estimate, and a
    change of force model (:meth:`NavigationFilter.set_force_model` shifts the empirical state). Epochs
    without an estimate have ``valid[k]`` False. Memory: three n x n matrices an epoch (about 2 kB for the
    9-state filter).
    """

    def __init__(self, n_states: int) -> None:
        self.n_states = n_states
        self._nan_vector, self._nan_matrix = np.full(n_states, np.nan), np.full((n_states, n_states), np.nan)
        self._nan_vector.setflags(write=False)  # shared by every entry without an estimate
        self._nan_matrix.setflags(write=False)
        self.identity = np.eye(n_states)
        self.identity.setflags(write=False)
        self.t: list[float] = []
        self.x_prior: list[np.ndarray] = []
        self.p_prior: list[np.ndarray] = []
        self.transition: list[np.ndarray] = []
        self.x: list[np.ndarray] = []
        self.p: list[np.ndarray] = []
        self.linked: list[bool] = []
        self.valid: list[bool] = []
        self.models: list[SindyModel] = []
        self.model_index: list[int] = []

    def __len__(self) -> int:
        return len(self.t)

    def _model_index(self, model: SindyModel) -> int:
        if not self.models or self.models[-1] is not model:
            self.models.append(model)
        return len(self.models) - 1

    def append(
        self,
        t: float,
        prior: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        posterior: tuple[np.ndarray, np.ndarray] | None,
        model: SindyModel,
    ) -> None:
        """Record one epoch; ``prior`` = (x, P, Phi) or None if it does not follow from the last epoch."""
        nan_vector, nan_matrix = self._nan_vector, self._nan_matrix
        linked = prior is not None and bool(self.valid) and self.valid[-1]
        x_prior, p_prior, transition = prior if prior is not None else (nan_vector, nan_matrix, nan_matrix)
        x, p = posterior if posterior is not None else (nan_vector, nan_matrix)
        self.t.append(float(t))
        self.x_prior.append(x_prior)
        self.p_prior.append(p_prior)
        self.transition.append(transition)
        self.x.append(x)
        self.p.append(p)
        self.linked.append(linked)
        self.valid.append(posterior is not None)
        self.model_index.append(self._model_index(model))


class NavigationFilter:
    """EKF with dynamic model compensation on GNSS position/velocity fixes.

    Typical loop (``u`` is the thrust acceleration commanded over the interval ending at the fix)::

        nav = NavigationFilter()
        for fix, u in ...:
            estimate = nav.step(fix, u)

    Around a rotating body the force model's library is time-dependent (its C22 turns with the body, see
    :mod:`controllers.kernel.small_body_library`): the filter then evaluates it at the epochs of the
    propagation, ``t - library_epoch`` seconds since the library's epoch (where theta = theta0). Start it
    from a complete fix (the first one it is given) or, with position-only fixes, from an a priori state and
    covariance (:meth:`initialize_from_prior`).

    Args:
        config: tuning.
        force_model: the navigation force model (default :func:`two_body_j2_model`).
        library_epoch: the filter time [s] of the force model library's epoch (only used by a time-dependent
            library; every later model, :meth:`set_force_model`, shares it).
    """

    def __init__(
        self,
        config: NavigationConfig = NavigationConfig(),
        force_model: SindyModel | None = None,
        library_epoch: float = 0.0,
    ) -> None:
        if not math.isfinite(library_epoch):
            raise ValueError(f"library_epoch must be a finite time in seconds, got {library_epoch!r}")
        self.config = config
        self.counters = NavigationCounters()
        self._model = force_model or two_body_j2_model()
        self._library_epoch = float(library_epoch)
        self._n = config.n_states
        self._scale = _STATE_SCALE[: self._n]
        self._scale_outer = _STATE_SCALE_OUTER[: self._n, : self._n]
        self._functions = self._functions_for(self._model, config)
        self._ekf = _DmcExtendedKalmanFilter(self._functions, self._n)
        self._t: float | None = None
        self._initialized = False
        self._consecutive_rejections = 0
        # After a divergence declared on gated-out fixes, a restart needs two consecutive complete fixes that
        # agree with each other: the fix that was just refused may be the outlier, so it is never used alone.
        self._candidate: GnssFix | None = None
        # Before the first start and after a divergence on position-only fixes: the last N of them and the thrust
        # since the oldest, (t0, t1, u) per step, from which the filter (re)starts (_restart_from_positions). A
        # complete fix or a prior starts it first when there is one (GNSS: the first complete fix).
        self._awaiting_positions = config.position_restart_fixes > 0
        self._position_fixes: deque[GnssFix] = deque(maxlen=max(config.position_restart_fixes, 1))
        self._restart_thrust: list[tuple[float, float, np.ndarray]] = []
        self._nis_window: deque[float] = deque(maxlen=config.divergence_window)
        self._pending_events: list[NavigationEvent] = []
        self._gate_bounds = {k: float(chi2.ppf(config.gate_probability, k)) for k in range(1, _N_MEAS + 1)}
        self._q_scale = np.outer(1.0 / self._scale, 1.0 / self._scale)
        self._q_cache: dict[float, np.ndarray] = {}
        self._sigma_floor = np.repeat(np.asarray(config.measurement_sigma_floor, float), 3)
        self._noise_cache: dict[bytes, np.ndarray] = {}
        self._history: FilterHistory | None = None
        self._transition: np.ndarray | None = None  # Phi since the last epoch, accumulated while recording
        self._unlinked = True  # the next epoch does not follow from the last recorded one
        self._other_model: tuple[SindyModel, _FilterFunctions] | None = None  # see natural_at
        # The last fix's NIS and log det S (for the change detection's likelihood ratio), and the shadow filter.
        self._last_fit: tuple[float, float] | None = None
        self._detecting = config.change_detection_sigma is not None  # this filter or its shadow (set below)
        self._is_shadow = False  # a shadow's divergences are its own business: no warning
        self._cusum = 0.0
        self._shadow: NavigationFilter | None = None
        if config.change_detection_sigma is not None:
            shadow_config = replace(
                config,
                unmodelled_acceleration_sigma=self._shadow_sigma(config.unmodelled_acceleration_sigma),
                change_detection_sigma=None,
            )
            self._shadow = NavigationFilter(shadow_config, self._model, library_epoch)
            self._shadow._detecting = True
            self._shadow._is_shadow = True

    # --- history (for a fixed-interval smoother) ---------------------------------------------------------
    def record_history(self) -> FilterHistory:
        """Start recording every following epoch (see :class:`FilterHistory`); returns the record."""
        self._history = FilterHistory(self._n)
        self._unlinked = True
        return self._history

    @property
    def history(self) -> FilterHistory | None:
        """The record started by :meth:`record_history`, or None."""
        return self._history

    def natural_at(
        self, x: np.ndarray, p: np.ndarray, model: SindyModel | None = None, t: float | None = None
    ) -> tuple[np.ndarray, ...]:
        """a_natural (3,), the empirical acceleration in ECI (3,) and P_a (3, 3), SI, of a *scaled* state ``x``
        with covariance ``p`` (as :class:`FilterHistory` holds them) under ``model`` (default: the filter's),
        at the filter time ``t`` [s] (as ``FilterHistory.t``; required when the model's library is
        time-dependent, ignored otherwise).

        Raises:
            NavigationError: a time-dependent model and no ``t``.
        """
        if model is None or model is self._model:
            functions = self._functions
        else:  # an earlier model of the record: bound once, not per epoch of a smoothed stretch
            if self._other_model is None or self._other_model[0] is not model:
                self._other_model = (model, self._functions_for(model, self.config))
            functions = self._other_model[1]
        if functions.natural_t is not None:
            if t is None or not math.isfinite(t):
                raise NavigationError(
                    "natural_at: the force model's library is time-dependent (a rotating body's field), so the "
                    f"epoch t [s] of the state is needed, got {t!r}"
                )
            functions.natural_t[0] = float(t) - self._library_epoch
        np.copyto(functions.natural_s, x)
        np.copyto(functions.natural_p, p)
        functions.natural()
        return functions.a_natural.copy(), functions.w_eci.copy(), functions.p_a.copy()

    # --- properties ----------------------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        return self._initialized

    @property
    def t(self) -> float | None:
        """Epoch of the current estimate [s] (None before the first fix)."""
        return self._t

    @property
    def shadow_counters(self) -> NavigationCounters | None:
        """The change-detection shadow filter's counters (its own re-initialisations, ...), or None without one."""
        return None if self._shadow is None else self._shadow.counters

    @property
    def force_model(self) -> SindyModel:
        return self._model

    @property
    def library_epoch(self) -> float:
        """The filter time [s] of the force model library's epoch (see the class docstring)."""
        return self._library_epoch

    @property
    def state(self) -> np.ndarray:
        """[r, v, w, b] (12,) in SI, or [r, v, w] (9,) without the bias, then the periodic coefficients
        (``config.periodic_slice``); w, b and the coefficients in the DMC frame (``config.dmc_frame``)."""
        return self._ekf.x * self._scale

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of :attr:`state` (12, 12) or (9, 9) in SI; w and b in the DMC frame."""
        return self._ekf.P * self._scale_outer

    @property
    def state_scale(self) -> np.ndarray:
        """SI value of one internal unit of each state component (the internal state is scaled)."""
        return self._scale.copy()

    def gate_bound(self, dof: int = _N_MEAS) -> float:
        """The NIS acceptance bound for ``dof`` measured components."""
        return self._gate_bounds[dof]

    # --- model ---------------------------------------------------------------------------------------
    def set_force_model(self, model: SindyModel, t: float | None = None, *, announce: bool = True) -> None:
        """Navigate with ``model`` from now on (e.g. the newly deployed identified model).

        The empirical acceleration is shifted by the change of the model acceleration at the current state,
        so that a_natural stays continuous and the DMC state keeps meaning "what the model misses". The shift
        goes to the bias where there is one (a model change is persistent), else to the Gauss-Markov state.
        """
        if self._shadow is not None:
            self._shadow.set_force_model(model, t, announce=False)
        a_old = self._model_acceleration_si() if self._initialized else None
        self._functions = self._functions_for(model, self.config)
        self._ekf.functions = self._functions
        self._model = model
        if a_old is not None:
            self._shift_empirical(a_old - self._model_acceleration_si())
        self._unlinked = True  # the empirical state jumped: a smoother must not run across this change
        when = self._t if t is None else float(t)
        if announce:  # a caller that swaps the model arc after arc reports the swaps itself
            self._event(
                when if when is not None else math.nan, "force_model_changed", f"navigation model: {model.label}"
            )

    def _shift_empirical(self, shift: np.ndarray) -> None:
        """Add ``shift`` [m/s^2, N frame] to the empirical acceleration (to the bias where there is one)."""
        if self.config.dmc_frame == "rtn":
            x = self.state
            shift = rtn_basis(x[:3], x[3:6]) @ shift
        empirical = slice(9, 12) if self.config.has_bias else slice(6, 9)
        self._ekf.x[empirical] += shift / _STATE_SCALE[empirical]

    def shift_empirical_acceleration(self, shift: Sequence[float] | np.ndarray) -> None:
        """Add ``shift`` [m/s^2, N frame] to the empirical acceleration now: what a caller does when the known
        acceleration it feeds with the thrust changes by -shift (a new field estimate), so that the empirical
        state keeps meaning "what the force model and the known acceleration miss" (as set_force_model does)."""
        shift = np.asarray(shift, float).reshape(3)
        if not np.all(np.isfinite(shift)):
            raise NavigationError(f"the empirical acceleration's shift must be finite, got {shift}")
        if self._shadow is not None and self._shadow.initialized:
            self._shadow.shift_empirical_acceleration(shift)
        if not self._initialized:
            return
        self._shift_empirical(shift)
        self._unlinked = True

    def set_unmodelled_acceleration_sigma(self, sigma: float) -> None:
        """Change sigma_m, the RMS of what the force model misses, from the next propagation on (the random
        walk's PSD q = 2 sigma_m^2 / tau_m, and the bias's and periodic coefficients' where they default to it):
        e.g. when a field estimate fed as known acceleration leaves less to miss. The covariance is kept; it
        relaxes to the new noise. A shadow filter keeps its own sigma, but stays looser than this one
        (:meth:`_shadow_sigma`)."""
        if not (math.isfinite(sigma) and sigma > 0.0):
            raise NavigationError(f"sigma_m must be positive and finite, got {sigma!r}")
        self.config = replace(self.config, unmodelled_acceleration_sigma=float(sigma))
        self._q_cache.clear()
        if self._shadow is not None:
            self._shadow.set_unmodelled_acceleration_sigma(self._shadow_sigma(float(sigma)))

    def _shadow_sigma(self, sigma: float) -> float:
        """The shadow's sigma_m: ``change_detection_sigma``, but at least :data:`_SHADOW_RATIO` times this filter's.
        A shadow tighter than the filter it watches would win the likelihood ratio on its tighter covariance, not
        on a change, and would itself diverge where the filter's model misses more than its sigma_m."""
        detection = self.config.change_detection_sigma
        assert detection is not None
        return max(float(detection), _SHADOW_RATIO * sigma)

    # --- filter steps --------------------------------------------------------------------------------
    def initialize(self, fix: GnssFix) -> None:
        """Start from a complete fix: x = z, w = b = 0, P from the fix sigmas and the DMC prior."""
        if not fix.available:
            raise NavigationError(f"cannot initialise from an incomplete fix at t = {fix.t} s")
        config = self.config
        if self._shadow is not None and not self._shadow.initialized:
            self._shadow.initialize(fix)
        self._cusum = 0.0
        sigma_w = config.initial_acceleration_sigma or config.unmodelled_acceleration_sigma
        sigmas = [self._measurement_sigma(fix), np.full(3, sigma_w)]
        if config.has_bias:
            sigmas.append(np.full(3, config.initial_bias_sigma or config.unmodelled_acceleration_sigma))
        if config.periodic_harmonics:
            sigma_p = config.periodic_initial_sigma or config.unmodelled_acceleration_sigma
            sigmas.append(np.full(6 * config.periodic_harmonics, sigma_p))
        sigma = np.concatenate(sigmas) / self._scale
        self._ekf.x = np.concatenate([np.asarray(fix.z, float), np.zeros(self._n - _N_MEAS)]) / self._scale
        self._ekf.P = np.diag(sigma**2)
        self._mark_started(float(fix.t), "filter initialised from a GNSS fix")

    def initialize_from_prior(
        self,
        t: float,
        state: Sequence[float] | np.ndarray,
        covariance: np.ndarray,
        empirical_sigma: float | None = None,
    ) -> None:
        """Start from an a priori estimate, e.g. the approach's orbit determination, when the fixes cannot
        start the filter by themselves (position-only fixes, such as landmark-derived positions, have no
        velocity): x = [r, v], w = b = 0.

        Args:
            t: epoch of the prior [s] (filter time).
            state: [r, v] (6,) [m, m/s], inertial.
            covariance: its covariance (6, 6) [m^2, m^2/s^2, m^2/s]; symmetric positive definite.
            empirical_sigma: initial 1-sigma of the empirical acceleration (and bias) states [m/s^2]; default
                ``config.initial_acceleration_sigma`` or sigma_m, as :meth:`initialize`.

        Raises:
            NavigationError: a state or covariance that is not finite, of the wrong shape, or not symmetric
                positive definite.
        """
        x = np.asarray(state, float)
        p6 = np.asarray(covariance, float)
        if x.shape != (6,) or p6.shape != (6, 6):
            raise NavigationError(
                f"initialize_from_prior needs a state (6,) [r, v] and a covariance (6, 6), got {x.shape} and {p6.shape}"
            )
        if not (math.isfinite(t) and np.all(np.isfinite(x)) and np.all(np.isfinite(p6))):
            raise NavigationError("initialize_from_prior: the epoch, state and covariance must be finite")
        asymmetry = float(np.max(np.abs(p6 - p6.T))) / max(float(np.max(np.abs(np.diag(p6)))), 1e-300)
        if asymmetry > 1e-9 or float(np.linalg.eigvalsh(0.5 * (p6 + p6.T)).min()) <= 0.0:
            raise NavigationError("initialize_from_prior: the covariance must be symmetric positive definite")
        if empirical_sigma is not None and not (math.isfinite(empirical_sigma) and empirical_sigma > 0.0):
            raise NavigationError(f"empirical_sigma must be positive and finite, got {empirical_sigma!r}")
        if self._shadow is not None:
            self._shadow.initialize_from_prior(t, x, p6, empirical_sigma)
        self._start_from_state(t, x, p6, empirical_sigma, "filter initialised from an a priori state and covariance")

    def _start_from_state(
        self, t: float, x: np.ndarray, p6: np.ndarray, empirical_sigma: float | None, message: str
    ) -> None:
        """x = [r, v] with covariance ``p6`` (SI), the empirical states at zero with their prior; an
        ``initialized`` event with ``message`` (the shadow filter is the caller's business)."""
        config = self.config
        self._cusum = 0.0
        sigma_w = empirical_sigma or config.initial_acceleration_sigma or config.unmodelled_acceleration_sigma
        sigma_b = empirical_sigma or config.initial_bias_sigma or config.unmodelled_acceleration_sigma
        p = np.zeros((self._n, self._n))
        p[:6, :6] = 0.5 * (p6 + p6.T)
        p[6:9, 6:9] = np.eye(3) * sigma_w**2
        if config.has_bias:
            p[9:12, 9:12] = np.eye(3) * sigma_b**2
        if config.periodic_harmonics:
            periodic = config.periodic_slice
            sigma_p = empirical_sigma or config.periodic_initial_sigma or config.unmodelled_acceleration_sigma
            p[periodic, periodic] = np.eye(6 * config.periodic_harmonics) * sigma_p**2
        self._ekf.x = np.concatenate([x, np.zeros(self._n - _N_MEAS)]) / self._scale
        self._ekf.P = p / self._scale_outer
        self._candidate = None
        self._mark_started(float(t), message)

    def _mark_started(self, t: float, message: str) -> None:
        """The bookkeeping of every (re)start, once the state and covariance are set: the filter time, the
        watches emptied (rejections, NIS window, the position-only fixes collected for a start), the smoother's
        link cut, and an ``initialized`` event with ``message``."""
        self._t = t
        self._initialized = True
        self._unlinked = True
        self._consecutive_rejections = 0
        self._nis_window.clear()
        self._awaiting_positions = False
        self._position_fixes.clear()
        self._restart_thrust.clear()
        self._event(t, "initialized", message)

    def predict(self, t: float, thrust_acceleration: Sequence[float] | np.ndarray | None = None) -> None:
        """Propagate state and covariance to ``t`` [s] under a constant thrust acceleration [m/s^2]."""
        if not self._initialized:
            raise NavigationError("predict() before the filter was initialised")
        if self._t is None:
            raise RuntimeError("the filter is initialised but has no epoch: initialize() must set it")
        dt = float(t) - self._t
        if dt < 0.0:
            raise NavigationError(f"time runs backwards: estimate at {self._t} s, asked for {t} s")
        if dt == 0.0:
            return
        if self._shadow is not None and self._shadow.initialized:
            self._shadow.predict(t, thrust_acceleration)
        functions = self._functions
        if thrust_acceleration is None:
            functions.u.fill(0.0)
        else:
            functions.u[:] = np.asarray(thrust_acceleration, float).reshape(3)
        n_sub = max(1, math.ceil(dt / self.config.max_integration_step - 1e-9))
        h = dt / n_sub
        self._ekf.Q = self._process_noise(h)
        functions.h[0] = h  # xi and tau were written when the functions were bound
        t0 = functions.t0
        if t0 is None:
            for _ in range(n_sub):
                self._ekf.predict()
                if self._transition is not None:
                    self._transition = self._ekf.F @ self._transition
        else:  # a time-dependent model: each RK4 step starts at its own epoch (since the library epoch)
            start = self._t - self._library_epoch
            for i in range(n_sub):
                t0[0] = start + i * h
                self._ekf.predict()
                if self._transition is not None:
                    self._transition = self._ekf.F @ self._transition
        self._t = float(t)

    def step(self, fix: GnssFix, thrust_acceleration: Sequence[float] | np.ndarray | None = None) -> NavigationEstimate:
        """Process one fix epoch: propagate to ``fix.t``, then gate and update with the finite components.

        Never raises for bad data: a missing fix is a prediction-only step, an outlier is gated out, and a
        diverged filter restarts from the next complete fix.
        """
        # The shadow steps first: this filter's predict() then finds it already at fix.t.
        shadow_fit = None if self._shadow is None else self._shadow._step_for_detection(fix, thrust_acceleration)
        estimate = self._step(fix, thrust_acceleration)
        assert estimate is not None
        if shadow_fit is not None and self._last_fit is not None and estimate.initialized:
            self._detect_change(fix.t, shadow_fit, self._last_fit)
            # The estimate returned is this fix's own; a switch to the shadow's state shows from the next fix.
            if self._pending_events:  # the detection's event goes out with this estimate
                estimate = replace(estimate, events=estimate.events + tuple(self._pending_events))
                self._pending_events = []
        return estimate

    def _step_for_detection(self, fix: GnssFix, thrust_acceleration) -> tuple[float, float] | None:
        """The shadow's step: (NIS, log det S) of the fix if it accepted it, else None (an outlier, or the
        shadow not running); no estimate is built."""
        accepted = self.counters.updates
        self._step(fix, thrust_acceleration, build_estimate=False)
        self._pending_events.clear()  # the shadow's own events (its outliers, restarts) are not reported
        return self._last_fit if self.counters.updates > accepted else None

    def _detect_change(self, t: float, shadow_fit: tuple[float, float], fit: tuple[float, float]) -> None:
        """CUSUM of log p_shadow(z) - log p(z), with log p = -(NIS + log det S) / 2 + const for both."""
        assert self._shadow is not None
        self._cusum = max(0.0, self._cusum + 0.5 * ((fit[0] + fit[1]) - (shadow_fit[0] + shadow_fit[1])))
        if self._cusum <= self.config.change_detection_threshold:
            return
        shadow = self._shadow
        self._event(
            t,
            "force_change_detected",
            f"the fixes favour the shadow filter (sigma_m {self.config.change_detection_sigma:.3g} m/s^2) by "
            f"{self._cusum:.1f} nats: the missed force changed; the estimate is taken from it",
        )
        self.counters.changes_detected += 1
        self._ekf.x = shadow._ekf.x.copy()
        self._ekf.P = shadow._ekf.P.copy()
        self._unlinked = True  # the state jumped: a smoother must not run across this
        self._cusum = 0.0

    def _step(self, fix: GnssFix, thrust_acceleration, build_estimate: bool = True) -> NavigationEstimate | None:
        """:meth:`step` without the change detection; no estimate is built with ``build_estimate=False``."""
        self._last_fit = None
        estimate = self._estimate if build_estimate else _no_estimate
        if not self._initialized:
            if fix.available and self._may_start_from(fix):
                self.initialize(fix)
                return self._recorded(fix.t, None, estimate(math.nan, True, _N_MEAS))
            if self._awaiting_positions and self._restart_from_positions(fix, thrust_acceleration):
                return self._recorded(fix.t, None, estimate(math.nan, True, 3))
            self._t = float(fix.t) if self._t is None else max(self._t, float(fix.t))
            return self._recorded(fix.t, None, estimate(math.nan, False, int(np.isfinite(fix.z).sum())))

        self.predict(fix.t, thrust_acceleration)
        prior = None
        if self._history is not None and not self._unlinked and self._transition is not None:
            prior = (self._ekf.x.copy(), self._ekf.P.copy(), self._transition)
        self._transition = None
        finite = np.isfinite(fix.z)
        if finite.all():
            measured, n_measured = None, _N_MEAS
        else:
            measured, n_measured = finite, int(finite.sum())
            if n_measured == 0:
                self.counters.missing += 1
                self._check_covariance()
                return self._recorded(fix.t, prior, estimate(math.nan, False, 0))
        resets = self.counters.resets
        nis, accepted = self._gated_update(fix, measured, n_measured)
        if self.counters.resets != resets:  # diverged in this step: the state is a restart (or none)
            prior = None
        return self._recorded(fix.t, prior, estimate(nis, accepted, n_measured))

    def _recorded(self, t: float, prior, estimate: NavigationEstimate | None) -> NavigationEstimate | None:
        """Append this epoch to the history (if recording) and hand the estimate through."""
        history = self._history
        if history is not None:
            posterior = (self._ekf.x.copy(), self._ekf.P.copy()) if self._initialized else None
            history.append(t, prior, posterior, self._model)
            self._unlinked = posterior is None
            # Phi of the next epoch accumulates over every predict() until then (also the caller's own, e.g.
            # at a thrust change between fixes). The identity is read-only: predict() replaces it.
            self._transition = history.identity if posterior is not None else None
        return estimate

    def current_estimate(self) -> NavigationEstimate:
        """The estimate at the current epoch without new data (pending events are handed out with it)."""
        return self._estimate(math.nan, False, 0)

    # --- internals -----------------------------------------------------------------------------------
    @staticmethod
    def _functions_for(model: SindyModel, config: NavigationConfig) -> _FilterFunctions:
        # Buffers are per filter instance (they hold the argument arrays); the compiled functions are shared.
        functions = _FilterFunctions(
            _filter_functions(
                model.library,
                tuple(bool(a) for a in model.active),
                config.dmc_frame,
                config.has_bias,
                config.periodic_harmonics,
                _phase_rotation(config),
            )
        )
        functions.xi[:] = functions.natural_xi[:] = np.asarray(model.coefficients, dtype=float)
        functions.tau[0] = config.gauss_markov_time_constant
        return functions

    def _gated_update(self, fix: GnssFix, measured: np.ndarray | None, n_measured: int) -> tuple[float, bool]:
        """Gate the fix on its NIS, then update with it. ``measured``: mask of the finite components, None if all."""
        ekf = self._ekf
        z_si = np.asarray(fix.z, float)
        r = self._measurement_noise(fix)
        # NIS of y = z - H x with S = H P H^T + R (H selects the measured components), checked against the
        # gate before the posterior computed with it is taken.
        compiled_nis = ekf.innovate(z_si, measured, r)
        fallback = compiled_nis is None
        if compiled_nis is None:  # S not positive definite (a broken P, repaired below): filterpy's update
            idx = np.arange(_N_MEAS) if measured is None else np.flatnonzero(measured)
            z = z_si[idx] / _STATE_SCALE[idx]
            r_matrix = np.diag(r[idx])
            y = z - ekf.x[idx]
            nis = float(y @ np.linalg.solve(ekf.P[np.ix_(idx, idx)] + r_matrix, y))
        else:
            nis = compiled_nis
        if self._detecting and math.isfinite(nis):  # the fix's likelihood, gated out or not
            log_det = (
                float(np.linalg.slogdet(ekf.P[np.ix_(idx, idx)] + r_matrix)[1])
                if fallback
                else float(self._functions.log_det_s[0])
            )
            self._last_fit = (nis, log_det)
        # A NIS that is not a finite non-negative number (a fix of 1e300 m overflows to -inf) is a rejection.
        if not (math.isfinite(nis) and 0.0 <= nis <= self._gate_bounds[n_measured]):
            self._check_covariance()
            self._reject(fix, nis, n_measured)
            return nis, False
        if fallback:
            h = np.eye(self._n)[idx]
            ekf.update(z, HJacobian=lambda _x: h, Hx=lambda x: h @ x, R=r_matrix)
        else:
            ekf.accept(z_si)
        self.counters.updates += 1
        self._consecutive_rejections = 0
        self._check_covariance()
        self._watch_nis(fix, nis / n_measured)
        return nis, True

    def _reject(self, fix: GnssFix, nis: float, dof: int) -> None:
        self.counters.rejected += 1
        self._consecutive_rejections += 1
        bound = self._gate_bounds[dof]
        self._event(fix.t, "outlier_rejected", f"fix gated out: NIS {nis:.3g} > {bound:.3g} (dof {dof})")
        if self._consecutive_rejections >= self.config.max_consecutive_rejections:
            self._declare_divergence(
                fix, f"{self._consecutive_rejections} consecutive fixes gated out", fix_was_rejected=True
            )

    def _watch_nis(self, fix: GnssFix, nis_per_dof: float) -> None:
        self._nis_window.append(nis_per_dof)
        if len(self._nis_window) == self._nis_window.maxlen:
            mean = sum(self._nis_window) / len(self._nis_window)
            if mean > self.config.divergence_nis_ratio:
                self._declare_divergence(fix, f"mean NIS/dof {mean:.3g} over {len(self._nis_window)} fixes")

    def _declare_divergence(self, fix: GnssFix, reason: str, fix_was_rejected: bool = False) -> None:
        """Drop the state. After a NIS drift (the fixes were accepted: the filter, not the fixes, is off),
        restart from this fix if it is complete. After fixes were gated out, the fix may be the outlier: restart
        from two consecutive complete fixes that agree (estimates are NaN until then)."""
        self.counters.resets += 1
        self._initialized = False
        self._candidate = fix if fix_was_rejected and fix.available else None
        restart_now = fix.available and not fix_was_rejected
        source = (
            "this fix"
            if restart_now
            else "two consecutive fixes that agree"
            if fix_was_rejected
            else "the next complete fix"
        )
        n_positions = self.config.position_restart_fixes
        if _position_only(fix) and n_positions:
            # Landmark fixes: restart from N consecutive ones that agree; this one (an outlier, perhaps) is the
            # first of them, and the consistency test of the N refuses it if it is off.
            source = f"{n_positions} consecutive position-only fixes that agree"
            self._awaiting_positions = True
            self._position_fixes.clear()
            self._restart_thrust.clear()
            self._position_fixes.append(fix)
        message = f"filter diverged ({reason}); re-initialising from {source}"
        self._event(fix.t, "divergence_reset", message)
        if self.counters.resets == 1 and not self._is_shadow:  # later resets: events only, not a warning storm
            warnings.warn(f"t = {fix.t:.1f} s: {message}", NavigationDivergenceWarning, stacklevel=4)
        if restart_now and self._may_start_from(fix):
            self.initialize(fix)

    def _may_start_from(self, fix: GnssFix) -> bool:
        """Whether a complete fix may (re)start the filter: it must be physically plausible, and after a
        divergence on gated-out fixes it must agree with the complete fix before it."""
        r = np.asarray(fix.z[:3], float)
        mu = self._model.library.units.mu
        if not self._plausible_start(fix.t, r, np.asarray(fix.z[3:6], float), "fix"):
            return False
        if self._candidate is None or not self._candidate.available:
            ok = self._candidate is None
            self._candidate = None if ok else fix
            return ok
        previous, self._candidate = self._candidate, fix
        # Two-body prediction of the previous fix over the interval (the jerk term is below a metre in 10 s).
        dt = float(fix.t - previous.t)
        r0, v0 = np.asarray(previous.z[:3], float), np.asarray(previous.z[3:6], float)
        predicted = r0 + v0 * dt - 0.5 * mu * r0 / float(np.linalg.norm(r0)) ** 3 * dt * dt
        sigma = math.sqrt(
            float(np.sum(np.square(fix.sigma[:3]) + np.square(previous.sigma[:3])))
            + float(np.sum(np.square(previous.sigma[3:6]))) * dt * dt
        )
        agree = float(np.linalg.norm(r - predicted)) < 6.0 * sigma + 10.0
        if agree:
            self._candidate = None
        else:
            self.counters.refused_initializations += 1
            self._event(fix.t, "initialization_refused", "two consecutive fixes disagree: waiting for a third")
        return agree

    def _plausible_start(self, t: float, r: np.ndarray, v: np.ndarray, what: str) -> bool:
        """Whether [r, v] is an orbit to (re)start from: |r| above 0.1 length unit (and below 1e8 m), |v| below
        1.2 times the escape speed of the model's GM; else an ``initialization_refused`` event."""
        radius, speed = float(np.linalg.norm(r)), float(np.linalg.norm(v))
        units = self._model.library.units  # mu and the body's length scale
        mu = units.mu
        plausible = 0.1 * units.length_unit < radius < _MAX_RADIUS_M and speed < 1.2 * math.sqrt(2.0 * mu / radius)
        if not plausible:
            self.counters.refused_initializations += 1
            self._event(
                t,
                "initialization_refused",
                f"{what} refused as a starting point: |r| = {radius:.4g} m, |v| = {speed:.4g} m/s is not an orbit",
            )
        return plausible

    def _restart_from_positions(self, fix: GnssFix, thrust_acceleration) -> bool:
        """Collect position-only fixes after a divergence; restart from the last N when they agree.

        Every step while waiting adds its interval's known thrust; a position-only fix joins the last N fixes
        (a missing fix only lets time pass). With N of them, :meth:`_fit_positions` gives [r, v] at the last
        one and its covariance, and the chi-square of the fit's residuals says whether they agree.
        """
        t_prev = self._t
        if self._position_fixes and t_prev is not None and float(fix.t) > t_prev:
            u = np.zeros(3) if thrust_acceleration is None else np.asarray(thrust_acceleration, float).reshape(3)
            self._restart_thrust.append((t_prev, float(fix.t), u.copy()))
        if not _position_only(fix):
            return False
        fixes = self._position_fixes
        fixes.append(fix)
        self._restart_thrust = [seg for seg in self._restart_thrust if seg[1] > float(fixes[0].t)]
        n = self.config.position_restart_fixes
        if len(fixes) < n:
            return False
        fitted = self._fit_positions()
        if fitted is None:
            return False
        x, p6, chi_square = fitted
        dof = 3 * (n - 2)
        bound = float(chi2.ppf(self.config.gate_probability, dof))
        if not chi_square <= bound:
            self.counters.refused_initializations += 1
            self._event(
                fix.t,
                "initialization_refused",
                f"{n} position-only fixes disagree (chi-square {chi_square:.3g} > {bound:.3g}, dof {dof}): "
                "waiting for the next",
            )
            return False
        if not self._plausible_start(fix.t, x[:3], x[3:], f"the fit of {n} position-only fixes"):
            return False
        self._start_from_state(
            float(fix.t),
            x,
            p6,
            None,
            f"filter {'re-initialised' if self.counters.resets else 'initialised'} from {n} position-only fixes "
            f"(velocity from their fit under the force model, chi-square {chi_square:.3g} for dof {dof})",
        )
        return True

    def _fit_positions(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """[r, v] at the last of the collected fixes, its covariance (6, 6) and the fit's chi-square, SI.

        Per inertial axis, r(tau) = r_N + v_N tau + D(tau), tau = t - t_N <= 0, where D'' = a, D(0) = D'(0) = 0,
        a the force model's acceleration at the fixes (linear in time between them; the empirical acceleration
        reset to zero) plus the known thrust of each step. Weighted least squares of (r_N, v_N) on the fixes,
        covariance (A^T W A)^-1 plus sigma_w^2 b b^T, b the fit's response to a constant unit acceleration
        (what the model misses, of the DMC prior's size sigma_w). Two passes: the second evaluates a velocity-
        dependent model (drag) at the first pass's velocities. None if the fixes' times do not increase.
        """
        fixes = list(self._position_fixes)
        t_end = float(fixes[-1].t)
        tau = np.array([float(f.t) - t_end for f in fixes])
        if np.any(np.diff(tau) <= 0.0):
            return None
        z = np.array([np.asarray(f.z[:3], float) for f in fixes])
        weight = 1.0 / np.square(np.array([self._measurement_sigma(f)[:3] for f in fixes]))
        config = self.config
        sigma_w = config.initial_acceleration_sigma or config.unmodelled_acceleration_sigma
        design = np.stack([np.ones_like(tau), tau], axis=1)
        zero_p = np.zeros((self._n, self._n))
        empty = np.zeros(self._n - _N_MEAS)
        velocities = np.gradient(z, tau, axis=0)
        x, p6, chi_square = np.zeros(6), np.zeros((6, 6)), 0.0
        for _ in range(2):
            a = np.array(
                [
                    self.natural_at(np.concatenate([z_i, v_i, empty]) / self._scale, zero_p, t=t_end + tau_i)[0]
                    for z_i, v_i, tau_i in zip(z, velocities, tau, strict=True)
                ]
            )
            d, d_dot = self._double_integral(t_end, tau, a)
            chi_square = 0.0
            for j in range(3):
                normal = design.T @ (design * weight[:, j, None])
                c = np.linalg.inv(normal)
                coef = c @ (design.T @ (weight[:, j] * (z[:, j] - d[:, j])))
                residual = z[:, j] - d[:, j] - design @ coef
                chi_square += float(np.sum(weight[:, j] * residual**2))
                b = c @ (design.T @ (weight[:, j] * 0.5 * tau**2))
                c = c + sigma_w**2 * np.outer(b, b)
                x[j], x[3 + j] = coef
                p6[j, j], p6[3 + j, 3 + j] = c[0, 0], c[1, 1]
                p6[j, 3 + j] = p6[3 + j, j] = c[0, 1]
            velocities = x[3:] + d_dot
        return x, p6, chi_square

    def _double_integral(self, t_end: float, tau: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """D(tau_i) and D'(tau_i) (n, 3) of D'' = a(s) + u(s), D(0) = D'(0) = 0, integrated back from tau = 0:
        a linear between the fix epochs ``tau`` (ascending, the last 0), u the thrust of each recorded step,
        constant over it (the knots are the fixes' and the steps' epochs: exact for that a and u)."""
        segments = [(t0 - t_end, t1 - t_end, u) for t0, t1, u in self._restart_thrust]
        knots = sorted({*tau.tolist(), *(s for seg in segments for s in seg[:2] if tau[0] <= s <= 0.0)}, reverse=True)

        def model(s: float) -> np.ndarray:
            return np.array([np.interp(s, tau, a[:, j]) for j in range(3)])

        def thrust(mid: float) -> np.ndarray:
            for s0, s1, u in segments:
                if s0 < mid <= s1:
                    return u
            return np.zeros(3)

        value, rate = np.zeros(3), np.zeros(3)
        at = {0.0: (value, rate)}
        for s_a, s_b in pairwise(knots):
            h = s_b - s_a  # < 0
            u = thrust(0.5 * (s_a + s_b))
            a_a, a_b = model(s_a) + u, model(s_b) + u
            value = value + rate * h + a_a * h * h / 2.0 + (a_b - a_a) * h * h / 6.0
            rate = rate + a_a * h + (a_b - a_a) * h / 2.0
            at[s_b] = (value, rate)
        return np.array([at[s][0] for s in tau]), np.array([at[s][1] for s in tau])

    def _check_covariance(self) -> None:
        """Symmetrise P; if it lost symmetry beyond round-off or is not positive definite, repair and report."""
        fn, p = self._functions, self._ekf.P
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
        self._ekf.P = p
        if problem is not None:
            self.counters.covariance_repairs += 1
            self._event(self._t, "covariance_repaired", f"covariance repaired: {problem}")

    def _process_noise(self, h: float) -> np.ndarray:
        """Q over one RK4 step in scaled units: the per-axis DMC block placed on the x, y, z triples (the
        predict function turns it into the empirical acceleration's frame, see :func:`_frame_process_noise`)."""
        q = self._q_cache.get(h)
        if q is None:
            if len(self._q_cache) > 64:
                self._q_cache.clear()
            q = self._q_cache[h] = self._assemble_process_noise(h)
        return q

    def _assemble_process_noise(self, h: float) -> np.ndarray:
        c = self.config
        tau, psd = c.gauss_markov_time_constant, c.process_noise_psd
        if c.has_bias:
            q_axis = dmc_bias_process_noise(h, tau, psd, c.bias_process_noise_psd)
        else:
            q_axis = dmc_process_noise(h, tau, psd)
        q = np.zeros((self._n, self._n))
        n_base = _n_states(c.empirical_model)
        for axis in range(3):
            idx = list(range(axis, n_base, 3))  # [r, v, w(, b)] of this axis
            q[np.ix_(idx, idx)] = q_axis
        # The periodic coefficients' random walks: q_p h on their diagonal. Their share of r and v over a step
        # (the cross terms, of order q_p h^2) is left out: q_p is the coefficients' drift, far below the DMC's q.
        periodic = c.periodic_slice
        q[periodic, periodic] = np.eye(periodic.stop - periodic.start) * c.periodic_process_noise_psd * h
        return q * self._q_scale

    def _measurement_sigma(self, fix: GnssFix) -> np.ndarray:
        floor = self._sigma_floor
        sigma = np.asarray(fix.sigma, float).reshape(_N_MEAS)
        return np.maximum(np.where(np.isfinite(sigma), sigma, floor), floor)

    def _measurement_noise(self, fix: GnssFix) -> np.ndarray:
        """The diagonal of R (6,) in scaled units for all six components; cached per sigma (a receiver reports
        the same sigmas fix after fix). Read-only."""
        key = np.asarray(fix.sigma, float).tobytes()
        r = self._noise_cache.get(key)
        if r is None:
            if len(self._noise_cache) > 64:
                self._noise_cache.clear()
            r = self._noise_cache[key] = (self._measurement_sigma(fix) / _STATE_SCALE[:_N_MEAS]) ** 2
            r.setflags(write=False)
        return r

    def _model_acceleration_si(self) -> np.ndarray:
        a_nat, w_eci, _ = self._natural_si()
        return a_nat - w_eci

    def _natural_si(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At the current state: a_natural (3,) and the empirical acceleration in ECI (3,) [m/s^2], and the
        covariance of a_natural (3, 3) [m^2/s^4]; fresh arrays."""
        fn = self._functions
        if fn.natural_t is not None:
            fn.natural_t[0] = (math.nan if self._t is None else self._t) - self._library_epoch
        np.copyto(fn.natural_s, self._ekf.x)
        np.copyto(fn.natural_p, self._ekf.P)
        fn.natural()
        return fn.a_natural.copy(), fn.w_eci.copy(), fn.p_a.copy()

    def _event(self, t: float | None, kind: str, message: str) -> None:
        self._pending_events.append(NavigationEvent(math.nan if t is None else float(t), kind, message))

    def _estimate(self, nis: float, accepted: bool, measured_components: int) -> NavigationEstimate:
        events, self._pending_events = tuple(self._pending_events), []
        t = math.nan if self._t is None else self._t
        if not self._initialized:
            nan6, nan3 = np.full(6, np.nan), np.full(3, np.nan)
            return NavigationEstimate(
                t,
                nan6,
                np.full((6, 6), np.nan),
                nan3,
                np.full((3, 3), np.nan),
                nis,
                accepted,
                events,
                nan3.copy(),
                np.full((self._n, self._n), np.nan),
                measured_components,
                False,
            )
        x = self.state
        p_full = self.covariance
        a_nat, w_eci, p_a = self._natural_si()  # P_a = J P J^T, J = d a_natural / d s, symmetrised
        harmonics = self.config.periodic_harmonics
        periodic = x[self.config.periodic_slice].reshape(harmonics, 2, 3) if harmonics else None
        return NavigationEstimate(
            t,
            x[:6],
            p_full[:6, :6],
            a_nat,
            p_a,
            nis,
            accepted,
            events,
            w_eci,
            p_full,
            measured_components,
            True,
            periodic,
        )
