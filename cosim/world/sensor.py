"""GNSS-like position/velocity sensor with white noise, Gauss-Markov bias, dropouts and outliers.

The sensor turns the true state into fixes the navigation filter can use (SI units, inertial frame):

    z = [r, v] + white noise + bias (first-order Gauss-Markov) [+ outlier jump]

with NaN entries when no fix is available (random dropouts, random outages, scheduled gaps). Each
error source is switchable and every random draw comes from one seeded ``numpy.random.Generator``,
so a run is reproducible from its seed. A :class:`GnssFix` carries only what a receiver would report
(time, measurement, claimed 1-sigma); whether it was an outlier or a dropout is kept in the sensor's
own :class:`SensorCounters`, which tests may inspect but the filter never sees.

Defaults (sigma_r = 1 m, sigma_v = 1 cm/s per axis) are those of an onboard real-time GNSS solution;
see ``docs/navigation.md`` for the sources.

The sensor does not schedule itself: the caller asks for a fix every ``config.fix_interval`` seconds
(:meth:`GnssSensor.fix_times` lists them); the bias is propagated over whatever interval elapsed
since the previous call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from controllers.navigation.measurements import GnssFix
from cosim.world.sensor_errors import Availability, GaussMarkovBias, fix_epochs, per_axis_sigma

__all__ = ["SensorConfig", "GnssFix", "SensorCounters", "GnssSensor"]


def _six(position: float | tuple[float, float, float], velocity: float | tuple[float, float, float]) -> np.ndarray:
    """(6,) [position, velocity] from two per-axis sigma fields of a constructed :class:`SensorConfig`."""
    if not (isinstance(position, tuple) and isinstance(velocity, tuple)):  # __post_init__ makes them 3-tuples
        raise TypeError(f"per-axis sigmas must be 3-tuples, got {position!r} and {velocity!r}")
    return np.array(position + velocity)


@dataclass(frozen=True)
class SensorConfig:
    """Error model of the GNSS receiver (SI units). Every error source has its own switch.

    Attributes:
        fix_interval: time between fixes [s] (1/rate).
        position_sigma: white-noise 1-sigma per axis [m], scalar or (3,).
        velocity_sigma: white-noise 1-sigma per axis [m/s], scalar or (3,).
        white_noise: add the white noise.
        bias: add a first-order Gauss-Markov bias (e.g. orbit/clock errors of the broadcast ephemeris).
        position_bias_sigma: stationary 1-sigma of the position bias per axis [m].
        velocity_bias_sigma: stationary 1-sigma of the velocity bias per axis [m/s].
        bias_correlation_time: correlation time of the bias [s].
        dropout_probability: probability that a single fix is missing (independent per fix).
        outage_probability: probability per fix that a random outage starts.
        mean_outage_duration: mean of the exponentially distributed outage length [s].
        scheduled_gaps: known gaps ((start_s, end_s), ...) during which no fix is produced.
        outlier_probability: probability that a delivered fix is an outlier.
        outlier_position_magnitude: size of an outlier's position jump (random direction) [m].
        outlier_velocity_magnitude: size of an outlier's velocity jump (random direction) [m/s].
        report_bias_in_sigma: the reported sigma includes the stationary bias sigma (root-sum-square).
    """

    fix_interval: float = 10.0
    position_sigma: float | tuple[float, float, float] = 1.0
    velocity_sigma: float | tuple[float, float, float] = 0.01
    white_noise: bool = True
    bias: bool = False
    position_bias_sigma: float | tuple[float, float, float] = 0.5
    velocity_bias_sigma: float | tuple[float, float, float] = 0.001
    bias_correlation_time: float = 1800.0
    dropout_probability: float = 0.0
    outage_probability: float = 0.0
    mean_outage_duration: float = 300.0
    scheduled_gaps: tuple[tuple[float, float], ...] = ()
    outlier_probability: float = 0.0
    outlier_position_magnitude: float = 1000.0
    outlier_velocity_magnitude: float = 1.0
    report_bias_in_sigma: bool = True

    def __post_init__(self) -> None:
        for name in ("fix_interval", "bias_correlation_time", "mean_outage_duration"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite time in seconds, got {value!r}")
        for name in ("position_sigma", "velocity_sigma", "position_bias_sigma", "velocity_bias_sigma"):
            object.__setattr__(self, name, per_axis_sigma(name, getattr(self, name)))
        for name in ("dropout_probability", "outage_probability", "outlier_probability"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
        for name in ("outlier_position_magnitude", "outlier_velocity_magnitude"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
        gaps = []
        for gap in self.scheduled_gaps:
            if len(gap) != 2 or not (gap[0] <= gap[1]):
                raise ValueError(f"scheduled_gaps entries must be (start_s, end_s) with start <= end, got {gap!r}")
            gaps.append((float(gap[0]), float(gap[1])))
        object.__setattr__(self, "scheduled_gaps", tuple(gaps))

    @property
    def sigma(self) -> np.ndarray:
        """The 1-sigma the receiver reports with each fix, (6,) [m, m/s]."""
        white = _six(self.position_sigma, self.velocity_sigma) if self.white_noise else np.zeros(6)
        if self.bias and self.report_bias_in_sigma:
            stationary = _six(self.position_bias_sigma, self.velocity_bias_sigma)
            return np.sqrt(white**2 + stationary**2)
        return white


@dataclass
class SensorCounters:
    """Ground truth about what the sensor did (for tests and reports; never passed to the filter)."""

    fixes: int = 0
    delivered: int = 0
    dropouts: int = 0
    outage_fixes: int = 0
    scheduled_gap_fixes: int = 0
    outliers: int = 0
    outlier_times: list[float] = field(default_factory=list)


class GnssSensor:
    """A seeded GNSS receiver model.

    Args:
        config: the error model.
        seed: seed (or an existing ``numpy.random.Generator``) for every random draw.
    """

    def __init__(self, config: SensorConfig = SensorConfig(), seed: int | np.random.Generator | None = 0) -> None:
        self.config = config
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        bias_sigma = _six(config.position_bias_sigma, config.velocity_bias_sigma)
        self._white_sigma = _six(config.position_sigma, config.velocity_sigma)
        self._outlier_scale = np.array([[config.outlier_position_magnitude], [config.outlier_velocity_magnitude]])
        self._bias = GaussMarkovBias(bias_sigma, config.bias_correlation_time, config.bias, self._rng)
        self._availability = Availability(config.outage_probability, config.dropout_probability)
        self.counters = SensorCounters()

    @property
    def bias(self) -> np.ndarray:
        """The current bias (6,) [m, m/s] (zero when the bias is switched off)."""
        return self._bias.value.copy()

    def fix_times(self, t_start: float, t_end: float) -> np.ndarray:
        """Fix epochs from ``t_start`` up to and including ``t_end`` at the configured interval [s]."""
        return fix_epochs(t_start, t_end, self.config.fix_interval)

    def observe(self, truth) -> GnssFix:
        """The fix for a plant output (:class:`cosim.world.plant.PlantOutputs`): its time, r and v."""
        return self.measure(truth.time, truth.r, truth.v)

    def measure(self, t: float, r_true: Sequence[float], v_true: Sequence[float]) -> GnssFix:
        """The fix at time ``t`` [s] for the true position [m] and velocity [m/s] (inertial).

        Random draws are made in the same order whether or not the fix is delivered, so switching one
        error source on does not change the noise realisation of the others.
        """
        cfg = self.config
        bias = self._bias.propagate(t)
        truth = np.concatenate([np.asarray(r_true, float).reshape(3), np.asarray(v_true, float).reshape(3)])
        noise = self._white_sigma * self._rng.standard_normal(6)
        u_drop, u_outage, u_outlier = self._rng.random(3)
        outage_length = self._rng.exponential(cfg.mean_outage_duration)
        directions = self._rng.standard_normal((2, 3))  # drawn always, used only for an outlier

        self.counters.fixes += 1
        sigma = cfg.sigma
        if self._missing(t, u_drop, u_outage, outage_length):
            return GnssFix(float(t), np.full(6, np.nan), sigma)

        z = truth + bias
        if cfg.white_noise:
            z = z + noise
        if u_outlier < cfg.outlier_probability:
            z = z + self._outlier_jump(directions)
            self.counters.outliers += 1
            self.counters.outlier_times.append(float(t))
        self.counters.delivered += 1
        return GnssFix(float(t), z, sigma)

    # --- internals ---------------------------------------------------------------------------------
    def _outlier_jump(self, directions: np.ndarray) -> np.ndarray:
        """A jump of the configured magnitudes along two random unit directions (position, velocity)."""
        unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        return (self._outlier_scale * unit).reshape(6)

    def _missing(self, t: float, u_drop: float, u_outage: float, outage_length: float) -> bool:
        cfg = self.config
        if any(start <= t <= end for start, end in cfg.scheduled_gaps):
            self.counters.scheduled_gap_fixes += 1
            return True
        return self._availability.lost(t, u_outage, u_drop, outage_length, self.counters)
