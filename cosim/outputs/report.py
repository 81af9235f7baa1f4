"""The static report of a run: three PNG figures and ``report.md``, written beside ``metrics.json``.

The report answers the study's three questions from the saved series (``series.npz``, see
:mod:`cosim.outputs.series_io`) and ``metrics.json``, never from the viewer, so ``orbit-cosim report RUN_DIR``
regenerates it from the run folder alone. The figures (``tracking.png``, ``cost.png``, ``learning.png``) are
:mod:`cosim.outputs.figures`; the page holds the table, the identification table (each term's source: learned from
the fixes, not determined by them, given by the navigation prior), the drag's tracking per phase, the
scenario's storms and outages, and each model update.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.outputs.figures import FIGURES, FigureData, draw
from cosim.outputs.identification_report import format_identification_markdown
from cosim.outputs.metrics import ModeMetrics, format_markdown_table, format_phases, metrics_from_json
from cosim.outputs.series_io import SERIES_FILE, RunSeries, load_series

__all__ = [
    "REPORT_FILE",
    "FIGURES",
    "FigureData",
    "Report",
    "make_report",
    "write_report",
    "preload",
    "format_coefficients",
]

REPORT_FILE = "report.md"
_DPI = 80


@dataclass
class Report:
    """What :func:`make_report` wrote: ``report.md``, the figures and how long it took [s]."""

    path: Path
    figures: dict[str, FigureData]
    elapsed_s: float


def write_report(
    run_dir: str | Path, out_dir: str | Path | None = None, *, processes: int = 1, dpi: int | None = None
) -> Report:
    """Make the report of a run folder from its ``series.npz`` and ``metrics.json``.

    Args:
        run_dir: the run folder (``recordings/<scenario>-<mode>-seed<N>-<hash>/``).
        out_dir: where to write the report (default: the run folder itself).
        processes: as :func:`make_report`.
        dpi: the figures' resolution (default 80: 960 x 600 pixels).

    Raises:
        FileNotFoundError: the folder has no ``series.npz``.
    """
    run_dir = Path(run_dir)
    run = load_series(run_dir / SERIES_FILE)
    metrics_path = run_dir / "metrics.json"
    metrics = metrics_from_json(json.loads(metrics_path.read_text())) if metrics_path.is_file() else None
    target = out_dir if out_dir is not None else run_dir
    return make_report(run, metrics, target, processes=processes, dpi=dpi or _DPI)


def preload() -> None:
    """Import matplotlib's figure and Agg modules now (about 0.5 s), e.g. in a thread while a run flies."""
    import matplotlib.backends.backend_agg
    import matplotlib.figure  # noqa: F401


def make_report(
    run: RunSeries,
    metrics: Mapping[str, ModeMetrics] | None,
    out_dir: str | Path,
    *,
    processes: int = 1,
    dpi: int = _DPI,
    stop: Callable[[], bool] | None = None,
) -> Report:
    """Draw the three figures and write ``report.md`` into ``out_dir``.

    Args:
        run: the saved series of the run.
        metrics: the modes' metrics, for the table (None: no table).
        out_dir: where to write (created if missing).
        processes: draw the figures in forked processes, one a figure (where ``fork`` exists; they die with
            this process, :func:`cosim.master.workers.map_forked`); 1 draws them here.
        dpi: the figures' resolution (12 x 7.5 inches).
        stop: asked while the figures are drawn; True ends the drawing (:class:`cosim.master.workers.Stopped`).
    """
    from cosim.master.workers import Stopped, map_forked

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, run, dict(metrics or {}), out / f"{name}.png", dpi) for name in FIGURES]
    if processes > 1 and "fork" in multiprocessing.get_all_start_methods():
        drawn = map_forked(draw, jobs, stop=stop)
    else:
        drawn = []
        for job in jobs:
            if stop is not None and stop():
                raise Stopped("stopped before every figure was drawn")
            drawn.append(draw(*job))
    path = out / REPORT_FILE
    path.write_text(_markdown(run, metrics), encoding="utf-8")
    return Report(path, {d.name: d for d in drawn}, time.perf_counter() - t0)


# --- the page ------------------------------------------------------------------------------------------
def _markdown(run: RunSeries, metrics: Mapping[str, ModeMetrics] | None) -> str:
    approach_h = run.approach_s / 3600.0
    present = {m: metrics[m] for m in run.modes if m in metrics} if metrics else {}
    lines = [f"# {run.scenario or 'Run'}: report", ""]
    if present:
        lines += [format_markdown_table(present), ""]
    lines += [
        f'"After the approach" is t >= {approach_h:.4g} h (the arrival on station). The max error after the '
        "approach is the largest |truth - reference| over every control node from then to the end.",
        "",
    ]
    if run.windows:
        lines += ["Scenario events (shaded in every figure):", ""]
        lines += [f"* {w.label}: {w.start_h:g}-{w.end_h:g} h" for w in run.windows]
        lines.append("")
    lines += ["## How far is the spacecraft from its reference?", "", "![tracking](tracking.png)", ""]
    for mode in run.modes:
        s = run.signals[mode]
        after = s["time_s"] >= run.approach_s
        if after.any():
            err = s["position_error_m"][after]
            lines.append(f"* {mode}: mean {np.mean(err):.3f} m, max {np.max(err):.3f} m after the approach")
    lines += ["", "## What does it spend against the bound?", "", "![cost](cost.png)", ""]
    for mode in run.modes:
        s = run.signals[mode]
        dv, lb = float(s["delta_v"][-1]), float(s["delta_v_lower_bound"][-1])
        if mode in present:  # the table's numbers: the page states one value (the saved series may differ at 1e-4)
            dv, lb = present[mode].delta_v_m_s, present[mode].delta_v_lower_bound_m_s
        ratio = f"{dv / lb:.4f}" if lb > 0 else "nan"
        lines.append(f"* {mode}: {dv:.4f} m/s against a lower bound of {lb:.4f} m/s (ratio {ratio}, whole run)")
    lines += ["", "## When and how did the model change?", "", "![learning](learning.png)", ""]
    identification = format_identification_markdown({m: x.identification for m, x in present.items()}, list(present))
    if identification:
        lines += [identification.rstrip("\n"), ""]
    phases = format_phases(present, markdown=True) if present else ""
    if phases:
        lines += [phases, ""]
    for mode in run.modes:
        times, coefficients = run.update_times_s.get(mode, np.empty(0)), run.update_coefficients.get(mode)
        if not len(times):
            lines.append(f"* {mode}: no model update (the commissioning model throughout)")
        for t, c in zip(times, coefficients if coefficients is not None else [], strict=False):
            lines.append(f"* {mode}, t = {t / 3600:.2f} h: {format_coefficients(run.coefficient_names, c)}")
    lines += [
        "",
        f"Made from `{SERIES_FILE}` and `metrics.json` in the run folder; regenerate with "
        "`orbit-cosim report RUN_DIR`; `orbit-cosim events RUN_DIR` lists the run's events.",
        "",
    ]
    return "\n".join(lines)


def format_coefficients(names, values) -> str:
    """``gravity = -1.0015, drag = -4.74e-06`` (the non-zero terms; ``(no terms)`` if none)."""
    terms = [f"{n} = {v:.6g}" for n, v in zip(names, np.asarray(values, dtype=float), strict=True) if v != 0.0]
    return ", ".join(terms) or "(no terms)"
