"""Validation of one table of a scenario document: each value against its key's type hint and bounds,
every problem collected under its key path (``orbit.altitude_km: 80.0 is below the minimum 100``)."""

from __future__ import annotations

import dataclasses
import datetime
import math
from typing import Any, Literal, get_args, get_origin, get_type_hints

__all__ = ["check_value", "build_section"]


def check_value(path: str, value: Any, hint: Any, meta: dict, problems: list[str]) -> Any:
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
            return check_value(path, value, literals[0], meta, problems)
        number = next(a for a in args if a in (int, float))
        return check_value(path, value, number, meta, problems)
    if origin is not None and type(None) in args:  # Optional[X]
        inner = next(a for a in args if a is not type(None))
        return check_value(path, value, inner, meta, problems)
    if origin is tuple:
        if not isinstance(value, list):
            problems.append(f"{path}: expected an array, got {type(value).__name__} {value!r}")
            return None
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(check_value(f"{path}[{i}]", v, args[0], meta, problems) for i, v in enumerate(value))
        if len(value) != len(args):
            problems.append(f"{path}: expected {len(args)} elements, got {len(value)}")
            return None
        return tuple(
            check_value(f"{path}[{i}]", v, a, meta, problems) for i, (v, a) in enumerate(zip(value, args, strict=True))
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


def build_section(cls: type, name: str, table: Any, problems: list[str]) -> Any:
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
        checked = check_value(path, value, hints[key], dict(known[key].metadata), problems)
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
