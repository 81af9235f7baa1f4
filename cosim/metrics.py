"""Metric definitions for a station-keeping run, the side-by-side table and ``metrics.json``.

Definitions (SI units; each key names its unit):

* position error: |r_truth - r_reference| at every control node. Errors are truth minus reference, never
  estimate minus reference. "After the approach" means t >= ``approach_h`` of the scenario.
* ``max_position_error_after_approach_m``: the largest of those errors over every control node with
  t >= ``approach_h`` (the node at ``approach_h`` included, the end of the run included). It is the truth's
  error, so it includes what the navigation noise makes the controller do, the settling after each model
  update and any outlier step; it is not a percentile. It is what the station-keeping verdict compares with
  ``orbit.max_error_after_approach_m``.
* ``delta_v_m_s``: the plant's own integral of |u| dt (the truth FMU output ``delta_v``).
* ``delta_v_lower_bound_m_s``: for the natural reference, the integral of |a_drag + a_srp| dt along the
  flight, from the plant's own outputs (trapezoidal rule over the sensor sub-steps): the thrust that exactly
  cancels the non-gravitational forces, with nothing spent on the approach; for a hovering reference the
  integral of |a_kin - a_natural|, the thrust that holds the body-fixed point (``cosim.loop``).
* ``excess_delta_v_per_day_after_approach_m_s``: (delta-v - lower bound) after the approach per day of it, the
  absolute excess over the floor. A ratio to the floor says little where the floor is small (a small body's
  SRP: 3.6 mm/s in 18 h); the excess per day is the fuel a mission budgets.
* The judged window (``orbit.judge_from_h``, none by default): the same figures counted from that hour to the
  end (``judged_window``), e.g. the second day of a run that learns on the first. It is judged from the given
  hour, whatever the approach did; the station-keeping verdict stays the after-approach one.
* NMPC times are wall-clock times of ``Nmpc.solve`` (build excluded).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.identification_report import format_identification, identification_report
from cosim.step import ModeSeries

__all__ = [
    "ModeMetrics",
    "RunContext",
    "TIMING_KEYS",
    "compute_metrics",
    "format_table",
    "format_markdown_table",
    "metrics_from_json",
    "write_metrics_json",
    "peak_memory_mb",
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
    station_kept: bool = False
    station_kept_reason: str = ""
    identification: dict = field(default_factory=dict)
    guidance: dict = field(default_factory=dict)
    excess_delta_v_per_day_after_approach_m_s: float = math.nan
    judged_window: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def judged(self) -> bool:
        """Whether the run reached beyond the approach, so that its station keeping was judged at all."""
        return self.station_kept or self.station_kept_reason != NOT_JUDGED

    @property
    def excess_delta_v_per_day_after_approach_mm_s(self) -> float:
        """The table's unit (metrics.json keeps m/s)."""
        return 1e3 * self.excess_delta_v_per_day_after_approach_m_s


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far [MiB] (NaN where the platform cannot tell)."""
    try:
        import resource
    except ImportError:  # pragma: no cover (Windows)
        return math.nan
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def _nan_stat(fn, x: np.ndarray) -> float:
    return float(fn(x)) if x.size else math.nan


@dataclass(frozen=True)
class RunContext:
    """What the metrics need beyond a mode's series: the approach time and the commissioning figures."""

    approach_s: float
    coefficient_names: tuple[str, ...]
    discovery_time_s: float = math.nan
    dataset_size: int = 0
    dataset_bytes: int = 0
    # the station-keeping verdict's tolerance (orbit.max_error_after_approach_m)
    max_error_after_approach_m: float = 50.0
    # for the identification report (cosim.identification_report): the library, its theoretical
    # coefficients and the terms the navigation prior contains; without a library there is no report
    library: CandidateLibrary | None = None
    theory: np.ndarray | None = None
    prior_terms: frozenset[str] = frozenset()
    # for the approach's independent lower bound (guidance_report): the thrust bound and the planning step
    max_thrust_accel: float = 0.0
    plan_step_s: float = 300.0
    # the judged window's start (orbit.judge_from_h, in s); None: no judged window
    judge_from_s: float | None = None


#: The verdict's reason when the run ended within the approach: not judged, which is not a lost station.
NOT_JUDGED = "the run ended before the approach did: nothing after the approach to judge"


def verdict(complete: bool, max_error_after_approach_m: float, n_after: int, tolerance_m: float) -> tuple[bool, str]:
    """Was station kept? Only a complete run whose error stayed within the tolerance after the approach."""
    if not complete:
        return False, "the run did not complete"
    if n_after == 0:
        return False, NOT_JUDGED
    if not math.isfinite(max_error_after_approach_m) or max_error_after_approach_m > tolerance_m:
        return False, (
            f"the error after the approach reached {max_error_after_approach_m:.4g} m, more than "
            f"orbit.max_error_after_approach_m = {tolerance_m:g} m"
        )
    return True, (
        f"the error after the approach stayed within {tolerance_m:g} m (max {max_error_after_approach_m:.3g} m)"
    )


def _excess_per_day(dv: float, floor: float, seconds: float) -> float:
    return (dv - floor) * 86400.0 / seconds if seconds > 0.0 else math.nan


def judged_window(t: np.ndarray, err: np.ndarray, dv: np.ndarray, lb: np.ndarray, start_s: float) -> dict:
    """The figures of the window t >= ``start_s`` to the end (see the module docstring); an empty window (the
    run ended before it began) says so, with NaN figures."""
    inside = t >= start_s - 1e-9
    out: dict = {"from_h": start_s / 3600.0, "to_h": float(t[-1] / 3600.0) if t.size else math.nan}
    if int(inside.sum()) < 2:
        nan = math.nan
        out.update(
            mean_position_error_m=nan,
            max_position_error_m=nan,
            delta_v_m_s=nan,
            delta_v_lower_bound_m_s=nan,
            delta_v_ratio=nan,
            excess_delta_v_per_day_m_s=nan,
            note=f"empty: the run ended at {out['to_h']:.4g} h, before the judged window's start",
        )
        return out
    i0 = int(np.argmax(inside))
    flown, floor = float(dv[-1] - dv[i0]), float(lb[-1] - lb[i0])
    out.update(
        mean_position_error_m=float(np.mean(err[inside])),
        max_position_error_m=float(np.max(err[inside])),
        delta_v_m_s=flown,
        delta_v_lower_bound_m_s=floor,
        delta_v_ratio=flown / floor if floor > 0 else math.nan,
        excess_delta_v_per_day_m_s=_excess_per_day(flown, floor, float(t[-1] - t[i0])),
    )
    return out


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
    after = t >= context.approach_s
    dv = series.column("delta_v").astype(float) if len(series) else np.empty(0)
    lb = series.column("delta_v_lower_bound").astype(float) if len(series) else np.empty(0)
    dv_total = float(dv[-1]) if dv.size else math.nan
    lb_total = float(lb[-1]) if lb.size else math.nan
    if after.any():
        i0 = int(np.argmax(after))
        dv_after, lb_after = float(dv[-1] - dv[i0]), float(lb[-1] - lb[i0])
        excess_per_day = _excess_per_day(dv_after, lb_after, float(t[-1] - t[i0]))
    else:
        dv_after = lb_after = excess_per_day = math.nan
    solve = series.column("nmpc_solve_time").astype(float) if len(series) else np.empty(0)
    times_ms = 1e3 * solve[np.isfinite(solve)]
    failures = int(np.sum(series.column("nmpc_status") == 1)) if len(series) else 0
    max_after = _nan_stat(np.max, err[after])
    kept, reason = verdict(complete, max_after, int(after.sum()), context.max_error_after_approach_m)
    guidance = guidance_report(series, context, t, dv)
    arrival_h = guidance.get("approach_end_h", math.nan)
    planned_h = guidance.get("approach_planned_end_h", math.nan)
    approach_h = context.approach_s / 3600.0
    if not kept and arrival_h > approach_h + 1e-9:
        # Say why: the planned transfer itself arrives after the approach time (none exists within it).
        reason += (
            f"; the guidance's transfer arrived only at {arrival_h:.2f} h, after the {approach_h:g} h "
            "approach (no transfer exists in that time within the thrust margin: see the guidance events)"
        )
    elif not kept and planned_h > approach_h + 1e-9:
        reason += (
            f"; the guidance's transfer is planned to arrive at {planned_h:.2f} h, after the {approach_h:g} h "
            "approach and after the run's end (no transfer exists in the approach time within the thrust margin: "
            "see the guidance events)"
        )
    elif not kept and not guidance.get("transfers") and series.event_counts.get("guidance_transfer_infeasible"):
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
        delta_v_lower_bound_m_s=lb_total,
        delta_v_ratio=dv_total / lb_total if lb_total > 0 else math.nan,
        delta_v_after_approach_m_s=dv_after,
        delta_v_lower_bound_after_approach_m_s=lb_after,
        delta_v_ratio_after_approach=dv_after / lb_after if lb_after > 0 else math.nan,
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
        identification=(
            identification_report(series, context.library, context.theory, context.prior_terms, context.approach_s)
            if context.library is not None and context.theory is not None
            else {}
        ),
        guidance=guidance,
        excess_delta_v_per_day_after_approach_m_s=excess_per_day,
        judged_window={} if context.judge_from_s is None else judged_window(t, err, dv, lb, context.judge_from_s),
    )


def guidance_report(series: ModeSeries, context: RunContext, t: np.ndarray, dv: np.ndarray) -> dict:
    """The planned transfers, and what the approach cost against an independent lower bound.

    The approach runs from the first plan's start to the end of the last plan that replaced it before it
    ended (the guidance remakes its first plan once the navigation has converged); ``approach_delta_v_m_s`` is
    the delta-v flown over it (between the control nodes nearest to its ends).

    ``approach_lower_bound_m_s`` is computed here, apart from the flight software, with the truth: the
    guidance's planning problem (:func:`controllers.guidance.transfer.plan_transfer`) from the *true* relative
    state at the start, over the same time, with the *truth's* drag and SRP along the reference, solved with
    the full thrust bound. No transfer within the bound in that time costs less (in the planner's HCW model;
    where drag does the work, an orbit too high, it is below the drag integral). ``approach_delta_v_ratio``
    is the ratio of the two.
    """
    from controllers.guidance.guidance import gravity_gradient_rtn
    from controllers.guidance.transfer import TransferConfig, plan_transfer
    from controllers.kernel.frames import rtn_basis
    from controllers.kernel.relative_motion import orbital_rate, stiffness_from_gradient, to_curvilinear

    transfers = series.transfers
    out: dict = {"transfers": [dict(x) for x in transfers]}
    if not transfers or not dv.size:
        return out
    first = last = transfers[0]
    for later in transfers[1:]:
        if later["t0_s"] < last["t_end_s"]:
            last = later
    i0 = int(np.searchsorted(t, first["t0_s"] - 1e-6))
    i1 = int(np.searchsorted(t, last["t_end_s"] - 1e-6))
    if i1 >= t.size:
        out.update(approach_complete=False, approach_planned_end_h=float(last["t_end_s"] / 3600.0))
        return out
    flown = float(dv[i1] - dv[i0])
    out.update(approach_complete=True, approach_end_h=float(t[i1] / 3600.0), approach_delta_v_m_s=flown)
    records = series.records
    if any(r.a_nongravitational_true is None for r in records[i0:i1]) or context.max_thrust_accel <= 0.0:
        return out
    ref = np.array([np.concatenate([r.r_reference, r.v_reference]) for r in records[i0 : i1 + 1]])
    truth = np.array([np.concatenate([r.r_true, r.v_true]) for r in records[i0 : i1 + 1]])
    a_ng = np.array([r.a_nongravitational_true for r in records[i0 : i1 + 1]])
    d_rtn = np.einsum("kij,kj->ki", rtn_basis(ref[:, :3], ref[:, 3:]), a_ng)
    step = float(t[1] - t[0]) if t.size > 1 else 60.0
    plan_step = float(context.plan_step_s)
    stride = max(1, round(plan_step / step))
    m = max(1, (i1 - i0) // stride)
    # The mean truth disturbance over each planning step (the planner holds it constant there).
    d_plan = np.array([d_rtn[j * stride : (j + 1) * stride].mean(axis=0) for j in range(m)])
    config = TransferConfig(duration_s=m * stride * step, plan_step_s=stride * step, max_duration_factor=1.0)
    s0 = to_curvilinear(truth[0] - ref[0], ref[0])[0]  # the planner's coordinates
    # The planner's linear model with the truth's field: the library's gravitational terms at their
    # theoretical coefficients (the truth's own gravity and J2 here), along the reference.
    plan_times = t[i0 : i1 + 1 : stride][:m]  # the plant's t = 0 is the library epoch
    stiffness = (
        stiffness_from_gradient(gravity_gradient_rtn(context.library, context.theory, ref[::stride][:m], plan_times))
        if context.library is not None and context.theory is not None
        else None
    )
    plan, messages = plan_transfer(
        float(t[i0]), s0, float(orbital_rate(ref[:1])[0]), context.max_thrust_accel, d_plan, config, stiffness
    )
    if plan is None or not math.isfinite(plan.delta_v_lower_bound):
        out["approach_lower_bound_note"] = "; ".join(messages) or "no bound"
        return out
    bound = plan.delta_v_lower_bound
    out.update(approach_lower_bound_m_s=bound, approach_delta_v_ratio=flown / bound if bound > 0 else math.nan)
    return out


_ROWS = (
    # After the approach first: the station-keeping questions (how close, at what cost against the bound).
    ("Mean pos. error after approach [m]", "mean_position_error_after_approach_m", "{:.3f}"),
    ("Max pos. error after approach [m]", "max_position_error_after_approach_m", "{:.3f}"),
    ("Delta-v / lower bound after approach", "delta_v_ratio_after_approach", "{:.4f}"),
    ("Excess delta-v per day after approach [mm/s]", "excess_delta_v_per_day_after_approach_mm_s", "{:.4g}"),
    ("Station kept", "station_kept", "{}"),
    ("Accepted model updates", "accepted_model_updates", "{:d}"),
    # The whole run, approach included.
    ("Delta-v [m/s]", "delta_v_m_s", "{:.4f}"),
    ("Delta-v lower bound [m/s]", "delta_v_lower_bound_m_s", "{:.4f}"),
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
    ("Delta-v / lower bound, judged window", "delta_v_ratio", "{:.4f}", 1.0),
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
        if results[m].complete and not results[m].station_kept:
            verdict = "STATION LOST" if results[m].judged else "NOT JUDGED"
            lines.append(f"{verdict} ({m}): {results[m].station_kept_reason}")
    learned = format_identification({m: results[m].identification for m in modes}, modes)
    return "\n".join(lines) + ("\n\n" + learned if learned else "")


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
        known: dict[str, Any] = {k: (math.nan if v is None else v) for k, v in values.items() if k in names}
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
