"""How closely, and how late, the deployed drag follows the truth's: a time-resolved truth projection.

The identified drag coefficient xi multiplies the library's drag field f(x) (``controllers.kernel.library``:
exp(-(h - h_ref)/H) |v_rel| v_rel, canonical units). The truth's drag is never of that shape (the truth's
density is NRLMSIS, or a table with several bands), so the coefficient an ideal identification would hold over
a stretch of the flown trajectory is the least-squares projection of the truth's non-gravitational
acceleration onto that field (the plant's ``a_drag + a_srp``, from the step records)::

    xi_truth = sum_k f(x_k) . a_k / sum_k f(x_k) . f(x_k)          (per axis for a per-axis library)

summed over the control nodes of the stretch. With drag alone (no SRP) it is the drag's own projection.

* :func:`hourly_truth`: the projection over one orbital period centred on each whole hour of the run (an
  orbit, so that the day-night and latitude swing of the density along the orbit, which one coefficient cannot
  follow, averages out; every hour, so that a storm's rise shows). Near the ends the window is clipped.
* :func:`phase_report`: per phase of the atmosphere (``cosim.world.truth_atmosphere.atmosphere_phases_h``):
  the projection over the phase, the deployed drag at its end, and how long after its start the deployed drag
  came within 10 % of the phase's projection and stayed there to its end (None if it did not).
* :func:`tracking_summary`: the hours after the approach at which the deployed drag is within 10 % of the
  hourly truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controllers.kernel.library import CandidateLibrary

__all__ = [
    "TOLERANCE",
    "drag_columns",
    "projection_terms",
    "orbital_period",
    "hourly_truth",
    "phase_report",
    "tracking_summary",
    "HourlyDragTruth",
]

TOLERANCE = 0.10  # "within 10 %" of the truth projection


def drag_columns(library: CandidateLibrary) -> list[int]:
    """The coefficient indices of the library's drag term (empty without one)."""
    if "drag" not in library.term_names:
        return []
    k = library.index("drag")
    return [3 * k, 3 * k + 1, 3 * k + 2] if library.per_axis else [k]


def projection_terms(
    library: CandidateLibrary, r: np.ndarray, v: np.ndarray, a_ng: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per node, f . a and f . f of the drag field (canonical units), shape (n, 1) or (n, 3) per axis."""
    units = library.units
    states = units.state_to_canonical(np.column_stack([r, v]))
    accel = units.acceleration_to_canonical(np.asarray(a_ng, dtype=float))
    f = library.evaluate(states, units.time_to_canonical(np.asarray(t, dtype=float)))[:, library.index("drag"), :]
    if library.per_axis:
        return f * accel, f * f
    return np.sum(f * accel, axis=1, keepdims=True), np.sum(f * f, axis=1, keepdims=True)


def orbital_period(r: np.ndarray, v: np.ndarray, mu: float) -> float:
    """The Keplerian period [s] of the state (r, v) (vis-viva semi-major axis); ``math.inf`` when the state is
    not bound (a hovering point on a rotating small body has more than escape speed in the inertial frame)."""
    energy = 2.0 / float(np.linalg.norm(r)) - float(np.dot(v, v)) / mu
    if energy <= 0.0:
        return math.inf
    return 2.0 * math.pi * math.sqrt((1.0 / energy) ** 3 / mu)


def hourly_truth(t: np.ndarray, num: np.ndarray, den: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The orbit-centred projection at every whole hour of ``t`` [s]: (hour times [s], values (m, columns))."""
    if t.size == 0:
        return np.empty(0), np.empty((0, num.shape[1] if num.ndim == 2 else 1))
    marks = 3600.0 * np.arange(math.ceil(t[0] / 3600.0), math.floor(t[-1] / 3600.0) + 1)
    cn = np.vstack([np.zeros((1, num.shape[1])), np.cumsum(num, axis=0)])
    cd = np.vstack([np.zeros((1, den.shape[1])), np.cumsum(den, axis=0)])
    lo = np.searchsorted(t, marks - 0.5 * period_s, side="left")
    hi = np.searchsorted(t, marks + 0.5 * period_s, side="right")
    d = cd[hi] - cd[lo]
    values = np.divide(cn[hi] - cn[lo], d, out=np.full_like(d, np.nan), where=d > 0)
    return marks, values


def _within(deployed: np.ndarray, truth: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.all(np.abs(deployed / truth - 1.0) <= TOLERANCE, axis=-1)


def _value(x: np.ndarray) -> float | list[float] | None:
    values = [float(v) if math.isfinite(v) else None for v in np.atleast_1d(x)]
    return values[0] if len(values) == 1 else values  # type: ignore[return-value]


def phase_report(
    t: np.ndarray,
    num: np.ndarray,
    den: np.ndarray,
    deployed: np.ndarray,
    phases_h: Sequence[tuple[float, float]],
    hourly: tuple[np.ndarray, np.ndarray],
) -> list[dict]:
    """One entry per phase: start_h, end_h, truth_projection_drag, deployed_drag_at_end,
    hours_to_within_10_percent, and the fraction of its hourly truths the deployed drag is within 10 % of.

    ``deployed`` is the deployed drag coefficient(s) at every node, (n, columns).
    """
    marks, values = hourly
    out = []
    for start_h, end_h in phases_h:
        sel = (t >= start_h * 3600.0) & (t < end_h * 3600.0 if end_h * 3600.0 < t[-1] else t <= t[-1])
        if not sel.any():
            continue
        d = den[sel].sum(axis=0)
        truth = np.divide(num[sel].sum(axis=0), d, out=np.full_like(d, np.nan), where=d > 0)
        inside = _within(deployed[sel], truth)
        # the first node from which the deployed drag stays within the tolerance to the phase's end
        bad = np.flatnonzero(~inside)
        first = 0 if bad.size == 0 else int(bad[-1]) + 1
        reached = first < inside.size
        hours = (t[sel][first] / 3600.0 - start_h) if reached else None
        in_phase = (marks >= start_h * 3600.0) & (marks < end_h * 3600.0)
        at_marks = np.searchsorted(t, marks[in_phase])
        at_marks = np.clip(at_marks, 0, t.size - 1)
        hourly_ok = _within(deployed[at_marks], values[in_phase]) if in_phase.any() else np.empty(0, bool)
        out.append(
            {
                "start_h": float(start_h),
                "end_h": float(min(end_h, t[-1] / 3600.0)),
                "truth_projection_drag": _value(truth),
                "deployed_drag_at_end": _value(deployed[sel][-1]),
                "hours_to_within_10_percent": hours,
                "hours_within_10_percent_of_hourly_truth": int(hourly_ok.sum()),
                "hours": int(hourly_ok.size),
            }
        )
    return out


def tracking_summary(
    t: np.ndarray, deployed: np.ndarray, hourly: tuple[np.ndarray, np.ndarray], approach_s: float
) -> dict:
    """How many whole hours after the approach have the deployed drag within 10 % of the hourly truth."""
    marks, values = hourly
    after = (marks >= approach_s) & np.all(np.isfinite(values), axis=1)
    idx = np.clip(np.searchsorted(t, marks[after]), 0, max(t.size - 1, 0))
    ok = _within(deployed[idx], values[after]) if after.any() else np.empty(0, bool)
    n = int(ok.size)
    return {"hours_after_approach": n, "hours_within_10_percent": int(ok.sum()), "fraction": ok.mean() if n else None}


class HourlyDragTruth:
    """:func:`hourly_truth` as the records come (the recorder's): :meth:`add` returns the hour marks whose
    orbit-centred window the record completes, :meth:`finish` the rest (their windows clipped at the end).
    The values are those :func:`hourly_truth` gives over the whole series."""

    def __init__(self, library: CandidateLibrary):
        self.library = library
        self._t: list[float] = []
        self._num: list[np.ndarray] = []
        self._den: list[np.ndarray] = []
        self._steps: list[int] = []
        self._period = math.nan
        self._next_mark = math.nan

    def add(
        self, step: int, t: float, r: np.ndarray, v: np.ndarray, a_ng: np.ndarray
    ) -> list[tuple[int, float, np.ndarray]]:
        """Take one node; return (step, time [s], values) of each hour mark completed."""
        num, den = projection_terms(self.library, r[None, :], v[None, :], a_ng[None, :], np.array([t]))
        if not self._t:
            self._period = orbital_period(r, v, self.library.units.mu)
            self._next_mark = 3600.0 * math.ceil(t / 3600.0)
        self._t.append(float(t))
        self._num.append(num[0])
        self._den.append(den[0])
        self._steps.append(int(step))
        out = []
        while self._next_mark + 0.5 * self._period < t:
            out.append(self._value(self._next_mark))
            self._next_mark += 3600.0
        return out

    def finish(self) -> list[tuple[int, float, np.ndarray]]:
        out = []
        while self._t and self._next_mark <= self._t[-1]:
            out.append(self._value(self._next_mark))
            self._next_mark += 3600.0
        return out

    def _value(self, mark: float) -> tuple[int, float, np.ndarray]:
        t = np.asarray(self._t)
        lo = int(np.searchsorted(t, mark - 0.5 * self._period, side="left"))
        hi = int(np.searchsorted(t, mark + 0.5 * self._period, side="right"))
        d = np.sum(self._den[lo:hi], axis=0)
        value = np.divide(np.sum(self._num[lo:hi], axis=0), d, out=np.full_like(d, np.nan), where=d > 0)
        at = min(int(np.searchsorted(t, mark)), len(self._steps) - 1)
        return self._steps[at], mark, value
