"""The Rerun recorder: one ``.rrd`` per run, several modes side by side, logged in columns.

A :class:`Recorder` buffers each control step of each mode in preallocated NumPy arrays and sends them
to Rerun with ``send_columns`` every ``flush_every`` steps and on :meth:`Recorder.close`. Logging in
columns is about 100x cheaper than one ``rr.log`` per scalar, and the periodic flush keeps memory
bounded so that a crash loses about one block of steps.

Every series entity ends in the mode name (``/metrics/position_error/norm/adaptive``,
``/metrics/position_error/norm/fixed``), so one time-series view on the parent path overlays the modes.
The entity tree, the timelines and the embedded blueprint are documented in ``docs/recording.md``;
user scripts depend on them, so change both together.

Example:
    >>> with Recorder("run.rrd", modes=["adaptive", "fixed"], coefficient_names=names,
    ...               theoretical_coefficients=theory) as recorder:     # doctest: +SKIP
    ...     recorder.log_step("adaptive", record)
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from controllers.kernel.frames import to_rtn
from controllers.kernel.library import CandidateLibrary
from cosim.drag_tracking import HourlyDragTruth, drag_columns
from cosim.errors import RecorderClosedError, RecordingError
from cosim.render import TAB_NAMES
from cosim.step import RunEvent, StepRecord

__all__ = [
    "WGS84_SEMI_MAJOR_AXIS",
    "WGS84_FLATTENING",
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
    "CentralBody",
    "default_blueprint",
]

WGS84_SEMI_MAJOR_AXIS = 6378137.0  # m
WGS84_FLATTENING = 1.0 / 298.257223563

STEP_TIMELINE = "step"
SIM_TIME_TIMELINE = "sim_time"
RTN_COMPONENTS = ("radial", "transverse", "normal")
EVENT_LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz")

EARTH_PATH = "/world/earth"  # the central body's entity (the Earth, or a small body)
SCENARIO_PATH = "/scenario"
RECORDER_LOG_PATH = "/recorder/log"
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9_\-]+$")

# Colours (RGB). Modes get distinct hues; RTN components keep the same hue in every mode view.
_MODE_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))
_RTN_COLORS = ((228, 26, 28), (77, 175, 74), (55, 126, 184))
_THEORY_COLOR = (160, 160, 160)
_THRESHOLD_COLOR = (200, 60, 60)
_EARTH_COLOR = (40, 90, 160)
_REFERENCE_COLOR = (230, 230, 230)
_PLAN_COLOR = (250, 210, 40)
_EYE_POSITION = [2.0e7, 1.4e7, 1.1e7]  # m
_WHOLE_RUN = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())


@dataclass(frozen=True)
class CentralBody:
    """How the 3D views draw the central body: an ellipsoid of ``half_sizes`` [m] in its body frame, which
    turns about the inertial z axis by ``rotation_angle0 + rotation_rate t`` (0: drawn fixed, as the Earth)."""

    label: str = "Earth"
    half_sizes: tuple[float, float, float] = (
        WGS84_SEMI_MAJOR_AXIS,
        WGS84_SEMI_MAJOR_AXIS,
        WGS84_SEMI_MAJOR_AXIS * (1.0 - WGS84_FLATTENING),
    )
    rotation_rate: float = 0.0
    rotation_angle0: float = 0.0


# --- entity tree ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModePaths:
    """Entity paths of one mode (see docs/recording.md). Built by :meth:`for_mode`."""

    mode: str
    truth: str
    reference: str
    estimate: str
    plan: str
    state_truth: str
    state_estimate: str
    state_reference: str
    position_error: dict[str, str]
    position_error_log10: str
    relative_truth: str
    relative_estimate: str
    relative_reference: str
    navigation_position_error: str
    navigation_velocity_error: str
    thrust: dict[str, str]
    delta_v: str
    delta_v_lower_bound: str
    delta_v_excess: str
    delta_v_ratio: str
    deployed: dict[str, str]
    candidate: dict[str, str]
    coefficient_update: dict[str, str]
    gap_update: str
    covariance_trace: str
    prediction_gap: str
    prediction_gap_threshold: str
    nmpc_solve_time: str
    nmpc_status: str
    guidance_target: dict[str, str]
    effort_scale: str
    events: str
    # the hourly truth projection of each drag coefficient (cosim.drag_tracking), beside deployed and candidate
    drag_truth: dict[str, str] = field(default_factory=dict)

    @classmethod
    def for_mode(cls, mode: str, coefficient_names: Sequence[str]) -> ModePaths:
        components = (*RTN_COMPONENTS, "norm")
        return cls(
            mode=mode,
            truth=f"/world/{mode}/truth",
            reference=f"/world/{mode}/reference",
            estimate=f"/world/{mode}/estimate",
            plan=f"/world/{mode}/plan",
            state_truth=f"/state/truth/{mode}",
            state_estimate=f"/state/estimate/{mode}",
            state_reference=f"/state/reference/{mode}",
            position_error={c: f"/metrics/position_error/{c}/{mode}" for c in components},
            position_error_log10=f"/metrics/position_error/log10/{mode}",
            relative_truth=f"/relative/{mode}/truth",
            relative_estimate=f"/relative/{mode}/estimate",
            relative_reference=f"/relative/{mode}/reference",
            navigation_position_error=f"/metrics/navigation_error/position/{mode}",
            navigation_velocity_error=f"/metrics/navigation_error/velocity/{mode}",
            thrust={c: f"/control/thrust/{c}/{mode}" for c in components},
            delta_v=f"/control/delta_v/actual/{mode}",
            delta_v_lower_bound=f"/control/delta_v/lower_bound/{mode}",
            delta_v_excess=f"/control/delta_v/excess/{mode}",
            delta_v_ratio=f"/control/delta_v/ratio/{mode}",
            deployed={n: f"/model/coefficients/{n}/deployed/{mode}" for n in coefficient_names},
            candidate={n: f"/model/coefficients/{n}/candidate/{mode}" for n in coefficient_names},
            coefficient_update={n: f"/model/coefficients/{n}/update/{mode}" for n in coefficient_names},
            gap_update=f"/model/prediction_gap/update/{mode}",
            covariance_trace=f"/model/covariance_trace/{mode}",
            prediction_gap=f"/model/prediction_gap/gap/{mode}",
            prediction_gap_threshold=f"/model/prediction_gap/threshold/{mode}",
            nmpc_solve_time=f"/nmpc/solve_time/{mode}",
            nmpc_status=f"/nmpc/status/{mode}",
            guidance_target={c: f"/guidance/target/{c}/{mode}" for c in components},
            effort_scale=f"/guidance/effort_scale/{mode}",
            events=f"/events/{mode}",
            drag_truth={n: f"/model/coefficients/{n}/truth/{mode}" for n in coefficient_names if n.startswith("drag")},
        )


def theory_path(coefficient_name: str) -> str:
    """Entity of a coefficient's theoretical value (shared by all modes)."""
    return f"/model/coefficients/{coefficient_name}/theory"


THRUST_BOUND_PATHS = ("/control/thrust_bound/upper", "/control/thrust_bound/lower")  # +- the norm bound


# --- blueprint -----------------------------------------------------------------------------------


def default_blueprint(
    modes: Sequence[str],
    coefficient_names: Sequence[str],
    *,
    trail_duration_s: float = 5400.0,
    active_tab: int | str = 0,
    approach_s: float = 0.0,
) -> rrb.Blueprint:
    """The embedded layout: one tab per question, every mode in its own view, side by side.

    Tabs (see :data:`TAB_NAMES`): **tracking** (how far from the reference: the error's log10 over the
    whole run, then the error and its RTN components after the approach, where the axis fits the
    station-keeping error), **cost** (what it spends against the bound: delta-v above the lower bound, their
    ratio, the thrust per RTN axis with the bound), **learning** (when and how the model changed: each
    coefficient deployed, candidate and theory with the updates as points, the prediction gap against its
    threshold) and **trajectory** (the truth and the estimate relative to the reference, in its RTN (Hill)
    frame). Below the tabs: the event log of all modes and the scenario.

    Args:
        modes: the mode names, in recording order.
        coefficient_names: one time-series view per coefficient and mode.
        trail_duration_s: how much past trajectory the 3D views show behind the time cursor [s].
        active_tab: the tab shown first (its index, its :data:`TAB_NAMES` name or its title).
        approach_s: the end of the approach [s]; the after-the-approach views start there.
    """
    if not trail_duration_s > 0.0:
        raise ValueError(f"trail_duration_s must be positive, got {trail_duration_s!r}")
    if not (math.isfinite(approach_s) and approach_s >= 0.0):
        raise ValueError(f"approach_s must be a finite time >= 0, got {approach_s!r}")
    if isinstance(active_tab, str) and active_tab in TAB_NAMES:
        active_tab = TAB_NAMES.index(active_tab)
    trail = rrb.VisibleTimeRange(
        SIM_TIME_TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-float(trail_duration_s)),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
    )
    # Only the data after the approach is queried, so the y axis fits the station-keeping error.
    after = rrb.VisibleTimeRange(
        SIM_TIME_TIMELINE,
        start=rrb.TimeRangeBoundary.absolute(seconds=float(approach_s)),
        end=rrb.TimeRangeBoundary.infinite(),
    )
    approach = f"the {approach_s / 3600.0:g} h approach"
    paths = {mode: ModePaths.for_mode(mode, coefficient_names) for mode in modes}

    def side_by_side(make, name: str | None = None) -> rrb.Horizontal:
        return rrb.Horizontal(*[make(mode) for mode in modes], name=name)

    tracking = rrb.Vertical(
        side_by_side(
            lambda m: _series_view(
                origin="/metrics/position_error",
                contents=[paths[m].position_error_log10],
                name=f"{m}: log10 |truth - reference| [log10 m], whole run ({approach} first)",
            )
        ),
        side_by_side(
            lambda m: _series_view(
                origin="/metrics/position_error",
                contents=[paths[m].position_error["norm"]],
                name=f"{m}: |truth - reference| after {approach} [m]",
                time_ranges=after,
            )
        ),
        side_by_side(
            lambda m: _series_view(
                origin="/metrics/position_error",
                contents=[paths[m].position_error[c] for c in RTN_COMPONENTS],
                name=f"{m}: error after {approach} [m]: radial red, along-track green, normal blue",
                time_ranges=after,
            )
        ),
        side_by_side(
            lambda m: _series_view(
                origin="/",
                contents=[
                    *(paths[m].position_error[c] for c in RTN_COMPONENTS),
                    *(paths[m].guidance_target[c] for c in RTN_COMPONENTS),
                ],
                name=f"{m}: the approach: error (thick) against the guidance's planned transfer (thin), RTN [m]",
            )
        ),
        name="Tracking: how far from the reference?",
    )
    cost = rrb.Vertical(
        side_by_side(
            lambda m: _series_view(
                origin="/control/delta_v",
                contents=[paths[m].delta_v_excess],
                name=f"{m}: delta-v - lower bound [m/s] ({approach} first)",
            )
        ),
        side_by_side(
            lambda m: _series_view(
                origin="/control/delta_v",
                contents=[paths[m].delta_v_ratio],
                name=f"{m}: delta-v / lower bound, after {approach}",
                time_ranges=after,
            )
        ),
        side_by_side(
            lambda m: _series_view(
                origin="/control",
                contents=[*(paths[m].thrust[c] for c in RTN_COMPONENTS), *THRUST_BOUND_PATHS],
                name=f"{m}: thrust [m/s^2]: radial red, along-track green, normal blue; grey the bound",
            )
        ),
        name="Cost: what does it spend against the bound?",
    )
    learning = side_by_side(
        lambda m: rrb.Grid(
            *[
                _series_view(
                    origin=f"/model/coefficients/{n}",
                    contents=[
                        paths[m].deployed[n],
                        paths[m].candidate[n],
                        paths[m].coefficient_update[n],
                        theory_path(n),
                        *([paths[m].drag_truth[n]] if n in paths[m].drag_truth else []),
                    ],
                    # Small views: a legend would cover the lines, so the title says which line is which.
                    name=f"{m}: {n}, deployed (dark), candidate (light), theory (grey)"
                    + (", hourly truth projection (black)" if n in paths[m].drag_truth else ""),
                    plot_legend=rrb.PlotLegend(visible=False),
                )
                for n in coefficient_names
            ],
            _series_view(
                origin="/model/prediction_gap",
                contents=[paths[m].prediction_gap, paths[m].prediction_gap_threshold, paths[m].gap_update],
                name=f"{m}: prediction gap vs threshold (red; points: updates)",
                plot_legend=rrb.PlotLegend(visible=False),
            ),
            grid_columns=2,
        ),
        "Learning: when and how did the model change?",
    )
    trajectory = side_by_side(
        lambda m: rrb.Spatial3DView(
            origin=f"/relative/{m}",
            name=f"{m}: truth and estimate relative to the reference, RTN (Hill) frame [m]",
            time_ranges=trail,
            line_grid=rrb.LineGrid3D(visible=True),
        ),
        "Trajectory: relative to the reference (RTN)",
    )
    events = rrb.TextLogView(
        origin="/",
        contents=["/events/**", "/recorder/**"],
        name="Events (mode, time in hours, text)",
        # The text starts with the mode, the time in hours and the kind (a narrow entity-path column hid the mode).
        columns=rrb.TextLogColumns(
            timeline_columns=[rrb.encodings.TimelineColumn(timeline=SIM_TIME_TIMELINE, visible=False)],
            text_log_columns=[
                rrb.encodings.TextLogColumn(kind="EntityPath", visible=False),
                rrb.encodings.TextLogColumn(kind="LogLevel", visible=True),
                rrb.encodings.TextLogColumn(kind="Body", visible=True),
            ],
        ),
        format_options=rrb.TextLogFormat(monospace_body=True),
    )
    tabs = rrb.Tabs(tracking, cost, learning, trajectory, active_tab=active_tab)
    return rrb.Blueprint(
        rrb.Vertical(
            tabs,
            rrb.Horizontal(events, rrb.TextDocumentView(origin=SCENARIO_PATH, name="Scenario"), column_shares=[3, 1]),
            row_shares=[4, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def _series_view(**kwargs) -> rrb.TimeSeriesView:
    """A time-series view that shows the whole run, not the viewer's default window around the cursor.

    No legend: in views this small it covers the lines, so each view's title names its lines and colours.
    """
    kwargs.setdefault("plot_legend", rrb.PlotLegend(visible=False))
    return rrb.TimeSeriesView(axis_x=rrb.TimeAxis(view_range=_WHOLE_RUN), **kwargs)


# --- buffering -----------------------------------------------------------------------------------

_VECTOR_FIELDS = (
    "r_true",
    "v_true",
    "r_estimate",
    "v_estimate",
    "r_reference",
    "v_reference",
    "position_error_rtn",
    "thrust_rtn",
    "guidance_target_rtn",
)
_SCALAR_FIELDS = (
    "position_error_log10",  # StepRecord properties, derived from its fields
    "delta_v_excess",
    "delta_v_ratio",
    "navigation_position_error",
    "navigation_velocity_error",
    "delta_v",
    "delta_v_lower_bound",
    "covariance_trace",
    "prediction_gap",
    "prediction_gap_threshold",
    "nmpc_solve_time",
    "nmpc_status",
    "effort_scale",
)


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
            (:class:`cosim.drag_tracking.HourlyDragTruth`) is logged beside the deployed drag.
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
        if blueprint is None:
            blueprint = default_blueprint(
                self.modes, self.coefficient_names, trail_duration_s=trail_duration_s, approach_s=self.approach_s
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        try:
            self._rec.save(self.path, default_blueprint=blueprint)
        except Exception as exc:  # rerun raises plain exceptions for I/O problems
            self._rec.disconnect()
            raise RecordingError(f"cannot write the recording to {self.path}: {exc}") from exc
        self._log_static_styles()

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

    # The listener interface of the loop (cosim.step.StepListener).
    def on_step(self, mode: str, record: StepRecord) -> None:
        self.log_step(mode, record)

    def on_event(self, event: RunEvent) -> None:
        self.log_event(event.mode, event.step, event.time_s, event.kind, event.message, event.level)
        if event.kind == "model_update" and event.coefficients is not None:
            self.log_model_update(event.mode, event.step, event.time_s, event.coefficients)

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
            self._rec.flush()
        except Exception as exc:  # rerun raises plain exceptions for I/O problems (a full disk)
            raise RecordingError(f"cannot finish the recording {self.path}: {exc}") from exc
        finally:
            self._rec.disconnect()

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
        rec, paths = self._rec, self._paths[mode]
        for step, sim_time_s, values in marks:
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
        self._send_theory(steps, times)
        self._send_plans(paths.plan, buffer, steps, times)
        if self.central_body.rotation_rate != 0.0 and mode == self.modes[0]:
            # The body turns under the orbit: its attitude about z at every step (the modes share the times).
            half = 0.5 * (self.central_body.rotation_angle0 + self.central_body.rotation_rate * times)
            quaternions = np.column_stack([np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)])  # xyzw
            send(EARTH_PATH, index, rr.Transform3D.columns(quaternion=quaternions))
        buffer.clear()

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
        """Earth, colours and legend names, logged once as static data."""
        log = self._rec.log
        body = self.central_body
        log(
            EARTH_PATH,
            rr.Ellipsoids3D(
                half_sizes=[list(body.half_sizes)],
                colors=[_EARTH_COLOR],
                fill_mode="TransparentFillMajorWireframe",
                labels=[body.label],
            ),
            static=True,
        )
        for name in self.coefficient_names:
            log(theory_path(name), rr.SeriesLines(colors=[_THEORY_COLOR], names=["theory"]), static=True)
        for entity in THRUST_BOUND_PATHS:
            # grey, like the theory lines: the radial thrust is drawn in red
            log(entity, rr.SeriesLines(colors=[_THEORY_COLOR], names=["bound"], widths=[1.5]), static=True)
        for index, mode in enumerate(self.modes):
            self._log_mode_styles(self._paths[mode], _MODE_COLORS[index % len(_MODE_COLORS)])

    def _log_mode_styles(self, paths: ModePaths, color: tuple[int, int, int]) -> None:
        log, mode = self._rec.log, paths.mode
        light = tuple(int(c + 0.5 * (255 - c)) for c in color)

        def line(entity: str, name: str, line_color=color, width: float = 1.5) -> None:
            log(entity, rr.SeriesLines(colors=[line_color], names=[name], widths=[width]), static=True)

        log(paths.truth, rr.Points3D.from_fields(colors=[color], radii=[-2.0]), static=True)
        log(paths.reference, rr.Points3D.from_fields(colors=[_REFERENCE_COLOR], radii=[-1.5]), static=True)
        log(paths.estimate, rr.Points3D.from_fields(colors=[light], radii=[-1.5]), static=True)
        log(paths.plan, rr.LineStrips3D.from_fields(colors=[_PLAN_COLOR], radii=[-1.0]), static=True)
        log(paths.relative_truth, rr.Points3D.from_fields(colors=[color], radii=[-2.5]), static=True)
        log(paths.relative_estimate, rr.Points3D.from_fields(colors=[light], radii=[-1.5]), static=True)
        log(
            paths.relative_reference,
            rr.Points3D([[0.0, 0.0, 0.0]], colors=[_REFERENCE_COLOR], radii=[-6.0], labels=["reference"]),
            static=True,
        )
        log(paths.position_error_log10, rr.SeriesLines(colors=[color], names=[f"log10 |error| {mode}"]), static=True)
        line(paths.delta_v_excess, f"excess {mode}")
        line(paths.delta_v_ratio, f"ratio {mode}")
        for name in self.coefficient_names:
            log(
                paths.coefficient_update[name],
                rr.SeriesPoints(colors=[_THRESHOLD_COLOR], names=[f"update {mode}"], marker_sizes=[6.0]),
                static=True,
            )
        log(
            paths.gap_update, rr.SeriesPoints(colors=[color], names=[f"update {mode}"], marker_sizes=[6.0]), static=True
        )
        for entity in (paths.state_truth, paths.state_estimate, paths.state_reference):
            log(entity, rr.SeriesLines(names=[f"{s} {mode}" for s in STATE_NAMES]), static=True)
        for group in (paths.position_error, paths.thrust):
            for component, rtn_color in zip(RTN_COMPONENTS, _RTN_COLORS, strict=True):
                line(group[component], f"{component} {mode}", rtn_color)
            line(group["norm"], mode)
        for component, rtn_color in zip(RTN_COMPONENTS, _RTN_COLORS, strict=True):
            line(paths.guidance_target[component], f"planned {component} {mode}", rtn_color, width=0.75)
        line(paths.guidance_target["norm"], f"planned {mode}", width=0.75)
        line(paths.effort_scale, f"effort scale {mode}")
        line(paths.navigation_position_error, f"position {mode} [m]")
        line(paths.navigation_velocity_error, f"velocity {mode} [m/s]", light)
        line(paths.delta_v, mode)
        line(paths.delta_v_lower_bound, f"lower bound {mode}", light)
        for entity in paths.drag_truth.values():
            line(entity, f"hourly truth {mode}", (20, 20, 20), width=1.5)
        for name in self.coefficient_names:
            line(paths.deployed[name], f"deployed {mode}", width=2.0)
            line(paths.candidate[name], f"candidate {mode}", light, width=1.0)
        line(paths.covariance_trace, mode)
        line(paths.prediction_gap, f"gap {mode}")
        line(paths.prediction_gap_threshold, f"threshold {mode}", _THRESHOLD_COLOR)
        line(paths.nmpc_solve_time, mode)
        log(paths.nmpc_status, rr.SeriesPoints(colors=[color], names=[mode], marker_sizes=[2.0]), static=True)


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
