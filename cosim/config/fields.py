"""The scenario schema's one declaration of a key: its default, unit, bounds and description.

Every key of a scenario table is a dataclass field declared with :func:`key`. The validation
(:mod:`cosim.config.validation`), ``orbit-cosim keys`` and docs/scenario-keys.md (:mod:`cosim.config.keys`)
all read the same field metadata, so a key's documentation cannot drift from what is checked.

A key carries its unit in its name (``altitude_km``, ``max_thrust_n``, ``interval_s``); :func:`unit_of` reads
it from there, and a key whose name has no unit suffix declares one (``unit="-"`` when dimensionless).
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any, Literal, get_args, get_origin

__all__ = [
    "ScenarioError",
    "key",
    "unit_of",
    "bounds_of",
    "MIN_ALTITUDE_KM",
    "MAX_ALTITUDE_KM",
    "MAX_DRAG_ALTITUDE_KM",
    "MAX_DURATION_H",
    "MAX_COMMISSIONING_SAMPLES",
    "MIN_ISP_S",
]

MIN_ALTITUDE_KM = 100.0
MAX_ALTITUDE_KM = 100_000.0  # beyond this the Moon's pull, which the library does not model, dominates
MAX_DRAG_ALTITUDE_KM = 1000.0  # the top of the density tables (Vallado Table 8-4, Harris-Priester)
MAX_DURATION_H = 2000.0
MAX_COMMISSIONING_SAMPLES = 2_000_000
MIN_ISP_S = 10.0

# A key's name ends in its unit (longest suffix first: _m_s2 before _m_s before _s).
_UNIT_SUFFIXES = (
    ("_m_s2", "m/s^2"),
    ("_m_s", "m/s"),
    ("_m2", "m^2"),
    ("_km", "km"),
    ("_kg", "kg"),
    ("_deg", "deg"),
    ("_jd", "d (Julian date)"),
    ("_m", "m"),
    ("_n", "N"),
    ("_s", "s"),
    ("_h", "h"),
)


class ScenarioError(ValueError):
    """A scenario file (or override) is malformed. The message lists every problem found."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  {source}: {p}" for p in self.problems)
        super().__init__(f"invalid scenario {source} ({len(self.problems)} problem(s)):\n{lines}")


def key(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    doc: str = "",
    unit: str | None = None,
    bounds: str | None = None,
    factory: Any = None,
) -> Any:
    """A schema field: default, inclusive bounds [lo, hi] (lo exclusive if lo_open), a description, and the
    unit where the name does not end in one. ``bounds`` describes a constraint the type does not say (a
    pattern, a list of names); numbers and words have theirs from ``lo``/``hi`` and the type."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "doc": doc, "unit": unit, "bounds": bounds}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def unit_of(f: dataclasses.Field, hint: Any) -> str | None:
    """The key's unit: declared, read from the end of its name, or none ("-") for a word, a switch or a text;
    None for a number that has neither (a schema bug, which tests/test_scenario_keys.py catches)."""
    if f.metadata.get("unit") is not None:
        return str(f.metadata["unit"])
    named = next((unit for suffix, unit in _UNIT_SUFFIXES if f.name.endswith(suffix)), None)
    return named if named is not None or _numeric(hint) else "-"


def bounds_of(f: dataclasses.Field, hint: Any) -> str:
    """The key's admissible values as text: an interval, the allowed words, or the declared constraint."""
    parts = []
    if f.metadata.get("bounds"):
        parts.append(str(f.metadata["bounds"]))
    words = _literals(hint)
    if words:
        parts.append(" | ".join(f'"{w}"' for w in words))
    if _numeric(hint):
        lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
        left = "(-inf" if lo is None else f"{'(' if f.metadata.get('lo_open') else '['}{_number(lo)}"
        right = "inf)" if hi is None else f"{_number(hi)}]"
        parts.append(f"{left}, {right}")
    if hint is bool:
        parts.append("true | false")
    if _optional(hint):
        parts.append("or not given")
    return "; ".join(parts) or "any text"


def _number(value: float) -> str:
    """A bound as written in a file: 4294967294, 2400000.5, 1e-10."""
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(float(value))


def _literals(hint: Any) -> tuple[Any, ...]:
    if get_origin(hint) is Literal:
        return get_args(hint)
    return tuple(w for a in get_args(hint) for w in _literals(a))


def _numeric(hint: Any) -> bool:
    if hint in (int, float):
        return True
    return any(_numeric(a) for a in get_args(hint) if a is not Ellipsis and get_origin(a) is not Literal)


def _optional(hint: Any) -> bool:
    return type(None) in get_args(hint)
