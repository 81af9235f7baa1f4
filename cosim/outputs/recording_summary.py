"""What the recorder measures of each mode while it logs, for the layout it sends at the end of the run.

Per flushed block of steps (vectorised, so logging stays cheap): the largest RTN error after the approach and
over the whole run, the largest planned transfer, each step's largest thrust component, which coefficients the
mode deployed or estimated, and the truth's state and natural acceleration after the approach (for the truth
projection onto the mode's final deployed terms, :func:`cosim.outputs.identification_report.trajectory_projection`).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.outputs.identification_report import (
    GIVEN,
    LEARNED_FROM_DATA,
    active_columns,
    term_source,
    trajectory_projection,
    worth_a_panel,
)
from cosim.outputs.recording_layout import LayoutFacts

__all__ = ["ModeSummary", "layout_facts", "round_scale", "fitted_range"]

# The sources as the views' titles say them (short: the titles are cut at the view's width).
_SHORT = {GIVEN: "given by the prior", LEARNED_FROM_DATA: "learned at commissioning", "not in its model": "absent"}


class ModeSummary:
    """Running facts of one mode's steps (see the module docstring)."""

    def __init__(self, n_coefficients: int, approach_s: float) -> None:
        self.approach_s = approach_s  # moved to the flight's arrival at the end (Recorder, orbit.approach_h = "auto")
        self._error_peaks: list[tuple[np.ndarray, np.ndarray]] = []  # per block: times, max |RTN error| per step
        self.approach = 0.0
        self.thrust_peaks: list[tuple[np.ndarray, np.ndarray]] = []  # per block: times, per step max |u_k| [m/s^2]
        self.deployed = np.zeros(n_coefficients, dtype=bool)
        self.estimated = np.zeros(n_coefficients, dtype=bool)
        self.estimate_max = np.zeros(n_coefficients)
        self.final = np.zeros(n_coefficients)
        self.information_share: dict[str, float] | None = None
        self._truth: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # after the approach: state, a, t
        self._changes: list[tuple[float, np.ndarray]] = []  # (time, deployed coefficients) where they change
        self.drag_truth: dict[str, list[tuple[float, float]]] = {}  # drag name -> its hourly (time, truth)

    def add_block(
        self,
        times: np.ndarray,
        error_rtn: np.ndarray,
        target_rtn: np.ndarray,
        thrust_rtn: np.ndarray,
        coefficients: np.ndarray,
        candidate: np.ndarray,
        state_true: np.ndarray,
        a_natural_true: np.ndarray,
    ) -> None:
        if not times.size:
            return
        after = times >= self.approach_s
        self._error_peaks.append((times[after], np.max(np.abs(error_rtn[after]), axis=1)))
        self.approach = max(self.approach, float(np.nanmax(np.abs(np.concatenate([error_rtn, target_rtn])))))
        self.thrust_peaks.append((times, np.max(np.abs(thrust_rtn), axis=1)))
        self.deployed |= np.any(coefficients != 0.0, axis=0)
        finite = np.where(np.isfinite(candidate), candidate, 0.0)
        self.estimated |= np.any(finite != 0.0, axis=0)
        self.estimate_max = np.maximum(self.estimate_max, np.max(np.abs(finite), axis=0))
        changed = np.flatnonzero(np.any(coefficients[1:] != coefficients[:-1], axis=1)) + 1
        if not self._changes or np.any(coefficients[0] != self.final):
            changed = np.concatenate([[0], changed])
        self._changes += [(float(times[i]), coefficients[i].copy()) for i in changed]
        self.final = coefficients[-1].copy()
        keep = after & np.all(np.isfinite(a_natural_true), axis=1)
        if keep.any():
            self._truth.append((state_true[keep], a_natural_true[keep], times[keep]))

    @property
    def rtn_after(self) -> float:
        """The largest |RTN error component| from ``approach_s`` on [m] (0 without a step)."""
        peaks = [p[t >= self.approach_s] for t, p in self._error_peaks]
        return max((float(p.max()) for p in peaks if p.size), default=0.0)

    def on_station(self, j: int) -> np.ndarray:
        """The values coefficient ``j`` was deployed at from ``approach_s`` on (the one in force then, and later)."""
        start = [k for k, (t, _) in enumerate(self._changes) if t <= self.approach_s]
        first = start[-1] if start else 0
        return np.array([c[j] for t, c in self._changes[first:]], dtype=float)

    def truth_projection(self, library: CandidateLibrary) -> np.ndarray | None:
        """The truth's projection onto the final deployed terms after the approach (canonical; NaN elsewhere),
        or None without samples."""
        columns = active_columns(library, self.final)
        if not self._truth or not columns:
            return None
        states, accelerations, times = (np.concatenate(parts) for parts in zip(*self._truth, strict=True))
        keep = times >= self.approach_s
        if not keep.any():
            return None
        states, accelerations, times = states[keep], accelerations[keep], times[keep]
        projection, _, _ = trajectory_projection(library, states, accelerations, times, columns)
        return projection


def round_scale(length_m: float) -> float:
    """The smallest 1, 2 or 5 x 10^k at least ``length_m`` (1 m for nothing)."""
    if not (math.isfinite(length_m) and length_m > 0):
        return 1.0
    exponent = math.floor(math.log10(length_m))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        if mantissa * 10.0**exponent >= length_m * (1 - 1e-12):
            return mantissa * 10.0**exponent
    return 10.0 ** (exponent + 1)


def layout_facts(
    summaries: Mapping[str, ModeSummary],
    coefficient_names: Sequence[str],
    theory: np.ndarray,
    library: CandidateLibrary | None,
    prior_terms: Collection[str],
) -> LayoutFacts:
    """The ranges every mode shares, the coefficients worth a view and each one's source per mode."""
    modes = list(summaries)
    # the axis fits the station keeping's thrust (from the arrival; the approach's peaks may leave it)
    on_station = [p[t >= s.approach_s] for s in summaries.values() for t, p in s.thrust_peaks]
    if not any(p.size for p in on_station):
        on_station = [p for s in summaries.values() for _, p in s.thrust_peaks]
    peaks = np.concatenate(on_station or [np.empty(0)])
    thrust = 1.15 * float(np.percentile(peaks, 99.5)) if peaks.size else None
    deployed = np.any([s.deployed for s in summaries.values()], axis=0)
    estimated = np.any([s.estimated for s in summaries.values()], axis=0)
    largest = np.max([s.estimate_max for s in summaries.values()], axis=0)
    shown, omitted, sources = [], {}, {}
    for j, name in enumerate(coefficient_names):
        if not worth_a_panel(bool(deployed[j]), bool(estimated[j]), float(theory[j])):
            omitted[name] = (
                f"estimated, never deployed (|estimate| <= {largest[j]:.2g})"
                if estimated[j]
                else "never estimated or deployed"
            )
            continue
        shown.append(name)
        by_source: dict[str, list[str]] = {}
        for mode in modes:
            s = summaries[mode]
            term = _term_name(library, j, name)
            if s.final[j] != 0.0:
                source = term_source(term, s.information_share, prior_terms)
            elif s.deployed[j]:
                source = "deployed, then dropped"
            else:
                source = "not in its model"
            by_source.setdefault(source, []).append(mode)
        sources[name] = "; ".join(f"{', '.join(ms)} {_SHORT.get(source, source)}" for source, ms in by_source.items())
    rtn_after = max((s.rtn_after for s in summaries.values()), default=0.0)
    projections = [s.truth_projection(library) for s in summaries.values()] if library is not None else []
    ranges = {}
    for name in shown:
        j = list(coefficient_names).index(name)
        values = [float(theory[j]), *(float(p[j]) for p in projections if p is not None)]
        for s in summaries.values():
            values += [v for t, v in s.drag_truth.get(name, []) if t >= s.approach_s]
            held = s.on_station(j)
            values += list(held) if np.any(held != 0.0) else []  # a mode without the term: named, not fitted
        ranges[name] = fitted_range(values)
    return LayoutFacts(
        rtn_after_m=1.15 * rtn_after if rtn_after > 0 else None,
        approach_m=1.1 * max((s.approach for s in summaries.values()), default=0.0) or None,
        thrust_limit=thrust if thrust else None,
        shown=tuple(shown),
        sources=sources,
        omitted=omitted,
        scale_m=round_scale(rtn_after),
        acceleration_unit_m_s2=float(library.units.acceleration_unit) if library is not None else None,
        term_ranges={n: r for n, r in ranges.items() if r is not None},
    )


def fitted_range(values: Sequence[float]) -> tuple[float, float] | None:
    """A y range that holds ``values`` with 10 % to spare, at least 1 % of their size wide (differences below
    that, J2 against its projection 1e-7 apart, are no news); None without a finite value."""
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return None
    lo, hi = min(finite), max(finite)
    least = 0.01 * max(abs(lo), abs(hi))
    if hi - lo < least:
        lo, hi = 0.5 * (lo + hi) - 0.5 * least, 0.5 * (lo + hi) + 0.5 * least
    pad = 0.1 * (hi - lo) if hi > lo else 1e-12
    return lo - pad, hi + pad


def _term_name(library: CandidateLibrary | None, j: int, name: str) -> str:
    if library is None:
        return name
    width = library.n_coefficients // library.n_terms
    return library.terms[j // width].name
