"""The static report of a run: three PNG figures and ``report.md``, written beside ``metrics.json``.

The report answers the study's three questions from the saved series (``series.npz``, see
:mod:`cosim.series_io`) and ``metrics.json``, never from the viewer, so ``orbit-cosim report RUN_DIR``
regenerates it from the run folder alone:

* ``tracking.png``, how far is the spacecraft from its reference: |truth - reference| of every mode on a log
  axis over the whole run (the approach shaded, the tolerance dotted), and each mode's RTN error after the
  approach, side by side on a shared axis;
* ``cost.png``, what does it spend against the bound: the delta-v spent above the lower bound, the ratio to
  the bound (whole run, and counted from the end of the approach), and each mode's thrust per RTN axis
  with the thrust bound;
* ``learning.png``, when and how did the model change: each coefficient deployed and the RSINDy candidate
  against its theoretical value (the drag also against its hourly truth projection along the flown
  trajectory, with the run's storms shaded), and the prediction gap against the supervisor's threshold.

Accepted model updates are dotted vertical lines in every panel, in the mode's colour. Every plotted line is
also returned as data (:attr:`FigureData.lines`), so tests check what is drawn without reading pixels.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.bound import window_bounds
from cosim.identification_report import format_identification_markdown
from cosim.metrics import ModeMetrics, format_markdown_table, format_phases, metrics_from_json
from cosim.series_io import SERIES_FILE, RunSeries, load_series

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
FIGURES = ("tracking", "cost", "learning")
_DPI = 80
_MODE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")  # as in the recording
_RTN = (("radial", "#e41a1c"), ("transverse", "#4daf4a"), ("normal", "#377eb8"))
_THEORY, _THRESHOLD, _APPROACH = "#707070", "#c83c3c", "#e8e8e8"
_TRUTH, _STORM = "#111111", "#fbe3c8"
_MARGINS = {"left": 0.08, "right": 0.985, "bottom": 0.07, "top": 0.95, "hspace": 0.32}


@dataclass
class FigureData:
    """One figure of the report: its PNG and the data behind every line drawn in it.

    Attributes:
        name: ``tracking``, ``cost`` or ``learning``.
        path: the PNG written.
        lines: ``"panel/label"`` -> (time [h], values), e.g. ``"error/adaptive"``, ``"thrust_adaptive/radial"``,
            ``"drag/candidate adaptive"``; values in the units of the panel's axis.
        markers: mode -> the model update times drawn as vertical lines [h].
    """

    name: str
    path: Path
    lines: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    markers: dict[str, np.ndarray] = field(default_factory=dict)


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
            this process, :func:`cosim.workers.map_forked`); 1 draws them here.
        dpi: the figures' resolution (12 x 7.5 inches).
        stop: asked while the figures are drawn; True ends the drawing (:class:`cosim.workers.Stopped`).
    """
    from cosim.workers import Stopped, map_forked

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, run, out / f"{name}.png", dpi) for name in FIGURES]
    if processes > 1 and "fork" in multiprocessing.get_all_start_methods():
        drawn = map_forked(_draw, jobs, stop=stop)
    else:
        drawn = []
        for job in jobs:
            if stop is not None and stop():
                raise Stopped("stopped before every figure was drawn")
            drawn.append(_draw(*job))
    path = out / REPORT_FILE
    path.write_text(_markdown(run, metrics), encoding="utf-8")
    return Report(path, {d.name: d for d in drawn}, time.perf_counter() - t0)


def _draw(name: str, run: RunSeries, path: Path, dpi: int = _DPI) -> FigureData:
    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend, Agg for PNGs

    data = FigureData(name, path)
    fig = Figure(figsize=(12, 7.5), dpi=dpi)  # fixed margins: a constrained layout doubles the cost
    {"tracking": _tracking, "cost": _cost, "learning": _learning}[name](fig, run, data)
    fig.savefig(path, dpi=dpi)
    return data


# --- the figures -------------------------------------------------------------------------------------
def _hours(run: RunSeries, mode: str) -> np.ndarray:
    return run.signals[mode]["time_s"].astype(float) / 3600.0


def _color(run: RunSeries, mode: str) -> str:
    return _MODE_COLORS[run.modes.index(mode) % len(_MODE_COLORS)]


def _plot(ax, data: FigureData, panel: str, label: str, x: np.ndarray, y: np.ndarray, **style) -> None:
    ax.plot(x, y, label=label, **style)
    data.lines[f"{panel}/{label}"] = (np.asarray(x), np.asarray(y))


def _decorate(ax, run: RunSeries, data: FigureData, *, approach: bool = True, modes=None) -> None:
    """Shade the approach and mark each mode's model updates."""
    if approach and run.approach_s > 0:
        ax.axvspan(0.0, run.approach_s / 3600.0, color=_APPROACH, zorder=0, lw=0)
    for mode in modes or run.modes:
        times = run.update_times_s.get(mode, np.empty(0)) / 3600.0
        data.markers[mode] = times
        for t in times:
            ax.axvline(t, color=_color(run, mode), ls=":", lw=1.2, zorder=1)
    ax.grid(True, alpha=0.3)


def _update_note(run: RunSeries) -> str:
    counts = [f"{m} {len(run.update_times_s.get(m, ()))}" for m in run.modes]
    return "dotted: accepted model updates (" + ", ".join(counts) + ")"


def _tracking(fig, run: RunSeries, data: FigureData) -> None:
    grid = fig.add_gridspec(2, 1, **_MARGINS)
    ax = fig.add_subplot(grid[0])
    for mode in run.modes:
        err = run.signals[mode]["position_error_m"].astype(float)
        _plot(ax, data, "error", mode, _hours(run, mode), np.maximum(err, 1e-3), color=_color(run, mode), lw=1.2)
    ax.set_yscale("log")
    if math.isfinite(run.max_error_after_approach_m):
        ax.axhline(run.max_error_after_approach_m, color=_THRESHOLD, ls="--", lw=1, label="tolerance after approach")
    _decorate(ax, run, data)
    ax.set_ylabel("|truth - reference| [m]")
    ax.set_xlabel("time [h]")
    ax.set_title(
        f"How far from the reference? (log axis; shaded: the {run.approach_s / 3600:g} h approach; "
        + _update_note(run)
        + ")"
    )
    ax.legend(loc="upper right", fontsize=9)
    row = grid[1].subgridspec(1, len(run.modes), wspace=0.12)
    after_max = 0.0
    axes: list[Any] = []
    for i, mode in enumerate(run.modes):
        axi = fig.add_subplot(row[i], sharey=axes[0] if axes else None)
        axes.append(axi)
        t = _hours(run, mode)
        after = t >= run.approach_s / 3600.0
        rtn = run.signals[mode]["position_error_rtn"].astype(float)
        for k, (component, color) in enumerate(_RTN):
            _plot(axi, data, f"rtn_{mode}", component, t[after], rtn[after, k], color=color, lw=0.9)
        if after.any():
            after_max = max(after_max, float(np.max(np.abs(rtn[after]))))
            err = run.signals[mode]["position_error_m"][after]
            axi.set_title(
                f"{mode}: RTN error after the approach (mean |e| {np.mean(err):.2f} m, max {np.max(err):.2f} m)",
                fontsize=10,
            )
        _decorate(axi, run, data, approach=False, modes=[mode])
        axi.set_xlabel("time [h]")
        axi.legend(loc="upper right", fontsize=8, ncols=3)
    axes[0].set_ylabel("truth - reference, RTN [m]")
    if after_max > 0:
        axes[0].set_ylim(-1.15 * after_max, 1.15 * after_max)


def _cost(fig, run: RunSeries, data: FigureData) -> None:
    grid = fig.add_gridspec(2, 1, **_MARGINS)
    top = grid[0].subgridspec(1, 2, wspace=0.18)
    excess_ax, ratio_ax = fig.add_subplot(top[0]), fig.add_subplot(top[1])
    approach_h = run.approach_s / 3600.0
    ratios = []
    for mode in run.modes:
        s, t, color = run.signals[mode], _hours(run, mode), _color(run, mode)
        dv, lb = s["delta_v"].astype(float), s["delta_v_lower_bound"].astype(float)
        _plot(excess_ax, data, "excess", mode, t, dv - lb, color=color, lw=1.2)
        after = t >= approach_h
        if after.any():
            i0 = int(np.argmax(after))
            whole = np.divide(dv, lb, out=np.full_like(dv, np.nan), where=lb > 0)
            _plot(ratio_ax, data, "ratio", f"{mode} whole run", t[after], whole[after], color=color, lw=1.2)
            # The bound of the window from the arrival (cosim.bound; the metrics' own), else the bound's increase.
            work = s.get("orbital_work")
            if work is not None and np.isfinite(work).all() and "v_true" in s:
                d_lb = window_bounds(s["v_true"], work, i0)
            else:
                d_lb = lb - lb[i0]
            later = t >= approach_h + 1.0  # an hour of drag first: the ratio of two tiny numbers is noise
            since = np.divide(dv - dv[i0], d_lb, out=np.full_like(dv, np.nan), where=np.nan_to_num(d_lb) > 0)
            if later.any():
                _plot(
                    ratio_ax,
                    data,
                    "ratio",
                    f"{mode} after approach",
                    t[later],
                    since[later],
                    color=color,
                    lw=1.2,
                    ls="--",
                )
                ratios.append(since[later])
            ratios.append(whole[after])
    ratio_ax.axhline(1.0, color="black", lw=1, label="lower bound")
    finite = np.concatenate([r[np.isfinite(r)] for r in ratios]) if ratios else np.empty(0)
    if finite.size:
        hi = float(np.percentile(finite, 99.5))
        ratio_ax.set_ylim(min(0.99, float(finite.min())), max(1.01, 1.0 + 1.1 * (hi - 1.0)))
    _decorate(excess_ax, run, data)
    _decorate(ratio_ax, run, data, approach=False)
    excess_ax.set_title("What does it spend above the bound? delta-v - lower bound", fontsize=10)
    excess_ax.set_ylabel("delta-v excess [m/s]")
    ratio_ax.set_title("delta-v / lower bound (after the approach; dashed: counted from its end)", fontsize=10)
    for ax in (excess_ax, ratio_ax):
        ax.set_xlabel("time [h]")
        ax.legend(loc="best", fontsize=8)
    row = grid[1].subgridspec(1, len(run.modes), wspace=0.12)
    bound = run.max_thrust_acceleration
    axes: list[Any] = []
    for i, mode in enumerate(run.modes):
        ax = fig.add_subplot(row[i], sharey=axes[0] if axes else None)
        axes.append(ax)
        t, thrust = _hours(run, mode), run.signals[mode]["thrust_rtn"].astype(float)
        for k, (component, color) in enumerate(_RTN):
            _plot(ax, data, f"thrust_{mode}", component, t, thrust[:, k], color=color, lw=0.8)
        ax.axhline(bound, color=_THRESHOLD, ls="--", lw=1, label="bound")
        ax.axhline(-bound, color=_THRESHOLD, ls="--", lw=1)
        data.lines[f"thrust_{mode}/bound"] = (t[[0, -1]], np.array([bound, bound]))
        _decorate(ax, run, data, modes=[mode])
        ax.set_title(f"{mode}: thrust per RTN axis (bound {bound:.3g} m/s^2 on the norm)", fontsize=10)
        ax.set_xlabel("time [h]")
        ax.legend(loc="upper right", fontsize=8, ncols=4)
    axes[0].set_ylabel("thrust acceleration [m/s^2]")
    if bound > 0 and math.isfinite(bound):
        axes[0].set_ylim(-1.2 * bound, 1.2 * bound)


def _learning(fig, run: RunSeries, data: FigureData) -> None:
    names = run.coefficient_names
    n_panels = len(names) + 1
    cols = 3
    rows = math.ceil(n_panels / cols)
    grid = fig.add_gridspec(rows, cols, **{**_MARGINS, "top": 0.91, "wspace": 0.3})
    for j, name in enumerate(names):
        ax = fig.add_subplot(grid[j // cols, j % cols])
        exact: list[np.ndarray] = []
        spread: list[np.ndarray] = []
        theory = run.theory[j] if j < run.theory.size else math.nan
        if math.isfinite(theory):
            ax.axhline(theory, color=_THEORY, ls="--", lw=1.2, label="theory")
            exact.append(np.array([theory]))
        for mode in run.modes:
            s, t, color = run.signals[mode], _hours(run, mode), _color(run, mode)
            deployed = s["coefficients"][:, j].astype(float)
            width = 2.6 - 1.2 * min(run.modes.index(mode), 1)  # the later modes thinner, so that none hides
            _plot(ax, data, name, f"deployed {mode}", t, deployed, color=color, lw=width, drawstyle="steps-post")
            exact.append(deployed)
            candidate = s["candidate_coefficients"][:, j].astype(float)
            keep = np.isfinite(candidate)
            if keep.any():
                _plot(ax, data, name, f"candidate {mode}", t[keep], candidate[keep], color=color, lw=0.8, alpha=0.55)
                # the first tenth of the candidate is the estimator converging: it does not set the axis
                spread.append(candidate[keep][len(candidate[keep]) // 10 :])
        truth = _drag_truth(ax, run, data, name) if name.startswith("drag") else []
        _decorate(ax, run, data, approach=False)
        _fit_axis(ax, exact + truth, spread)
        ax.set_title(f"{name} (canonical units)", fontsize=10)
        ax.set_xlabel("time [h]")
        ax.legend(loc="lower left" if truth else "best", fontsize=7)
    ax = fig.add_subplot(grid[len(names) // cols, len(names) % cols])
    drawn = False
    for mode in run.modes:
        s, t, color = run.signals[mode], _hours(run, mode), _color(run, mode)
        gap, threshold = s["prediction_gap"].astype(float), s["prediction_gap_threshold"].astype(float)
        keep = np.isfinite(gap) & (gap > 0)
        if keep.any():
            _plot(ax, data, "gap", f"gap {mode}", t[keep], gap[keep], color=color, lw=1.0)
            drawn = True
        keep = np.isfinite(threshold) & (threshold > 0)
        if keep.any():
            _plot(ax, data, "gap", f"threshold {mode}", t[keep], threshold[keep], color=_THRESHOLD, lw=1.2, ls="--")
            drawn = True
    if drawn:
        ax.set_yscale("log")
        ax.legend(loc="best", fontsize=7)
    else:
        ax.text(0.5, 0.5, "no mode identifies in flight", ha="center", va="center", transform=ax.transAxes)
    _decorate(ax, run, data, approach=False)
    ax.set_title("prediction gap vs the supervisor's threshold", fontsize=10)
    ax.set_xlabel("time [h]")
    fig.suptitle("When and how did the model change? Deployed (thick), RSINDy candidate (thin), theory (dashed); "
                 + _update_note(run), fontsize=11)  # fmt: skip


def _drag_truth(ax, run: RunSeries, data: FigureData, name: str) -> list[np.ndarray]:
    """Shade the storms; draw the hourly truth projection of the drag coefficient ``name`` along the first
    mode's flight (the modes fly within metres of the same reference: their truths differ by < 0.1 %)."""
    for i, (start, end) in enumerate(run.storm_windows_h):
        ax.axvspan(start, end, color=_STORM, zorder=0, lw=0, label="storm" if i == 0 else None)
    column = [n for n in run.coefficient_names if n.startswith("drag")].index(name)
    for mode in run.modes:
        s = run.signals[mode]
        if "drag_truth" in s:
            t, values = s["drag_truth_time_s"].astype(float) / 3600.0, s["drag_truth"][:, column].astype(float)
            keep = np.isfinite(values)
            _plot(ax, data, name, "hourly truth", t[keep], values[keep], color=_TRUTH, lw=1.0, marker=".", ms=3)
            return [values[keep]]
    return []


def _fit_axis(ax, exact: list[np.ndarray], spread: list[np.ndarray]) -> None:
    """Fit the y axis to every ``exact`` value and to the 1-99 percentiles of the ``spread`` ones."""
    bounds = [float(v.min()) for v in exact if v.size] + [float(v.max()) for v in exact if v.size]
    for v in spread:
        if v.size:
            bounds += [float(np.percentile(v, 1.0)), float(np.percentile(v, 99.0))]
    bounds = [b for b in bounds if math.isfinite(b)]
    if not bounds:
        return
    lo, hi = min(bounds), max(bounds)
    span = hi - lo
    pad = 0.1 * span if span > 0 else max(abs(hi) * 0.05, 1e-12)
    ax.set_ylim(lo - pad, hi + pad)


# --- the page ------------------------------------------------------------------------------------------
def _markdown(run: RunSeries, metrics: Mapping[str, ModeMetrics] | None) -> str:
    approach_h = run.approach_s / 3600.0
    lines = [f"# {run.scenario or 'Run'}: report", ""]
    if metrics:
        lines += [format_markdown_table({m: metrics[m] for m in run.modes if m in metrics}), ""]
        learned = format_identification_markdown({m: metrics[m].identification for m in metrics}, run.modes)
        if learned:
            lines += [learned]
    lines += [
        f'"After the approach" is t >= {approach_h:g} h. The max error after the approach is the largest '
        "|truth - reference| over every control node from then to the end.",
        "",
        "## How far is the spacecraft from its reference?",
        "",
        "![tracking](tracking.png)",
        "",
    ]
    for mode in run.modes:
        s = run.signals[mode]
        after = s["time_s"] >= run.approach_s
        if after.any():
            err = s["position_error_m"][after]
            lines.append(f"* {mode}: mean {np.mean(err):.3g} m, max {np.max(err):.3g} m after the approach")
    lines += ["", "## What does it spend against the bound?", "", "![cost](cost.png)", ""]
    for mode in run.modes:
        s = run.signals[mode]
        dv, lb = float(s["delta_v"][-1]), float(s["delta_v_lower_bound"][-1])
        ratio = f"{dv / lb:.4f}" if lb > 0 else "nan"
        lines.append(f"* {mode}: {dv:.4g} m/s against a lower bound of {lb:.4g} m/s (ratio {ratio})")
    lines += ["", "## When and how did the model change?", "", "![learning](learning.png)", ""]
    if run.storm_windows_h:
        spans = ", ".join(f"{a:g}-{b:g} h" for a, b in run.storm_windows_h)
        lines += [f"Storms (shaded in the drag's panel): {spans}.", ""]
    phases = format_phases({m: metrics[m] for m in run.modes if m in metrics}, markdown=True) if metrics else ""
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
        "`orbit-cosim report RUN_DIR`.",
        "",
    ]
    return "\n".join(lines)


def format_coefficients(names, values) -> str:
    """``gravity = -1.0015, drag = -4.74e-06`` (the non-zero terms; ``(no terms)`` if none)."""
    terms = [f"{n} = {v:.6g}" for n, v in zip(names, np.asarray(values, dtype=float), strict=True) if v != 0.0]
    return ", ".join(terms) or "(no terms)"
