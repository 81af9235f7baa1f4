"""The validated scenario: :class:`Scenario`, built from a parsed TOML document by :func:`parse_scenario`
(each key's type and bounds, then the cross-field checks, every problem of a file in one
:class:`~cosim.config.fields.ScenarioError`), and its validated variants (:meth:`Scenario.replace`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, get_type_hints

from cosim.config.checks import cross_checks
from cosim.config.document import ARRAY_TABLES, SECTIONS, ScenarioTables
from cosim.config.fields import ScenarioError
from cosim.config.values import build_section

__all__ = ["Scenario", "parse_scenario"]


@dataclass(frozen=True)
class Scenario(ScenarioTables):
    """A scenario that passed validation (its tables: :class:`~cosim.config.document.ScenarioTables`)."""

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
            if path in ARRAY_TABLES:
                doc[path] = value
            elif table not in SECTIONS or table in ARRAY_TABLES or not key or "." in key:
                problems.append(f"{path}: not a table.key path of the scenario (tables: {', '.join(SECTIONS)})")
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


def parse_scenario(data: dict, source: str = "<dict>") -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML document."""
    problems: list[str] = []
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key == "extends":
            problems.append("extends: resolved when a scenario file is loaded (load_scenario), not in a document")
            continue
        if key not in SECTIONS:
            problems.append(f"{key}: unknown table (tables: {', '.join(SECTIONS)})")
            continue
        if key in ARRAY_TABLES:
            if not isinstance(value, list):
                problems.append(f"{key}: expected an array of tables [[{key}]]")
                continue
            rows = [build_section(ARRAY_TABLES[key], f"{key}[{i}]", t, problems) for i, t in enumerate(value)]
            kwargs[key] = tuple(e for e in rows if e is not None)
            continue
        cls = get_type_hints(Scenario)[key]
        section = build_section(cls, key, value, problems)
        if section is not None:
            kwargs[key] = section
    sc = Scenario(**kwargs, source=source)
    sc = _apply_epoch(sc, data.get("plant"), problems)
    # Cross-field checks run even when some keys are wrong, so that every problem comes in one round; a
    # check whose first key lies in a table that already has a problem is dropped (it would judge defaults).
    broken = {p.split(":", 1)[0].split(".", 1)[0].split("[", 1)[0] for p in problems}
    cross: list[str] = []
    defaults = {name: Scenario().__getattribute__(name) for name in broken if name in SECTIONS}
    cross_checks(dataclasses.replace(sc, **defaults), cross)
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
