"""The plant interface as a contract: every variable the co-simulation reads from or writes to a plant FMU.

:data:`INTERFACE` is the one definition. From it come the adapter's required and optional variables
(:mod:`cosim.world.plant`), the small body's extra variables (:mod:`cosim.master.bodies`), the table in
docs/plant-interface.md (``python -m cosim.world.plant_interface`` prints it; a test keeps the two the same)
and the pre-flight check :func:`check_plant`, which a run calls before anything flies.

The check reads only the FMU's ``modelDescription.xml``:

1. its consistency (:mod:`cosim.world.model_description`): unique names and value references, references of
   the model structure and of array dimensions that name existing variables, complete FMI 2.0 arrays;
2. every variable the contract lists, against the scenario: a variable the scenario needs (``Need``) must be
   present; a variable that is present must have the contract's causality, variability, type, size and unit;
3. the body: an Earth scenario needs an Earth plant (its ``mu``, ``equatorial_radius`` and ``j2``, where it
   declares them, are the Earth's the flight software knows, :data:`controllers.kernel.units.EARTH`).

Any problem raises :class:`PlantMismatchError` naming the plant, the scenario and every problem at once.
Loading the binary and initialising it with the run's parameters is the second, dynamic half of the check
(:func:`cosim.world.plant.probe_fmu`).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from cosim.world.model_description import FmuInterfaceError, Slot, resolve_slots
from cosim.world.model_description import read_model_description as _read

# A cosim.config.Scenario; not imported, not even for typing: cosim.config imports the world's modules.
Scenario = Any

__all__ = [
    "FmuInterfaceError",
    "PlantMismatchError",
    "InterfaceVariable",
    "Need",
    "INTERFACE",
    "names",
    "read_model_description",
    "adapter_problems",
    "scenario_problems",
    "check_plant",
    "markdown_table",
]

Kind = Literal["input", "output", "constant", "parameter"]


class PlantMismatchError(FmuInterfaceError):
    """The plant does not fit the scenario: the variables the scenario needs, or the body, do not match."""


# --- the contract ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Need:
    """When a variable is required: ``text`` for the table, ``applies(scenario)`` for the check."""

    text: str
    applies: Callable[[Scenario], bool]


def _earth(sc: Scenario) -> bool:
    return sc.plant.body == "earth"


def _drag(sc: Scenario) -> bool:
    return _earth(sc) and (sc.plant.enable_drag or sc.commissioning.enable_drag)


def _srp(sc: Scenario) -> bool:
    return sc.plant.enable_srp or sc.commissioning.enable_srp


def _third_body(sc: Scenario) -> bool:
    return sc.plant.enable_third_body or sc.commissioning.enable_third_body


def _epoch(sc: Scenario) -> bool:
    """The forces that depend on the epoch: the Sun (SRP, third bodies, Harris-Priester's bulge), the Earth's
    rotation angle (tesseral harmonics); about a small body its rotation and the Sun line."""
    if not _earth(sc):
        return True
    tesseral = sc.plant.gravity_order > 0 or sc.commissioning.gravity_order > 0
    return _srp(sc) or _third_body(sc) or tesseral or (_drag(sc) and sc.plant.density_model == "harris-priester")


ALWAYS = Need("required", lambda sc: True)
OPTIONAL = Need("optional", lambda sc: False)
EARTH = Need('required with plant.body = "earth"', _earth)
SMALL_BODY = Need('required with plant.body = "small-body"', lambda sc: sc.plant.body == "small-body")
DRAG = Need("required when drag is on (plant.enable_drag or commissioning.enable_drag; Earth)", _drag)
SRP = Need("required when SRP is on (plant.enable_srp or commissioning.enable_srp)", _srp)
THIRD_BODY = Need(
    "required when third bodies are on (plant.enable_third_body or commissioning.enable_third_body)", _third_body
)
EPOCH = Need(
    "required when a force depends on the epoch (SRP, third bodies, Harris-Priester, gravity_order > 0); "
    "always about a small body",
    _epoch,
)
SPACE_WEATHER = Need(
    "required when the scenario has [[space_weather]] events or an NRLMSIS truth (plant.atmosphere)",
    lambda sc: bool(sc.space_weather) or sc.plant.atmosphere != "table",
)
ISP = Need("required when spacecraft.isp_s > 0", lambda sc: sc.spacecraft.isp_s > 0.0)

#: Causality and the accepted variabilities of each kind (the first is the one the built-in plants declare).
KINDS: Mapping[str, tuple[str, tuple[str, ...]]] = {
    "input": ("input", ("continuous", "discrete")),
    "output": ("output", ("continuous", "discrete")),
    "constant": ("output", ("constant",)),
    "parameter": ("parameter", ("fixed", "tunable")),
}
#: The modelDescription type names (FMI 3.0, FMI 2.0) of each contract type.
TYPES: Mapping[str, tuple[str, ...]] = {
    "Float64": ("Float64", "Real"),
    "Int32": ("Int32", "Integer"),
    "Boolean": ("Boolean",),
}
#: SI base-unit exponents of the contract's units (the names the built-in plants declare).
UNITS: Mapping[str, Mapping[str, int]] = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m2": {"m": 2},
    "m2/s2": {"m": 2, "s": -2},
    "m3/s2": {"m": 3, "s": -2},
    "kg": {"kg": 1},
    "kg/m3": {"kg": 1, "m": -3},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
}


@dataclass(frozen=True)
class InterfaceVariable:
    """One variable of the plant interface.

    Attributes:
        name: its name (FMI 3.0: an array ``r``; FMI 2.0: scalars ``r[1]``, ``r[2]``, ``r[3]``).
        kind: ``input`` (written every plant step), ``output`` (read every step), ``constant`` (an output
            with variability constant, read once), ``parameter`` (written before every initialisation).
        type: ``Float64``, ``Int32`` or ``Boolean``; size: its number of elements (1 or 3).
        unit: its SI unit (None: dimensionless, or a date); a declared unit must be this one.
        need: when it is required; use: what the loop does with it; absent: what happens without it.
    """

    name: str
    kind: Kind
    type: str
    size: int
    unit: str | None
    need: Need
    use: str
    absent: str

    @property
    def causality(self) -> str:
        return KINDS[self.kind][0]

    @property
    def variabilities(self) -> tuple[str, ...]:
        return KINDS[self.kind][1]


def _v(name, kind, unit, need, use, absent, *, size=1, type="Float64") -> InterfaceVariable:
    return InterfaceVariable(name, kind, type, size, unit, need, use, absent)


_REFUSED = "refused before the run"
_ADAPTER = "refused when the plant is opened (the adapter's output buffer has a fixed layout)"

INTERFACE: tuple[InterfaceVariable, ...] = (
    # inputs, written before every plant step and held over it
    _v(
        "u",
        "input",
        "m/s2",
        ALWAYS,
        "thrust acceleration (inertial frame), held over each plant step",
        _REFUSED,
        size=3,
    ),
    _v(
        "density_scale",
        "input",
        None,
        SPACE_WEATHER,
        "multiplier on the density, set every step from the [[space_weather]] events or the NRLMSIS truth",
        "a scenario with [[space_weather]] or an NRLMSIS truth is refused; otherwise the plant's own density",
    ),
    # outputs, read after every plant step
    _v(
        "r",
        "output",
        "m",
        ALWAYS,
        "truth position (inertial): the sensor, the metrics, the recording",
        _ADAPTER,
        size=3,
    ),
    _v(
        "v",
        "output",
        "m/s",
        ALWAYS,
        "truth velocity (inertial): the sensor, the metrics, the recording",
        _ADAPTER,
        size=3,
    ),
    _v(
        "a_natural",
        "output",
        "m/s2",
        ALWAYS,
        "natural acceleration (no thrust): the metrics' truth projection, the hovering floor",
        _ADAPTER,
        size=3,
    ),
    _v("a_drag", "output", "m/s2", ALWAYS, "drag: the delta-v floor, integral of |a_drag + a_srp|", _ADAPTER, size=3),
    _v("a_srp", "output", "m/s2", ALWAYS, "solar radiation pressure: the delta-v floor", _ADAPTER, size=3),
    _v("altitude", "output", "m", ALWAYS, "altitude over the body (PlantOutputs.altitude, diagnostics)", _ADAPTER),
    _v("density", "output", "kg/m3", ALWAYS, "atmospheric density (PlantOutputs.density, diagnostics)", _ADAPTER),
    _v("mass", "output", "kg", ALWAYS, "spacecraft mass (PlantOutputs.mass, diagnostics)", _ADAPTER),
    _v("delta_v", "output", "m/s", ALWAYS, "integral of |u| dt: the run's delta-v in the metrics", _ADAPTER),
    _v(
        "a_gravity",
        "output",
        "m/s2",
        OPTIONAL,
        "gravity part of a_natural (benchmarks)",
        "PlantOutputs.a_gravity is None",
        size=3,
    ),
    _v(
        "a_third_body",
        "output",
        "m/s2",
        OPTIONAL,
        "Sun and Moon part of a_natural (benchmarks)",
        "PlantOutputs.a_third_body is None",
        size=3,
    ),
    _v("gravity_potential", "output", "m2/s2", OPTIONAL, "gravity potential (benchmarks)", "not read"),
    _v("r_bf", "output", "m", SMALL_BODY, "body-fixed position: the landmark sensor measures it", _REFUSED, size=3),
    _v(
        "sun_direction",
        "output",
        None,
        SMALL_BODY,
        "unit vector to the Sun (inertial): the Sun line of the library, daylight-only fixes",
        _REFUSED,
        size=3,
    ),
    _v("rotation_angle", "output", "rad", SMALL_BODY, "the body's rotation angle at t = 0 (its frame)", _REFUSED),
    _v("sun_distance", "output", "m", SMALL_BODY, "Sun distance: the solar pressure at the body", _REFUSED),
    # constants of the plant's model, read once
    _v(
        "mu",
        "constant",
        "m3/s2",
        SMALL_BODY,
        "GM: about a small body the truth and the a priori GM; at the Earth checked against the flight "
        "software's (relative 1e-6)",
        "Earth: not checked; small body: refused",
    ),
    _v(
        "equatorial_radius",
        "constant",
        "m",
        SMALL_BODY,
        "reference radius of the harmonics (Earth: checked, relative 1e-5)",
        "Earth: not checked; small body: refused",
    ),
    _v("j2", "constant", None, OPTIONAL, "unnormalised J2 (Earth: checked, relative 1e-4)", "not checked"),
    _v(
        "j3",
        "constant",
        None,
        SMALL_BODY,
        "unnormalised J3 (small body: C30 = -j3)",
        "Earth: not read; small body: refused",
    ),
    _v(
        "rotation_rate", "constant", "rad/s", SMALL_BODY, "the body's spin rate", "Earth: not read; small body: refused"
    ),
    _v("c20", "constant", None, SMALL_BODY, "unnormalised C20 of the body (the theory)", _REFUSED),
    _v("c22", "constant", None, SMALL_BODY, "unnormalised C22 of the body (the theory)", _REFUSED),
    # parameters, written before every (re-)initialisation
    _v("r0", "parameter", "m", ALWAYS, "initial position (inertial)", _REFUSED, size=3),
    _v("v0", "parameter", "m/s", ALWAYS, "initial velocity (inertial)", _REFUSED, size=3),
    _v("mass0", "parameter", "kg", ALWAYS, "initial mass, spacecraft.mass_kg", _REFUSED),
    _v(
        "isp",
        "parameter",
        "s",
        ISP,
        "specific impulse, spacecraft.isp_s (0: no mass flow)",
        "the plant's own mass model; refused when isp_s > 0",
    ),
    _v(
        "enable_drag",
        "parameter",
        None,
        DRAG,
        "drag on/off, plant.enable_drag (commissioning.enable_drag)",
        "refused when drag is on",
        type="Boolean",
    ),
    _v("drag_coefficient", "parameter", None, DRAG, "Cd, spacecraft.drag_coefficient", "refused when drag is on"),
    _v("drag_area", "parameter", "m2", DRAG, "drag area, spacecraft.drag_area_m2", "refused when drag is on"),
    _v(
        "density_model",
        "parameter",
        None,
        DRAG,
        "plant.density_model: 1 exponential (Vallado 8-4), 2 Harris-Priester",
        "refused when drag is on",
        type="Int32",
    ),
    _v(
        "gravity_degree",
        "parameter",
        None,
        EARTH,
        "plant.gravity_degree (commissioning.gravity_degree)",
        _REFUSED,
        type="Int32",
    ),
    _v(
        "gravity_order",
        "parameter",
        None,
        EARTH,
        "plant.gravity_order (commissioning.gravity_order)",
        _REFUSED,
        type="Int32",
    ),
    _v(
        "enable_srp",
        "parameter",
        None,
        SRP,
        "SRP on/off, plant.enable_srp (commissioning.enable_srp)",
        "refused when SRP is on",
        type="Boolean",
    ),
    _v(
        "reflectivity_coefficient",
        "parameter",
        None,
        SRP,
        "Cr, spacecraft.reflectivity_coefficient",
        "refused when SRP is on",
    ),
    _v("srp_area", "parameter", "m2", SRP, "SRP area, spacecraft.srp_area_m2", "refused when SRP is on"),
    _v(
        "shadow_model",
        "parameter",
        None,
        OPTIONAL,
        "plant.shadow_model: 1 cylindrical, 2 conical (Earth)",
        "the plant's own shadow model",
        type="Int32",
    ),
    _v(
        "enable_third_body",
        "parameter",
        None,
        THIRD_BODY,
        "Sun and Moon on/off, plant.enable_third_body (commissioning.enable_third_body)",
        "refused when third bodies are on",
        type="Boolean",
    ),
    _v(
        "epoch_jd",
        "parameter",
        None,
        EPOCH,
        "epoch of t = 0, plant.epoch_jd (Julian date)",
        "the plant's own epoch; refused when needed",
    ),
    _v(
        "rtol",
        "parameter",
        None,
        OPTIONAL,
        "integrator relative tolerance, plant.rtol",
        "the plant's own integrator settings",
    ),
    _v(
        "atol",
        "parameter",
        None,
        OPTIONAL,
        "integrator absolute tolerance, plant.atol",
        "the plant's own integrator settings",
    ),
    _v(
        "gravity_model",
        "parameter",
        None,
        OPTIONAL,
        "small body: 0 = the polyhedron's field, set when the body is read",
        "the plant's own gravity model",
        type="Int32",
    ),
)

_BY_NAME = {var.name: var for var in INTERFACE}


def names(kind: Kind, need: Need | None = None) -> dict[str, int]:
    """Name -> size of the contract's variables of a kind (and need), in the table's order."""
    return {v.name: v.size for v in INTERFACE if v.kind == kind and (need is None or v.need is need)}


def read_model_description(path: str | Path, *, shown_as: str | Path | None = None):
    """fmpy's model description of a plant, after the consistency check (the contract's variables watched
    for FMI 2.0 aliases): :func:`cosim.world.model_description.read_model_description`."""
    return _read(path, shown_as=shown_as, watched=_BY_NAME)


# --- the checks ------------------------------------------------------------------------------------------
def _unit_problem(var: InterfaceVariable, slot: Slot, unit_definitions: Mapping[str, object]) -> str | None:
    """A declared unit must be the contract's: by name, or by its SI definition (exponents, factor 1, offset 0)."""
    if var.unit is None or slot.unit is None or slot.unit == var.unit:
        return None
    base = unit_definitions.get(slot.unit)
    if base is not None:
        exponents = {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(base, k)}
        if exponents == dict(UNITS[var.unit]) and base.factor == 1.0 and base.offset == 0.0:  # type: ignore[attr-defined]
            return None
        detail = f" ({base.factor:g} x {exponents})"  # type: ignore[attr-defined]
    else:
        detail = ""
    return f"'{var.name}' has the unit '{slot.unit}'{detail}; the loop reads and writes '{var.unit}' (SI)"


def _variable_problems(var: InterfaceVariable, slot: Slot, unit_definitions: Mapping[str, object]) -> list[str]:
    if slot.causality != var.causality:
        return [f"'{var.name}' has causality '{slot.causality}', expected '{var.causality}'"]
    problems = []
    if slot.type not in TYPES[var.type] or slot.size != var.size:
        problems.append(f"'{var.name}' is {slot.type}[{slot.size}], expected {var.type}[{var.size}]")
    if slot.variability not in var.variabilities:
        expected = " or ".join(f"'{v}'" for v in var.variabilities)
        problems.append(f"'{var.name}' has variability '{slot.variability}', expected {expected}")
    unit = _unit_problem(var, slot, unit_definitions)
    if unit:
        problems.append(unit)
    if var.kind == "constant" and slot.start is None:
        problems.append(f"'{var.name}' is a constant without a start value")
    return problems


def adapter_problems(slots: Mapping[str, Slot], unit_definitions: Mapping[str, object] | None = None) -> list[str]:
    """What stops the adapter from driving the plant at all: the always-required inputs and outputs missing
    or mismatched, and any present contract input or output that does not fit (scenario-independent)."""
    problems = []
    for var in INTERFACE:
        if var.kind not in ("input", "output"):
            continue
        slot = slots.get(var.name)
        if slot is None:
            if var.need is ALWAYS:
                problems.append(f"missing {var.kind} '{var.name}' ({var.size} element(s))")
            continue
        problems += _variable_problems(var, slot, unit_definitions or {})
    return problems


def scenario_problems(slots: Mapping[str, Slot], sc: Scenario, unit_definitions: Mapping[str, object]) -> list[str]:
    """What the scenario needs of the plant and the plant does not have or has otherwise (every problem)."""
    problems, missing = [], collections.defaultdict(list)
    for var in INTERFACE:
        slot = slots.get(var.name)
        if slot is None:
            if var.need.applies(sc):
                missing[var.need.text].append(var.name)
            continue
        problems += _variable_problems(var, slot, unit_definitions)
    problems = [f"missing {', '.join(missed)}: {text}" for text, missed in missing.items()] + problems
    if sc.plant.body == "earth":
        problems += _earth_constant_problems(slots)
    return problems


def _earth_constant_problems(slots: Mapping[str, Slot]) -> list[str]:
    """An Earth plant's declared constants are the Earth's the flight software knows (its prior and theory):
    a GM off by 1e-6 of itself is already 9e-6 m/s^2 at 250 km, a fifth of the drag the loop identifies."""
    from controllers.kernel.units import EARTH

    wrong = []
    for name, expected, tolerance in (
        ("mu", EARTH.mu, 1e-6),
        ("equatorial_radius", EARTH.equatorial_radius, 1e-5),
        ("j2", EARTH.j2, 1e-4),
    ):
        slot = slots.get(name)
        if slot is None or slot.start is None:
            continue
        try:
            value = float(slot.start)
        except ValueError:
            continue
        if not math.isclose(value, expected, rel_tol=tolerance):
            wrong.append(f"{name} = {value:.7g} (the Earth's: {expected:.10g}, to {tolerance:g} relative)")
    if not wrong:
        return []
    return ['not an Earth plant, which plant.body = "earth" needs: ' + ", ".join(wrong)]


def check_plant(path: str | Path, sc: Scenario) -> None:
    """Refuse a plant that does not fit the scenario, before anything is built, compiled or written.

    Reads only the modelDescription.xml (no binary is loaded). Raises :class:`PlantMismatchError` naming the
    plant, the scenario and every problem, or :class:`FmuInterfaceError` for an unreadable or inconsistent
    model description.
    """
    path = Path(path).resolve()
    md = read_model_description(path)
    if md.coSimulation is None:
        raise PlantMismatchError(f"plant {path}: {md.modelName} has no Co-Simulation interface")
    slots = resolve_slots(md)
    units = {unit.name: unit.baseUnit for unit in md.unitDefinitions if unit.baseUnit is not None}
    problems = scenario_problems(slots, sc, units)
    if problems:
        raise PlantMismatchError(
            f"plant {path} ({md.modelName}, FMI {md.fmiVersion}) does not fit scenario {sc.name} "
            f'(plant.body = "{sc.plant.body}", {sc.source}):\n'
            + "\n".join(f"  - {p}" for p in problems)
            + "\n  (docs/plant-interface.md lists what a plant must expose)"
        )


# --- the table of docs/plant-interface.md ----------------------------------------------------------------
def markdown_table(variables: Iterable[InterfaceVariable] = INTERFACE) -> str:
    """The contract as the Markdown table of docs/plant-interface.md."""
    lines = [
        "| name | causality | variability | type | unit | required | what the loop does with it | when absent |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for v in variables:
        kind = f"{v.type}[{v.size}]" if v.size > 1 else v.type
        variability = " or ".join(v.variabilities)
        cells = (f"`{v.name}`", v.causality, variability, kind, v.unit or "-", v.need.text, v.use, v.absent)
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_table())
