"""The operations phase's flight software: one object per mode, fixes in at the sensor rate, thrust out at the
control rate.

It owns the schedule and every flow inside the flight software (Basilisk's split of the flight-software
process from the dynamics process)::

    fix --> front end --> navigation (force model + known accelerations: thrust, field feeds)
                              |  estimate x, P, a_natural
                              +--> field estimate's record (adaptive, small body)
                              +--> identification (adaptive): the library's coefficients from the fixes,
                                   arc by arc, and the supervisor --> deployment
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
from controllers.flight.learning import AccelerationLearning, FixesLearning, LearningStep
from controllers.flight.messages import FlightEvent, FlightTelemetry
from controllers.flight.noise import model_acceleration_sigma, process_noise_sigma, sized_for_model
from controllers.guidance.guidance import Guidance, GuidanceCommand
from controllers.identification.field_estimation import FieldEstimationError, FieldEstimator
from controllers.kernel.library import SindyModel
from controllers.kernel.reference import ReferenceTrajectory
from controllers.navigation import NavigationEstimate, NavigationFilter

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
        self.sigma_floor = config.navigation.unmodelled_acceleration_sigma
        # Identification starts from what the filter flies: the commissioning model, or a declared-known field.
        self.learning = self._learning(nav_model)
        self.navigation = NavigationFilter(self._navigation_config(nav_model), force_model=nav_model)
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
        self._events: list[FlightEvent] = []
        self._telemetry: FlightTelemetry | None = None
        self._k = 0  # the current control node; fixes between nodes k and k + 1 belong to it
        self._fixes_since_node = 0
        self._thrust = np.zeros(3)
        self._distance = math.nan  # the estimate's distance from the reference at the node [m]
        self._covariance_at_fix: np.ndarray | None = None  # the estimate's covariance at the last fix
        self._flown_estimates = 0  # arcs after which the filter took the fixes' estimate

    # --- construction -----------------------------------------------------------------------------
    def _learning(self, model0: SindyModel) -> FixesLearning | AccelerationLearning | None:
        ident = self.config.identification
        if ident is None:
            return None
        if ident.method == "fixes":
            assert ident.od is not None and ident.arc_supervisor is not None
            interval = self.config.control_step_s / self.config.fixes_per_step
            return FixesLearning(
                model0, ident.prior_sigma, interval, ident.od, ident.arc_supervisor, ident.reopen_terms
            )
        assert ident.rls is not None and ident.sample_supervisor is not None
        return AccelerationLearning(model0, ident.prior_sigma, ident.rls, ident.sample_supervisor)

    def _orbit_ahead(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference's states and times over the next orbit from t (where the model will be flown)."""
        ref = self.reference
        k0 = min(max(int(t // ref.step_s), 0), len(ref) - 1)
        k1 = min(len(ref), k0 + max(2, round(self._period_s() / ref.step_s)))
        return ref.states[k0:k1], ref.times[k0:k1]

    def _period_s(self) -> float:
        """The reference's orbital period [s] (two-body, from its first state and the library's GM)."""
        units = self.deployed.library.units
        r = float(np.linalg.norm(self.reference.states[0, :3]))
        return 2.0 * math.pi * math.sqrt(r**3 / units.mu)

    def _learned_sigma(self, model: SindyModel, t: float) -> float:
        """What ``model`` may miss along the next orbit by the learned coefficients' covariance, RMS per axis
        [m/s^2] (0 before the fixes have informed them)."""
        learned = None if self.learning is None else self.learning.covariance()
        if learned is None:
            return 0.0
        states, times = self._orbit_ahead(t)
        return model_acceleration_sigma(model.library, learned[0], learned[1], states, times)

    def _navigation_config(self, model: SindyModel):
        """The filter's tuning with sigma_m covering what the flown model may miss along the first orbit, and
        its empirical state starting at least that uncertain. No fix of this orbit has informed the model yet
        (the commissioning's were of another orbit), so every uncertain term counts at its size, present or
        not: a prior's J2 10 % off misses 1.4e-3 m/s^2 at 250 km, which the floor cannot follow."""
        states, _ = self._orbit_ahead(0.0)
        return sized_for_model(self.config.navigation, model, self.config.model_uncertainty, states, absent_only=False)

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
            if ev.kind == "force_change_detected" and self.learning is not None:
                self._learned(self.learning.on_change_detected(ev.time_s), estimate.t)
        if first or self.learning is None:
            return
        if isinstance(self.learning, FixesLearning):
            x = estimate.x if estimate.initialized else None
            self._learned(self.learning.on_fix(fix, known, x, self.deployed), estimate.t)
        elif estimate.initialized:
            self._learned(self.learning.on_sample(estimate, self._distance, self.deployed), estimate.t)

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
                self._guidance_covariance(estimate),
                self.deployed,
                cfg.horizon_steps,
                self._missed_by_deployed(estimate, t),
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

    def _missed_by_deployed(self, estimate: NavigationEstimate, t: float) -> np.ndarray:
        """What the deployed model misses of the non-gravitational acceleration at the estimate [m/s^2],
        inertial: the filter's empirical acceleration is what *its* force model misses, and the filter may fly
        another model than the NMPC (the fixes' latest estimate, with its drag, before the supervisor deploys
        one), so the difference of the two models' non-gravitational terms is added. Without it the guidance's
        plans lost the drag between the two (a plan refined at 40 min with 1/10 of it, issue 26)."""
        empirical = estimate.empirical_acceleration
        flown = self.navigation.force_model
        if empirical is None or flown is self.deployed or flown.library is not self.deployed.library:
            return empirical
        lib = flown.library
        x = lib.units.state_to_canonical(np.asarray(estimate.x, dtype=float)[None, :])
        times = lib.units.time_to_canonical(np.array([t])) if lib.time_dependent else None
        mask = lib.gravitational_mask
        a = [
            lib.acceleration(x, np.where(mask, 0.0, np.asarray(m.coefficients, dtype=float)), times)
            for m in (flown, self.deployed)
        ]
        return np.asarray(empirical, dtype=float) + lib.units.acceleration_to_si(a[0] - a[1]).reshape(3)

    def _guidance_covariance(self, estimate: NavigationEstimate) -> np.ndarray:
        """The covariance the guidance prices the estimate's noise with: the estimate's own after a fix; through
        an outage, the last fix's. The noise-aware effort rule prices the jitter the fixes inject into the
        estimate; without fixes the estimate is a smooth prediction whose covariance grows but which nothing
        shakes, and pricing that growth as noise would let the controller stop flying it (a 3 h outage grew
        the effort weight 900-fold and the spacecraft drifted 600 m)."""
        if estimate.measured_components > 0 or self._covariance_at_fix is None:
            self._covariance_at_fix = estimate.P
        return self._covariance_at_fix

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
        estimate, learning = self.estimate, self.learning
        assert estimate is not None
        return FlightTelemetry(
            step=k,
            x_estimate=estimate.x,
            thrust=u,
            coefficients=self.deployed.coefficients,
            nmpc_solve_time_s=math.nan if solution is None else solution.solve_time_s,
            nmpc_fallback=solution is not None and solution.fallback,
            nmpc_plan=None if solution is None else solution.plan_x_si[:, :3],
            candidate_coefficients=None if learning is None else learning.candidate_coefficients,
            rls_covariance_trace=math.nan if learning is None else learning.covariance_trace,
            prediction_gap=math.nan if learning is None else learning.prediction_gap,
            prediction_gap_threshold=math.nan if learning is None else learning.prediction_gap_threshold,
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

    def _learned(self, step: LearningStep, t: float) -> None:
        for kind, time_s, message, values in step.events:
            self._event(time_s, kind, message, values)
        if step.new_model is not None:
            self._deploy(step.new_model, t)
        if step.solution is not None and self.config.navigation_follows_deployed:
            self._fly_estimate(t)

    def _deploy(self, model: SindyModel, t: float) -> None:
        """A new model flies: the NMPC uses it from the next node; a filter that flies the deployed model
        switches to it. A field estimate's correction stays fed (it was made on the last model; the filter's
        shift of its empirical acceleration takes the model's change) until the next solve, made on the new
        model."""
        self.deployed = model
        self.accepted_updates += 1
        values = None
        if isinstance(self.learning, FixesLearning):  # what the fixes determined, term by term
            values = {
                "information_share": self.learning.od.information_share(),
                "wald_statistic": self.learning.od.wald_statistics(),
            }
        self._event(
            t,
            "model_update",
            f"model update #{self.accepted_updates} deployed:\n{model}",
            values,
            coefficients=model.coefficients,
        )
        # With identification from the fixes the filter flies the latest estimate already (_fly_estimate);
        # otherwise the deployed model, its sigma_m the scenario's.
        if self.config.navigation_follows_deployed and not isinstance(self.learning, FixesLearning):
            self._navigate_with(model, t, None)

    def _navigate_with(self, model: SindyModel, t: float, sigma: float | None, announce: bool = True) -> None:
        """The filter flies ``model`` from now on (its empirical state shifted, :meth:`NavigationFilter.
        set_force_model`), with sigma_m ``sigma`` (None: unchanged); the reference's field residual follows."""
        self.navigation.set_force_model(model, t, announce=announce)
        if self.field_estimation is None:
            self.known_acceleration = (
                reference_field_residual(self.reference, model) if self.config.feed_reference_gravity else None
            )
        if sigma is not None:
            self.navigation.set_unmodelled_acceleration_sigma(sigma)

    def _fly_estimate(self, t: float) -> None:
        """After an arc: the filter flies the fixes' latest estimate (its significant terms), with sigma_m the
        floor and what that estimate may still miss by its covariance. The controller keeps the supervisor's
        deployed model: the supervisor guards what the NMPC flies against a candidate's wandering; the filter
        is best served by the best estimate (a 3 h outage is predicted with it)."""
        assert isinstance(self.learning, FixesLearning)
        model = self.learning.navigation_model()
        sigma = process_noise_sigma(self.sigma_floor, self._learned_sigma(model, t))
        first = self._flown_estimates == 0
        self._navigate_with(model, t, sigma, announce=False)
        self._flown_estimates += 1
        if first:
            self._event(
                t,
                "navigation_model_learned",
                f"the navigation flies the estimate from the fixes from now on ({model.equations(precision=6)}); "
                f"sigma_m {sigma:.3g} m/s^2: the floor {self.sigma_floor:.3g} and what it may miss by its covariance",
                {"sigma_m_s2": sigma},
            )
