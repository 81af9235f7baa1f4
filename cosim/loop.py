"""The co-simulation master: phases, wiring and nothing else.

Data flows one way::

    plant FMU --truth--> sensor --fixes--> navigation --estimate, a_natural--> identification --model--> NMPC
        ^                                                                                              |
        +---------------------------------------- thrust u -------------------------------------------+

The truth leaves the plant only toward the sensor, the metrics and the recorder. In the loop below the
plant outputs are held in a variable called ``truth``; navigation, identification and control only ever
see ``fix``, ``estimate`` and the deployed ``model``. That boundary is the point of this module.

Phases:

* **commissioning** (once per run): the spacecraft flies the commissioning orbit without thrust, the
  navigation filter turns fixes into state and acceleration estimates, and batch SINDy with multi-criteria
  model selection produces the first model;
* **operations** (once per mode): the NMPC flies the deployed model along the reference. In ``adaptive``
  mode RSINDy and the update supervisor replace the model when the evidence is solid; in ``fixed`` mode the
  commissioning model stays. Both modes see the same noise realisations (same seed).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from controllers.kernel.library import CandidateLibrary, SindyModel, SpacecraftProperties, default_library
from controllers.control.nmpc import Nmpc, NmpcConfig, NmpcFallbackWarning
from controllers.identification.recursive import RecursiveSindy, RlsConfig
from controllers.identification.sindy import SelectionConfig, SelectionResult, select_model
from controllers.identification.supervisor import SupervisorConfig, UpdateSupervisor
from controllers.kernel.units import EARTH
from cosim.world.atmosphere import exponential_density, scale_height
from cosim.metrics import ModeMetrics, compute_metrics, format_table, write_metrics_json
from controllers.navigation.filter import NavigationConfig, NavigationFilter, two_body_j2_model
from controllers.kernel.frames import from_rtn, to_rtn
from controllers.kernel.orbits import circular_state
from cosim.world.plant import FmuInterfaceError, FmuPlant
from cosim.recording import Recorder, StepSignals
from cosim.world.reference import ApproachGovernor, ReferenceTrajectory, circular_reference, natural_reference
from cosim.scenario import Scenario, load_scenario
from cosim.world.sensor import GnssSensor, SensorConfig

__all__ = ["run", "RunResult", "ModeSeries", "CommissioningResult", "ProgressInfo"]

MODES = ("adaptive", "fixed")
_DENSITY_MODELS = {"exponential": 1, "harris-priester": 2}
_SHADOW_MODELS = {"cylindrical": 1, "conical": 2}
_NMPC_STATUS = {"ok": 0, "fallback": 1}


# --- results -----------------------------------------------------------------------------------------
@dataclass
class ModeSeries:
    """Per-control-node time series of one mode (SI units); row k is the state at t_k = k * dt."""

    time_s: list = field(default_factory=list)
    r_true: list = field(default_factory=list)
    v_true: list = field(default_factory=list)
    r_estimate: list = field(default_factory=list)
    v_estimate: list = field(default_factory=list)
    r_reference: list = field(default_factory=list)
    position_error_m: list = field(default_factory=list)
    position_error_rtn_m: list = field(default_factory=list)
    navigation_position_error_m: list = field(default_factory=list)
    thrust_m_s2: list = field(default_factory=list)
    delta_v_m_s: list = field(default_factory=list)
    delta_v_lower_bound_m_s: list = field(default_factory=list)
    coefficients: list = field(default_factory=list)
    nmpc_time_s: list = field(default_factory=list)
    nmpc_fallback: list = field(default_factory=list)
    model_updates: list = field(default_factory=list)  # (time_s, coefficients)

    def arrays(self) -> dict[str, np.ndarray]:
        """The series as numpy arrays (the thrust row k is applied over [t_k, t_k+1])."""
        return {k: np.asarray(v) for k, v in self.__dict__.items() if k != "model_updates"}


@dataclass(frozen=True)
class CommissioningResult:
    selection: SelectionResult
    model: SindyModel
    discovery_time_s: float
    dataset_size: int
    dataset_bytes: int


@dataclass
class RunResult:
    """What :func:`run` returns: metrics per mode, the time series, and where the files are."""

    scenario: Scenario
    metrics: dict[str, ModeMetrics]
    series: dict[str, ModeSeries]
    commissioning: CommissioningResult | None
    recording_path: Path
    metrics_path: Path
    complete: bool

    def table(self) -> str:
        return format_table(self.metrics)


@dataclass(frozen=True)
class ProgressInfo:
    mode: str
    step: int
    n_steps: int
    sim_time_s: float
    position_error_m: float
    delta_v_m_s: float
    wall_time_s: float


# --- wiring helpers ----------------------------------------------------------------------------------
def _reference_altitude_km(sc: Scenario) -> float:
    """Altitude at which the drag shape is referenced: the scenario's choice, else the operations altitude."""
    return sc.identification.reference_altitude_km or sc.orbit.altitude_km


def _library_for(sc: Scenario) -> CandidateLibrary:
    ref_alt_km = _reference_altitude_km(sc)
    h = sc.identification.scale_height_km
    return default_library(
        reference_radius=EARTH.equatorial_radius + ref_alt_km * 1e3,
        scale_height=h * 1e3 if h else scale_height(ref_alt_km),
        per_axis=sc.identification.per_axis,
    )


def _theory(sc: Scenario, library: CandidateLibrary) -> np.ndarray:
    craft = SpacecraftProperties(sc.spacecraft.ballistic_coefficient, exponential_density(_reference_altitude_km(sc)))
    return library.theoretical_coefficients(EARTH, craft)


def _plant_parameters(sc: Scenario, state: np.ndarray, *, commissioning: bool) -> dict:
    forces = sc.commissioning if commissioning else sc.plant
    return {
        "r0": [float(c) for c in state[:3]],
        "v0": [float(c) for c in state[3:6]],
        "mass0": sc.spacecraft.mass_kg,
        "drag_coefficient": sc.spacecraft.drag_coefficient,
        "drag_area": sc.spacecraft.drag_area_m2,
        "reflectivity_coefficient": sc.spacecraft.reflectivity_coefficient,
        "srp_area": sc.spacecraft.srp_area_m2,
        "isp": sc.spacecraft.isp_s,
        "gravity_degree": forces.gravity_degree,
        "gravity_order": forces.gravity_order,
        "enable_drag": forces.enable_drag,
        "enable_srp": forces.enable_srp,
        "enable_third_body": forces.enable_third_body,
        "density_model": _DENSITY_MODELS[sc.plant.density_model],
        "shadow_model": _SHADOW_MODELS[sc.plant.shadow_model],
        "epoch_jd": sc.plant.epoch_jd,
        "rtol": sc.plant.rtol,
        "atol": sc.plant.atol,
    }


def _open_plant(path: Path, parameters: Mapping, name: str, warn: Callable[[str], None]) -> FmuPlant:
    """Open a plant, setting the scenario parameters it exposes; r0 and v0 are required."""
    plant = FmuPlant(path, instance_name=name)
    try:
        known = set(plant.parameter_names)
        missing = sorted(set(parameters) - known)
        required = {"r0", "v0"} & set(missing)
        if required:
            raise FmuInterfaceError(f"plant {path} has no parameter(s) {', '.join(sorted(required))}")
        if missing:
            warn(f"plant {Path(path).name} does not expose {', '.join(missing)}; its own defaults apply")
        plant.reset(parameters={k: v for k, v in parameters.items() if k in known})
    except BaseException:
        plant.close()
        raise
    return plant


def _sensor_config(sc: Scenario) -> SensorConfig:
    s = sc.sensor
    return SensorConfig(
        fix_interval=s.interval_s,
        position_sigma=s.sigma_position_m,
        velocity_sigma=s.sigma_velocity_m_s,
        white_noise=s.sigma_position_m > 0 or s.sigma_velocity_m_s > 0,
        bias=s.bias_sigma_position_m > 0 or s.bias_sigma_velocity_m_s > 0,
        position_bias_sigma=s.bias_sigma_position_m,
        velocity_bias_sigma=s.bias_sigma_velocity_m_s,
        bias_correlation_time=s.bias_time_constant_s,
        dropout_probability=s.dropout_probability,
        scheduled_gaps=tuple((a * 3600.0, b * 3600.0) for a, b in s.gaps_h),
        outlier_probability=s.outlier_probability,
        outlier_position_magnitude=s.outlier_magnitude_m,
    )


def _navigation_config(sc: Scenario) -> NavigationConfig:
    n = sc.navigation
    return NavigationConfig(unmodelled_acceleration_sigma=n.unmodelled_acceleration_sigma_m_s2,
                            unmodelled_correlation_time=n.unmodelled_correlation_time_s)


def _nmpc_config(sc: Scenario) -> NmpcConfig:
    c = sc.control
    return NmpcConfig(
        horizon_steps=c.horizon_steps,
        step_s=c.interval_s,
        max_thrust_accel=sc.max_thrust_acceleration,
        bound=c.bound,
        effort=c.effort,
        position_tolerance_m=c.position_tolerance_m,
        velocity_tolerance_mps=c.velocity_tolerance_m_s,
        effort_weight=c.effort_weight,
        effort_axis_weights=c.effort_axis_weights,
        terminal_cost=c.terminal_cost,
        terminal_weight=c.terminal_weight,
        substeps=c.substeps,
        solver=c.solver,
        max_iter=c.max_iterations if c.solver == "sqp" else None,
        jit=c.jit,
        prediction="differential" if sc.reference.kind == "natural" else "absolute",
    )


def _field_residual(sc: Scenario, reference: ReferenceTrajectory,
                    nav_model: SindyModel) -> Callable[[float], np.ndarray] | None:
    """What the filter's force model misses of the gravity field along the natural reference, a(t) [m/s^2].

    A natural reference presupposes a known gravity field: it is propagated in it. The filter flies a
    two-body + J2 model; the rest of the field (degree 8 and the Sun and Moon in vleo-sso, up to 1e-4 m/s^2)
    would otherwise go to its empirical accelerations, whose noise then sets the velocity error. Along the
    reference it is known, and within kilometres of it it changes by less than 1e-6 m/s^2, so the loop feeds
    it to the filter as a known acceleration, like the thrust. It is natural acceleration, but not one the
    library can represent, so it is not part of what identification sees (a_natural).
    """
    if reference.acceleration is None or not sc.navigation.reference_gravity:
        return None
    residual = reference.acceleration - nav_model.predict_si(reference.states)
    times = reference.step_s * np.arange(len(reference))
    return lambda t: np.array([np.interp(t, times, residual[:, i]) for i in range(3)])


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


def _actuator(u: np.ndarray, sc: Scenario) -> np.ndarray:
    """What the thruster delivers: below half the minimum thrust nothing, else at least the minimum."""
    a_min = sc.spacecraft.min_thrust_n / sc.spacecraft.mass_kg
    if a_min <= 0.0:
        return u
    norm = float(np.linalg.norm(u))
    if norm < 0.5 * a_min:
        return np.zeros(3)
    return u if norm >= a_min else u * (a_min / norm)


class _Progress:
    def __init__(self, enabled: bool, callback: Callable[[ProgressInfo], None] | None):
        self.enabled = enabled
        self.callback = callback
        self.t0 = time.perf_counter()

    def say(self, text: str) -> None:
        if self.enabled:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=sys.stderr, flush=True)

    def step(self, info: ProgressInfo) -> None:
        if self.callback is not None:
            self.callback(info)
        every = max(1, info.n_steps // 20)
        if self.enabled and (info.step % every == 0 or info.step == info.n_steps):
            self.say(
                f"{info.mode:8s} {100 * info.step / info.n_steps:5.1f} %  t = {info.sim_time_s / 3600:6.2f} h  "
                f"|r - r_ref| = {info.position_error_m:9.3f} m  delta-v = {info.delta_v_m_s:7.3f} m/s"
            )


# --- commissioning -----------------------------------------------------------------------------------
def _commission(sc: Scenario, plant_path: Path, library: CandidateLibrary, theory: np.ndarray,
                progress: _Progress, warn: Callable[[str], None]) -> CommissioningResult:
    """Fly the commissioning orbit without thrust, estimate, and select the first model."""
    c = sc.commissioning
    x0 = circular_state(c.altitude_km * 1e3, c.inclination_deg, j2_corrected=c.circular_speed == "j2")
    sensor = GnssSensor(dataclasses.replace(_sensor_config(sc), fix_interval=c.sample_interval_s), seed=sc.scenario.seed)
    nav = NavigationFilter(_navigation_config(sc),
                           force_model=two_body_j2_model(library, include_j2=c.gravity_degree >= 2))
    n, zero = c.samples, np.zeros(3)
    states = np.empty((n, 6))
    accelerations = np.empty((n, 3))
    progress.say(f"commissioning: {n} samples every {c.sample_interval_s:g} s at {c.altitude_km:g} km")
    with _open_plant(plant_path, _plant_parameters(sc, x0, commissioning=True), "commissioning", warn) as plant:
        truth = plant.outputs()
        nav.step(sensor.measure(truth.time, truth.r, truth.v), zero)
        for i in range(c.warmup_samples + n):
            truth = plant.step(c.sample_interval_s, zero)
            estimate = nav.step(sensor.measure(truth.time, truth.r, truth.v), zero)
            j = i - c.warmup_samples
            if j >= 0:
                states[j] = estimate.x
                accelerations[j] = estimate.a_natural
    idc = sc.identification
    t0 = time.perf_counter()
    selection = select_model(
        library,
        states,
        accelerations,
        SelectionConfig(
            error_tolerance=idc.error_tolerance,
            absolute_error_tolerance=idc.absolute_error_tolerance_m_s2,
            condition_bound=idc.max_condition_number,
            holdout_fraction=idc.held_out_fraction,
        ),
        theory=theory,
    )
    discovery_time = time.perf_counter() - t0
    model = selection.model
    progress.say(f"model discovery: {discovery_time * 1e3:.1f} ms over {len(selection.candidates)} candidates\n"
                 f"{model}")
    return CommissioningResult(selection, model, discovery_time, n, states.nbytes + accelerations.nbytes)


# --- operations --------------------------------------------------------------------------------------
def _make_supervisor(sc: Scenario, model0: SindyModel) -> UpdateSupervisor:
    a = sc.adaptation
    # Prior 1-sigma of each estimated coefficient (canonical): a few times its expected magnitude at VLEO.
    prior_sigma = {"gravity": 1e-2, "j2": 1e-2, "drag": 1e-4}
    prior_sigma = {k: v for k, v in prior_sigma.items() if k in model0.library.term_names}
    rsindy = RecursiveSindy.from_prior_sigma(
        model0, prior_sigma, RlsConfig(forgetting_factor=a.forgetting_factor, measurement_sigma=a.acceleration_sigma_m_s2)
    )
    samples = lambda seconds: max(2, int(round(seconds / sc.sensor.interval_s)))  # noqa: E731
    config = SupervisorConfig(
        activation_distance=a.activation_distance_m,
        stability_window=samples(a.stability_window_s),
        comparison_window=samples(a.stability_window_s),
        prediction_gap_threshold=a.gap_threshold,
        stability_tolerance=a.stability_tolerance,
        patience=a.patience_s,
        # The differential NMPC predicts the deviation from the natural reference, which only the
        # non-gravitational terms drive: judge candidates on those (see SupervisorConfig.assessed_terms).
        assessed_terms=None if sc.reference.kind != "natural" else tuple(
            t.name for t in model0.library.terms if not t.gravitational),
    )
    return UpdateSupervisor(config, rsindy)


def _operate(mode: str, sc: Scenario, plant_path: Path, library: CandidateLibrary, model0: SindyModel,
             nmpc: Nmpc, reference: ReferenceTrajectory, recorder: Recorder | None, series: ModeSeries,
             progress: _Progress, warn: Callable[[str], None]) -> int:
    """Fly one mode of the operations phase; fills ``series`` as it goes. Returns the accepted updates."""
    dt = sc.control.interval_s
    substeps = int(round(dt / sc.sensor.interval_s))
    h = dt / substeps
    n_steps = int(round(sc.scenario.duration_h * 3600.0 / dt))
    horizon = sc.control.horizon_steps
    zero = np.zeros(3)

    def event(step: int, t: float, kind: str, message: str, level: str = "INFO") -> None:
        if recorder is not None:
            recorder.log_event(mode, step, t, kind, message, level)

    x_true0 = _offset_state(reference.at(0), sc.orbit.initial_offset_rtn_m, sc.orbit.initial_velocity_offset_rtn_m_s)
    governor = ApproachGovernor(sc.orbit.initial_offset_rtn_m[1], sc.orbit.approach_h * 3600.0
                                if sc.orbit.shaped_approach else 0.0)
    sensor = GnssSensor(_sensor_config(sc), seed=sc.scenario.seed + 1)
    # "fixed": two-body + J2, or two-body alone in a point-mass world (the plant's field sets the physics the
    # navigation designer assumes, not its coefficients).
    nav_model = (two_body_j2_model(library, include_j2=sc.plant.gravity_degree >= 2)
                 if sc.navigation.force_model == "fixed" else model0)
    nav = NavigationFilter(_navigation_config(sc), force_model=nav_model)
    field_residual = _field_residual(sc, reference, nav_model)
    supervisor = _make_supervisor(sc, model0) if mode == "adaptive" else None
    deployed = model0
    nmpc.reset()
    accepted = 0
    gap = math.nan

    with _open_plant(plant_path, _plant_parameters(sc, x_true0, commissioning=False), f"plant-{mode}", warn) as plant, \
            warnings.catch_warnings():
        # Each fallback is recorded as an event below and counted in the metrics; one warning per step would
        # bury the progress lines.
        warnings.simplefilter("ignore", NmpcFallbackWarning)
        # ---- truth: only the sensor, the metrics and the recorder read it -----------------------------
        truth = plant.outputs()
        estimate = nav.step(sensor.measure(truth.time, truth.r, truth.v), zero)
        lower_bound = 0.0
        a_ng_prev = float(np.linalg.norm(truth.a_drag + truth.a_srp))
        for k in range(n_steps + 1):
            t = k * dt
            x_ref = reference.at(k)
            # ---- control: from the estimate and the deployed model only ------------------------------
            solution, u = None, zero
            if k < n_steps and estimate.initialized:
                solution = nmpc.solve(t, estimate.x, governor.window(reference, k, horizon), deployed)
                if solution.fallback:
                    event(k, t, "nmpc_fallback", f"NMPC fallback at t = {t:.0f} s: {solution.status}", "WARN")
                u = _actuator(solution.u_si, sc)
            elif k < n_steps:
                event(k, t, "no_estimate", "navigation not initialised: thrust off for this step", "WARN")
            # ---- metrics and recording at node k (truth allowed here) --------------------------------
            error = truth.r - x_ref[:3]
            error_rtn = to_rtn(error, x_ref[:3], x_ref[3:])
            nav_error = float(np.linalg.norm(estimate.x[:3] - truth.r))
            series.time_s.append(t)
            series.r_true.append(truth.r)
            series.v_true.append(truth.v)
            series.r_estimate.append(estimate.x[:3])
            series.v_estimate.append(estimate.x[3:])
            series.r_reference.append(x_ref[:3])
            series.position_error_m.append(float(np.linalg.norm(error)))
            series.position_error_rtn_m.append(error_rtn)
            series.navigation_position_error_m.append(nav_error)
            series.thrust_m_s2.append(u)
            series.delta_v_m_s.append(float(truth.delta_v))
            series.delta_v_lower_bound_m_s.append(lower_bound)
            series.coefficients.append(deployed.coefficients)
            if solution is not None:
                series.nmpc_time_s.append(solution.solve_time_s)
                series.nmpc_fallback.append(solution.fallback)
            if recorder is not None:
                recorder.log_step(mode, k, t, StepSignals(
                    r_true=truth.r, v_true=truth.v,
                    r_estimate=estimate.x[:3], v_estimate=estimate.x[3:],
                    r_reference=x_ref[:3], v_reference=x_ref[3:],
                    position_error_rtn=error_rtn,
                    navigation_position_error=nav_error,
                    navigation_velocity_error=float(np.linalg.norm(estimate.x[3:] - truth.v)),
                    thrust_rtn=to_rtn(u, x_ref[:3], x_ref[3:]),
                    delta_v=float(truth.delta_v),
                    delta_v_lower_bound=lower_bound,
                    coefficients=deployed.coefficients,
                    candidate_coefficients=None if supervisor is None or not supervisor.active
                    else supervisor.rsindy.coefficients,
                    covariance_trace=math.nan if supervisor is None else supervisor.rsindy.covariance_trace,
                    prediction_gap=gap,
                    prediction_gap_threshold=math.nan if supervisor is None else supervisor.prediction_gap_threshold,
                    nmpc_solve_time=math.nan if solution is None else solution.solve_time_s,
                    nmpc_status=0 if solution is None or not solution.fallback else 1,
                    nmpc_plan=None if solution is None else solution.plan_x_si[:, :3],
                ))
            progress.step(ProgressInfo(mode, k, n_steps, t, series.position_error_m[-1], float(truth.delta_v),
                                       time.perf_counter() - progress.t0))
            if k == n_steps:
                break
            distance = float(np.linalg.norm(estimate.x[:3] - x_ref[:3]))
            # ---- plant -> sensor -> navigation -> identification, at the sensor rate -----------------
            for j in range(substeps):
                truth = plant.step(h, u, density_scale=sc.density_scale_at(t + j * h))
                a_ng = float(np.linalg.norm(truth.a_drag + truth.a_srp))
                lower_bound += 0.5 * h * (a_ng_prev + a_ng)
                a_ng_prev = a_ng
                known = u if field_residual is None else u + field_residual(t + (j + 0.5) * h)
                estimate = nav.step(sensor.measure(truth.time, truth.r, truth.v), known)
                for ev in estimate.events:
                    level = "WARN" if ev.kind in ("outlier_rejected", "divergence_reset", "covariance_repaired") else "INFO"
                    event(k, ev.time_s, f"navigation_{ev.kind}", ev.message, level)
                if supervisor is None or not estimate.initialized:
                    continue
                decision = supervisor.step(estimate.t, estimate.x, estimate.a_natural, distance, deployed)
                gap = decision.prediction_gap
                for ev in decision.events:
                    event(k, ev.time_s, f"supervisor_{ev.kind}", ev.message)
                if decision.new_model is not None:
                    deployed = decision.new_model
                    accepted += 1
                    series.model_updates.append((estimate.t, deployed.coefficients))
                    event(k, estimate.t, "model_update", f"model update #{accepted} deployed:\n{deployed}")
                    if sc.navigation.force_model == "deployed":
                        nav.set_force_model(deployed, estimate.t)
                        field_residual = _field_residual(sc, reference, deployed)
    return accepted


# --- the run -----------------------------------------------------------------------------------------
def _mode_metrics(mode: str, sc: Scenario, series: ModeSeries, commissioning: CommissioningResult | None,
                  library: CandidateLibrary, complete: bool, wall: float, accepted: int) -> ModeMetrics:
    a = series.arrays()
    coefficients = a["coefficients"][-1] if len(series.coefficients) else np.full(library.n_coefficients, np.nan)
    return compute_metrics(
        mode,
        complete=complete,
        time_s=a["time_s"],
        position_error_m=a["position_error_m"],
        navigation_position_error_m=a["navigation_position_error_m"],
        delta_v_m_s=a["delta_v_m_s"],
        delta_v_lower_bound_m_s=a["delta_v_lower_bound_m_s"],
        nmpc_time_s=a["nmpc_time_s"],
        nmpc_failures=int(np.sum(a["nmpc_fallback"])) if len(series.nmpc_fallback) else 0,
        approach_s=sc.orbit.approach_h * 3600.0,
        discovery_time_s=commissioning.discovery_time_s if commissioning else math.nan,
        dataset_size=commissioning.dataset_size if commissioning else 0,
        dataset_bytes=commissioning.dataset_bytes if commissioning else 0,
        wall_time_s=wall,
        accepted_updates=accepted,
        final_coefficients=dict(zip(library.coefficient_names, coefficients)),
    )


def run(
    scenario: str | Path | Scenario = "vleo-250km",
    *,
    mode: str = "both",
    plant: str | Path | None = None,
    seed: int | None = None,
    duration_h: float | None = None,
    out_dir: str | Path = "recordings",
    progress: bool = True,
    callback: Callable[[ProgressInfo], None] | None = None,
    record: bool = True,
) -> RunResult:
    """Run a scenario: commissioning once, then the operations phase in each mode.

    Args:
        scenario: a shipped scenario name, a TOML path, or a :class:`Scenario`.
        mode: ``adaptive``, ``fixed`` or ``both``.
        plant: a plant FMU (any FMU with the required variables); default: the built-in FMI 3.0 truth FMU.
        seed, duration_h: overrides of the scenario's seed and operations duration [h].
        out_dir: where ``<scenario>-<mode>-seed<N>/recording.rrd`` and ``metrics.json`` are written.
        progress: print progress lines to stderr.
        callback: called with a :class:`ProgressInfo` after every control step (notebooks, tests).
        record: write the Rerun recording.

    On an exception or Ctrl-C the recording is flushed and closed, partial metrics (``"complete": false``)
    are written, and the exception propagates with a note naming both files.
    """
    from fmu.build import build_fmu

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.with_overrides(duration_h=duration_h, seed=seed)
    if mode not in (*MODES, "both"):
        raise ValueError(f"mode must be 'adaptive', 'fixed' or 'both', got {mode!r}")
    modes = MODES if mode == "both" else (mode,)
    reporter = _Progress(progress, callback)
    plant_path = Path(plant).resolve() if plant is not None else build_fmu(fmi_version=3)
    FmuPlant(plant_path, instance_name="interface-check").close()  # refuses an incomplete FMU up front

    library = _library_for(sc)
    theory = _theory(sc, library)
    run_dir = Path(out_dir) / f"{sc.name}-{mode}-seed{sc.scenario.seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    rrd_path, metrics_path = run_dir / "recording.rrd", run_dir / "metrics.json"
    for stale in (rrd_path, metrics_path):
        stale.unlink(missing_ok=True)

    def warn(message: str) -> None:
        reporter.say(f"warning: {message}")

    recorder = (Recorder(rrd_path, modes=modes, coefficient_names=library.coefficient_names,
                         theoretical_coefficients=theory) if record else None)
    series = {m: ModeSeries() for m in modes}
    accepted = dict.fromkeys(modes, 0)
    wall = dict.fromkeys(modes, 0.0)
    commissioning: CommissioningResult | None = None
    finished: set[str] = set()
    try:
        if recorder is not None:
            recorder.log_scenario(_describe(sc, plant_path))
        commissioning = _commission(sc, plant_path, library, theory, reporter, warn)
        if recorder is not None:
            recorder.log_scenario(_describe(sc, plant_path) + "\n\n## Commissioning model selection\n\n```\n"
                                  + commissioning.selection.table() + "\n```\n")
        # The J2-balanced speed only where the plant's field has J2 (in a point-mass field it would make the
        # reference 20 km eccentric).
        x_ref0 = circular_state(sc.orbit.altitude_km * 1e3, sc.orbit.inclination_deg, sc.orbit.raan_deg,
                                sc.orbit.argument_of_latitude_deg, j2_corrected=sc.plant.gravity_degree >= 2)
        n_nodes = int(round(sc.scenario.duration_h * 3600.0 / sc.control.interval_s)) + sc.control.horizon_steps + 1
        if sc.reference.kind == "natural":
            ref_params = _plant_parameters(sc, x_ref0, commissioning=False)
            reference = natural_reference(plant_path, x_ref0, sc.control.interval_s, n_nodes, ref_params)
        else:
            reference = circular_reference(x_ref0, sc.control.interval_s, n_nodes)
        nmpc = Nmpc(library, _nmpc_config(sc))
        for m in modes:
            t0 = time.perf_counter()
            try:
                accepted[m] = _operate(m, sc, plant_path, library, commissioning.model, nmpc, reference,
                                       recorder, series[m], reporter, warn)
            finally:
                wall[m] = time.perf_counter() - t0
            finished.add(m)
    except BaseException as exc:
        metrics = {m: _mode_metrics(m, sc, series[m], commissioning, library, False, wall[m], accepted[m])
                   for m in modes if series[m].time_s}
        write_metrics_json(metrics_path, metrics, _run_info(sc, plant_path, complete=False, error=repr(exc)))
        if recorder is not None:
            recorder.close(error=exc)
        exc.add_note(f"partial metrics: {metrics_path}" + (f"; recording: {rrd_path}" if record else ""))
        raise
    if recorder is not None:
        recorder.close()
    metrics = {m: _mode_metrics(m, sc, series[m], commissioning, library, True, wall[m], accepted[m]) for m in modes}
    write_metrics_json(metrics_path, metrics, _run_info(sc, plant_path, complete=True))
    return RunResult(sc, metrics, series, commissioning, rrd_path, metrics_path, complete=True)


def _run_info(sc: Scenario, plant_path: Path, *, complete: bool, error: str | None = None) -> dict:
    info = {"scenario": sc.name, "source": sc.source, "seed": sc.scenario.seed, "plant": str(plant_path),
            "duration_h": sc.scenario.duration_h, "complete": complete}
    if error:
        info["error"] = error
    return info


def _describe(sc: Scenario, plant_path: Path) -> str:
    return (f"# {sc.name}\n\n{sc.scenario.description}\n\n"
            f"* plant: `{plant_path.name}`\n* operations: {sc.orbit.altitude_km:g} km, "
            f"{sc.orbit.inclination_deg:g} deg, {sc.scenario.duration_h:g} h, reference `{sc.reference.kind}`\n"
            f"* spacecraft: {sc.spacecraft.mass_kg:g} kg, Cd A/m = {sc.spacecraft.ballistic_coefficient:.4g} m^2/kg, "
            f"thrust <= {sc.spacecraft.max_thrust_n * 1e3:g} mN\n"
            f"* sensor: sigma_r = {sc.sensor.sigma_position_m:g} m, sigma_v = {sc.sensor.sigma_velocity_m_s:g} m/s "
            f"every {sc.sensor.interval_s:g} s\n* seed: {sc.scenario.seed}")
