"""The scenario's cross-field checks: what one key alone cannot say (the sensor divides the control step,
the body's own keys, the NMPC's invariants, the NRLMSIS truth's record). Each problem names its key."""

from __future__ import annotations

import datetime
import itertools
import math
import re

from controllers.control.config import NmpcConfig, NmpcConfigError
from cosim.config.document import ScenarioTables
from cosim.config.fields import MAX_DRAG_ALTITUDE_KM, MIN_ISP_S
from cosim.config.flight_tables import NavigationSettings

__all__ = ["cross_checks"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


def cross_checks(sc: ScenarioTables, problems: list[str]) -> None:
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


def _field_estimation_problems(sc: ScenarioTables) -> list[str]:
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


def _terms_problems(sc: ScenarioTables) -> list[str]:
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


def _small_body_problems(sc: ScenarioTables) -> list[str]:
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


def _earth_checks(sc: ScenarioTables, problems: list[str]) -> None:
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
    # question about a valid scenario, answered before flight (cosim.master.feasibility): a campaign's draw that fails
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


def _known_field_problems(sc: ScenarioTables) -> list[str]:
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


def _j2_acceleration(sc: ScenarioTables) -> float:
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


def _nmpc_problems(sc: ScenarioTables) -> list[str]:
    """The NMPC's own invariants on the [control] table, each under its TOML key (checked in NmpcConfig)."""
    c = sc.control
    try:
        NmpcConfig(
            bound=c.bound, effort=c.effort, terminal_cost=c.terminal_cost, effort_axis_weights=c.effort_axis_weights
        )
    except NmpcConfigError as exc:
        return [f"{_NMPC_KEYS.get(name, 'control.' + name)}: {message}" for name, message in exc.problems]
    return []


def _speeds(sc: ScenarioTables) -> tuple[float, float]:
    """The largest initial speed the velocity offset can give on the circular orbit, and the escape speed."""
    from controllers.kernel.units import EARTH

    radius = EARTH.equatorial_radius + sc.orbit.altitude_km * 1e3
    offset = math.sqrt(sum(c * c for c in sc.orbit.initial_velocity_offset_rtn_m_s))
    return math.sqrt(EARTH.mu / radius) + offset, math.sqrt(2.0 * EARTH.mu / radius)


def _atmosphere_problems(sc: ScenarioTables) -> list[str]:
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
