"""The navigation filter's core: an extended Kalman filter with dynamic model compensation (DMC) on GNSS
position/velocity (or position-only) fixes. The package docstring (:mod:`controllers.navigation`) has the
state, the dynamics and the map of the modules.

:class:`NavigationFilter` drives filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` (Joseph-form
update), whose arithmetic is four compiled CasADi functions (:mod:`controllers.navigation.compiled`,
:mod:`controllers.navigation.ekf`; about 20 us a step), and adds what a flight filter needs: a chi-square
innovation gate, prediction-only steps for missing (NaN) fixes, covariance repair, divergence detection with
re-initialisation (:mod:`controllers.navigation.restart`), force-model switching, a record for the smoother
(:class:`~controllers.navigation.history.FilterHistory`) and :class:`~controllers.navigation.estimate.NavigationEvent`
records for the recorder. The change detection (``NavigationConfig.change_detection_sigma``) is a layer above it
(:mod:`controllers.navigation.change_detection`).

Internally the state is scaled (m, mm/s, and um/s^2 for every empirical state) so that the covariance entries
are of order one; everything public is SI.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import replace
from typing import ClassVar

import numpy as np
from scipy.stats import chi2

from controllers.kernel.frames import rtn_basis
from controllers.kernel.library import SindyModel
from controllers.navigation.compiled import FilterFunctions
from controllers.navigation.config import N_MEAS, STATE_SCALE, STATE_SCALE_OUTER, NavigationConfig
from controllers.navigation.dmc import ScaledProcessNoise, two_body_j2_model
from controllers.navigation.ekf import DmcExtendedKalmanFilter, FunctionBuffers, MeasurementNoise
from controllers.navigation.estimate import (
    NavigationCounters,
    NavigationDivergenceWarning,
    NavigationError,
    NavigationEstimate,
    NavigationEvent,
)
from controllers.navigation.history import FilterHistory
from controllers.navigation.measurements import GnssFix
from controllers.navigation.restart import (
    DivergenceWatch,
    Restarts,
    checked_prior,
    fix_start_sigmas,
    prior_start_covariance,
)

__all__ = ["NavigationFilter"]

_DEFAULT_CONFIG = NavigationConfig()


def _no_estimate(nis: float, accepted: bool, measured_components: int) -> None:
    """What :meth:`NavigationFilter.assimilate` builds instead of an estimate."""
    return None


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

    A ``config`` with ``change_detection_sigma`` builds the filter with a shadow beside it,
    :class:`~controllers.navigation.change_detection.ChangeDetectingFilter` (a subclass that declares itself
    with ``detects_changes=True``): the same interface, so a caller need not know which it flies.

    Args:
        config: tuning.
        force_model: the navigation force model (default :func:`~controllers.navigation.dmc.two_body_j2_model`).
        library_epoch: the filter time [s] of the force model library's epoch (only used by a time-dependent
            library; every later model, :meth:`set_force_model`, shares it).
    """

    _change_detecting: ClassVar[type[NavigationFilter] | None] = None  # set by the subclass that declares it

    def __init_subclass__(cls, detects_changes: bool = False, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if detects_changes:
            NavigationFilter._change_detecting = cls

    def __new__(
        cls,
        config: NavigationConfig = _DEFAULT_CONFIG,
        force_model: SindyModel | None = None,
        library_epoch: float = 0.0,
    ) -> NavigationFilter:
        if cls is NavigationFilter and config.change_detection_sigma is not None:
            if NavigationFilter._change_detecting is None:  # only if the package's __init__ did not run
                raise NavigationError(
                    "change_detection_sigma needs controllers.navigation.change_detection: import the package"
                )
            cls = NavigationFilter._change_detecting
        return super().__new__(cls)

    def __init__(
        self,
        config: NavigationConfig = _DEFAULT_CONFIG,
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
        self._scale = STATE_SCALE[: self._n]
        self._scale_outer = STATE_SCALE_OUTER[: self._n, : self._n]
        self._functions = FunctionBuffers.for_model(self._model, config)
        self._ekf = DmcExtendedKalmanFilter(self._functions, self._n)
        self._t: float | None = None
        self._initialized = False
        self._watch = DivergenceWatch(config)
        self._restarts = Restarts(config.position_restart_fixes, self._refuse_start)
        self._pending_events: list[NavigationEvent] = []
        self._gate_bounds = {k: float(chi2.ppf(config.gate_probability, k)) for k in range(1, N_MEAS + 1)}
        self._process_noise = ScaledProcessNoise(config, self._scale)
        self._noise = MeasurementNoise(config.measurement_sigma_floor)
        self._history: FilterHistory | None = None
        self._transition: np.ndarray | None = None  # Phi since the last epoch, accumulated while recording
        self._unlinked = True  # the next epoch does not follow from the last recorded one
        self._other_model: tuple[SindyModel, FunctionBuffers] | None = None  # see natural_at
        self._last_fit: tuple[float, float] | None = None  # the last fix's NIS and log det S
        self._is_shadow = False  # a change detection's shadow: its divergences are its own business, no warning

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
                self._other_model = (model, FunctionBuffers.for_model(model, self.config))
            functions = self._other_model[1]
        if functions.natural_t is None:
            return functions.natural_of(x, p, math.nan)
        if t is None or not math.isfinite(t):
            raise NavigationError(
                "natural_at: the force model's library is time-dependent (a rotating body's field), so the "
                f"epoch t [s] of the state is needed, got {t!r}"
            )
        return functions.natural_of(x, p, float(t) - self._library_epoch)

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
        """Covariance of :attr:`state` (n, n) in SI; w, b and the periodic coefficients in the DMC frame."""
        return self._ekf.P * self._scale_outer

    @property
    def state_scale(self) -> np.ndarray:
        """SI value of one internal unit of each state component (the internal state is scaled)."""
        return self._scale.copy()

    def gate_bound(self, dof: int = N_MEAS) -> float:
        """The NIS acceptance bound for ``dof`` measured components."""
        return self._gate_bounds[dof]

    @property
    def shadow_counters(self) -> NavigationCounters | None:
        """The change-detection shadow filter's counters (its own re-initialisations, ...), or None without one."""
        return None

    @property
    def last_fit(self) -> tuple[float, float] | None:
        """(NIS, log det S) of the fix of the last step, gated out or not, or None (no fix was weighed): its
        log-likelihood is -(NIS + log det S) / 2 + const (the change detection's ratio)."""
        return self._last_fit

    # --- inspection: documented test hooks ----------------------------------------------------------
    @property
    def scaled_state(self) -> np.ndarray:
        """A copy of the internal (scaled) state: :attr:`state` / :attr:`state_scale`, exactly as the filter and
        :class:`~controllers.navigation.history.FilterHistory` hold it (the input of :meth:`natural_at`)."""
        return self._ekf.x.copy()

    @property
    def scaled_covariance(self) -> np.ndarray:
        """A copy of the internal (scaled) covariance, as :attr:`scaled_state`."""
        return self._ekf.P.copy()

    def inject_scaled_state(self, x: np.ndarray | None = None, p: np.ndarray | None = None) -> None:
        """Test and fault-injection hook: overwrite the internal (scaled) state and/or covariance as given,
        unchecked (e.g. a covariance broken the way round-off would break it, to see it repaired)."""
        if x is not None:
            self._ekf.x = np.array(x, dtype=float).reshape(self._n)
        if p is not None:
            self._ekf.P = np.array(p, dtype=float).reshape(self._n, self._n)

    @property
    def compiled_functions(self) -> FilterFunctions:
        """The four CasADi functions this filter calls now (shared with every filter of the same model and
        state layout): for inspection of their inputs and outputs."""
        return self._functions.functions

    def process_noise(self, h: float) -> np.ndarray:
        """Q over one RK4 step of ``h`` [s] in scaled units, read-only: the per-axis DMC block placed on the x,
        y, z triples (the predict function turns it into the empirical acceleration's frame, see
        :func:`controllers.navigation.compiled._frame_process_noise`)."""
        return self._process_noise(h)

    # --- model ---------------------------------------------------------------------------------------
    def set_force_model(self, model: SindyModel, t: float | None = None, *, announce: bool = True) -> None:
        """Navigate with ``model`` from now on (e.g. the newly deployed identified model).

        The empirical acceleration is shifted by the change of the model acceleration at the current state,
        so that a_natural stays continuous and the DMC state keeps meaning "what the model misses". The shift
        goes to the bias where there is one (a model change is persistent), else to the Gauss-Markov state.
        """
        a_old = self._model_acceleration_si() if self._initialized else None
        self._functions = FunctionBuffers.for_model(model, self.config)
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
        self._ekf.x[empirical] += shift / STATE_SCALE[empirical]

    def shift_empirical_acceleration(self, shift: Sequence[float] | np.ndarray) -> None:
        """Add ``shift`` [m/s^2, N frame] to the empirical acceleration now: what a caller does when the known
        acceleration it feeds with the thrust changes by -shift (a new field estimate), so that the empirical
        state keeps meaning "what the force model and the known acceleration miss" (as set_force_model does)."""
        shift = np.asarray(shift, float).reshape(3)
        if not np.all(np.isfinite(shift)):
            raise NavigationError(f"the empirical acceleration's shift must be finite, got {shift}")
        if not self._initialized:
            return
        self._shift_empirical(shift)
        self._unlinked = True

    def set_unmodelled_acceleration_sigma(self, sigma: float) -> None:
        """Change sigma_m, the RMS of what the force model misses, from the next propagation on (the random
        walk's PSD q = 2 sigma_m^2 / tau_m, and the bias's and periodic coefficients' where they default to it):
        e.g. when a field estimate fed as known acceleration leaves less to miss. The covariance is kept; it
        relaxes to the new noise. A change detection's shadow keeps its own sigma."""
        if not (math.isfinite(sigma) and sigma > 0.0):
            raise NavigationError(f"sigma_m must be positive and finite, got {sigma!r}")
        self.config = replace(self.config, unmodelled_acceleration_sigma=float(sigma))
        self._process_noise.retune(self.config)

    # --- filter steps --------------------------------------------------------------------------------
    def initialize(self, fix: GnssFix) -> None:
        """Start from a complete fix: x = z, w = b = 0, P from the fix sigmas and the DMC prior."""
        if not fix.available:
            raise NavigationError(f"cannot initialise from an incomplete fix at t = {fix.t} s")
        sigma = fix_start_sigmas(self.config, self._noise.sigma(fix)) / self._scale
        self._ekf.x = np.concatenate([np.asarray(fix.z, float), np.zeros(self._n - N_MEAS)]) / self._scale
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
        x, p6 = checked_prior(t, state, covariance, empirical_sigma)
        self._start_from_state(t, x, p6, empirical_sigma, "filter initialised from an a priori state and covariance")

    def _start_from_state(
        self, t: float, x: np.ndarray, p6: np.ndarray, empirical_sigma: float | None, message: str
    ) -> None:
        """x = [r, v] with covariance ``p6`` (SI), the empirical states at zero with their prior; an
        ``initialized`` event with ``message``."""
        self._ekf.x = np.concatenate([x, np.zeros(self._n - N_MEAS)]) / self._scale
        self._ekf.P = prior_start_covariance(self.config, p6, empirical_sigma) / self._scale_outer
        self._restarts.candidate = None
        self._mark_started(float(t), message)

    def _mark_started(self, t: float, message: str) -> None:
        """The bookkeeping of every (re)start, once the state and covariance are set: the filter time, the
        watches emptied (rejections, NIS window, the position-only fixes collected for a start), the smoother's
        link cut, and an ``initialized`` event with ``message``; then :meth:`_on_start`."""
        self._t = t
        self._initialized = True
        self._unlinked = True
        self._watch.reset()
        self._restarts.positions.stop()
        self._event(t, "initialized", message)
        self._on_start()

    def _on_start(self) -> None:
        """Called at every (re)start once its bookkeeping is done: a subclass's own watches start afresh."""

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
        functions = self._functions
        if thrust_acceleration is None:
            functions.u.fill(0.0)
        else:
            functions.u[:] = np.asarray(thrust_acceleration, float).reshape(3)
        n_sub = max(1, math.ceil(dt / self.config.max_integration_step - 1e-9))
        h = dt / n_sub
        self._ekf.Q = self.process_noise(h)
        functions.h[0] = h  # xi and tau were written when the functions were bound
        t0, start = functions.t0, self._t - self._library_epoch
        for i in range(n_sub):
            if t0 is not None:  # a time-dependent model: each RK4 step starts at its own epoch (since the library's)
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
        estimate = self._step(fix, thrust_acceleration)
        assert estimate is not None
        return estimate

    def assimilate(
        self, fix: GnssFix, thrust_acceleration: Sequence[float] | np.ndarray | None = None
    ) -> tuple[float, float] | None:
        """:meth:`step` for a filter whose estimates nobody reads (a change detection's shadow): no estimate is
        built and the step's events are dropped. Returns :attr:`last_fit` if the fix was accepted, else None
        (an outlier, a missing fix, or the filter not running)."""
        accepted = self.counters.updates
        self._step(fix, thrust_acceleration, build_estimate=False)
        self._pending_events.clear()
        return self._last_fit if self.counters.updates > accepted else None

    def _step(self, fix: GnssFix, thrust_acceleration, build_estimate: bool = True) -> NavigationEstimate | None:
        """:meth:`step`; no estimate is built with ``build_estimate=False``."""
        self._last_fit = None
        estimate = self._estimate if build_estimate else _no_estimate
        if not self._initialized:
            if fix.available and self._restarts.admits(fix, self._model.library.units):
                self.initialize(fix)
                return self._recorded(fix.t, None, estimate(math.nan, True, N_MEAS))
            if self._restarts.positions.awaiting and self._restart_from_positions(fix, thrust_acceleration):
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
            measured, n_measured = None, N_MEAS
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
    def _gated_update(self, fix: GnssFix, measured: np.ndarray | None, n_measured: int) -> tuple[float, bool]:
        """Gate the fix on its NIS, then update with it. ``measured``: mask of the finite components, None if all."""
        z_si = np.asarray(fix.z, float)
        # NIS of y = z - H x with S = H P H^T + R (H selects the measured components), checked against the
        # gate before the posterior computed with it is taken.
        nis, log_det = self._ekf.innovate(z_si, measured, self._noise.diagonal(fix))
        if math.isfinite(nis):  # the fix's likelihood, gated out or not (last_fit)
            self._last_fit = (nis, log_det)
        # A NIS that is not a finite non-negative number (a fix of 1e300 m overflows to -inf) is a rejection.
        if not (math.isfinite(nis) and 0.0 <= nis <= self._gate_bounds[n_measured]):
            self._check_covariance()
            self.counters.rejected += 1
            bound = self._gate_bounds[n_measured]
            self._event(fix.t, "outlier_rejected", f"fix gated out: NIS {nis:.3g} > {bound:.3g} (dof {n_measured})")
            reason = self._watch.rejected()
            if reason is not None:
                self._declare_divergence(fix, reason, fix_was_rejected=True)
            return nis, False
        self._ekf.accept(z_si)
        self.counters.updates += 1
        self._check_covariance()
        reason = self._watch.accepted(nis / n_measured)
        if reason is not None:
            self._declare_divergence(fix, reason)
        return nis, True

    def _declare_divergence(self, fix: GnssFix, reason: str, fix_was_rejected: bool = False) -> None:
        """Drop the state and restart as :meth:`~controllers.navigation.restart.Restarts.after_divergence`
        says: from this fix now, or later from fixes that agree (estimates are NaN until then)."""
        self.counters.resets += 1
        self._initialized = False
        restart_now, source = self._restarts.after_divergence(fix, fix_was_rejected)
        message = f"filter diverged ({reason}); re-initialising from {source}"
        self._event(fix.t, "divergence_reset", message)
        if self.counters.resets == 1 and not self._is_shadow:  # later resets: events only, not a warning storm
            warnings.warn(f"t = {fix.t:.1f} s: {message}", NavigationDivergenceWarning, stacklevel=4)
        if restart_now and self._restarts.admits(fix, self._model.library.units):
            self.initialize(fix)

    def _refuse_start(self, t: float, message: str) -> None:
        self.counters.refused_initializations += 1
        self._event(t, "initialization_refused", message)

    def _restart_from_positions(self, fix: GnssFix, thrust_acceleration) -> bool:
        """Collect position-only fixes; (re)start from the last N when their fit says they agree."""
        config, n = self.config, self._restarts.positions.n_fixes
        zero_p, empty = np.zeros((self._n, self._n)), np.zeros(self._n - N_MEAS)

        def acceleration(r: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:  # the model's; w = b = 0
            return self.natural_at(np.concatenate([r, v, empty]) / self._scale, zero_p, t=t)[0]

        start = self._restarts.from_positions(
            fix,
            self._t,
            thrust_acceleration,
            lambda f: self._noise.sigma(f)[:3],
            acceleration,
            config.initial_acceleration_sigma or config.unmodelled_acceleration_sigma,
            config.gate_probability,
            self._model.library.units,
        )
        if start is None:
            return False
        self._start_from_state(
            float(fix.t),
            start.x,
            start.p6,
            None,
            f"filter {'re-initialised' if self.counters.resets else 'initialised'} from {n} position-only fixes "
            f"(velocity from their fit under the force model, chi-square {start.chi_square:.3g} for dof {start.dof})",
        )
        return True

    def _check_covariance(self) -> None:
        """Symmetrise P; if it lost symmetry beyond round-off or is not positive definite, repair and report."""
        problem = self._ekf.repair_covariance()
        if problem is not None:
            self.counters.covariance_repairs += 1
            self._event(self._t, "covariance_repaired", f"covariance repaired: {problem}")

    def _model_acceleration_si(self) -> np.ndarray:
        a_nat, w_eci, _ = self._natural_si()
        return a_nat - w_eci

    def _natural_si(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At the current state: a_natural (3,) and the empirical acceleration in ECI (3,) [m/s^2], and the
        covariance of a_natural (3, 3) [m^2/s^4]; fresh arrays."""
        t = math.nan if self._t is None else self._t
        return self._functions.natural_of(self._ekf.x, self._ekf.P, t - self._library_epoch)

    def _take_state_of(self, other: NavigationFilter) -> None:
        """Take the (scaled) state and covariance of ``other``, a filter of the same layout, as they are; a
        smoother must not run across the jump (the change detection's switch to its shadow)."""
        self._ekf.x = other._ekf.x.copy()
        self._ekf.P = other._ekf.P.copy()
        self._unlinked = True

    def _event(self, t: float | None, kind: str, message: str) -> None:
        self._pending_events.append(NavigationEvent(math.nan if t is None else float(t), kind, message))

    def _estimate(self, nis: float, accepted: bool, measured_components: int) -> NavigationEstimate:
        events, self._pending_events = tuple(self._pending_events), []
        t = math.nan if self._t is None else self._t
        if not self._initialized:
            return NavigationEstimate.unavailable(t, nis, accepted, events, self._n, measured_components)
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
