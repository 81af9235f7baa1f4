"""One record per control step, and the listeners that receive it.

The loop produces one :class:`StepRecord` per control node of a mode and one :class:`RunEvent` per discrete
event (a model update, a rejected fix, a solver fallback). It hands both to its listeners, in order: the
mode's :class:`ModeSeries` (from which the metrics are computed), the recorder, the progress display. Adding a
signal means adding one field here; the series exposes it as a column and the recorder logs it. Signals
derived from the fields alone (the error's log10, the delta-v excess and ratio) are properties, so the loop
does not compute them.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field, fields
from typing import Protocol

import numpy as np

from controllers.flight import FlightTelemetry
from controllers.kernel.frames import to_rtn

__all__ = ["StepRecord", "RunEvent", "StepListener", "ModeSeries", "EVENT_HISTORY", "step_record"]

EVENT_HISTORY = 2000  # events kept per mode in memory (all are counted; the recording keeps every one)


@dataclass(frozen=True, kw_only=True)
class StepRecord:
    """The signals of one control step of one mode. SI units, inertial frame unless noted.

    Attributes:
        step: the control step index k (the ``step`` timeline); the node is at t_k = k * dt.
        time_s: simulated time since the start of operations [s] (the ``sim_time`` timeline).
        r_true, v_true: truth position [m] and velocity [m/s], shape (3,).
        r_estimate, v_estimate: navigation estimate [m], [m/s].
        r_reference, v_reference: reference trajectory [m], [m/s].
        position_error_rtn: truth - reference [m], in the RTN frame of the reference.
        navigation_position_error: |r_estimate - r_true| [m].
        navigation_velocity_error: |v_estimate - v_true| [m/s].
        thrust_rtn: commanded thrust acceleration over [t_k, t_k+1] in the reference's RTN frame [m/s^2].
        delta_v: cumulative delta-v so far, the plant's own integral of |u| [m/s].
        delta_v_lower_bound: a lower bound of ``delta_v`` that no run can undercut, from the orbit's energy and
            the work of the natural forces since the start (:mod:`cosim.master.bound`) [m/s].
        delta_v_floor: the integral of |a_drag + a_srp| so far (on a hovering reference |a_kin - a_natural|),
            from the plant's outputs [m/s]: what holding the reference costs once on it; no bound during a
            transfer (drag does useful work there).
        orbital_work: W = int v . a_natural dt so far, the natural forces' work per unit mass [m^2/s^2].
        coefficients: deployed model coefficients (canonical units), shape (n_coefficients,).
        nmpc_solve_time: wall time of the NMPC solve [s]; nan where there was no solve.
        nmpc_status: 0 ok (or no solve), 1 fallback.
        candidate_coefficients: the recursive (RSINDy) estimate, or None when there is none.
        covariance_trace: trace of the RLS covariance (nan if not applicable).
        prediction_gap: candidate-versus-deployed prediction gap (nan if not applicable).
        prediction_gap_threshold: the supervisor's threshold on that gap (nan if not applicable).
        nmpc_plan: the NMPC's predicted positions [m], shape (N+1, 3), or None.
        a_natural_true: the plant's own natural acceleration at the node [m/s^2] (truth: for the metrics'
            identification report, never for the flight software), or None.
        a_nongravitational_true: the plant's drag + SRP at the node [m/s^2] (truth, for the metrics' independent
            lower bound of the approach), or None.
        guidance_target_rtn: the guidance's planned position deviation from the reference at the node, in
            its RTN frame [m] (zero in station keeping).
        effort_scale: the noise-aware multiplier of the NMPC's effort weight at this step (1 = as tuned).
    """

    step: int
    time_s: float
    r_true: np.ndarray
    v_true: np.ndarray
    r_estimate: np.ndarray
    v_estimate: np.ndarray
    r_reference: np.ndarray
    v_reference: np.ndarray
    position_error_rtn: np.ndarray
    navigation_position_error: float
    navigation_velocity_error: float
    thrust_rtn: np.ndarray
    delta_v: float
    delta_v_lower_bound: float
    coefficients: np.ndarray
    delta_v_floor: float = math.nan
    orbital_work: float = math.nan
    nmpc_solve_time: float = math.nan
    nmpc_status: int = 0
    candidate_coefficients: np.ndarray | None = None
    covariance_trace: float = math.nan
    prediction_gap: float = math.nan
    prediction_gap_threshold: float = math.nan
    nmpc_plan: np.ndarray | None = None
    a_natural_true: np.ndarray | None = None
    a_nongravitational_true: np.ndarray | None = None
    guidance_target_rtn: np.ndarray = field(default_factory=lambda: np.zeros(3))
    effort_scale: float = 1.0

    @property
    def position_error(self) -> float:
        """|r_true - r_reference| [m] (the norm is the same in RTN and inertial axes)."""
        return float(np.linalg.norm(self.position_error_rtn))

    @property
    def position_error_log10(self) -> float:
        """log10 of :attr:`position_error` [log10 m], floored at 1 mm (the recording's log-scale view)."""
        return math.log10(max(self.position_error, 1e-3))

    @property
    def delta_v_excess(self) -> float:
        """delta_v - delta_v_lower_bound so far [m/s]: what was spent beyond the bound (never negative)."""
        return self.delta_v - self.delta_v_lower_bound

    @property
    def delta_v_ratio(self) -> float:
        """delta_v / delta_v_lower_bound so far (nan while the bound is still zero)."""
        return self.delta_v / self.delta_v_lower_bound if self.delta_v_lower_bound > 0 else math.nan


def step_record(
    k: int,
    time_s: float,
    truth,
    telemetry: FlightTelemetry,
    x_ref: np.ndarray,
    *,
    delta_v_lower_bound: float,
    delta_v_floor: float = math.nan,
    orbital_work: float = math.nan,
) -> StepRecord:
    """The record of node k: the plant's outputs (``truth``) and the flight software's telemetry at t_k, the
    reference there, the bound, the floor and the natural forces' work so far; the thrust is the one decided
    for [t_k, t_k+1]."""
    x = telemetry.x_estimate
    r_ref, v_ref = x_ref[:3], x_ref[3:]
    target = telemetry.guidance_target
    return StepRecord(
        step=k,
        time_s=time_s,
        r_true=truth.r,
        v_true=truth.v,
        r_estimate=x[:3],
        v_estimate=x[3:],
        r_reference=r_ref,
        v_reference=v_ref,
        position_error_rtn=to_rtn(truth.r - r_ref, r_ref, v_ref),
        navigation_position_error=float(np.linalg.norm(x[:3] - truth.r)),
        navigation_velocity_error=float(np.linalg.norm(x[3:] - truth.v)),
        thrust_rtn=to_rtn(telemetry.thrust, r_ref, v_ref),
        delta_v=float(truth.delta_v),
        delta_v_lower_bound=delta_v_lower_bound,
        delta_v_floor=delta_v_floor,
        orbital_work=orbital_work,
        coefficients=telemetry.coefficients,
        nmpc_solve_time=telemetry.nmpc_solve_time_s,
        nmpc_status=int(telemetry.nmpc_fallback),
        candidate_coefficients=telemetry.candidate_coefficients,
        covariance_trace=telemetry.rls_covariance_trace,
        prediction_gap=telemetry.prediction_gap,
        prediction_gap_threshold=telemetry.prediction_gap_threshold,
        nmpc_plan=telemetry.nmpc_plan,
        a_natural_true=truth.a_natural,
        a_nongravitational_true=truth.a_drag + truth.a_srp,
        guidance_target_rtn=np.zeros(3) if target is None else to_rtn(target, r_ref, v_ref),
        effort_scale=telemetry.effort_scale,
    )


FIELDS = tuple(f.name for f in fields(StepRecord))
_OPTIONAL = ("candidate_coefficients", "nmpc_plan", "a_natural_true", "a_nongravitational_true")


@dataclass(frozen=True)
class RunEvent:
    """A discrete event of one mode: ``kind`` is a short tag (``model_update``), ``level`` a Rerun level."""

    mode: str
    step: int
    time_s: float
    kind: str
    message: str
    level: str = "INFO"
    coefficients: np.ndarray | None = None  # the new model's, on a ``model_update``
    values: dict | None = None  # numbers of the event (a planned transfer's delta-v, ...), SI


class StepListener(Protocol):
    """What the loop calls: once per control step, and once per event, of any mode."""

    def on_step(self, mode: str, record: StepRecord) -> None: ...

    def on_event(self, event: RunEvent) -> None: ...


@dataclass
class ModeSeries:
    """The records of one mode, kept in memory; columns as arrays for the metrics, tests and notebooks.

    Events are counted by kind; the last :data:`EVENT_HISTORY` are kept (a noisy run can produce one per
    sensor sample, and the recording keeps every one of them anyway).
    """

    mode: str = ""
    records: list[StepRecord] = field(default_factory=list)
    model_updates: list[tuple[float, np.ndarray]] = field(default_factory=list)
    events: deque[RunEvent] = field(default_factory=lambda: deque(maxlen=EVENT_HISTORY))
    event_counts: Counter[str] = field(default_factory=Counter)
    transfers: list[dict] = field(default_factory=list)  # every planned transfer (guidance), in order
    arrivals: list[dict] = field(default_factory=list)  # every arrival on station (guidance), in order
    # The last model update's statement of what the fixes determined, per term: 1 - posterior/prior variance
    # (identification from the fixes only; None otherwise).
    information_share: dict[str, float] | None = None

    def on_step(self, mode: str, record: StepRecord) -> None:
        if mode == self.mode:
            self.records.append(record)

    def on_event(self, event: RunEvent) -> None:
        if event.mode != self.mode:
            return
        self.events.append(event)
        self.event_counts[event.kind] += 1
        if event.kind == "model_update":
            if event.coefficients is None:
                raise ValueError(
                    f"a model_update event of the {event.mode} mode at step {event.step} carries no coefficients"
                )
            self.model_updates.append((event.time_s, event.coefficients))
            if event.values is not None and "information_share" in event.values:
                self.information_share = dict(event.values["information_share"])
        if event.kind == "guidance_transfer_planned" and event.values is not None:
            self.transfers.append(dict(event.values))
        if event.kind == "guidance_arrived" and event.values is not None:
            self.arrivals.append(dict(event.values))

    def __len__(self) -> int:
        return len(self.records)

    @property
    def time_s(self) -> np.ndarray:
        return self.column("time_s")

    def column(self, name: str) -> np.ndarray:
        """One field of every record stacked along the first axis (``position_error`` is the RTN norm)."""
        if name == "position_error":
            return np.array([r.position_error for r in self.records])
        if name not in FIELDS:
            raise KeyError(f"no step signal {name!r}; signals: {', '.join(FIELDS)}")
        values = [getattr(r, name) for r in self.records]
        if name in ("candidate_coefficients", "nmpc_plan") or any(v is None for v in values):
            return np.array(values, dtype=object)
        return np.asarray(values)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every numeric signal as an array keyed by its name, plus ``position_error_m`` (row k is node k).

        The optional signals (the RSINDy candidate, the plan, the truth's acceleration) are left out, except the
        truth's acceleration where every record has it."""
        out = {name: self.column(name) for name in FIELDS if name not in _OPTIONAL}
        if self.records and all(r.a_natural_true is not None for r in self.records):
            out["a_natural_true"] = self.column("a_natural_true")
        out["position_error_m"] = self.column("position_error")
        return out
