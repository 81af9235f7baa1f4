"""Loading a scenario file: a shipped name or a path, and the scenario it ``extends``.

A file may start with ``extends = "vleo-250km"`` (a shipped scenario) or ``extends = "base.toml"`` (a path,
relative to the file; a name with a suffix is a path, as for a campaign's ``base``). It then states only
what differs: its tables are merged into the base's key by key, and a value it gives, an array included,
replaces the base's whole (``[[space_weather]]`` rows replace the base's rows). A key cannot be unset, only
given another value. The base may extend another file in turn; a cycle is refused. The loaded
:class:`~cosim.config.scenario.Scenario` is the resolved one, so ``to_toml()`` writes every key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.config.fields import ScenarioError
from cosim.config.scenario import Scenario, parse_scenario
from cosim.config.tomlfile import TomlFileError, read_toml

__all__ = ["SCENARIO_DIR", "shipped_scenarios", "load_scenario", "resolve_document"]

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario names and their files."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (e.g. ``"vleo-250km"``) or a TOML file by path (its ``extends``
    resolved)."""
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
    bases: list[Path] = []
    data = resolve_document(path, bases=bases)
    try:
        return parse_scenario(data, source=source)
    except ScenarioError as exc:
        if bases:  # a key the file does not give comes from its base: say where to look
            chain = " extends ".join(str(p) for p in bases)
            exc.add_note(f"{path.name} extends {chain}: a key the file does not give comes from there")
        raise


def resolve_document(path: Path, chain: tuple[Path, ...] = (), bases: list[Path] | None = None) -> dict[str, Any]:
    """The file's document with its ``extends`` chain merged in (the file's own keys win); ``bases``, when
    given, receives the files extended, nearest first."""
    path = path.resolve()
    source = str(path)
    if path in chain:
        cycle = " -> ".join(p.name for p in (*chain, path))
        raise ScenarioError(str(chain[-1]), [f"extends: a cycle ({cycle})"])
    try:
        data, _ = read_toml(path)
    except TomlFileError as exc:
        raise ScenarioError(source, [str(exc)]) from None
    if not data:
        raise ScenarioError(source, ["the file holds no table: an empty scenario would silently run the defaults"])
    if "extends" not in data:
        return data
    base = _base_path(data.pop("extends"), path)
    if bases is not None:
        bases.append(base.resolve())
    return merge_documents(resolve_document(base, (*chain, path), bases), data)


def merge_documents(base: dict[str, Any], child: dict[str, Any]) -> dict[str, Any]:
    """``child`` over ``base``: a table key by key, anything else (an array, an array of tables) whole."""
    out = dict(base)
    for name, value in child.items():
        if isinstance(value, dict) and isinstance(base.get(name), dict):
            out[name] = {**base[name], **value}
        else:
            out[name] = value
    return out


def _base_path(value: Any, path: Path) -> Path:
    """The file ``extends = value`` names in ``path``: a shipped scenario, or a path relative to the file."""
    shipped = shipped_scenarios()
    if not isinstance(value, str) or not value:
        raise ScenarioError(
            str(path), [f"extends: {value!r} must be a shipped scenario's name ({', '.join(shipped)}) or a TOML path"]
        )
    where = Path(value)
    if not where.suffix:
        if value in shipped:
            return shipped[value]
        raise ScenarioError(
            str(path),
            [
                f"extends: {value!r} is not a shipped scenario ({', '.join(shipped)}); a file is named by its path "
                "with the .toml suffix"
            ],
        )
    if not where.is_absolute():
        where = path.parent / where
    if not where.is_file():
        raise ScenarioError(str(path), [f"extends: {value!r}: no such scenario file ({where})"])
    return where
