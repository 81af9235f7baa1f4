"""Each mode's series, saved in the run folder (``series.npz``) so that a report can be made from the folder alone.

The file is a plain NumPy archive (``np.load`` reads it without this module). Its keys:

* ``<mode>/<signal>``: every numeric :class:`cosim.master.step.StepRecord` field of the mode (row k is control
  node k), ``position_error_m`` (the RTN norm) and ``candidate_coefficients`` (NaN where there was none);
* ``<mode>/update_time_s`` and ``<mode>/update_coefficients``: the accepted model updates;
* ``<mode>/drag_truth_time_s`` and ``<mode>/drag_truth``: the hourly truth projection of the drag coefficient
  along the flown trajectory (:func:`cosim.outputs.drag_tracking.hourly_truth`, canonical units; one column, or three
  for a per-axis library), where the library has a drag term;
* ``meta``: a JSON string with the format version, the modes, the coefficient names and their theory, the
  approach [s], the thrust bound [m/s^2], the station-keeping tolerance [m], the scenario's windows (storms
  and GNSS outages, :mod:`cosim.outputs.events`) and phase edges [h], the canonical acceleration unit
  [m/s^2], each mode's last :data:`cosim.master.step.EVENT_HISTORY` events and the count of every event kind.

The NMPC plans are not saved (the recording has them).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.master.step import ModeSeries
from cosim.outputs import drag_tracking
from cosim.outputs.events import Window, windows_from_json

__all__ = ["SERIES_FILE", "FORMAT_VERSION", "RunSeries", "save_series", "load_series"]

SERIES_FILE = "series.npz"
FORMAT_VERSION = 1


@dataclass
class RunSeries:
    """What a report needs from a run: each mode's signals as arrays, its model updates, and the run's facts.

    Attributes:
        modes: the mode names, in run order.
        signals: ``signals[mode][name]`` is one signal of one mode, first axis the control node.
        update_times_s: ``update_times_s[mode]`` the times of the accepted model updates [s].
        update_coefficients: ``update_coefficients[mode]`` the deployed coefficients of each, (m, k).
        coefficient_names, theory: the model coefficients' names and theoretical values (canonical units).
        approach_s: the approach time of the scenario [s]; "after the approach" is t >= approach_s.
        max_thrust_acceleration: the norm bound on the thrust acceleration [m/s^2].
        max_error_after_approach_m: the station-keeping tolerance after the approach [m].
        scenario: the scenario's name.
        events: ``events[mode]``, the mode's last events as dicts (step, time_s, kind, level, message).
        windows: the scenario's storms and GNSS outages (:func:`cosim.outputs.events.scenario_windows`).
        phase_edges_h: the boundaries between the drag-tracking phases [h].
        acceleration_unit_m_s2: the canonical acceleration unit (the coefficients' and the gap's) [m/s^2].
        event_counts: ``event_counts[mode][kind]``, how many events of each kind the mode raised (all of them,
            also those older than the kept ``events``).
    """

    modes: tuple[str, ...]
    signals: dict[str, dict[str, np.ndarray]]
    update_times_s: dict[str, np.ndarray]
    update_coefficients: dict[str, np.ndarray]
    coefficient_names: tuple[str, ...]
    theory: np.ndarray
    approach_s: float
    max_thrust_acceleration: float
    max_error_after_approach_m: float = math.nan
    scenario: str = ""
    events: dict[str, list[dict]] = field(default_factory=dict)
    windows: list[Window] = field(default_factory=list)
    phase_edges_h: list[float] = field(default_factory=list)
    acceleration_unit_m_s2: float = math.nan
    event_counts: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def storm_windows_h(self) -> list[tuple[float, float]]:
        """The storms' [start_h, end_h]."""
        return [(w.start_h, w.end_h) for w in self.windows if w.kind == "storm"]

    @classmethod
    def from_series(
        cls,
        series: Mapping[str, ModeSeries],
        *,
        coefficient_names: Sequence[str],
        theory: np.ndarray,
        approach_s: float,
        max_thrust_acceleration: float,
        max_error_after_approach_m: float = math.nan,
        scenario: str = "",
        library: CandidateLibrary | None = None,
        storm_windows_h: Sequence[tuple[float, float]] = (),
        windows: Sequence[Window] = (),
        phase_edges_h: Sequence[float] = (),
    ) -> RunSeries:
        """From the in-memory series of a run (the modes that flew at least one step); with the ``library``,
        each mode's hourly truth projection of the drag. ``storm_windows_h`` (bare storms) is taken where no
        ``windows`` are given."""
        k = len(coefficient_names)
        signals, times, coefficients, events, counts = {}, {}, {}, {}, {}
        modes = tuple(m for m, s in series.items() if len(s))
        for mode in modes:
            s = series[mode]
            arrays = s.arrays()
            arrays["candidate_coefficients"] = np.array(
                [
                    np.full(k, np.nan) if r.candidate_coefficients is None else r.candidate_coefficients
                    for r in s.records
                ],
                dtype=float,
            ).reshape(len(s), k)
            if library is not None:
                arrays.update(_drag_truth(s, library))
            signals[mode] = arrays
            times[mode] = np.array([t for t, _ in s.model_updates], dtype=float)
            coefficients[mode] = np.array([c for _, c in s.model_updates], dtype=float).reshape(-1, k)
            events[mode] = [
                {"step": e.step, "time_s": e.time_s, "kind": e.kind, "level": e.level, "message": e.message}
                for e in s.events
            ]
            counts[mode] = dict(s.event_counts)
        unit = math.nan if library is None else float(library.units.acceleration_unit)
        return cls(
            modes,
            signals,
            times,
            coefficients,
            tuple(coefficient_names),
            np.asarray(theory, dtype=float).reshape(-1),
            float(approach_s),
            float(max_thrust_acceleration),
            float(max_error_after_approach_m),
            scenario,
            events,
            list(windows) or [Window("storm", float(a), float(b), "storm") for a, b in storm_windows_h],
            [float(e) for e in phase_edges_h],
            unit,
            counts,
        )


def _drag_truth(series: ModeSeries, library: CandidateLibrary) -> dict[str, np.ndarray]:
    records = series.records
    if not drag_tracking.drag_columns(library) or any(r.a_nongravitational_true is None for r in records):
        return {}
    t = np.array([r.time_s for r in records])
    r, v = np.array([x.r_true for x in records]), np.array([x.v_true for x in records])
    num, den = drag_tracking.projection_terms(library, r, v, np.array([x.a_nongravitational_true for x in records]), t)
    marks, values = drag_tracking.hourly_truth(t, num, den, drag_tracking.orbital_period(r[0], v[0], library.units.mu))
    return {"drag_truth_time_s": marks, "drag_truth": values}


def save_series(path: str | Path, run: RunSeries) -> Path:
    """Write ``run`` to ``path`` (an ``.npz``); returns the path."""
    path = Path(path)
    arrays: dict[str, Any] = {}
    for mode in run.modes:
        for name, values in run.signals[mode].items():
            arrays[f"{mode}/{name}"] = np.asarray(values)
        arrays[f"{mode}/update_time_s"] = run.update_times_s[mode]
        arrays[f"{mode}/update_coefficients"] = run.update_coefficients[mode]
    meta = {
        "format": FORMAT_VERSION,
        "scenario": run.scenario,
        "modes": list(run.modes),
        "coefficient_names": list(run.coefficient_names),
        "theory": [float(v) if math.isfinite(v) else None for v in run.theory],
        "approach_s": run.approach_s,
        "max_thrust_acceleration": run.max_thrust_acceleration,
        "max_error_after_approach_m": run.max_error_after_approach_m
        if math.isfinite(run.max_error_after_approach_m)
        else None,
        "events": run.events,
        "event_counts": run.event_counts,
        "windows": [w.to_json() for w in run.windows],
        "storm_windows_h": [list(w) for w in run.storm_windows_h],  # for readers of format 1 before the windows
        "phase_edges_h": run.phase_edges_h,
        "acceleration_unit_m_s2": run.acceleration_unit_m_s2 if math.isfinite(run.acceleration_unit_m_s2) else None,
    }
    arrays["meta"] = np.array(json.dumps(meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        np.savez(f, **arrays)  # uncompressed: about 1.5 MB a mode for the 51 h study, written in milliseconds
    return path


def load_series(path: str | Path) -> RunSeries:
    """Read a file written by :func:`save_series`.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a series file of a format this version reads.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no saved series at {path} (runs save {SERIES_FILE} in their folder)")
    with np.load(path, allow_pickle=False) as data:
        if "meta" not in data:
            raise ValueError(f"{path} is not a series file of orbit-cosim: it has no 'meta' entry")
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"{path}: series format {meta.get('format')!r}, this version reads {FORMAT_VERSION}")
        modes = tuple(meta["modes"])
        signals: dict[str, dict[str, np.ndarray]] = {m: {} for m in modes}
        times, coefficients = {}, {}
        for key in data.files:
            mode, _, name = key.partition("/")
            if mode not in signals:
                continue
            if name == "update_time_s":
                times[mode] = data[key]
            elif name == "update_coefficients":
                coefficients[mode] = data[key]
            else:
                signals[mode][name] = data[key]
    bound = meta.get("max_error_after_approach_m")
    return RunSeries(
        modes,
        signals,
        times,
        coefficients,
        tuple(meta["coefficient_names"]),
        np.array([math.nan if v is None else v for v in meta["theory"]], dtype=float),
        float(meta["approach_s"]),
        float(meta["max_thrust_acceleration"]),
        math.nan if bound is None else float(bound),
        meta.get("scenario", ""),
        meta.get("events", {}),
        windows_from_json(meta.get("windows", []), meta.get("storm_windows_h", [])),
        [float(e) for e in meta.get("phase_edges_h", [])],
        math.nan if meta.get("acceleration_unit_m_s2") is None else float(meta["acceleration_unit_m_s2"]),
        {m: {k: int(v) for k, v in c.items()} for m, c in meta.get("event_counts", {}).items()},
    )
