"""Error processes the world's sensor models share (``cosim.world.sensor``, ``cosim.world.landmark_sensor``).

* :class:`GaussMarkovBias`: a first-order Gauss-Markov bias that starts in its stationary distribution and is
  propagated exactly over whatever interval elapsed, b_k+1 = phi b_k + sqrt(1 - phi^2) sigma w_k with
  phi = exp(-dt / tau) (the discrete form of db/dt = -b / tau + noise, stationary 1-sigma sigma).
* :class:`Availability`: whether a fix is delivered: random outages of exponential length and independent
  dropouts, counted in the sensor's counters.

Both draw from the sensor's one seeded generator; the caller makes the uniform draws, always in the same
order, so switching one error source on does not change the realisation of the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

__all__ = ["per_axis_sigma", "fix_epochs", "GaussMarkovBias", "Availability"]


def per_axis_sigma(name: str, value: float | Sequence[float]) -> tuple[float, float, float]:
    """A scalar or 3-vector of non-negative finite sigmas as a 3-tuple; ValueError names the field."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a scalar or 3 per-axis values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


def fix_epochs(t_start: float, t_end: float, interval: float) -> np.ndarray:
    """Fix epochs from ``t_start`` up to and including ``t_end`` every ``interval`` [s]."""
    n = math.floor((t_end - t_start) / interval + 1e-9)
    return t_start + interval * np.arange(n + 1)


class GaussMarkovBias:
    """A stationary first-order Gauss-Markov bias with per-component 1-sigma ``sigma`` and correlation time
    ``time_constant`` [s]; zero and never drawn when ``enabled`` is False."""

    def __init__(self, sigma: np.ndarray, time_constant: float, enabled: bool, rng: np.random.Generator) -> None:
        self._sigma = np.asarray(sigma, dtype=float)
        self._tau = float(time_constant)
        self._enabled = bool(enabled)
        self._rng = rng
        # Start in the stationary distribution, so the statistics do not depend on the start time.
        self.value = self._sigma * rng.standard_normal(self._sigma.size) if enabled else np.zeros(self._sigma.size)
        self._last_t: float | None = None

    def propagate(self, t: float) -> np.ndarray:
        """The bias at ``t`` [s]: the exact discrete step over the time since the previous call."""
        if self._last_t is not None and self._enabled:
            dt = max(0.0, float(t) - self._last_t)
            phi = math.exp(-dt / self._tau)
            noise = self._rng.standard_normal(self._sigma.size)
            self.value = phi * self.value + math.sqrt(1.0 - phi * phi) * self._sigma * noise
        self._last_t = float(t)
        return self.value


class _LossCounters(Protocol):
    outage_fixes: int
    dropouts: int


class Availability:
    """Outages (one starts with ``outage_probability`` per fix and lasts an exponential time) and independent
    dropouts (``dropout_probability`` per fix)."""

    def __init__(self, outage_probability: float, dropout_probability: float) -> None:
        self._outage_probability = float(outage_probability)
        self._dropout_probability = float(dropout_probability)
        self._outage_end = -math.inf

    def lost(self, t: float, u_outage: float, u_drop: float, outage_length: float, counters: _LossCounters) -> bool:
        """Whether the fix at ``t`` is lost, from the caller's uniform draws and outage length; counts why."""
        if t < self._outage_end:
            counters.outage_fixes += 1
            return True
        if u_outage < self._outage_probability:
            self._outage_end = t + outage_length
            counters.outage_fixes += 1
            return True
        if u_drop < self._dropout_probability:
            counters.dropouts += 1
            return True
        return False
