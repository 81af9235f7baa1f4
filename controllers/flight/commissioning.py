"""The commissioning phase's flight software: fly without thrust, estimate, and select the first model.

The navigation filter turns fixes into state and natural-acceleration estimates; after a warm-up, ``samples``
of them (or the Rauch-Tung-Striebel smoothed record of the whole arc) go to batch SINDy with multi-criteria
model selection (:func:`controllers.identification.selection.select_model`), whose selected model is the first
one deployed in operations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from controllers.flight.config import CommissioningConfig, StatePrior
from controllers.identification.selection import SelectionResult, select_model
from controllers.kernel.library import SindyModel
from controllers.navigation import NavigationFilter
from controllers.navigation.smoother import rts_smooth

__all__ = ["Commissioning", "CommissioningResult", "CommissioningFailed"]


class CommissioningFailed(RuntimeError):
    """The commissioning data cannot give a model (e.g. the navigation gave no estimate for some samples)."""


@dataclass(frozen=True)
class CommissioningResult:
    """The commissioning's product: the model selection, its selected model, and what it cost."""

    selection: SelectionResult
    model: SindyModel
    discovery_time_s: float
    dataset_size: int
    dataset_bytes: int


class Commissioning:
    """Fixes in (:meth:`receive`: the first at t = 0, then one per sample), the first model out
    (:meth:`identify`)."""

    def __init__(self, config: CommissioningConfig) -> None:
        self.config = config
        self.navigation = NavigationFilter(config.navigation, force_model=config.force_model)
        n = config.samples
        self._states, self._accelerations, self._times = np.empty((n, 6)), np.empty((n, 3)), np.empty(n)
        self._received = 0  # fixes after the initial one
        if config.smoothed:
            self.navigation.record_history()

    @property
    def total_fixes(self) -> int:
        """The fixes after the initial one that the phase takes: the warm-up and the samples."""
        return self.config.warmup_samples + self.config.samples

    def start(self, prior: StatePrior | None = None) -> None:
        """Before the first fix: an a priori state from outside, or None to start from the fixes."""
        if prior is not None:
            self.navigation.initialize_from_prior(prior.t, prior.state, prior.covariance)

    def receive(self, measurement) -> None:
        """One sensor output: the first is the fix at t = 0, the next ``total_fixes`` one per sample."""
        zero = np.zeros(3)
        estimate = self.navigation.step(self.config.front_end(measurement), zero)
        i = self._received - 1  # -1: the initial fix
        self._received += 1
        j = i - self.config.warmup_samples
        if 0 <= j < self.config.samples:
            self._states[j] = estimate.x
            self._accelerations[j] = estimate.a_natural
            self._times[j] = estimate.t

    def dataset(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What identification regresses on: states (n, 6) [m, m/s], natural accelerations (n, 3) [m/s^2] and
        times (n,) [s] of the samples, filtered or smoothed (``config.smoothed``); NaN where there was no
        estimate."""
        n = self.config.samples
        if not self.config.smoothed:
            return self._states, self._accelerations, self._times
        # The record holds the initial fix and then one epoch per sample: the samples are its last n.
        record = rts_smooth(self.navigation, covariance=False)
        return record.x[-n:], record.a_natural[-n:], record.t[-n:]

    def identify(self) -> CommissioningResult:
        """Batch SINDy with model selection on the collected (or smoothed) estimates.

        Raises:
            CommissioningFailed: some samples have no estimate.
        """
        cfg, n = self.config, self.config.samples
        states, accelerations, times = self.dataset()
        missing = int(np.sum(~np.isfinite(accelerations).all(axis=1) | ~np.isfinite(states).all(axis=1)))
        if missing:
            raise CommissioningFailed(
                f"commissioning: the navigation gave no estimate for {missing} of {n} samples (the filter starts "
                f"on the first complete fix; see sensor.dropout_probability and commissioning.warmup_samples)"
            )
        t0 = time.perf_counter()
        # The times matter to a time-dependent library (a rotating body's field); the plant's t = 0 is its epoch.
        selection = select_model(cfg.library, states, accelerations, cfg.selection, theory=cfg.theory, times_si=times)
        discovery_time = time.perf_counter() - t0
        return CommissioningResult(selection, selection.model, discovery_time, n, states.nbytes + accelerations.nbytes)
