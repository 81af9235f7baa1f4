"""What station keeping is judged on: the arrival, the verdict, the windows left out, and the delta-v bounds.

The metrics (:mod:`cosim.outputs.metrics`, whose docstring defines each key) are computed from a mode's series
and a :class:`RunContext`; this module holds the judgement's parts they are made of:

* :func:`arrival_time_s` and :func:`verdict`: from when station keeping is judged, and whether it was kept;
* :func:`judged_window`: the figures of ``orbit.judge_from_h`` to the end;
* :func:`thrust_below_drag`: the windows where no controller within the thrust bound can hold the station,
  left out of the verdict (:func:`unjudged`, :func:`deficit_note`);
* :func:`delta_v_bounds` (the energy bound, :mod:`cosim.master.bound`), :func:`start_impulsive_minimum` and
  :func:`guidance_report` (the approach against an independent lower bound, computed with the truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.master.bound import impulsive_minimum, window_bounds
from cosim.master.step import ModeSeries
from cosim.outputs import drag_tracking

__all__ = [
    "RunContext",
    "NOT_JUDGED",
    "arrival_time_s",
    "verdict",
    "excess_delta_v_per_day",
    "judged_window",
    "thrust_below_drag",
    "unjudged",
    "deficit_note",
    "delta_v_bounds",
    "start_impulsive_minimum",
    "guidance_report",
]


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


def excess_delta_v_per_day(dv: float, floor: float, seconds: float) -> float:
    return (dv - floor) * 86400.0 / seconds if seconds > 0.0 else math.nan


def judged_window(t: np.ndarray, err: np.ndarray, dv: np.ndarray, floor_series: np.ndarray, start_s: float) -> dict:
    """The figures of the window t >= ``start_s`` to the end (see :mod:`cosim.outputs.metrics`); an empty window (the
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
        excess_delta_v_per_day_m_s=excess_delta_v_per_day(flown, floor, float(t[-1] - t[i0])),
    )
    return out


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


def unjudged(t: np.ndarray, windows: list[tuple[float, float]], recovery_s: float) -> np.ndarray:
    out = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        out |= (t >= a * 3600.0) & (t <= b * 3600.0 + recovery_s)
    return out


def deficit_note(windows: list[tuple[float, float]], recovery_s: float) -> str:
    spans = ", ".join(f"from {a:.2f} h to {b:.2f} h" for a, b in windows)
    return (
        f"thrust below drag {spans} (the orbit-mean drag above the thrust bound): not judged there, nor for the "
        f"{recovery_s / 3600.0:g} h approach budget after"
    )


def delta_v_bounds(series: ModeSeries, dv: np.ndarray, i0: int) -> dict[str, float]:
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


def start_impulsive_minimum(series: ModeSeries) -> float:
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
