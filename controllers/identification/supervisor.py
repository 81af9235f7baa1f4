"""Update supervisor: the hierarchical validation that decides when an RSINDy estimate replaces the model.

The thesis deploys a recursively identified model only after a chain of checks, each a gate on the next:

1. **Activation.** RSINDy runs only once the spacecraft is within ``activation_distance`` of the reference
   orbit (during the transfer the dynamics are dominated by thrust and the data are not representative).
   Activation is latched.
2. **Stability.** The candidate (the current RSINDy estimate) is considered only when its coefficients
   have been stable over the last ``stability_window`` samples. Stability is measured in acceleration, so
   that a coefficient of 1 and one of 5e-6 are judged alike: for every estimate of the window, the RMS
   over the window's samples of the acceleration change its difference from the current estimate implies,
   sqrt(dc^T G dc) with G the Gram matrix of the fields, must stay below ``stability_tolerance``
   (canonical acceleration units). Directions the data cannot resolve (gravity against J2 on an
   equatorial orbit) change no prediction and so do not count as instability.
3. **Significance.** On the last ``comparison_window`` samples, the candidate must (a) predict
   accelerations that differ from the deployed model's by more than ``prediction_gap_threshold`` (RMS of
   |a_candidate - a_deployed|, canonical units; the thesis uses 5e-7), and (b) fit the measurements
   better: RMS error at most ``improvement_ratio`` times the deployed model's.
4. **Patience.** Replacement is accepted only once 2 and 3 have held without interruption for
   ``patience`` seconds.

Every decision is a :class:`SupervisorEvent` (time, kind, message, data) for the recording; events are
emitted on transitions only, so a steady state does not flood the log.

The checks never evaluate a model themselves: they reuse the term fields RSINDy evaluated at each sample (at
the sample's time, for a time-dependent library; RSINDy's ``library_epoch`` says where that time starts), so
the supervisor needs no clock of its own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.identification.recursive import RecursiveSindy
from controllers.kernel.library import SindyModel

__all__ = ["SupervisorConfig", "SupervisorEvent", "SupervisorDecision", "UpdateSupervisor"]

# Event kinds, in the order a successful update produces them.
ACTIVATED = "activated"
CANDIDATE_STABLE = "candidate_stable"
CANDIDATE_UNSTABLE = "candidate_unstable"
PENDING = "replacement_pending"
ACCEPTED = "replacement_accepted"
REJECTED = "replacement_rejected"

_EYE3 = np.eye(3)


@dataclass(frozen=True)
class SupervisorConfig:
    """Parameters of :class:`UpdateSupervisor`.

    Attributes:
        activation_distance: RSINDy starts once the distance to the reference orbit is below this [m].
        stability_window: number of recent samples over which the coefficients must be stable.
        stability_tolerance: largest admissible acceleration change implied by the coefficient changes over
            the stability window (canonical acceleration units, like the gap threshold). Default: half the
            gap threshold, so a candidate's own wandering cannot by itself make a gap significant.
        comparison_window: number of recent samples on which candidate and deployed model are compared.
        prediction_gap_threshold: RMS |a_candidate - a_deployed| over the comparison window above which the
            difference is significant (canonical units; 5e-7 as in the thesis, about 4.9e-6 m/s^2).
        improvement_ratio: the candidate's RMS error must be at most this fraction of the deployed model's.
        patience: time the candidate must stay stable and significantly better before it is accepted [s].
        check_interval: run the stability and significance checks every this many accepted samples (the
            checks cost about 0.07 ms; the windows are hundreds of samples long, so checking every sample
            adds nothing but time).
        assessed_terms: the terms whose accelerations the stability and gap checks measure (None: all).
            A controller that predicts the deviation from a natural reference (prediction='differential')
            is driven by the non-gravitational terms only; there the gravity coefficients, which absorb
            whatever part of the real field the library cannot represent and so wander over the orbit's
            ground track, must not hold back a drag update. The fit check (c) always uses whole models.
    """

    activation_distance: float = 10e3
    stability_window: int = 360
    stability_tolerance: float = 2.5e-7
    comparison_window: int = 360
    prediction_gap_threshold: float = 5e-7
    improvement_ratio: float = 0.9
    patience: float = 1800.0
    check_interval: int = 6
    assessed_terms: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        positive = {
            "activation_distance": self.activation_distance,
            "stability_tolerance": self.stability_tolerance,
            "prediction_gap_threshold": self.prediction_gap_threshold,
        }
        for name, value in positive.items():
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        for name, least in (("stability_window", 2), ("comparison_window", 2), ("check_interval", 1)):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= least):
                raise ValueError(f"{name} must be an integer number of samples >= {least}, got {value!r}")
        if not 0.0 < self.improvement_ratio <= 1.0:
            raise ValueError(f"improvement_ratio must be in (0, 1], got {self.improvement_ratio!r}")
        if not (self.patience >= 0.0 and math.isfinite(self.patience)):
            raise ValueError(f"patience must be a finite time >= 0 [s], got {self.patience!r}")


@dataclass(frozen=True)
class SupervisorEvent:
    """One supervisor decision, for the recording.

    Attributes:
        time_s: simulation time of the decision [s].
        kind: one of 'activated', 'candidate_stable', 'candidate_unstable', 'replacement_pending',
            'replacement_accepted', 'replacement_rejected'.
        message: a readable sentence with the numbers behind the decision.
        data: the same numbers as plain data (floats, strings).
    """

    time_s: float
    kind: str
    message: str
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SupervisorDecision:
    """What :meth:`UpdateSupervisor.step` decided at one sample.

    Attributes:
        time_s: simulation time [s].
        active: RSINDy is running.
        sample_accepted: the RSINDy gate accepted this sample (None before activation).
        candidate_stable: the candidate passed the stability check.
        prediction_gap: RMS |a_candidate - a_deployed| on the comparison window (canonical; NaN if unknown).
        prediction_gap_threshold: the threshold it is compared with (canonical).
        deployed_error: RMS error of the deployed model on the comparison window [m/s^2] (NaN if unknown).
        candidate_error: the same for the candidate [m/s^2].
        new_model: the accepted replacement, or None.
        events: events raised at this step.
    """

    time_s: float
    active: bool
    sample_accepted: bool | None
    candidate_stable: bool
    prediction_gap: float
    prediction_gap_threshold: float
    deployed_error: float
    candidate_error: float
    new_model: SindyModel | None
    events: tuple[SupervisorEvent, ...]


def _same_library(a, b) -> bool:
    """Libraries evaluate the same fields (term functions are compared by name, not identity)."""
    return a is b or (
        a.term_names == b.term_names and a.per_axis == b.per_axis and a.units == b.units and a.context == b.context
    )


class _RingBuffer:
    """Fixed-capacity buffer of equally shaped arrays; ``view()`` returns the filled part (unordered)."""

    def __init__(self, capacity: int, shape: Sequence[int]) -> None:
        self._data = np.zeros((capacity, *shape))
        self._capacity = capacity
        self._next = 0
        self.size = 0

    def push(self, value: np.ndarray) -> None:
        self._data[self._next] = value
        self._next = (self._next + 1) % self._capacity
        if self.size < self._capacity:
            self.size += 1

    @property
    def full(self) -> bool:
        return self.size == self._capacity

    def view(self) -> np.ndarray:
        return self._data[: self.size]


class UpdateSupervisor:
    """Runs RSINDy and decides, sample by sample, whether its estimate replaces the deployed model.

    Args:
        config: the gate parameters.
        rsindy: the recursive estimator the supervisor owns and feeds (initialised from the batch model).
    """

    def __init__(self, config: SupervisorConfig, rsindy: RecursiveSindy) -> None:
        self.config = config
        self.rsindy = rsindy
        library = rsindy.model().library
        self._library = library
        self._acc_unit = library.units.acceleration_unit
        n_est = rsindy.estimated_coefficients.size
        self._coefficient_history = _RingBuffer(config.stability_window, (n_est,))
        self._fields = _RingBuffer(config.comparison_window, (library.n_terms, 3))
        self._accelerations = _RingBuffer(config.comparison_window, (3,))
        assessed = set(library.term_names if config.assessed_terms is None else config.assessed_terms)
        unknown = sorted(assessed - set(library.term_names))
        if unknown:
            raise ValueError(f"assessed_terms {unknown} are not terms of the library {library.term_names}")
        self._assessed_terms = np.array([t in assessed for t in library.term_names], dtype=float)
        self._estimated_terms = np.array([library.index(t) for t in rsindy.terms])
        per_estimated = np.array([t in assessed for t in rsindy.terms], dtype=float)
        self._assessed_estimated = np.repeat(per_estimated, 3) if library.per_axis else per_estimated
        if self._assessed_estimated.size != n_est:
            raise RuntimeError("internal error: estimated coefficients do not match the estimated terms")
        self.events: list[SupervisorEvent] = []
        self.active = False
        self.n_replacements = 0
        self.prediction_gap = math.nan
        self._stable = False
        self._pending_since: float | None = None
        self._samples_since_check = 0
        self._last = (math.nan, math.nan)  # (deployed, candidate) RMS errors of the last check [m/s^2]
        self._deployed: tuple[SindyModel, np.ndarray] | None = None  # (model, its coefficient matrix)

    @property
    def prediction_gap_threshold(self) -> float:
        """The significance threshold on the prediction gap (canonical units)."""
        return self.config.prediction_gap_threshold

    def step(
        self,
        t_s: float,
        state_si: Sequence[float] | np.ndarray,
        accel_si: Sequence[float] | np.ndarray,
        distance_to_reference_m: float,
        deployed: SindyModel,
    ) -> SupervisorDecision:
        """Process one sample.

        Args:
            t_s: simulation time [s].
            state_si: estimated state [m, m/s], shape (6,).
            accel_si: estimated natural acceleration (measured minus known thrust) [m/s^2], shape (3,).
            distance_to_reference_m: distance to the reference orbit [m].
            deployed: the model the controller currently uses (same library as the RSINDy estimator).

        Returns:
            The decision, with ``new_model`` set when a replacement is accepted.
        """
        if not _same_library(deployed.library, self._library):
            raise ValueError(
                "deployed model and RSINDy estimator must share one library (terms, per-axis layout, units and "
                "drag reference radius/scale height); rebuild the deployed model on the estimator's library"
            )
        events: list[SupervisorEvent] = []
        if not self.active:
            if not distance_to_reference_m <= self.config.activation_distance:
                return self._decision(t_s, None, math.nan, math.nan, None, events)
            self.active = True
            events.append(
                self._event(
                    t_s,
                    ACTIVATED,
                    f"RSINDy activated at {distance_to_reference_m:.0f} m from the reference "
                    f"(bound {self.config.activation_distance:.0f} m)",
                    distance_m=float(distance_to_reference_m),
                )
            )

        accepted = self.rsindy.update(state_si, accel_si, t_s)  # the time: a time-dependent library's fields
        if accepted:
            fields = self.rsindy.last_fields
            if fields is None:  # update() records the fields of every sample it sees
                raise RuntimeError("RecursiveSindy.update() accepted a sample without recording its fields")
            self._coefficient_history.push(self.rsindy.estimated_coefficients)
            self._fields.push(fields)
            self._accelerations.push(np.asarray(accel_si, dtype=float) / self._acc_unit)
            self._samples_since_check += 1
        if self._samples_since_check < self.config.check_interval and not events:
            return self._decision(t_s, accepted, *self._last, None, events)
        self._samples_since_check = 0

        self._update_stability(t_s, events)
        if not (self._stable and self._fields.full):
            self.prediction_gap = math.nan
            self._last = (math.nan, math.nan)
            self._lapse(t_s, "candidate not stable", events)
            return self._decision(t_s, accepted, math.nan, math.nan, None, events)

        gap, err_dep, err_cand = self._compare(deployed)
        self.prediction_gap = gap
        self._last = (err_dep, err_cand)
        new_model = self._apply_patience(t_s, gap, err_dep, err_cand, events)
        return self._decision(t_s, accepted, err_dep, err_cand, new_model, events)

    # --- the checks --------------------------------------------------------------------------------
    def _update_stability(self, t_s: float, events: list[SupervisorEvent]) -> None:
        history = self._coefficient_history
        if not (history.full and self._fields.size > 0):
            stable, change = False, math.inf
        else:
            # RMS acceleration change implied by each past estimate over the window's fields:
            # sqrt(dc^T G dc) with G the fields' Gram matrix. Unlike per-coefficient spreads, this is blind to
            # motion along directions the data cannot see (gravity and J2 on an equatorial orbit), which
            # changes no prediction.
            deltas = (history.view() - self.rsindy.estimated_coefficients) * self._assessed_estimated
            gram = self._field_gram()
            change = math.sqrt(max(float(np.einsum("wi,wi->w", deltas @ gram, deltas).max()), 0.0))
            stable = change <= self.config.stability_tolerance
        if stable != self._stable:
            kind = CANDIDATE_STABLE if stable else CANDIDATE_UNSTABLE
            verb = "within" if stable else "above"
            events.append(
                self._event(
                    t_s,
                    kind,
                    f"coefficient changes over {self.config.stability_window} samples imply {change:.3g} "
                    f"(canonical acceleration), {verb} tolerance {self.config.stability_tolerance:.3g}",
                    change=change,
                    coefficients=self.rsindy.estimated_coefficients.tolist(),
                )
            )
        self._stable = stable

    def _field_gram(self) -> np.ndarray:
        """Mean over the window of F^T F, F the (3 x n_estimated) field matrix of a sample (canonical)."""
        sub = self._fields.view()[:, self._estimated_terms, :]  # (n, m, 3)
        if not self._library.per_axis:
            return np.einsum("nka,nla->kl", sub, sub) / sub.shape[0]
        # Per-axis: the coefficient of (term k, axis a) multiplies f_k,a on axis a only.
        m = self._estimated_terms.size
        gram = np.zeros((m, 3, m, 3))
        for a in range(3):
            gram[:, a, :, a] = sub[:, :, a].T @ sub[:, :, a] / sub.shape[0]
        return gram.reshape(3 * m, 3 * m)

    def _compare(self, deployed: SindyModel) -> tuple[float, float, float]:
        """(RMS gap [canonical], deployed RMS error [m/s^2], candidate RMS error [m/s^2]) on the window.

        The candidate is the current estimate (``rsindy.coefficients``, the coefficients its model would have).
        """
        fields = self._fields.view()
        measured = self._accelerations.view()
        lib = self._library
        if self._deployed is None or self._deployed[0] is not deployed:  # models are immutable: cache per model
            self._deployed = (deployed, lib.coefficient_matrix(deployed.coefficients))
        c_dep = self._deployed[1]
        c_cand = lib.coefficient_matrix(self.rsindy.coefficients)
        # The accelerations sum_k f_k,j c_k,j of the deployed model, the candidate and the assessed part of their
        # difference at every sample, as one product: the fields (n, 3K) times the (3K, 9) block matrix
        # B[(k, i), (m, j)] = c_m[k, j] delta_ij of the three coefficient matrices c_m.
        c = np.stack([c_dep, c_cand, (c_cand - c_dep) * self._assessed_terms[:, None]])  # (3, K, 3)
        blocks = (c.transpose(1, 2, 0)[:, :, :, None] * _EYE3[None, :, None, :]).reshape(-1, 9)
        n = fields.shape[0]
        a_dep, a_cand, gap = (fields.reshape(n, -1) @ blocks).reshape(n, 3, 3).transpose(1, 0, 2)

        def rms(d: np.ndarray) -> float:  # sqrt(mean_n |d_n|^2), d (n, 3)
            return math.sqrt((d * d).sum() / n)

        return rms(gap), rms(measured - a_dep) * self._acc_unit, rms(measured - a_cand) * self._acc_unit

    def _apply_patience(
        self,
        t_s: float,
        gap: float,
        err_dep: float,
        err_cand: float,
        events: list[SupervisorEvent],
    ) -> SindyModel | None:
        cfg = self.config
        numbers = {"prediction_gap": gap, "deployed_error": err_dep, "candidate_error": err_cand}
        if gap <= cfg.prediction_gap_threshold:
            reason = f"prediction gap {gap:.3g} <= threshold {cfg.prediction_gap_threshold:.3g}"
            self._lapse(t_s, reason, events, numbers)
            return None
        if not err_cand <= cfg.improvement_ratio * err_dep:
            self._lapse(
                t_s,
                f"candidate error {err_cand:.3g} m/s^2 is not below {cfg.improvement_ratio:g} x deployed "
                f"{err_dep:.3g} m/s^2",
                events,
                numbers,
            )
            return None
        if self._pending_since is None:
            self._pending_since = t_s
            events.append(
                self._event(
                    t_s,
                    PENDING,
                    f"candidate significantly better (gap {gap:.3g}, error {err_cand:.3g} vs {err_dep:.3g} "
                    f"m/s^2); patience {cfg.patience:.0f} s",
                    **numbers,
                )
            )
        if t_s - self._pending_since < cfg.patience:
            return None
        self._pending_since = None
        self.n_replacements += 1
        candidate = self.rsindy.model(label=f"RSINDy t={t_s:.0f} s")
        events.append(
            self._event(
                t_s,
                ACCEPTED,
                f"replacement accepted: {candidate.equations(precision=8)}",
                coefficients=candidate.coefficients.tolist(),
                **numbers,
            )
        )
        return candidate

    def _lapse(
        self, t_s: float, reason: str, events: list[SupervisorEvent], numbers: Mapping[str, float] | None = None
    ) -> None:
        """End a pending replacement (if any) with a 'rejected' event naming the reason."""
        if self._pending_since is None:
            return
        pending_for = t_s - self._pending_since
        self._pending_since = None
        events.append(
            self._event(
                t_s,
                REJECTED,
                f"replacement rejected after {pending_for:.0f} s of patience: {reason}",
                reason=reason,
                pending_s=pending_for,
                **(numbers or {}),
            )
        )

    # --- bookkeeping ----------------------------------------------------------------------------------
    def _event(self, t_s: float, kind: str, message: str, **data: Any) -> SupervisorEvent:
        event = SupervisorEvent(float(t_s), kind, message, dict(data))
        self.events.append(event)
        return event

    def _decision(
        self,
        t_s: float,
        accepted: bool | None,
        err_dep: float,
        err_cand: float,
        new_model: SindyModel | None,
        events: list[SupervisorEvent],
    ) -> SupervisorDecision:
        return SupervisorDecision(
            time_s=float(t_s),
            active=self.active,
            sample_accepted=accepted,
            candidate_stable=self._stable,
            prediction_gap=self.prediction_gap,
            prediction_gap_threshold=self.config.prediction_gap_threshold,
            deployed_error=err_dep,
            candidate_error=err_cand,
            new_model=new_model,
            events=tuple(events),
        )
