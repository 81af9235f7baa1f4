"""Model replacement from the fixes: the thesis's hierarchical validation, judged arc by arc on the orbit
determination's evidence (:mod:`controllers.identification.orbit_determination`).

At the end of every arc the recursive estimate has moved; its deployable candidate (the significant terms,
:meth:`~controllers.identification.orbit_determination.RecursiveOrbitSindy.candidate`) replaces the deployed
model only when, over the arc's fitted states:

1. **Stability.** The candidate agrees with the last ``stability_arcs`` arcs' candidates: the RMS acceleration
   change their difference implies, sqrt(dc^T G dc) with G the Gram matrix of the arc's fields (assessed terms),
   is within ``stability_tolerance`` (canonical). As for the per-sample supervisor, directions the data
   cannot resolve (gravity against J2 on an equatorial orbit) change no prediction and are not instability.
2. **Significance.** (a) The candidate predicts accelerations that differ from the deployed model's by more
   than ``prediction_gap_threshold`` (RMS over the arc, assessed terms, canonical: the thesis's 5e-7), or by
   more than ``relative_gap_threshold`` of the deployed model's own assessed acceleration (the thesis's
   absolute threshold is a tenth of the drag at 250 km, all of it at 400 km; refining a 1.5 % drag error
   to 0.3 % was never deployed under it), and
   (b) the fixes reject the deployed model: the deployed assessed coefficients lie farther than
   ``rejection_threshold`` (a chi-square) from the estimate under its covariance. (b) replaces the per-sample
   supervisor's "fits the filter's acceleration estimate better", which compared both models with an
   estimate that carries the deployed model itself.
3. **Patience.** 1 and 2 hold without a break for ``patience`` seconds. After a detected change of the force
   (:meth:`ArcSupervisor.expedite`, the navigation's change detector) the next replacement needs no patience:
   the change is already established, and waiting would only let the deployed model lag it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.identification.orbit_determination import ArcSolution, RecursiveOrbitSindy
from controllers.identification.supervisor import (
    ACCEPTED,
    CANDIDATE_STABLE,
    CANDIDATE_UNSTABLE,
    PENDING,
    REJECTED,
    SupervisorEvent,
)
from controllers.kernel.library import SindyModel

__all__ = ["ArcSupervisorConfig", "ArcDecision", "ArcSupervisor"]


@dataclass(frozen=True)
class ArcSupervisorConfig:
    """Parameters of :class:`ArcSupervisor` (canonical accelerations as in the per-sample supervisor).

    Attributes:
        prediction_gap_threshold: the RMS |a_candidate - a_deployed| above which a difference matters.
        relative_gap_threshold: the same, as a fraction of the RMS of the deployed model's assessed
            acceleration (either threshold passed is enough; the fixes' rejection still has to hold).
        stability_tolerance: the largest RMS acceleration change between consecutive candidates; default
            half the gap threshold.
        stability_arcs: how many previous arcs' candidates the candidate must agree with.
        rejection_threshold: the chi-square of the deployed assessed coefficients against the estimate above
            which the fixes reject the deployed model.
        patience: how long [s] 1 and 2 must hold before the replacement.
        assessed_terms: the terms whose accelerations the checks measure (None: all estimated terms); with a
            differential NMPC about a natural reference, the non-gravitational ones.
        always_active: terms every candidate keeps, significant or not (central gravity).
    """

    prediction_gap_threshold: float = 5e-7
    relative_gap_threshold: float = 0.005
    stability_tolerance: float | None = None
    stability_arcs: int = 1
    rejection_threshold: float = 25.0
    patience: float = 1800.0
    assessed_terms: tuple[str, ...] | None = None
    always_active: tuple[str, ...] = ("gravity",)

    def __post_init__(self) -> None:
        for name in ("prediction_gap_threshold", "rejection_threshold", "relative_gap_threshold"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if self.stability_tolerance is not None and not self.stability_tolerance > 0.0:
            raise ValueError(f"stability_tolerance must be positive, got {self.stability_tolerance!r}")
        if not (isinstance(self.stability_arcs, int) and self.stability_arcs >= 1):
            raise ValueError(f"stability_arcs must be an integer >= 1, got {self.stability_arcs!r}")
        if not (math.isfinite(self.patience) and self.patience >= 0.0):
            raise ValueError(f"patience must be a finite time >= 0 [s], got {self.patience!r}")

    @property
    def tolerance(self) -> float:
        return 0.5 * self.prediction_gap_threshold if self.stability_tolerance is None else self.stability_tolerance


@dataclass(frozen=True)
class ArcDecision:
    """What :meth:`ArcSupervisor.step` decided at one arc's end.

    Attributes:
        time_s: the arc's end [s]; candidate: the deployable candidate; stable: check 1.
        prediction_gap: check 2a's gap (canonical); rejection: check 2b's chi-square.
        new_model: the accepted replacement, or None; events: events raised at this arc.
    """

    time_s: float
    candidate: SindyModel
    stable: bool
    prediction_gap: float
    rejection: float
    new_model: SindyModel | None
    events: tuple[SupervisorEvent, ...]


class ArcSupervisor:
    """Decides, arc by arc, whether the orbit determination's candidate replaces the deployed model."""

    def __init__(self, config: ArcSupervisorConfig, od: RecursiveOrbitSindy) -> None:
        self.config = config
        self.od = od
        library = od.library
        assessed = set(od.terms if config.assessed_terms is None else config.assessed_terms)
        unknown = sorted(assessed - set(library.term_names))
        if unknown:
            raise ValueError(f"assessed_terms {unknown} are not terms of the library {library.term_names}")
        self._library = library
        per = 3 if library.per_axis else 1
        self._assessed = np.repeat([t in assessed for t in library.term_names], per).astype(float)
        self._assessed_estimated = np.repeat([t in assessed for t in od.terms], per)
        self._previous: deque[np.ndarray] = deque(maxlen=config.stability_arcs)
        self.events: list[SupervisorEvent] = []
        self.n_replacements = 0
        self.prediction_gap = math.nan
        self._stable = False
        self._pending_since: float | None = None
        self._expedite = False

    @property
    def prediction_gap_threshold(self) -> float:
        return self.config.prediction_gap_threshold

    def expedite(self) -> None:
        """A change of the force was detected: the next replacement needs no patience."""
        self._expedite = True

    def step(self, solution: ArcSolution, deployed: SindyModel) -> ArcDecision:
        """Judge the estimate after ``solution`` (the arc just solved) against ``deployed``."""
        cfg, lib, t = self.config, self._library, solution.t_end
        events: list[SupervisorEvent] = []
        candidate = self.od.candidate(label=f"OD-SINDy t={t:.0f} s", keep=cfg.always_active)
        units = lib.units
        fields = lib.evaluate(units.state_to_canonical(solution.states), units.time_to_canonical(solution.times))
        rows = _rows(lib, fields) * self._assessed  # (n, 3, n_coefficients), assessed columns only
        gram = np.einsum("nip,niq->pq", rows, rows) / rows.shape[0]
        c = candidate.coefficients

        def rms_change(d: np.ndarray) -> float:
            return math.sqrt(max(float(d @ gram @ d), 0.0))

        change = max((rms_change(c - p) for p in self._previous), default=math.inf)
        stable = change <= cfg.tolerance
        self._previous.append(c.copy())
        if stable != self._stable:
            verb = "within" if stable else "above"
            events.append(
                self._event(
                    t,
                    CANDIDATE_STABLE if stable else CANDIDATE_UNSTABLE,
                    f"the candidate's change from the last arc implies {change:.3g} (canonical acceleration), "
                    f"{verb} tolerance {cfg.tolerance:.3g}",
                    change=change,
                    coefficients=c.tolist(),
                )
            )
        self._stable = stable
        gap = rms_change(c - deployed.coefficients)
        self.prediction_gap = gap
        # A deployed model without the assessed terms (the commissioning model has no drag) has no size to
        # compare with: any gap is then all of it (infinite relative gap, and no percentage in the message).
        deployed_size = rms_change(np.asarray(deployed.coefficients, float))
        relative = gap / deployed_size if deployed_size > 0.0 else math.inf
        rejection = self._rejection(deployed)
        new_model = None
        numbers = {
            "prediction_gap": gap,
            "relative_gap": relative if math.isfinite(relative) else None,  # JSON has no infinity
            "rejection_chi_square": rejection,
        }
        if not stable:
            self._lapse(t, "candidate not stable", events, numbers)
        elif gap <= cfg.prediction_gap_threshold and relative <= cfg.relative_gap_threshold:
            reason = (
                f"prediction gap {gap:.3g} <= threshold {cfg.prediction_gap_threshold:.3g} and {relative:.2%} of the "
                f"deployed acceleration <= {cfg.relative_gap_threshold:.2%}"
            )
            self._lapse(t, reason, events, numbers)
        elif rejection <= cfg.rejection_threshold:
            bound = cfg.rejection_threshold
            reason = f"the fixes do not reject the deployed model (chi-square {rejection:.3g} <= {bound:g})"
            self._lapse(t, reason, events, numbers)
        else:
            if self._pending_since is None:
                self._pending_since = t
                events.append(
                    self._event(
                        t,
                        PENDING,
                        f"candidate significantly different (gap {gap:.3g}, "
                        f"{_share(relative)}) and the fixes reject the deployed model "
                        f"(chi-square {rejection:.3g}); patience {0.0 if self._expedite else cfg.patience:.0f} s",
                        **numbers,
                    )
                )
            if self._expedite or t - self._pending_since >= cfg.patience - 1e-9:
                new_model = candidate
                self._pending_since = None
                self._expedite = False
                self.n_replacements += 1
                events.append(
                    self._event(
                        t,
                        ACCEPTED,
                        f"replacement accepted: {candidate.equations(precision=8)}",
                        coefficients=c.tolist(),
                        **numbers,
                    )
                )
        return ArcDecision(t, candidate, stable, gap, rejection, new_model, tuple(events))

    def _rejection(self, deployed: SindyModel) -> float:
        """(theta_deployed - theta_hat)^T P^-1 (...) over the assessed estimated coefficients, P the marginal
        covariance of the estimate there (canonical)."""
        sel = self._assessed_estimated
        if not sel.any():
            return math.inf
        idx = self.od.estimated_indices
        d = (np.asarray(deployed.coefficients, float)[idx] - self.od.coefficients[idx])[sel]
        cov = self.od.covariance[np.ix_(sel, sel)]
        return float(d @ np.linalg.solve(cov, d))

    def _lapse(self, t: float, reason: str, events: list[SupervisorEvent], numbers: dict[str, float]) -> None:
        if self._pending_since is None:
            return
        pending_for = t - self._pending_since
        self._pending_since = None
        events.append(
            self._event(
                t,
                REJECTED,
                f"replacement rejected after {pending_for:.0f} s of patience: {reason}",
                reason=reason,
                pending_s=pending_for,
                **numbers,
            )
        )

    def _event(self, t: float, kind: str, message: str, **data: Any) -> SupervisorEvent:
        event = SupervisorEvent(float(t), kind, message, dict(data))
        self.events.append(event)
        return event


def _share(relative: float) -> str:
    """The relative gap as the message says it."""
    if math.isfinite(relative):
        return f"{relative:.2%} of the deployed acceleration"
    return "the deployed model has none of the assessed terms"


def _rows(library, fields: np.ndarray) -> np.ndarray:
    """The regression rows (n, 3, n_coefficients) of the fields (n, n_terms, 3): shared coefficients act on
    every axis, per-axis ones on their own."""
    n, k, _ = fields.shape
    if not library.per_axis:
        return fields.transpose(0, 2, 1)
    rows = np.zeros((n, 3, k, 3))
    for i in range(3):
        rows[:, i, :, i] = fields[:, :, i]
    return rows.reshape(n, 3, 3 * k)
