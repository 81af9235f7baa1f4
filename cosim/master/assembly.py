"""Assembly: a validated scenario in, each phase's and each mode's objects out.

This is the one place that reads the scenario schema and turns it into the configs of the world
(plant parameters, sensor) and of the flight software (navigation, identification, NMPC). The decisions that
follow from the scenario are taken once, in :class:`Policy`; the loop (``cosim.master.loop``) only runs phases and
steps with what this module builds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from controllers.control.nmpc import NmpcConfig
from controllers.flight import (
    CommissioningConfig,
    FieldEstimationSettings,
    FlightConfig,
    IdentificationConfig,
    StatePrior,
)
from controllers.flight.noise import circle_through, sized_for_model
from controllers.guidance.guidance import GuidanceConfig
from controllers.guidance.transfer import TransferConfig
from controllers.identification.arc_supervisor import ArcSupervisorConfig
from controllers.identification.field_estimation import FieldEstimationConfig
from controllers.identification.orbit_determination import OdConfig
from controllers.identification.recursive import RlsConfig
from controllers.identification.selection import SelectionConfig
from controllers.identification.supervisor import SupervisorConfig
from controllers.kernel.frames import from_rtn
from controllers.kernel.library import CandidateLibrary, SindyModel
from controllers.navigation import NavigationConfig
from cosim.config import Scenario
from cosim.master.bodies import Body, Sensor, body_of
from cosim.world.plant import FmuInterfaceError, FmuPlant
from cosim.world.plant_interface import ALWAYS, names
from cosim.world.reference import (
    ReferenceTrajectory,
    circular_reference,
    hovering_reference,
    natural_reference,
)

__all__ = ["Policy", "Mission", "WorldParts", "open_plant"]

Warn = Callable[[str], None]


@dataclass(frozen=True)
class Policy:
    """What the scenario implies for the flight software, decided once.

    Attributes:
        natural_reference: the reference is a natural orbit of the gravity field (``reference.kind``).
        prediction: the NMPC predicts the deviation from a natural reference (``"differential"``), so the
            model's gravity error cancels between the two trajectories; else the absolute motion.
        prior: the navigation prior (``navigation.prior``): "known-field", "two-body" or "deployed".
        known_field: degree and order of the field declared known (``navigation.known_field_degree/_order``,
            default the plant's); (0, 0) unless the prior is "known-field".
        reference_gravity: the filter is fed what its force model misses of the natural reference's gravity
            field as a known acceleration: the known field is the plant's whole field, and the reference,
            propagated in it, carries it (a natural reference and ``prior = "known-field"``).
        judge_non_gravitational_only: the supervisor judges candidates on the terms the differential
            prediction uses (drag, dummy), not on gravity that cancels there.
        field_has_j2: the plant's field has J2 (``plant.gravity_degree >= 2``): the navigation flies
            two-body + J2 and the reference starts at the J2-balanced circular speed; in a point-mass field
            both use two-body (the J2 speed would make the reference 20 km eccentric).
    """

    natural_reference: bool
    prediction: Literal["differential", "absolute"]
    prior: Literal["known-field", "two-body", "deployed"]
    known_field: tuple[int, int]
    reference_gravity: bool
    judge_non_gravitational_only: bool
    field_has_j2: bool

    @classmethod
    def from_scenario(cls, sc: Scenario) -> Policy:
        natural = sc.reference.kind == "natural"
        nav, plant = sc.navigation, sc.plant
        known = (0, 0)
        if nav.prior == "known-field":
            known = (
                plant.gravity_degree if nav.known_field_degree is None else nav.known_field_degree,
                plant.gravity_order if nav.known_field_order is None else nav.known_field_order,
            )
        # About a small body a known field is the polyhedron's whole field (it has no degree to truncate).
        small_body = plant.body == "small-body"
        whole_field = nav.prior == "known-field" if small_body else known == (plant.gravity_degree, plant.gravity_order)
        return cls(
            natural_reference=natural,
            prediction="differential" if natural else "absolute",
            prior=nav.prior,
            known_field=known,
            reference_gravity=natural and nav.prior == "known-field" and whole_field,
            judge_non_gravitational_only=natural,
            field_has_j2=sc.plant.body == "earth" and sc.plant.gravity_degree >= 2,
        )


def open_plant(path: Path, parameters: Mapping, name: str, warn: Warn) -> FmuPlant:
    """Open a plant, setting the scenario parameters it exposes; the contract's always-required ones (r0, v0,
    mass0: ``cosim.world.plant_interface``) must be there. The run has checked the plant against the scenario
    before it started (``check_plant``); a parameter the plant lacks then is an optional one, and its own
    default applies."""
    plant = FmuPlant(path, instance_name=name)
    try:
        known = set(plant.parameter_names)
        missing = sorted(set(parameters) - known)
        required = set(names("parameter", ALWAYS)) & set(missing)
        if required:
            raise FmuInterfaceError(f"plant {path} has no parameter(s) {', '.join(sorted(required))}")
        if missing:
            warn(f"plant {Path(path).name} does not expose {', '.join(missing)}; its own defaults apply")
        plant.reset(parameters={k: v for k, v in parameters.items() if k in known})
    except BaseException:
        plant.close()
        raise
    return plant


@dataclass(frozen=True)
class WorldParts:
    """The world's side of one phase (or one mode): where the spacecraft starts, the plant's parameters, the
    sensor, and the a priori state the flight software is handed from outside (None: it starts from the
    fixes)."""

    initial_state: np.ndarray
    plant_parameters: dict
    sensor: Sensor
    prior: StatePrior | None


@dataclass(frozen=True)
class Mission:
    """Everything a run shares between its phases and modes, built from a validated scenario."""

    scenario: Scenario
    plant_path: Path
    policy: Policy
    library: CandidateLibrary
    body: Body

    @classmethod
    def assemble(cls, sc: Scenario, plant_path: Path) -> Mission:
        body = body_of(sc, Path(plant_path))
        return cls(sc, Path(plant_path), Policy.from_scenario(sc), body.library(), body)

    # --- derived quantities ---------------------------------------------------------------------
    @property
    def _prior_has_j2(self) -> bool:
        """A "known-field" prior of degree >= 2 carries J2 (a "deployed" prior starts from the same model)."""
        return (
            self.policy.prior != "two-body"
            and self.policy.field_has_j2
            and (self.policy.prior == "deployed" or self.policy.known_field[0] >= 2)
        )

    @property
    def theory(self) -> np.ndarray:
        """Theoretical coefficients: the body's constants (and, at the Earth, the drag at the library's
        reference altitude)."""
        return self.body.theory(self.library)

    @property
    def n_steps(self) -> int:
        sc = self.scenario
        return round(sc.scenario.duration_h * 3600.0 / sc.control.interval_s)

    def plant_parameters(self, state: np.ndarray, *, commissioning: bool) -> dict:
        return self.body.plant_parameters(state, commissioning=commissioning)

    def navigation_config(self, *, commissioning: bool = False) -> NavigationConfig:
        n = self.scenario.navigation
        sigma_m, tau_m = n.unmodelled_acceleration_sigma_m_s2, n.unmodelled_correlation_time_s
        if commissioning:
            sigma_m = n.commissioning_acceleration_sigma_m_s2 or sigma_m
            tau_m = n.commissioning_correlation_time_s or tau_m
        return NavigationConfig(
            unmodelled_acceleration_sigma=sigma_m,
            unmodelled_correlation_time=tau_m,
            empirical_model=n.empirical_model,
            initial_acceleration_sigma=n.initial_acceleration_sigma_m_s2,
            change_detection_sigma=n.change_detection_sigma_m_s2,
            change_detection_threshold=n.change_detection_threshold,
            # Landmark fixes come once a minute: one RK4 step per fix (the body turns 1/316 of a turn).
            max_integration_step=self.scenario.sensor.interval_s
            if self.body.kind == "small-body"
            else NavigationConfig.max_integration_step,
            periodic_harmonics=n.periodic_harmonics,
            periodic_change_sigma=n.periodic_change_sigma_m_s2,
            periodic_change_time=n.periodic_change_time_s,
            periodic_initial_sigma=n.periodic_initial_sigma_m_s2,
            periodic_phase=n.periodic_phase,
            body_rotation=self._body_rotation() if n.periodic_phase == "body-longitude" else None,
            position_restart_fixes=n.position_restart_fixes,
        )

    def _body_rotation(self) -> tuple[float, float]:
        """(theta0, omega) of the body frame for a body-longitude phase (the flight software is given them)."""
        if self.body.kind != "small-body":
            raise ValueError('navigation.periodic_phase = "body-longitude" is for plant.body = "small-body"')
        return self.body.rotation()

    def selection_config(self) -> SelectionConfig:
        idc = self.scenario.identification
        return SelectionConfig(
            error_tolerance=idc.error_tolerance,
            absolute_error_tolerance=idc.absolute_error_tolerance_m_s2,
            condition_bound=idc.max_condition_number,
            holdout_fraction=idc.held_out_fraction,
        )

    def nmpc_config(self) -> NmpcConfig:
        sc, c = self.scenario, self.scenario.control
        return NmpcConfig(
            horizon_steps=c.horizon_steps,
            step_s=c.interval_s,
            max_thrust_accel=sc.max_thrust_acceleration,
            bound=c.bound,
            effort=c.effort,
            position_tolerance_m=c.position_tolerance_m,
            velocity_tolerance_m_s=c.velocity_tolerance_m_s,
            effort_weight=c.effort_weight,
            effort_axis_weights=c.effort_axis_weights,
            terminal_cost=c.terminal_cost,
            terminal_weight=c.terminal_weight,
            along_track_braking=c.along_track_braking,
            transverse_effort=c.transverse_effort,
            transverse_effort_max_scale=c.transverse_effort_max_scale,
            substeps=c.substeps,
            solver=c.solver,
            max_iter=c.max_iterations if c.solver == "sqp" else None,
            jit=c.jit,
            prediction=self.policy.prediction,
        )

    # --- phases and modes -----------------------------------------------------------------------
    def commissioning_world(self) -> WorldParts:
        """The commissioning orbit's start, plant parameters and sensor, and the flight software's prior."""
        x0, seed = self.body.commissioning_state(), self.scenario.scenario.seed
        return WorldParts(
            x0,
            self.plant_parameters(x0, commissioning=True),
            self.body.sensor(commissioning=True, seed=seed),
            self.body.navigation_prior(0.0, x0, seed, commissioning=True),
        )

    def commissioning_config(self) -> CommissioningConfig:
        """The commissioning's flight software. No model is deployed yet: a "deployed" prior commissions on
        two-body + J2, like "known-field"."""
        c = self.scenario.commissioning
        include_j2 = c.gravity_degree >= 2 and self.policy.prior != "two-body"
        force_model = self.body.a_priori_model(self.library, include_j2=include_j2)
        # sigma_m covers what the a priori model lacks along the planned orbit (a two-body model's J2).
        navigation = sized_for_model(
            self.navigation_config(commissioning=True),
            force_model,
            self.body.model_uncertainty(self.library),
            circle_through(self.body.commissioning_state()),
        )
        return CommissioningConfig(
            navigation=navigation,
            force_model=force_model,
            front_end=self.body.front_end(),
            samples=c.samples,
            warmup_samples=c.warmup_samples,
            smoothed=c.estimates == "smoothed",
            library=self.library,
            selection=self.selection_config(),
            theory=self.theory,
        )

    def reference_start(self) -> np.ndarray:
        """The reference's initial state (at the Earth a circular orbit, at the J2-balanced speed where the
        field has J2; about a small body a circular or terminator orbit, or the hovering point)."""
        if self.scenario.reference.kind == "hovering":
            return self.reference(n_nodes=1).at(0)
        return self.body.reference_start(j2_corrected=self.policy.field_has_j2)

    def reference(self, n_nodes: int | None = None) -> ReferenceTrajectory:
        """The reference over the whole run plus one horizon (or its first ``n_nodes``)."""
        sc = self.scenario
        n_nodes = self.n_steps + sc.control.horizon_steps + 1 if n_nodes is None else n_nodes
        if sc.reference.kind == "hovering":
            angle0, rate = self.body.rotation()
            point = np.asarray(sc.orbit.hover_point_km, dtype=float) * 1e3
            return hovering_reference(point, angle0, rate, sc.control.interval_s, n_nodes)
        x0 = self.reference_start()
        if self.policy.natural_reference:
            return natural_reference(
                self.plant_path, x0, sc.control.interval_s, n_nodes, self.plant_parameters(x0, commissioning=False)
            )
        return circular_reference(x0, sc.control.interval_s, n_nodes)

    def supervisor_config(self) -> SupervisorConfig:
        sc, a = self.scenario, self.scenario.adaptation

        def samples(seconds: float) -> int:
            return max(2, round(seconds / sc.sensor.interval_s))

        return SupervisorConfig(
            activation_distance=a.activation_distance_m,
            stability_window=samples(a.stability_window_s),
            comparison_window=samples(a.stability_window_s),
            prediction_gap_threshold=a.gap_threshold,
            stability_tolerance=a.stability_tolerance,
            patience=a.patience_s,
            # The differential NMPC predicts the deviation from the natural reference, which only the
            # non-gravitational terms drive: judge candidates on those (see SupervisorConfig.assessed_terms).
            assessed_terms=tuple(t.name for t in self.library.terms if not t.gravitational)
            if self.policy.judge_non_gravitational_only
            else None,
        )

    def prior_terms(self, model0: SindyModel | None) -> frozenset[str]:
        """The library terms the navigation prior contains (``navigation.prior``): central gravity for
        "two-body"; gravity and J2 for a "known-field" of degree >= 2, and every gravitational term when the
        plant's whole field is declared known and fed from the reference; the deployed commissioning model's
        active terms for "deployed". Identification regresses on the filter's acceleration estimate, which
        carries these: what it reports for them was given, not learned."""
        lib = self.library
        if self.policy.prior == "deployed" and model0 is not None:
            terms = {t.name for t, on in zip(lib.terms, model0.active, strict=True) if on}
        else:
            terms = {"gravity", "j2"} if self._prior_has_j2 else {"gravity"}
        if self.policy.reference_gravity:
            terms |= {t.name for t in lib.terms if t.gravitational}
        return frozenset(terms & set(lib.term_names))

    def guidance_config(self) -> GuidanceConfig:
        """The mode's guidance: the transfer planner and the noise-aware effort rule."""
        sc, g = self.scenario, self.scenario.guidance
        budget = sc.approach_budget_s
        return GuidanceConfig(
            transfer=TransferConfig(
                duration_s=max(budget, g.plan_step_s),
                plan_step_s=g.plan_step_s,
                thrust_fraction=g.thrust_fraction,
            ),
            plan_transfer=g.plan_transfer and budget > 0.0,
            # The arrival is chosen within the budget (orbit.approach_h = "auto", or a deadline): the earliest
            # within arrival_fuel_tolerance of the fuel-optimal transfer (Guidance's docstring).
            arrival_fuel_tolerance=g.arrival_fuel_tolerance,
            # "auto": the refinement, with the drag known, chooses again; a deadline keeps the approach as set.
            refine_chooses_arrival=sc.approach_deadline_s is None,
            replan_distance_m=g.replan_distance_m,
            min_replan_interval_s=g.min_replan_interval_h * 3600.0,
            # The first plan waits for the filter to settle, but never for more than a tenth of the budget:
            # a half-hour approach cannot give up ten minutes (60 m of phasing needs 21 min at 80 % of 20 mN).
            settle_s=min(GuidanceConfig.settle_s, 0.1 * budget),
            feedforward=g.feedforward,
            margin_sigma_multiple=g.thrust_margin_sigma_multiple,
            coast_relaxation=g.coast_relaxation,
            # The navigation's random walk of the missed acceleration, q = 2 sigma_m^2 / tau_m per axis.
            disturbance_drift_psd=2.0
            * sc.navigation.unmodelled_acceleration_sigma_m_s2**2
            / sc.navigation.unmodelled_correlation_time_s,
            empirical_prediction=g.empirical_prediction,
            # The filter follows every deployed model: its empirical acceleration is what that model misses.
            empirical_includes_model=False,
            periodic_forecast=g.periodic_forecast,
            noise_aware=g.noise_aware,
            noise_sigma_multiple=g.noise_sigma_multiple,
            position_tolerance_m=sc.control.position_tolerance_m,
            velocity_tolerance_m_s=sc.control.velocity_tolerance_m_s,
        )

    def mode_world(self, reference: ReferenceTrajectory) -> WorldParts:
        """Where a mode's spacecraft starts (the scenario's offset from the reference), its plant parameters and
        sensor, and the navigation handed over from commissioning (about a small body)."""
        sc, o = self.scenario, self.scenario.orbit
        x0 = _offset_state(reference.at(0), o.initial_offset_rtn_m, o.initial_velocity_offset_rtn_m_s)
        return WorldParts(
            x0,
            self.plant_parameters(x0, commissioning=False),
            self.body.sensor(commissioning=False, seed=sc.scenario.seed + 1),
            self.body.navigation_prior(0.0, x0, sc.scenario.seed + 1, commissioning=False),
        )

    def operations_prior(self, model0: SindyModel) -> SindyModel:
        """The model operations start from: the commissioning model with the J2 and drag the prior carries
        scaled by ``navigation.prior_j2_scale`` and ``prior_drag_scale`` (a wrong prior, for studies)."""
        return self._scaled(model0)

    def _scaled(self, model: SindyModel) -> SindyModel:
        n = self.scenario.navigation
        scales = {"j2": n.prior_j2_scale, "drag": n.prior_drag_scale}
        if all(v == 1.0 for v in scales.values()):
            return model
        lib = model.library
        c = np.array(model.coefficients, dtype=float).reshape(lib.n_terms, -1)
        for name, scale in scales.items():
            if name in lib.term_names:
                c[lib.index(name)] *= scale
        return model.with_coefficients(c.reshape(-1), label=f"{model.label} (prior scaled)")

    def identification_config(self) -> IdentificationConfig:
        """The adaptive mode's identification (``[adaptation]``): from the fixes at the Earth, the thesis's from
        the acceleration estimate about a small body unless ``adaptation.method`` says otherwise. With a
        declared-known field only the non-gravitational terms are estimated."""
        a, lib = self.scenario.adaptation, self.library
        method = a.method or ("fixes" if self.body.kind == "earth" else "acceleration")
        known_gravity = self.policy.prior == "known-field"
        prior_sigma = {
            name: sigma
            for name, sigma in self.body.rsindy_prior_sigma
            if name in lib.term_names and not (known_gravity and lib.terms[lib.index(name)].gravitational)
        }
        assessed = (
            tuple(t.name for t in lib.terms if not t.gravitational)
            if self.policy.judge_non_gravitational_only
            else None
        )
        non_gravitational = tuple(t.name for t in lib.terms if not t.gravitational and t.name in prior_sigma)
        if method == "acceleration":
            return IdentificationConfig(
                method="acceleration",
                prior_sigma=prior_sigma,
                rls=RlsConfig(forgetting_factor=a.forgetting_factor, measurement_sigma=a.acceleration_sigma_m_s2),
                sample_supervisor=self.supervisor_config(),
            )
        return IdentificationConfig(
            method="fixes",
            prior_sigma=prior_sigma,
            od=OdConfig(
                arc_length_s=a.arc_length_s,
                min_fixes=a.min_arc_fixes,
                forgetting_factor=a.forgetting_factor,
                change_terms=tuple(t for t in non_gravitational if t != "dummy"),
                change_threshold=a.change_threshold,
            ),
            arc_supervisor=ArcSupervisorConfig(
                prediction_gap_threshold=a.gap_threshold,
                relative_gap_threshold=a.relative_gap_threshold,
                stability_tolerance=a.stability_tolerance,
                stability_arcs=a.stability_arcs,
                rejection_threshold=a.rejection_threshold,
                patience=a.patience_s,
                assessed_terms=assessed,
            ),
            reopen_terms=non_gravitational,
        )

    def flight_config(self, mode: str) -> FlightConfig:
        """One mode's flight software. The navigation flies what the prior (navigation.prior) leaves it: the
        known field's library part (two-body + J2 with the theoretical coefficients; two-body alone in a
        point-mass world), or the commissioning model (whose own prior was two-body, or two-body + J2); it
        follows every deployed model."""
        sc = self.scenario
        known_field = self.policy.prior == "known-field"
        adaptive = mode == "adaptive"
        guidance = self.guidance_config()
        if mode == "navigation-only":  # the filter's empirical acceleration in the NMPC's prediction
            guidance = replace(guidance, empirical_prediction="constant")
        return FlightConfig(
            mode=mode,
            control_step_s=sc.control.interval_s,
            fixes_per_step=round(sc.control.interval_s / sc.sensor.interval_s),
            horizon_steps=sc.control.horizon_steps,
            navigation=self.navigation_config(),
            navigation_model=self._scaled(self.body.a_priori_model(self.library, include_j2=self._prior_has_j2))
            if known_field
            else None,
            navigation_follows_deployed=True,
            front_end=self.body.front_end(),
            feed_reference_gravity=self.policy.reference_gravity,
            guidance=guidance,
            max_thrust_acceleration=sc.max_thrust_acceleration,
            min_thrust_acceleration=sc.spacecraft.min_thrust_n / sc.spacecraft.mass_kg,
            identification=self.identification_config() if adaptive else None,
            model_uncertainty=self._operations_uncertainty(),
            field_estimation=self.field_estimation_settings() if adaptive else None,
        )

    def _operations_uncertainty(self) -> dict[str, float]:
        """What the operations' flown model may be off by before their fixes inform it: every term at its size,
        but the gravitational ones of a declared-known field."""
        sizes = self.body.model_uncertainty(self.library)
        if self.policy.prior == "known-field":
            lib = self.library
            sizes = {k: v for k, v in sizes.items() if not lib.terms[lib.index(k)].gravitational}
        return sizes

    def field_estimation_settings(self) -> FieldEstimationSettings | None:
        """The in-flight field estimate (``navigation.field_estimation_degree``; the adaptive mode's only)."""
        n = self.scenario.navigation
        if not n.field_estimation_degree:  # None or 0: no in-flight estimate
            return None
        return FieldEstimationSettings(
            estimator=FieldEstimationConfig(degree=n.field_estimation_degree, kaula_k=n.field_estimation_kaula_k),
            interval_s=n.field_estimation_interval_h * 3600.0,
            start_s=n.field_estimation_start_h * 3600.0,
            shrink_sigma=n.field_estimation_sigma == "formal",
            blend=n.field_estimation_blend,
            frame=self.body.field_constants,
        )


def _offset_state(x_ref: np.ndarray, offset_rtn_m, velocity_offset_rtn_m_s) -> np.ndarray:
    """A state at an offset from the reference, both given in its rotating RTN frame.

    The inertial velocity includes the transport term w x dr (w = r x v / r^2), so a pure along-track
    offset with zero relative velocity is a natural, parked relative state.
    """
    r, v = x_ref[:3], x_ref[3:]
    dr = from_rtn(np.asarray(offset_rtn_m, dtype=float), r, v)
    omega = np.cross(r, v) / float(np.dot(r, r))
    dv = from_rtn(np.asarray(velocity_offset_rtn_m_s, dtype=float), r, v) + np.cross(omega, dr)
    return np.concatenate([r + dr, v + dv])
