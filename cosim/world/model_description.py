"""Reading a plant FMU's modelDescription.xml: a consistency check first, then fmpy's reader.

fmpy reads many inconsistent model descriptions without complaint (an FMI 2.0 alias between ``r[1]`` and
``r[2]``) and fails on others with its own exception (``KeyError: 7`` for a model structure that names a
missing value reference). :func:`model_description_problems` names what is wrong instead, every problem at once,
and :func:`resolve_slots` maps the variables to the adapter's slots (FMI 2.0 ``x[1..3]`` become one 3-slot).
"""

from __future__ import annotations

import collections
import re
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

__all__ = ["FmuInterfaceError", "Slot", "resolve_slots", "model_description_problems", "read_model_description"]


class FmuInterfaceError(ValueError):
    """The FMU lacks variables the loop needs, has them with the wrong causality, type or size, or has an
    inconsistent model description."""


@dataclass(frozen=True)
class Slot:
    """One model variable resolved to value references (3 scalars in FMI 2.0, one array in 3.0)."""

    name: str
    type: str
    causality: str
    value_references: tuple[int, ...]
    size: int
    variability: str = "continuous"
    unit: str | None = None
    start: str | None = None


def _unit_of(var) -> str | None:
    unit = getattr(var, "unit", None)
    declared = getattr(var, "declaredType", None)
    return unit if unit is not None else getattr(declared, "unit", None)


def resolve_slots(model_description) -> dict[str, Slot]:
    """Map base names to slots (fmpy's model description); FMI 2.0 ``x[1..3]`` scalars become one slot."""
    slots: dict[str, Slot] = {}
    groups: dict[str, list] = collections.defaultdict(list)
    for var in model_description.modelVariables:
        if "[" in var.name and var.name.endswith("]"):
            base, index = var.name[:-1].split("[", 1)
            groups[base].append((int(index), var))
            continue
        size = 1
        for dim in var.dimensions:
            size *= int(dim.start)
        slots[var.name] = Slot(
            var.name,
            var.type,
            var.causality,
            (var.valueReference,),
            size,
            var.variability,
            _unit_of(var),
            var.start,
        )
    for base, items in groups.items():
        items.sort(key=lambda item: item[0])
        first = items[0][1]
        refs = tuple(var.valueReference for _, var in items)
        slots[base] = Slot(base, first.type, first.causality, refs, len(items), first.variability, _unit_of(first))
    return slots


_ARRAY_ELEMENT = re.compile(r"^(.+)\[(\d+)\]$")
_FMI3_STRUCTURE = ("Output", "ContinuousStateDerivative", "ClockedState", "InitialUnknown", "EventIndicator")


def _integer(text: str | None) -> int | None:
    try:
        return int(text) if text is not None else None
    except ValueError:
        return None


def model_description_problems(xml: bytes, watched: Iterable[str] = ()) -> list[str]:
    """What is inconsistent in a modelDescription.xml (FMI 2.0 or 3.0), as sentences; [] if nothing.

    Checked: the XML parses; every variable has a name and an integer value reference, names are unique,
    value references are unique (FMI 3.0) or, for the ``watched`` variables, not shared (FMI 2.0 aliases);
    every reference of the model structure (FMI 3.0 value references, FMI 2.0 indices, dependencies) and of
    an FMI 3.0 ``<Dimension valueReference=...>`` names an existing variable; dimension starts are positive
    integers; FMI 2.0 arrays ``x[1]``, ``x[2]`` ... have every index from 1 and one causality and type.
    """
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as exc:
        return [f"it is not well-formed XML ({exc})"]
    if root.tag != "fmiModelDescription":
        return [f"its root element is <{root.tag}>, not <fmiModelDescription>"]
    version = root.get("fmiVersion", "")
    if not version.startswith(("2.", "3.")):
        return [f"fmiVersion is {version!r}: the plant adapter reads FMI 2.0 and 3.0"]
    variables_node = root.find("ModelVariables")
    if variables_node is None:
        return ["it has no <ModelVariables>"]
    variables = list(variables_node)
    problems: list[str] = []
    seen_names: dict[str, int] = {}
    # FMI 3.0 value references are unique; FMI 2.0 allows aliases (one reference and type, several names),
    # which the watched variables (the loop's) must not be: r[1] and r[2] sharing a value would be one number.
    watched = set(watched)
    by_reference: dict[tuple[str, int], list[str]] = collections.defaultdict(list)
    for position, var in enumerate(variables, start=1):
        name = var.get("name")
        reference = _integer(var.get("valueReference"))
        if not name:
            problems.append(f"variable #{position} has no name")
            continue
        if name in seen_names:
            problems.append(f"the name '{name}' is used by variables #{seen_names[name]} and #{position}")
        seen_names.setdefault(name, position)
        if reference is None:
            problems.append(f"'{name}' has no integer valueReference (got {var.get('valueReference')!r})")
            continue
        type_name = next((child.tag for child in var), "?") if version.startswith("2") else ""
        by_reference[(type_name, reference)].append(name)
    for (_, reference), owners in by_reference.items():
        bases = {_base_name(n) for n in owners}
        if len(owners) > 1 and (version.startswith("3") or bases & watched):
            problems.append(f"value reference {reference} is given to {', '.join(owners)}")
    by_vr = {ref: var for var in variables if (ref := _integer(var.get("valueReference"))) is not None}
    if version.startswith("3"):
        problems += _fmi3_structure_problems(root, variables, by_vr)
    elif version.startswith("2"):
        problems += _fmi2_structure_problems(root, variables)
    return problems


def _base_name(name: str) -> str:
    match = _ARRAY_ELEMENT.match(name)
    return match.group(1) if match else name


_FMI3_INTEGERS = ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


def _fmi3_structure_problems(root, variables, by_vr: Mapping[int, ElementTree.Element]) -> list[str]:
    problems = []
    for var in variables:
        for dim in var.findall("Dimension"):
            start, reference = dim.get("start"), dim.get("valueReference")
            if start is not None:
                if (_integer(start) or 0) < 1:
                    problems.append(f"'{var.get('name')}' has <Dimension start={start!r}>: not a positive integer")
            elif reference is None:
                problems.append(f"'{var.get('name')}' has a <Dimension> with neither start nor valueReference")
            else:
                target = by_vr.get(_integer(reference))  # type: ignore[arg-type]
                if target is None or target.tag not in _FMI3_INTEGERS or target.get("start") is None:
                    what = "no variable" if target is None else f"'{target.get('name')}', not an integer with a start"
                    problems.append(
                        f"'{var.get('name')}' has <Dimension valueReference=\"{reference}\">, which names {what}"
                    )
    structure = root.find("ModelStructure")
    for element in structure if structure is not None else ():
        if element.tag not in _FMI3_STRUCTURE:
            continue
        reference = _integer(element.get("valueReference"))
        if reference not in by_vr:
            entry = f'<{element.tag} valueReference="{element.get("valueReference")}">'
            problems.append(f"{entry} in <ModelStructure> names no variable")
        for dependency in (element.get("dependencies") or "").split():
            if _integer(dependency) not in by_vr:
                problems.append(f"<{element.tag}> depends on value reference {dependency}, which names no variable")
    return problems


def _fmi2_structure_problems(root, variables) -> list[str]:
    problems = []
    count = len(variables)
    structure = root.find("ModelStructure")
    for group in structure if structure is not None else ():
        for unknown in group:
            index = _integer(unknown.get("index"))
            if index is None or not 1 <= index <= count:
                problems.append(
                    f'<{group.tag}><Unknown index="{unknown.get("index")}"> in <ModelStructure>: there are '
                    f"{count} variables (indices 1 ... {count})"
                )
            for dependency in (unknown.get("dependencies") or "").split():
                if not 1 <= (_integer(dependency) or 0) <= count:
                    entry = f'<Unknown index="{unknown.get("index")}">'
                    problems.append(f"{entry} depends on index {dependency}: no such variable")
    arrays: dict[str, list[tuple[int, str, str]]] = collections.defaultdict(list)
    for var in variables:
        match = _ARRAY_ELEMENT.match(var.get("name") or "")
        if match:
            kind = next((child.tag for child in var), "?")
            arrays[match.group(1)].append((int(match.group(2)), var.get("causality", "local"), kind))
    for base, elements in arrays.items():
        indices = sorted(index for index, _, _ in elements)
        if indices != list(range(1, len(indices) + 1)):
            problems.append(f"the array '{base}' has the elements {indices}, not 1 ... {len(indices)}")
        if len({(c, k) for _, c, k in elements}) > 1:
            problems.append(f"the elements of '{base}' differ in causality or type")
    return problems


def _xml_of(path: Path) -> bytes:
    if path.is_dir():
        return (path / "modelDescription.xml").read_bytes()
    with zipfile.ZipFile(path) as archive:
        return archive.read("modelDescription.xml")


def read_model_description(path: str | Path, *, shown_as: str | Path | None = None, watched: Iterable[str] = ()):
    """fmpy's model description of an FMU (archive or unpacked folder), after the consistency check.

    ``shown_as`` is the path the messages name (the archive a folder was unpacked from); ``watched`` the
    variables that must not be FMI 2.0 aliases of each other (:func:`model_description_problems`).

    Raises:
        FileNotFoundError: nothing at ``path``.
        FmuInterfaceError: not an FMU, no modelDescription.xml, or an inconsistent one (every problem named).
    """
    from fmpy import read_model_description as fmpy_read

    path = Path(path).resolve()
    shown = Path(shown_as) if shown_as is not None else path
    if not path.exists():
        raise FileNotFoundError(f"no FMU at {shown}")
    try:
        xml = _xml_of(path)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise FmuInterfaceError(f"{shown} is not an FMU (not a readable zip archive: {exc})") from None
    except KeyError:
        raise FmuInterfaceError(f"{shown} is not an FMU: it has no modelDescription.xml") from None
    problems = model_description_problems(xml, watched)
    if problems:
        raise FmuInterfaceError(
            f"the modelDescription.xml of {shown} cannot be used:\n" + "\n".join(f"  - {p}" for p in problems)
        )
    try:
        return fmpy_read(str(path))
    except Exception as exc:  # fmpy raises plain exceptions (KeyError, lxml errors) for what it cannot read
        raise FmuInterfaceError(
            f"cannot read the modelDescription.xml of {shown}: {type(exc).__name__}: {exc}"
        ) from exc
