"""The adaptive mode's identification, as the executive drives it: one object, fed every fix, that says when a
new model replaces the deployed one.

* :class:`FixesLearning` (``identification.method = "fixes"``, the default): the library's coefficients from
  the fixes themselves, an orbit determination per arc recursive across arcs
  (:class:`~controllers.identification.orbit_determination.RecursiveOrbitSindy`), judged arc by arc
  (:class:`~controllers.identification.arc_supervisor.ArcSupervisor`). What the navigation filter was told
  does not enter the estimate.
* :class:`AccelerationLearning` (``"acceleration"``, the thesis's): recursive least squares on the filter's
  natural-acceleration estimate, sample by sample, with the per-sample supervisor
  (:class:`~controllers.identification.supervisor.UpdateSupervisor`). It returns what the filter's force
  model carries where the filter's empirical acceleration cannot follow the model's error (docs/identification.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from controllers.identification.arc_supervisor import ArcSupervisor, ArcSupervisorConfig
from controllers.identification.orbit_determination import (
    ArcSolution,
    OdConfig,
    OrbitDeterminationError,
    RecursiveOrbitSindy,
)
from controllers.identification.recursive import RecursiveSindy, RlsConfig
from controllers.identification.supervisor import SupervisorConfig, UpdateSupervisor
from controllers.kernel.library import SindyModel

__all__ = ["LearningStep", "FixesLearning", "AccelerationLearning"]


@dataclass(frozen=True)
class LearningStep:
    """What one fix led to: events (kind, time [s], message, values) and the replacement, if any."""

    events: tuple[tuple[str, float, str, dict | None], ...] = ()
    new_model: SindyModel | None = None
    solution: ArcSolution | None = None


class FixesLearning:
    """Recursive OD-SINDy from the fixes and its arc supervisor (see the module docstring).

    Args:
        model0: the commissioning model (the prior mean; zero for its inactive terms).
        prior_sigma: the estimated terms' prior 1-sigma (canonical).
        fix_interval_s: the sensor's cadence [s].
        od, supervisor: their configurations.
        reopen_terms: the terms a detected change reopens.
    """

    method = "fixes"

    def __init__(
        self,
        model0: SindyModel,
        prior_sigma: Mapping[str, float],
        fix_interval_s: float,
        od: OdConfig,
        supervisor: ArcSupervisorConfig,
        reopen_terms: tuple[str, ...] = (),
    ) -> None:
        names = model0.library.term_names
        self.od = RecursiveOrbitSindy(model0, {k: v for k, v in prior_sigma.items() if k in names}, fix_interval_s, od)
        self.supervisor = ArcSupervisor(supervisor, self.od)
        self.reopen_terms = tuple(t for t in reopen_terms if t in self.od.terms)

    def on_fix(self, fix, known: np.ndarray, x_estimate: np.ndarray | None, deployed: SindyModel) -> LearningStep:
        """Record the fix (and the known acceleration over its interval); at an arc's end solve it and judge."""
        self.od.record(fix.t, fix.z, fix.sigma, known, x_estimate)
        if not self.od.arc_complete:
            return LearningStep()
        start = self.od.arc_start_s
        try:
            solution = self.od.solve()
        except (OrbitDeterminationError, np.linalg.LinAlgError) as exc:
            message = f"identification: the arc from t = {start:.0f} s could not be solved ({exc}); it is dropped"
            return LearningStep((("identification_arc_failed", float(fix.t), message, None),))
        events: tuple[tuple[str, float, str, dict | None], ...] = ()
        if solution.change_detected:
            self.supervisor.expedite()
            events += (
                (
                    "identification_change_detected",
                    solution.t_end,
                    f"identification: the arc to t = {solution.t_end:.0f} s moved "
                    f"{', '.join(self.od.config.change_terms)} by chi-square {solution.change_statistic:.3g} "
                    f"(> {self.od.config.change_threshold:g}): the force changed; reopened, the arc solved again",
                    {"chi_square": solution.change_statistic},
                ),
            )
        decision = self.supervisor.step(solution, deployed)
        events += tuple((f"supervisor_{ev.kind}", ev.time_s, ev.message, None) for ev in decision.events)
        if not solution.converged:
            events += (
                (
                    "identification_arc_unconverged",
                    solution.t_end,
                    f"identification: the arc to t = {solution.t_end:.0f} s did not converge in "
                    f"{solution.iterations} iterations (its estimate is used)",
                    None,
                ),
            )
        return LearningStep(events, decision.new_model, solution)

    def on_change_detected(self, t: float) -> LearningStep:
        """The navigation saw the force change: reopen the non-gravitational terms, expedite the next update."""
        if not self.reopen_terms:
            return LearningStep()
        self.od.reopen(self.reopen_terms)
        self.supervisor.expedite()
        message = f"identification: {', '.join(self.reopen_terms)} reopened after a detected change of the force"
        return LearningStep((("identification_reopened", t, message, None),))

    def navigation_model(self) -> SindyModel:
        """The latest estimate's significant terms (what the navigation filter flies between deployments)."""
        return self.od.candidate(label="OD-SINDy estimate", keep=self.supervisor.config.always_active)

    @property
    def candidate_coefficients(self) -> np.ndarray | None:
        return self.od.coefficients if self.od.solutions else None

    @property
    def covariance_trace(self) -> float:
        """The recursion's normalised covariance trace (at most the number of estimated coefficients)."""
        return self.od.normalized_covariance_trace

    @property
    def prediction_gap(self) -> float:
        return self.supervisor.prediction_gap

    @property
    def prediction_gap_threshold(self) -> float:
        return self.supervisor.prediction_gap_threshold

    def covariance(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(indices, covariance) of the estimated coefficients (canonical), once an arc has informed them."""
        return (self.od.estimated_indices, self.od.covariance) if self.od.solutions else None


class AccelerationLearning:
    """The thesis's recursive SINDy on the filter's natural-acceleration estimate, with the per-sample
    supervisor (see the module docstring)."""

    method = "acceleration"

    def __init__(
        self, model0: SindyModel, prior_sigma: Mapping[str, float], rls: RlsConfig, supervisor: SupervisorConfig
    ) -> None:
        names = model0.library.term_names
        rsindy = RecursiveSindy.from_prior_sigma(model0, {k: v for k, v in prior_sigma.items() if k in names}, rls)
        self.supervisor = UpdateSupervisor(supervisor, rsindy)

    def on_sample(self, estimate, distance_m: float, deployed: SindyModel) -> LearningStep:
        decision = self.supervisor.step(estimate.t, estimate.x, estimate.a_natural, distance_m, deployed)
        events = tuple((f"supervisor_{ev.kind}", ev.time_s, ev.message, None) for ev in decision.events)
        return LearningStep(events, decision.new_model)

    @property
    def candidate_coefficients(self) -> np.ndarray | None:
        return self.supervisor.rsindy.coefficients if self.supervisor.active else None

    @property
    def covariance_trace(self) -> float:
        return self.supervisor.rsindy.covariance_trace

    @property
    def prediction_gap(self) -> float:
        return self.supervisor.prediction_gap

    @property
    def prediction_gap_threshold(self) -> float:
        return self.supervisor.prediction_gap_threshold

    def covariance(self) -> tuple[np.ndarray, np.ndarray] | None:
        return None  # the filter's own acceleration: its sigma_m stays the scenario's

    def on_change_detected(self, t: float) -> LearningStep:
        return LearningStep()
