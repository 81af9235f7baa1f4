"""The world's scenario tables: the run, the spacecraft, the truth plant, the orbits, the sensor and the
space weather (the flight software's tables are in :mod:`cosim.config.flight_tables`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from cosim.config.fields import MAX_ALTITUDE_KM, MAX_COMMISSIONING_SAMPLES, MAX_DURATION_H, MIN_ALTITUDE_KM
from cosim.config.fields import key as _p

__all__ = [
    "ScenarioInfo",
    "SpacecraftConfig",
    "PlantConfig",
    "CommissioningConfig",
    "OrbitConfig",
    "ReferenceConfig",
    "SensorSettings",
    "SpaceWeatherEvent",
    "SpaceWeatherIndex",
]


@dataclass(frozen=True)
class ScenarioInfo:
    name: str = _p("unnamed", doc="short identifier")
    description: str = _p("", doc="what the scenario shows")
    duration_h: float = _p(
        51.0,
        lo=0.0,
        lo_open=True,
        hi=MAX_DURATION_H,
        doc="operations duration [h]; each control step keeps about 3 kB per mode in memory",
    )
    seed: int = _p(1, lo=0, hi=2**32 - 2, doc="seed of every random process (sensor noise, dropouts, outliers)")
    epoch: str | None = _p(
        None,
        doc='the start of operations, an ISO 8601 UTC time ("2024-05-10T00:00:00Z"); where given it sets '
        "plant.epoch_jd (a file that gives both must give the same instant, to 1 s); an NRLMSIS truth reads the "
        "space weather at it",
    )


@dataclass(frozen=True)
class SpacecraftConfig:
    mass_kg: float = _p(100.0, lo=0.0, lo_open=True)
    drag_coefficient: float = _p(2.2, lo=0.0, lo_open=True, hi=10.0)
    drag_area_m2: float = _p(1.0, lo=0.0)
    reflectivity_coefficient: float = _p(1.3, lo=0.0, hi=2.0)
    srp_area_m2: float = _p(1.0, lo=0.0)
    max_thrust_n: float = _p(0.02, lo=0.0, lo_open=True, doc="thruster maximum thrust [N]")
    min_thrust_n: float = _p(0.0, lo=0.0, doc="smallest non-zero thrust the thruster can give [N]")
    isp_s: float = _p(0.0, lo=0.0, doc="specific impulse [s]; 0 keeps the mass constant")

    @property
    def ballistic_coefficient(self) -> float:
        """Cd A / m [m^2/kg]."""
        return self.drag_coefficient * self.drag_area_m2 / self.mass_kg


@dataclass(frozen=True)
class PlantConfig:
    """Truth-model settings (the plant FMU's force switches)."""

    body: Literal["earth", "small-body"] = _p(
        "earth",
        doc="the central body: the Earth (OrbitTruth FMU, GNSS) or a rotating small body (SmallBodyTruth FMU, "
        '433 Eros-like, landmark navigation; docs/small_body.md). For "small-body" the orbits are given by '
        "radius_km, and the Earth-only keys (gravity_degree/_order, drag, density, space weather) do not apply",
    )
    density_region: Literal["none", "dense-lobe"] = _p(
        "none",
        doc='a small body\'s interior: "none" (one density, SmallBodyTruth) or "dense-lobe" (the same shape with a '
        'lobe 20 % denser in its +x end, SmallBodyLobeTruth; docs/small_body.md, "A heterogeneous body")',
    )
    gravity_degree: int = _p(8, lo=0, hi=20)
    gravity_order: int = _p(8, lo=0, hi=20)
    enable_drag: bool = _p(True)
    enable_srp: bool = _p(True)
    enable_third_body: bool = _p(True)
    density_model: Literal["exponential", "harris-priester"] = _p("exponential")
    atmosphere: Literal["table", "nrlmsis2.1", "nrlmsis2.0"] = _p(
        "table",
        doc="the truth's atmosphere: \"table\", the FMU's density_model (times the [[space_weather]] multipliers); "
        '"nrlmsis2.1" or "nrlmsis2.0", NRLMSIS with the recorded space weather at scenario.epoch (or the '
        "[[space_weather_indices]]), sent to the FMU as its ratio to the exponential table (docs/truth_model.md)",
    )
    shadow_model: Literal["cylindrical", "conical"] = _p("conical")
    epoch_jd: float = _p(2461119.5, lo=2400000.5, doc="epoch (Julian date, UT1 ~ UTC); default 2026-03-20 0h")
    rtol: float = _p(1e-10, lo=0.0, lo_open=True, hi=1e-3)
    atol: float = _p(1e-6, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class CommissioningConfig:
    """Commissioning orbit and the data set collected there for batch SINDy."""

    altitude_km: float = _p(900.0, lo=MIN_ALTITUDE_KM, hi=MAX_ALTITUDE_KM)
    radius_km: float | None = _p(
        None, lo=0.0, lo_open=True, doc='orbit radius from the centre of mass [km] (plant.body = "small-body" only)'
    )
    inclination_deg: float = _p(0.0, lo=0.0, hi=180.0)
    samples: int = _p(24000, lo=10, hi=MAX_COMMISSIONING_SAMPLES)
    sample_interval_s: float = _p(10.0, lo=0.0, lo_open=True)
    circular_speed: Literal["j2", "two-body"] = _p(
        "j2", doc="initial speed: J2-corrected circular (an exactly circular equatorial orbit) or two-body"
    )
    gravity_degree: int = _p(2, lo=0, hi=20)
    gravity_order: int = _p(0, lo=0, hi=20)
    enable_drag: bool = _p(True)
    enable_srp: bool = _p(False)
    enable_third_body: bool = _p(False)
    warmup_samples: int = _p(
        60, lo=0, hi=MAX_COMMISSIONING_SAMPLES, doc="navigation fixes discarded while the filter converges"
    )
    estimates: Literal["smoothed", "filtered"] = _p(
        "smoothed",
        doc="what batch SINDy regresses on: the Rauch-Tung-Striebel smoothed estimates of the whole "
        "commissioning record, or the forward filter's (see controllers.navigation.smoother)",
    )


@dataclass(frozen=True)
class OrbitConfig:
    """Operations orbit (station keeping) and the initial offset from the reference."""

    altitude_km: float = _p(250.0, lo=MIN_ALTITUDE_KM, hi=MAX_ALTITUDE_KM)
    radius_km: float | None = _p(
        None, lo=0.0, lo_open=True, doc='orbit radius from the centre of mass [km] (plant.body = "small-body" only)'
    )
    plane: Literal["inclined", "terminator"] = _p(
        "inclined",
        doc='"inclined": inclination_deg, raan_deg and argument_of_latitude_deg; "terminator": the plane normal to '
        "the Sun line at t0, retrograde about the body's spin (a small body's natural choice where SRP matters)",
    )
    hover_point_km: tuple[float, float, float] | None = _p(
        None, doc='reference.kind = "hovering": the point held, in the body-fixed frame [km]'
    )
    inclination_deg: float = _p(0.0, lo=0.0, hi=180.0)
    raan_deg: float = _p(0.0, lo=-360.0, hi=360.0)
    argument_of_latitude_deg: float = _p(0.0, lo=-360.0, hi=360.0)
    initial_offset_rtn_m: tuple[float, float, float] = _p((0.0, 2000.0, 0.0), doc="truth - reference at t0")
    initial_velocity_offset_rtn_m_s: tuple[float, float, float] = _p((0.0, 0.0, 0.0))
    approach_h: float | Literal["auto"] = _p(
        "auto",
        lo=0.0,
        doc='"auto": the guidance chooses the arrival (the quickest transfer within guidance.arrival_fuel_tolerance '
        "of the fuel-optimal one within guidance.max_approach_h) and station keeping is judged from the actual "
        "arrival; a number [h]: the arrival's deadline, which the transfer is planned within and the verdict "
        "checks (without a planned transfer, the start of the after-approach metrics)",
    )
    max_error_after_approach_m: float = _p(
        50.0, lo=0.0, lo_open=True, doc="station is kept when the error after the approach stays below this [m]"
    )
    judge_from_h: float | None = _p(
        None,
        lo=0.0,
        doc="start of the judged window [h]: the metrics also give the error, delta-v / floor and excess per day "
        "from this hour to the end (e.g. the second day of a run that learns on the first); none by default",
    )


@dataclass(frozen=True)
class ReferenceConfig:
    kind: Literal["natural", "circular", "hovering"] = _p(
        "natural",
        doc='"natural": the gravitational trajectory; "circular": a Keplerian circle; "hovering": a point fixed '
        'in a rotating body\'s frame (plant.body = "small-body"; orbit.hover_point_km)',
    )


@dataclass(frozen=True)
class SensorSettings:
    interval_s: float = _p(10.0, lo=0.0, lo_open=True)
    sigma_position_m: float = _p(1.0, lo=0.0)
    sigma_velocity_m_s: float = _p(0.01, lo=0.0)
    bias_sigma_position_m: float = _p(0.0, lo=0.0)
    bias_sigma_velocity_m_s: float = _p(0.0, lo=0.0)
    bias_time_constant_s: float = _p(3600.0, lo=0.0, lo_open=True)
    dropout_probability: float = _p(0.0, lo=0.0, hi=0.9, doc="probability that a fix is lost (at most 0.9)")
    gaps_h: tuple[tuple[float, float], ...] = _p((), doc="scheduled outages [[start_h, end_h], ...]")
    outlier_probability: float = _p(0.0, lo=0.0, hi=0.5)
    outlier_magnitude_m: float = _p(1000.0, lo=0.0)


@dataclass(frozen=True)
class SpaceWeatherEvent:
    start_h: float = _p(lo=0.0)
    end_h: float = _p(lo=0.0)
    density_scale: float = _p(lo=0.0, lo_open=True, hi=100.0)


@dataclass(frozen=True)
class SpaceWeatherIndex:
    """One row of a scenario's own NRLMSIS indices, held from ``time_h`` to the next row (the first also before)."""

    time_h: float = _p(lo=-1000.0, doc="hours since scenario.epoch")
    f107: float = _p(lo=0.0, lo_open=True, hi=400.0, doc="the previous day's observed F10.7 [sfu]")
    f107a: float = _p(lo=0.0, lo_open=True, hi=400.0, doc="the 81-day centred observed F10.7 [sfu]")
    ap: float = _p(lo=0.0, hi=400.0, doc="the 3-hourly ap of every interval the row holds")
