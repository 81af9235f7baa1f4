"""A run's events: the scenario's windows of time (storms, outages), which events matter most, and their table.

A reader of a storm run must see when the storm was, and a reader of ``vleo-sparse`` when the GNSS fixes
stopped, without the scenario file. :func:`scenario_windows` collects them from the effective scenario:

* ``storm``: a ``[[space_weather]]`` multiplier of the table atmosphere (labelled with its factor), or a
  stretch of NRLMSIS's record with a 3-hourly ap >= 39 (a NOAA G1 storm or more);
* ``outage``: a scheduled GNSS outage (``sensor.gaps_h``).

:func:`phase_edges_h` gives the boundaries between the stretches the drag tracking is judged over
(``identification.phases``: each UTC day of NRLMSIS, each constant stretch of the table's multipliers).

A run raises hundreds of events (navigation outliers, supervisor checks); :data:`KEY_EVENT_KINDS` are the few
that change what flies or what is judged (model updates, transfer plans, the end of the approach, a detected
change of the force, a navigation reset). The recording's event log opens on them, and
``orbit-cosim events RUN --key`` lists only them (:func:`format_events_table`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cosim.config import Scenario

__all__ = [
    "Window",
    "WINDOW_KINDS",
    "KEY_EVENT_KINDS",
    "scenario_windows",
    "phase_edges_h",
    "windows_from_json",
    "is_key_event",
    "window_events",
    "format_events_table",
]

KEY_EVENT_KINDS = (
    "model_update",
    "guidance_transfer_planned",
    "guidance_transfer_stretched",
    "guidance_transfer_infeasible",
    "guidance_arrived",
    "approach",
    "identification_change_detected",
    "navigation_divergence_reset",
    "storm",
    "outage",
)

WINDOW_KINDS = ("storm", "outage")


@dataclass(frozen=True)
class Window:
    """A stretch of the run [h] with a short label (``density x2``, ``ap >= 39``, ``GNSS outage``)."""

    kind: str
    start_h: float
    end_h: float
    label: str

    def to_json(self) -> dict:
        return asdict(self)


def scenario_windows(sc: Scenario) -> list[Window]:
    """The storms and outages of the run, clipped to its duration, in time order (none for a small body)."""
    duration = sc.scenario.duration_h
    windows: list[Window] = []
    if sc.plant.body == "earth":
        if sc.plant.atmosphere == "table":
            for ev in sc.space_weather:
                if ev.start_h < duration:
                    label = f"density x{ev.density_scale:g}"
                    windows.append(Window("storm", ev.start_h, min(ev.end_h, duration), label))
        else:
            from cosim.world.truth_atmosphere import storm_windows_h

            windows += [Window("storm", a, b, "ap >= 39") for a, b in storm_windows_h(sc)]
    for start, end in sc.sensor.gaps_h:
        if start < duration:
            windows.append(Window("outage", float(start), float(min(end, duration)), "GNSS outage"))
    return sorted(windows, key=lambda w: (w.start_h, w.kind))


def phase_edges_h(sc: Scenario) -> list[float]:
    """The inner boundaries [h] between the drag-tracking phases (none when the run is one phase)."""
    if sc.plant.body != "earth":
        return []
    from cosim.world.truth_atmosphere import atmosphere_phases_h

    return [start for start, _ in atmosphere_phases_h(sc)[1:]]


def windows_from_json(items: Iterable[Mapping], storms_h: Sequence[Sequence[float]] = ()) -> list[Window]:
    """Windows back from their JSON form; ``storms_h`` are bare [start_h, end_h] storms (older series files)."""
    out = [Window(str(w["kind"]), float(w["start_h"]), float(w["end_h"]), str(w.get("label", ""))) for w in items]
    if not out:
        out = [Window("storm", float(a), float(b), "storm") for a, b in storms_h]
    return out


def is_key_event(kind: str, level: str = "INFO") -> bool:
    """Whether an event is one the event log opens on (a key kind, or an error)."""
    return kind in KEY_EVENT_KINDS or str(level).upper() in ("ERROR", "CRITICAL")


def window_events(windows: Iterable[Window]) -> list[dict]:
    """The windows as events at their start (the event dicts of :mod:`cosim.outputs.series_io`, mode ``scenario``)."""
    return [
        {
            "mode": "scenario",
            "step": -1,
            "time_s": 3600.0 * w.start_h,
            "kind": w.kind,
            "level": "INFO",
            "message": f"{w.label} from {w.start_h:g} h to {w.end_h:g} h",
        }
        for w in windows
    ]


def format_events_table(
    events: Mapping[str, Sequence[Mapping]],
    *,
    windows: Sequence[Window] = (),
    key_only: bool = False,
    kinds: Sequence[str] = (),
    modes: Sequence[str] = (),
    counts: Mapping[str, Mapping[str, int]] | None = None,
    width: int = 110,
) -> str:
    """Every mode's events (and the scenario's windows) in time order, one row each: time [h], mode, level,
    kind and the message on one line, cut to ``width`` characters. ``kinds`` keeps the kinds that start with
    one of its strings; ``counts`` (mode -> kind -> count) adds the events no longer in ``events``."""
    rows = [dict(e, mode=mode) for mode, evs in events.items() if not modes or mode in modes for e in evs]
    if not modes or "scenario" in modes:
        rows += window_events(windows)
    rows = [
        r
        for r in rows
        if (not key_only or is_key_event(str(r["kind"]), str(r["level"])))
        and (not kinds or any(str(r["kind"]).startswith(k) for k in kinds))
    ]
    rows.sort(key=lambda r: (float(r["time_s"]), r["mode"] != "scenario", str(r["mode"])))
    mode_width = max([len("mode"), *(len(str(r["mode"])) for r in rows)])
    kind_width = max([len("kind"), *(len(str(r["kind"])) for r in rows)])
    head = f"{'t [h]':>8}  {'mode':<{mode_width}}  {'level':<5}  {'kind':<{kind_width}}  message"
    lines = [head, "-" * len(head)]
    for r in rows:
        message = " ".join(line.strip() for line in str(r["message"]).splitlines())  # one row (the coefficients)
        text = f"{float(r['time_s']) / 3600.0:8.2f}  {r['mode']!s:<{mode_width}}  {r['level']!s:<5}  "
        text += f"{r['kind']!s:<{kind_width}}  {message}"
        lines.append(text if len(text) <= width else text[: width - 3] + "...")
    shown = len(rows)
    lines.append(f"{shown} event{'s' if shown != 1 else ''}" + (" (key events only)" if key_only else ""))
    if counts:
        kept = {m: len(evs) for m, evs in events.items()}
        for mode, by_kind in counts.items():
            missing = sum(by_kind.values()) - kept.get(mode, 0)
            if missing > 0:
                lines.append(f"{mode}: {missing} earlier events are not in the series file (the recording has all)")
    return "\n".join(lines)
