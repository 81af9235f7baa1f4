"""Metric definitions for a station-keeping run, the side-by-side table and ``metrics.json``.

Definitions (SI units; each key names its unit):

* position error: |r_truth - r_reference| at every control node. Errors are truth minus reference, never
  estimate minus reference. "After the approach" means t >= the actual arrival ``arrival_h``: the node where
  the guidance's transfer ended and station keeping began (its ``guidance_arrived`` event); without a
  planned transfer, t >= ``orbit.approach_h`` (0 for "auto").
* ``max_position_error_after_approach_m``: the largest of those errors over every control node from the
  arrival on (the arrival's node included, the end of the run included). It is the truth's error, so it
  includes what the navigation noise makes the controller do, the settling after each model update and any
  outlier step; it is not a percentile. It is what the station-keeping verdict compares with
  ``orbit.max_error_after_approach_m``.
* the verdict, ``station_kept``: true (kept), false (lost: the error after arrival above the tolerance, an
  arrival after the deadline ``orbit.approach_h``, or an incomplete run) or null (not judged: the run ended
  before arrival), with ``station_kept_reason``.
* ``delta_v_m_s``: the plant's own integral of |u| dt (the truth FMU output ``delta_v``).
* ``delta_v_lower_bound_m_s``: a lower bound that no run can undercut (:mod:`cosim.master.bound`): the energy bound
  over the approach plus the energy bound after the arrival, each |dKE - W| / max|v|, from the plant's
  outputs. ``delta_v_bound_margin_m_s`` is the smallest delta_v - bound over every node counted from the start
  and from the arrival: never negative.
* ``delta_v_floor_m_s``: for the natural reference, the integral of |a_drag + a_srp| dt (trapezoidal over the
  sensor sub-steps): the thrust that exactly cancels the non-gravitational forces once on station; during a
  transfer no bound (drag does useful work). For a hovering reference the integral of |a_kin - a_natural|.
* ``approach_impulsive_minimum_m_s``: the delta-v that removes the initial relative state in Hill's frame
  (:func:`cosim.master.bound.impulsive_minimum`, drag aside).
* ``excess_delta_v_per_day_after_approach_m_s``: (delta-v - floor) after the arrival per day of it, the
  absolute excess over the floor. A ratio to the floor says little where the floor is small (a small body's
  SRP: 3.6 mm/s in 18 h); the excess per day is the fuel a mission budgets.
* The judged window (``orbit.judge_from_h``, none by default): the same figures counted from that hour to the
  end (``judged_window``), e.g. the second day of a run that learns on the first. It is judged from the given
  hour, whatever the approach did; the station-keeping verdict stays the after-arrival one.
* NMPC times are wall-clock times of ``Nmpc.solve`` (build excluded).
* thrust below drag: where the orbit-mean of |a_drag + a_srp| (over one orbital period centred on the node)
  exceeds the thrust bound, station keeping is not physically possible: those windows are reported
  (``thrust_below_drag_windows_h``, ``thrust_below_drag_hours``), and the verdict and the ``*_judged_m`` errors
  leave them out, with ``orbit.approach_h`` after each (the time the scenario gives a transfer to come back).
* ``identification.phases`` and ``identification.drag_tracking``: the deployed drag against the truth's own
  projection per phase of the atmosphere and per hour (:mod:`cosim.outputs.drag_tracking`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from cosim.master.step import ModeSeries
from cosim.master.workers import peak_memory_mb
from cosim.outputs import drag_tracking
from cosim.outputs.identification_report import format_identification, identification_report
from cosim.outputs.judging import (
    RunContext,
    arrival_time_s,
    deficit_note,
    delta_v_bounds,
    excess_delta_v_per_day,
    guidance_report,
    judged_window,
    start_impulsive_minimum,
    thrust_below_drag,
    unjudged,
    verdict,
)

__all__ = [
    "ModeMetrics",
    "TIMING_KEYS",
    "compute_metrics",
    "format_table",
    "format_markdown_table",
    "metrics_from_json",
    "write_metrics_json",
]


@dataclass(frozen=True)
class ModeMetrics:
    """The thesis's Tables 3-4 rows, and a few more, for one mode."""

    mode: str
    complete: bool
    delta_v_m_s: float
    delta_v_lower_bound_m_s: float
    delta_v_ratio: float
    delta_v_after_approach_m_s: float
    delta_v_lower_bound_after_approach_m_s: float
    delta_v_ratio_after_approach: float
    mean_position_error_m: float
    max_position_error_m: float
    mean_position_error_after_approach_m: float
    max_position_error_after_approach_m: float
    rms_navigation_position_error_m: float
    nmpc_time_mean_ms: float
    nmpc_time_median_ms: float
    nmpc_time_p95_ms: float
    nmpc_failures: int
    model_discovery_time_s: float
    dataset_size_samples: int
    dataset_memory_mb: float
    process_peak_memory_mb: float
    simulated_time_h: float
    wall_time_s: float
    accepted_model_updates: int
    final_coefficients: dict
    nmpc_time_p99_ms: float = math.nan
    nmpc_time_max_ms: float = math.nan
    fallback_fraction: float = math.nan
    station_kept: bool | None = False
    station_kept_reason: str = ""
    arrival_h: float = math.nan
    planned_arrival_h: float = math.nan
    delta_v_floor_m_s: float = math.nan
    delta_v_floor_after_approach_m_s: float = math.nan
    delta_v_floor_ratio_after_approach: float = math.nan
    delta_v_bound_margin_m_s: float = math.nan
    approach_impulsive_minimum_m_s: float = math.nan
    identification: dict = field(default_factory=dict)
    guidance: dict = field(default_factory=dict)
    thrust_below_drag_hours: float = 0.0
    thrust_below_drag_windows_h: list = field(default_factory=list)
    mean_position_error_judged_m: float = math.nan
    max_position_error_judged_m: float = math.nan
    excess_delta_v_per_day_after_approach_m_s: float = math.nan
    judged_window: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def judged(self) -> bool:
        """Whether the run reached its arrival, so that its station keeping was judged at all."""
        return self.station_kept is not None

    @property
    def excess_delta_v_per_day_after_approach_mm_s(self) -> float:
        """The table's unit (metrics.json keeps m/s)."""
        return 1e3 * self.excess_delta_v_per_day_after_approach_m_s


def _nan_stat(fn, x: np.ndarray) -> float:
    return float(fn(x)) if x.size else math.nan


def compute_metrics(
    series: ModeSeries,
    context: RunContext,
    *,
    complete: bool,
    wall_time_s: float,
    worker_peak_memory_mb: float = math.nan,
) -> ModeMetrics:
    """Metrics of one mode from its per-control-node records (see the module docstring for definitions)."""
    t = series.column("time_s").astype(float) if len(series) else np.empty(0)
    err = series.column("position_error") if len(series) else np.empty(0)
    arrival_s = arrival_time_s(series, context)
    after = t >= arrival_s - 1e-6 if math.isfinite(arrival_s) else np.zeros(t.size, dtype=bool)
    i0 = int(np.argmax(after)) if after.any() else -1
    dv = series.column("delta_v").astype(float) if len(series) else np.empty(0)
    floor = series.column("delta_v_floor").astype(float) if len(series) else np.empty(0)
    dv_total = float(dv[-1]) if dv.size else math.nan
    floor_total = float(floor[-1]) if floor.size else math.nan
    bounds = delta_v_bounds(series, dv, i0)
    if i0 >= 0:
        dv_after, floor_after = float(dv[-1] - dv[i0]), float(floor[-1] - floor[i0])
        excess_per_day = excess_delta_v_per_day(dv_after, floor_after, float(t[-1] - t[i0]))
    else:
        dv_after = floor_after = excess_per_day = math.nan
    solve = series.column("nmpc_solve_time").astype(float) if len(series) else np.empty(0)
    times_ms = 1e3 * solve[np.isfinite(solve)]
    failures = int(np.sum(series.column("nmpc_status") == 1)) if len(series) else 0
    max_after = _nan_stat(np.max, err[after])
    windows = thrust_below_drag(series, context.max_thrust_accel, context.library.units.mu if context.library else 0.0)
    recovery_s = max(context.approach_budget_s, context.approach_s)
    judged = after & ~unjudged(t, windows, recovery_s)
    max_judged = _nan_stat(np.max, err[judged])
    guidance = guidance_report(series, context, t, dv)
    # The planned arrival: that of the last plan made before the arrival (the first plan, or its refinement, which
    # chooses the arrival again); and the latest plan's (what is expected, before arrival).
    before = [p for p in series.transfers if not math.isfinite(arrival_s) or p["t0_s"] < arrival_s]
    planned_s = float(before[-1]["t_end_s"]) if before else math.nan
    expected_s = float(series.transfers[-1]["t_end_s"]) if series.transfers else math.nan
    kept, reason = verdict(
        complete,
        max_judged,
        int(judged.sum()),
        context.max_error_after_approach_m,
        arrival_s,
        context.deadline_s,
        expected_s,
    )
    if windows:
        reason += "; " + deficit_note(windows, recovery_s)
    if kept is not True and not guidance.get("transfers") and series.event_counts.get("guidance_transfer_infeasible"):
        reason += (
            "; the guidance found no transfer to the station within the thrust margin "
            f"({series.event_counts['guidance_transfer_infeasible']} attempts: see the guidance events)"
        )
    nav = series.column("navigation_position_error").astype(float) if len(series) else np.empty(0)
    nav = nav[np.isfinite(nav)]
    coefficients = series.records[-1].coefficients if len(series) else np.full(len(context.coefficient_names), np.nan)
    return ModeMetrics(
        mode=series.mode,
        complete=complete,
        delta_v_m_s=dv_total,
        delta_v_lower_bound_m_s=bounds["whole"],
        delta_v_ratio=_ratio(dv_total, bounds["whole"]),
        delta_v_after_approach_m_s=dv_after,
        delta_v_lower_bound_after_approach_m_s=bounds["after"],
        delta_v_ratio_after_approach=_ratio(dv_after, bounds["after"]),
        mean_position_error_m=_nan_stat(np.mean, err),
        max_position_error_m=_nan_stat(np.max, err),
        mean_position_error_after_approach_m=_nan_stat(np.mean, err[after]),
        max_position_error_after_approach_m=max_after,
        rms_navigation_position_error_m=float(np.sqrt(np.mean(nav**2))) if nav.size else math.nan,
        nmpc_time_mean_ms=_nan_stat(np.mean, times_ms),
        nmpc_time_median_ms=_nan_stat(np.median, times_ms),
        nmpc_time_p95_ms=_nan_stat(lambda x: np.percentile(x, 95), times_ms),
        nmpc_failures=failures,
        model_discovery_time_s=float(context.discovery_time_s),
        dataset_size_samples=int(context.dataset_size),
        dataset_memory_mb=context.dataset_bytes / 2**20,
        process_peak_memory_mb=float(np.nanmax([peak_memory_mb(), worker_peak_memory_mb])),
        simulated_time_h=float(t[-1] / 3600.0) if t.size else 0.0,
        wall_time_s=float(wall_time_s),
        accepted_model_updates=len(series.model_updates),
        final_coefficients={k: float(v) for k, v in zip(context.coefficient_names, coefficients, strict=True)},
        nmpc_time_p99_ms=_nan_stat(lambda x: np.percentile(x, 99), times_ms),
        nmpc_time_max_ms=_nan_stat(np.max, times_ms),
        fallback_fraction=failures / times_ms.size if times_ms.size else math.nan,
        station_kept=kept,
        station_kept_reason=reason,
        arrival_h=arrival_s / 3600.0,
        planned_arrival_h=planned_s / 3600.0,
        delta_v_floor_m_s=floor_total,
        delta_v_floor_after_approach_m_s=floor_after,
        delta_v_floor_ratio_after_approach=_ratio(dv_after, floor_after),
        delta_v_bound_margin_m_s=bounds["margin"],
        approach_impulsive_minimum_m_s=start_impulsive_minimum(series),
        identification=_identification(series, context, arrival_s if math.isfinite(arrival_s) else math.inf),
        guidance=guidance,
        thrust_below_drag_hours=float(sum(b - a for a, b in windows)),
        thrust_below_drag_windows_h=[list(w) for w in windows],
        mean_position_error_judged_m=_nan_stat(np.mean, err[judged]),
        max_position_error_judged_m=max_judged,
        excess_delta_v_per_day_after_approach_m_s=excess_per_day,
        judged_window={} if context.judge_from_s is None else judged_window(t, err, dv, floor, context.judge_from_s),
    )


def _identification(series: ModeSeries, context: RunContext, arrival_s: float) -> dict:
    """The identification report, with the drag tracked per phase and per hour (cosim.outputs.drag_tracking)."""
    library = context.library
    if library is None or context.theory is None:
        return {}
    report = identification_report(series, library, context.theory, context.prior_terms, arrival_s)
    columns = drag_tracking.drag_columns(library)
    records = series.records
    if not report or not columns or any(r.a_nongravitational_true is None for r in records):
        return report
    t = np.array([r.time_s for r in records])
    r_true, v_true = np.array([r.r_true for r in records]), np.array([r.v_true for r in records])
    a_ng = np.array([r.a_nongravitational_true for r in records])
    num, den = drag_tracking.projection_terms(library, r_true, v_true, a_ng, t)
    period = drag_tracking.orbital_period(r_true[0], v_true[0], library.units.mu)
    if not math.isfinite(period):
        return report
    hourly = drag_tracking.hourly_truth(t, num, den, period)
    deployed = np.array([r.coefficients for r in records])[:, columns]
    phases = context.phases_h or ((0.0, float(t[-1]) / 3600.0),)
    report["phases"] = drag_tracking.phase_report(t, num, den, deployed, phases, hourly)
    report["drag_tracking"] = drag_tracking.tracking_summary(t, deployed, hourly, arrival_s)
    return report


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 and math.isfinite(a) else math.nan


_ROWS = (
    # After the approach first: the station-keeping questions (how close, at what cost against the bound).
    ("Arrival on station [h]", "arrival_h", "{:.2f}"),
    ("Mean pos. error after approach [m]", "mean_position_error_after_approach_m", "{:.3f}"),
    ("Max pos. error after approach [m]", "max_position_error_after_approach_m", "{:.3f}"),
    ("Delta-v / lower bound after approach", "delta_v_ratio_after_approach", "{:.4f}"),
    ("Excess delta-v per day after approach [mm/s]", "excess_delta_v_per_day_after_approach_mm_s", "{:.4g}"),
    ("Station kept", "station_kept", "{}"),
    ("Hours with thrust below drag", "thrust_below_drag_hours", "{:.2f}"),
    ("Mean pos. error where judged [m]", "mean_position_error_judged_m", "{:.3f}"),
    ("Accepted model updates", "accepted_model_updates", "{:d}"),
    # The whole run, approach included.
    ("Delta-v [m/s]", "delta_v_m_s", "{:.4f}"),
    ("Delta-v lower bound [m/s]", "delta_v_lower_bound_m_s", "{:.4f}"),
    ("Drag impulse (floor) [m/s]", "delta_v_floor_m_s", "{:.4f}"),
    ("Delta-v / lower bound (whole run)", "delta_v_ratio", "{:.4f}"),
    ("Mean position error, whole run [m]", "mean_position_error_m", "{:.2f}"),
    ("Max position error, whole run [m]", "max_position_error_m", "{:.2f}"),
    ("RMS navigation error [m]", "rms_navigation_position_error_m", "{:.3f}"),
    ("Avg. NMPC time [ms]", "nmpc_time_mean_ms", "{:.3f}"),
    ("Median NMPC time [ms]", "nmpc_time_median_ms", "{:.3f}"),
    ("p95 NMPC time [ms]", "nmpc_time_p95_ms", "{:.3f}"),
    ("NMPC failures (fallbacks)", "nmpc_failures", "{:d}"),
    ("Model discovery time [s]", "model_discovery_time_s", "{:.4f}"),
    ("Dataset size [samples]", "dataset_size_samples", "{:d}"),
    ("Dataset memory [MB]", "dataset_memory_mb", "{:.2f}"),
    ("Process peak memory [MB]", "process_peak_memory_mb", "{:.0f}"),
    ("Simulated time [h]", "simulated_time_h", "{:.2f}"),
    ("Wall time [s]", "wall_time_s", "{:.1f}"),
)
# The rows whose values are wall-clock or memory measurements (they move between identical runs).
TIMING_KEYS = frozenset(
    {
        "nmpc_time_mean_ms",
        "nmpc_time_median_ms",
        "nmpc_time_p95_ms",
        "nmpc_time_p99_ms",
        "nmpc_time_max_ms",
        "model_discovery_time_s",
        "process_peak_memory_mb",
        "wall_time_s",
    }
)


#: The judged window's rows (``judged_window``; shown when a mode has one, after the row of _JUDGED_AFTER):
#: label, key, format, scale.
_JUDGED_ROWS = (
    ("Mean pos. error, judged window [m]", "mean_position_error_m", "{:.3f}", 1.0),
    ("Max pos. error, judged window [m]", "max_position_error_m", "{:.3f}", 1.0),
    ("Delta-v / floor, judged window", "delta_v_ratio", "{:.4f}", 1.0),
    ("Excess delta-v per day, judged window [mm/s]", "excess_delta_v_per_day_m_s", "{:.4g}", 1e3),
)


_JUDGED_AFTER = "excess_delta_v_per_day_after_approach_mm_s"


def _judged_rows(results: Mapping[str, ModeMetrics]) -> list[tuple[str, list[str]]]:
    """The judged window's rows, labelled with its hours; none when no mode has a judged window."""
    windows = {m: r.judged_window for m, r in results.items()}
    starts = {w["from_h"] for w in windows.values() if w}
    if not starts:
        return []
    hours = f" (from {min(starts):g} h)" if len(starts) == 1 else ""
    rows = []
    for label, key, fmt, scale in _JUDGED_ROWS:
        cells = []
        for w in windows.values():
            value = w.get(key, math.nan) if w else math.nan
            finite = value is not None and math.isfinite(value)
            cells.append(fmt.format(scale * value) if finite else "nan")
        rows.append((label.replace("judged window", f"judged window{hours}"), cells))
    return rows


def _cell(metrics: ModeMetrics, key: str, fmt: str) -> str:
    value = getattr(metrics, key)
    if key == "station_kept" and value is None:
        return "not judged"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "nan"
    return fmt.format(value)


def format_table(results: Mapping[str, ModeMetrics]) -> str:
    """The side-by-side table of the modes: the after-approach rows first, then the whole run and the timings."""
    modes = list(results)
    width = max(len(r[0]) for r in _ROWS) + 2
    col = max(12, *(len(m) + 2 for m in modes))
    judged = _judged_rows(results)
    width = max(width, *(len(label) + 2 for label, _ in judged)) if judged else width
    head = "Metric".ljust(width) + "".join(m.rjust(col) for m in modes)
    lines = [head, "-" * len(head)]
    for label, key, fmt in _ROWS:
        lines.append(label.ljust(width) + "".join(_cell(results[m], key, fmt).rjust(col) for m in modes))
        if key == _JUDGED_AFTER:
            lines += [label.ljust(width) + "".join(c.rjust(col) for c in cells) for label, cells in judged]
    for m in modes:
        note = results[m].judged_window.get("note")
        if note:
            lines.append(f"JUDGED WINDOW ({m}): {note}")
    incomplete = [m for m in modes if not results[m].complete]
    if incomplete:
        lines.append(f"INCOMPLETE run (interrupted or failed): {', '.join(incomplete)}")
    for m in modes:
        if results[m].complete and results[m].station_kept is False:
            lines.append(f"STATION LOST ({m}): {results[m].station_kept_reason}")
        elif results[m].station_kept is None:
            lines.append(f"NOT JUDGED ({m}): {results[m].station_kept_reason}")
    learned = format_identification({m: results[m].identification for m in modes}, modes)
    phases = format_phases(results)
    return "\n".join(lines) + "".join("\n\n" + part for part in (learned, phases) if part)


def _fmt(value, spec: str = ".4g") -> str:
    if value is None:
        return "never"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v, spec) for v in value) + "]"
    return format(value, spec)


def format_phases(results: Mapping[str, ModeMetrics], markdown: bool = False) -> str:
    """The drag's tracking per phase of the atmosphere (``identification.phases``), every mode."""
    head = ("phase [h]", "truth proj.", "deployed at end", "h to within 10 %", "hourly within 10 %")
    lines = []
    for mode, metrics in results.items():
        phases = metrics.identification.get("phases") if metrics.identification else None
        if not phases:
            continue
        tracking = metrics.identification.get("drag_tracking", {})
        n, k = tracking.get("hours_after_approach", 0), tracking.get("hours_within_10_percent", 0)
        title = (
            f"Drag tracking, {mode} (canonical units; the deployed drag against the truth's projection along the "
            f"flown trajectory): within 10 % of the hourly truth at {k} of {n} hours after the approach"
        )
        rows = [
            (
                f"{p['start_h']:g}-{p['end_h']:g}",
                _fmt(p["truth_projection_drag"]),
                _fmt(p["deployed_drag_at_end"]),
                _fmt(p["hours_to_within_10_percent"], ".2f"),
                f"{p['hours_within_10_percent_of_hourly_truth']} of {p['hours']}",
            )
            for p in phases
        ]
        if markdown:
            lines += [f"{title}.", "", "| " + " | ".join(head) + " |", "|" + " ---: |" * len(head)]
            lines += ["| " + " | ".join(row) + " |" for row in rows] + [""]
        else:
            lines += [title, "  " + "".join(h.rjust(19) for h in head)]
            lines += ["  " + "".join(c.rjust(19) for c in row) for row in rows]
    return "\n".join(lines)


def format_markdown_table(results: Mapping[str, ModeMetrics]) -> str:
    """The same rows as :func:`format_table`, as a Markdown table (the report's)."""
    modes = list(results)
    lines = ["| Metric | " + " | ".join(modes) + " |", "| --- |" + " ---: |" * len(modes)]
    judged = _judged_rows({m: results[m] for m in modes})
    for label, key, fmt in _ROWS:
        lines.append(f"| {label} | " + " | ".join(_cell(results[m], key, fmt) for m in modes) + " |")
        if key == _JUDGED_AFTER:
            lines += [f"| {label} | " + " | ".join(cells) + " |" for label, cells in judged]
    return "\n".join(lines)


def metrics_from_json(doc: Mapping) -> dict[str, ModeMetrics]:
    """The modes' metrics back from a ``metrics.json`` document (null, an empty statistic, becomes NaN)."""
    names = {f.name for f in fields(ModeMetrics)}
    out = {}
    for mode, values in doc.items():
        if mode == "run" or not isinstance(values, Mapping):
            continue
        known: dict[str, Any] = {
            k: (v if k == "station_kept" else math.nan if v is None else v) for k, v in values.items() if k in names
        }
        out[mode] = ModeMetrics(**known)
    return out


def write_metrics_json(path: str | Path, results: Mapping[str, ModeMetrics], extra: Mapping | None = None) -> Path:
    """``metrics.json``: one object per mode keyed by the mode's name, plus run information."""
    path = Path(path)
    doc = {m: r.as_dict() for m, r in results.items()}
    if extra:
        doc["run"] = dict(extra)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Strict JSON: a value that is not a number (an empty statistic) is null, never a bare NaN.
    path.write_text(json.dumps(_strict(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path


def _strict(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value
