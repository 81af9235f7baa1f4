"""Change detection above the navigation filter: a shadow filter with a larger DMC noise, and a CUSUM on the
log-likelihood ratio of the two filters' fixes (``NavigationConfig.change_detection_sigma``).

sigma_m sized to quiet conditions keeps the empirical acceleration smooth, but a sudden change of the missed
force (a density storm) takes that filter a long time to follow. The shadow flies the same fixes with
sigma_m = ``change_detection_sigma``. Each fix has, in either filter, the log-likelihood
log p(z) = -(NIS + log det S) / 2 + const; Page's CUSUM (Page 1954; Basseville & Nikiforov 1993, Sec. 2.2)

    g_k = max(0, g_{k-1} + log p_shadow(z_k) - log p(z_k))

says when the fixes favour the shadow by more than h = ``change_detection_threshold`` nats (the false-alarm
rate falls as exp(-h)). The estimate is then taken from the shadow, which has been following the change, and
the filter goes on with its own sigma_m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from controllers.kernel.library import SindyModel
from controllers.navigation.config import NavigationConfig
from controllers.navigation.estimate import NavigationCounters, NavigationEstimate
from controllers.navigation.filter import NavigationFilter
from controllers.navigation.measurements import GnssFix

__all__ = ["ChangeDetectingFilter"]

_SHADOW_RATIO = 4.0  # a change-detection shadow's sigma_m is at least this many times its filter's


class ChangeDetectingFilter(NavigationFilter, detects_changes=True):
    """A :class:`~controllers.navigation.filter.NavigationFilter` with a shadow filter and a CUSUM beside it.

    ``NavigationFilter(config)`` builds one when ``config.change_detection_sigma`` is set, so callers need not
    know which they fly. The shadow (:attr:`shadow`) is a plain filter on the same fixes, thrust and force
    model with sigma_m = ``change_detection_sigma``; it is kept in step with this filter's starts, predictions,
    force-model changes and empirical shifts, but not with its sigma_m (it keeps its own). Its own events
    (outliers, restarts) are not reported.

    Args:
        config: tuning, with ``change_detection_sigma`` set.
        force_model, library_epoch: as :class:`~controllers.navigation.filter.NavigationFilter`.
    """

    def __init__(
        self,
        config: NavigationConfig,
        force_model: SindyModel | None = None,
        library_epoch: float = 0.0,
    ) -> None:
        if config.change_detection_sigma is None:
            raise ValueError("a ChangeDetectingFilter needs config.change_detection_sigma (the shadow's sigma_m)")
        super().__init__(config, force_model, library_epoch)
        self._cusum = 0.0
        shadow_config = replace(
            config,
            unmodelled_acceleration_sigma=self._shadow_sigma(config.unmodelled_acceleration_sigma),
            change_detection_sigma=None,
        )
        self.shadow = NavigationFilter(shadow_config, self.force_model, library_epoch)
        self.shadow._is_shadow = True

    def _shadow_sigma(self, sigma: float) -> float:
        """The shadow's sigma_m: ``change_detection_sigma``, but at least :data:`_SHADOW_RATIO` times this filter's.
        A shadow tighter than the filter it watches would win the likelihood ratio on its tighter covariance, not
        on a change, and would itself diverge where the filter's model misses more than its sigma_m."""
        detection = self.config.change_detection_sigma
        assert detection is not None
        return max(float(detection), _SHADOW_RATIO * sigma)

    @property
    def shadow_counters(self) -> NavigationCounters | None:
        """The shadow filter's counters (its own re-initialisations, ...)."""
        return self.shadow.counters

    @property
    def cusum(self) -> float:
        """The CUSUM g [nats] of the fixes' log-likelihood ratio, shadow against this filter (0 after a start
        or a switch to the shadow)."""
        return self._cusum

    def step(self, fix: GnssFix, thrust_acceleration: Sequence[float] | np.ndarray | None = None) -> NavigationEstimate:
        """:meth:`NavigationFilter.step`, with the shadow stepped first (this filter's prediction then finds it
        already at ``fix.t``) and the CUSUM updated when both filters accepted the fix. The estimate returned is
        this fix's own; a switch to the shadow's state shows from the next fix, its event with this one."""
        shadow_fit = self.shadow.assimilate(fix, thrust_acceleration)
        estimate = super().step(fix, thrust_acceleration)
        fit = self.last_fit
        if shadow_fit is not None and fit is not None and estimate.initialized:
            self._detect_change(fix.t, shadow_fit, fit)
            if self._pending_events:  # the detection's event goes out with this estimate
                estimate = replace(estimate, events=estimate.events + tuple(self._pending_events))
                self._pending_events = []
        return estimate

    def predict(self, t: float, thrust_acceleration: Sequence[float] | np.ndarray | None = None) -> None:
        """:meth:`NavigationFilter.predict`, the running shadow predicted first (when this filter moves on)."""
        if self.initialized and self.t is not None:
            dt = float(t) - self.t
            if not dt < 0.0 and dt != 0.0 and self.shadow.initialized:
                self.shadow.predict(t, thrust_acceleration)
        super().predict(t, thrust_acceleration)

    def initialize(self, fix: GnssFix) -> None:
        """:meth:`NavigationFilter.initialize`; a shadow that is not running starts from the same fix."""
        if fix.available and not self.shadow.initialized:
            self.shadow.initialize(fix)
        super().initialize(fix)

    def initialize_from_prior(
        self,
        t: float,
        state: Sequence[float] | np.ndarray,
        covariance: np.ndarray,
        empirical_sigma: float | None = None,
    ) -> None:
        """:meth:`NavigationFilter.initialize_from_prior`, for the shadow too."""
        self.shadow.initialize_from_prior(t, state, covariance, empirical_sigma)
        super().initialize_from_prior(t, state, covariance, empirical_sigma)

    def set_force_model(self, model: SindyModel, t: float | None = None, *, announce: bool = True) -> None:
        """:meth:`NavigationFilter.set_force_model`, for the shadow too (which never announces it)."""
        self.shadow.set_force_model(model, t, announce=False)
        super().set_force_model(model, t, announce=announce)

    def set_unmodelled_acceleration_sigma(self, sigma: float) -> None:
        """:meth:`NavigationFilter.set_unmodelled_acceleration_sigma`; the shadow keeps its own sigma, but stays
        looser than this filter's (:meth:`_shadow_sigma`)."""
        super().set_unmodelled_acceleration_sigma(sigma)
        self.shadow.set_unmodelled_acceleration_sigma(self._shadow_sigma(float(sigma)))

    def shift_empirical_acceleration(self, shift: Sequence[float] | np.ndarray) -> None:
        """:meth:`NavigationFilter.shift_empirical_acceleration`, for the running shadow too."""
        if self.shadow.initialized:
            self.shadow.shift_empirical_acceleration(shift)
        super().shift_empirical_acceleration(shift)

    def _on_start(self) -> None:
        self._cusum = 0.0

    def _detect_change(self, t: float, shadow_fit: tuple[float, float], fit: tuple[float, float]) -> None:
        """CUSUM of log p_shadow(z) - log p(z), with log p = -(NIS + log det S) / 2 + const for both."""
        self._cusum = max(0.0, self._cusum + 0.5 * ((fit[0] + fit[1]) - (shadow_fit[0] + shadow_fit[1])))
        if self._cusum <= self.config.change_detection_threshold:
            return
        self._event(
            t,
            "force_change_detected",
            f"the fixes favour the shadow filter (sigma_m {self.config.change_detection_sigma:.3g} m/s^2) by "
            f"{self._cusum:.1f} nats: the missed force changed; the estimate is taken from it",
        )
        self.counters.changes_detected += 1
        self._take_state_of(self.shadow)  # the state jumped: a smoother must not run across this
        self._cusum = 0.0
