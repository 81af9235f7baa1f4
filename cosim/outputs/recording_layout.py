"""The recording's entity tree and its embedded layout (the blueprint), apart from the logging itself.

Every series entity ends in the mode name (``/metrics/position_error/norm/adaptive``), so a view on the parent
path overlays the modes on one axis. The tree, the timelines and the layout are documented in
``docs/recording.md``; user scripts depend on them, so change both together.

The layout is made twice: :func:`default_blueprint` without facts when the recording opens (a run killed
before its end still opens on the same tabs), and again at its end with :class:`LayoutFacts` (the axis
ranges the modes share, the terms worth a view, where each term's value comes from, the trajectory's scale),
sent as the new default blueprint.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import rerun.blueprint as rrb

from cosim.outputs.render import TAB_NAMES

__all__ = [
    "STEP_TIMELINE",
    "SIM_TIME_TIMELINE",
    "RTN_COMPONENTS",
    "TAB_NAMES",
    "ModePaths",
    "LayoutFacts",
    "theory_path",
    "THRUST_BOUND_PATHS",
    "EVENTS_SCENARIO_PATH",
    "KEY_EVENTS_SCENARIO_PATH",
    "TIMELINE_PATH",
    "SCENARIO_PATH",
    "RECORDER_LOG_PATH",
    "default_blueprint",
    "log_styles",
]

STEP_TIMELINE = "step"
SIM_TIME_TIMELINE = "sim_time"
RTN_COMPONENTS = ("radial", "transverse", "normal")
SCENARIO_PATH = "/scenario"
RECORDER_LOG_PATH = "/recorder/log"
EVENTS_SCENARIO_PATH = "/events/scenario"  # the scenario's storms and outages, as events at their start
KEY_EVENTS_SCENARIO_PATH = "/key_events/scenario"
TIMELINE_PATH = "/timeline"  # the events strip: the approach, storms, outages and model updates as bars
THRUST_BOUND_PATHS = ("/control/thrust_bound/upper", "/control/thrust_bound/lower")  # +- the norm bound
# Colours (RGB). Modes get distinct hues; RTN components keep the same hue in every mode view.
_MODE_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))
_COLOUR_NAMES = ("blue", "orange", "green", "red", "purple", "brown")
_RTN_COLORS = ((228, 26, 28), (77, 175, 74), (55, 126, 184))
_THEORY_COLOR = (160, 160, 160)
_THRESHOLD_COLOR = (200, 60, 60)
_REFERENCE_COLOR = (230, 230, 230)
_PLAN_COLOR = (250, 210, 40)
_TRUTH_COLOR = (235, 235, 235)  # white on the viewer's dark background (black in the report's figures)
LEARNING_KEY_PATH = "/learning_key"
_LEARNING_KEY = """**How to read the learning views** (one view per coefficient any mode estimated or deployed;
canonical units; the title says where each mode's value comes from: *learned from the fixes*, *not determined by the
fixes*, *given by the navigation prior*).

* thick line, the mode's colour: the **deployed** coefficient (what the NMPC flies);
* thin light line: the in-flight **estimate** (the candidate);
* red points: the accepted **model updates**;
* grey: the **theory** (for the drag: at the reference density);
* white: the truth's **hourly projection** (the drag); dark line from the approach on: the truth's projection
  onto the mode's deployed terms;
* the gap view: log10 of the candidate's prediction gap against the supervisor's threshold (red).
"""
_WHOLE_RUN = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())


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
    relative_axes: str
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
    truth_projection: dict[str, str]
    gap_update: str
    covariance_trace: str
    prediction_gap: str
    prediction_gap_threshold: str
    prediction_gap_log10: str
    prediction_gap_threshold_log10: str
    nmpc_solve_time: str
    nmpc_status: str
    guidance_target: dict[str, str]
    effort_scale: str
    events: str
    key_events: str
    timeline_updates: str
    # the hourly truth projection of each drag coefficient (cosim.outputs.drag_tracking), beside deployed and candidate
    drag_truth: dict[str, str] = field(default_factory=dict)

    @classmethod
    def for_mode(cls, mode: str, coefficient_names: Sequence[str]) -> ModePaths:
        components = (*RTN_COMPONENTS, "norm")
        coefficient = "/model/coefficients/{}/{}/" + mode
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
            relative_axes=f"/relative/{mode}/axes",
            navigation_position_error=f"/metrics/navigation_error/position/{mode}",
            navigation_velocity_error=f"/metrics/navigation_error/velocity/{mode}",
            thrust={c: f"/control/thrust/{c}/{mode}" for c in components},
            delta_v=f"/control/delta_v/actual/{mode}",
            delta_v_lower_bound=f"/control/delta_v/lower_bound/{mode}",
            delta_v_excess=f"/control/delta_v/excess/{mode}",
            delta_v_ratio=f"/control/delta_v/ratio/{mode}",
            deployed={n: coefficient.format(n, "deployed") for n in coefficient_names},
            candidate={n: coefficient.format(n, "candidate") for n in coefficient_names},
            coefficient_update={n: coefficient.format(n, "update") for n in coefficient_names},
            truth_projection={n: coefficient.format(n, "truth_projection") for n in coefficient_names},
            gap_update=f"/model/prediction_gap/update/{mode}",
            covariance_trace=f"/model/covariance_trace/{mode}",
            prediction_gap=f"/model/prediction_gap/gap/{mode}",
            prediction_gap_threshold=f"/model/prediction_gap/threshold/{mode}",
            prediction_gap_log10=f"/model/prediction_gap/log10/gap/{mode}",
            prediction_gap_threshold_log10=f"/model/prediction_gap/log10/threshold/{mode}",
            nmpc_solve_time=f"/nmpc/solve_time/{mode}",
            nmpc_status=f"/nmpc/status/{mode}",
            guidance_target={c: f"/guidance/target/{c}/{mode}" for c in components},
            effort_scale=f"/guidance/effort_scale/{mode}",
            events=f"/events/{mode}",
            key_events=f"/key_events/{mode}",
            timeline_updates=f"{TIMELINE_PATH}/model_update/{mode}",
            drag_truth={n: coefficient.format(n, "truth") for n in coefficient_names if n.startswith("drag")},
        )


def theory_path(coefficient_name: str) -> str:
    """Entity of a coefficient's theoretical value (shared by all modes)."""
    return f"/model/coefficients/{coefficient_name}/theory"


@dataclass(frozen=True)
class LayoutFacts:
    """What the end of a run tells the layout (every field optional: None or empty leaves the viewer's default).

    Attributes:
        rtn_after_m: the RTN error after the approach, largest |component| over every mode [m].
        approach_m: the RTN error and the planned transfer over the whole run, largest |component| [m].
        thrust_limit: the thrust axis' half-range [m/s^2], fitted to the signal from the arrival (not to the bound).
        shown: the coefficients that get a view (a mode deployed or estimated them); None: all.
        sources: coefficient -> where each mode's value comes from (the view's title).
        omitted: coefficient -> why it has no view.
        scale_m: the length of the trajectory views' RTN axes and their grid spacing [m].
        acceleration_unit_m_s2: the canonical acceleration unit, for the gap view's title.
        term_ranges: coefficient -> its view's y range: the values on station, the theory and the truth.
    """

    rtn_after_m: float | None = None
    approach_m: float | None = None
    thrust_limit: float | None = None
    shown: tuple[str, ...] | None = None
    sources: Mapping[str, str] = field(default_factory=dict)
    omitted: Mapping[str, str] = field(default_factory=dict)
    scale_m: float | None = None
    acceleration_unit_m_s2: float | None = None
    term_ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)


def default_blueprint(
    modes: Sequence[str],
    coefficient_names: Sequence[str],
    *,
    trail_duration_s: float = 5400.0,
    active_tab: int | str = 0,
    approach_s: float = 0.0,
    max_thrust_acceleration: float = math.nan,
    facts: LayoutFacts | None = None,
) -> rrb.Blueprint:
    """The embedded layout: one tab per question, the modes on shared axes.

    Tabs (see :data:`TAB_NAMES`), each under a strip of the run's events (the approach, storms, GNSS outages
    and every mode's model updates, as bars on the same time axis):

    * **tracking**: log10 |truth - reference| of every mode over the whole run, |truth - reference| after the
      approach, then per mode its RTN components after the approach and the approach against the guidance's
      planned transfer (side by side on one shared range);
    * **cost**: delta-v above the lower bound and their ratio after the approach, every mode on one axis,
      then each mode's thrust acceleration per RTN axis on one shared range fitted to the signal;
    * **learning**: per coefficient that any mode estimated or deployed, one view of every mode's deployed
      value, its estimate, the theory, the truth's projection (hourly for the drag) and the updates; the
      prediction gap against the threshold (log10) of every mode; a key to the lines;
    * **trajectory**: per mode, the truth and the estimate relative to the reference in its RTN (Hill) frame,
      with labelled R, T, N axes of a stated length and a grid of that spacing.

    Below the tabs: the key events (model updates, transfer plans, storms, outages, the approach) first, every
    event in the next tab, and the scenario.

    Args:
        modes: the mode names, in recording order.
        coefficient_names: the library's coefficients.
        trail_duration_s: how much past trajectory the 3D views show behind the time cursor [s].
        active_tab: the tab shown first (its index, its :data:`TAB_NAMES` name or its title).
        approach_s: the end of the approach [s]; the after-the-approach views start there.
        max_thrust_acceleration: the thrust bound [m/s^2], written in the thrust views' titles.
        facts: what the end of the run tells (:class:`LayoutFacts`); None: the viewer fits each view.
    """
    if not trail_duration_s > 0.0:
        raise ValueError(f"trail_duration_s must be positive, got {trail_duration_s!r}")
    if not (math.isfinite(approach_s) and approach_s >= 0.0):
        raise ValueError(f"approach_s must be a finite time >= 0, got {approach_s!r}")
    if isinstance(active_tab, str) and active_tab in TAB_NAMES:
        active_tab = TAB_NAMES.index(active_tab)
    facts = facts or LayoutFacts()
    paths = {mode: ModePaths.for_mode(mode, coefficient_names) for mode in modes}
    after = rrb.VisibleTimeRange(
        SIM_TIME_TIMELINE,
        start=rrb.TimeRangeBoundary.absolute(seconds=float(approach_s)),
        end=rrb.TimeRangeBoundary.infinite(),
    )
    # With orbit.approach_h = "auto" the arrival is the flight's own (the guidance_arrived event), unknown here.
    approach = f"the approach to {approach_s / 3600.0:.2f} h"
    first = f" ({approach} first)" if approach_s > 0 else ""
    later = f"after {approach}" if approach_s > 0 else "(arrival: see the key events)"
    every = ", ".join(f"{m} {_COLOUR_NAMES[i % len(_COLOUR_NAMES)]}" for i, m in enumerate(modes))

    def side_by_side(make) -> rrb.Horizontal:
        return rrb.Horizontal(*[make(mode) for mode in modes])

    def over(*entities: str) -> list[str]:
        return [e.format(m=m) for e in entities for m in modes]

    rtn = _axis(facts.rtn_after_m)
    tracking = rrb.Vertical(
        _events_strip(modes),
        _series_view(
            contents=[paths[m].position_error_log10 for m in modes],
            name=f"log10 |truth - reference| [log10 m], whole run{first}: {every}",
        ),
        _series_view(
            contents=[paths[m].position_error["norm"] for m in modes],
            name=f"|truth - reference| {later} [m]: {every}",
            time_ranges=after,
        ),
        side_by_side(
            lambda m: _series_view(
                contents=[paths[m].position_error[c] for c in RTN_COMPONENTS],
                name=f"{m}: RTN error after the approach [m]: radial red, along-track green, normal blue",
                time_ranges=after,
                axis_y=rtn,
            )
        ),
        side_by_side(
            lambda m: _series_view(
                contents=[
                    *(paths[m].position_error[c] for c in RTN_COMPONENTS),
                    *(paths[m].guidance_target[c] for c in RTN_COMPONENTS),
                ],
                name=f"{m}: the approach, RTN [m]: error (thick) against the planned transfer (thin)",
                axis_y=_axis(facts.approach_m),
            )
        ),
        row_shares=[0.5, 1, 1, 1, 1],
        name="Tracking: how far from the reference?",
    )
    bound = max_thrust_acceleration
    thrust_bound_shown = math.isfinite(bound) and (facts.thrust_limit is None or bound <= facts.thrust_limit)
    cost = rrb.Vertical(
        _events_strip(modes),
        _series_view(
            contents=[paths[m].delta_v_excess for m in modes],
            name=f"delta-v - lower bound [m/s]{first}: {every}",
        ),
        _series_view(
            contents=[paths[m].delta_v_ratio for m in modes],
            name=f"delta-v / lower bound, whole run, shown {later}: {every}",
            time_ranges=after,
        ),
        side_by_side(
            lambda m: _series_view(
                contents=[*(paths[m].thrust[c] for c in RTN_COMPONENTS), *(THRUST_BOUND_PATHS * thrust_bound_shown)],
                name=f"{m}: thrust acceleration [m/s^2]"
                + (f", bound {bound:.3g}" if math.isfinite(bound) else "")
                + ("" if thrust_bound_shown else " (off the axis)")
                + ("; fitted from the arrival" if approach_s > 0 else "")
                + ": R red, T green, N blue",
                axis_y=_axis(facts.thrust_limit),
            )
        ),
        row_shares=[0.5, 1, 1, 1.4],
        name="Cost: what does it spend against the bound?",
    )
    shown = list(facts.shown) if facts.shown is not None else list(coefficient_names)
    term_views = [
        _series_view(
            contents=[
                *over(*(f"/model/coefficients/{n}/{kind}/{{m}}" for kind in ("deployed", "candidate", "update"))),
                theory_path(n),
                *([paths[m].drag_truth[n] for m in modes[:1]] if n in paths[modes[0]].drag_truth else []),
                *([] if n in paths[modes[0]].drag_truth else [paths[m].truth_projection[n] for m in modes]),
            ],
            name=f"{n} [canonical]" + (f": {facts.sources[n]}" if n in facts.sources else ""),
            axis_y=rrb.ScalarAxis(range=facts.term_ranges[n]) if n in facts.term_ranges else None,
        )
        for n in shown
    ]
    unit = facts.acceleration_unit_m_s2
    gap_view = _series_view(
        contents=over("/model/prediction_gap/log10/gap/{m}", "/model/prediction_gap/log10/threshold/{m}"),
        name="log10 gap vs threshold (red) [DU/TU²" + (f" = {unit:.3g} m/s²]" if unit else "]"),
    )
    key = rrb.TextDocumentView(origin=LEARNING_KEY_PATH, name="How to read the learning views")
    learning = rrb.Vertical(
        _events_strip(modes),
        rrb.Grid(*term_views, gap_view, key, grid_columns=2 if len(term_views) + 2 <= 4 else 3),
        row_shares=[0.5, 4],
        name="Learning: when and how did the model change?",
    )
    scale = facts.scale_m
    trajectory = side_by_side(
        lambda m: rrb.Spatial3DView(
            origin=f"/relative/{m}",
            name=f"{m}: RTN"
            + (f", axes and grid {scale:g} m" if scale else " [m]")
            + ": truth (dark) and estimate (light) relative to the reference (Hill frame)",
            time_ranges=rrb.VisibleTimeRange(
                SIM_TIME_TIMELINE,
                start=rrb.TimeRangeBoundary.cursor_relative(seconds=-float(trail_duration_s)),
                end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
            ),
            line_grid=rrb.LineGrid3D(visible=True, spacing=scale) if scale else rrb.LineGrid3D(visible=True),
            # from above the radial-along-track plane, behind and outside: R to the right, T into the view, N up
            eye_controls=rrb.EyeControls3D(
                position=[1.4 * scale, -1.9 * scale, 1.2 * scale], look_target=[0.0, 0.0, 0.0], eye_up=[0, 0, 1]
            )
            if scale
            else None,
        )
    )
    trajectory = rrb.Horizontal(*trajectory.contents, name="Trajectory: relative to the reference (RTN)")
    tabs = rrb.Tabs(tracking, cost, learning, trajectory, active_tab=active_tab)
    events = rrb.Tabs(
        _event_log(["/key_events/**", "/recorder/**"], "Key events: model updates, transfer plans, storms, outages"),
        _event_log(["/events/**", "/recorder/**"], "All events"),
        active_tab=0,
    )
    return rrb.Blueprint(
        rrb.Vertical(
            tabs,
            rrb.Horizontal(events, rrb.TextDocumentView(origin=SCENARIO_PATH, name="Scenario"), column_shares=[3, 1]),
            row_shares=[3, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def _axis(half_range: float | None) -> rrb.ScalarAxis | None:
    """A symmetric y axis of +- ``half_range`` (None: the viewer fits the view)."""
    if half_range is None or not (math.isfinite(half_range) and half_range > 0):
        return None
    return rrb.ScalarAxis(range=(-float(half_range), float(half_range)))


def _events_strip(modes: Sequence[str]) -> rrb.TimeSeriesView:
    """The run's events on the tabs' time axis: bars for the approach (top), storms and outages, points for
    each mode's model updates (one row per mode, below)."""
    return _series_view(
        contents=[f"{TIMELINE_PATH}/**"],
        name="events: approach (grey), storms (orange), GNSS outages (blue-grey); points: model updates per mode",
        axis_y=rrb.ScalarAxis(range=(-len(modes) - 0.5, 3.5), zoom_lock=True),
    )


def _event_log(contents: list[str], name: str) -> rrb.TextLogView:
    # The text starts with the mode, the time in hours and the kind (a narrow entity-path column hid the mode).
    return rrb.TextLogView(
        origin="/",
        contents=contents,
        name=name,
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


def _series_view(**kwargs) -> rrb.TimeSeriesView:
    """A time-series view of the whole run (not the viewer's window around the cursor), without a legend:
    in views this small it covers the lines, so each view's title names its lines and colours."""
    kwargs.setdefault("origin", "/")
    kwargs.setdefault("plot_legend", rrb.PlotLegend(visible=False))
    if kwargs.get("axis_y") is None:
        kwargs.pop("axis_y", None)
    return rrb.TimeSeriesView(axis_x=rrb.TimeAxis(view_range=_WHOLE_RUN), **kwargs)


def log_styles(rec, mode_paths: Sequence[ModePaths], coefficient_names: Sequence[str]) -> None:
    """Colours and legend names of every entity, and the learning views' key, logged once as static data."""
    import rerun as rr

    log = rec.log
    log(LEARNING_KEY_PATH, rr.TextDocument(_LEARNING_KEY, media_type=rr.MediaType.MARKDOWN), static=True)
    for name in coefficient_names:
        log(theory_path(name), rr.SeriesLines(colors=[_THEORY_COLOR], names=["theory"]), static=True)
    for entity in THRUST_BOUND_PATHS:
        # grey, like the theory lines: the radial thrust is drawn in red
        log(entity, rr.SeriesLines(colors=[_THEORY_COLOR], names=["bound"], widths=[1.5]), static=True)
    for index, paths in enumerate(mode_paths):
        _log_mode_styles(rec, paths, coefficient_names, _MODE_COLORS[index % len(_MODE_COLORS)])


def _log_mode_styles(rec, paths: ModePaths, coefficient_names: Sequence[str], color: tuple[int, int, int]) -> None:
    import rerun as rr

    log, mode = rec.log, paths.mode
    light = tuple(int(c + 0.55 * (255 - c)) for c in color)
    dark = tuple(int(0.55 * c) for c in color)

    def line(entity: str, name: str, line_color=color, width: float = 1.5, step: bool = False) -> None:
        interpolation = rr.components.InterpolationMode.StepAfter if step else rr.components.InterpolationMode.Linear
        series = rr.SeriesLines(colors=[line_color], names=[name], widths=[width], interpolation_mode=interpolation)
        log(entity, series, static=True)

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
    line(paths.position_error_log10, f"log10 |error| {mode}")
    line(paths.delta_v_excess, f"excess {mode}")
    line(paths.delta_v_ratio, f"ratio {mode}")
    for name in coefficient_names:
        log(
            paths.coefficient_update[name],
            rr.SeriesPoints(colors=[_THRESHOLD_COLOR], names=[f"update {mode}"], marker_sizes=[6.0]),
            static=True,
        )
    log(paths.gap_update, rr.SeriesPoints(colors=[color], names=[f"update {mode}"], marker_sizes=[6.0]), static=True)
    log(paths.timeline_updates, rr.SeriesPoints(colors=[color], names=[f"model update {mode}"], marker_sizes=[5.0]),
        static=True)  # fmt: skip
    for entity in (paths.state_truth, paths.state_estimate, paths.state_reference):
        log(entity, rr.SeriesLines(names=[f"{s} {mode}" for s in ("x", "y", "z", "vx", "vy", "vz")]), static=True)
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
        line(entity, f"hourly truth {mode}", _TRUTH_COLOR, width=1.5)
    for name in coefficient_names:
        line(paths.deployed[name], f"deployed {mode}", width=3.0, step=True)
        line(paths.candidate[name], f"estimate {mode}", light, width=1.0)
        line(paths.truth_projection[name], f"truth projection {mode}", dark, width=1.5)
    line(paths.covariance_trace, mode)
    line(paths.prediction_gap, f"gap {mode}")
    line(paths.prediction_gap_threshold, f"threshold {mode}", _THRESHOLD_COLOR)
    line(paths.prediction_gap_log10, f"log10 gap {mode}")
    line(paths.prediction_gap_threshold_log10, f"log10 threshold {mode}", _THRESHOLD_COLOR)
    line(paths.nmpc_solve_time, mode)
    log(paths.nmpc_status, rr.SeriesPoints(colors=[color], names=[mode], marker_sizes=[2.0]), static=True)
