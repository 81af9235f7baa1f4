"""Typed scenarios, loaded from TOML and validated.

A scenario file has one table per part of the loop (``[scenario]``, ``[spacecraft]``, ``[plant]``,
``[commissioning]``, ``[identification]``, ``[orbit]``, ``[reference]``, ``[sensor]``, ``[navigation]``,
``[control]``, ``[guidance]``, ``[adaptation]``), an optional array of ``[[space_weather]]`` events (multipliers of
the table atmosphere) and an optional array of ``[[space_weather_indices]]`` (the F10.7 and ap an NRLMSIS truth
takes instead of the record's; docs/truth_model.md). Every
key carries its unit in its name (``altitude_km``, ``max_thrust_n``, ``interval_s``); a key with a wrong unit is
an unknown key.

Validation collects *all* problems of a file and raises one :class:`ScenarioError` that names the file and
each key path, e.g. ``vleo.toml: orbit.altitude_km: 80.0 is below the minimum 100``.

Shipped scenarios live in ``cosim/scenarios/*.toml``; :func:`load_scenario` accepts a shipped name or a path.
"""

from __future__ import annotations

import dataclasses
import datetime
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from controllers.control.config import NmpcConfig, NmpcConfigError
from cosim.tomlfile import TomlFileError, read_toml
from cosim.tomlfile import tomllib as tomllib  # re-exported: the CLI and the campaigns import it from here

__all__ = [
    "ScenarioError",
    "Scenario",
    "ScenarioInfo",
    "SpacecraftConfig",
    "PlantConfig",
    "CommissioningConfig",
    "IdentificationConfig",
    "OrbitConfig",
    "ReferenceConfig",
    "SensorSettings",
    "NavigationSettings",
    "ControlSettings",
    "GuidanceSettings",
    "AdaptationSettings",
    "SpaceWeatherEvent",
    "SpaceWeatherIndex",
    "load_scenario",
    "dumps_toml",
    "shipped_scenarios",
    "SCENARIO_DIR",
]

_NMPC = NmpcConfig()  # the NMPC's defaults, which the [control] table shares
SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
MIN_ALTITUDE_KM = 100.0
MAX_ALTITUDE_KM = 100_000.0  # beyond this the Moon's pull, which the library does not model, dominates
MAX_DRAG_ALTITUDE_KM = 1000.0  # the top of the density tables (Vallado Table 8-4, Harris-Priester)
MAX_DURATION_H = 2000.0
MAX_COMMISSIONING_SAMPLES = 2_000_000
MIN_ISP_S = 10.0
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


class ScenarioError(ValueError):
    """A scenario file (or override) is malformed. The message lists every problem found."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  {source}: {p}" for p in self.problems)
        super().__init__(f"invalid scenario {source} ({len(self.problems)} problem(s)):\n{lines}")


def _p(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    doc: str = "",
    factory: Any = None,
):
    """A schema field: default, inclusive bounds [lo, hi] (lo exclusive if lo_open) and a description."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "doc": doc}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


# --- sections ----------------------------------------------------------------------------------------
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
class IdentificationConfig:
    reference_altitude_km: float | None = _p(
        None, lo=MIN_ALTITUDE_KM, doc="drag shape reference; default: the operations altitude"
    )
    scale_height_km: float | None = _p(None, lo=1.0, doc="drag shape scale height; default: Vallado band")
    per_axis: bool = _p(False)
    terms: tuple[str, ...] | None = _p(
        None,
        doc="the candidate library's terms; default: the body's whole library (Earth: gravity, j2, drag, j3, "
        "dummy; small body: gravity, c20, c22, c40, c42, c44, srp, dummy)",
    )
    held_out_fraction: float = _p(0.25, lo=0.0, lo_open=True, hi=0.9)
    error_tolerance: float = _p(0.05, lo=0.0, doc="relative tolerance on held-out error vs the best")
    absolute_error_tolerance_m_s2: float = _p(0.0, lo=0.0, doc="additive error slack (noise level) [m/s^2]")
    max_condition_number: float = _p(1e6, lo=1.0)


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
class NavigationSettings:
    """The navigation filter. ``prior`` is what the filter's force model is given before any data
    (docs/navigation.md, "The navigation prior"); identification reports every term the prior contains as
    given by it, not learned."""

    prior: Literal["known-field", "two-body", "deployed"] = _p(
        "known-field",
        doc="the filter's force model: a gravity field declared known (known_field_degree/_order), two-body "
        "alone, or the deployed identified model",
    )
    known_field_degree: int | None = _p(
        None, lo=2, hi=20, doc='degree of the known field (prior = "known-field"); default: the plant\'s'
    )
    known_field_order: int | None = _p(
        None, lo=0, hi=20, doc='order of the known field (prior = "known-field"); default: the plant\'s'
    )
    unmodelled_acceleration_sigma_m_s2: float = _p(
        1e-4, lo=0.0, lo_open=True, doc="RMS of what the navigation force model misses (sets the DMC noise)"
    )
    unmodelled_correlation_time_s: float = _p(300.0, lo=0.0, lo_open=True)
    commissioning_acceleration_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="sigma_m of the commissioning filter, where the a priori model misses more than the deployed one "
        "does in operations (a small body's point mass); default: unmodelled_acceleration_sigma_m_s2",
    )
    commissioning_correlation_time_s: float | None = _p(
        None, lo=0.0, lo_open=True, doc="tau_m of the commissioning filter; default: unmodelled_correlation_time_s"
    )
    initial_acceleration_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="initial 1-sigma of the empirical acceleration (the size of the missed force, where the DMC noise "
        "is sized to its change); default: unmodelled_acceleration_sigma_m_s2",
    )
    empirical_model: Literal["random-walk", "gauss-markov", "bias+gauss-markov"] = _p(
        "random-walk", doc="how the filter's empirical acceleration evolves (docs/navigation.md)"
    )
    change_detection_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="DMC sigma of a shadow filter whose likelihood, against this filter's, detects a sudden change of the "
        "missed force (a CUSUM; docs/navigation.md); none by default",
    )
    change_detection_threshold: float = _p(
        10.0, lo=0.0, lo_open=True, doc="the CUSUM's threshold on the log-likelihood ratio [nats]"
    )
    prior_j2_scale: float = _p(
        1.0,
        lo=0.0,
        hi=10.0,
        doc="scales the J2 the prior carries, whichever prior it is (a wrong prior, for studies)",
    )
    prior_drag_scale: float = _p(
        1.0,
        lo=0.0,
        hi=10.0,
        doc="scales the drag the prior carries, whichever prior it is (a wrong prior, for studies)",
    )
    a_priori_gm_relative_error: float = _p(
        0.0,
        lo=-0.5,
        hi=0.5,
        doc="small body: the a priori GM the flight software is given, relative to the truth's (from the approach); "
        "the commissioning filter flies that point mass",
    )
    initial_position_sigma_m: float = _p(
        100.0, lo=0.0, lo_open=True, doc="small body: 1-sigma per axis of the approach orbit determination [m]"
    )
    initial_velocity_sigma_m_s: float = _p(
        0.05, lo=0.0, lo_open=True, doc="small body: 1-sigma per axis of the approach orbit determination [m/s]"
    )
    handover_position_sigma_m: float = _p(
        1.0,
        lo=0.0,
        lo_open=True,
        doc="small body: 1-sigma per axis of the navigation when operations begin (the commissioning filter, "
        "flown on through the transfer, hands its state over) [m]",
    )
    handover_velocity_sigma_m_s: float = _p(
        1e-3, lo=0.0, lo_open=True, doc="small body: the same for the velocity [m/s]"
    )
    periodic_harmonics: int = _p(
        0,
        lo=0,
        hi=4,
        doc="once-per-revolution harmonics of the empirical acceleration: cos/sin(k u) coefficients as random-walk "
        "states, k = 1..H, u the argument of latitude (0: none; docs/navigation.md)",
    )
    periodic_change_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="RMS change of each periodic coefficient over periodic_change_time_s; default "
        "unmodelled_acceleration_sigma_m_s2",
    )
    periodic_change_time_s: float = _p(5400.0, lo=0.0, lo_open=True)
    periodic_initial_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="initial 1-sigma of the periodic coefficients; default unmodelled_acceleration_sigma_m_s2",
    )
    periodic_phase: Literal["argument-of-latitude", "body-longitude"] = _p(
        "argument-of-latitude",
        doc="the angle of the periodic harmonics: the argument of latitude u, or (small body) the spacecraft's "
        "longitude in the rotating body's frame (docs/navigation.md)",
    )
    position_restart_fixes: int = _p(
        3,
        lo=0,
        hi=10,
        doc="after a divergence on position-only (landmark) fixes, restart from this many consecutive ones that "
        "agree (0: never; at least 3)",
    )
    field_estimation_degree: int | None = _p(
        None,
        lo=0,
        hi=12,
        doc="small body, adaptive mode: estimate corrections to a full degree-N field in flight, a batch orbit "
        "determination over the operations' landmark fixes and thrust on top of the deployed model, and feed "
        "the filter the correction along the reference as a known acceleration (docs/small_body.md); none "
        "by default, 0 switches it off in a variant of a scenario that has it (the fixed mode never estimates)",
    )
    field_estimation_interval_h: float = _p(
        2.0, lo=0.0, lo_open=True, doc="the field estimate is re-solved over every fix so far this often [h]"
    )
    field_estimation_start_h: float = _p(
        1.0, lo=0.0, doc="the first field estimate, after this many hours of operations' fixes [h]"
    )
    field_estimation_kaula_k: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="K of the estimate's Kaula prior sigma(normalised C_nm) = K / n^2; default: from the deployed model's "
        "learned degree-2 and -4 coefficients",
    )
    field_estimation_blend: Literal["gate", "wiener"] = _p(
        "gate",
        doc="how the field estimate's correction is fed: whole once its expected error (formal with the Kaula "
        "omission) along the orbit ahead is below unmodelled_acceleration_sigma_m_s2 (gate), or from the first "
        "solve on, weighted node by node against that sigma (wiener: s^2 / (s^2 + e^2))",
    )
    field_estimation_sigma: Literal["formal", "keep"] = _p(
        "formal",
        doc="the filter's sigma_m once a field estimate is fed: the estimate's formal error along the reference "
        "ahead with the Kaula omission beyond its degree (root sum square), where that is below "
        "unmodelled_acceleration_sigma_m_s2; or keep sigma_m",
    )


@dataclass(frozen=True)
class ControlSettings:
    """The NMPC's settings. The defaults are :class:`~controllers.control.config.NmpcConfig`'s own (one place),
    and its invariants (the LQR terminal cost needs the l2 effort, ...) are checked there, reported here
    under the TOML key."""

    interval_s: float = _p(_NMPC.step_s, lo=0.0, lo_open=True)
    horizon_steps: int = _p(_NMPC.horizon_steps, lo=1, hi=400)
    bound: Literal["norm", "box"] = _p(_NMPC.bound)
    effort: Literal["l1", "l2"] = _p(_NMPC.effort)
    position_tolerance_m: float = _p(_NMPC.position_tolerance_m, lo=0.0, lo_open=True)
    velocity_tolerance_m_s: float = _p(_NMPC.velocity_tolerance_m_s, lo=0.0, lo_open=True)
    effort_weight: float = _p(
        _NMPC.effort_weight,
        lo=0.0,
        lo_open=True,
        doc="cost of one step at full thrust, in units of a squared tolerance",
    )
    effort_axis_weights: tuple[float, float, float] = _p(
        _NMPC.effort_axis_weights,
        lo=0.0,
        lo_open=True,
        doc="multipliers of effort_weight on the radial, along-track and cross-track thrust",
    )
    terminal_cost: Literal["weighted", "lqr"] = _p(
        _NMPC.terminal_cost, doc="end-of-horizon cost: terminal_weight x the stage weights, or the HCW LQR cost-to-go"
    )
    terminal_weight: float = _p(_NMPC.terminal_weight, lo=0.0, lo_open=True)
    transverse_effort: Literal["fixed", "fuel"] = _p(
        _NMPC.transverse_effort,
        doc="radial and cross-track effort weights as given, or raised where the along-track thrust is small (fuel)",
    )
    transverse_effort_max_scale: float = _p(
        _NMPC.transverse_effort_max_scale, lo=1.0, doc="largest multiplier of the 'fuel' transverse effort rule"
    )
    along_track_braking: bool = _p(
        _NMPC.along_track_braking,
        doc="allow along-track thrust against the motion in station keeping (false: let the drag brake)",
    )
    substeps: int = _p(_NMPC.substeps, lo=1, hi=50, doc="RK4 sub-steps per control step in the prediction")
    solver: Literal["sqp", "ipopt"] = _p(_NMPC.solver)
    max_iterations: int = _p(_NMPC.iteration_limit, lo=1, hi=1000, doc="solver iteration limit per step")
    jit: bool = _p(_NMPC.jit)


@dataclass(frozen=True)
class GuidanceSettings:
    """The guidance (:mod:`controllers.guidance`): a planned transfer to the station, and noise-aware effort."""

    plan_transfer: bool = _p(
        True,
        doc="plan a fuel-optimal transfer to the station (in orbit.approach_h) at the start and after large deviations",
    )
    plan_step_s: float = _p(300.0, lo=0.0, lo_open=True, doc="planning step (a multiple of control.interval_s) [s]")
    thrust_fraction: float = _p(
        0.8,
        lo=0.0,
        lo_open=True,
        hi=1.0,
        doc="fraction of the thrust bound the plan may use (the rest is margin); with thrust_margin_sigma_multiple "
        "> 0 the least it may use",
    )
    thrust_margin_sigma_multiple: float = _p(
        3.0,
        lo=0.0,
        doc="k: each plan leaves the NMPC k sigma of what it does not know (the navigation's disturbance error and "
        "drift, its velocity error over the horizon) and may use the rest of the thrust bound; 0: the fixed "
        "thrust_fraction (docs/control.md)",
    )
    coast_relaxation: bool = _p(
        True,
        doc="on the plan's coast arcs, track to the deviation the thrust margin removes within a horizon, not to "
        "control.position_tolerance_m (docs/control.md)",
    )
    max_approach_h: float = _p(
        12.0,
        lo=0.0,
        lo_open=True,
        hi=MAX_DURATION_H,
        doc='orbit.approach_h = "auto": the time budget of the transfer to the station [h] (its fuel-optimal '
        "transfer is the reference the arrival is chosen against)",
    )
    arrival_fuel_tolerance: float = _p(
        0.02,
        lo=0.0,
        hi=1.0,
        doc='orbit.approach_h = "auto": the arrival is the earliest whose transfer, plus holding station until the '
        "budget's end, costs at most this fraction more than the fuel-optimal transfer within the budget",
    )
    replan_distance_m: float = _p(200.0, lo=0.0, lo_open=True, doc="replan when the estimate is this far off the plan")
    min_replan_interval_h: float = _p(1.5, lo=0.0, doc="at least this long between two plans [h]")
    feedforward: bool = _p(
        False,
        doc="in station keeping, price the NMPC's effort relative to the thrust cancelling the model's drag",
    )
    empirical_prediction: Literal["off", "constant"] = _p(
        "off",
        doc="station keeping: the along-track acceleration the model misses (navigation) in the NMPC's prediction",
    )
    periodic_forecast: bool = _p(
        False,
        doc="station keeping: carry the navigation's periodic (once-per-rev) along-track empirical acceleration "
        "along the horizon (needs navigation.periodic_harmonics)",
    )
    noise_aware: bool = _p(True, doc="scale the NMPC's effort weight with the navigation covariance")
    noise_sigma_multiple: float = _p(1.0, lo=0.0, lo_open=True, doc="k: errors within k sigma are priced as noise")


@dataclass(frozen=True)
class AdaptationSettings:
    """Identification in operations (the adaptive mode) and the supervisor that replaces the model."""

    method: Literal["fixes", "acceleration"] | None = _p(
        None,
        doc='"fixes": the library\'s coefficients from the fixes, an orbit determination per arc recursive across '
        "arcs (docs/identification.md); \"acceleration\": the thesis's recursive least squares on the filter's "
        'acceleration estimate; default: "fixes" at the Earth, "acceleration" about a small body',
    )
    arc_length_s: float = _p(1800.0, lo=60.0, hi=86400.0, doc='"fixes": the length of one orbit-determination arc [s]')
    min_arc_fixes: int = _p(12, lo=3, hi=100_000, doc='"fixes": the fewest usable fixes in an arc')
    forgetting_factor: float = _p(
        0.9999, lo=0.0, lo_open=True, hi=1.0, doc="lambda_f per fix interval: a memory of 1 / (1 - lambda_f) fixes"
    )
    activation_distance_m: float = _p(
        100.0,
        lo=0.0,
        lo_open=True,
        doc='"acceleration": identification starts within this distance of the reference [m]',
    )
    stability_window_s: float = _p(3600.0, lo=0.0, doc='"acceleration": the stability and comparison window [s]')
    stability_arcs: int = _p(1, lo=1, hi=100, doc='"fixes": previous arcs the candidate must agree with')
    relative_gap_threshold: float = _p(
        0.005,
        lo=0.0,
        lo_open=True,
        hi=1.0,
        doc='"fixes": the prediction gap that matters as a fraction of the deployed model\'s assessed acceleration '
        "(either it or gap_threshold suffices)",
    )
    rejection_threshold: float = _p(
        25.0, lo=0.0, lo_open=True, doc='"fixes": chi-square above which the fixes reject the deployed model'
    )
    change_threshold: float = _p(
        30.0,
        lo=0.0,
        lo_open=True,
        doc='"fixes": chi-square of an arc\'s move of the drag above which the force changed (a storm): the drag '
        "is reopened and the arc solved again",
    )
    patience_s: float = _p(1800.0, lo=0.0)
    gap_threshold: float = _p(5e-7, lo=0.0, lo_open=True, doc="prediction-gap threshold [canonical]")
    stability_tolerance: float = _p(
        2.5e-7, lo=0.0, lo_open=True, doc="largest RMS acceleration change over the window [canonical]"
    )
    acceleration_sigma_m_s2: float = _p(
        1e-4, lo=0.0, lo_open=True, doc="1-sigma error of the navigation acceleration per axis [m/s^2]"
    )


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


_ARRAY_TABLES = {"space_weather": SpaceWeatherEvent, "space_weather_indices": SpaceWeatherIndex}


@dataclass(frozen=True)
class Scenario:
    scenario: ScenarioInfo = field(default_factory=ScenarioInfo)
    spacecraft: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    commissioning: CommissioningConfig = field(default_factory=CommissioningConfig)
    identification: IdentificationConfig = field(default_factory=IdentificationConfig)
    orbit: OrbitConfig = field(default_factory=OrbitConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    sensor: SensorSettings = field(default_factory=SensorSettings)
    navigation: NavigationSettings = field(default_factory=NavigationSettings)
    control: ControlSettings = field(default_factory=ControlSettings)
    guidance: GuidanceSettings = field(default_factory=GuidanceSettings)
    adaptation: AdaptationSettings = field(default_factory=AdaptationSettings)
    space_weather: tuple[SpaceWeatherEvent, ...] = ()
    space_weather_indices: tuple[SpaceWeatherIndex, ...] = ()
    source: str = "<defaults>"

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def max_thrust_acceleration(self) -> float:
        """Thrust bound as an acceleration [m/s^2] at the initial mass."""
        return self.spacecraft.max_thrust_n / self.spacecraft.mass_kg

    @property
    def approach_deadline_s(self) -> float | None:
        """``orbit.approach_h`` as a deadline [s], or None when the guidance chooses the arrival ("auto")."""
        value = self.orbit.approach_h
        return None if isinstance(value, str) else float(value) * 3600.0

    @property
    def approach_budget_s(self) -> float:
        """The time the transfer may take [s]: the deadline, or ``guidance.max_approach_h`` with "auto"."""
        deadline = self.approach_deadline_s
        return self.guidance.max_approach_h * 3600.0 if deadline is None else deadline

    def density_scale_at(self, t_s: float) -> float:
        """The space-weather density multiplier at operations time t [s] (1 outside every event)."""
        scale = 1.0
        for ev in self.space_weather:
            if ev.start_h * 3600.0 <= t_s < ev.end_h * 3600.0:
                scale *= ev.density_scale
        return scale

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the TOML document that describes it (tables of plain values; no ``source``)."""

        def plain(value: Any) -> Any:
            if isinstance(value, tuple):
                return [plain(v) for v in value]
            return value

        doc: dict[str, Any] = {}
        for name in _SECTIONS:
            value = getattr(self, name)
            if name in _ARRAY_TABLES:
                doc[name] = [{k: plain(v) for k, v in dataclasses.asdict(ev).items()} for ev in value]
            else:
                doc[name] = {k: plain(v) for k, v in dataclasses.asdict(value).items() if v is not None}
        if self.scenario.epoch is not None:
            del doc["plant"]["epoch_jd"]  # it follows scenario.epoch
        return doc

    def to_toml(self) -> str:
        """The scenario as a TOML file that :func:`load_scenario` reads back to an equal scenario."""
        return dumps_toml(self.to_dict())

    def replace(self, overrides: Mapping[str, Any] | None = None, /, **dotted: Any) -> Scenario:
        """A validated variant: ``sc.replace({"sensor.sigma_position_m": 3.0})`` or ``sc.replace(**{...})``.

        Each key is a dotted ``table.key`` path of the scenario file (``space_weather`` and
        ``space_weather_indices`` take the whole array of tables). The variant is validated like a file,
        cross-checks included, and every problem is reported at once, naming the key.
        """
        changes = {**(overrides or {}), **dotted}
        if not changes:
            return self
        doc = self.to_dict()
        problems: list[str] = []
        for path, value in changes.items():
            table, _, key = str(path).partition(".")
            if path in _ARRAY_TABLES:
                doc[path] = value
            elif table not in _SECTIONS or table in _ARRAY_TABLES or not key or "." in key:
                problems.append(f"{path}: not a table.key path of the scenario (tables: {', '.join(_SECTIONS)})")
            else:
                doc[table][key] = list(value) if isinstance(value, tuple) else value
        try:
            variant = parse_scenario(doc, source=self.source)
        except ScenarioError as exc:
            problems += exc.problems
        if problems:
            raise ScenarioError(self.source, problems)
        return variant

    def with_overrides(self, *, duration_h: float | None = None, seed: int | None = None) -> Scenario:
        """A copy with the CLI's ``--duration`` and ``--seed`` applied (validated like the file)."""
        flags = {"scenario.duration_h": "--duration", "scenario.seed": "--seed"}
        changes = {k: v for k, v in (("scenario.duration_h", duration_h), ("scenario.seed", seed)) if v is not None}
        try:
            return self.replace(changes)
        except ScenarioError as exc:
            problems = []
            for problem in exc.problems:
                key = problem.split(":", 1)[0]
                problems.append(f"{flags[key]} ({problem})" if key in flags else problem)
            raise ScenarioError(self.source, problems) from None


def dumps_toml(doc: Mapping[str, Any]) -> str:
    """A scenario document (tables of plain values, the space weather arrays of tables) as TOML text."""
    lines: list[str] = []
    for table, values in doc.items():
        if table in _ARRAY_TABLES:
            for event in values:
                lines += ["", f"[[{table}]]", *(f"{k} = {_toml_value(v)}" for k, v in event.items())]
        else:
            lines += ["", f"[{table}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items())]
    return "\n".join(lines).lstrip() + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


_SECTIONS = {f.name: f for f in dataclasses.fields(Scenario) if f.name not in ("source",)}


# --- validation --------------------------------------------------------------------------------------
def _check_value(path: str, value: Any, hint: Any, meta: dict, problems: list[str]) -> Any:
    """Check one value against its type hint and bounds; return the converted value (or None)."""
    origin = get_origin(hint)
    args = get_args(hint)
    if origin is Literal:
        if value not in args:
            problems.append(f"{path}: {value!r} is not one of {', '.join(repr(a) for a in args)}")
            return None
        return value
    literals = [a for a in args if get_origin(a) is Literal]
    if origin is not None and literals and type(None) not in args:  # a number or a word: float | Literal["auto"]
        if isinstance(value, str):
            return _check_value(path, value, literals[0], meta, problems)
        number = next(a for a in args if a in (int, float))
        return _check_value(path, value, number, meta, problems)
    if origin is not None and type(None) in args:  # Optional[X]
        inner = next(a for a in args if a is not type(None))
        return _check_value(path, value, inner, meta, problems)
    if origin is tuple:
        if not isinstance(value, list):
            problems.append(f"{path}: expected an array, got {type(value).__name__} {value!r}")
            return None
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_value(f"{path}[{i}]", v, args[0], meta, problems) for i, v in enumerate(value))
        if len(value) != len(args):
            problems.append(f"{path}: expected {len(args)} elements, got {len(value)}")
            return None
        return tuple(
            _check_value(f"{path}[{i}]", v, a, meta, problems) for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if hint is bool:
        if not isinstance(value, bool):
            problems.append(f"{path}: expected true or false, got {value!r}")
            return None
        return value
    if hint is str:
        if isinstance(value, datetime.datetime) and value.tzinfo is not None:  # a TOML time, unquoted
            value = value.isoformat().replace("+00:00", "Z")
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {value!r}")
            return None
        return value
    if hint in (int, float):
        ok = isinstance(value, int) if hint is int else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok:
            problems.append(f"{path}: expected {'an integer' if hint is int else 'a number'}, got {value!r}")
            return None
        if not math.isfinite(value):
            problems.append(f"{path}: must be finite, got {value!r}")
            return None
        lo, hi = meta.get("lo"), meta.get("hi")
        if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
            relation = "not above" if meta.get("lo_open") else "below"
            problems.append(f"{path}: {value!r} is {relation} the minimum {lo:g}")
        if hi is not None and value > hi:
            problems.append(f"{path}: {value!r} is above the maximum {hi:g}")
        return hint(value)
    raise TypeError(f"unsupported schema type {hint!r} at {path}")  # a bug in the schema, not user input


# Keys that were replaced, and what replaces them (refused with that message rather than "unknown key").
_RENAMED_KEYS = {
    "navigation.force_model": 'replaced by navigation.prior ("known-field", "two-body" or "deployed")',
    "navigation.reference_gravity": 'replaced by navigation.prior = "known-field", whose field '
    "(navigation.known_field_degree/_order, default the plant's) is fed to the filter",
}


def _build_section(cls: type, name: str, table: Any, problems: list[str]) -> Any:
    if not isinstance(table, dict):
        problems.append(f"{name}: expected a table, got {type(table).__name__}")
        return cls()
    hints = get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in table.items():
        path = f"{name}.{key}"
        if key not in known:
            if path in _RENAMED_KEYS:
                problems.append(f"{path}: no longer a key: {_RENAMED_KEYS[path]}")
                continue
            close = [k for k in known if k.split("_")[0] == key.split("_")[0]]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            problems.append(f"{path}: unknown key{hint}")
            continue
        checked = _check_value(path, value, hints[key], dict(known[key].metadata), problems)
        if checked is not None or value is None:
            kwargs[key] = checked
    missing = [
        k
        for k, f in known.items()
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and k not in table
    ]
    for k in missing:
        problems.append(f"{name}.{k}: required key is missing")
    if missing:
        return None
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:  # defensive: a constructor check
        problems.append(f"{name}: {exc}")
        return cls()


def _cross_checks(sc: Scenario, problems: list[str]) -> None:
    for i, ev in enumerate(sc.space_weather):
        if ev.end_h <= ev.start_h:
            problems.append(f"space_weather[{i}]: end_h ({ev.end_h}) must be after start_h ({ev.start_h})")
    for i, gap in enumerate(sc.sensor.gaps_h):
        if gap[1] <= gap[0]:
            problems.append(f"sensor.gaps_h[{i}]: end ({gap[1]}) must be after start ({gap[0]})")
    if sc.spacecraft.min_thrust_n >= sc.spacecraft.max_thrust_n:
        problems.append(
            f"spacecraft.min_thrust_n: {sc.spacecraft.min_thrust_n} N must be below max_thrust_n "
            f"({sc.spacecraft.max_thrust_n} N)"
        )
    if not _NAME.match(sc.scenario.name):
        problems.append(
            f"scenario.name: {sc.scenario.name!r} must be 1-64 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit (it names the run folder)"
        )
    problems += _nmpc_problems(sc)
    if sc.sensor.interval_s > sc.control.interval_s:
        problems.append(
            f"sensor.interval_s: {sc.sensor.interval_s} s must not exceed "
            f"control.interval_s ({sc.control.interval_s} s)"
        )
    elif abs(sc.control.interval_s / sc.sensor.interval_s - round(sc.control.interval_s / sc.sensor.interval_s)) > 1e-9:
        problems.append("sensor.interval_s: must divide control.interval_s into a whole number of sub-steps")
    ratio = sc.guidance.plan_step_s / sc.control.interval_s
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
        problems.append(
            f"guidance.plan_step_s: {sc.guidance.plan_step_s:g} s must be a whole multiple of "
            f"control.interval_s ({sc.control.interval_s:g} s)"
        )
    problems += _terms_problems(sc)
    deadline_h = None if sc.orbit.approach_h == "auto" else sc.orbit.approach_h
    if sc.orbit.judge_from_h is not None and deadline_h is not None and sc.orbit.judge_from_h < deadline_h:
        problems.append(
            f"orbit.judge_from_h: {sc.orbit.judge_from_h:g} h is within the approach (orbit.approach_h = "
            f"{deadline_h:g} h); the judged window starts after it"
        )
    if sc.plant.body == "small-body":
        problems += _small_body_problems(sc)
    else:
        _earth_checks(sc, problems)
        problems += _atmosphere_problems(sc)
    problems += _field_estimation_problems(sc)


_FIELD_ESTIMATION_KEYS = (
    "field_estimation_interval_h",
    "field_estimation_start_h",
    "field_estimation_kaula_k",
    "field_estimation_sigma",
    "field_estimation_blend",
)


def _field_estimation_problems(sc: Scenario) -> list[str]:
    """navigation.field_estimation_*: a small body's field, on top of the deployed model, from landmark fixes."""
    nav, defaults = sc.navigation, NavigationSettings()
    if nav.field_estimation_degree is None:
        return [
            f"navigation.{k}: only with navigation.field_estimation_degree (the in-flight field estimate)"
            for k in _FIELD_ESTIMATION_KEYS
            if getattr(nav, k) != getattr(defaults, k)
        ]
    if nav.field_estimation_degree == 0:  # switched off (the other keys stay, for switching it back on)
        return []
    if nav.field_estimation_degree == 1:
        return ["navigation.field_estimation_degree: 1 is no field (degree 2 or more, or 0 for none)"]
    problems = []
    if sc.plant.body != "small-body":
        problems.append(
            'navigation.field_estimation_degree: the in-flight field estimate is for plant.body = "small-body" '
            "(a rotating body's harmonics from landmark fixes); at the Earth the field is known"
        )
    if nav.prior != "deployed":
        problems.append(
            'navigation.field_estimation_degree: needs navigation.prior = "deployed" (the estimate corrects the '
            f"deployed model the filter flies), not {nav.prior!r}"
        )
    return problems


def _terms_problems(sc: Scenario) -> list[str]:
    """identification.terms: names of the body's library, each once."""
    names = sc.identification.terms
    if names is None:
        return []
    if sc.plant.body == "small-body":
        from controllers.kernel.small_body_library import SMALL_BODY_TERM_NAMES as known
    else:
        from controllers.kernel.library import default_terms

        known = tuple(t.name for t in default_terms())
    problems = [
        f"identification.terms: {n!r} is not a term of the {sc.plant.body} library ({', '.join(known)})"
        for n in names
        if n not in known
    ]
    if len(set(names)) != len(names):
        problems.append("identification.terms: a term is named twice")
    if not names:
        problems.append("identification.terms: names no term")
    elif "gravity" not in names:
        problems.append("identification.terms: the library needs the central 'gravity' term")
    return problems


def _small_body_problems(sc: Scenario) -> list[str]:
    """The small body's own checks: orbits given by radius, outside the body, below escape, no Earth keys."""
    from cosim.world.small_body import shipped_body_limits

    gm, bounding_radius = shipped_body_limits()
    problems = []
    for table in ("commissioning", "orbit") if sc.reference.kind != "hovering" else ("commissioning",):
        radius_km = getattr(sc, table).radius_km
        if radius_km is None:
            problems.append(f'{table}.radius_km: required with plant.body = "small-body" (the orbit radius [km])')
        elif radius_km * 1e3 <= bounding_radius:
            problems.append(
                f"{table}.radius_km: {radius_km:g} km is inside the body's bounding sphere "
                f"({bounding_radius / 1e3:.2f} km): the circular start may be inside the body"
            )
    if sc.orbit.radius_km is not None and sc.orbit.radius_km * 1e3 > bounding_radius:
        radius = sc.orbit.radius_km * 1e3
        offset = math.sqrt(sum(c * c for c in sc.orbit.initial_velocity_offset_rtn_m_s))
        escape = math.sqrt(2.0 * gm / radius)
        if math.sqrt(gm / radius) + offset >= escape:
            problems.append(
                f"orbit.initial_velocity_offset_rtn_m_s: the initial speed can reach escape ({escape:.2f} m/s at "
                f"r = {sc.orbit.radius_km:g} km)"
            )
    if sc.space_weather:
        problems.append("space_weather: a small body has no atmosphere (space weather scales the Earth's density)")
    if sc.plant.atmosphere != "table" or sc.space_weather_indices:
        problems.append("plant.atmosphere: a small body has no atmosphere (NRLMSIS is the Earth's)")
    nav = sc.navigation
    if nav.prior == "known-field":
        # The diagnostic of what knowing the field is worth (docs/small_body.md): the polyhedron's field along
        # the natural reference, fed to the filter as at the Earth. Given, not learned: the study says so.
        if sc.reference.kind != "natural":
            problems.append(
                'navigation.prior: "known-field" about a small body feeds the filter the field along a natural '
                f'reference (reference.kind = "natural", not {sc.reference.kind!r}); else use "deployed"'
            )
        given = [k for k in ("known_field_degree", "known_field_order") if getattr(nav, k) is not None]
        problems += [
            f"navigation.{k}: a small body's known field is the plant's whole polyhedron field (no degree)"
            for k in given
        ]
    if sc.reference.kind == "circular":
        problems.append(
            'reference.kind: "circular" is a Keplerian circle, far from natural about an elongated body; use "natural"'
        )
    if sc.reference.kind == "hovering":
        point = sc.orbit.hover_point_km
        if point is None:
            problems.append(
                'orbit.hover_point_km: required with reference.kind = "hovering" ([x, y, z] km, body frame)'
            )
        # (A point inside the body is refused by the plant itself: "the initial position r0 is inside the body".)
    elif sc.orbit.hover_point_km is not None:
        problems.append('orbit.hover_point_km: only for reference.kind = "hovering"')
    return problems


def _earth_checks(sc: Scenario, problems: list[str]) -> None:
    """The Earth's own checks (altitudes, drag, J2, the known field)."""
    for key in ("orbit.radius_km", "commissioning.radius_km"):
        table, _, name = key.partition(".")
        if getattr(getattr(sc, table), name) is not None:
            problems.append(
                f'{key}: only for plant.body = "small-body" (at the Earth the orbit is given by altitude_km)'
            )
    if sc.orbit.plane != "inclined":
        problems.append(f'orbit.plane: {sc.orbit.plane!r} is for plant.body = "small-body"')
    if sc.plant.density_region != "none":
        problems.append(
            f'plant.density_region: {sc.plant.density_region!r} is a small body\'s interior (plant.body = "small-body")'
        )
    if sc.reference.kind == "hovering" or sc.orbit.hover_point_km is not None:
        problems.append('reference.kind: "hovering" holds a point of a rotating body (plant.body = "small-body")')
    for table, forces in (("orbit", sc.plant), ("commissioning", sc.commissioning)):
        altitude = getattr(sc, table).altitude_km
        if forces.enable_drag and altitude > MAX_DRAG_ALTITUDE_KM:
            section = "plant" if table == "orbit" else "commissioning"
            problems.append(
                f"{table}.altitude_km: {altitude:g} km is above the {MAX_DRAG_ALTITUDE_KM:g} km top of "
                f"the density model, with drag on ({section}.enable_drag); is the unit km?"
            )
    if 0.0 < sc.spacecraft.isp_s < MIN_ISP_S:
        problems.append(
            f"spacecraft.isp_s: {sc.spacecraft.isp_s:g} s is below {MIN_ISP_S:g} s, which would burn "
            "the spacecraft's mass away (0 keeps the mass constant)"
        )
    speed, escape = _speeds(sc)
    if speed >= escape:
        problems.append(
            f"orbit.initial_velocity_offset_rtn_m_s: the initial speed can reach {speed:.0f} m/s, "
            f"at or above the escape speed {escape:.0f} m/s at {sc.orbit.altitude_km:g} km"
        )
    # Whether the thrust bound can cancel the drag, and the transfer be made in its budget, is a physical
    # question about a valid scenario, answered before flight (cosim.feasibility): a campaign's draw that fails
    # it is recorded as infeasible, not refused with the campaign.
    if sc.reference.kind == "circular" and sc.plant.gravity_degree >= 2:
        j2 = _j2_acceleration(sc)
        if sc.max_thrust_acceleration <= j2:
            problems.append(
                f'reference.kind: "circular" is a Keplerian circle, and holding it against J2 at '
                f"{sc.orbit.altitude_km:g} km takes at least {j2:.3g} m/s^2 (on the equator), more than the thrust "
                f'bound {sc.max_thrust_acceleration:.3g} m/s^2 (spacecraft.max_thrust_n); use kind = "natural"'
            )
    if sc.plant.gravity_order > sc.plant.gravity_degree:
        problems.append("plant.gravity_order: must not exceed plant.gravity_degree")
    if sc.commissioning.gravity_order > sc.commissioning.gravity_degree:
        problems.append("commissioning.gravity_order: must not exceed commissioning.gravity_degree")
    problems += _known_field_problems(sc)


def _known_field_problems(sc: Scenario) -> list[str]:
    """navigation.known_field_degree/_order: a field the filter can be given. Its zonal part up to J2 is in the
    library (the force model carries it); beyond that only the plant's whole field is available, along the
    natural reference that is propagated in it."""
    n, plant = sc.navigation, sc.plant
    given = [k for k in ("known_field_degree", "known_field_order") if getattr(n, k) is not None]
    if n.prior != "known-field":
        return [f'navigation.{k}: only for prior = "known-field" (prior is {n.prior!r})' for k in given]
    degree = plant.gravity_degree if n.known_field_degree is None else n.known_field_degree
    order = plant.gravity_order if n.known_field_order is None else n.known_field_order
    if order > degree:
        return [f"navigation.known_field_order: {order} must not exceed the known field's degree {degree}"]
    if degree > plant.gravity_degree or order > plant.gravity_order:
        return [
            f"navigation.known_field_degree: a known field of degree/order {degree}/{order} exceeds the plant's "
            f"({plant.gravity_degree}/{plant.gravity_order}): the mission cannot know more than there is"
        ]
    if (degree, order) not in ((2, 0), (plant.gravity_degree, plant.gravity_order)):
        return [
            f"navigation.known_field_degree: degree/order {degree}/{order} cannot be fed to the filter: "
            f"2/0 (two-body + J2, the library's terms) or the plant's {plant.gravity_degree}/"
            f"{plant.gravity_order} (the field the natural reference is propagated in)"
        ]
    return []


def _j2_acceleration(sc: Scenario) -> float:
    """The smallest J2 acceleration on a circular orbit at the operations altitude [m/s^2]: on the equator,
    1.5 J2 mu R^2 / r^4 (radial), what a Keplerian circular reference asks the thruster to cancel."""
    from controllers.kernel.units import EARTH

    radius = EARTH.equatorial_radius + sc.orbit.altitude_km * 1e3
    return 1.5 * EARTH.j2 * EARTH.mu * EARTH.equatorial_radius**2 / radius**4


# NmpcConfig field -> the TOML key it comes from, where the names differ.
_NMPC_KEYS = {
    "step_s": "control.interval_s",
    "max_iter": "control.max_iterations",
    "max_thrust_accel": "spacecraft.max_thrust_n",
}


def _nmpc_problems(sc: Scenario) -> list[str]:
    """The NMPC's own invariants on the [control] table, each under its TOML key (checked in NmpcConfig)."""
    c = sc.control
    try:
        NmpcConfig(
            bound=c.bound, effort=c.effort, terminal_cost=c.terminal_cost, effort_axis_weights=c.effort_axis_weights
        )
    except NmpcConfigError as exc:
        return [f"{_NMPC_KEYS.get(name, 'control.' + name)}: {message}" for name, message in exc.problems]
    return []


def _speeds(sc: Scenario) -> tuple[float, float]:
    """The largest initial speed the velocity offset can give on the circular orbit, and the escape speed."""
    from controllers.kernel.units import EARTH

    radius = EARTH.equatorial_radius + sc.orbit.altitude_km * 1e3
    offset = math.sqrt(sum(c * c for c in sc.orbit.initial_velocity_offset_rtn_m_s))
    return math.sqrt(EARTH.mu / radius) + offset, math.sqrt(2.0 * EARTH.mu / radius)


def parse_scenario(data: dict, source: str = "<dict>") -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML document."""
    problems: list[str] = []
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in _SECTIONS:
            problems.append(f"{key}: unknown table (tables: {', '.join(_SECTIONS)})")
            continue
        if key in _ARRAY_TABLES:
            if not isinstance(value, list):
                problems.append(f"{key}: expected an array of tables [[{key}]]")
                continue
            rows = [_build_section(_ARRAY_TABLES[key], f"{key}[{i}]", t, problems) for i, t in enumerate(value)]
            kwargs[key] = tuple(e for e in rows if e is not None)
            continue
        cls = get_type_hints(Scenario)[key]
        section = _build_section(cls, key, value, problems)
        if section is not None:
            kwargs[key] = section
    sc = Scenario(**kwargs, source=source)
    sc = _apply_epoch(sc, data.get("plant"), problems)
    # Cross-field checks run even when some keys are wrong, so that every problem comes in one round; a
    # check whose first key lies in a table that already has a problem is dropped (it would judge defaults).
    broken = {p.split(":", 1)[0].split(".", 1)[0].split("[", 1)[0] for p in problems}
    cross: list[str] = []
    defaults = {name: Scenario().__getattribute__(name) for name in broken if name in _SECTIONS}
    _cross_checks(dataclasses.replace(sc, **defaults), cross)
    problems += [p for p in cross if p.split(":", 1)[0].split(".", 1)[0].split("[", 1)[0] not in broken]
    if problems:
        raise ScenarioError(source, problems)
    return sc


def _apply_epoch(sc: Scenario, plant_table: Any, problems: list[str]) -> Scenario:
    """scenario.epoch, where given, sets plant.epoch_jd; a plant.epoch_jd given too must be the same instant."""
    from cosim.world.space_weather import epoch_jd, parse_epoch

    if sc.scenario.epoch is None:
        return sc
    try:
        jd = epoch_jd(parse_epoch(sc.scenario.epoch))
    except ValueError as exc:
        problems.append(f"scenario.epoch: {exc}")
        return sc
    given = plant_table.get("epoch_jd") if isinstance(plant_table, dict) else None
    if isinstance(given, (int, float)) and abs(given - jd) * 86400.0 > 1.0:
        problems.append(
            f"plant.epoch_jd: {given!r} is not scenario.epoch {sc.scenario.epoch} (JD {jd:.6f}); give one of them "
            "(scenario.epoch sets the plant's epoch)"
        )
    return dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, epoch_jd=jd))


def _atmosphere_problems(sc: Scenario) -> list[str]:
    """The NRLMSIS truth's keys: what it needs (an Earth plant, the exponential table as the in-step shape, an
    epoch inside the observed record, or indices of its own) and what it replaces ([[space_weather]])."""
    from cosim.world.space_weather import SpaceWeatherError, epoch_from_jd, parse_epoch, read_record

    if not sc.plant.atmosphere.startswith("nrlmsis"):
        return (
            ["space_weather_indices: only for an NRLMSIS truth (plant.atmosphere)"] if sc.space_weather_indices else []
        )
    problems = []
    if sc.plant.density_model != "exponential":
        problems.append(
            f'plant.density_model: {sc.plant.density_model!r} with plant.atmosphere = "{sc.plant.atmosphere}": the '
            'NRLMSIS truth is sent as a ratio to the FMU\'s "exponential" table, its in-step shape'
        )
    if sc.space_weather:
        problems.append(
            "space_weather: multipliers of the table atmosphere; an NRLMSIS truth has the recorded space weather "
            "(or [[space_weather_indices]])"
        )
    times = [row.time_h for row in sc.space_weather_indices]
    if any(b <= a for a, b in itertools.pairwise(times)):
        problems.append("space_weather_indices: the rows' time_h must increase")
    if sc.space_weather_indices:
        return problems
    try:
        record = read_record()
    except SpaceWeatherError as exc:
        return [*problems, f"plant.atmosphere: {exc}"]
    epoch = parse_epoch(sc.scenario.epoch) if sc.scenario.epoch is not None else epoch_from_jd(sc.plant.epoch_jd)
    if not record.covers(epoch, epoch + datetime.timedelta(hours=sc.scenario.duration_h)):
        key = "scenario.epoch" if sc.scenario.epoch is not None else "scenario.epoch (not given: plant.epoch_jd)"
        problems.append(
            f"{key}: the run from {epoch:%Y-%m-%d %H:%M} UTC for {sc.scenario.duration_h:g} h (with the 57 h of ap "
            f"history and the previous day's F10.7 before it) is outside the observed space-weather record "
            f"{record.path} ({record.first_day:%Y-%m-%d} to {record.last_day:%Y-%m-%d}, updated {record.updated})"
        )
    return problems


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario names and their files."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (e.g. ``"vleo-250km"``) or a TOML file by path."""
    path = Path(name_or_path)
    shipped = shipped_scenarios()
    if not path.suffix and str(name_or_path) in shipped:
        path = shipped[str(name_or_path)]
    if path.exists() and not path.is_file():
        raise ScenarioError(str(path.resolve()), ["not a regular file (a directory, a FIFO or a device)"])
    if not path.is_file():
        raise ScenarioError(
            str(name_or_path), [f"no such scenario file or shipped scenario (shipped: {', '.join(shipped) or 'none'})"]
        )
    source = str(path.resolve())
    try:
        data, _ = read_toml(path)
    except TomlFileError as exc:
        raise ScenarioError(source, [str(exc)]) from None
    if not data:
        raise ScenarioError(source, ["the file holds no table: an empty scenario would silently run the defaults"])
    return parse_scenario(data, source=source)
