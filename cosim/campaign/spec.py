"""Campaign files: loading, validation and the deterministic expansion into runs.

A campaign file is TOML with a ``[campaign]`` table, an optional ``[base]`` table of scenario overrides, any
number of ``[[grid]]`` tables and of ``[[dispersion]]`` tables (docs/campaigns.md has the format). Like a
scenario, a campaign file is validated in one round: every problem, each naming the key and the file's full
path, is reported in one :class:`CampaignError`. The expansion validates every run's effective scenario
through :meth:`Scenario.replace` before anything is submitted.

The expansion is deterministic: grid points (the ``[[grid]]`` tables crossed, in file order, the keys of one
table zipped), times the seeds; run ``i``'s dispersion draws come from ``numpy.random.default_rng((campaign
seed, i))``, in the order of the ``[[dispersion]]`` tables.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np

from cosim.config import Scenario, ScenarioError, load_scenario, shipped_scenarios
from cosim.config.tomlfile import TomlFileError, read_toml

__all__ = [
    "CampaignError",
    "Campaign",
    "Grid",
    "Dispersion",
    "RunSpec",
    "load_campaign",
    "parse_campaign",
    "expand",
    "shipped_campaigns",
    "CAMPAIGN_DIR",
    "MODES",
]

CAMPAIGN_DIR = Path(__file__).resolve().parent.parent / "campaigns"
MODES = ("adaptive", "fixed")
DISTRIBUTIONS = ("normal", "uniform", "log-uniform")
MAX_RUNS = 1_000_000
_MAX_REDRAWS = 1000  # a truncated normal is drawn again until it falls within its bounds
_ELEMENT = re.compile(r"^(?P<base>[A-Za-z_][A-Za-z0-9_.]*?)\[(?P<index>\d+)\](?:\.(?P<rest>[A-Za-z_][A-Za-z0-9_]*))?$")

_CAMPAIGN_KEYS = {
    "name": "short identifier; names the campaign folder",
    "description": "what the campaign measures",
    "base": "base scenario: a shipped name or a TOML path (relative to the campaign file)",
    "modes": '"both", or a list of "adaptive" and "fixed"',
    "seeds": "scenario seeds: a count N (seeds 1..N) or a list of seeds",
    "seed": "campaign seed of the dispersion draws",
    "record": "write each run's Rerun recording (default false)",
    "record_failures": "record a failed or lost run again, to keep its recording (default true)",
    "run_timeout_s": "wall-clock budget of one run [s]; a run over it is stopped and recorded failed (default 1800)",
    "share_commissioning": "compute the commissioning once per group of runs with the same inputs (default false)",
}
_DISPERSION_KEYS = ("key", "distribution", "mean", "sigma", "min", "max", "relative")
_TOP = ("campaign", "base", "grid", "dispersion")
# A real epoch is dispersed over a range of UTC times: [[dispersion]] key = "scenario.epoch", distribution =
# "uniform", min and max ISO 8601 UTC strings; each draw is a whole hour in [min, max] (a list is a [[grid]]).
EPOCH_KEY = "scenario.epoch"


class CampaignError(ScenarioError):
    """A campaign file is malformed, or one of its runs is not a valid scenario. Lists every problem."""

    def __init__(self, source: str, problems: list[str]):
        super().__init__(source, problems)
        lines = "\n".join(f"  {source}: {p}" for p in self.problems)
        self.args = (f"invalid campaign {source} ({len(self.problems)} problem(s)):\n{lines}",)

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Grid:
    """One ``[[grid]]`` table: its keys are set together (zipped), point by point."""

    values: dict[str, tuple[Any, ...]]

    def __len__(self) -> int:
        return len(next(iter(self.values.values()))) if self.values else 0

    def point(self, i: int) -> dict[str, Any]:
        return {k: v[i] for k, v in self.values.items()}


@dataclass(frozen=True)
class Dispersion:
    """One ``[[dispersion]]`` table: a random draw of a numeric key (or an element of a vector key)."""

    key: str
    distribution: str
    mean: float = 0.0
    sigma: float = 0.0
    min: float = -math.inf
    max: float = math.inf
    relative: bool = False  # the draw multiplies the run's value before the dispersion

    def draw(self, rng: np.random.Generator) -> float:
        if self.key == EPOCH_KEY:  # min and max are POSIX times [s]; the draw is rounded to the whole hour
            return 3600.0 * round(float(rng.uniform(self.min, self.max)) / 3600.0)
        if self.distribution == "uniform":
            return float(rng.uniform(self.min, self.max))
        if self.distribution == "log-uniform":
            return float(math.exp(rng.uniform(math.log(self.min), math.log(self.max))))
        for _ in range(_MAX_REDRAWS):  # normal, truncated to [min, max] by drawing again
            x = float(rng.normal(self.mean, self.sigma))
            if self.min <= x <= self.max:
                return x
        return float(np.clip(self.mean, self.min, self.max))  # unreachable in practice: bounds checked at load


@dataclass(frozen=True)
class Campaign:
    name: str
    source: str
    base_name: str
    base: Scenario  # the base scenario with the [base] overrides applied
    base_overrides: dict[str, Any]
    modes: tuple[str, ...]
    seeds: tuple[int, ...]
    seed: int
    grids: tuple[Grid, ...] = ()
    dispersions: tuple[Dispersion, ...] = ()
    record: bool = False
    record_failures: bool = True
    run_timeout_s: float = 1800.0
    share_commissioning: bool = False  # the runs with equal commissioning inputs share one commissioning task
    description: str = ""
    text: str = ""  # the file's text, kept in the campaign folder

    @property
    def mode_arg(self) -> str:
        """The ``--mode`` of ``orbit-cosim run`` that flies these modes."""
        return "both" if set(self.modes) == set(MODES) else self.modes[0]

    @property
    def grid_keys(self) -> tuple[str, ...]:
        return tuple(k for g in self.grids for k in g.values)

    @property
    def dispersed_keys(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(d.key for d in self.dispersions))


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: its effective scenario and what was varied to get it."""

    index: int
    run_id: str
    grid_point: int
    grid_label: str
    seed: int
    params: dict[str, Any]  # every varied key (grid, dispersions) -> its value in this run
    scenario_toml: str
    modes: tuple[str, ...] = field(default=MODES)


# --- loading ----------------------------------------------------------------------------------------
def shipped_campaigns() -> dict[str, Path]:
    return {p.stem: p for p in sorted(CAMPAIGN_DIR.glob("*.toml"))}


def load_campaign(name_or_path: str | Path) -> Campaign:
    """Load a shipped campaign by name (``noise-robustness``) or a campaign file by path, validated."""
    path = Path(name_or_path)
    shipped = shipped_campaigns()
    if not path.suffix and str(name_or_path) in shipped:
        path = shipped[str(name_or_path)]
    if path.exists() and not path.is_file():
        raise CampaignError(str(path.resolve()), ["not a regular file (a directory, a FIFO or a device)"])
    if not path.is_file():
        raise CampaignError(
            str(name_or_path), [f"no such campaign file or shipped campaign (shipped: {', '.join(shipped) or 'none'})"]
        )
    source = str(path.resolve())
    try:
        data, text = read_toml(path)  # size, encoding, line length and nesting checked as for a scenario
    except TomlFileError as exc:
        raise CampaignError(source, [str(exc)]) from None
    return parse_campaign(data, source=source, text=text)


def _suggest(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.6)
    return f" (did you mean {', '.join(close)}?)" if close else ""


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"sensor": {"sigma_position_m": 1}}`` (TOML dotted keys) and ``{"sensor.sigma_position_m": 1}``
    (quoted keys) both give ``{"sensor.sigma_position_m": 1}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, f"{path}."))
        else:
            out[path] = value
    return out


def _scenario_paths(doc: Mapping[str, Any]) -> dict[str, Any]:
    """Every dotted key of a scenario document, with its value (vectors also by element)."""
    paths: dict[str, Any] = {}
    for table, values in doc.items():
        if table == "space_weather_indices":  # replaced whole (a study's own table), never by element
            paths[table] = values
            continue
        if table == "space_weather":
            paths["space_weather"] = values
            for i, event in enumerate(values):
                for k, v in event.items():
                    paths[f"space_weather[{i}].{k}"] = v
            continue
        for k, v in values.items():
            paths[f"{table}.{k}"] = v
            if isinstance(v, list):
                for i, element in enumerate(v):
                    paths[f"{table}.{k}[{i}]"] = element
    return paths


def _known_keys(base: Scenario) -> tuple[dict[str, Any], list[str]]:
    """The base's paths, and every settable key (including the optional ones the base leaves unset)."""
    paths = _scenario_paths(base.to_dict())
    settable = list(paths)
    for table, cls in get_type_hints(Scenario).items():
        if table in ("space_weather", "space_weather_indices", "source") or not dataclasses.is_dataclass(cls):
            continue
        settable += [f"{table}.{f.name}" for f in dataclasses.fields(cls)]
    return paths, list(dict.fromkeys(settable))


def _check_path(path: str, paths: Mapping[str, Any], settable: Sequence[str], where: str, problems: list[str]) -> bool:
    """A scenario key a campaign may vary: a ``table.key``, a vector element ``table.key[i]`` or an event's
    ``space_weather[i].key``, present in the base scenario."""
    if path in paths or (path in settable and "[" not in path):
        return True
    problems.append(f"{where}: {path!r} is not a key of the base scenario{_suggest(path, list(paths))}")
    return False


def parse_campaign(data: Mapping[str, Any], *, source: str = "<dict>", text: str = "") -> Campaign:
    """Build and validate a :class:`Campaign` from a parsed TOML document (every problem in one round)."""
    problems: list[str] = []
    for key in data:
        if key not in _TOP:
            problems.append(f"{key}: unknown table{_suggest(key, _TOP)} (tables: {', '.join(_TOP)})")
    info = data.get("campaign", {})
    if not isinstance(info, dict):
        problems.append("campaign: expected a table [campaign]")
        info = {}
    for key in info:
        if key not in _CAMPAIGN_KEYS:
            problems.append(f"campaign.{key}: unknown key{_suggest(key, list(_CAMPAIGN_KEYS))}")

    name = info.get("name", Path(source).stem if source.endswith(".toml") else "campaign")
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", name):
        problems.append(f"campaign.name: {name!r} must be 1-64 letters, digits, '.', '_' or '-' (it names a folder)")
        name = "campaign"
    description = info.get("description", "")
    if not isinstance(description, str):
        problems.append("campaign.description: expected a string")
        description = ""

    modes_value = info.get("modes", "both")
    modes: tuple[str, ...] = MODES
    if modes_value == "both":
        modes = MODES
    elif isinstance(modes_value, list) and modes_value and all(m in MODES for m in modes_value):
        modes = tuple(m for m in MODES if m in modes_value)
    else:
        problems.append(f'campaign.modes: {modes_value!r} must be "both" or a list of "adaptive" and "fixed"')

    seeds_value = info.get("seeds", 1)
    seeds: tuple[int, ...] = (1,)
    if isinstance(seeds_value, int) and not isinstance(seeds_value, bool) and 1 <= seeds_value <= MAX_RUNS:
        seeds = tuple(range(1, seeds_value + 1))
    elif (
        isinstance(seeds_value, list)
        and seeds_value
        and all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= 2**32 - 2 for s in seeds_value)
        and len(set(seeds_value)) == len(seeds_value)
    ):
        seeds = tuple(seeds_value)
    else:
        problems.append(f"campaign.seeds: {seeds_value!r} must be a count >= 1 or a list of distinct seeds >= 0")

    seed = info.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        problems.append(f"campaign.seed: {seed!r} must be an integer >= 0")
        seed = 0
    flags = {}
    for flag, default in (("record", False), ("record_failures", True), ("share_commissioning", False)):
        flags[flag] = info.get(flag, default)
        if not isinstance(flags[flag], bool):
            problems.append(f"campaign.{flag}: expected true or false, got {flags[flag]!r}")
            flags[flag] = default

    # The base scenario: a shipped name, or a path relative to the campaign file.
    base_name = info.get("base")
    base: Scenario | None = None
    if not isinstance(base_name, str) or not base_name:
        problems.append(
            f"campaign.base: required: a shipped scenario ({', '.join(shipped_scenarios())}) or a TOML path"
        )
        base_name = ""
    else:
        where = Path(base_name)
        if where.suffix and not where.is_absolute() and source.endswith(".toml"):
            where = Path(source).parent / where
        try:
            base = load_scenario(where if where.suffix else base_name)
        except ScenarioError as exc:
            problems += [f"campaign.base: {exc.source}: {p}" for p in exc.problems]

    overrides_table = data.get("base", {})
    overrides: dict[str, Any] = {}
    if not isinstance(overrides_table, dict):
        problems.append("base: expected a table of scenario overrides")
    else:
        overrides = _flatten(overrides_table)
    if base is not None and overrides:
        try:
            base = base.replace(_assign(base.to_dict(), overrides))
        except ScenarioError as exc:
            problems += [f"base.{p}" for p in exc.problems]
            base = None
        except _PathError as exc:
            problems.append(f"base: {exc}")
            base = None

    paths: dict[str, Any] = {}
    settable: list[str] = []
    if base is not None:
        paths, settable = _known_keys(base)

    grids = _parse_grids(data.get("grid", []), paths, settable, base is not None, problems)
    dispersions = _parse_dispersions(data.get("dispersion", []), paths, settable, base is not None, problems)
    varied = [k for g in grids for k in g.values] + [d.key for d in dispersions]
    for key in sorted({k for k in varied if varied.count(k) > 1}):
        problems.append(f"{key}: varied twice (by two grids, a grid and a dispersion, or two dispersions)")
    n_runs = math.prod(len(g) for g in grids) * len(seeds)
    if n_runs > MAX_RUNS:
        problems.append(f"the campaign expands to {n_runs} runs, more than {MAX_RUNS}")
    if problems or base is None:
        raise CampaignError(source, problems or ["campaign.base: the base scenario could not be loaded"])
    timeout = info.get("run_timeout_s", 1800.0)
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout < math.inf:
        problems.append(f"campaign.run_timeout_s: {timeout!r} must be a positive number of seconds")
        timeout = 1800.0
    return Campaign(
        name=name,
        source=source,
        base_name=base_name,
        base=base,
        base_overrides=overrides,
        modes=modes,
        seeds=seeds,
        seed=seed,
        grids=tuple(grids),
        dispersions=tuple(dispersions),
        record=flags["record"],
        record_failures=flags["record_failures"],
        run_timeout_s=float(timeout),
        share_commissioning=flags["share_commissioning"],
        description=description,
        text=text,
    )


def _parse_grids(value: Any, paths, settable, check: bool, problems: list[str]) -> list[Grid]:
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        problems.append("grid: expected an array of tables [[grid]]")
        return []
    grids = []
    for i, table in enumerate(value):
        where = f"grid[{i}]"
        flat = _flatten(table)
        if not flat:
            problems.append(f"{where}: empty grid (give one or more keys, each with a list of values)")
            continue
        values: dict[str, tuple[Any, ...]] = {}
        for key, v in flat.items():
            if check and not _check_path(key, paths, settable, f"{where}.{key}", problems):
                continue
            if not isinstance(v, list) or not v:
                problems.append(f"{where}.{key}: expected a non-empty list of values, got {v!r}")
                continue
            values[key] = tuple(v)
        lengths = {len(v) for v in values.values()}
        if len(lengths) > 1:
            sizes = ", ".join(f"{k}: {len(v)}" for k, v in values.items())
            problems.append(f"{where}: the keys of one grid are zipped and need as many values each ({sizes})")
        elif values:
            grids.append(Grid(values))
    return grids


def _number(table: Mapping[str, Any], key: str, where: str, problems: list[str]) -> float | None:
    if key not in table:
        return None
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        problems.append(f"{where}.{key}: expected a finite number, got {v!r}")
        return None
    return float(v)


def _parse_dispersions(value: Any, paths, settable, check: bool, problems: list[str]) -> list[Dispersion]:
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        problems.append("dispersion: expected an array of tables [[dispersion]]")
        return []
    out = []
    for i, table in enumerate(value):
        where = f"dispersion[{i}]"
        before = len(problems)
        for k in table:
            if k not in _DISPERSION_KEYS:
                problems.append(f"{where}.{k}: unknown key{_suggest(k, _DISPERSION_KEYS)}")
        key = table.get("key")
        if key == EPOCH_KEY:
            epoch = _epoch_dispersion(table, where, problems)
            if epoch is not None and len(problems) == before:
                out.append(epoch)
            continue
        if not isinstance(key, str):
            problems.append(f"{where}.key: required: the scenario key to disperse, e.g. 'spacecraft.mass_kg'")
        elif check and _check_path(key, paths, settable, f"{where}.key", problems):
            base_value = paths.get(key)
            if isinstance(base_value, bool) or not isinstance(base_value, (int, float)):
                problems.append(f"{where}.key: {key!r} is not a numeric key (its value is {base_value!r})")
        kind = table.get("distribution")
        if kind not in DISTRIBUTIONS:
            problems.append(f"{where}.distribution: {kind!r} is not one of {', '.join(map(repr, DISTRIBUTIONS))}")
        lo, hi = _number(table, "min", where, problems), _number(table, "max", where, problems)
        mean, sigma = _number(table, "mean", where, problems), _number(table, "sigma", where, problems)
        relative = table.get("relative", False)
        if not isinstance(relative, bool):
            problems.append(f"{where}.relative: expected true or false, got {relative!r}")
        if kind in ("uniform", "log-uniform"):
            if lo is None or hi is None:
                problems.append(f"{where}: a {kind} dispersion needs min and max")
            elif lo > hi:
                problems.append(f"{where}: min ({lo:g}) is above max ({hi:g})")
            elif kind == "log-uniform" and lo <= 0.0:
                problems.append(f"{where}.min: a log-uniform dispersion needs min > 0, got {lo:g}")
            for k in ("mean", "sigma"):
                if k in table:
                    problems.append(f"{where}.{k}: not a parameter of a {kind} dispersion (min, max)")
        elif kind == "normal":
            if sigma is None:
                problems.append(f"{where}.sigma: required for a normal dispersion")
            elif sigma < 0.0:
                problems.append(f"{where}.sigma: {sigma:g} is negative")
            if mean is None:
                problems.append(f"{where}.mean: required for a normal dispersion (1.0 for a relative one)")
            if lo is not None and hi is not None and lo > hi:
                problems.append(f"{where}: min ({lo:g}) is above max ({hi:g})")
            elif mean is not None and sigma is not None and sigma >= 0:
                a = -math.inf if lo is None else lo
                b = math.inf if hi is None else hi
                if sigma == 0.0 and not a <= mean <= b:
                    problems.append(f"{where}: the mean {mean:g} is outside [min, max] with sigma 0")
                elif sigma > 0.0 and _normal_mass(mean, sigma, a, b) < 1e-3:
                    problems.append(f"{where}: [min, max] holds less than 0.1 % of the normal distribution")
        if len(problems) == before:
            out.append(
                Dispersion(
                    key=str(key),
                    distribution=str(kind),
                    mean=mean if mean is not None else 0.0,
                    sigma=sigma if sigma is not None else 0.0,
                    min=lo if lo is not None else -math.inf,
                    max=hi if hi is not None else math.inf,
                    relative=bool(relative),
                )
            )
    return out


def _epoch_dispersion(table: Mapping[str, Any], where: str, problems: list[str]) -> Dispersion | None:
    """scenario.epoch drawn uniformly between two UTC times (ISO strings), to the whole hour."""
    from cosim.world.space_weather import parse_epoch

    if table.get("distribution") != "uniform":
        problems.append(f'{where}.distribution: {EPOCH_KEY} is dispersed "uniform" between min and max (UTC times)')
    extra = [k for k in table if k not in ("key", "distribution", "min", "max")]
    problems += [f"{where}.{k}: not a parameter of an epoch dispersion (min, max)" for k in extra]
    bounds = []
    for k in ("min", "max"):
        value = table.get(k)
        try:
            bounds.append(parse_epoch(value).timestamp() if isinstance(value, str) else None)
        except ValueError as exc:
            problems.append(f"{where}.{k}: {exc}")
            bounds.append(None)
        if not isinstance(value, str):
            problems.append(f'{where}.{k}: required: a UTC time such as "2024-01-01T00:00:00Z"')
    lo, hi = bounds
    if lo is None or hi is None:
        return None
    if lo > hi:
        problems.append(f"{where}: min ({table['min']}) is after max ({table['max']})")
        return None
    return Dispersion(key=EPOCH_KEY, distribution="uniform", min=lo, max=hi)


def _normal_mass(mean: float, sigma: float, a: float, b: float) -> float:
    cdf = lambda x: 0.5 * (1.0 + math.erf((x - mean) / (sigma * math.sqrt(2.0))))
    return cdf(b) - cdf(a)


# --- expansion --------------------------------------------------------------------------------------
class _PathError(ValueError):
    pass


def _assign(doc: dict[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """Turn campaign keys (``table.key``, ``table.key[i]``, ``space_weather[i].key``) into the overrides
    :meth:`Scenario.replace` takes (a vector or the event array is replaced whole, with the element set)."""
    overrides: dict[str, Any] = {}
    for path, value in values.items():
        m = _ELEMENT.match(path)
        if m is None:
            overrides[path] = value
            continue
        base, index, rest = m["base"], int(m["index"]), m["rest"]
        if base == "space_weather" and rest:
            events = overrides.setdefault("space_weather", [dict(e) for e in doc.get("space_weather", [])])
            if index >= len(events):
                raise _PathError(f"{path}: the base scenario has {len(events)} space_weather event(s)")
            events[index][rest] = value
        elif rest is None and "." in base:
            table, key = base.split(".", 1)
            current = overrides.get(base, doc.get(table, {}).get(key))
            if not isinstance(current, list) or index >= len(current):
                raise _PathError(f"{path}: {base} is not a vector with an element {index}")
            vector = list(current)
            vector[index] = value
            overrides[base] = vector
        else:
            raise _PathError(f"{path}: not a table.key, table.key[i] or space_weather[i].key path")
    return overrides


def _label(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={_fmt(v)}" for k, v in point.items()) or "base"


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else json.dumps(v) if not isinstance(v, str) else v


def _iso(posix_s: float) -> str:
    from datetime import datetime, timezone

    return datetime.fromtimestamp(posix_s, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def expand(campaign: Campaign) -> list[RunSpec]:
    """Every run of the campaign, validated through :meth:`Scenario.replace` (all problems in one round)."""
    base_doc = campaign.base.to_dict()
    base_paths = _scenario_paths(base_doc)
    points = [
        {k: v for g, i in zip(campaign.grids, combo, strict=True) for k, v in g.point(i).items()}
        for combo in itertools.product(*(range(len(g)) for g in campaign.grids))
    ]
    runs: list[RunSpec] = []
    problems: list[str] = []
    index = 0
    for gp, point in enumerate(points):
        point_sc = campaign.base
        if point:
            try:
                point_sc = campaign.base.replace(_assign(base_doc, point))
            except (ScenarioError, _PathError) as exc:
                found = exc.problems if isinstance(exc, ScenarioError) else [str(exc)]
                problems += [f"grid point {gp} ({_label(point)}): {p}" for p in found]
                index += len(campaign.seeds)
                continue
        point_doc = point_sc.to_dict()
        point_paths = _scenario_paths(point_doc)
        for seed in campaign.seeds:
            rng = np.random.default_rng((campaign.seed, index))
            values: dict[str, Any] = dict(point)
            for d in campaign.dispersions:
                x = d.draw(rng)
                current = point_paths.get(d.key, base_paths.get(d.key))
                values[d.key] = float(current) * x if d.relative and current is not None else x
                if d.key == EPOCH_KEY:
                    values[d.key] = _iso(x)
            changes = {**_assign(point_doc, {k: v for k, v in values.items() if k not in point}), "scenario.seed": seed}
            try:
                sc = point_sc.replace(changes)
            except (ScenarioError, _PathError) as exc:
                found = exc.problems if isinstance(exc, ScenarioError) else [str(exc)]
                drawn = ", ".join(
                    f"{k} = {v}" if isinstance(v, str) else f"{k} = {v:.6g}"
                    for k, v in values.items()
                    if k not in point
                )
                problems += [f"run {index} (seed {seed}{'; ' + drawn if drawn else ''}): {p}" for p in found]
                index += 1
                continue
            toml = sc.to_toml()
            digest = hashlib.sha256(json.dumps([sc.to_dict(), list(campaign.modes)], sort_keys=True).encode())
            runs.append(
                RunSpec(
                    index=index,
                    run_id=f"{index:05d}-{digest.hexdigest()[:8]}",
                    grid_point=gp,
                    grid_label=_label(point),
                    seed=seed,
                    params=values,
                    scenario_toml=toml,
                    modes=campaign.modes,
                )
            )
            index += 1
    if problems:
        raise CampaignError(campaign.source, problems)
    return runs
