"""A campaign's results: one Parquet part file per finished run, read back as a dataset, and the summary.

``results/<run_id>.parquet`` holds one row per mode of the run: every varied parameter (a column named by
its scenario key), every :class:`~cosim.metrics.ModeMetrics` field, ``status`` (``ok``, ``failed`` or
``lost-station``), ``error``, ``run_wall_time_s`` and ``worker``. A part file is written to a temporary name
and renamed, so an interrupted campaign never leaves a half-written one, and a finished run is never lost.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np

from cosim.metrics import TIMING_KEYS, ModeMetrics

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

STATUSES = ("ok", "failed", "lost-station")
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
METRIC_COLUMNS: dict[str, str] = {
    f.name: {bool: "bool", int: "int64", float: "float64", str: "string"}.get(_HINTS[f.name], "string")
    for f in dataclasses.fields(ModeMetrics)
    if f.name != "mode"
}
# What differs between two runs of the same inputs: timings, memory, and where the run went.
# What legitimately differs between two executions of the same run: where and how long it ran, and the
# metrics that are wall-clock or memory measurements (cosim.metrics.TIMING_KEYS, defined once there).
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
    """Per grid point and mode: runs, success rate (the run completed: no exception, no dead worker),
    station-kept rate, median and p95 of the mean position error after the approach and of the delta-v
    ratio after the approach (over the runs that completed)."""
    groups: dict[tuple[int, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((int(r["grid_point"]), str(r["mode"])), []).append(r)
    out = []
    for (gp, mode), rs in sorted(groups.items()):
        done = [r for r in rs if r["status"] != "failed"]
        err = np.array([_f(r["mean_position_error_after_approach_m"]) for r in done], dtype=float)
        dvr = np.array([_f(r["delta_v_ratio_after_approach"]) for r in done], dtype=float)
        nav = np.array([_f(r["rms_navigation_position_error_m"]) for r in done], dtype=float)
        out.append(
            {
                "grid_point": gp,
                "grid_label": rs[0]["grid_label"],
                "mode": mode,
                "runs": len(rs),
                "success_rate": len(done) / len(rs),
                "station_kept_rate": sum(bool(r["station_kept"]) for r in rs) / len(rs),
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
        "| grid point | mode | runs | success | station kept | error median [m] | error p95 [m] "
        "| Δv ratio median | Δv ratio p95 | nav. error median [m] |\n"
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    lines = [head]
    for t in table:
        lines.append(
            f"| {t['grid_label']} | {t['mode']} | {t['runs']} | {100 * t['success_rate']:.0f} % "
            f"| {100 * t['station_kept_rate']:.0f} % | {t['error_median_m']:.3g} | {t['error_p95_m']:.3g} "
            f"| {t['delta_v_ratio_median']:.4f} | {t['delta_v_ratio_p95']:.4f} | {t['navigation_error_median_m']:.3g} |"
        )
    return "\n".join(lines)


_METRICS_PLOTTED = (
    ("mean_position_error_after_approach_m", "mean position error after the approach [m]", "error"),
    ("delta_v_ratio_after_approach", "delta-v / lower bound after the approach", "delta_v_ratio"),
)


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in key)


def write_figures(
    folder: Path, rows: Sequence[Mapping[str, Any]], grid_keys: Sequence[str], dispersed_keys: Sequence[str]
) -> list[Path]:
    """PNG figures: each metric against each numeric grid key (median per mode, p5-p95 band), and
    scatter plots of the metrics against each dispersed parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if r["status"] != "failed"]
    modes = sorted({str(r["mode"]) for r in done})
    colours = {"adaptive": "tab:blue", "fixed": "tab:orange"}
    written = []
    for key in grid_keys:
        xs = sorted({r[key] for r in done if isinstance(r.get(key), (int, float)) and r.get(key) is not None})
        if len(xs) < 2:
            continue
        for metric, label, stem in _METRICS_PLOTTED:
            fig, ax = plt.subplots(figsize=(6.4, 4.2))
            for mode in modes:
                med, lo, hi = [], [], []
                for x in xs:
                    v = np.array([_f(r[metric]) for r in done if r["mode"] == mode and r[key] == x], dtype=float)
                    med.append(_pct(v, 50))
                    lo.append(_pct(v, 5))
                    hi.append(_pct(v, 95))
                c = colours.get(mode)
                ax.plot(xs, med, "o-", color=c, label=f"{mode} (median)")
                ax.fill_between(xs, lo, hi, color=c, alpha=0.2, label=f"{mode} p5-p95")
            if min(xs) > 0 and max(xs) / min(xs) >= 10:
                ax.set_xscale("log")
            ax.set_xlabel(key)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            ax.legend()
            written.append(_save(fig, folder / f"{stem}_vs_{_safe(key)}.png"))
    for key in grid_keys:
        labels = sorted({r[key] for r in rows if isinstance(r.get(key), str)})
        if labels:
            fig = _per_value_figure(plt, rows, key, labels, modes, colours)
            written.append(_save(fig, folder / f"per_{_safe(key)}.png"))
    for key in dispersed_keys:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, (metric, label, _) in zip(axes, _METRICS_PLOTTED, strict=True):
            for mode in modes:
                pts = [(r[key], _f(r[metric])) for r in done if r["mode"] == mode and r.get(key) is not None]
                if pts:
                    x, y = zip(*pts, strict=True)
                    ax.scatter(x, y, s=12, alpha=0.7, color=colours.get(mode), label=mode)
            ax.set_xlabel(key)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            ax.legend()
        written.append(_save(fig, folder / f"scatter_{_safe(key)}.png"))
    return written


def _per_value_figure(plt, done, key: str, labels: Sequence[str], modes: Sequence[str], colours: Mapping[str, str]):
    """The metrics per value of a categorical grid key (an epoch, a scenario name): one point per run and mode,
    side by side, the error on a log axis; a value whose runs all failed is named so on the axis."""
    failed = {v for v in labels if all(r["status"] == "failed" for r in done if r.get(key) == v)}
    done = [r for r in done if r["status"] != "failed"]
    fig, axes = plt.subplots(1, 2, figsize=(max(10.0, 1.1 * len(labels) + 4.0), 4.6))
    x = np.arange(len(labels))
    for ax, (metric, label, _) in zip(axes, _METRICS_PLOTTED, strict=True):
        for j, mode in enumerate(modes):
            offset = (j - 0.5 * (len(modes) - 1)) * 0.18
            legend: str | None = mode
            for i, value in enumerate(labels):
                runs = [r for r in done if r["mode"] == mode and r.get(key) == value]
                for r in runs:
                    ok = bool(r["station_kept"])
                    ax.scatter(x[i] + offset, _f(r[metric]), s=36, color=colours.get(mode), marker="o" if ok else "x",
                               label=legend)  # fmt: skip
                    legend = None
        names = [(v[:10] if key == "scenario.epoch" else v) + ("\n(failed)" if v in failed else "") for v in labels]
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_ylabel(label)
        ax.set_xlabel(key + ("  (x: station not kept)" if metric.startswith("mean") else ""))
        ax.grid(True, alpha=0.3)
        ax.legend()
    axes[0].set_yscale("log")
    axes[1].axhline(1.0, color="black", lw=0.8)
    return fig


def _save(fig, path: Path) -> Path:
    """Lay out, write and free one campaign figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
