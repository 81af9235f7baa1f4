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

from controllers.kernel.library import CandidateLibrary
from cosim.master.bound import impulsive_minimum, window_bounds
from cosim.master.step import ModeSeries
from cosim.master.workers import peak_memory_mb
from cosim.outputs import drag_tracking
from cosim.outputs.identification_report import format_identification, identification_report

__all__ = [
    "ModeMetrics",
    "RunContext",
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


@dataclass(frozen=True)
class RunContext:
    """What the metrics need beyond a mode's series: when station keeping is judged from without a planned
    transfer (``approach_s``), the arrival's deadline (``deadline_s``, None for "auto"), and the commissioning
    figures."""

    approach_s: float
    coefficient_names: tuple[str, ...]
    discovery_time_s: float = math.nan
    dataset_size: int = 0
    dataset_bytes: int = 0
    # the station-keeping verdict's tolerance (orbit.max_error_after_approach_m)
    max_error_after_approach_m: float = 50.0
    # for the identification report (cosim.outputs.identification_report): the library, its theoretical
    # coefficients and the terms the navigation prior contains; without a library there is no report
    library: CandidateLibrary | None = None
    theory: np.ndarray | None = None
    prior_terms: frozenset[str] = frozenset()
    # for the approach's independent lower bound (guidance_report): the thrust bound and the planning step
    max_thrust_accel: float = 0.0
    plan_step_s: float = 300.0
    deadline_s: float | None = None
    # the atmosphere's phases [start_h, end_h] for the drag tracking (cosim.world.truth_atmosphere)
    phases_h: tuple[tuple[float, float], ...] = ()
    # the time a transfer may take (the deadline, or guidance.max_approach_h): how long after a window of thrust
    # below drag the run is not judged
    approach_budget_s: float = 0.0
    # the judged window's start (orbit.judge_from_h, in s); None: no judged window
    judge_from_s: float | None = None
    # the guidance plans a transfer (guidance.plan_transfer with a budget): until it has, there is no arrival
    expects_transfer: bool = False


#: The verdict's reason (its start) when the run ended before arrival: not judged, which is not a lost station.
NOT_JUDGED = "not judged: the run ended before arrival"


def arrival_time_s(series: ModeSeries, context: RunContext) -> float:
    """When station keeping is judged from [s]: the guidance's first arrival; without any planned transfer the
    context's ``approach_s``; NaN when a transfer was planned and never ended (the run ended before arrival)."""
    if series.arrivals:
        return float(series.arrivals[0]["arrival_s"])
    if series.transfers or context.expects_transfer:
        return math.nan  # planned and not ended, or the run ended before the guidance's first plan
    return float(context.approach_s)


def verdict(
    complete: bool,
    max_error_after_approach_m: float,
    n_after: int,
    tolerance_m: float,
    arrival_s: float = 0.0,
    deadline_s: float | None = None,
    planned_arrival_s: float = math.nan,
) -> tuple[bool | None, str]:
    """Was station kept? True: the run completed, arrived (by the deadline, if any) and its error stayed within
    the tolerance from the arrival on; False: it did not; None: not judged (the run ended before arrival)."""
    if not complete:
        return False, "the run did not complete"
    expected = arrival_s if math.isfinite(arrival_s) else planned_arrival_s
    if deadline_s is not None and expected > deadline_s + 1e-6:
        what = "arrived" if math.isfinite(arrival_s) else "the guidance plans to arrive"
        return False, (
            f"{what} at {expected / 3600.0:.2f} h, "
            f"after the deadline orbit.approach_h = {deadline_s / 3600.0:g} h (no transfer exists in that time within "
            "the thrust margin: see the guidance events)"
        )
    if not math.isfinite(arrival_s) or n_after == 0:
        planned = (
            f" (the guidance plans to arrive at {planned_arrival_s / 3600.0:.2f} h)"
            if math.isfinite(planned_arrival_s)
            else ""
        )
        return None, f"{NOT_JUDGED}{planned}"
    if not math.isfinite(max_error_after_approach_m) or max_error_after_approach_m > tolerance_m:
        return False, (
            f"the error after the arrival at {arrival_s / 3600.0:.2f} h reached {max_error_after_approach_m:.4g} m, "
            f"more than orbit.max_error_after_approach_m = {tolerance_m:g} m"
        )
    return True, (
        f"the error after the arrival at {arrival_s / 3600.0:.2f} h stayed within {tolerance_m:g} m "
        f"(max {max_error_after_approach_m:.3g} m)"
    )


def _excess_per_day(dv: float, floor: float, seconds: float) -> float:
    return (dv - floor) * 86400.0 / seconds if seconds > 0.0 else math.nan


def judged_window(t: np.ndarray, err: np.ndarray, dv: np.ndarray, floor_series: np.ndarray, start_s: float) -> dict:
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
            delta_v_floor_m_s=nan,
            delta_v_ratio=nan,
            excess_delta_v_per_day_m_s=nan,
            note=f"empty: the run ended at {out['to_h']:.4g} h, before the judged window's start",
        )
        return out
    i0 = int(np.argmax(inside))
    flown, floor = float(dv[-1] - dv[i0]), float(floor_series[-1] - floor_series[i0])
    out.update(
        mean_position_error_m=float(np.mean(err[inside])),
        max_position_error_m=float(np.max(err[inside])),
        delta_v_m_s=flown,
        delta_v_floor_m_s=floor,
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
    arrival_s = arrival_time_s(series, context)
    after = t >= arrival_s - 1e-6 if math.isfinite(arrival_s) else np.zeros(t.size, dtype=bool)
    i0 = int(np.argmax(after)) if after.any() else -1
    dv = series.column("delta_v").astype(float) if len(series) else np.empty(0)
    floor = series.column("delta_v_floor").astype(float) if len(series) else np.empty(0)
    dv_total = float(dv[-1]) if dv.size else math.nan
    floor_total = float(floor[-1]) if floor.size else math.nan
    bounds = _bounds(series, dv, i0)
    if i0 >= 0:
        dv_after, floor_after = float(dv[-1] - dv[i0]), float(floor[-1] - floor[i0])
        excess_per_day = _excess_per_day(dv_after, floor_after, float(t[-1] - t[i0]))
    else:
        dv_after = floor_after = excess_per_day = math.nan
    solve = series.column("nmpc_solve_time").astype(float) if len(series) else np.empty(0)
    times_ms = 1e3 * solve[np.isfinite(solve)]
    failures = int(np.sum(series.column("nmpc_status") == 1)) if len(series) else 0
    max_after = _nan_stat(np.max, err[after])
    windows = thrust_below_drag(series, context.max_thrust_accel, context.library.units.mu if context.library else 0.0)
    recovery_s = max(context.approach_budget_s, context.approach_s)
    judged = after & ~_unjudged(t, windows, recovery_s)
    max_judged = _nan_stat(np.max, err[judged])
    guidance = guidance_report(series, context, t, dv)
    # The first plan's arrival (what was planned), and the latest plan's (what is expected, before arrival).
    planned_s = float(series.transfers[0]["t_end_s"]) if series.transfers else math.nan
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
        reason += "; " + _deficit_note(windows, recovery_s)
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
        approach_impulsive_minimum_m_s=_impulsive_minimum(series),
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


def thrust_below_drag(series: ModeSeries, max_thrust_accel: float, mu: float) -> list[tuple[float, float]]:
    """The [start_h, end_h] windows where the orbit-mean |a_drag + a_srp| exceeds the thrust bound (mu: the
    body's GM [m^3/s^2], for the period; none where it is not known)."""
    records = series.records
    if (
        max_thrust_accel <= 0.0
        or mu <= 0.0
        or len(records) < 2
        or any(r.a_nongravitational_true is None for r in records)
    ):
        return []
    t = np.array([r.time_s for r in records])
    a = np.linalg.norm(np.array([r.a_nongravitational_true for r in records]), axis=1)
    period = drag_tracking.orbital_period(records[0].r_true, records[0].v_true, mu)
    if not math.isfinite(period):
        return []  # no orbit to average over (an unbound, hovering state)
    c = np.concatenate([[0.0], np.cumsum(a)])
    lo = np.searchsorted(t, t - 0.5 * period, side="left")
    hi = np.searchsorted(t, t + 0.5 * period, side="right")
    mean = (c[hi] - c[lo]) / (hi - lo)
    over = mean > max_thrust_accel
    windows: list[tuple[float, float]] = []
    for k in np.flatnonzero(over):
        if windows and k > 0 and over[k - 1]:
            windows[-1] = (windows[-1][0], float(t[k]) / 3600.0)
        else:
            windows.append((float(t[k]) / 3600.0, float(t[k]) / 3600.0))
    return windows


def _unjudged(t: np.ndarray, windows: list[tuple[float, float]], recovery_s: float) -> np.ndarray:
    out = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        out |= (t >= a * 3600.0) & (t <= b * 3600.0 + recovery_s)
    return out


def _deficit_note(windows: list[tuple[float, float]], recovery_s: float) -> str:
    spans = ", ".join(f"from {a:.2f} h to {b:.2f} h" for a, b in windows)
    return (
        f"thrust below drag {spans} (the orbit-mean drag above the thrust bound): not judged there, nor for the "
        f"{recovery_s / 3600.0:g} h approach budget after"
    )


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 and math.isfinite(a) else math.nan


def _bounds(series: ModeSeries, dv: np.ndarray, i0: int) -> dict[str, float]:
    """The delta-v lower bound of the whole run and after the arrival (node i0, -1: none), and the smallest
    margin delta_v - bound over every node counted from the start and from the arrival (:mod:`cosim.master.bound`)."""
    out = {"whole": math.nan, "after": math.nan, "margin": math.nan}
    if not len(series):
        return out
    work = series.column("orbital_work").astype(float)
    if not np.isfinite(work).all():  # a series from before the bound was recorded
        return out
    v = series.column("v_true").astype(float)
    from_start = window_bounds(v, work, 0)
    # every node after the window's first (where both are zero)
    margins = [float(np.min(dv[1:] - from_start[1:]))] if len(dv) > 1 else []
    whole = float(from_start[-1])
    if i0 >= 0:
        approach = float(from_start[i0])
        from_arrival = window_bounds(v, work, i0)
        if i0 + 1 < len(dv):
            margins.append(float(np.min(dv[i0 + 1 :] - dv[i0] - from_arrival[i0 + 1 :])))
        # The windows [0, arrival] and [arrival, end] are disjoint: their bounds add up (the larger of that and
        # the whole run's own bound is a bound too).
        whole = max(whole, approach + float(from_arrival[-1]))
        out["after"] = float(from_arrival[-1])
    out.update(whole=whole, margin=min(margins, default=math.nan))
    return out


def _impulsive_minimum(series: ModeSeries) -> float:
    """The impulsive HCW minimum of the truth's relative state at the start
    (:func:`cosim.master.bound.impulsive_minimum`)."""
    if not len(series):
        return math.nan
    from controllers.kernel.frames import to_rtn
    from controllers.kernel.relative_motion import orbital_rate

    r0 = series.records[0]
    ref = np.concatenate([r0.r_reference, r0.v_reference])
    n = float(orbital_rate(ref[None, :])[0])
    dr = r0.position_error_rtn
    # The velocity relative to the rotating frame: RTN components less the frame's rotation (n about N).
    dv = to_rtn(r0.v_true - r0.v_reference, r0.r_reference, r0.v_reference) - n * np.array([-dr[1], dr[0], 0.0])
    return impulsive_minimum(dr, dv, n)[0]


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
