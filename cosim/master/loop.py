"""The co-simulation master: a dynamics process that steps the world and hands fixes to the flight software.

Data flows one way::

    plant FMU --truth--> sensor --fix--> flight software (controllers.flight) --thrust--> plant FMU
        |                                                                     |
        +--------------- truth, and the flight software's telemetry ----------+--> step record --> listeners

The truth leaves the plant only toward the sensor and the step record (for the metrics and the recorder).
Everything the flight software decides (navigation, identification, model deployment, guidance, control,
their schedule and the flows between them) happens behind :class:`controllers.flight.FlightSoftware`; this
module steps the plant, feeds the sensor's output to the flight software, applies the thrust it returns, and
tells the listeners. What is built from the scenario comes from :mod:`cosim.master.assembly`.

Phases:

* **commissioning** (once per run, shared by the modes): the spacecraft flies the commissioning orbit without
  thrust and the commissioning software (:class:`controllers.flight.Commissioning`) selects the first model;
* **operations** (once per mode, the modes in parallel processes where there are cores): each mode's flight
  software keeps station along the reference. Both modes see the same noise realisations (same seed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers.flight import (
    FLIGHT_MODES,
    Commissioning,
    CommissioningFailed,
    CommissioningResult,
    FlightEvent,
    FlightSoftware,
)
from cosim.master.assembly import Mission, open_plant
from cosim.master.bound import energy_bound
from cosim.master.feasibility import CommissioningError
from cosim.master.step import RunEvent, StepListener, step_record
from cosim.world.plant import FmuPlant
from cosim.world.reference import ReferenceTrajectory, interpolate_nodes
from cosim.world.truth_atmosphere import truth_atmosphere

__all__ = ["commission", "CommissioningResult", "CommissioningError", "Operations", "MODES", "MODE_GROUPS"]

MODES = FLIGHT_MODES
#: ``--mode both``: the thesis's comparison; ``--mode all``: with the ablation, what learning adds.
MODE_GROUPS = {"both": ("adaptive", "fixed"), "all": FLIGHT_MODES}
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


# --- commissioning -----------------------------------------------------------------------------------
def commission(
    mission: Mission, say: Callable[[str], None], progress: Callable[[int, int], None] | None = None
) -> CommissioningResult:
    """Fly the commissioning orbit without thrust; the commissioning software selects the first model.

    ``progress(done, total)`` is called at every fifth of the navigation samples (the console's ETA).
    """
    c = mission.scenario.commissioning
    world = mission.commissioning_world()
    software = Commissioning(mission.commissioning_config())
    software.start(world.prior)
    zero = np.zeros(3)
    total = software.total_fixes
    every = total // 5 + 1
    say(
        f"commissioning: {c.samples} samples every {c.sample_interval_s:g} s at "
        + (f"r = {c.radius_km:g} km" if c.radius_km is not None else f"{c.altitude_km:g} km")
        + (" (identification on the smoothed estimates)" if software.config.smoothed else "")
    )
    with open_plant(mission.plant_path, world.plant_parameters, "commissioning", say) as plant:
        software.receive(world.sensor.observe(plant.outputs()))
        for i in range(total):
            software.receive(world.sensor.observe(plant.step(c.sample_interval_s, zero)))
            if progress is not None and (i + 1) % every == 0:
                progress(i + 1, total)
    try:
        result = software.identify()
    except CommissioningFailed as exc:
        raise CommissioningError(str(exc)) from None
    say(
        f"model discovery: {result.discovery_time_s * 1e3:.1f} ms over {len(result.selection.candidates)} "
        f"candidates\n{result.model}"
    )
    return result


# --- operations --------------------------------------------------------------------------------------
@dataclass
class Operations:
    """What every mode of the operations phase shares: built once, before the modes start."""

    mission: Mission
    model0: object  # the commissioning model (controllers.kernel.library.SindyModel)
    reference: ReferenceTrajectory
    nmpc: object  # the NMPC, compiled once per run (controllers.control.nmpc.Nmpc)
    say: Callable[[str], None] = print

    def fly(self, mode: str, listener: StepListener) -> None:
        """Fly one mode; every step's record and every event go to ``listener``."""
        world = self.mission.mode_world(self.reference)
        model0 = self.mission.operations_prior(self.model0)  # type: ignore[arg-type]
        software = FlightSoftware(self.mission.flight_config(mode), model0, self.reference, self.nmpc)  # type: ignore[arg-type]
        software.start(world.prior)
        with open_plant(self.mission.plant_path, world.plant_parameters, f"plant-{mode}", self.say) as plant:
            _Dynamics(self, mode, world.sensor, software, plant, listener).run()


class _Dynamics:
    """One mode's dynamics process: at each control node the flight software's thrust, then the plant and the
    sensor at the sensor rate, every fix handed over; the record of each node to the listener."""

    def __init__(self, ops: Operations, mode: str, sensor, software: FlightSoftware, plant: FmuPlant, listener):
        self.ops, self.mode, self.sensor, self.software, self.plant, self.listener = (
            ops,
            mode,
            sensor,
            software,
            plant,
            listener,
        )
        sc = ops.mission.scenario
        self.dt = sc.control.interval_s
        self.substeps = round(self.dt / sc.sensor.interval_s)
        self.floor = 0.0  # int |a_drag + a_srp| dt (or the hovering point's), the floor [m/s]
        self.work = 0.0  # W = int v . a_natural dt, the natural forces' work [m^2/s^2] (cosim.master.bound)
        self.thrust_work = 0.0  # int v . u dt = sum_k u_k . (r_k+1 - r_k), exact for u held over each step
        self.speed_max = 0.0
        self.atmosphere = truth_atmosphere(sc)  # the world's: the plant's density multiplier per step

    def run(self) -> None:
        n_steps, software, reference = self.ops.mission.n_steps, self.software, self.ops.reference
        truth = self.plant.outputs()
        software.receive(self.sensor.observe(truth))
        self.a_ng_prev = self.bound_integrand(truth, 0.0)
        self.ke0 = 0.5 * float(np.dot(truth.v, truth.v))
        self.speed_max = float(np.linalg.norm(truth.v))
        for k in range(n_steps + 1):
            u = software.command(k) if k < n_steps else np.zeros(3)
            self.tell_events(software.drain_events())
            self.listener.on_step(
                self.mode,
                step_record(
                    k,
                    k * self.dt,
                    truth,
                    software.telemetry(k),
                    reference.at(k),
                    delta_v_floor=self.floor,
                    orbital_work=self.work,
                    delta_v_lower_bound=energy_bound(
                        self.ke0, 0.5 * float(np.dot(truth.v, truth.v)), self.work, self.speed_max
                    ),
                ),
            )
            if k == n_steps:
                break
            truth = self.between_nodes(k, u)

    def between_nodes(self, k: int, u: np.ndarray):
        """The plant and the sensor at the sensor rate over one control step, each fix handed over."""
        software = self.software
        t, h = k * self.dt, self.dt / self.substeps
        truth = self.plant.outputs()
        r_start = truth.r.copy()
        for j in range(self.substeps):
            scale = self.atmosphere.density_scale(t + j * h, h, truth) if self.plant.has_density_scale else None
            if scale is not None:
                self.rescale_integrands(truth, scale, t + j * h)
            truth = self.plant.step(h, u, density_scale=scale)
            a_ng = self.bound_integrand(truth, t + (j + 1) * h)
            self.floor += 0.5 * h * (self.a_ng_prev + a_ng)  # trapezoidal integral of the floor's integrand
            self.a_ng_prev = a_ng
            self.speed_max = max(self.speed_max, float(np.linalg.norm(truth.v)))
            software.receive(self.sensor.observe(truth))
            self.tell_events(software.drain_events())
        # The thrust's work over the step is exact: u is held, so int v . u dt = u . int v dt = u . (r_end - r_start).
        # W then follows from the energy identity, KE(t) - KE(0) = W + int v . u dt, with no quadrature (the
        # trapezoid of v . a_natural at 10 s left the bound 1.6e-6 m/s above the delta-v of 25 of 100 dispersions
        # runs).
        self.thrust_work += float(np.dot(u, truth.r - r_start))
        self.work = 0.5 * float(np.dot(truth.v, truth.v)) - self.ke0 - self.thrust_work
        return truth

    def rescale_integrands(self, truth, scale: float, t: float) -> None:
        """Start the floor's trapezoid from the right-hand limit when the density changes.

        The outputs at the substep's start were computed with the previous multiplier; over the substep the
        plant flies the new one, and drag is linear in the density, so the integrand's right-hand value at
        that node is the one with a_drag scaled by new / old. (The bound's W was a trapezoid too, and a
        space-weather step from t = 0 left it 1.2e-4 m/s above the delta-v at x1.58; it needs no quadrature
        now, see :meth:`between_nodes`.)"""
        old = self.plant.density_scale
        if old is None or scale == old or not old > 0.0:
            return
        a_natural = truth.a_natural + (scale / old - 1.0) * truth.a_drag
        self.a_ng_prev = self.bound_integrand(truth, t, a_natural)

    def bound_integrand(self, truth, t: float, a_natural: np.ndarray | None = None) -> float:
        """The floor's integrand, the thrust the reference needs once on it, |a| [m/s^2], from the plant's
        outputs: on a natural reference what is not gravity, |a_drag + a_srp|; on a hovering one the body-fixed point's
        acceleration minus the natural acceleration, |a_kin(t) - a_natural| (at the flown position, within
        metres of the point: the field changes by ~1e-7 of itself there). ``a_natural``: a rescaled natural
        acceleration in place of the outputs' (:meth:`rescale_integrands`)."""
        reference = self.ops.reference
        if reference.kind != "hovering" or reference.acceleration is None:
            if a_natural is None:
                return float(np.linalg.norm(truth.a_drag + truth.a_srp))
            # the rescaled drag: a_natural less what it does not rescale (gravity, third bodies)
            return float(np.linalg.norm(truth.a_drag + (a_natural - truth.a_natural) + truth.a_srp))
        a_kin = interpolate_nodes(reference.acceleration, reference.step_s, t)
        return float(np.linalg.norm(a_kin - (truth.a_natural if a_natural is None else a_natural)))

    def tell_events(self, events: list[FlightEvent]) -> None:
        for ev in events:
            level = "WARN" if ev.kind in _WARN_KINDS else "INFO"
            self.listener.on_event(
                RunEvent(
                    self.mode,
                    ev.step,
                    ev.time_s,
                    ev.kind,
                    ev.message,
                    level,
                    values=ev.values,
                    coefficients=ev.coefficients,
                )
            )
