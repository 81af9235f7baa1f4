"""A campaign's results: one Parquet part file per finished run, read back as a dataset, and the summary.

``results/<run_id>.parquet`` holds one row per mode of the run: every varied parameter (a column named by
its scenario key), every :class:`~cosim.outputs.metrics.ModeMetrics` field, ``status`` (``ok``, ``failed`` or
``lost-station``, ``not-judged``: the run ended before arrival, ``infeasible``: refused before flight, with its
reason in ``error``), ``error``, ``run_wall_time_s`` and ``worker``. A part file is written to a temporary name
and renamed, so an interrupted campaign never leaves a half-written one, and a finished run is never lost.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import secrets
import textwrap
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np

from cosim.outputs.metrics import TIMING_KEYS, ModeMetrics

__all__ = [
    "ROW_COLUMNS",
    "METRIC_COLUMNS",
    "VOLATILE_COLUMNS",
    "STATUSES",
    "schema",
    "write_part",
    "read_results",
    "robustness_table",
    "format_markdown_table",
    "write_figures",
]

STATUSES = ("ok", "failed", "lost-station", "not-judged", "infeasible")
# The run's own columns, before the parameters and the metrics.
ROW_COLUMNS: dict[str, str] = {
    "run_id": "string",
    "run_index": "int64",
    "grid_point": "int64",
    "grid_label": "string",
    "seed": "int64",
    "mode": "string",
    "status": "string",
    "error": "string",
    "run_wall_time_s": "float64",
    "worker": "string",
    "attempt_note": "string",
    "run_folder": "string",
}
_HINTS = get_type_hints(ModeMetrics)
_KINDS: dict[Any, str] = {bool: "bool", bool | None: "bool", int: "int64", float: "float64", str: "string"}
METRIC_COLUMNS: dict[str, str] = {
    f.name: _KINDS.get(_HINTS[f.name], "string") for f in dataclasses.fields(ModeMetrics) if f.name != "mode"
}
# What differs between two runs of the same inputs: timings, memory, and where the run went.
# What legitimately differs between two executions of the same run: where and how long it ran, and the
# metrics that are wall-clock or memory measurements (cosim.outputs.metrics.TIMING_KEYS, defined once there).
VOLATILE_COLUMNS = ("run_wall_time_s", "worker", "attempt_note", "run_folder", *sorted(TIMING_KEYS))


def param_types(params: Iterable[Mapping[str, Any]]) -> dict[str, str]:
    """A column type per varied key: ``float64`` when every value is a number, else ``string`` (JSON)."""
    types: dict[str, str] = {}
    for p in params:
        for k, v in p.items():
            numeric = isinstance(v, (int, float)) and not isinstance(v, bool)
            types[k] = "float64" if numeric and types.get(k, "float64") == "float64" else "string"
    return types


def schema(param_columns: Mapping[str, str]):
    import pyarrow as pa

    kinds = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_()}
    columns = {**ROW_COLUMNS, **dict(param_columns), **METRIC_COLUMNS}
    return pa.schema([(k, kinds[v]) for k, v in columns.items()])


def _cell(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == "string":
        return value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    if kind == "float64":
        return float(value)
    if kind == "int64":
        return int(value)
    return bool(value)


def write_part(results_dir: Path, run_id: str, rows: Sequence[Mapping[str, Any]], param_columns: Mapping[str, str]):
    """Write one run's rows atomically to ``results/<run_id>.parquet``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    kinds = {**ROW_COLUMNS, **dict(param_columns), **METRIC_COLUMNS}
    table = pa.Table.from_pylist(
        [{k: _cell(row.get(k), kind) for k, kind in kinds.items()} for row in rows], schema=schema(param_columns)
    )
    results_dir.mkdir(parents=True, exist_ok=True)
    final = results_dir / f"{run_id}.parquet"
    tmp = results_dir / f".{run_id}.{os.getpid()}-{secrets.token_hex(3)}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, final)
    return final


def read_results(results_dir: Path, run_ids: Iterable[str] | None = None):
    """The finished runs' rows as one pyarrow Table (only ``run_ids`` when given: a part file from an earlier
    version of the campaign file is not one of its runs), sorted by run index and mode."""
    import pyarrow as pa
    import pyarrow.dataset as ds

    files = sorted(Path(results_dir).glob("*.parquet")) if Path(results_dir).is_dir() else []
    if run_ids is not None:
        wanted = set(run_ids)
        files = [f for f in files if f.stem in wanted]
    if not files:
        return None
    table = ds.dataset([str(f) for f in files], format="parquet").to_table()
    if table.num_rows == 0:
        return table
    order = pa.compute.sort_indices(table, sort_keys=[("run_index", "ascending"), ("mode", "ascending")])
    return table.take(order)


# --- the summary ------------------------------------------------------------------------------------
def _pct(x: np.ndarray, q: float) -> float:
    x = x[np.isfinite(x)]
    return float(np.percentile(x, q)) if x.size else math.nan


def robustness_table(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per grid point and mode, over the feasible draws (an infeasible one is not flown): runs, success rate (the
    run completed: no exception, no dead worker), station-kept rate, median and p95 of the mean position error
    after the arrival and of the delta-v ratio after it (over the runs that completed), and the infeasible
    draws set apart."""
    groups: dict[tuple[int, str], list[Mapping[str, Any]]] = {}
    apart: dict[tuple[int, str], int] = {}
    for r in rows:
        if r["status"] == "infeasible":
            key = (int(r["grid_point"]), str(r["mode"]))
            apart[key] = apart.get(key, 0) + 1
            continue
        groups.setdefault((int(r["grid_point"]), str(r["mode"])), []).append(r)
    out = []
    for (gp, mode), rs in sorted(groups.items()):
        done = [r for r in rs if r["status"] not in ("failed", "not-judged")]
        err = np.array([_f(r["mean_position_error_after_approach_m"]) for r in done], dtype=float)
        dvr = np.array([_f(r["delta_v_ratio_after_approach"]) for r in done], dtype=float)
        nav = np.array([_f(r["rms_navigation_position_error_m"]) for r in done], dtype=float)
        out.append(
            {
                "grid_point": gp,
                "grid_label": rs[0]["grid_label"],
                "mode": mode,
                "runs": len(rs),
                "infeasible": apart.get((gp, mode), 0),
                "success_rate": sum(r["status"] != "failed" for r in rs) / len(rs),
                "station_kept_rate": sum(r["station_kept"] is True for r in rs) / len(rs),
                "error_median_m": _pct(err, 50),
                "error_p95_m": _pct(err, 95),
                "delta_v_ratio_median": _pct(dvr, 50),
                "delta_v_ratio_p95": _pct(dvr, 95),
                "navigation_error_median_m": _pct(nav, 50),
            }
        )
    return out


def _f(v: Any) -> float:
    return math.nan if v is None else float(v)


def format_markdown_table(table: Sequence[Mapping[str, Any]]) -> str:
    head = (
        "| grid point | mode | feasible runs | infeasible | success | station kept | error median [m] | error p95 [m] "
        "| Δv ratio median | Δv ratio p95 | nav. error median [m] |\n"
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    lines = [head]
    for t in table:
        lines.append(
            f"| {t['grid_label']} | {t['mode']} | {t['runs']} | {t['infeasible']} | {100 * t['success_rate']:.0f} % "
            f"| {100 * t['station_kept_rate']:.0f} % | {t['error_median_m']:.3g} | {t['error_p95_m']:.3g} "
            f"| {t['delta_v_ratio_median']:.4f} | {t['delta_v_ratio_p95']:.4f} | {t['navigation_error_median_m']:.3g} |"
        )
    return "\n".join(lines)


_METRICS_PLOTTED = (
    ("mean_position_error_after_approach_m", "mean position error after the approach [m]", "error"),
    ("delta_v_ratio_after_approach", "delta-v / its lower bound after the approach [-]", "delta_v_ratio"),
)
# The project's goals for the default study (README, "Results"), drawn as lines so that a reader sees how far
# each run is from them: a mean error after the approach of at most 2 m, at most 5 % over the delta-v bound.
GOALS = {
    "mean_position_error_after_approach_m": (2.0, "goal: 2 m"),
    "delta_v_ratio_after_approach": (1.05, "goal: 1.05"),
}
_COLOURS = {"adaptive": "tab:blue", "fixed": "tab:orange", "navigation-only": "tab:green"}
# Names a reader knows, for the keys the shipped campaigns vary; others get their key and the unit of its suffix.
_KEY_LABELS = {
    "sensor.sigma_position_m": "GNSS position noise sigma_r [m]",
    "sensor.sigma_velocity_m_s": "GNSS velocity noise sigma_v [m/s]",
    "spacecraft.drag_coefficient": "drag coefficient Cd [-]",
    "spacecraft.drag_area_m2": "drag area [m^2]",
    "spacecraft.mass_kg": "mass [kg]",
    "spacecraft.max_thrust_n": "thrust bound [N]",
    "scenario.epoch": "epoch (UTC)",
    "control.effort_weight": "NMPC effort weight [-]",
}
_UNITS = (("_m_s2", "m/s^2"), ("_m_s", "m/s"), ("_m2", "m^2"), ("_km", "km"), ("_kg", "kg"), ("_deg", "deg"),
          ("_mn", "mN"), ("_n", "N"), ("_h", "h"), ("_s", "s"), ("_m", "m"))  # fmt: skip


def key_label(key: str) -> str:
    """A varied key as an axis label with its unit: ``GNSS position noise sigma_r [m]``,
    ``orbit.initial_offset_rtn_m[0]`` -> ``initial offset, radial [m]``."""
    if key in _KEY_LABELS:
        return _KEY_LABELS[key]
    base, _, index = key.partition("[")
    if base == "orbit.initial_offset_rtn_m" and index[:1] in "012":
        return f"initial offset, {('radial', 'along-track', 'cross-track')[int(index[0])]} [m]"
    if base.startswith("space_weather") and base.endswith("density_scale"):
        return "density scale [-]"
    name = base.rpartition(".")[2]
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return f"{key.replace(suffix, '', 1)} [{unit}]"
    return key


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in key)


def _zipped(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> dict[str, list[str]]:
    """The grid keys that vary together (a zipped grid): the first key -> the others that follow it."""

    def signature(key: str) -> frozenset:
        points: dict[Any, set[int]] = {}
        for r in rows:
            points.setdefault(json_key(r.get(key)), set()).add(int(r["grid_point"]))
        return frozenset(frozenset(v) for v in points.values())

    groups: dict[frozenset, list[str]] = {}
    for key in keys:
        groups.setdefault(signature(key), []).append(key)
    return {group[0]: group[1:] for group in groups.values()}


def json_key(value: Any) -> Any:
    return json.dumps(value, sort_keys=True) if isinstance(value, (list, dict)) else value


def _goal(ax, metric: str) -> None:
    if metric in GOALS:
        value, label = GOALS[metric]
        ax.axhline(value, color="tab:red", ls="--", lw=1.0, label=label)
    if metric.startswith("delta_v_ratio"):
        ax.axhline(1.0, color="black", lw=0.8, label="lower bound")


def write_figures(
    folder: Path, rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str], dispersed_keys: Sequence[str]
) -> list[Path]:
    """PNG figures, each titled with the campaign and the question, with units, the runs behind each point
    and the goals: each metric against each numeric grid key (median per mode, p5-p95 band; a zipped key is
    named on the axis, not drawn again), each metric per value of a categorical grid key, and scatter plots
    of the metrics against each dispersed parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    campaign = Path(folder).name
    written = _acquisition_figure(folder, rows)
    done = [r for r in rows if r["status"] not in ("failed", "infeasible")]
    modes = sorted({str(r["mode"]) for r in done})
    numeric = [k for k in grid_keys if any(isinstance(r.get(k), (int, float)) for r in done)]
    for key, followers in _zipped(done, numeric).items():
        xs = sorted({r[key] for r in done if isinstance(r.get(key), (int, float)) and r.get(key) is not None})
        if len(xs) < 2:
            continue
        for metric, label, stem in _METRICS_PLOTTED:
            fig, ax = plt.subplots(figsize=(7.2, 4.6))
            counts = set()
            for mode in modes:
                med, lo, hi = [], [], []
                for x in xs:
                    v = np.array([_f(r[metric]) for r in done if r["mode"] == mode and r[key] == x], dtype=float)
                    counts.add(int(np.isfinite(v).sum()))
                    med.append(_pct(v, 50))
                    lo.append(_pct(v, 5))
                    hi.append(_pct(v, 95))
                c = _COLOURS.get(mode)
                ax.plot(xs, med, "o-", color=c, label=f"{mode}: median")
                ax.fill_between(xs, lo, hi, color=c, alpha=0.2, label=f"{mode}: p5-p95")
            _goal(ax, metric)
            if min(xs) > 0 and max(xs) / min(xs) >= 10:
                ax.set_xscale("log")
            along = "".join(f"\n(with {key_label(f)} set with it)" for f in followers)
            ax.set_xlabel(key_label(key) + along)
            ax.set_ylabel(label)
            n = f"n = {min(counts)} runs per point" if len(counts) == 1 else f"n = {min(counts)}-{max(counts)} runs"
            question = f"{campaign}: {label.split(' [')[0]} against {key_label(key).split(' [')[0]}"
            ax.set_title(textwrap.fill(question, 80) + f"\n({n} and mode)", fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            written.append(_save(fig, folder / f"{stem}_vs_{_safe(key)}.png"))
    for key in grid_keys:
        labels = sorted({r[key] for r in rows if isinstance(r.get(key), str)})
        if labels:
            fig = _per_value_figure(plt, rows, key, labels, modes, campaign)
            written.append(_save(fig, folder / f"per_{_safe(key)}.png"))
    for key in dispersed_keys:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
        for ax, (metric, label, _) in zip(axes, _METRICS_PLOTTED, strict=True):
            for mode in modes:
                pts = [(r[key], _f(r[metric]), bool(r["station_kept"])) for r in done
                       if r["mode"] == mode and r.get(key) is not None]  # fmt: skip
                kept = [(x, y) for x, y, ok in pts if ok]
                lost = [(x, y) for x, y, ok in pts if not ok]
                for group, marker, suffix in ((kept, "o", ""), (lost, "x", ", station not kept")):
                    if group:
                        x, y = zip(*group, strict=True)
                        ax.scatter(x, y, s=14, alpha=0.7, color=_COLOURS.get(mode), marker=marker,
                                   label=f"{mode}{suffix} (n = {len(group)})")  # fmt: skip
            _goal(ax, metric)
            ax.set_xlabel(key_label(key))
            ax.set_ylabel(label)
            ax.set_title(f"{label.split(' [')[0]}", fontsize=10)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        axes[0].set_yscale("log")
        fig.suptitle(f"{campaign}: the station keeping against the dispersed {key_label(key)} (one point per run)",
                     fontsize=11)  # fmt: skip
        written.append(_save(fig, folder / f"scatter_{_safe(key)}.png"))
    return written


_OFFSET_KEYS = tuple(f"orbit.initial_offset_rtn_m[{i}]" for i in range(3))


def _acquisition_figure(folder: Path, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """``acquisition.png`` where the initial offset is dispersed: per mode, the arrival on station against what
    the offset costs, its impulsive minimum in Hill's frame (``approach_impulsive_minimum_m_s``: an along-track
    offset of kilometres costs nothing, 150 m of radial offset 0.35 m/s), coloured by the thrust bound (kept,
    lost, not judged by marker); the whole run's delta-v above the drag floor against the same, with the line
    where it equals that minimum (below it, drag did some of the approach's work);
    the infeasible draws apart (refused before flight, at their minimum where it is known) and the share of
    the feasible draws that kept station in the title."""
    import matplotlib.pyplot as plt

    if not rows or not all(k in rows[0] for k in _OFFSET_KEYS):
        return []
    thrust_key = "spacecraft.max_thrust_n"
    written = []
    for mode in sorted({str(r["mode"]) for r in rows}):
        rs = [r for r in rows if r["mode"] == mode]
        feasible = [r for r in rs if r["status"] != "infeasible"]
        apart = [r for r in rs if r["status"] == "infeasible"]
        kept = sum(r["station_kept"] is True for r in feasible)
        size = {id(r): _f(r.get("approach_impulsive_minimum_m_s")) for r in rs}
        thrust = np.array([_f(r.get(thrust_key)) * 1e3 for r in feasible], dtype=float)
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
        norm = plt.Normalize(np.nanmin(thrust), np.nanmax(thrust)) if np.isfinite(thrust).any() else None
        for label, marker, test in (
            ("kept", "o", lambda r: r["station_kept"] is True),
            ("lost", "x", lambda r: r["station_kept"] is False),
            ("not judged", "^", lambda r: r["station_kept"] is None),
        ):
            pick = [r for r in feasible if test(r)]
            if not pick:
                continue
            x = [size[id(r)] for r in pick]
            c = [_f(r.get(thrust_key)) * 1e3 for r in pick]
            axes[0].scatter(x, [_f(r["arrival_h"]) for r in pick], c=c, norm=norm, cmap="viridis", marker=marker,
                            s=22, label=f"{label} ({len(pick)})")  # fmt: skip
            spent = [_f(r["delta_v_m_s"]) - _f(r["delta_v_floor_m_s"]) for r in pick]
            dots = axes[1].scatter(x, spent, c=c, norm=norm, cmap="viridis", marker=marker, s=22,
                                   label=f"{label} ({len(pick)})")  # fmt: skip
        if apart:
            for ax in axes:
                ax.scatter([size[id(r)] for r in apart], [0.0] * len(apart), marker="|", color="tab:red", s=80,
                           label=f"infeasible, not flown ({len(apart)})")  # fmt: skip
        if norm is not None and feasible:
            fig.colorbar(dots, ax=axes[1], label="thrust bound [mN]")
        axes[0].set_ylabel("arrival on station [h]")
        axes[1].set_ylabel("delta-v above the drag floor, whole run [m/s]")
        reach = max([v for v in size.values() if math.isfinite(v)], default=1.0)
        axes[1].plot([0.0, reach], [0.0, reach], color="black", lw=0.8, ls="--", label="= the impulsive minimum")
        for ax in axes:
            ax.set_xlabel("the offset's impulsive minimum in Hill's frame [m/s]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        share = f"{kept} of {len(feasible)} feasible draws kept station" + (
            f" ({100 * kept / len(feasible):.0f} %)" if feasible else ""
        )
        fig.suptitle(f"{mode}: {share}; {len(apart)} infeasible draw(s) refused before flight", fontsize=10)
        written.append(_save(fig, folder / f"acquisition_{_safe(mode)}.png"))
    return written


def _per_value_figure(plt, done, key: str, labels: Sequence[str], modes: Sequence[str], campaign: str):
    """The metrics per value of a categorical grid key (an epoch, a scenario name): one point per run and mode,
    side by side, the error on a log axis; a value whose runs all failed is named so on the axis."""
    failed = {v for v in labels if all(r["status"] == "failed" for r in done if r.get(key) == v)}
    done = [r for r in done if r["status"] not in ("failed", "infeasible")]
    fig, axes = plt.subplots(1, 2, figsize=(max(10.0, 1.1 * len(labels) + 4.0), 4.8))
    x = np.arange(len(labels))
    for ax, (metric, label, _) in zip(axes, _METRICS_PLOTTED, strict=True):
        for j, mode in enumerate(modes):
            offset = (j - 0.5 * (len(modes) - 1)) * 0.18
            legend: str | None = mode
            for i, value in enumerate(labels):
                runs = [r for r in done if r["mode"] == mode and r.get(key) == value]
                for r in runs:
                    ok = r["station_kept"] is True
                    ax.scatter(x[i] + offset, _f(r[metric]), s=36, color=_COLOURS.get(mode), marker="o" if ok else "x",
                               label=legend)  # fmt: skip
                    legend = None
        counts = [max(sum(1 for r in done if r.get(key) == v and r["mode"] == m) for m in modes) for v in labels]
        names = [
            (v[:10] if key == "scenario.epoch" else v) + ("\n(failed)" if v in failed else f"\nn = {n} a mode")
            for v, n in zip(labels, counts, strict=True)
        ]
        ax.set_xticks(x, names, rotation=30, ha="right")
        _goal(ax, metric)
        ax.set_ylabel(label)
        ax.set_xlabel(key_label(key) + ("  (x: station not kept)" if metric.startswith("mean") else ""))
        ax.set_title(label.split(" [")[0], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_yscale("log")
    title = f"{campaign}: the station keeping per {key_label(key)} (one point per run and mode; n: runs of each mode)"
    fig.suptitle(title, fontsize=11)
    return fig


def _save(fig, path: Path) -> Path:
    """Lay out, write and free one campaign figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
