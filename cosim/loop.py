"""The co-simulation master: it runs the phases and the steps, and nothing else.

Data flows one way::

    plant FMU --truth--> sensor --fixes--> navigation --estimate, a_natural--> identification --model--> NMPC
        ^                                                                                              |
        +---------------------------------------- thrust u -------------------------------------------+

The truth leaves the plant only toward the sensor and the step record (for the metrics and the recorder).
In the loop below the plant outputs are held in a variable called ``truth``; navigation, identification and
control only ever see ``fix``, ``estimate`` and the deployed ``model``. What is built from the scenario, and
the decisions it implies, come from :mod:`cosim.assembly`; each step's signals go out as one
:class:`cosim.step.StepRecord` to the listeners (the mode's series, the recorder, the progress display).

Phases:

* **commissioning** (once per run, shared by the modes): the spacecraft flies the commissioning orbit without
  thrust, the navigation filter turns fixes into state and acceleration estimates, and batch SINDy with
  multi-criteria model selection produces the first model;
* **operations** (once per mode, the modes in parallel processes where there are cores): the NMPC flies the
  deployed model along the reference. In ``adaptive`` mode RSINDy and the update supervisor replace the model
  when the evidence is solid; in ``fixed`` mode the commissioning model stays. Both modes see the same noise
  realisations (same seed).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers.control.nmpc import Nmpc, NmpcFallbackWarning
from controllers.identification.field_estimation import FieldEstimationError
from controllers.identification.sindy import SelectionResult, select_model
from controllers.kernel.frames import to_rtn
from controllers.kernel.library import SindyModel
from controllers.navigation.smoother import rts_smooth
from cosim.assembly import Mission, ModeParts, open_plant
from cosim.errors import CommissioningError
from cosim.step import RunEvent, StepListener, StepRecord
from cosim.world.plant import FmuPlant
from cosim.world.reference import ReferenceTrajectory, interpolate_nodes
from cosim.world.truth_atmosphere import truth_atmosphere

__all__ = ["commission", "CommissioningResult", "CommissioningError", "Operations", "MODES"]

MODES = ("adaptive", "fixed")
# Events logged at WARN level (the rest are INFO).
_WARN_KINDS = frozenset(
    {
        "nmpc_fallback",
        "guidance_transfer_stretched",
        "guidance_transfer_infeasible",
        "no_estimate",
        "navigation_outlier_rejected",
        "navigation_divergence_reset",
        "navigation_covariance_repaired",
    }
)


@dataclass(frozen=True)
class CommissioningResult:
    selection: SelectionResult
    model: SindyModel
    discovery_time_s: float
    dataset_size: int
    dataset_bytes: int


# --- commissioning -----------------------------------------------------------------------------------
def commission(
    mission: Mission, say: Callable[[str], None], progress: Callable[[int, int], None] | None = None
) -> CommissioningResult:
    """Fly the commissioning orbit without thrust, estimate, and select the first model.

    ``progress(done, total)`` is called at every fifth of the navigation samples (the console's ETA).
    """
    c = mission.scenario.commissioning
    parts = mission.commissioning_parts()
    sensor, front_end, nav = parts.sensor, parts.front_end, parts.navigation
    n, zero = c.samples, np.zeros(3)
    total = c.warmup_samples + n
    every = total // 5 + 1
    states, accelerations, times = np.empty((n, 6)), np.empty((n, 3)), np.empty(n)
    smoothed = c.estimates == "smoothed"
    say(
        f"commissioning: {n} samples every {c.sample_interval_s:g} s at "
        + (f"r = {c.radius_km:g} km" if c.radius_km is not None else f"{c.altitude_km:g} km")
        + (" (identification on the smoothed estimates)" if smoothed else "")
    )
    if smoothed:
        nav.record_history()
    with open_plant(mission.plant_path, parts.plant_parameters, "commissioning", say) as plant:
        truth = plant.outputs()
        nav.step(front_end(sensor.observe(truth)), zero)
        for i in range(c.warmup_samples + n):
            truth = plant.step(c.sample_interval_s, zero)
            estimate = nav.step(front_end(sensor.observe(truth)), zero)
            if progress is not None and (i + 1) % every == 0:
                progress(i + 1, total)
            if i >= c.warmup_samples:
                states[i - c.warmup_samples] = estimate.x
                accelerations[i - c.warmup_samples] = estimate.a_natural
                times[i - c.warmup_samples] = estimate.t
    if smoothed:
        # The record holds the initial fix and then one epoch per sample: the samples are its last n.
        record = rts_smooth(nav, covariance=False)
        states, accelerations, times = record.x[-n:], record.a_natural[-n:], record.t[-n:]
    missing = int(np.sum(~np.isfinite(accelerations).all(axis=1) | ~np.isfinite(states).all(axis=1)))
    if missing:
        raise CommissioningError(
            f"commissioning: the navigation gave no estimate for {missing} of {n} samples (the filter starts on "
            f"the first complete fix; see sensor.dropout_probability and commissioning.warmup_samples)"
        )
    t0 = time.perf_counter()
    # The times matter to a time-dependent library (a rotating body's field); the plant's t = 0 is its epoch.
    selection = select_model(
        mission.library, states, accelerations, mission.selection_config(), theory=mission.theory, times_si=times
    )
    discovery_time = time.perf_counter() - t0
    say(
        f"model discovery: {discovery_time * 1e3:.1f} ms over {len(selection.candidates)} candidates\n{selection.model}"
    )
    return CommissioningResult(selection, selection.model, discovery_time, n, states.nbytes + accelerations.nbytes)


# --- operations --------------------------------------------------------------------------------------
@dataclass
class Operations:
    """What every mode of the operations phase shares: built once, before the modes start."""

    mission: Mission
    model0: SindyModel
    reference: ReferenceTrajectory
    nmpc: Nmpc
    say: Callable[[str], None] = print

    def fly(self, mode: str, listener: StepListener) -> None:
        """Fly one mode; every step's record and every event go to ``listener``."""
        parts = self.mission.mode_parts(mode, self.model0, self.reference)
        self.nmpc.reset()
        with (
            open_plant(self.mission.plant_path, parts.plant_parameters, f"plant-{mode}", self.say) as plant,
            warnings.catch_warnings(),
        ):
            # Each fallback is an event and counted in the metrics; one warning per step would bury the progress.
            warnings.simplefilter("ignore", NmpcFallbackWarning)
            _ModeFlight(self, parts, plant, listener).run()


class _ModeFlight:
    """The step loop of one mode: control at the nodes, plant, sensor, navigation, identification between."""

    def __init__(self, ops: Operations, parts: ModeParts, plant: FmuPlant, listener: StepListener):
        self.ops, self.parts, self.plant, self.listener = ops, parts, plant, listener
        sc = ops.mission.scenario
        self.dt = sc.control.interval_s
        self.substeps = round(self.dt / sc.sensor.interval_s)
        self.deployed = ops.model0
        self.gap = math.nan
        self.lower_bound = 0.0
        self.accepted = 0
        self.atmosphere = truth_atmosphere(sc)  # the world's: the plant's density multiplier per step

    def event(self, step: int, t: float, kind: str, message: str, values: dict | None = None) -> None:
        level = "WARN" if kind in _WARN_KINDS else "INFO"
        self.listener.on_event(RunEvent(self.parts.mode, step, t, kind, message, level, values=values))

    def run(self) -> None:
        ops, parts, n_steps = self.ops, self.parts, self.ops.mission.n_steps
        horizon = ops.mission.scenario.control.horizon_steps
        zero = np.zeros(3)
        # ---- truth: only the sensor and the step record read it ---------------------------------------
        self.truth = truth = self.plant.outputs()
        self.estimate = estimate = parts.navigation.step(parts.front_end(parts.sensor.observe(truth)), zero)
        if parts.field_estimation is not None and estimate.initialized:
            parts.field_estimation.estimator.start(estimate.t, estimate.x)
        self.a_ng_prev = self.bound_integrand(truth, 0.0)
        for k in range(n_steps + 1):
            t, estimate = k * self.dt, self.estimate
            if parts.field_estimation is not None and k < n_steps and parts.field_estimation.due(t):
                self.estimate_field(k, t)
            # ---- control: from the estimate and the deployed model only -------------------------------
            solution, u, command = None, zero, None
            if k < n_steps and estimate.initialized:
                command = parts.guidance.command(
                    k,
                    estimate.x,
                    estimate.P,
                    self.deployed,
                    horizon,
                    estimate.empirical_acceleration,
                    estimate.P_a,
                    estimate.periodic_coefficients,
                )
                for gev in command.events:
                    self.event(k, gev.t, f"guidance_{gev.kind}", gev.message, gev.values)
                solution = ops.nmpc.solve(
                    t,
                    estimate.x,
                    ops.reference.window(k, horizon),
                    self.deployed,
                    target_si=command.target_si,
                    thrust_target_rtn_si=command.thrust_target_rtn,
                    effort_scale=command.effort_scale,
                    disturbance_rtn_si=command.disturbance_rtn,
                )
                if solution.fallback:
                    self.event(k, t, "nmpc_fallback", f"NMPC fallback at t = {t:.0f} s: {solution.status}")
                u = parts.actuator(solution.u_si)
            elif k < n_steps:
                self.event(k, t, "no_estimate", "navigation not initialised: thrust off for this step")
            self.listener.on_step(parts.mode, self.record(k, u, solution, command))
            if k == n_steps:
                break
            self.between_nodes(k, u, float(np.linalg.norm(estimate.x[:3] - ops.reference.at(k)[:3])))

    def bound_integrand(self, truth, t: float) -> float:
        """The thrust the reference needs at least, |a| [m/s^2], from the plant's outputs: on a natural
        reference what is not gravity, |a_drag + a_srp|; on a hovering one the body-fixed point's
        acceleration minus the natural acceleration, |a_kin(t) - a_natural| (at the flown position, within
        metres of the point: the field changes by ~1e-7 of itself there)."""
        reference = self.ops.reference
        if reference.kind != "hovering" or reference.acceleration is None:
            return float(np.linalg.norm(truth.a_drag + truth.a_srp))
        a_kin = interpolate_nodes(reference.acceleration, reference.step_s, t)
        return float(np.linalg.norm(a_kin - truth.a_natural))

    def record(self, k: int, u: np.ndarray, solution, command) -> StepRecord:
        """The record of node k: the truth and the estimate now, the thrust decided for [t_k, t_k+1]."""
        truth, estimate, x_ref = self.truth, self.estimate, self.ops.reference.at(k)
        supervisor = self.parts.supervisor
        candidate = supervisor.rsindy.coefficients if supervisor is not None and supervisor.active else None
        return StepRecord(
            step=k,
            time_s=k * self.dt,
            r_true=truth.r,
            v_true=truth.v,
            r_estimate=estimate.x[:3],
            v_estimate=estimate.x[3:],
            r_reference=x_ref[:3],
            v_reference=x_ref[3:],
            position_error_rtn=to_rtn(truth.r - x_ref[:3], x_ref[:3], x_ref[3:]),
            navigation_position_error=float(np.linalg.norm(estimate.x[:3] - truth.r)),
            navigation_velocity_error=float(np.linalg.norm(estimate.x[3:] - truth.v)),
            thrust_rtn=to_rtn(u, x_ref[:3], x_ref[3:]),
            delta_v=float(truth.delta_v),
            delta_v_lower_bound=self.lower_bound,
            coefficients=self.deployed.coefficients,
            nmpc_solve_time=math.nan if solution is None else solution.solve_time_s,
            nmpc_status=int(solution is not None and solution.fallback),
            candidate_coefficients=candidate,
            covariance_trace=math.nan if supervisor is None else supervisor.rsindy.covariance_trace,
            prediction_gap=self.gap,
            prediction_gap_threshold=math.nan if supervisor is None else supervisor.prediction_gap_threshold,
            nmpc_plan=None if solution is None else solution.plan_x_si[:, :3],
            a_natural_true=truth.a_natural,
            a_nongravitational_true=truth.a_drag + truth.a_srp,
            guidance_target_rtn=np.zeros(3)
            if command is None or command.target_si is None
            else to_rtn(command.target_si[0, :3], x_ref[:3], x_ref[3:]),
            effort_scale=1.0 if command is None else command.effort_scale,
        )

    def between_nodes(self, k: int, u: np.ndarray, distance: float) -> None:
        """Plant -> sensor -> navigation -> identification at the sensor rate, over one control step."""
        parts = self.parts
        t, h = k * self.dt, self.dt / self.substeps
        truth = self.truth
        for j in range(self.substeps):
            scale = self.atmosphere.density_scale(t + j * h, h, truth) if self.plant.has_density_scale else None
            truth = self.plant.step(h, u, density_scale=scale)
            a_ng = self.bound_integrand(truth, t + (j + 1) * h)
            self.lower_bound += 0.5 * h * (self.a_ng_prev + a_ng)  # trapezoidal integral of the floor's integrand
            self.a_ng_prev = a_ng
            known = u if parts.known_acceleration is None else u + parts.known_acceleration(t + (j + 0.5) * h)
            fix = parts.front_end(parts.sensor.observe(truth))
            estimate = parts.navigation.step(fix, known)
            if parts.field_estimation is not None:
                self.record_fix(fix, u, estimate)
            for ev in estimate.events:
                self.event(k, ev.time_s, f"navigation_{ev.kind}", ev.message)
            if parts.supervisor is not None and estimate.initialized:
                self.identify(k, estimate, distance)
        self.truth, self.estimate = truth, estimate

    def record_fix(self, fix, u: np.ndarray, estimate) -> None:
        """The field estimate's data: every fix (its position, if any) and the thrust since the last one."""
        fe = self.parts.field_estimation
        assert fe is not None
        if not fe.estimator.started:
            if estimate.initialized:
                fe.estimator.start(estimate.t, estimate.x)
            return
        finite = np.isfinite(fix.z[:3]).all()
        fe.estimator.record(fix.t, fix.z[:3] if finite else None, fix.sigma[:3], u)

    def estimate_field(self, k: int, t: float) -> None:
        """Re-solve the field estimate over every fix so far; feed its correction along the reference to the
        filter as a known acceleration (the empirical state shifted by the change), and set sigma_m."""
        parts, fe, reference = self.parts, self.parts.field_estimation, self.ops.reference
        assert fe is not None
        try:
            solution, values = fe.solve(self.deployed, reference, t)
        except FieldEstimationError as exc:
            self.event(k, t, "field_estimate_failed", f"field estimate at t = {t:.0f} s: {exc}")
            return
        old = np.zeros(3) if parts.known_acceleration is None else parts.known_acceleration(t)
        parts.known_acceleration = fe.known_acceleration(reference.step_s)
        new = np.zeros(3) if parts.known_acceleration is None else parts.known_acceleration(t)
        parts.navigation.shift_empirical_acceleration(old - new)
        parts.navigation.set_unmodelled_acceleration_sigma(values["sigma_m_s2"])
        self.event(
            k,
            t,
            "field_estimate",
            f"field estimate (degree {fe.estimator.config.degree}, {solution.n_fixes} fixes, "
            f"{solution.iterations} iterations, {solution.solve_time_s:.2f} s): formal "
            f"{values['formal_sigma_m_s2']:.2e}, omission {values['omission_sigma_m_s2']:.2e} m/s^2; "
            f"sigma_m {values['sigma_m_s2']:.2e}" + ("" if values["fed"] else " (not fed: not below sigma_m yet)"),
            values,
        )

    def identify(self, k: int, estimate, distance: float) -> None:
        supervisor = self.parts.supervisor
        if supervisor is None:
            raise RuntimeError(
                f"the {self.parts.mode} mode has no supervisor: only a mode that identifies calls identify()"
            )
        decision = supervisor.step(estimate.t, estimate.x, estimate.a_natural, distance, self.deployed)
        self.gap = decision.prediction_gap
        for ev in decision.events:
            self.event(k, ev.time_s, f"supervisor_{ev.kind}", ev.message)
        if decision.new_model is not None:
            self.deployed = decision.new_model
            self.accepted += 1
            self.listener.on_event(
                RunEvent(
                    self.parts.mode,
                    k,
                    estimate.t,
                    "model_update",
                    f"model update #{self.accepted} deployed:\n{self.deployed}",
                    coefficients=self.deployed.coefficients,
                )
            )
            self.parts.deploy(self.ops.mission, self.deployed, self.ops.reference, estimate.t)
