"""The truth's atmosphere, as the world sends it to the plant: one density multiplier per plant step.

The plant FMU integrates drag with its own density model (``plant.density_model``) times its input
``density_scale``, held over each step. Two truths reach it that way (:func:`truth_atmosphere`):

* :class:`TableAtmosphere`: the FMU's table is the truth, times the scenario's ``[[space_weather]]`` multipliers
  (1 outside every event), as before;
* :class:`NrlmsisAtmosphere` (``plant.atmosphere = "nrlmsis2.1"`` or ``"nrlmsis2.0"``): NRLMSIS 2.x (pymsis,
  Fortran) evaluated along the truth trajectory with the recorded indices (:mod:`cosim.world.space_weather`).
  The multiplier of a step is the ratio of NRLMSIS to the FMU's exponential table at the step's mid-point,
  tabulated along the truth's predicted orbit. Inside the step the FMU's table carries the altitude shape;
  what the held ratio misses there (the day-night and latitude structure NRLMSIS has and the table lacks) is
  0.09 % RMS and 0.44 % at worst over the Gannon storm's day (``python -m benchmarks.nrlmsis_truth``,
  docs/truth_model.md).

The longitude and the local time follow the FMU's Earth rotation angle (IAU 2000 ERA at the epoch, then the
model's constant rate, UT1 taken as UTC), and the geodetic latitude and altitude its WGS84 ellipsoid, so that
the point NRLMSIS is evaluated at is the point the FMU integrates. The flight software never sees any of this.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import TYPE_CHECKING, Protocol

import numpy as np

from cosim.world.atmosphere import VALLADO_TABLE_8_4
from cosim.world.space_weather import IndexHistory, epoch_from_jd, epoch_jd, parse_epoch, read_record

if TYPE_CHECKING:
    from cosim.config import Scenario
    from cosim.world.plant import PlantOutputs

__all__ = [
    "TruthAtmosphere",
    "TableAtmosphere",
    "NrlmsisAtmosphere",
    "truth_atmosphere",
    "run_epoch",
    "geodetic",
    "earth_rotation_angle",
    "exponential_density",
    "atmosphere_phases_h",
    "storm_windows_h",
]

_J2000_JD = 2451545.0
_ROTATION_RATE = 7.292115e-5  # rad/s, as the FMU (orbit_core.h)
_WGS84_A = 6378137.0
_WGS84_F = 1.0 / 298.257223563
_BASES_KM = np.array([row[0] for row in VALLADO_TABLE_8_4])
_RHO0 = np.array([row[1] for row in VALLADO_TABLE_8_4])
_H_KM = np.array([row[2] for row in VALLADO_TABLE_8_4])
# NRLMSIS switches: all on (1), switch 9 (index 8) = -1, the storm-time 3-hourly ap history.
_OPTIONS = [1.0] * 25
_OPTIONS[8] = -1.0


class TruthAtmosphere(Protocol):
    """What the master asks once per plant step of length h from t: the density multiplier to send."""

    def density_scale(self, t: float, h: float, truth: PlantOutputs) -> float: ...


@dataclass(frozen=True)
class TableAtmosphere:
    """The FMU's own table times the scenario's space-weather multipliers (at the step's start)."""

    scenario: Scenario

    def density_scale(self, t: float, h: float, truth: PlantOutputs) -> float:
        return self.scenario.density_scale_at(t)


def earth_rotation_angle(epoch_jd_: float, t: np.ndarray | float) -> np.ndarray:
    """The FMU's Greenwich angle [rad] t seconds after the epoch (orbit_earth_rotation_angle)."""
    days = (epoch_jd_ - _J2000_JD) + 0.0
    turns = 0.7790572732640 + 0.00273781191135448 * days + math.fmod(days, 1.0)
    return np.mod(2.0 * math.pi * math.fmod(turns, 1.0) + _ROTATION_RATE * np.asarray(t, dtype=float), 2.0 * math.pi)


def geodetic(r_eci: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic longitude [deg], latitude [deg] and altitude [m] on WGS84 of inertial positions (n, 3), with
    the Earth turned by theta [rad]; the FMU's fixed-point iteration (Montenbruck & Gill, Sec. 5.5)."""
    r = np.atleast_2d(r_eci)
    e2 = _WGS84_F * (2.0 - _WGS84_F)
    rho2 = r[:, 0] ** 2 + r[:, 1] ** 2
    dz = e2 * r[:, 2]
    for _ in range(6):  # sub-millimetre after 3-4 passes at orbital radii
        zdz = r[:, 2] + dz
        nh = np.sqrt(rho2 + zdz * zdz)
        sin_phi = zdz / nh
        n_radius = _WGS84_A / np.sqrt(1.0 - e2 * sin_phi * sin_phi)
        dz = n_radius * e2 * sin_phi
    zdz = r[:, 2] + dz
    nh = np.sqrt(rho2 + zdz * zdz)
    sin_phi = zdz / nh
    altitude = nh - _WGS84_A / np.sqrt(1.0 - e2 * sin_phi * sin_phi)
    lon = np.degrees(np.mod(np.arctan2(r[:, 1], r[:, 0]) - theta + math.pi, 2.0 * math.pi) - math.pi)
    return lon, np.degrees(np.arcsin(sin_phi)), altitude


def exponential_density(altitude_m: np.ndarray) -> np.ndarray:
    """The FMU's Vallado Table 8-4 density [kg/m^3] (density_exponential in fmu/sources/atmosphere.c)."""
    h_km = np.asarray(altitude_m, dtype=float) * 1e-3
    i = np.clip(np.searchsorted(_BASES_KM, h_km, side="right") - 1, 0, len(_BASES_KM) - 1)
    return _RHO0[i] * np.exp(-(h_km - _BASES_KM[i]) / _H_KM[i])


class NrlmsisAtmosphere:
    """NRLMSIS 2.x along the truth, sent to the FMU as its ratio to the FMU's exponential table.

    pymsis costs about 40 us a call and 20 us a point, and the master asks once per 10 s plant step, so the
    ratio is tabulated: every ``refresh_s`` the truth's orbit is predicted from its current state (RK4 on
    two-body + J2, ``table_step_s`` apart, hundreds of metres off after half an hour, mostly along the
    track, where the ratio changes over an orbit), NRLMSIS is evaluated at those points in one call, and each
    step's multiplier is the ratio interpolated linearly at the step's mid-point.

    Args:
        version: 2.0 or 2.1 (pymsis's ``version``).
        epoch: the run's epoch (the plant's t = 0), UTC.
        indices: the F10.7 and ap history over the run.
    """

    def __init__(
        self,
        version: float,
        epoch: datetime,
        indices: IndexHistory,
        *,
        table_step_s: float = 60.0,
        refresh_s: float = 1800.0,
    ):
        self.version, self.epoch, self.indices = version, epoch, indices
        self.epoch_jd = epoch_jd(epoch)
        self.table_step_s, self.refresh_s = float(table_step_s), float(refresh_s)
        self._t: list[float] = []
        self._ratio: list[float] = []
        self.tables = 0  # how many times the orbit ahead was tabulated (for the cost benchmark)

    def density(self, t: np.ndarray, r_eci: np.ndarray) -> np.ndarray:
        """NRLMSIS total mass density [kg/m^3] at times t since the epoch [s] and inertial positions (n, 3)."""
        import pymsis  # Fortran: loaded only where the truth needs it

        t = np.atleast_1d(np.asarray(t, dtype=float))
        lon, lat, alt = geodetic(r_eci, earth_rotation_angle(self.epoch_jd, t))
        f107, f107a, aps = self.indices.at(t)
        dates = np.datetime64(self.epoch.replace(tzinfo=None), "ns") + np.round(t * 1e9).astype("timedelta64[ns]")
        out = pymsis.calculate(dates, lon, lat, alt * 1e-3, f107, f107a, aps, options=_OPTIONS, version=self.version)
        return np.asarray(out[..., 0], dtype=float).reshape(-1)

    def ratio(self, t: np.ndarray, r_eci: np.ndarray) -> np.ndarray:
        """NRLMSIS over the FMU's exponential table at the same points."""
        _, _, alt = geodetic(r_eci, np.zeros(np.atleast_1d(t).shape))
        return self.density(t, r_eci) / exponential_density(alt)

    def density_scale(self, t: float, h: float, truth: PlantOutputs) -> float:
        t_mid = t + 0.5 * h
        times = self._t
        if not times or t < times[0] or t_mid > times[-1] or t - times[0] >= self.refresh_s:
            self._tabulate(t, truth)
            times = self._t
        i = min(bisect.bisect_right(times, t_mid) - 1, len(times) - 2)
        w = (t_mid - times[i]) / (times[i + 1] - times[i])
        return (1.0 - w) * self._ratio[i] + w * self._ratio[i + 1]

    def _tabulate(self, t: float, truth: PlantOutputs) -> None:
        n = math.ceil(self.refresh_s / self.table_step_s) + 2
        grid = t + self.table_step_s * np.arange(n + 1)
        # NRLMSIS jumps where its indices do (every 3 h, the ap; at midnight, F10.7): the table has both
        # sides of every such edge, so that no interpolation runs across one.
        edges = self.indices.edges_s(grid[0], grid[-1])
        times = np.sort(np.concatenate([grid, edges - _EDGE_S, edges]))
        states = _predict(np.concatenate([truth.r, truth.v]), times - t)
        self._t = times.tolist()
        self._ratio = self.ratio(times, states[:, :3]).tolist()
        self.tables += 1


_EDGE_S = 1e-3  # the left side of an index edge [s]


_MU, _J2, _RE = 3.986004418e14, 1.08262668e-3, 6378137.0  # for the prediction only (metres matter, not digits)


def _two_body_j2(y: list[float]) -> list[float]:
    x, yy, z, vx, vy, vz = y
    r2 = x * x + yy * yy + z * z
    r = math.sqrt(r2)
    k = -_MU / (r2 * r)
    f = 1.5 * _J2 * _RE * _RE / r2
    z2 = 5.0 * z * z / r2
    return [vx, vy, vz, k * x * (1.0 + f * (1.0 - z2)), k * yy * (1.0 + f * (1.0 - z2)), k * z * (1.0 + f * (3.0 - z2))]


def _predict(state: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """RK4 on two-body + J2 from ``state`` [r, v] (SI) to each time offset (increasing, from 0) [s]: (n, 6)."""
    y = [float(v) for v in state]
    out, now = [], 0.0
    for target in offsets:
        while target - now > 1e-9:
            step = min(60.0, target - now)
            k1 = _two_body_j2(y)
            k2 = _two_body_j2([a + 0.5 * step * b for a, b in zip(y, k1, strict=True)])
            k3 = _two_body_j2([a + 0.5 * step * b for a, b in zip(y, k2, strict=True)])
            k4 = _two_body_j2([a + step * b for a, b in zip(y, k3, strict=True)])
            y = [a + step / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4, strict=True)]
            now += step
        out.append(y)
    return np.array(out)


def run_epoch(sc: Scenario) -> datetime:
    """The run's epoch: ``scenario.epoch`` where given (``plant.epoch_jd`` then follows it), else
    ``plant.epoch_jd``."""
    return parse_epoch(sc.scenario.epoch) if sc.scenario.epoch is not None else epoch_from_jd(sc.plant.epoch_jd)


def truth_atmosphere(sc: Scenario) -> TruthAtmosphere:
    """The scenario's truth atmosphere (see the module docstring)."""
    if not sc.plant.atmosphere.startswith("nrlmsis"):
        return TableAtmosphere(sc)
    epoch, duration = run_epoch(sc), sc.scenario.duration_h * 3600.0
    if sc.space_weather_indices:
        rows = [(r.time_h, r.f107, r.f107a, r.ap) for r in sc.space_weather_indices]
        indices = IndexHistory.from_table(epoch, duration, rows)
    else:
        indices = IndexHistory.from_record(read_record(), epoch, duration)
    return NrlmsisAtmosphere(float(sc.plant.atmosphere.removeprefix("nrlmsis")), epoch, indices)


def atmosphere_phases_h(sc: Scenario) -> list[tuple[float, float]]:
    """The stretches of the run the drag tracking is judged over, [start_h, end_h] (docs/truth_model.md):

    * table atmosphere: each constant stretch of the ``[[space_weather]]`` multipliers (the whole run without);
    * NRLMSIS with the record: each UTC day (F10.7 and the daily Ap are daily; there is no constant stretch);
    * NRLMSIS with ``[[space_weather_indices]]``: each row's stretch.
    """
    duration = sc.scenario.duration_h
    if sc.plant.atmosphere == "table":
        edges = {e for ev in sc.space_weather for e in (ev.start_h, ev.end_h)}
    elif sc.space_weather_indices:
        edges = {row.time_h for row in sc.space_weather_indices}
    else:
        epoch = run_epoch(sc)
        midnight = epoch.replace(hour=0, minute=0, second=0, microsecond=0)
        first = (midnight + timedelta(days=1) - epoch).total_seconds() / 3600.0
        edges = set(np.arange(first, duration, 24.0).tolist())
    cuts = [0.0, *sorted(e for e in edges if 0.0 < e < duration), duration]
    return list(itertools.pairwise(cuts))


def storm_windows_h(sc: Scenario) -> list[tuple[float, float]]:
    """The storms of the run, [start_h, end_h]: the ``[[space_weather]]`` events of a table atmosphere, or the
    stretches with a 3-hourly ap >= 39 (Kp >= 5-, a NOAA G1 storm or more) for NRLMSIS."""
    duration = sc.scenario.duration_h
    if sc.plant.atmosphere == "table":
        return [(ev.start_h, min(ev.end_h, duration)) for ev in sc.space_weather if ev.start_h < duration]
    atmosphere = truth_atmosphere(sc)
    assert isinstance(atmosphere, NrlmsisAtmosphere)
    return atmosphere.indices.storm_windows_h(duration * 3600.0)
