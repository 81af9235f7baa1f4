"""Landmark-derived position fixes in the body frame: optical navigation's output around a small body.

Optical landmark navigation (Gaskell et al. 2008; NEAR, Dawn, OSIRIS-REx) matches surface landmarks of known
body-fixed coordinates in camera images and solves for the spacecraft's position r_B in the body frame B.
This model turns the truth FMU's ``r_bf`` into such fixes:

    z = r_B + white noise + bias (first-order Gauss-Markov, body frame)

* white noise: the per-image solution error (feature localisation, attitude knowledge), 1-sigma per body
  axis;
* bias: the landmark map's tie error, which drifts as different landmarks come into view; Gauss-Markov in B
  with a stationary 1-sigma and a correlation time;
* dropouts: an independent probability per fix (an image lost, too few matches) and random outages of
  exponential length; optionally no fix over the dark side (``daylight_only``: the sub-spacecraft point must
  be lit, cos(r_B, s_B) > ``min_sun_elevation_cosine``, given the Sun direction in B).

Every random draw comes from one seeded ``numpy.random.Generator``, always in the same order, so a run is
reproducible from its seed and switching one error source does not change the others' realisation. A
:class:`~controllers.navigation.measurements.LandmarkFix` carries only what the navigation camera's software
reports (time, r_B, claimed sigma); what happened is kept in :class:`LandmarkCounters`, which the filter never
sees. The flight side converts a fix to an inertial position with the body's known rotation
(:func:`controllers.navigation.measurements.landmark_to_inertial`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers.navigation.measurements import LandmarkFix
from cosim.world.sensor_errors import Availability, GaussMarkovBias, fix_epochs, per_axis_sigma

__all__ = ["LandmarkSensorConfig", "LandmarkCounters", "LandmarkSensor"]


@dataclass(frozen=True)
class LandmarkSensorConfig:
    """Error model of the landmark navigation (SI units, body frame). Every error source has its own switch.

    Attributes:
        fix_interval: time between images [s].
        position_sigma: white-noise 1-sigma per body axis [m], scalar or (3,).
        white_noise: add the white noise.
        bias: add the Gauss-Markov map-tie bias.
        bias_sigma: its stationary 1-sigma per body axis [m].
        bias_correlation_time: its correlation time [s].
        dropout_probability: probability that a single fix is missing (independent per fix).
        outage_probability: probability per fix that an outage starts.
        mean_outage_duration: mean of the exponentially distributed outage length [s].
        daylight_only: no fix when the sub-spacecraft point is dark (needs the Sun direction in B).
        min_sun_elevation_cosine: cos of the largest Sun-to-nadir angle at which landmarks are usable.
        report_bias_in_sigma: the reported sigma includes the stationary bias sigma (root-sum-square).
    """

    fix_interval: float = 60.0
    position_sigma: float | tuple[float, float, float] = 1.0
    white_noise: bool = True
    bias: bool = False
    bias_sigma: float | tuple[float, float, float] = 2.0
    bias_correlation_time: float = 3600.0
    dropout_probability: float = 0.0
    outage_probability: float = 0.0
    mean_outage_duration: float = 1800.0
    daylight_only: bool = False
    min_sun_elevation_cosine: float = 0.0
    report_bias_in_sigma: bool = True

    def __post_init__(self) -> None:
        for name in ("fix_interval", "bias_correlation_time", "mean_outage_duration"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite time in seconds, got {value!r}")
        for name in ("position_sigma", "bias_sigma"):
            object.__setattr__(self, name, per_axis_sigma(name, getattr(self, name)))
        for name in ("dropout_probability", "outage_probability"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
        if not (-1.0 <= self.min_sun_elevation_cosine <= 1.0):
            raise ValueError(f"min_sun_elevation_cosine must be in [-1, 1], got {self.min_sun_elevation_cosine!r}")

    @property
    def sigma(self) -> np.ndarray:
        """The 1-sigma reported with each fix, (3,) [m] per body axis."""
        white = np.array(self.position_sigma) if self.white_noise else np.zeros(3)
        if self.bias and self.report_bias_in_sigma:
            return np.sqrt(white**2 + np.array(self.bias_sigma) ** 2)
        return white


@dataclass
class LandmarkCounters:
    """Ground truth about what the sensor did (for tests and reports; never passed to the filter)."""

    fixes: int = 0
    delivered: int = 0
    dropouts: int = 0
    outage_fixes: int = 0
    dark_fixes: int = 0


class LandmarkSensor:
    """A seeded landmark-navigation model producing body-frame position fixes.

    Args:
        config: the error model.
        seed: seed (or an existing ``numpy.random.Generator``) for every random draw.
    """

    def __init__(
        self, config: LandmarkSensorConfig = LandmarkSensorConfig(), seed: int | np.random.Generator | None = 0
    ) -> None:
        self.config = config
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._white_sigma = np.array(config.position_sigma)
        self._bias = GaussMarkovBias(np.array(config.bias_sigma), config.bias_correlation_time, config.bias, self._rng)
        self._availability = Availability(config.outage_probability, config.dropout_probability)
        self.counters = LandmarkCounters()

    @property
    def bias(self) -> np.ndarray:
        """The current bias (3,) [m] in B (zero when switched off)."""
        return self._bias.value.copy()

    def fix_times(self, t_start: float, t_end: float) -> np.ndarray:
        """Fix epochs from ``t_start`` up to and including ``t_end`` at the configured interval [s]."""
        return fix_epochs(t_start, t_end, self.config.fix_interval)

    def observe(self, truth) -> LandmarkFix:
        """The fix for a plant output (:class:`cosim.world.plant.PlantOutputs`) of a rotating-body plant: its
        time and ``r_bf`` (and, with ``daylight_only``, its Sun direction turned into B).

        Raises:
            ValueError: the plant has no body-fixed position output ``r_bf``.
        """
        if truth.r_bf is None:
            raise ValueError("LandmarkSensor: the plant has no output 'r_bf' (the body-fixed position it measures)")
        sun_body = None
        if self.config.daylight_only:
            if truth.sun_direction is None:
                raise ValueError("LandmarkSensor: daylight_only needs the plant output 'sun_direction'")
            # B is N turned by theta about z: the same rotation that takes r to r_bf takes the Sun direction.
            sun_body = _same_rotation(truth.r, truth.r_bf, truth.sun_direction)
        return self.measure(truth.time, truth.r_bf, sun_body)

    def measure(
        self, t: float, r_body: Sequence[float] | np.ndarray, sun_body: Sequence[float] | np.ndarray | None = None
    ) -> LandmarkFix:
        """The fix at time ``t`` [s] for the true body-frame position ``r_body`` [m] (the FMU's ``r_bf``);
        ``sun_body``: the Sun direction in B, required with ``daylight_only``.

        Raises:
            ValueError: ``daylight_only`` without ``sun_body``.
        """
        cfg = self.config
        if cfg.daylight_only and sun_body is None:
            raise ValueError("LandmarkSensor.measure: daylight_only needs the Sun direction in the body frame")
        bias = self._bias.propagate(t)
        truth = np.asarray(r_body, float).reshape(3)
        noise = self._white_sigma * self._rng.standard_normal(3)
        u_drop, u_outage = self._rng.random(2)
        outage_length = self._rng.exponential(cfg.mean_outage_duration)
        self.counters.fixes += 1
        sigma = cfg.sigma
        if self._missing(t, truth, sun_body, u_drop, u_outage, outage_length):
            return LandmarkFix(float(t), np.full(3, np.nan), sigma)
        z = truth + bias
        if cfg.white_noise:
            z = z + noise
        self.counters.delivered += 1
        return LandmarkFix(float(t), z, sigma)

    # --- internals ---------------------------------------------------------------------------------
    def _missing(self, t, r_body, sun_body, u_drop: float, u_outage: float, outage_length: float) -> bool:
        cfg = self.config
        if cfg.daylight_only:
            s = np.asarray(sun_body, float).reshape(3)
            cos_sun = float(r_body @ s) / (float(np.linalg.norm(r_body)) * float(np.linalg.norm(s)))
            if cos_sun <= cfg.min_sun_elevation_cosine:
                self.counters.dark_fixes += 1
                return True
        return self._availability.lost(t, u_outage, u_drop, outage_length, self.counters)


def _same_rotation(r_n: np.ndarray, r_b: np.ndarray, d_n: np.ndarray) -> np.ndarray:
    """d_B = R_z(-theta) d_N, with theta the angle about z that takes r_N's equatorial part to r_B's."""
    theta = math.atan2(r_n[1], r_n[0]) - math.atan2(r_b[1], r_b[0])
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * d_n[0] + s * d_n[1], -s * d_n[0] + c * d_n[1], d_n[2]])
