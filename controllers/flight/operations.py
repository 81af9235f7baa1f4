"""The operations phase's flight software: one object per mode, fixes in at the sensor rate, thrust out at the
control rate.

It owns the schedule and every flow inside the flight software (Basilisk's split of the flight-software
process from the dynamics process)::

    fix --> front end --> navigation (force model + known accelerations: thrust, field feeds)
                              |  estimate x, P, a_natural
                              +--> field estimate's record (adaptive, small body)
                              +--> identification: RSINDy + supervisor (adaptive) --> deployment
    node k: [field estimate solve] --> guidance (transfer plan, noise-aware effort) --> NMPC --> thruster

Deploying a model switches the NMPC's model and, with the "deployed" prior, the filter's force model (the
empirical state shifted so that a_natural stays continuous) and the field residual fed along the reference.
A field estimate changes the known acceleration fed to the filter (its empirical state shifted by the change)
and the filter's sigma_m.

The world calls :meth:`FlightSoftware.start` once, :meth:`receive` with every sensor output and
:meth:`command` at every control node k < N; :meth:`telemetry` is the state at the node for the step
record, and :meth:`drain_events` what happened since the last drain.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from controllers.control.nmpc import Nmpc, NmpcFallbackWarning, NmpcSolution
from controllers.flight.config import FlightConfig, StatePrior
from controllers.flight.feeds import FieldEstimation, KnownAcceleration, reference_field_residual
from controllers.flight.messages import FlightEvent, FlightTelemetry
from controllers.guidance.guidance import Guidance, GuidanceCommand
from controllers.identification.field_estimation import FieldEstimationError, FieldEstimator
from controllers.identification.recursive import RecursiveSindy
from controllers.identification.supervisor import UpdateSupervisor
from controllers.kernel.library import SindyModel
from controllers.kernel.reference import ReferenceTrajectory
from controllers.navigation.filter import NavigationEstimate, NavigationFilter

__all__ = ["FlightSoftware", "Thruster"]


class Thruster:
    """What the thruster can give: below half the minimum thrust nothing, else at least the minimum. The flight
    software commands what it will get, so that the thrust its filter is told is the thrust applied."""

    def __init__(self, min_acceleration: float):
        self.min_acceleration = min_acceleration

    def __call__(self, u: np.ndarray) -> np.ndarray:
        a_min = self.min_acceleration
        if a_min <= 0.0:
            return u
        norm = float(np.linalg.norm(u))
        if norm < 0.5 * a_min:
            return np.zeros(3)
        return u if norm >= a_min else u * (a_min / norm)


class FlightSoftware:
    """One operations mode's flight software (see the module docstring).

    Args:
        config: the mode's configuration.
        model0: the commissioning model, deployed first.
        reference: the station (states at the control nodes), which the flight software is given.
        controller: the NMPC, built (and compiled) once per run and shared by the modes one after the other;
            its warm start is reset here.
    """

    def __init__(
        self, config: FlightConfig, model0: SindyModel, reference: ReferenceTrajectory, controller: Nmpc
    ) -> None:
        self.config = config
        self.mode = config.mode
        self.reference = reference
        self.controller = controller
        self.deployed = model0
        self.accepted_updates = 0
        nav_model = model0 if config.navigation_model is None else config.navigation_model
        self.navigation = NavigationFilter(config.navigation, force_model=nav_model)
        self.supervisor = self._supervisor(model0) if config.supervisor is not None else None
        self.guidance = Guidance(
            config.guidance,
            config.max_thrust_acceleration,
            reference.states,
            reference.step_s,
            reference_acceleration=reference.acceleration if reference.kind == "hovering" else None,
        )
        self.thruster = Thruster(config.min_thrust_acceleration)
        self.field_estimation = self._field_estimation()
        self.known_acceleration: KnownAcceleration | None = (
            reference_field_residual(reference, nav_model) if config.feed_reference_gravity else None
        )
        controller.reset()
        self.estimate: NavigationEstimate | None = None
        self.gap = math.nan
        self._events: list[FlightEvent] = []
        self._telemetry: FlightTelemetry | None = None
        self._k = 0  # the current control node; fixes between nodes k and k + 1 belong to it
        self._fixes_since_node = 0
        self._thrust = np.zeros(3)
        self._distance = math.nan  # the estimate's distance from the reference at the node [m]

    # --- construction -----------------------------------------------------------------------------
    def _supervisor(self, model0: SindyModel) -> UpdateSupervisor:
        cfg = self.config
        assert cfg.supervisor is not None
        prior_sigma = {k: v for k, v in cfg.rsindy_prior_sigma.items() if k in model0.library.term_names}
        rsindy = RecursiveSindy.from_prior_sigma(model0, prior_sigma, cfg.rls)
        return UpdateSupervisor(cfg.supervisor, rsindy)

    def _field_estimation(self) -> FieldEstimation | None:
        settings = self.config.field_estimation
        if settings is None:
            return None
        return FieldEstimation(
            estimator=FieldEstimator(settings.estimator, self.config.control_step_s / self.config.fixes_per_step),
            frame=settings.frame,
            interval_s=settings.interval_s,
            next_solve_s=settings.start_s,
            scenario_sigma=self.config.navigation.unmodelled_acceleration_sigma,
            shrink_sigma=settings.shrink_sigma,
            blend=settings.blend,
        )

    # --- the world's calls ------------------------------------------------------------------------
    def start(self, prior: StatePrior | None = None) -> None:
        """Before the first fix: an a priori state from outside (landmark navigation cannot start from its
        position-only fixes alone), or None to start from the fixes."""
        if prior is not None:
            self.navigation.initialize_from_prior(prior.t, prior.state, prior.covariance)

    def receive(self, measurement) -> None:
        """One sensor output (a fix, possibly incomplete or missing): navigation, then what feeds on it.

        The first call is the fix at t = 0, before any command; later ones come ``fixes_per_step`` per control
        step, after :meth:`command` of their node."""
        first = self.estimate is None
        fix = self.config.front_end(measurement)
        u = self._thrust
        if first:
            known = u
        else:
            h = self.config.control_step_s / self.config.fixes_per_step
            t_mid = self._k * self.config.control_step_s + (self._fixes_since_node + 0.5) * h
            known = u if self.known_acceleration is None else u + self.known_acceleration(t_mid)
            self._fixes_since_node += 1
        estimate = self.navigation.step(fix, known)
        self.estimate = estimate
        fe = self.field_estimation
        if first:
            if fe is not None and estimate.initialized:
                fe.estimator.start(estimate.t, estimate.x)
        elif fe is not None:
            self._record_fix(fix, u, estimate)
        for ev in estimate.events:
            self._event(ev.time_s, f"navigation_{ev.kind}", ev.message)
        if not first and self.supervisor is not None and estimate.initialized:
            self._identify(estimate)

    def command(self, k: int) -> np.ndarray:
        """The thrust acceleration (3,) [m/s^2] over [t_k, t_k+1] at control node k, from the estimate and the
        deployed model only."""
        cfg, estimate = self.config, self.estimate
        if estimate is None:
            raise RuntimeError("FlightSoftware.command() before the first fix: call receive() first")
        self._k, self._fixes_since_node = k, 0
        t = k * cfg.control_step_s
        fe = self.field_estimation
        if fe is not None and fe.due(t):
            self._estimate_field(t)
        solution: NmpcSolution | None = None
        command: GuidanceCommand | None = None
        u = np.zeros(3)
        if estimate.initialized:
            command = self.guidance.command(
                k,
                estimate.x,
                estimate.P,
                self.deployed,
                cfg.horizon_steps,
                estimate.empirical_acceleration,
                estimate.P_a,
                estimate.periodic_coefficients,
            )
            for gev in command.events:
                self._event(gev.t, f"guidance_{gev.kind}", gev.message, gev.values)
            # Each fallback is an event (counted in the metrics); a warning per step would bury the progress.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", NmpcFallbackWarning)
                solution = self.controller.solve(
                    t,
                    estimate.x,
                    self.reference.window(k, cfg.horizon_steps),
                    self.deployed,
                    target_si=command.target_si,
                    thrust_target_rtn_si=command.thrust_target_rtn,
                    effort_scale=command.effort_scale,
                    disturbance_rtn_si=command.disturbance_rtn,
                )
            if solution.fallback:
                self._event(t, "nmpc_fallback", f"NMPC fallback at t = {t:.0f} s: {solution.status}")
            u = self.thruster(solution.u_si)
        else:
            self._event(t, "no_estimate", "navigation not initialised: thrust off for this step")
        self._thrust = u
        self._distance = float(np.linalg.norm(estimate.x[:3] - self.reference.at(k)[:3]))
        self._telemetry = self._snapshot(k, u, solution, command)
        return u

    def telemetry(self, k: int) -> FlightTelemetry:
        """The state at node k: after :meth:`command` of k, or (at the last node, where nothing is commanded)
        the estimate with no thrust."""
        if self._telemetry is not None and self._telemetry.step == k:
            return self._telemetry
        return self._snapshot(k, np.zeros(3), None, None)

    def drain_events(self) -> list[FlightEvent]:
        """The events since the last call, in order."""
        events, self._events = self._events, []
        return events

    # --- inside -----------------------------------------------------------------------------------
    def _event(self, t: float, kind: str, message: str, values: dict | None = None, coefficients=None) -> None:
        self._events.append(FlightEvent(self._k, t, kind, message, values, coefficients))

    def _snapshot(
        self, k: int, u: np.ndarray, solution: NmpcSolution | None, command: GuidanceCommand | None
    ) -> FlightTelemetry:
        estimate, supervisor = self.estimate, self.supervisor
        assert estimate is not None
        active = supervisor is not None and supervisor.active
        return FlightTelemetry(
            step=k,
            x_estimate=estimate.x,
            thrust=u,
            coefficients=self.deployed.coefficients,
            nmpc_solve_time_s=math.nan if solution is None else solution.solve_time_s,
            nmpc_fallback=solution is not None and solution.fallback,
            nmpc_plan=None if solution is None else solution.plan_x_si[:, :3],
            candidate_coefficients=supervisor.rsindy.coefficients if active and supervisor is not None else None,
            rls_covariance_trace=math.nan if supervisor is None else supervisor.rsindy.covariance_trace,
            prediction_gap=self.gap,
            prediction_gap_threshold=math.nan if supervisor is None else supervisor.prediction_gap_threshold,
            guidance_target=None if command is None or command.target_si is None else command.target_si[0, :3],
            effort_scale=1.0 if command is None else command.effort_scale,
        )

    def _record_fix(self, fix, u: np.ndarray, estimate: NavigationEstimate) -> None:
        """The field estimate's data: every fix (its position, if any) and the thrust since the last one."""
        fe = self.field_estimation
        assert fe is not None
        if not fe.estimator.started:
            if estimate.initialized:
                fe.estimator.start(estimate.t, estimate.x)
            return
        finite = np.isfinite(fix.z[:3]).all()
        fe.estimator.record(fix.t, fix.z[:3] if finite else None, fix.sigma[:3], u)

    def _estimate_field(self, t: float) -> None:
        """Re-solve the field estimate over every fix so far; feed its correction along the reference to the
        filter as a known acceleration (the empirical state shifted by the change), and set sigma_m."""
        fe = self.field_estimation
        assert fe is not None
        try:
            solution, values = fe.solve(self.deployed, self.reference, t)
        except FieldEstimationError as exc:
            self._event(t, "field_estimate_failed", f"field estimate at t = {t:.0f} s: {exc}")
            return
        old = np.zeros(3) if self.known_acceleration is None else self.known_acceleration(t)
        self.known_acceleration = fe.known_acceleration(self.reference.step_s)
        new = np.zeros(3) if self.known_acceleration is None else self.known_acceleration(t)
        self.navigation.shift_empirical_acceleration(old - new)
        self.navigation.set_unmodelled_acceleration_sigma(values["sigma_m_s2"])
        self._event(
            t,
            "field_estimate",
            f"field estimate (degree {fe.estimator.config.degree}, {solution.n_fixes} fixes, "
            f"{solution.iterations} iterations, {solution.solve_time_s:.2f} s): formal "
            f"{values['formal_sigma_m_s2']:.2e}, omission {values['omission_sigma_m_s2']:.2e} m/s^2; "
            f"sigma_m {values['sigma_m_s2']:.2e}" + ("" if values["fed"] else " (not fed: not below sigma_m yet)"),
            values,
        )

    def _identify(self, estimate: NavigationEstimate) -> None:
        supervisor = self.supervisor
        assert supervisor is not None
        decision = supervisor.step(estimate.t, estimate.x, estimate.a_natural, self._distance, self.deployed)
        self.gap = decision.prediction_gap
        for ev in decision.events:
            self._event(ev.time_s, f"supervisor_{ev.kind}", ev.message)
        if decision.new_model is not None:
            self._deploy(decision.new_model, estimate.t)

    def _deploy(self, model: SindyModel, t: float) -> None:
        """A new model flies: the NMPC uses it from the next node; a filter that flies the deployed model
        switches to it. A field estimate's correction stays fed (it was made on the last model; the filter's
        shift of its empirical acceleration takes the model's change) until the next solve, made on the new
        model."""
        self.deployed = model
        self.accepted_updates += 1
        self._event(
            t,
            "model_update",
            f"model update #{self.accepted_updates} deployed:\n{model}",
            coefficients=model.coefficients,
        )
        if self.config.navigation_follows_deployed:
            self.navigation.set_force_model(model, t)
            if self.field_estimation is None:
                self.known_acceleration = (
                    reference_field_residual(self.reference, model) if self.config.feed_reference_gravity else None
                )
