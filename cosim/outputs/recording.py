"""The Rerun recorder: one ``.rrd`` per run, several modes side by side, logged in columns.

A :class:`Recorder` buffers each control step of each mode in preallocated NumPy arrays and sends them
to Rerun with ``send_columns`` every ``flush_every`` steps and on :meth:`Recorder.close`. Logging in
columns is about 100x cheaper than one ``rr.log`` per scalar, and the periodic flush keeps memory
bounded so that a crash loses about one block of steps.

The entity tree and the layout are :mod:`cosim.outputs.recording_layout` (documented in ``docs/recording.md``). At its
end the recorder measures what the layout needs (the ranges the modes share, the terms any mode estimated
or deployed, each term's source, the trajectory's scale), logs each mode's truth projection onto its deployed
terms, and sends the fitted layout as the recording's default blueprint.

Example:
    >>> with Recorder("run.rrd", modes=["adaptive", "fixed"], coefficient_names=names,
    ...               theoretical_coefficients=theory) as recorder:     # doctest: +SKIP
    ...     recorder.log_step("adaptive", record)
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Collection, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from controllers.kernel.frames import to_rtn
from controllers.kernel.library import CandidateLibrary
from cosim.master.bodies import CentralBody
from cosim.master.step import RunEvent, StepRecord
from cosim.outputs.drag_tracking import HourlyDragTruth, drag_columns
from cosim.outputs.events import Window, is_key_event
from cosim.outputs.output import RecorderClosedError, RecordingError
from cosim.outputs.recording_layout import (
    _RTN_COLORS,
    EVENTS_SCENARIO_PATH,
    KEY_EVENTS_SCENARIO_PATH,
    RECORDER_LOG_PATH,
    RTN_COMPONENTS,
    SCENARIO_PATH,
    SIM_TIME_TIMELINE,
    STEP_TIMELINE,
    TAB_NAMES,
    THRUST_BOUND_PATHS,
    TIMELINE_PATH,
    LayoutFacts,
    ModePaths,
    default_blueprint,
    log_styles,
    theory_path,
)
from cosim.outputs.recording_summary import ModeSummary, layout_facts

__all__ = [
    "STEP_TIMELINE",
    "SIM_TIME_TIMELINE",
    "RTN_COMPONENTS",
    "EVENT_LEVELS",
    "RecordingError",
    "RecorderClosedError",
    "ModePaths",
    "theory_path",
    "THRUST_BOUND_PATHS",
    "TAB_NAMES",
    "Recorder",
    "default_blueprint",
]


EVENT_LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz")

EARTH_PATH = "/world/earth"  # the central body's entity (the Earth, or a small body)
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9_\-]+$")

_EARTH_COLOR = (40, 90, 160)
_WINDOW_COLORS = {"storm": (245, 170, 80), "outage": (150, 165, 190), "approach": (150, 150, 150)}
_WINDOW_ROWS = {"approach": 3.0, "storm": 2.0, "outage": 1.0}  # the events strip's rows (modes below 0)


# --- buffering -----------------------------------------------------------------------------------

_VECTOR_FIELDS = ("r_true", "v_true", "r_estimate", "v_estimate", "r_reference", "v_reference",
                  "position_error_rtn", "thrust_rtn", "guidance_target_rtn")  # fmt: skip
# the first three are StepRecord properties, derived from its fields
_SCALAR_FIELDS = ("position_error_log10", "delta_v_excess", "delta_v_ratio", "navigation_position_error",
                  "navigation_velocity_error", "delta_v", "delta_v_lower_bound", "covariance_trace", "prediction_gap",
                  "prediction_gap_threshold", "nmpc_solve_time", "nmpc_status", "effort_scale")  # fmt: skip


class _ModeBuffer:
    """Preallocated columns for up to ``capacity`` steps of one mode."""

    def __init__(self, capacity: int, n_coefficients: int, plan_every: int, max_plan_points: int) -> None:
        self.capacity = capacity
        self.n_coefficients = n_coefficients
        self.plan_every = plan_every
        self.max_plan_points = max_plan_points
        self.steps_seen = 0  # over the whole run, for plan decimation
        self.last_time: tuple[int, float] | None = None
        self.size: int  # rows filled; clear() starts the columns
        self.clear()

    @property
    def full(self) -> bool:
        return self.size >= self.capacity

    def append(self, signals: StepRecord) -> None:
        i = self.size
        step, sim_time_s = signals.step, signals.time_s
        self.steps[i] = step
        self.times[i] = sim_time_s
        for name, column in self.vectors.items():
            _store(column, i, signals, name)
        for name, column in self.scalars.items():
            _store(column, i, signals, name)
        _store(self.coefficients, i, signals, "coefficients")
        if signals.candidate_coefficients is None:
            self.candidate[i] = math.nan
        else:
            _store(self.candidate, i, signals, "candidate_coefficients")
        if signals.a_natural_true is None:
            self.a_natural[i] = math.nan
        else:
            _store(self.a_natural, i, signals, "a_natural_true")
        if signals.nmpc_plan is not None and self.steps_seen % self.plan_every == 0:
            plan = _decimate_plan(signals.nmpc_plan, self.max_plan_points)  # validates before committing
            self.plan_rows.append(i)
            self.plans.append(plan)
        self.size = i + 1  # the row counts only once every field was accepted
        self.steps_seen += 1
        self.last_time = (step, sim_time_s)

    def clear(self) -> None:
        """Start new, empty columns.

        Fresh arrays rather than overwriting the old ones: ``send_columns`` wraps NumPy memory without
        copying and encodes it later on Rerun's thread, so reused buffers would corrupt sent chunks.
        """
        n, k = self.capacity, self.n_coefficients
        self.steps = np.empty(n, dtype=np.int64)
        self.times = np.empty(n)
        self.vectors: dict[str, np.ndarray] = {name: np.empty((n, 3)) for name in _VECTOR_FIELDS}
        self.scalars: dict[str, np.ndarray] = {name: np.empty(n) for name in _SCALAR_FIELDS}
        self.coefficients = np.empty((n, k))
        self.candidate = np.empty((n, k))
        self.a_natural = np.empty((n, 3))  # the truth's natural acceleration (NaN where the plant has none)
        self.plan_rows: list[int] = []
        self.plans: list[np.ndarray] = []
        self.size = 0


def _store(column: np.ndarray, row: int, signals: StepRecord, name: str) -> None:
    try:
        column[row] = getattr(signals, name)
    except (ValueError, TypeError) as exc:
        expected = column.shape[1:] or "a scalar"
        raise ValueError(f"StepRecord.{name} must be {expected}, got {getattr(signals, name)!r}") from exc


def _decimate_plan(plan: np.ndarray, max_points: int) -> np.ndarray:
    """The plan as float32 (N+1, 3), thinned to at most ``max_points`` evenly spaced nodes (ends kept)."""
    points = np.asarray(plan, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
        raise ValueError(f"StepRecord.nmpc_plan must have shape (N+1, 3) with N >= 1, got {points.shape}")
    if points.shape[0] <= max_points:
        return points
    keep = np.unique(np.linspace(0, points.shape[0] - 1, max_points).round().astype(int))
    return points[keep]


# --- the recorder --------------------------------------------------------------------------------


class Recorder:
    """One Rerun recording (``.rrd``) of one run, holding one or more modes.

    Use it as a context manager: on leaving the block, normally or by an exception, the buffered steps
    are sent and the file is closed, so the data logged so far is never lost.

    Args:
        path: the ``.rrd`` file to write (its folder is created).
        modes: names of the modes in this run, e.g. ``["adaptive", "fixed"]`` (letters, digits, ``_``, ``-``).
        coefficient_names: names of the model coefficients, e.g. ``library.coefficient_names``.
        theoretical_coefficients: the theoretical value of each coefficient (canonical units).
        application_id: the Rerun application id (the viewer groups recordings by it).
        flush_every: send a mode's buffered columns every this many steps.
        flush_seconds: and write everything buffered to the file at least this often [s of wall time].
        plan_every: log the NMPC plan every this many steps of a mode.
        max_plan_points: thin each plan to at most this many nodes.
        trail_duration_s: trajectory history shown in the 3D view of the default blueprint [s].
        approach_s: the end of the approach [s]: the default blueprint's after-the-approach views start there,
            and each mode gets an ``approach`` event when it passes it (none if 0).
        max_thrust_acceleration: the norm bound on the thrust [m/s^2], drawn as +- lines with the thrust
            (none if NaN).
        blueprint: a layout to embed instead of :func:`default_blueprint`.
        recording_id: a Rerun recording id (default: a fresh random one).
        library: the candidate library; with a drag term, each mode's hourly truth projection of the drag
            (:class:`cosim.outputs.drag_tracking.HourlyDragTruth`) is logged beside the deployed drag, and at the end
            each mode's truth projection onto its deployed terms.
        windows: the scenario's storms and outages (:func:`cosim.outputs.events.scenario_windows`), drawn in the
            events strip of every tab and listed as events.
        prior_terms: the terms the navigation prior contains (the sources in the learning views' titles).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        modes: Sequence[str],
        coefficient_names: Sequence[str],
        theoretical_coefficients: np.ndarray,
        application_id: str = "orbit-cosim",
        flush_every: int = 500,
        flush_seconds: float = 2.0,
        plan_every: int = 1,
        max_plan_points: int = 64,
        trail_duration_s: float = 5400.0,
        approach_s: float = 0.0,
        max_thrust_acceleration: float = math.nan,
        blueprint: rrb.Blueprint | None = None,
        recording_id: str | None = None,
        central_body: CentralBody = CentralBody(),
        library: CandidateLibrary | None = None,
        windows: Sequence[Window] = (),
        prior_terms: Collection[str] = (),
    ) -> None:
        self.modes = _validated_names("modes", modes)
        self.coefficient_names = _validated_names("coefficient_names", coefficient_names)
        theory = np.asarray(theoretical_coefficients, dtype=float).reshape(-1)
        if theory.size != len(self.coefficient_names):
            raise ValueError(
                f"theoretical_coefficients has {theory.size} values for {len(self.coefficient_names)} coefficient_names"
            )
        _require_positive_int("flush_every", flush_every)
        _require_positive_int("plan_every", plan_every)
        if not (isinstance(max_plan_points, int) and max_plan_points >= 2):
            raise ValueError(f"max_plan_points must be an integer >= 2, got {max_plan_points!r}")
        self.path = Path(path)
        self.central_body = central_body
        self.theoretical_coefficients = theory
        self.flush_every = flush_every
        if not (isinstance(flush_seconds, (int, float)) and flush_seconds > 0):
            raise ValueError(f"flush_seconds must be a positive number of seconds, got {flush_seconds!r}")
        self.flush_seconds = float(flush_seconds)
        self._flushed_at = time.monotonic()
        self._paths = {mode: ModePaths.for_mode(mode, self.coefficient_names) for mode in self.modes}
        self._buffers = {
            mode: _ModeBuffer(flush_every, theory.size, plan_every, max_plan_points) for mode in self.modes
        }
        self._drag_truth = {
            mode: HourlyDragTruth(library) for mode in self.modes if library is not None and drag_columns(library)
        }
        self._drag_names = [self.coefficient_names[i] for i in drag_columns(library)] if library is not None else []
        self._closed = False
        self.approach_s = float(approach_s)
        self.max_thrust_acceleration = float(max_thrust_acceleration)
        self._approach_marked = {mode: self.approach_s <= 0.0 for mode in self.modes}
        self._last_threshold = dict.fromkeys(self.modes, math.nan)
        self.library, self.windows, self.prior_terms = library, tuple(windows), frozenset(prior_terms)
        self._summaries = {mode: ModeSummary(theory.size, self.approach_s) for mode in self.modes}
        self._arrivals: dict[str, float] = {}  # each mode's first guidance_arrived [s]
        self._fitted_layout = blueprint is None  # a user's layout is kept as given
        self._trail_duration_s = trail_duration_s
        if blueprint is None:
            blueprint = self._blueprint(None)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        try:
            self._rec.save(self.path, default_blueprint=blueprint)
        except Exception as exc:  # rerun raises plain exceptions for I/O problems
            self._rec.disconnect()
            raise RecordingError(f"cannot write the recording to {self.path}: {exc}") from exc
        self._log_static_styles()
        self._log_windows()

    # --- public API ----------------------------------------------------------------------------
    def log_step(self, mode: str, record: StepRecord) -> None:
        """Buffer one control step of ``mode``; sends the mode's columns when ``flush_every`` are buffered.

        Args:
            mode: one of the recorder's modes.
            record: the step's signals (SI units), with its ``step`` and ``time_s`` (the two timelines).
        """
        buffer = self._buffer(mode)
        buffer.append(record)
        if not self._approach_marked[mode] and record.time_s >= self.approach_s:
            self._approach_marked[mode] = True
            self.log_event(
                mode,
                record.step,
                record.time_s,
                "approach",
                f"the approach ends: station keeping is judged from here (|error| {record.position_error:.3g} m)",
            )
        if math.isfinite(record.prediction_gap_threshold):
            self._last_threshold[mode] = record.prediction_gap_threshold
        tracker = self._drag_truth.get(mode)
        if tracker is not None and record.a_nongravitational_true is not None:
            self._log_drag_truth(
                mode,
                tracker.add(record.step, record.time_s, record.r_true, record.v_true, record.a_nongravitational_true),
            )
        if buffer.full:
            self._flush_mode(mode)
        if time.monotonic() - self._flushed_at > self.flush_seconds:
            # A wall-clock period as well as a step count: a process killed without warning (SIGKILL, the
            # OOM killer) loses at most the last few seconds, whatever the step rate.
            self.flush()

    # The listener interface of the loop (cosim.master.step.StepListener).
    def on_step(self, mode: str, record: StepRecord) -> None:
        self.log_step(mode, record)

    def on_event(self, event: RunEvent) -> None:
        self.log_event(event.mode, event.step, event.time_s, event.kind, event.message, event.level)
        if event.kind == "guidance_arrived":
            self._arrivals.setdefault(event.mode, float(event.time_s))
        if event.kind == "model_update" and event.coefficients is not None:
            self.log_model_update(event.mode, event.step, event.time_s, event.coefficients)
            if event.values is not None and "information_share" in event.values:
                self._summaries[event.mode].information_share = dict(event.values["information_share"])

    def log_model_update(self, mode: str, step: int, sim_time_s: float, coefficients: np.ndarray) -> None:
        """Mark an accepted model update: a point at each new coefficient, and one on the gap threshold."""
        self._buffer(mode)
        values = np.asarray(coefficients, dtype=float).reshape(-1)
        if values.size != len(self.coefficient_names):
            raise ValueError(f"a model update has {values.size} coefficients for {len(self.coefficient_names)}")
        paths, rec = self._paths[mode], self._rec
        rec.set_time(STEP_TIMELINE, sequence=int(step))
        rec.set_time(SIM_TIME_TIMELINE, duration=float(sim_time_s))
        for name, value in zip(self.coefficient_names, values, strict=True):
            rec.log(paths.coefficient_update[name], rr.Scalars(value))
        if math.isfinite(self._last_threshold[mode]):
            rec.log(paths.gap_update, rr.Scalars(self._last_threshold[mode]))
        rec.log(paths.timeline_updates, rr.Scalars(-float(self.modes.index(mode))))
        rec.reset_time()

    def log_event(self, mode: str, step: int, sim_time_s: float, kind: str, message: str, level: str = "INFO") -> None:
        """Log a discrete event (model update, rejected measurement, solver fallback, ...) as a text line.

        Args:
            mode: one of the recorder's modes (the event goes to ``/events/<mode>``).
            step: the control step index.
            sim_time_s: simulated time [s].
            kind: a short machine-readable tag, e.g. ``model_update``; shown as ``[kind]``.
            message: the human-readable text.
            level: one of TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL (case-insensitive).
        """
        self._buffer(mode)  # validates the mode and that the recorder is open
        level_name = str(level).upper()
        if level_name not in EVENT_LEVELS:
            raise ValueError(f"level must be one of {', '.join(EVENT_LEVELS)}, got {level!r}")
        text = f"{mode}  t = {sim_time_s / 3600.0:6.2f} h  [{kind}] {message}"
        self._log_text_at(self._paths[mode].events, step, sim_time_s, text, level_name)
        if is_key_event(kind, level_name):  # the event log opens on these
            self._log_text_at(self._paths[mode].key_events, step, sim_time_s, text, level_name)

    def log_scenario(self, text: str) -> None:
        """Log a static Markdown description of the run (scenario, parameters, versions) at ``/scenario``."""
        self._require_open()
        self._rec.log(SCENARIO_PATH, rr.TextDocument(str(text), media_type=rr.MediaType.MARKDOWN), static=True)

    def flush(self) -> None:
        """Send every buffered step to the file now (also done every ``flush_every`` steps, every
        ``flush_seconds`` and on close)."""
        self._require_open()
        try:
            for mode in self.modes:
                self._flush_mode(mode)
            self._rec.flush()
        except Exception as exc:  # rerun raises plain exceptions for I/O problems (a full disk)
            raise RecordingError(f"cannot write the recording {self.path}: {exc}") from exc
        self._flushed_at = time.monotonic()

    def close(self, error: BaseException | None = None) -> None:
        """Send the buffered steps and close the file. Idempotent.

        Args:
            error: the exception that ends the run early, if any; it is logged at ERROR level to
                ``/recorder/log`` (at the last logged time) before closing.
        """
        if self._closed:
            return
        if error is not None:
            self._log_abort(error)
        for mode, tracker in self._drag_truth.items():
            self._log_drag_truth(mode, tracker.finish())
        self._closed = True
        try:
            for mode in self.modes:
                self._flush_mode(mode)
            self._finish()
            self._rec.flush()
        except Exception as exc:  # rerun raises plain exceptions for I/O problems (a full disk)
            raise RecordingError(f"cannot finish the recording {self.path}: {exc}") from exc
        finally:
            self._rec.disconnect()

    @property
    def summaries(self) -> dict[str, ModeSummary]:
        """What the recorder measured of each mode for the layout it sends at the end (read only)."""
        return dict(self._summaries)

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close(error=exc)

    # --- internals -----------------------------------------------------------------------------
    def _require_open(self) -> None:
        if self._closed:
            raise RecorderClosedError(f"the recorder of {self.path} is closed")

    def _buffer(self, mode: str) -> _ModeBuffer:
        self._require_open()
        try:
            return self._buffers[mode]
        except KeyError:
            raise ValueError(f"unknown mode {mode!r}; this recorder has modes {', '.join(self.modes)}") from None

    def _log_drag_truth(self, mode: str, marks: list[tuple[int, float, np.ndarray]]) -> None:
        rec, paths, kept = self._rec, self._paths[mode], self._summaries[mode].drag_truth
        for step, sim_time_s, values in marks:
            for name, value in zip(self._drag_names, values, strict=True):
                kept.setdefault(name, []).append((float(sim_time_s), float(value)))
            rec.set_time(STEP_TIMELINE, sequence=int(step))
            rec.set_time(SIM_TIME_TIMELINE, duration=float(sim_time_s))
            for name, value in zip(self._drag_names, values, strict=True):
                if math.isfinite(value):
                    rec.log(paths.drag_truth[name], rr.Scalars(float(value)))
            rec.reset_time()

    def _log_text_at(self, entity: str, step: int, sim_time_s: float, text: str, level: str) -> None:
        rec = self._rec
        rec.set_time(STEP_TIMELINE, sequence=int(step))
        rec.set_time(SIM_TIME_TIMELINE, duration=float(sim_time_s))
        rec.log(entity, rr.TextLog(text, level=level))
        rec.reset_time()

    def _log_abort(self, exc: BaseException) -> None:
        """Note in the recording why it ends early (at the last logged time)."""
        times = [b.last_time for b in self._buffers.values() if b.last_time is not None]
        step, sim_time_s = max(times, key=lambda t: t[1]) if times else (0, 0.0)
        self._log_text_at(RECORDER_LOG_PATH, step, sim_time_s, f"run aborted: {type(exc).__name__}: {exc}", "ERROR")

    def _flush_mode(self, mode: str) -> None:
        buffer = self._buffers[mode]
        n = buffer.size
        if n == 0:
            return
        paths = self._paths[mode]
        steps, times = buffer.steps[:n], buffer.times[:n]
        index = _time_columns(steps, times)
        send = self._rec.send_columns
        # 3D points are float32 for display; /state keeps the float64 states for analysis.
        for entity, name in ((paths.truth, "r_true"), (paths.reference, "r_reference"), (paths.estimate, "r_estimate")):
            send(entity, index, rr.Points3D.columns(positions=buffer.vectors[name][:n]))
        for entity, r, v in (
            (paths.state_truth, "r_true", "v_true"),
            (paths.state_estimate, "r_estimate", "v_estimate"),
            (paths.state_reference, "r_reference", "v_reference"),
        ):
            state = np.hstack((buffer.vectors[r][:n], buffer.vectors[v][:n]))
            send(entity, index, rr.Scalars.columns(scalars=state.reshape(-1)).partition([6] * n))
        error_rtn = buffer.vectors["position_error_rtn"][:n]
        self._send_rtn(paths.position_error, index, error_rtn)
        self._send_rtn(paths.thrust, index, buffer.vectors["thrust_rtn"][:n])
        self._send_rtn(paths.guidance_target, index, buffer.vectors["guidance_target_rtn"][:n])
        r_ref, v_ref = buffer.vectors["r_reference"][:n], buffer.vectors["v_reference"][:n]
        estimate_rtn = to_rtn(buffer.vectors["r_estimate"][:n] - r_ref, r_ref, v_ref)
        send(paths.relative_truth, index, rr.Points3D.columns(positions=error_rtn))
        send(paths.relative_estimate, index, rr.Points3D.columns(positions=estimate_rtn))
        scalars = buffer.scalars
        for entity, name in (
            (paths.navigation_position_error, "navigation_position_error"),
            (paths.navigation_velocity_error, "navigation_velocity_error"),
            (paths.delta_v, "delta_v"),
            (paths.delta_v_lower_bound, "delta_v_lower_bound"),
            (paths.nmpc_solve_time, "nmpc_solve_time"),
            (paths.nmpc_status, "nmpc_status"),
            (paths.position_error_log10, "position_error_log10"),
            (paths.delta_v_excess, "delta_v_excess"),
            (paths.effort_scale, "effort_scale"),
        ):
            send(entity, index, rr.Scalars.columns(scalars=scalars[name][:n]))
        for k, name in enumerate(self.coefficient_names):
            send(paths.deployed[name], index, rr.Scalars.columns(scalars=buffer.coefficients[:n, k]))
            self._send_finite(paths.candidate[name], steps, times, buffer.candidate[:n, k])
        # Optional signals (nan = not applicable) are logged only where they exist, so lines do not break.
        for entity, name in (
            (paths.covariance_trace, "covariance_trace"),
            (paths.prediction_gap, "prediction_gap"),
            (paths.prediction_gap_threshold, "prediction_gap_threshold"),
            (paths.delta_v_ratio, "delta_v_ratio"),
        ):
            self._send_finite(entity, steps, times, scalars[name][:n])
        with np.errstate(divide="ignore", invalid="ignore"):
            for entity, name in (
                (paths.prediction_gap_log10, "prediction_gap"),
                (paths.prediction_gap_threshold_log10, "prediction_gap_threshold"),
            ):
                values = scalars[name][:n]
                self._send_finite(entity, steps, times, np.where(values > 0, np.log10(values), np.nan))
        self._summaries[mode].add_block(
            times,
            error_rtn,
            buffer.vectors["guidance_target_rtn"][:n],
            buffer.vectors["thrust_rtn"][:n],
            buffer.coefficients[:n],
            buffer.candidate[:n],
            np.hstack((buffer.vectors["r_true"][:n], buffer.vectors["v_true"][:n])),
            buffer.a_natural[:n],
        )
        self._send_theory(steps, times)
        self._send_plans(paths.plan, buffer, steps, times)
        if self.central_body.rotation_rate != 0.0 and mode == self.modes[0]:
            # The body turns under the orbit: its attitude about z at every step (the modes share the times).
            half = 0.5 * (self.central_body.rotation_angle0 + self.central_body.rotation_rate * times)
            quaternions = np.column_stack([np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)])  # xyzw
            send(EARTH_PATH, index, rr.Transform3D.columns(quaternion=quaternions))
        buffer.clear()

    def _blueprint(self, facts: LayoutFacts | None) -> rrb.Blueprint:
        return default_blueprint(
            self.modes,
            self.coefficient_names,
            trail_duration_s=self._trail_duration_s,
            approach_s=self.approach_s,
            max_thrust_acceleration=self.max_thrust_acceleration,
            facts=facts,
        )

    def _log_windows(self, arrival: bool = False) -> None:
        """The approach, storms and outages: bars in the events strip, and events at their start (the approach
        alone, once the flight's arrival is known: ``arrival``)."""
        rec = self._rec
        approach = f"the approach (on station from {self.approach_s / 3600.0:.2f} h)"
        spans = [("approach", 0.0, self.approach_s / 3600.0, approach)] if self.approach_s > 0 else []
        spans += [] if arrival else [(w.kind, w.start_h, w.end_h, w.label) for w in self.windows]
        for i, (kind, start_h, end_h, label) in enumerate(spans):
            entity = f"{TIMELINE_PATH}/{kind}/{'arrival' if arrival else i}"
            rec.log(entity, rr.SeriesLines(colors=[_WINDOW_COLORS[kind]], names=[label], widths=[8.0]), static=True)
            row = _WINDOW_ROWS[kind]
            rec.send_columns(
                entity,
                [rr.TimeColumn(SIM_TIME_TIMELINE, duration=[3600.0 * start_h, 3600.0 * end_h])],
                rr.Scalars.columns(scalars=[row, row]),
            )
            if kind != "approach":
                text = f"scenario  t = {start_h:6.2f} h  [{kind}] {label} from {start_h:g} h to {end_h:g} h"
                for entity in (EVENTS_SCENARIO_PATH, KEY_EVENTS_SCENARIO_PATH):
                    self._log_text_at(entity, -1, 3600.0 * start_h, text, "INFO")

    def _finish(self) -> None:
        """At the end: each mode's truth projection, the trajectory's axes, and the layout fitted to the run."""
        if self.approach_s <= 0.0 and self._arrivals:  # orbit.approach_h = "auto": from the last mode's arrival
            self.approach_s = max(self._arrivals.values())
            for summary in self._summaries.values():
                summary.approach_s = self.approach_s
            self._log_windows(arrival=True)
        facts = layout_facts(
            self._summaries, self.coefficient_names, self.theoretical_coefficients, self.library, self.prior_terms
        )
        rec = self._rec
        for mode in self.modes:
            summary, paths = self._summaries[mode], self._paths[mode]
            projection = summary.truth_projection(self.library) if self.library is not None else None
            last = self._buffers[mode].last_time
            if projection is not None and last is not None and last[1] >= self.approach_s:
                index = [rr.TimeColumn(SIM_TIME_TIMELINE, duration=[self.approach_s, last[1]])]
                for name, value in zip(self.coefficient_names, projection, strict=True):
                    if math.isfinite(value) and not name.startswith("drag"):  # the drag's truth is hourly
                        rec.send_columns(paths.truth_projection[name], index, rr.Scalars.columns(scalars=[value] * 2))
            scale = facts.scale_m or 1.0
            rec.log(
                paths.relative_axes,
                rr.Arrows3D(
                    vectors=np.eye(3) * scale,
                    colors=list(_RTN_COLORS),
                    labels=[f"R radial {scale:g} m", f"T along-track {scale:g} m", f"N normal {scale:g} m"],
                    show_labels=True,
                ),
                static=True,
            )
        if self._fitted_layout:
            self._rec.send_blueprint(self._blueprint(facts), make_active=True, make_default=True)

    def _send_rtn(self, entities: dict[str, str], index: list, rtn: np.ndarray) -> None:
        for k, component in enumerate(RTN_COMPONENTS):
            self._rec.send_columns(entities[component], index, rr.Scalars.columns(scalars=rtn[:, k]))
        self._rec.send_columns(entities["norm"], index, rr.Scalars.columns(scalars=np.linalg.norm(rtn, axis=1)))

    def _send_finite(self, entity: str, steps: np.ndarray, times: np.ndarray, values: np.ndarray) -> None:
        keep = np.isfinite(values)
        if keep.any():
            self._rec.send_columns(
                entity, _time_columns(steps[keep], times[keep]), rr.Scalars.columns(scalars=values[keep])
            )

    def _send_theory(self, steps: np.ndarray, times: np.ndarray) -> None:
        # Two points per block (its first and last time) draw the constant theory line.
        ends = [0, len(steps) - 1]
        index = _time_columns(steps[ends], times[ends])
        for name, value in zip(self.coefficient_names, self.theoretical_coefficients, strict=True):
            if math.isfinite(value):
                self._rec.send_columns(theory_path(name), index, rr.Scalars.columns(scalars=[value, value]))
        bound = self.max_thrust_acceleration
        if math.isfinite(bound):
            for entity, value in zip(THRUST_BOUND_PATHS, (bound, -bound), strict=True):
                self._rec.send_columns(entity, index, rr.Scalars.columns(scalars=[value, value]))

    def _send_plans(self, entity: str, buffer: _ModeBuffer, steps: np.ndarray, times: np.ndarray) -> None:
        if not buffer.plans:
            return
        rows = np.asarray(buffer.plan_rows)
        self._rec.send_columns(
            entity, _time_columns(steps[rows], times[rows]), rr.LineStrips3D.columns(strips=buffer.plans)
        )

    def _log_static_styles(self) -> None:
        """The central body, colours, legend names and the learning views' key, logged once as static data."""
        body = self.central_body
        self._rec.log(
            EARTH_PATH,
            rr.Ellipsoids3D(
                half_sizes=[list(body.half_sizes)],
                colors=[_EARTH_COLOR],
                fill_mode="TransparentFillMajorWireframe",
                labels=[body.label],
            ),
            static=True,
        )
        log_styles(self._rec, [self._paths[m] for m in self.modes], self.coefficient_names)


def _time_columns(steps: np.ndarray, times: np.ndarray) -> list:
    return [
        rr.TimeColumn(STEP_TIMELINE, sequence=steps),
        rr.TimeColumn(SIM_TIME_TIMELINE, duration=times),
    ]


def _validated_names(field_name: str, names: Sequence[str]) -> tuple[str, ...]:
    if isinstance(names, str):
        raise ValueError(f"{field_name} must be a sequence of names, not the single string {names!r}")
    out = tuple(names)
    if not out:
        raise ValueError(f"{field_name} must not be empty")
    for name in out:
        if not (isinstance(name, str) and _NAME_PATTERN.match(name)):
            raise ValueError(f"{field_name}: {name!r} is not a valid name (letters, digits, '_' and '-' only)")
    if len(set(out)) != len(out):
        raise ValueError(f"{field_name} must be unique, got {list(out)}")
    return out


def _require_positive_int(field_name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{field_name} must be a positive integer, got {value!r}")
