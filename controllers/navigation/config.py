"""The navigation filter's tuning (:class:`NavigationConfig`) and the layout of its state.

The state is [r, v, w] (9) for the ``"random-walk"`` and ``"gauss-markov"`` empirical models, or [r, v, w, b]
(12) for ``"bias+gauss-markov"``; with H periodic harmonics 6 H more states follow, the coefficients
[c_1, s_1, ..., c_H, s_H] (3 each): at most 12 + 6 x 4 = 36 states. Internally the state is scaled (m, mm/s,
then um/s^2 for every empirical state, :data:`STATE_SCALE`) so that the covariance entries are of order one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["NavigationConfig", "EMPIRICAL_MODELS", "PERIODIC_PHASES"]

# Empirical-acceleration models (NavigationConfig.empirical_model) and the periodic harmonics' phases.
EMPIRICAL_MODELS = ("random-walk", "bias+gauss-markov", "gauss-markov")
PERIODIC_PHASES = ("argument-of-latitude", "body-longitude")  # NavigationConfig.periodic_phase

# The state's layout, for the navigation package's modules.
N_STATES = 12  # [r, v, w, b]: the "bias+gauss-markov" model
N_STATES_GAUSS_MARKOV = 9  # [r, v, w]: the "random-walk" and "gauss-markov" models
MAX_HARMONICS = 4  # periodic_harmonics: at most 4 per revolution (6 x 4 = 24 more states)
N_MEAS = 6  # a fix measures [r, v]: the first 6 states
# SI value of one internal unit for [r, v, w, b, c_1, s_1, ...]: m, mm/s, then um/s^2 for every empirical
# state (a 9-state filter uses the first 9; the periodic coefficients follow w, or b with the bias).
STATE_SCALE = np.array([1.0] * 3 + [1e-3] * 3 + [1e-6] * (6 + 6 * MAX_HARMONICS))
STATE_SCALE_OUTER = np.outer(STATE_SCALE, STATE_SCALE)
ONE_ORBIT_S = 5400.0  # the Gauss-Markov time constant of the "gauss-markov" model when none is given


def n_states(empirical_model: str, harmonics: int = 0) -> int:
    """The state dimension of an empirical model with ``harmonics`` periodic harmonics."""
    base = N_STATES if empirical_model == "bias+gauss-markov" else N_STATES_GAUSS_MARKOV
    return base + 6 * harmonics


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
    periodic_change_time: float = ONE_ORBIT_S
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
        if not (isinstance(self.periodic_harmonics, int) and 0 <= self.periodic_harmonics <= MAX_HARMONICS):
            raise ValueError(
                f"periodic_harmonics must be an integer in [0, {MAX_HARMONICS}], got {self.periodic_harmonics!r}"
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
        return n_states(self.empirical_model, self.periodic_harmonics)

    @property
    def periodic_slice(self) -> slice:
        """Where the periodic coefficients [c_1, s_1, c_2, s_2, ...] (3 each) sit in the state."""
        start = n_states(self.empirical_model)
        return slice(start, start + 6 * self.periodic_harmonics)

    @property
    def periodic_phase_rotation(self) -> tuple[float, float] | None:
        """``body_rotation`` when the periodic harmonics' phase is the body-fixed longitude, else None (the
        argument of latitude, or no harmonics)."""
        if self.periodic_harmonics == 0 or self.periodic_phase != "body-longitude" or self.body_rotation is None:
            return None
        return (float(self.body_rotation[0]), float(self.body_rotation[1]))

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
        return self.unmodelled_correlation_time if self.has_bias else ONE_ORBIT_S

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
