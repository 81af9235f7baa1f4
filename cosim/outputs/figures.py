"""The report's three figures, drawn with matplotlib's object API (no pyplot) from a run's saved series.

Each figure answers one question of the study, for any subset of the modes (adaptive, fixed,
navigation-only), the modes compared on shared axes:

* :func:`tracking`, how far is the spacecraft from its reference: |truth - reference| of every mode on a log
  axis with the tolerance, then each mode's RTN error after the approach;
* :func:`cost`, what does it spend against the bound: delta-v above its lower bound, their ratio, and each
  mode's thrust acceleration per RTN axis on an axis fitted to the signal, the bound written as a number;
* :func:`learning`, when and how did the model change: one panel per term that any mode ever estimated or
  deployed (the panel says where each mode's value comes from: learned from the fixes, not determined by them,
  given by the navigation prior), with its theory and its truth projection (hourly for the drag, whose truth
  varies), and the prediction gap against the supervisor's threshold on a log axis with its unit.

Every time axis shades the approach, the scenario's storms and GNSS outages (:mod:`cosim.outputs.events`) and
marks the accepted model updates. Every plotted line is also kept as data (:class:`FigureData`), and every
title as text (written into the PNG's ``Description``), so tests read what is drawn without reading pixels.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.master.bound import window_bounds
from cosim.outputs.identification_report import worth_a_panel
from cosim.outputs.series_io import RunSeries

__all__ = ["FigureData", "FIGURES", "draw", "shown_terms", "MODE_COLORS"]

FIGURES = ("tracking", "cost", "learning")
MODE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")  # as in the recording
_RTN = (("radial", "#e41a1c"), ("along-track", "#4daf4a"), ("normal", "#377eb8"))
_THEORY, _THRESHOLD, _APPROACH, _TRUTH = "#707070", "#c83c3c", "#e8e8e8", "#111111"
_WINDOW_STYLE = {"storm": {"color": "#fbd9b0"}, "outage": {"color": "#d5dde8", "hatch": "//", "ec": "#9aa8ba"}}
_MARGINS = {"left": 0.08, "right": 0.95, "bottom": 0.08, "top": 0.87, "hspace": 0.45}
_MICRO = 1e6  # thrust acceleration drawn in µm/s² (the signals are tens of them)


@dataclass
class FigureData:
    """One figure: its PNG and what is drawn in it.

    Attributes:
        name: ``tracking``, ``cost`` or ``learning``.
        path: the PNG written.
        lines: ``"panel/label"`` -> (time [h], values), values in the unit of the panel's axis, e.g.
            ``"error/adaptive"`` [m], ``"thrust_adaptive/radial"`` [um/s^2], ``"drag/candidate adaptive"``.
        markers: mode -> the model update times drawn as vertical lines [h].
        titles: every title written in the figure (the suptitle first), in drawing order.
        panels: the learning figure's term panels, in order.
        omitted: the learning figure's terms without a panel -> why.
    """

    name: str
    path: Path
    lines: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    markers: dict[str, np.ndarray] = field(default_factory=dict)
    titles: list[str] = field(default_factory=list)
    panels: list[str] = field(default_factory=list)
    omitted: dict[str, str] = field(default_factory=dict)


def draw(name: str, run: RunSeries, metrics: Mapping[str, Any] | None, path: Path, dpi: int) -> FigureData:
    """Draw figure ``name`` of ``run`` (``metrics``: mode -> ModeMetrics, for the numbers and the sources)."""
    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend, Agg for PNGs

    data = FigureData(name, path)
    fig = Figure(figsize=(12, 7.5), dpi=dpi)  # fixed margins: a constrained layout doubles the cost
    {"tracking": tracking, "cost": cost, "learning": learning}[name](fig, run, metrics or {}, data)
    fig.savefig(path, dpi=dpi, metadata={"Title": data.titles[0] if data.titles else name,
                                         "Description": "\n".join(data.titles)})  # fmt: skip
    return data


# --- shared decoration -------------------------------------------------------------------------------
def _hours(run: RunSeries, mode: str) -> np.ndarray:
    return run.signals[mode]["time_s"].astype(float) / 3600.0


def _color(run: RunSeries, mode: str) -> str:
    return MODE_COLORS[run.modes.index(mode) % len(MODE_COLORS)]


def _plot(ax, data: FigureData, panel: str, label: str, x: np.ndarray, y: np.ndarray, legend=None, **style) -> None:
    ax.plot(x, y, label=legend or label, **style)
    data.lines[f"{panel}/{label}"] = (np.asarray(x), np.asarray(y))


def _title(ax, data: FigureData, text: str, **kwargs) -> None:
    ax.set_title(text, **{"fontsize": 9.5, **kwargs})
    data.titles.append(text)


def _suptitle(fig, data: FigureData, question: str, key: str, note: str = "") -> None:
    """The question in bold, what the lines and the shading mean below it, and a footnote."""
    fig.suptitle(question, fontsize=11.5, fontweight="bold", y=0.995)
    fig.text(0.5, 0.955, textwrap.fill(key, 170), ha="center", va="top", fontsize=8.5)
    if note:
        fig.text(0.99, 0.005, textwrap.fill(note, 190), ha="right", va="bottom", fontsize=7.5, color="#404040")
    data.titles[:0] = [question, key, *([note] if note else [])]


def _decorate(ax, run: RunSeries, data: FigureData, *, approach: bool = True, modes=None, label: bool = False) -> None:
    """Shade the approach, the storms and the outages, draw the phase edges, mark each mode's model updates."""
    if approach and run.approach_s > 0:
        ax.axvspan(0.0, run.approach_s / 3600.0, color=_APPROACH, zorder=0, lw=0)
    for w in run.windows:
        ax.axvspan(w.start_h, w.end_h, zorder=0, lw=0.5 if w.kind == "outage" else 0, **_WINDOW_STYLE[w.kind])
        if label:
            ax.text((w.start_h + w.end_h) / 2, 0.98, w.label, transform=ax.get_xaxis_transform(), ha="center",
                    va="top", fontsize=7, color="#7a4a10" if w.kind == "storm" else "#404a5a")  # fmt: skip
    for edge in run.phase_edges_h:
        ax.axvline(edge, color="#b0b0b0", lw=0.6, ls=(0, (1, 3)), zorder=0)
    for mode in modes or run.modes:
        times = run.update_times_s.get(mode, np.empty(0)) / 3600.0
        data.markers[mode] = times
        for t in times:
            ax.axvline(t, color=_color(run, mode), ls=":", lw=1.2, zorder=1)
    ax.grid(True, alpha=0.3)


def _key(run: RunSeries) -> str:
    """What the shading and the dotted lines mean, for the suptitle."""
    parts = []
    if run.approach_s > 0:
        parts.append(f"grey: the approach (on station from {run.approach_s / 3600:.2f} h)")
    kinds = {w.kind for w in run.windows}
    if "storm" in kinds:
        parts.append("orange: storms")
    if "outage" in kinds:
        parts.append("hatched: GNSS outages")
    counts = ", ".join(f"{m} {len(run.update_times_s.get(m, ()))}" for m in run.modes)
    parts.append(f"dotted: model updates ({counts})")
    return "; ".join(parts)


def _after(run: RunSeries, mode: str) -> np.ndarray:
    return _hours(run, mode) >= run.approach_s / 3600.0


def _metric(metrics: Mapping[str, Any], mode: str, key: str, fallback: float) -> float:
    """A mode's metric as the table shows it (the series' own value where there are no metrics)."""
    m = metrics.get(mode)
    value = getattr(m, key, None) if m is not None else None
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else fallback


# --- tracking ------------------------------------------------------------------------------------------
def tracking(fig, run: RunSeries, metrics: Mapping[str, Any], data: FigureData) -> None:
    grid = fig.add_gridspec(2, 1, **_MARGINS)
    ax = fig.add_subplot(grid[0])
    for mode in run.modes:
        err = run.signals[mode]["position_error_m"].astype(float)
        _plot(ax, data, "error", mode, _hours(run, mode), np.maximum(err, 1e-3), color=_color(run, mode), lw=1.2)
    ax.set_yscale("log")
    tolerance = run.max_error_after_approach_m
    if math.isfinite(tolerance):
        ax.axhline(tolerance, color=_THRESHOLD, ls="--", lw=1, label=f"tolerance after the approach, {tolerance:g} m")
    _decorate(ax, run, data, label=True)
    ax.set_ylabel("|truth - reference| [m]")
    ax.set_xlabel("time [h]")
    _title(ax, data, "|truth - reference| over the whole run (log axis)")
    ax.legend(loc="upper right", fontsize=8)
    row = grid[1].subgridspec(1, len(run.modes), wspace=0.12)
    after_max = 0.0
    axes: list[Any] = []
    for i, mode in enumerate(run.modes):
        axi = fig.add_subplot(row[i], sharey=axes[0] if axes else None)
        axes.append(axi)
        t, after = _hours(run, mode), _after(run, mode)
        rtn = run.signals[mode]["position_error_rtn"].astype(float)
        for k, (component, color) in enumerate(_RTN):
            _plot(axi, data, f"rtn_{mode}", component, t[after], rtn[after, k], color=color, lw=0.9)
        if after.any():
            after_max = max(after_max, float(np.max(np.abs(rtn[after]))))
            err = run.signals[mode]["position_error_m"][after]
            mean = _metric(metrics, mode, "mean_position_error_after_approach_m", float(np.mean(err)))
            peak = _metric(metrics, mode, "max_position_error_after_approach_m", float(np.max(err)))
            # the table's formats (cosim.outputs.metrics): the numbers a reader compares with it read the same
            _title(axi, data, f"{mode}: RTN error after the approach (mean {mean:.3f} m, max {peak:.3f} m)")
        else:
            _title(axi, data, f"{mode}: no node after the approach")
        _decorate(axi, run, data, approach=False, modes=[mode])
        axi.set_xlabel("time [h]")
        axi.legend(loc="upper right", fontsize=8, ncols=3)
    axes[0].set_ylabel("truth - reference, RTN [m]")
    if after_max > 0:
        axes[0].set_ylim(-1.15 * after_max, 1.15 * after_max)
    end = max(float(_hours(run, m)[-1]) for m in run.modes)
    for axi in axes:  # every mode over the same stretch: after the approach
        axi.set_xlim(run.approach_s / 3600.0, end)
    _suptitle(fig, data, "How far is the spacecraft from its reference?", _key(run))


# --- cost ----------------------------------------------------------------------------------------------
def cost(fig, run: RunSeries, metrics: Mapping[str, Any], data: FigureData) -> None:
    grid = fig.add_gridspec(2, 1, **_MARGINS)
    top = grid[0].subgridspec(1, 2, wspace=0.18)
    excess_ax, ratio_ax = fig.add_subplot(top[0]), fig.add_subplot(top[1])
    approach_h = run.approach_s / 3600.0
    ratios, finals = [], []
    for mode in run.modes:
        s, t, color = run.signals[mode], _hours(run, mode), _color(run, mode)
        dv, lb = s["delta_v"].astype(float), s["delta_v_lower_bound"].astype(float)
        _plot(excess_ax, data, "excess", mode, t, dv - lb, color=color, lw=1.2)
        after = t >= approach_h
        if after.any():
            i0 = int(np.argmax(after))
            whole = np.divide(dv, lb, out=np.full_like(dv, np.nan), where=lb > 0)
            _plot(ratio_ax, data, "ratio", f"{mode} whole run", t[after], whole[after], color=color, lw=1.0)
            # The bound of the window from the arrival (cosim.master.bound; the metrics' own), else the bound's
            # increase.
            work = s.get("orbital_work")
            if work is not None and np.isfinite(work).all() and "v_true" in s:
                d_lb = window_bounds(s["v_true"], work, i0)
            else:
                d_lb = lb - lb[i0]
            later = t >= approach_h + 1.0  # an hour of drag first: the ratio of two tiny numbers is noise
            since = np.divide(dv - dv[i0], d_lb, out=np.full_like(dv, np.nan), where=np.nan_to_num(d_lb) > 0)
            if later.any():
                _plot(ratio_ax, data, "ratio", f"{mode} after the approach", t[later], since[later], color=color,
                      lw=1.6, ls="--")  # fmt: skip
                ratios.append(since[later])
                final = _metric(metrics, mode, "delta_v_ratio_after_approach", float(since[later][-1]))
                finals.append(f"{mode} {final:.4f}")
            ratios.append(whole[after])
    ratio_ax.axhline(1.0, color="black", lw=1, label="lower bound")
    finite = np.concatenate([r[np.isfinite(r)] for r in ratios]) if ratios else np.empty(0)
    if finite.size:
        hi = float(np.percentile(finite, 99.5))
        ratio_ax.set_ylim(min(0.99, float(finite.min())), max(1.01, 1.0 + 1.1 * (hi - 1.0)))
    _decorate(excess_ax, run, data, label=True)
    _decorate(ratio_ax, run, data, approach=False)
    _title(excess_ax, data, "delta-v spent above the lower bound")
    excess_ax.set_ylabel("delta-v - lower bound [m/s]")
    _title(ratio_ax, data, "delta-v / lower bound after the approach: " + (", ".join(finals) or "none"))
    ratio_ax.set_ylabel("delta-v / lower bound")
    for ax in (excess_ax, ratio_ax):
        ax.set_xlabel("time [h]")
        ax.legend(loc="best", fontsize=8)
    _thrust_row(fig, grid[1], run, data)
    _suptitle(fig, data, "What does it spend against the bound?", _key(run))


def _thrust_row(fig, cell, run: RunSeries, data: FigureData) -> None:
    """Each mode's thrust acceleration per RTN axis [um/s^2], on one axis fitted to the signal: the 99.5th
    percentile of |u| over every mode (the approach's rare peaks may leave it; the title says how far)."""
    row = cell.subgridspec(1, len(run.modes), wspace=0.12)
    bound = run.max_thrust_acceleration * _MICRO
    thrust = {m: run.signals[m]["thrust_rtn"].astype(float) * _MICRO for m in run.modes}
    magnitudes = np.concatenate([np.abs(u).reshape(-1) for u in thrust.values()])
    limit = 1.15 * float(np.percentile(magnitudes, 99.5)) if magnitudes.size else 1.0
    if math.isfinite(bound) and bound > 0:
        limit = min(limit, 1.1 * bound)
    limit = limit if limit > 0 else 1.0
    axes: list[Any] = []
    for i, mode in enumerate(run.modes):
        ax = fig.add_subplot(row[i], sharey=axes[0] if axes else None)
        axes.append(ax)
        t, u = _hours(run, mode), thrust[mode]
        for k, (component, color) in enumerate(_RTN):
            _plot(ax, data, f"thrust_{mode}", component, t, u[:, k], color=color, lw=0.7)
        if math.isfinite(bound) and bound <= limit:
            ax.axhline(bound, color=_THRESHOLD, ls="--", lw=1, label="bound")
            ax.axhline(-bound, color=_THRESHOLD, ls="--", lw=1)
        data.lines[f"thrust_{mode}/bound"] = (t[[0, -1]], np.array([bound, bound]))
        _decorate(ax, run, data, modes=[mode])
        mode_peak = float(np.max(np.abs(u))) if u.size else 0.0
        off = " (off the axis)" if bound > limit else ""
        clipped = f"; peaks to {mode_peak:.0f} µm/s² cut off" if mode_peak > limit else ""
        _title(ax, data, f"{mode}: thrust acceleration per RTN axis\nbound |u| <= {bound:.0f} µm/s²{off}{clipped}")
        ax.set_xlabel("time [h]")
        ax.legend(loc="upper right", fontsize=8, ncols=4)
    axes[0].set_ylabel("thrust acceleration [µm/s²]")
    axes[0].set_ylim(-limit, limit)


# --- learning ------------------------------------------------------------------------------------------
def shown_terms(run: RunSeries) -> tuple[list[int], dict[str, str]]:
    """The coefficients that get a panel (a mode deployed them, or estimated a physical term), and why the
    others get none."""
    shown, omitted = [], {}
    for j, name in enumerate(run.coefficient_names):
        deployed = any(np.any(run.signals[m]["coefficients"][:, j] != 0.0) for m in run.modes)
        candidate = [run.signals[m]["candidate_coefficients"][:, j] for m in run.modes]
        estimates = np.concatenate([c[np.isfinite(c)] for c in candidate]) if candidate else np.empty(0)
        estimated = bool(np.any(estimates != 0.0))
        theory = run.theory[j] if j < run.theory.size else math.nan
        if worth_a_panel(deployed, estimated, theory):
            shown.append(j)
        elif estimated:
            omitted[name] = f"estimated, never deployed (|estimate| <= {np.max(np.abs(estimates)):.2g})"
        else:
            omitted[name] = "never estimated or deployed"
    return shown, omitted


def _sources(run: RunSeries, metrics: Mapping[str, Any], j: int, name: str) -> str:
    """Where each mode's value of coefficient ``name`` comes from, modes with the same answer together."""
    by_source: dict[str, list[str]] = {}
    for mode in run.modes:
        ident = getattr(metrics.get(mode), "identification", None) or {}
        term = (ident.get("terms") or {}).get(name)
        if term is not None:
            source = str(term.get("source") or ("learned" if term.get("learned_from_data") else "given by the prior"))
        elif np.any(run.signals[mode]["coefficients"][:, j] != 0.0):
            source = "deployed, then dropped"
        else:
            source = "not in its model"
        by_source.setdefault(source, []).append(mode)
    return "; ".join(f"{', '.join(modes)}: {source}" for source, modes in by_source.items())


def learning(fig, run: RunSeries, metrics: Mapping[str, Any], data: FigureData) -> None:
    shown, data.omitted = shown_terms(run)
    n_panels = len(shown) + 1
    cols = {1: 1, 2: 2, 4: 2}.get(n_panels, 3)
    rows = math.ceil(n_panels / cols)
    grid = fig.add_gridspec(rows, cols, **{**_MARGINS, "top": 0.83, "wspace": 0.3})
    for p, j in enumerate(shown):
        name = run.coefficient_names[j]
        data.panels.append(name)
        ax = fig.add_subplot(grid[p // cols, p % cols])
        exact, spread = _term_panel(ax, run, metrics, data, j, name)
        _decorate(ax, run, data, label=p == 0)
        _fit_axis(ax, exact, spread)
        _title(ax, data, f"{name} [canonical]\n{_sources(run, metrics, j, name)}", fontsize=8.5)
        ax.set_xlabel("time [h]")
        ax.legend(loc="best", fontsize=6.5)
    ax = fig.add_subplot(grid[len(shown) // cols, len(shown) % cols])
    _gap_panel(ax, run, data)
    note = "; ".join(f"{n} ({why})" for n, why in data.omitted.items())
    _suptitle(
        fig,
        data,
        "When and how did the model change?",
        "thick: deployed; thin: the in-flight estimate; dashed: theory; black: the truth's hourly projection "
        "(the drag); dash-dot: the truth's projection onto the mode's deployed terms after the approach.  " + _key(run),
        f"No panel: {note}" if note else "",
    )


def _term_panel(ax, run: RunSeries, metrics, data: FigureData, j: int, name: str):
    exact: list[np.ndarray] = []
    spread: list[np.ndarray] = []
    theory = run.theory[j] if j < run.theory.size else math.nan
    if math.isfinite(theory):
        label = "theory (reference density)" if name.startswith("drag") else "theory"
        ax.axhline(theory, color=_THEORY, ls="--", lw=1.2, label=label)
        exact.append(np.array([theory]))
    for mode in run.modes:
        s, t, color = run.signals[mode], _hours(run, mode), _color(run, mode)
        deployed = s["coefficients"][:, j].astype(float)
        on_station = deployed[t >= run.approach_s / 3600.0]
        absent = not np.any(on_station != 0.0)  # not in the mode's model on station: zero, named in the title
        legend = f"deployed {mode}" + (" (0: not in its model)" if absent and on_station.size else "")
        _plot(ax, data, name, f"deployed {mode}", t, deployed, legend, color=color, lw=3.2, alpha=0.45,
              drawstyle="steps-post")  # fmt: skip
        if not absent:  # the axis fits the values on station (the commissioning model's before may leave it)
            exact.append(on_station)
        candidate = s["candidate_coefficients"][:, j].astype(float)
        keep = np.isfinite(candidate)
        if keep.any():
            _plot(ax, data, name, f"estimate {mode}", t[keep], candidate[keep], color=color, lw=0.9, zorder=3)
            # the first tenth of the estimate is the estimator converging: it does not set the axis
            spread.append(candidate[keep][len(candidate[keep]) // 10 :])
    if name.startswith("drag"):
        exact += _drag_truth(ax, run, data, name)
    else:
        exact += _orbit_mean_truth(ax, run, metrics, data, name)
    return exact, spread


def _drag_truth(ax, run: RunSeries, data: FigureData, name: str) -> list[np.ndarray]:
    """The hourly truth projection of the drag coefficient ``name`` along the first mode's flight that has it
    (the modes fly within metres of the same reference: their truths differ by < 0.1 %)."""
    column = [n for n in run.coefficient_names if n.startswith("drag")].index(name)
    for mode in run.modes:
        s = run.signals[mode]
        if "drag_truth" in s:
            t, values = s["drag_truth_time_s"].astype(float) / 3600.0, s["drag_truth"][:, column].astype(float)
            keep = np.isfinite(values)
            _plot(ax, data, name, "truth, hourly", t[keep], values[keep], color=_TRUTH, lw=1.0, marker=".", ms=3,
                  zorder=4)  # fmt: skip
            return [values[keep]]
    return []


def _orbit_mean_truth(ax, run: RunSeries, metrics, data: FigureData, name: str) -> list[np.ndarray]:
    """Each mode's truth projection onto its deployed terms (``identification.terms``), after the approach."""
    out = []
    for mode in run.modes:
        ident = getattr(metrics.get(mode), "identification", None) or {}
        value = ((ident.get("terms") or {}).get(name) or {}).get("truth_projection")
        if value is None or not math.isfinite(value):
            continue
        t = _hours(run, mode)
        span = np.array([run.approach_s / 3600.0, t[-1]])
        _plot(ax, data, name, f"truth projection {mode}", span, np.array([value, value]), color=_color(run, mode),
              lw=1.3, ls="-.", zorder=4)  # fmt: skip
        out.append(np.array([value]))
    return out


def _gap_panel(ax, run: RunSeries, data: FigureData) -> None:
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
    unit = run.acceleration_unit_m_s2
    if drawn:
        ax.set_yscale("log")
        ax.legend(loc="best", fontsize=6.5)
        if math.isfinite(unit) and unit > 0:
            right = ax.secondary_yaxis("right", functions=(lambda y: y * unit, lambda y: y / unit))
            right.set_ylabel("[m/s^2]", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no mode identifies in flight", ha="center", va="center", transform=ax.transAxes)
    _decorate(ax, run, data, approach=False)
    ax.set_ylabel("RMS |a_estimate - a_deployed| [DU/TU^2]", fontsize=8)
    _title(ax, data, "prediction gap vs the supervisor's threshold\n(log axis; right: the same in m/s^2)", fontsize=8.5)
    ax.set_xlabel("time [h]")


def _fit_axis(ax, exact: Sequence[np.ndarray], spread: Sequence[np.ndarray]) -> None:
    """Fit the y axis to every ``exact`` value and to the 1-99 percentiles of the ``spread`` ones."""
    bounds = [float(v.min()) for v in exact if v.size] + [float(v.max()) for v in exact if v.size]
    for v in spread:
        if v.size:
            bounds += [float(np.percentile(v, 1.0)), float(np.percentile(v, 99.0))]
    bounds = [b for b in bounds if math.isfinite(b)]
    if not bounds:
        return
    lo, hi = min(bounds), max(bounds)
    # at least 1 % of the value: differences below it (J2 against its projection, 1e-7 apart) are no news
    least = 0.01 * max(abs(lo), abs(hi))
    if hi - lo < least:
        middle = 0.5 * (lo + hi)
        lo, hi = middle - 0.5 * least, middle + 0.5 * least
    span = hi - lo
    pad = 0.1 * span if span > 0 else max(abs(hi) * 0.05, 1e-12)
    ax.set_ylim(lo - pad, hi + pad)
    ax.ticklabel_format(axis="y", useOffset=False)
