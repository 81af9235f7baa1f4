"""Guidance: what the NMPC tracks (a planned transfer, then the station) and how much it may spend on noise.

One :class:`Guidance` per mode, called once per control step with the navigation estimate:

* **Transfer.** At the first estimate, and again whenever the estimate is farther than
  ``replan_distance_m`` from what is being tracked (an outage, a storm, a collision-avoidance manoeuvre), it
  plans a fuel-optimal transfer to the station (:func:`controllers.guidance.transfer.plan_transfer`) and
  hands the NMPC the plan's deviation from the reference as a cost target. After the transfer the target is
  zero: station keeping. The arrival is the plan's end: within the time budget the guidance chooses the
  earliest arrival whose fuel is within a tolerance of the budget's fuel optimum (``arrival_fuel_tolerance``),
  and says when it arrives (a ``arrived`` event with the planned and the actual arrival).
* **Noise-aware effort** (see :func:`noise_effort_scale`): the NMPC's effort weight grows when the
  navigation covariance says the state is known less well than the controller's tolerances.

Everything here sees only the estimate, its covariance, the deployed model and the reference (the station,
which the flight software is given); nothing of the truth.

A time-dependent model (the time seam of :mod:`controllers.kernel.library`: a rotating body's C22, the Sun
line) is evaluated at the reference nodes' times, node k at k step_s - ``library_epoch`` seconds since the
library's epoch; a time-free (Earth) library ignores them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from controllers.guidance.transfer import TransferConfig, TransferPlan, plan_arrival, plan_transfer
from controllers.kernel.frames import rtn_basis
from controllers.kernel.library import CandidateLibrary, SindyModel
from controllers.kernel.periodic import periodic_harmonics
from controllers.kernel.relative_motion import (
    from_curvilinear,
    hcw_discrete,
    orbital_rate,
    stiffness_from_gradient,
    to_curvilinear,
)

__all__ = [
    "GuidanceConfig",
    "GuidanceCommand",
    "GuidanceEvent",
    "Guidance",
    "noise_effort_scale",
    "plan_thrust_fraction",
    "gravity_gradient_rtn",
]


def noise_effort_scale(
    covariance: np.ndarray, position_tolerance_m: float, velocity_tolerance_m_s: float, sigma_multiple: float
) -> float:
    """kappa = max(1, (k sigma_r / tol_r)^2, (k sigma_v / tol_v)^2): the NMPC's effort-weight multiplier.

    The NMPC prices an error of one tolerance like one unit of effort. A deviation of the estimate within
    k sigma of the navigation's own uncertainty cannot be told from noise, so the controller should not
    pay more to remove it than it pays for an error of one tolerance. Pricing the tracking error with the
    effective tolerance tol_eff = max(tol, k sigma) (per block, sigma the RMS per axis of the filter's
    position or velocity covariance) scales every tracking weight by (tol / tol_eff)^2; the optimiser's
    solution depends only on the ratio of tracking to effort weights, so that is the same as multiplying
    the effort weight by the largest (tol_eff / tol)^2 of the two blocks. While the navigation is better
    than the tolerances (the shipped studies at 1 m) kappa = 1 and nothing changes.
    """
    d = np.asarray(covariance, dtype=float).diagonal()
    # The traces summed in np.trace's order (the same bits), without its call overhead: this runs every step.
    sigma_r = math.sqrt(max(float(d[0] + d[1] + d[2]) / 3.0, 0.0))
    sigma_v = math.sqrt(max(float(d[3] + d[4] + d[5]) / 3.0, 0.0))
    k = float(sigma_multiple)
    scale = max(1.0, (k * sigma_r / position_tolerance_m) ** 2, (k * sigma_v / velocity_tolerance_m_s) ** 2)
    return scale if math.isfinite(scale) else 1.0


def plan_thrust_fraction(
    least: float,
    sigma_multiple: float,
    max_thrust_accel: float,
    disturbance_covariance: np.ndarray | None,
    drift_psd: float,
    duration_s: float,
    covariance: np.ndarray,
    horizon_s: float,
) -> tuple[float, float]:
    """The fraction f of the thrust bound a plan may use, and the tracking margin a_m [m/s^2] it leaves.

    The plan's thrust leaves the NMPC (1 - f) u_max to add, along the plan's thrust where it saturates. What
    the NMPC must be able to add there is what the plan does not know, at k sigma, from the navigation's own
    statements: the error of the disturbance it was given (the filter's covariance of the missed acceleration,
    ``disturbance_covariance`` (3, 3) [m^2/s^4]), plus the drift of that disturbance over the transfer (the
    filter's random-walk PSD q per axis: variance q T), plus the velocity error it must remove within its
    horizon (sigma_v / horizon). So

        a_m = k (sqrt(tr P_a + 3 q T) + sqrt(tr P_vv) / horizon),   f = 1 - a_m / u_max,

    no less than ``least`` (the configured fraction: the largest margin, for a poorly known disturbance) and
    at most 1. A fixed 20 % margin cost the plan 29 % of the fuel near the minimum transfer time (1 km radial
    in 10 h: 4.75 m/s at 80 % against 3.69 m/s at 100 %); the converged navigation asks for 7 %. With k = 0,
    or no covariance, the fraction is ``least``.
    """
    if not sigma_multiple > 0.0 or disturbance_covariance is None:
        return least, (1.0 - least) * max_thrust_accel
    p_a = np.asarray(disturbance_covariance, dtype=float)
    d = np.asarray(covariance, dtype=float).diagonal()
    variance = float(np.trace(p_a)) + 3.0 * max(drift_psd, 0.0) * max(duration_s, 0.0)
    velocity = math.sqrt(max(float(d[3] + d[4] + d[5]), 0.0))
    margin = sigma_multiple * (math.sqrt(max(variance, 0.0)) + velocity / max(horizon_s, 1e-9))
    if not math.isfinite(margin):
        return least, (1.0 - least) * max_thrust_accel
    fraction = min(1.0, max(least, 1.0 - margin / max_thrust_accel))
    return fraction, margin


@dataclass(frozen=True)
class GuidanceConfig:
    """Settings of the guidance (SI units).

    Attributes:
        transfer: the planner's settings (duration, step, thrust fraction, ...).
        plan_transfer: plan a transfer at the start and after large deviations; False tracks the reference
            from the first step (the NMPC alone).
        arrival_fuel_tolerance: the arrival is chosen (:func:`controllers.guidance.transfer.plan_arrival`): the
            earliest whose transfer, with station held to the end of the budget ``transfer.duration_s``, costs at
            most this fraction more than the fuel-optimal transfer within the budget; None: every first plan
            arrives at the budget's end.
        replan_distance_m: a new transfer is planned when the estimate is farther than this from the
            tracked target; well above the station-keeping error, well below what a storm or an outage does.
        min_replan_interval_s: at least this long between two plans.
        refine_after_s: the first plan is remade this long after it, once, with the converged navigation's
            estimate of the unmodelled acceleration (see :meth:`Guidance.command`).
        refine_chooses_arrival: the refinement chooses the arrival again within the budget (with
            ``arrival_fuel_tolerance``), from the converged navigation; False keeps the first plan's arrival
            (the assembly's choice with a deadline, ``orbit.approach_h`` a number: the approach the user set).
        settle_s: the first plan waits this long for the filter to settle (a plan from the first, noisy fix
            chases a velocity error that is not there: 0.1 m/s at sigma_r = 10 m); until then the NMPC holds
            the free relative motion of the estimate (it only cancels the modelled drag). The first plan
            still arrives at the end of the transfer time counted from the start.
        feedforward: in station keeping, hand the NMPC the thrust that cancels the deployed model's
            non-gravitational acceleration along the reference, and the along-track part of what the
            model misses (from the navigation's empirical acceleration), as its effort target (as the
            coast and the transfer do), instead of zero. The effort then prices what the feedback adds to
            the drag cancellation, not the cancellation itself, which otherwise buys a steady lag behind
            the station (the optimum of |x|^2 + rho |w|^2 with a drag to cancel), and the drag's swing the
            model misses is cancelled as it is estimated instead of after it has moved the orbit.
        margin_sigma_multiple: k of the plan's thrust margin (see :func:`plan_thrust_fraction`): each plan may
            use all of the thrust bound but k sigma of what it does not know; 0 keeps the fixed fraction
            ``transfer.thrust_fraction``, which is otherwise the least the plan may use (the largest margin).
        disturbance_drift_psd: q [m^2/s^5], the navigation's PSD per axis of the random walk of the acceleration
            its force model misses: how fast the plan's disturbance may drift from the estimate.
        coast_relaxation: on the plan's coast arcs, price the tracking error with the tolerance the tracking
            margin can remove within a horizon (:meth:`Guidance._coast_scale`).
        empirical_prediction: in station keeping, also hand the NMPC the along-track acceleration the
            deployed model misses, from the navigation's empirical acceleration, as a known disturbance of its
            prediction (``"constant"``: the latest estimate over the whole horizon; ``"off"``: none). With
            feedforward's target alone the NMPC's model predicts a drift from following that target (its
            model does not know the acceleration the target cancels), which its feedback then partly undoes.
        empirical_includes_model: the navigation's empirical acceleration carries the deployed model's
            non-gravitational acceleration too (its force model is the known field or two-body, not the
            deployed model: ``navigation.prior``), so what the deployed model misses is the empirical
            acceleration less the model's (the assembly sets it from the prior). False: the estimate is what
            the deployed model misses (the filter flies it: prior "deployed").
        periodic_forecast: in station keeping, where the navigation estimates periodic (once-per-revolution)
            empirical accelerations (``NavigationConfig.periodic_harmonics``), carry their along-track part
            along the horizon at each stage's argument of latitude, instead of holding the latest estimate,
            in what ``feedforward`` and ``empirical_prediction`` hand the NMPC.
        noise_aware: scale the NMPC's effort weight with the navigation covariance (:func:`noise_effort_scale`).
        noise_sigma_multiple: k of that rule.
        position_tolerance_m, velocity_tolerance_m_s: the NMPC's tolerances, which the rule compares with.
    """

    transfer: TransferConfig = field(default_factory=TransferConfig)
    plan_transfer: bool = True
    arrival_fuel_tolerance: float | None = None
    replan_distance_m: float = 200.0
    min_replan_interval_s: float = 5400.0
    refine_after_s: float = 1800.0
    refine_chooses_arrival: bool = True
    settle_s: float = 600.0
    feedforward: bool = False
    margin_sigma_multiple: float = 0.0
    disturbance_drift_psd: float = 0.0
    coast_relaxation: bool = False
    empirical_prediction: str = "off"
    empirical_includes_model: bool = False
    periodic_forecast: bool = False
    noise_aware: bool = True
    noise_sigma_multiple: float = 1.0
    position_tolerance_m: float = 1.0
    velocity_tolerance_m_s: float = 0.05


@dataclass(frozen=True)
class GuidanceEvent:
    t: float
    kind: str  # "transfer_planned", "transfer_stretched", "transfer_infeasible", "arrived"
    message: str
    values: dict | None = None  # a planned transfer's numbers (SI): t0_s, t_end_s, delta_v_m_s, ...


@dataclass(frozen=True)
class GuidanceCommand:
    """What the NMPC gets for one step: the target deviation (N+1, 6) [m, m/s] inertial, the thrust that flies
    it (N, 3) [m/s^2] and the acceleration the plan expects beyond the deployed model's (N, 3) [m/s^2], both in
    the reference's RTN frame (all None in station keeping), and kappa."""

    target_si: np.ndarray | None
    effort_scale: float
    events: tuple[GuidanceEvent, ...] = ()
    thrust_target_rtn: np.ndarray | None = None
    disturbance_rtn: np.ndarray | None = None


class Guidance:
    """Plans transfers and turns them into NMPC targets; see the module docstring.

    Args:
        config: the settings.
        max_thrust_accel: the thrust bound u_max [m/s^2].
        reference_states: the reference (the station) at the control nodes, (M, 6) [m, m/s].
        step_s: the control step [s] (the spacing of ``reference_states``).
        library_epoch: the time [s] of the model library's epoch (only a time-dependent library uses it).
    """

    def __init__(
        self,
        config: GuidanceConfig,
        max_thrust_accel: float,
        reference_states: np.ndarray,
        step_s: float,
        library_epoch: float = 0.0,
        reference_acceleration: np.ndarray | None = None,
    ) -> None:
        self.config = config
        # A forced reference (hovering above a rotating body) is no natural motion: the acceleration of its
        # nodes [m/s^2] (inertial), which the thrust and the model's whole field must give together.
        self.reference_acceleration = (
            None if reference_acceleration is None else np.asarray(reference_acceleration, dtype=float)
        )
        self.library_epoch = float(library_epoch)
        self.max_thrust_accel = float(max_thrust_accel)
        self.reference_states = np.asarray(reference_states, dtype=float)
        self.step_s = float(step_s)
        self.plan: TransferPlan | None = None
        self.plans: list[TransferPlan] = []  # every plan made, for the run's metrics
        self._last_plan_t = -math.inf
        self._refined = False
        self._plan_k0 = 0
        self._grid_si = np.zeros((0, 6))
        self._grid_thrust = np.zeros((0, 3))
        self._grid_disturbance = np.zeros((0, 3))
        self._coast_transitions: dict[tuple[float, int, int | None], np.ndarray] = {}
        self._margin = 0.0  # the current plan's tracking margin [m/s^2]
        self.planned_arrival_s = math.nan  # the arrival the first plan, as refined, chose [s]
        self.arrival_s = math.nan  # when the guidance first went from a transfer to station keeping [s]

    @property
    def in_transfer(self) -> bool:
        return self.plan is not None

    def command(
        self,
        k: int,
        x_estimate: np.ndarray,
        covariance: np.ndarray,
        model: SindyModel,
        horizon_steps: int,
        empirical_acceleration: np.ndarray | None = None,
        disturbance_covariance: np.ndarray | None = None,
        periodic_coefficients: np.ndarray | None = None,
    ) -> GuidanceCommand:
        """The NMPC's target and effort scale at control node k (time k step_s).

        ``empirical_acceleration`` (3,) [m/s^2], inertial, is the navigation's estimate of what the force
        model misses (the DMC states): added to the model's non-gravitational acceleration it is the
        disturbance the planner expects, so that a plan made with a drag-free model (the commissioning model
        at 900 km) still knows the drag. Once the filter has converged (``refine_after_s``) the first plan is
        remade with it. ``disturbance_covariance`` (3, 3) [m^2/s^4] is the filter's covariance of that estimate:
        with the settings' ``margin_sigma_multiple`` it sets each plan's thrust margin
        (:func:`plan_thrust_fraction`). ``periodic_coefficients`` (H, 2, 3) [m/s^2], RTN, are the navigation's
        periodic empirical accelerations (:attr:`NavigationEstimate.periodic_coefficients`), which
        ``periodic_forecast`` carries along the horizon."""
        cfg = self.config
        t = k * self.step_s
        events: list[GuidanceEvent] = []
        if self.plan is not None and t >= self.plan.t_end:
            events.append(self._arrive(t))
            self.plan = None  # arrived: station keeping from here
        coasting = cfg.plan_transfer and self._last_plan_t == -math.inf and t < cfg.settle_s
        if cfg.plan_transfer and not coasting:
            first = self._last_plan_t == -math.inf
            refine = not self._refined and self.plan is not None and t - self._last_plan_t >= cfg.refine_after_s
            if first or refine or t - self._last_plan_t >= cfg.min_replan_interval_s:
                deviation = self.deviation_from_target(k, x_estimate)
                # Still owed a transfer: an earlier attempt found none (the navigation had not settled, or
                # its empirical acceleration still held what the flown force model lacks) and the spacecraft
                # has not arrived. Without a plan the target is the free motion, so the deviation cannot say so.
                owed = self.plan is None and not math.isfinite(self.arrival_s)
                if first or refine or owed or deviation > cfg.replan_distance_m:
                    self._refined = self._refined or refine
                    if first:
                        why = "initial state"
                    elif refine:
                        why = "converged navigation"
                    elif owed:
                        why = "state (the last attempt found no transfer)"
                    else:
                        why = f"deviation {deviation:.0f} m > {cfg.replan_distance_m:.0f} m"
                    # The refinement chooses the arrival again (refine_chooses_arrival), within what is left of
                    # the budget: the first plan was made before the navigation had converged. At sigma_r = 10 m
                    # it knew no drag yet, and without drag a phasing costs more the sooner it ends, so it chose
                    # the budget's end (12 h) where, with the drag known, 2.7 h is as cheap. Otherwise it keeps
                    # the first plan's arrival. A replan after a deviation takes the full time.
                    if refine and self.plan is not None and not cfg.refine_chooses_arrival:
                        duration = self.plan.t_end - t
                    elif first or refine:  # whole planning steps within the budget: never past a deadline
                        h = cfg.transfer.plan_step_s
                        duration = max(h, math.floor((cfg.transfer.duration_s - t) / h + 1e-9) * h)
                    else:  # never ask a replan to arrive before the plan it replaces would have
                        remaining = self.plan.t_end - t if self.plan is not None else 0.0
                        duration = max(cfg.transfer.duration_s, remaining)
                    fraction, margin = plan_thrust_fraction(
                        cfg.transfer.thrust_fraction,
                        cfg.margin_sigma_multiple,
                        self.max_thrust_accel,
                        disturbance_covariance,
                        cfg.disturbance_drift_psd,
                        duration,
                        covariance,
                        horizon_steps * self.step_s,
                    )
                    events.extend(
                        self._plan(
                            k,
                            x_estimate,
                            model,
                            why,
                            empirical_acceleration,
                            duration,
                            fraction,
                            margin,
                            choose_arrival=not refine or cfg.refine_chooses_arrival,
                        )
                    )
                    # The planned arrival: the first plan's, as the refinement (or an owed plan) chose it again.
                    if (first or refine or owed) and self.plan is not None and not math.isfinite(self.arrival_s):
                        self.planned_arrival_s = self.plan.t_end
        kappa = (
            noise_effort_scale(
                covariance, cfg.position_tolerance_m, cfg.velocity_tolerance_m_s, cfg.noise_sigma_multiple
            )
            if cfg.noise_aware
            else 1.0
        )
        target = thrust = disturbance = None
        if coasting:
            target, thrust = self._coast(k, x_estimate, model, horizon_steps)
        elif self.plan is not None:
            target = self._planned(k, horizon_steps + 1, self._grid_si)
            thrust = self._planned(k, horizon_steps, self._grid_thrust)
            disturbance = self._planned(k, horizon_steps, self._grid_disturbance)
            if cfg.coast_relaxation:
                kappa = max(kappa, self._coast_scale(k, horizon_steps))
        elif self.reference_acceleration is not None and (cfg.feedforward or cfg.empirical_prediction != "off"):
            thrust, disturbance = self._hold_forced_reference(k, model, horizon_steps, empirical_acceleration)
            thrust = thrust if cfg.feedforward else None
            disturbance = disturbance if cfg.empirical_prediction != "off" else None
        elif cfg.feedforward or cfg.empirical_prediction != "off":
            window = self.reference_states[k : k + horizon_steps]
            modelled = _non_gravitational_rtn(model, window, self._times(k, len(window)))
            # The drag the model misses (the day-night density swing) is along track; the filter's radial
            # and cross-track empirical accelerations are mostly noise here, and chasing them cost fuel.
            along = np.full(len(window), self._missed(empirical_acceleration, window[0], modelled[0])[1])
            if cfg.periodic_forecast and periodic_coefficients is not None and len(window):
                along += _periodic_along_track_change(periodic_coefficients, window)
            if cfg.feedforward:
                thrust = np.zeros((horizon_steps, 3))
                thrust[: len(window)] = -modelled
                thrust[: len(window), 1] -= along
            if cfg.empirical_prediction == "constant":
                disturbance = np.zeros((horizon_steps, 3))
                disturbance[: len(window), 1] = along
                disturbance[len(window) :, 1] = along[-1] if len(window) else 0.0
        return GuidanceCommand(target, kappa, tuple(events), thrust, disturbance)

    def _arrive(self, t: float) -> GuidanceEvent:
        """The end of a transfer: station keeping from here. The first is the run's arrival."""
        assert self.plan is not None
        first = not math.isfinite(self.arrival_s)
        if first:
            self.arrival_s = t
        return GuidanceEvent(
            t,
            "arrived",
            f"{'arrived' if first else 'back'} on station at {t / 3600.0:.2f} h (the planned arrival "
            f"{self.planned_arrival_s / 3600.0:.2f} h): station keeping from here",
            values={
                "arrival_s": t,
                "planned_arrival_s": self.planned_arrival_s,
                "first": first,
                "transfers": len(self.plans),
            },
        )

    def _hold_forced_reference(
        self, k: int, model: SindyModel, horizon_steps: int, empirical: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The thrust that holds a forced reference, and the disturbance the model misses, (N, 3) RTN [m/s^2].

        u_ff = a_ref - f_model(x_ref) - d: the reference's own acceleration less what the model's whole field
        gives there, less d, the navigation's estimate of what the model misses (every axis: about a small
        body it is gravity, not drag). Given to the NMPC as its effort target and d as its known disturbance,
        the prediction is offset-free (Pannocchia & Rawlings 2003) and the effort is priced on the departure
        from that thrust, so the NMPC does not sag toward less thrust at the cost of position error."""
        if self.reference_acceleration is None:
            raise ValueError("a forced reference needs its acceleration (Guidance(reference_acceleration=...))")
        window = self.reference_states[k : k + horizon_steps]
        times = self._times(k, len(window))
        basis = rtn_basis(window[:, :3], window[:, 3:])
        a_model = model.predict_si(window, times)  # a time-free library ignores the times
        required = np.einsum("kij,kj->ki", basis, self.reference_acceleration[k : k + len(window)] - a_model)
        missed = np.zeros(3)
        # The filter's empirical acceleration is what the deployed model misses only when the filter flies it
        # (navigation.prior = "deployed"); against another force model it is not, and d stays zero.
        if not self.config.empirical_includes_model and empirical is not None and np.isfinite(empirical).all():
            missed = basis[0] @ np.asarray(empirical, dtype=float)
        thrust = np.zeros((horizon_steps, 3))
        thrust[: len(window)] = required - missed
        disturbance = np.tile(missed, (horizon_steps, 1))
        return thrust, disturbance

    def _coast(
        self, k: int, x_estimate: np.ndarray, model: SindyModel, horizon_steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Target and thrust of the free relative motion from the estimate (HCW, the modelled drag cancelled)."""
        window = self.reference_states[k : k + horizon_steps + 1]
        times = self._times(k, len(window))
        ref = window[0]
        s0 = to_curvilinear(np.asarray(x_estimate, dtype=float) - ref, ref)[0]
        n = float(orbital_rate(ref[None, :])[0])
        # A time-dependent field's mean gradient over the window moves with the window: one per node then.
        key = (round(n, 12), horizon_steps, k if model.library.time_dependent else None)
        if key not in self._coast_transitions:
            gradient = gravity_gradient_rtn(model.library, model.coefficients, window, times)
            stiffness = stiffness_from_gradient(gradient)
            phi, _ = hcw_discrete(n, self.step_s, stiffness=stiffness)
            powers = [np.eye(6)]
            for _ in range(horizon_steps):
                powers.append(phi @ powers[-1])
            self._coast_transitions[key] = np.array(powers)
        states = self._coast_transitions[key] @ s0
        thrust = np.tile(-_non_gravitational_rtn(model, ref[None, :], times[:1])[0], (horizon_steps, 1))
        return from_curvilinear(states, window), thrust

    def _coast_scale(self, k: int, horizon_steps: int) -> float:
        """The effort-weight multiplier on a coast arc of the plan (no planned thrust over the horizon), else 1.

        On a coast arc every correction costs its full size (there is no thrust to add it to, where it would
        cost only its component along that thrust), so the NMPC's answers to the noise and to the plan's small
        model errors, 6-9e-6 m/s^2 at the 1 m tolerance, made most of the [300, 0, 200] m approach's excess
        over its bound. The arc does not need 1 m: it needs the deviation kept within what the tracking margin
        a_m can still remove within one horizon tau when the burn comes, a_m tau^2 / 2 (11 m at a_m = 1.5e-5
        m/s^2 and 20 minutes). Pricing the error with that tolerance is multiplying the effort weight by
        (tol_coast / tol_r)^2, as in :func:`noise_effort_scale`."""
        # The deviation is removed in the horizon before the burn, still on the arc: the arc must last this
        # horizon and one more (and not end the plan), else the burn starts with it, and a saturated burn's
        # margin is for the model error.
        ahead = self._planned(k, 2 * horizon_steps, self._grid_thrust)
        if (
            k - self._plan_k0 + 2 * horizon_steps > len(self._grid_thrust)
            or np.abs(ahead).max(initial=0.0) > 1e-3 * self.max_thrust_accel
        ):
            return 1.0
        tau = horizon_steps * self.step_s
        tolerance = 0.5 * self._margin * tau**2
        return max(1.0, (tolerance / self.config.position_tolerance_m) ** 2)

    def _planned(self, k: int, count: int, grid: np.ndarray) -> np.ndarray:
        """Rows k .. k + count - 1 of a grid of the plan on the control nodes, zero past its end."""
        out = np.zeros((count, grid.shape[1]))
        j0 = k - self._plan_k0
        rows = grid[max(j0, 0) : j0 + count]
        out[: len(rows)] = rows
        return out

    def deviation_from_target(self, k: int, x_estimate: np.ndarray) -> float:
        """The distance [m] of an estimate's position from the plan's at control node k (on station, from the
        reference's): what the replan check compares with ``replan_distance_m``.

        |M^T dr - s_target| in the reference's RTN frame, computed as |dr - M s_target| (the rotation M keeps
        lengths) from the inertial plan: no frame per step, and on station (no target) it is |dr|."""
        dr = np.asarray(x_estimate, dtype=float)[:3] - self.reference_states[k, :3]
        j = k - self._plan_k0
        if self.plan is not None and 0 <= j < len(self._grid_si):
            dr = dr - self._grid_si[j, :3]
        return float(np.linalg.norm(dr))

    def _plan(
        self,
        k: int,
        x_estimate: np.ndarray,
        model: SindyModel,
        why: str,
        empirical: np.ndarray | None,
        duration_s: float,
        thrust_fraction: float | None = None,
        margin: float = math.nan,
        choose_arrival: bool = True,
    ) -> list[GuidanceEvent]:
        cfg, t = self.config, k * self.step_s
        ref = self.reference_states[k]
        # Curvilinear coordinates: the optimum drifts tens of km along-track, where rectilinear HCW's tangent
        # line is metres above the orbit and tracking it costs radial thrust (relative_motion's docstring).
        s0 = to_curvilinear(np.asarray(x_estimate, dtype=float) - ref, ref)[0]
        n = float(orbital_rate(ref[None, :])[0])
        transfer = replace(cfg.transfer, duration_s=max(duration_s, cfg.transfer.plan_step_s))
        if thrust_fraction is not None:
            transfer = replace(transfer, thrust_fraction=thrust_fraction)
        if not math.isfinite(margin):
            margin = (1.0 - transfer.thrust_fraction) * self.max_thrust_accel
        modelled = disturbance = self._disturbance(k, model, transfer)
        # The field's own linear relative motion (J2's radial gradient, absent from HCW) along the transfer.
        nodes = self._nodes(k, transfer)
        stiffness = stiffness_from_gradient(
            gravity_gradient_rtn(
                model.library,
                model.coefficients,
                self.reference_states[nodes],
                nodes * self.step_s - self.library_epoch,
            )
        )
        disturbance = disturbance + self._missed(empirical, ref, modelled[0])
        if cfg.arrival_fuel_tolerance is not None and choose_arrival:
            plan, messages = plan_arrival(
                t, s0, n, self.max_thrust_accel, disturbance, transfer, stiffness, cfg.arrival_fuel_tolerance
            )
        else:
            plan, messages = plan_transfer(t, s0, n, self.max_thrust_accel, disturbance, transfer, stiffness)
        self._last_plan_t = t
        events = [GuidanceEvent(t, "transfer_stretched", m) for m in messages if m.startswith("transfer stretched")]
        events += [GuidanceEvent(t, "arrival_chosen", m) for m in messages if m.startswith("arrival chosen")]
        if plan is None:
            self.plan = None
            events.append(
                GuidanceEvent(t, "transfer_infeasible", f"no transfer from the {why}: " + "; ".join(messages))
            )
            return events
        self.plan = plan
        self._margin = float(margin)
        self.plans.append(plan)
        self._plan_k0 = k
        # The plan on the control nodes as the NMPC's inertial target, once (row by row, so each
        # step's window is a slice of it; past the reference's end there is nothing to track).
        grid = plan.sampled(self.step_s)[: len(self.reference_states) - k]
        self._grid_si = from_curvilinear(grid, self.reference_states[k : k + len(grid)])
        # The NMPC predicts with the deployed model, whose non-gravitational acceleration (``modelled``) lacks
        # what the planner adds from the navigation (the drag, with the commissioning model). It gets that
        # difference as a known disturbance and the plan's own thrust as its target, so its prediction is the
        # plan's. (Handing it u + d_plan - d_model as the thrust target instead, the old way, made its model
        # and the truth disagree by the drag: it settled 2.5 m below the plan, where holding costs
        # 3 n^2 x = 1e-5 m/s^2 of radial thrust, 0.3 m/s over a 10 h transfer from [300, 0, 200] m.)
        per_node = round(plan.step_s / self.step_s)
        self._grid_thrust = np.repeat(plan.thrust, per_node, axis=0)  # RTN, over each control step
        missing = plan.disturbance - modelled[: len(plan.thrust)]
        self._grid_disturbance = np.repeat(missing, per_node, axis=0)
        offset = np.linalg.norm(s0[:3])
        events.append(
            GuidanceEvent(
                t,
                "transfer_planned",
                f"transfer planned from the {why} ({offset:.0f} m): {plan.duration_s / 3600.0:.2f} h, "
                f"delta-v {plan.delta_v:.3f} m/s (lower bound {plan.delta_v_lower_bound:.3f} m/s) at "
                f"{transfer.thrust_fraction:.1%} of the thrust bound",
                values={
                    "t0_s": plan.t0,
                    "t_end_s": plan.t_end,
                    "offset_m": float(offset),
                    "delta_v_m_s": plan.delta_v,
                    "delta_v_lower_bound_m_s": plan.delta_v_lower_bound,
                    "modelled_drag_impulse_m_s": float(np.linalg.norm(plan.disturbance, axis=1).sum() * plan.step_s),
                    "stretched": plan.stretched,
                    "thrust_fraction": transfer.thrust_fraction,
                    "tracking_margin_m_s2": float(margin),
                },
            )
        )
        return events

    def _missed(self, empirical: np.ndarray | None, ref: np.ndarray, modelled_rtn: np.ndarray) -> np.ndarray:
        """What the deployed model misses of the non-gravitational acceleration at the reference state ref, RTN
        [m/s^2], from the navigation's empirical acceleration (inertial); zero without a finite estimate.
        Where the filter's force model lacks the deployed model's drag the estimate carries all of it, and
        adding it to the model's would count the drag twice."""
        if empirical is None or not np.isfinite(empirical).all():
            return np.zeros(3)
        missed = rtn_basis(ref[:3], ref[3:]) @ np.asarray(empirical, dtype=float)
        return missed - modelled_rtn if self.config.empirical_includes_model else missed

    def _nodes(self, k: int, tc: TransferConfig) -> np.ndarray:
        """The control nodes of the planning steps from node k (M_max, the longest stretch), within the reference."""
        m_max = math.ceil(tc.duration_s * tc.max_duration_factor / tc.plan_step_s)
        stride = tc.plan_step_s / self.step_s
        return np.minimum(k + np.round(np.arange(m_max) * stride).astype(int), len(self.reference_states) - 1)

    def _disturbance(self, k: int, model: SindyModel, tc: TransferConfig) -> np.ndarray:
        """The model's non-gravitational acceleration along the reference, RTN, per planning step (M_max, 3)."""
        nodes = self._nodes(k, tc)
        return _non_gravitational_rtn(model, self.reference_states[nodes], nodes * self.step_s - self.library_epoch)

    def _times(self, k: int, count: int) -> np.ndarray:
        """The times of reference nodes k .. k + count - 1 [s since the library epoch]."""
        return np.arange(k, k + count) * self.step_s - self.library_epoch


def _periodic_along_track_change(coefficients: np.ndarray, states: np.ndarray) -> np.ndarray:
    """How the along-track part of periodic empirical accelerations (H, 2, 3) [m/s^2] (RTN, as the
    navigation estimates them) changes from the first of SI states (n, 6) to each: sum_k c_k,T (cos k u_j -
    cos k u_0) + s_k,T (sin k u_j - sin k u_0), u_j the argument of latitude of state j; (n,) [m/s^2]."""
    c = np.asarray(coefficients, dtype=float)
    if not np.isfinite(c).all():
        return np.zeros(len(states))
    harmonics = periodic_harmonics(states[:, :3], states[:, 3:], c.shape[0])  # (n, H, 2)
    along = np.einsum("nkj,kj->n", harmonics, c[:, :, 1])
    return along - along[0]


def _non_gravitational_rtn(model: SindyModel, states: np.ndarray, times_si: np.ndarray | None = None) -> np.ndarray:
    """The model's non-gravitational acceleration (drag, dummy, ...) at SI states (n, 6) and times [s since the
    library epoch; a time-dependent library's SRP needs them], in their RTN frames."""
    lib = model.library
    xi = np.where(lib.gravitational_mask, 0.0, model.coefficients)
    times = None if times_si is None else lib.units.time_to_canonical(np.asarray(times_si, dtype=float))
    a_si = lib.units.acceleration_to_si(lib.acceleration(lib.units.state_to_canonical(states), xi, times))
    return np.einsum("kij,kj->ki", rtn_basis(states[:, :3], states[:, 3:]), a_si)


def gravity_gradient_rtn(
    library: CandidateLibrary, coefficients: np.ndarray, states: np.ndarray, times_si: np.ndarray | None = None
) -> np.ndarray:
    """The mean gravity gradient dg/dr (3x3) [1/s^2] of a model's gravitational terms at SI states (n, 6), in
    each state's RTN axes: what the transfer planner's linear model takes from the field (J2 included).
    ``times_si`` (n,) [s since the library epoch]: required for a time-dependent library (a rotating C22).

    Central differences of the library's acceleration over 10 m (the gradient is ~1e-6 s^-2 and its
    change over 10 m ~1e-11 of it; the rounding, 1e-15 m/s^2 over 20 m, is far below both)."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    xi = np.where(library.gravitational_mask, np.asarray(coefficients, dtype=float), 0.0)
    step = 10.0
    times = None
    if times_si is not None and library.time_dependent:  # both shifted copies at the states' own times
        times = np.tile(library.units.time_to_canonical(np.asarray(times_si, dtype=float).reshape(-1)), 2)
    columns = []
    for j in range(3):
        shifted = np.repeat(states[None], 2, axis=0)
        shifted[0, :, j] += step
        shifted[1, :, j] -= step
        a = library.units.acceleration_to_si(
            library.acceleration(library.units.state_to_canonical(shifted.reshape(-1, 6)), xi, times)
        ).reshape(2, -1, 3)
        columns.append((a[0] - a[1]) / (2.0 * step))
    jacobian = np.stack(columns, axis=2)  # (n, 3, 3) inertial: d a_i / d r_j
    basis = rtn_basis(states[:, :3], states[:, 3:])  # rows e_R, e_T, e_N
    return np.einsum("kia,kab,kjb->kij", basis, jacobian, basis).mean(axis=0)
