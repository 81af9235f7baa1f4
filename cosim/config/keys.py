"""The scenario keys as a reader sees them: ``orbit-cosim keys [TABLE]`` and docs/scenario-keys.md.

Both are made here from the schema (:mod:`cosim.config.fields`, the tables' field declarations), so that
what is documented is what is validated. Regenerate the page after a schema change::

    python -m cosim.config.keys --write

(tests/test_scenario_keys.py fails while the committed page differs from the schema's).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from cosim.config.document import ARRAY_TABLES, ScenarioTables, toml_value
from cosim.config.fields import bounds_of, unit_of

__all__ = ["KeyRow", "UnknownTableError", "table_names", "key_rows", "format_keys", "markdown", "DOC_PATH", "main"]

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "scenario-keys.md"


class UnknownTableError(ValueError):
    """``orbit-cosim keys TABLE`` names no table of the scenario."""


@dataclass(frozen=True)
class KeyRow:
    """One key of a table, as listed: everything the schema says of it."""

    table: str
    name: str
    type: str
    default: str
    unit: str
    bounds: str
    description: str


def _table_classes() -> dict[str, type]:
    hints = get_type_hints(ScenarioTables)
    return {
        f.name: ARRAY_TABLES.get(f.name) or hints[f.name]
        for f in dataclasses.fields(ScenarioTables)
        if f.name != "source"
    }


def table_names() -> tuple[str, ...]:
    """The scenario's tables, in the order a file has them."""
    return tuple(_table_classes())


def table_doc(table: str) -> str:
    """What the table is for: its class docstring, on one line."""
    doc = inspect.cleandoc(_table_classes()[table].__dict__.get("__doc__") or "")
    return " ".join(doc.split())


def key_rows(table: str | None = None) -> list[KeyRow]:
    """Every key of one table (or of all), as the schema declares it."""
    classes = _table_classes()
    if table is not None and table not in classes:
        raise UnknownTableError(f"keys: no table {table!r} in a scenario (tables: {', '.join(classes)})")
    rows = []
    for name, cls in classes.items():
        if table is not None and name != table:
            continue
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            rows.append(
                KeyRow(
                    table=name,
                    name=f.name,
                    type=_type_name(hints[f.name]),
                    default=_default(f),
                    unit=unit_of(f, hints[f.name]) or "?",
                    bounds=bounds_of(f, hints[f.name]),
                    description=str(f.metadata.get("doc", "")),
                )
            )
    return rows


def _type_name(hint: Any) -> str:
    origin, args = get_origin(hint), get_args(hint)
    if hint is bool:
        return "boolean"
    if hint is int:
        return "integer"
    if hint is float:
        return "number"
    if hint is str:
        return "text"
    if origin is Literal:
        return "word"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}"
        inner = {_type_name(a) for a in args}
        return f"array of {len(args)} {inner.pop()}s" if len(inner) == 1 else "array"
    named = [_type_name(a) for a in args if a is not type(None)]
    return " or ".join(dict.fromkeys(named))


def _default(f: dataclasses.Field) -> str:
    if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
        return "required"
    value = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[operator]
    if value is None:
        return "not given"
    return toml_value(list(_plain(value)) if isinstance(value, tuple) else value)


def _plain(value: tuple) -> list:
    return [list(_plain(v)) if isinstance(v, tuple) else v for v in value]


def format_keys(table: str | None = None) -> str:
    """The keys as text for a terminal: a table's heading and purpose, then each key with its type,
    default, unit and bounds, and its description below."""
    rows = key_rows(table)
    lines: list[str] = []
    for name in dict.fromkeys(r.table for r in rows):
        lines += ["", _heading(name), *_wrap(table_doc(name), "  ")]
        for r in (r for r in rows if r.table == name):
            unit = "" if r.unit == "-" else f" [{r.unit}]"
            lines.append(f"  {r.name} ({r.type}{unit}) = {r.default}; {r.bounds}")
            lines += _wrap(r.description, "      ")
    return "\n".join(lines).lstrip("\n")


def _heading(table: str) -> str:
    return f"[[{table}]]" if table in ARRAY_TABLES else f"[{table}]"


def _wrap(text: str, indent: str, width: int = 110) -> list[str]:
    lines, line = [], ""
    for word in text.split():
        if line and len(indent) + len(line) + 1 + len(word) > width:
            lines.append(indent + line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    return [*lines, indent + line] if line else lines


def markdown() -> str:
    """docs/scenario-keys.md: every table, and every key with its type, default, unit, bounds, description."""
    names = table_names()
    out = [
        "# Scenario keys",
        "",
        "<!-- Generated from the schema (cosim/config/*_tables.py) by `python -m cosim.config.keys --write`; "
        "do not edit. -->",
        "",
        "Every key a scenario file may set, table by table, as `orbit-cosim keys [TABLE]` lists them. A key "
        "carries its unit in its name (`altitude_km`, `interval_s`); the unit column says it once more, `-` for "
        "a dimensionless key. Bounds are intervals (`(0, 10]`: above 0, at most 10) or the allowed words; "
        '"not given" is a key left out (its default then comes from the description).',
        "",
        'A file may start with `extends = "vleo-250km"` (a shipped scenario, or a path relative to the file) '
        "and state only what differs: its tables are merged into the base's key by key, and an array it gives "
        "replaces the base's (cosim/config/loading.py).",
        "",
        "Tables: " + ", ".join(f"[`{n}`](#{n})" for n in names) + ".",
    ]
    for name in names:
        out += ["", f"## {name}", "", f"`{_heading(name)}`: {table_doc(name)}", ""]
        out += ["| key | type | default | unit | bounds | description |", "|---|---|---|---|---|---|"]
        for r in key_rows(name):
            default = r.default if r.default in ("not given", "required") else f"`{r.default}`"
            cells = [f"`{r.name}`", r.type, default, r.unit, r.bounds, r.description]
            out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m cosim.config.keys [--write | --check]``: print, write or check docs/scenario-keys.md."""
    parser = argparse.ArgumentParser(prog="python -m cosim.config.keys", description=main.__doc__)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--write", action="store_true", help=f"write {DOC_PATH.name} (docs/)")
    group.add_argument("--check", action="store_true", help=f"exit 1 when {DOC_PATH.name} differs from the schema")
    args = parser.parse_args(argv)
    text = markdown()
    if args.write:
        DOC_PATH.write_text(text, encoding="utf-8")
        print(f"wrote {DOC_PATH}")
    elif args.check:
        same = DOC_PATH.is_file() and DOC_PATH.read_text(encoding="utf-8") == text
        print(f"{DOC_PATH}: {'up to date' if same else 'differs from the schema: python -m cosim.config.keys --write'}")
        return 0 if same else 1
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
