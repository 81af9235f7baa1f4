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
    """The run: its name, what it shows, how long operations last, the seed and the epoch."""

    name: str = _p(
        "unnamed",
        unit="-",
        bounds="1-64 letters, digits, '.', '_' or '-', starting with a letter or digit",
        doc="short identifier; it names the run folder",
    )
    description: str = _p("", unit="-", doc="what the scenario shows (orbit-cosim scenarios lists it)")
    duration_h: float = _p(
        51.0,
        lo=0.0,
        lo_open=True,
        hi=MAX_DURATION_H,
        doc="operations duration [h]; each control step keeps about 3 kB per mode in memory",
    )
    seed: int = _p(
        1, lo=0, hi=2**32 - 2, unit="-", doc="seed of every random process (sensor noise, dropouts, outliers)"
    )
    epoch: str | None = _p(
        None,
        unit="-",
        bounds='an ISO 8601 UTC time, e.g. "2024-05-10T00:00:00Z"',
        doc='the start of operations, an ISO 8601 UTC time ("2024-05-10T00:00:00Z"); where given it sets '
        "plant.epoch_jd (a file that gives both must give the same instant, to 1 s); an NRLMSIS truth reads the "
        "space weather at it",
    )


@dataclass(frozen=True)
class SpacecraftConfig:
    """The spacecraft: its mass, its drag and solar-pressure surfaces, and its thruster."""

    mass_kg: float = _p(
        100.0,
        lo=0.0,
        lo_open=True,
        doc="initial mass (constant unless isp_s > 0); divides the thrust bounds and the surfaces into accelerations",
    )
    drag_coefficient: float = _p(
        2.2,
        lo=0.0,
        lo_open=True,
        hi=10.0,
        unit="-",
        doc="Cd of the truth's drag, a = -1/2 rho (Cd A/m) |v_rel| v_rel, and of the drag coefficient's theoretical "
        "value that identification is compared with",
    )
    drag_area_m2: float = _p(1.0, lo=0.0, doc="the area A facing the flow in the drag (Earth)")
    reflectivity_coefficient: float = _p(
        1.3,
        lo=0.0,
        hi=2.0,
        unit="-",
        doc="Cr of the truth's solar radiation pressure, a = nu P Cr (A_srp/m) away from the Sun (nu: the shadow "
        "function, 0 in umbra)",
    )
    srp_area_m2: float = _p(1.0, lo=0.0, doc="the area A_srp facing the Sun in the solar radiation pressure")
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
    gravity_degree: int = _p(
        8,
        lo=0,
        hi=20,
        unit="-",
        doc="degree of the truth's spherical-harmonic Earth field in operations (0: point mass; 2 with order 0: "
        "two-body + J2)",
    )
    gravity_order: int = _p(
        8, lo=0, hi=20, unit="-", doc="order of the truth's Earth field in operations (at most gravity_degree)"
    )
    enable_drag: bool = _p(True, unit="-", doc="atmospheric drag in the truth in operations (Earth)")
    enable_srp: bool = _p(True, unit="-", doc="solar radiation pressure in the truth in operations")
    enable_third_body: bool = _p(
        True,
        unit="-",
        doc="third bodies in the truth in operations: the Sun and the Moon (Earth), the solar tide (small body)",
    )
    density_model: Literal["exponential", "harris-priester"] = _p(
        "exponential",
        unit="-",
        doc='the FMU\'s density table: "exponential" (Vallado Table 8-4, piecewise exponential) or '
        '"harris-priester" (with its diurnal bulge); the Earth\'s truth in both phases',
    )
    atmosphere: Literal["table", "nrlmsis2.1", "nrlmsis2.0"] = _p(
        "table",
        doc="the truth's atmosphere: \"table\", the FMU's density_model (times the [[space_weather]] multipliers); "
        '"nrlmsis2.1" or "nrlmsis2.0", NRLMSIS with the recorded space weather at scenario.epoch (or the '
        "[[space_weather_indices]]), sent to the FMU as its ratio to the exponential table (docs/truth_model.md)",
    )
    shadow_model: Literal["cylindrical", "conical"] = _p(
        "conical", unit="-", doc="the Earth's shadow in the solar radiation pressure: a cylinder, or umbra and penumbra"
    )
    epoch_jd: float = _p(
        2461119.5,
        lo=2400000.5,
        doc="epoch of t = 0 (Julian date, UT1 ~ UTC): the Sun's and the Moon's places, the Earth's or the body's "
        "rotation; default 2026-03-20 0h; set by scenario.epoch where that is given",
    )
    rtol: float = _p(
        1e-10, lo=0.0, lo_open=True, hi=1e-3, unit="-", doc="relative tolerance of the truth FMU's DOP853 integrator"
    )
    atol: float = _p(
        1e-6,
        lo=0.0,
        lo_open=True,
        unit="m, m/s",
        doc="absolute tolerance of the truth FMU's DOP853 integrator, on the position [m] and velocity [m/s]",
    )


@dataclass(frozen=True)
class CommissioningConfig:
    """Commissioning orbit and the data set collected there for batch SINDy."""

    altitude_km: float = _p(
        900.0,
        lo=MIN_ALTITUDE_KM,
        hi=MAX_ALTITUDE_KM,
        doc="the circular commissioning orbit's altitude above the Earth's equatorial radius",
    )
    radius_km: float | None = _p(
        None, lo=0.0, lo_open=True, doc='orbit radius from the centre of mass [km] (plant.body = "small-body" only)'
    )
    inclination_deg: float = _p(
        0.0, lo=0.0, hi=180.0, doc="the commissioning orbit's inclination to the equator (a small body's: to its pole)"
    )
    samples: int = _p(
        24000,
        lo=10,
        hi=MAX_COMMISSIONING_SAMPLES,
        unit="-",
        doc="navigation estimates kept for batch SINDy, one per sample_interval_s, after the warm-up",
    )
    sample_interval_s: float = _p(
        10.0,
        lo=0.0,
        lo_open=True,
        doc="the commissioning's fix (and sample) interval; sensor.interval_s is operations'",
    )
    circular_speed: Literal["j2", "two-body"] = _p(
        "j2", doc="initial speed: J2-corrected circular (an exactly circular equatorial orbit) or two-body"
    )
    gravity_degree: int = _p(
        2,
        lo=0,
        hi=20,
        unit="-",
        doc="degree of the truth's Earth field while commissioning (plant.gravity_degree's twin)",
    )
    gravity_order: int = _p(
        0, lo=0, hi=20, unit="-", doc="order of the truth's Earth field while commissioning (at most gravity_degree)"
    )
    enable_drag: bool = _p(True, unit="-", doc="atmospheric drag in the truth while commissioning (Earth)")
    enable_srp: bool = _p(False, unit="-", doc="solar radiation pressure in the truth while commissioning")
    enable_third_body: bool = _p(
        False, unit="-", doc="the Sun and the Moon (Earth) or the solar tide (small body) while commissioning"
    )
    warmup_samples: int = _p(
        60, lo=0, hi=MAX_COMMISSIONING_SAMPLES, unit="-", doc="navigation fixes discarded while the filter converges"
    )
    estimates: Literal["smoothed", "filtered"] = _p(
        "smoothed",
        unit="-",
        doc="what batch SINDy regresses on: the Rauch-Tung-Striebel smoothed estimates of the whole "
        "commissioning record, or the forward filter's (see controllers.navigation.smoother)",
    )


@dataclass(frozen=True)
class OrbitConfig:
    """Operations orbit (station keeping) and the initial offset from the reference."""

    altitude_km: float = _p(
        250.0,
        lo=MIN_ALTITUDE_KM,
        hi=MAX_ALTITUDE_KM,
        doc="the station's circular start altitude above the Earth's equatorial radius (the reference starts there)",
    )
    radius_km: float | None = _p(
        None, lo=0.0, lo_open=True, doc='orbit radius from the centre of mass [km] (plant.body = "small-body" only)'
    )
    plane: Literal["inclined", "terminator"] = _p(
        "inclined",
        unit="-",
        doc='"inclined": inclination_deg, raan_deg and argument_of_latitude_deg; "terminator": the plane normal to '
        "the Sun line at t0, retrograde about the body's spin (a small body's natural choice where SRP matters)",
    )
    hover_point_km: tuple[float, float, float] | None = _p(
        None, doc='reference.kind = "hovering": the point held, in the body-fixed frame [km]'
    )
    inclination_deg: float = _p(
        0.0, lo=0.0, hi=180.0, doc="the reference's inclination to the equator (a small body's: to its pole)"
    )
    raan_deg: float = _p(0.0, lo=-360.0, hi=360.0, doc="the reference's right ascension of the ascending node at t0")
    argument_of_latitude_deg: float = _p(
        0.0, lo=-360.0, hi=360.0, doc="where on its circle the reference starts, from the ascending node"
    )
    initial_offset_rtn_m: tuple[float, float, float] = _p(
        (0.0, 2000.0, 0.0), doc="truth - reference position at t0, in the reference's radial, along-track, normal frame"
    )
    initial_velocity_offset_rtn_m_s: tuple[float, float, float] = _p(
        (0.0, 0.0, 0.0), doc="truth - reference velocity at t0 (radial, along-track, normal)"
    )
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
    """The station: the trajectory the spacecraft is held on."""

    kind: Literal["natural", "circular", "hovering"] = _p(
        "natural",
        unit="-",
        doc='"natural": the gravitational trajectory; "circular": a Keplerian circle; "hovering": a point fixed '
        'in a rotating body\'s frame (plant.body = "small-body"; orbit.hover_point_km)',
    )


@dataclass(frozen=True)
class SensorSettings:
    """The navigation sensor: GNSS fixes of position and velocity at the Earth, landmark-derived position fixes
    about a small body; their noise, bias, losses and outliers."""

    interval_s: float = _p(10.0, lo=0.0, lo_open=True, doc="the operations' fix interval (divides control.interval_s)")
    sigma_position_m: float = _p(1.0, lo=0.0, doc="1-sigma white noise of a fix's position, per axis")
    sigma_velocity_m_s: float = _p(
        0.01, lo=0.0, doc="1-sigma white noise of a GNSS fix's velocity, per axis (landmark fixes have none)"
    )
    bias_sigma_position_m: float = _p(
        0.0, lo=0.0, doc="stationary 1-sigma of a first-order Gauss-Markov position bias, per axis (0: none)"
    )
    bias_sigma_velocity_m_s: float = _p(
        0.0, lo=0.0, doc="stationary 1-sigma of the GNSS velocity bias, per axis (0: none)"
    )
    bias_time_constant_s: float = _p(3600.0, lo=0.0, lo_open=True, doc="correlation time of the biases")
    dropout_probability: float = _p(
        0.0, lo=0.0, hi=0.9, unit="-", doc="probability that a fix is lost, independently per fix"
    )
    gaps_h: tuple[tuple[float, float], ...] = _p(
        (), doc="scheduled outages in operations' hours, [[start_h, end_h], ...] (commissioning has none)"
    )
    outlier_probability: float = _p(
        0.0, lo=0.0, hi=0.5, unit="-", doc="probability that a delivered GNSS fix is an outlier"
    )
    outlier_magnitude_m: float = _p(
        1000.0, lo=0.0, doc="an outlier's position jump, in a random direction (its velocity jumps by 1 m/s)"
    )


@dataclass(frozen=True)
class SpaceWeatherEvent:
    """One space-weather event of a table atmosphere (plant.atmosphere = "table"): the truth's density times
    ``density_scale`` from ``start_h`` to ``end_h`` of operations (overlapping events multiply)."""

    start_h: float = _p(lo=0.0, doc="the event's start, in hours of operations")
    end_h: float = _p(lo=0.0, doc="the event's end, in hours of operations (after start_h)")
    density_scale: float = _p(
        lo=0.0, lo_open=True, hi=100.0, unit="-", doc="the multiplier of the truth's density during the event"
    )


@dataclass(frozen=True)
class SpaceWeatherIndex:
    """One row of a scenario's own NRLMSIS indices, held from ``time_h`` to the next row (the first also before)."""

    time_h: float = _p(lo=-1000.0, doc="hours since scenario.epoch")
    f107: float = _p(
        lo=0.0, lo_open=True, hi=400.0, unit="sfu (1e-22 W/m^2/Hz)", doc="the previous day's observed F10.7"
    )
    f107a: float = _p(lo=0.0, lo_open=True, hi=400.0, unit="sfu", doc="the 81-day centred observed F10.7")
    ap: float = _p(lo=0.0, hi=400.0, unit="nT (ap)", doc="the 3-hourly ap of every interval the row holds")
