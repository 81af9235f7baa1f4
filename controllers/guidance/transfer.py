"""A fuel-optimal, thrust-bounded transfer from the current relative state to the reference.

The NMPC's horizon (20 minutes) is a quarter of an orbit. A radial offset of 300 m is a 1.2 km error in
semi-major axis that drifts 7.5 km an hour; a 20-minute plan answers it at the thrust bound and overshoots.
The transfer planner instead solves, once, the long-horizon problem (hours, several orbits, coarse steps)
on the linear relative motion about the reference (:mod:`controllers.kernel.relative_motion`):

    minimise    sum_k |u_k| h                                      (the transfer's delta-v)
    subject to  s_k+1 = Phi s_k + Gamma (u_k + d_k),  k = 0..M-1    (HCW, zero-order hold over h)
                s_0 = the estimated relative state,  s_M = 0       (on station at the end)
                |u_k| <= f u_max                                    (a fraction f of the thrust bound)

with d_k the model's non-gravitational acceleration along the reference (drag), in RTN: the thrust that
cancels drag is part of the plan, so where drag helps the plan uses it (an along-track phasing is free:
the drag-cancelling thrust is only redistributed in time). With the states eliminated this is a
second-order cone programme (a sum of Euclidean norms under linear equalities), convex, so the optimum
IPOPT finds is the global one; see :func:`_solve` for the form it is solved in and the checks.

The same programme with the full thrust bound (f = 1) gives the guidance's **delta-v lower bound** of the
approach in the planning model: no transfer within the thrust bound in that time costs less. It is the
value of the programme's Lagrange dual (:func:`_dual_lower_bound`), a bound by weak duality whatever the
solver's accuracy, and equal to the optimum at the dual's maximum. The
zero-order hold at h over-estimates the continuous optimum slightly, and the HCW model ignores the nonlinearity
(dr/r ~ 1e-4 for a km at 250 km) and the differential J2 over the transfer. The NMPC then tracks the plan's
states as a cost target (:meth:`controllers.control.nmpc.Nmpc.solve`, ``target_si``), with the reference
itself left natural so that the differential prediction stays exact.

If no transfer exists in the requested time (too weak a thruster), the duration is stretched by
``duration_growth`` up to ``max_duration_factor`` times, and the plan says so.

Units: SI at the interface; the NLPs are scaled (positions by the initial offset, velocities by that times
n, thrust by u_max) so that their entries are of order one.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from controllers.kernel.relative_motion import hcw_discrete

__all__ = ["TransferConfig", "TransferPlan", "TransferError", "plan_transfer", "plan_arrival"]


class TransferError(ValueError):
    """Bad inputs to the transfer planner."""


@dataclass(frozen=True)
class TransferConfig:
    """Settings of the transfer planner (SI units).

    Attributes:
        duration_s: T, the time to be on station [s].
        plan_step_s: h, the planning step (thrust held constant over it) [s]; a multiple of the control step.
        thrust_fraction: f, the fraction of the thrust bound the plan may use; the rest is the tracking
            controller's margin for what the plan does not model.
        duration_growth: factor by which T is stretched when no transfer exists in T.
        max_duration_factor: largest stretch of T tried before giving up.
        smoothness: weight of sum |w_k|^2 (w = u / u_max) against the fuel sum |w_k| in the plan's objective:
            it selects the smoothest of the near-optimal plans (the lower bound is solved without it).
    """

    duration_s: float = 6.0 * 3600.0
    plan_step_s: float = 300.0
    thrust_fraction: float = 0.8
    duration_growth: float = 1.5
    max_duration_factor: float = 4.0
    smoothness: float = 0.05

    def __post_init__(self) -> None:
        problems = []
        for name in ("duration_s", "plan_step_s", "thrust_fraction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                problems.append(f"{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.smoothness) and self.smoothness >= 0.0):
            problems.append(f"smoothness must be a finite number >= 0, got {self.smoothness!r}")
        if not self.thrust_fraction <= 1.0:
            problems.append(f"thrust_fraction must be at most 1, got {self.thrust_fraction!r}")
        if not (self.duration_growth > 1.0 and self.max_duration_factor >= 1.0):
            problems.append("duration_growth must exceed 1 and max_duration_factor be at least 1")
        if problems:
            raise TransferError("invalid TransferConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class TransferPlan:
    """A planned transfer (SI units, HCW coordinates of the reference's rotating RTN frame).

    Attributes:
        t0: start time [s].
        step_s: planning step h [s].
        states: relative states s_0..s_M (M+1, 6) [m, m/s].
        thrust: thrust accelerations u_0..u_M-1 (M, 3) [m/s^2] in RTN, drag cancellation included.
        disturbance: the modelled non-gravitational accelerations d_k (M, 3) [m/s^2] in RTN.
        mean_motion: n of the HCW model [rad/s].
        delta_v: sum |u_k| h of the plan [m/s].
        delta_v_lower_bound: a certified lower bound of the delta-v of any transfer within the full thrust
            bound in the planning model, over the same duration [m/s] (see :func:`_dual_lower_bound`; NaN
            if that solve failed).
        requested_duration_s: T as asked; ``duration_s`` may be longer (stretched).
        status: IPOPT's return status of the accepted solve.
        stiffness: the position block of the relative acceleration the plan was made with (3x3, 1/s^2);
            None for HCW's point mass (:func:`controllers.kernel.relative_motion.hcw_system`).
    """

    t0: float
    step_s: float
    states: np.ndarray
    thrust: np.ndarray
    disturbance: np.ndarray
    mean_motion: float
    delta_v: float
    delta_v_lower_bound: float
    requested_duration_s: float
    status: str
    stiffness: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        return self.step_s * len(self.thrust)

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration_s

    @property
    def stretched(self) -> bool:
        return self.duration_s > self.requested_duration_s * (1.0 + 1e-9)

    def sampled(self, step_s: float) -> np.ndarray:
        """Planned relative states (J+1, 6) at t0 + j step_s up to the end (zero there): the NMPC's node grid."""
        count = round(self.duration_s / step_s)
        return self.states_at(self.t0 + step_s * np.arange(count + 1))

    def states_at(self, times: np.ndarray) -> np.ndarray:
        """Planned relative states (n, 6) at arbitrary times [s]: exact propagation inside each planning step
        (the thrust is held over it), zero from the end on (on station), the initial state before the start."""
        times = np.asarray(times, dtype=float).reshape(-1)
        out = np.zeros((times.size, 6))
        tau = times - self.t0
        m = len(self.thrust)
        transitions: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # a few distinct offsets: cache them
        for i, t in enumerate(tau):
            if t >= self.duration_s:
                continue
            k = min(max(int(t // self.step_s), 0), m - 1)
            dt = round(max(t - k * self.step_s, 0.0), 6)
            if dt == 0.0:
                out[i] = self.states[k]
                continue
            if dt not in transitions:
                transitions[dt] = hcw_discrete(self.mean_motion, dt, stiffness=self.stiffness)
            phi, gamma = transitions[dt]
            out[i] = phi @ self.states[k] + gamma @ (self.thrust[k] + self.disturbance[k])
        return out


def plan_transfer(
    t0: float,
    initial_state: np.ndarray,
    mean_motion: float,
    max_thrust_accel: float,
    disturbance: np.ndarray,
    config: TransferConfig = TransferConfig(),
    stiffness: np.ndarray | None = None,
) -> tuple[TransferPlan | None, list[str]]:
    """Plan the transfer from ``initial_state`` (HCW, (6,) [m, m/s]) to the origin.

    Args:
        t0: start time [s].
        initial_state: relative state s_0 in the reference's rotating RTN frame [m, m/s].
        mean_motion: n of the reference orbit [rad/s].
        max_thrust_accel: u_max [m/s^2].
        disturbance: d_k, (3,) constant or (M_max, 3) per planning step, [m/s^2] RTN; M_max covers the longest
            stretched duration (``config.duration_s * config.max_duration_factor``).
        config: planner settings.
        stiffness: the position block of the relative acceleration (3x3, 1/s^2), e.g. with the field's J2
            (:func:`controllers.kernel.relative_motion.stiffness_from_gradient`); None: HCW's point mass.

    Returns:
        The plan (None if no transfer exists within the longest duration tried) and the messages of what
        happened (stretches, failures), for the run's events.
    """
    s0 = np.asarray(initial_state, dtype=float).reshape(-1)
    if s0.shape != (6,) or not np.isfinite(s0).all():
        raise TransferError(f"initial_state must be 6 finite numbers, got {initial_state!r}")
    if not (math.isfinite(mean_motion) and mean_motion > 0.0):
        raise TransferError(f"mean_motion must be positive, got {mean_motion!r}")
    if not (math.isfinite(max_thrust_accel) and max_thrust_accel > 0.0):
        raise TransferError(f"max_thrust_accel must be positive, got {max_thrust_accel!r}")
    m_max = math.ceil(config.duration_s * config.max_duration_factor / config.plan_step_s)
    d_all = np.asarray(disturbance, dtype=float)
    d_all = np.broadcast_to(d_all, (m_max, 3)) if d_all.shape == (3,) else d_all
    if d_all.ndim != 2 or d_all.shape[1] != 3 or d_all.shape[0] < m_max or not np.isfinite(d_all).all():
        raise TransferError(f"disturbance must be (3,) or at least ({m_max}, 3) finite values")
    if stiffness is not None and (np.shape(stiffness) != (3, 3) or not np.isfinite(stiffness).all()):
        raise TransferError(f"stiffness must be a finite 3x3 matrix, got {stiffness!r}")

    messages: list[str] = []
    duration = config.duration_s
    while True:
        m = max(1, math.ceil(duration / config.plan_step_s - 1e-9))
        plan, status = _solve(t0, s0, mean_motion, max_thrust_accel, d_all[:m], m, config, stiffness)
        if plan is not None:
            if m * config.plan_step_s > config.duration_s * (1.0 + 1e-9):
                messages.append(
                    f"transfer stretched to {m * config.plan_step_s / 3600.0:.2f} h (none exists in "
                    f"{config.duration_s / 3600.0:.2f} h at {config.thrust_fraction:.0%} of the thrust bound)"
                )
            return plan, messages
        messages.append(f"no transfer in {m * config.plan_step_s / 3600.0:.2f} h ({status})")
        if duration * config.duration_growth > config.duration_s * config.max_duration_factor * (1.0 + 1e-9):
            return None, messages
        duration *= config.duration_growth


def plan_arrival(
    t0: float,
    initial_state: np.ndarray,
    mean_motion: float,
    max_thrust_accel: float,
    disturbance: np.ndarray,
    config: TransferConfig,
    stiffness: np.ndarray | None = None,
    fuel_tolerance: float = 0.02,
) -> tuple[TransferPlan | None, list[str]]:
    """The earliest arrival whose transfer costs at most ``fuel_tolerance`` more than the fuel-optimal one within
    the time budget ``config.duration_s`` (arguments as :func:`plan_transfer`).

    Transfers of different durations are compared over the same budget T_b: a transfer of M steps costs its own
    delta-v plus holding station from its arrival to T_b, J(M) = sum_k<M |u_k| h + sum_M<=k<M_b |d_k| h (holding
    the origin takes u = -d). Holding is one of the transfers of M_b steps, so J(M_b) <= J(M) for every M: the
    budget's own plan is the fuel optimum, and J is non-increasing in M (up to the solver's accuracy). The
    arrival is the smallest M with J(M) <= (1 + tolerance) J(M_b), found by bisection over M (a handful of
    solves, the lower bound only for the chosen plan). If no transfer exists within the budget, the budget is
    :func:`plan_transfer`'s stretched duration (the plan says so)."""
    best, messages = plan_transfer(t0, initial_state, mean_motion, max_thrust_accel, disturbance, config, stiffness)
    if best is None:
        return best, messages
    s0 = np.asarray(initial_state, dtype=float).reshape(-1)
    m_budget = len(best.thrust)
    d_all = np.asarray(disturbance, dtype=float)
    d_all = np.broadcast_to(d_all, (m_budget, 3)) if d_all.shape == (3,) else d_all[:m_budget]
    hold = np.linalg.norm(d_all, axis=1) * config.plan_step_s

    def cost(plan: TransferPlan) -> float:
        return plan.delta_v + float(hold[len(plan.thrust) :].sum())

    target = (1.0 + fuel_tolerance) * cost(best) + 1e-9
    lo, hi = 0, m_budget  # hi: a duration within the tolerance; lo: one that is not (or infeasible)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        plan, _ = _solve(t0, s0, mean_motion, max_thrust_accel, d_all[:mid], mid, config, stiffness, bound=False)
        if plan is not None and cost(plan) <= target:
            hi = mid
        else:
            lo = mid
    if hi < m_budget:
        chosen, _ = _solve(t0, s0, mean_motion, max_thrust_accel, d_all[:hi], hi, config, stiffness)
        if chosen is not None and cost(chosen) <= target:
            messages.append(
                f"arrival chosen after {hi * config.plan_step_s / 3600.0:.2f} h of the "
                f"{m_budget * config.plan_step_s / 3600.0:.2f} h budget: {cost(chosen):.4f} m/s to the budget's end "
                f"against {cost(best):.4f} m/s for its fuel optimum"
            )
            best = replace(chosen, requested_duration_s=best.requested_duration_s)
    return best, messages


_ACCEPTED_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_TERMINAL_TOLERANCE = 1e-6  # terminal miss, in units of the offset (positions) and offset x n (velocities)
_IPOPT_OPTIONS: dict[str, bool | int | float | str] = {
    "print_time": False,
    "error_on_fail": False,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-10,
    "ipopt.max_iter": 1000,
    "ipopt.mu_strategy": "adaptive",
}


def _solve(
    t0: float,
    s0: np.ndarray,
    n: float,
    u_max: float,
    d: np.ndarray,
    m: int,
    config: TransferConfig,
    stiffness: np.ndarray | None = None,
    bound: bool = True,
) -> tuple[TransferPlan | None, str]:
    """The transfer in m planning steps, or None with the reason (see the module docstring); ``bound=False``
    skips its lower bound (NaN then), for the arrival's search.

    The states are eliminated (s_M is linear in the thrusts), which leaves

        minimise sum_k sigma_k h u_max   subject to   s_M(u) = 0,   |w_k|^2 <= sigma_k^2,   0 <= sigma_k <= c

    with u_k = u_max w_k and c = f (the plan, which leaves the tracking controller its margin): a second-order
    cone programme. IPOPT solves it in this epigraph form, whose constraint functions are smooth (unlike
    |w_k| at 0). The optimum is often degenerate (an along-track phasing is free: the drag-cancelling thrust
    is merely redistributed in time), where IPOPT stops at its acceptable level; so the solution is checked
    here, whatever the status: the terminal miss and the bound. The same programme with c = 1 and no
    smoothing term is the delta-v lower bound of any transfer in this model and time, computed from its
    dual (:func:`_dual_lower_bound`).
    """
    h = config.plan_step_s
    phi, gamma = hcw_discrete(n, h, stiffness=stiffness)
    length = max(float(np.linalg.norm(s0[:3])), float(np.linalg.norm(s0[3:])) / n, 1.0)
    state_scale = np.array([length] * 3 + [length * n] * 3)
    phi_s = ca.DM(phi * state_scale[None, :] / state_scale[:, None])
    gamma_s = ca.DM(gamma / state_scale[:, None])
    w = ca.SX.sym("w", 3, m)
    sigma = ca.SX.sym("sigma", m)
    x: ca.SX = ca.SX(ca.DM(s0 / state_scale))
    cones = []
    for k in range(m):
        x = phi_s @ x + gamma_s @ (u_max * w[:, k] + ca.DM(d[k]))
        cones.append(ca.sumsqr(w[:, k]) - sigma[k] ** 2)
    terminal_rows = 100.0 * x  # weighted so that IPOPT's constraint tolerance is 1e-2 of the check's
    # A small quadratic term picks, among the plans of (nearly) equal fuel, the smoothest: the along-track
    # optimum is degenerate, and a tracking controller follows a smooth plan more cheaply than a spiky one.
    nlp = {
        "x": ca.vertcat(ca.vec(w), sigma),
        "f": ca.sum1(sigma) + config.smoothness * ca.sumsqr(w),
        "g": ca.vertcat(terminal_rows, *cones),
    }
    solver = ca.nlpsol("transfer", "ipopt", nlp, _IPOPT_OPTIONS)
    # Start from the thrust that cancels the modelled disturbance (clipped).
    w0 = np.clip(-d[:m] / u_max, -1.0, 1.0)
    fraction = config.thrust_fraction
    result = solver(
        x0=np.concatenate([w0.ravel(), np.linalg.norm(w0, axis=1) + 0.1]),
        lbx=[-fraction] * (3 * m) + [0.0] * m,
        ubx=[fraction] * (4 * m),
        lbg=[0.0] * 6 + [-np.inf] * m,
        ubg=[0.0] * (6 + m),
    )
    status = str(solver.stats().get("return_status", "unknown"))
    w_opt = np.asarray(result["x"][: 3 * m]).reshape(m, 3)
    miss = float(np.abs(np.asarray(result["g"][:6])).max()) / 100.0
    if not np.isfinite(w_opt).all():
        return None, f"{status}: non-finite solution"
    if miss > _TERMINAL_TOLERANCE:
        return None, f"{status}: misses the station by {miss:.1e} of the offset"
    if np.linalg.norm(w_opt, axis=1).max() > fraction * (1.0 + 1e-6):
        return None, f"{status}: exceeds the thrust bound"
    us = w_opt * u_max

    # The lower bound's programme: s_M = s_free + sum_k Phi^(m-1-k) Gamma u_max w_k = 0 (s_free: the drift with no
    # thrust), i.e. sum_k G_k w_k = r with G_k = S^-1 Phi^(m-1-k) Gamma u_max, r = -S^-1 s_free (S: state_scale).
    free = s0
    for k in range(m):
        free = phi @ free + gamma @ d[k]
    gains = np.empty((m, 6, 3))
    gain = gamma * u_max
    for k in range(m - 1, -1, -1):
        gains[k] = gain
        gain = phi @ gain
    bound_value, bound_status = (
        _dual_lower_bound(gains / state_scale[None, :, None], -free / state_scale) if bound else (math.nan, "skipped")
    )
    lower_bound = bound_value * u_max * h
    states = np.empty((m + 1, 6))
    states[0] = s0
    for k in range(m):
        states[k + 1] = phi @ states[k] + gamma @ (us[k] + d[k])
    plan = TransferPlan(
        t0=float(t0),
        step_s=h,
        states=states,
        thrust=us,
        disturbance=np.array(d[:m], dtype=float),
        mean_motion=float(n),
        delta_v=float(np.linalg.norm(us, axis=1).sum() * h),
        delta_v_lower_bound=min(lower_bound, float(np.linalg.norm(us, axis=1).sum() * h)),
        requested_duration_s=config.duration_s,
        status=status if math.isfinite(lower_bound) else f"{status}; lower bound: {bound_status}",
        stiffness=None if stiffness is None else np.array(stiffness, dtype=float).reshape(3, 3),
    )
    return plan, status


def _dual_lower_bound(gains: np.ndarray, target: np.ndarray) -> tuple[float, str]:
    """min sum_k |w_k|  subject to  sum_k G_k w_k = r,  |w_k| <= 1, from below: the value of its Lagrange dual.

    ``gains`` are the G_k (m, 6, 3), ``target`` is r (6,). Minimising the Lagrangian sum_k (|w_k| - lambda^T G_k
    w_k) + lambda^T r over each ball |w_k| <= 1 apart gives, for any lambda in R^6,

        D(lambda) = lambda^T r - sum_k max(|G_k^T lambda| - 1, 0)  <=  the optimum            (weak duality)

    with equality at the dual's maximum (the feasible set is compact: no duality gap). IPOPT maximises D in
    epigraph form, lambda^T r - sum_k t_k subject to |G_k^T lambda|^2 <= (1 + t_k)^2, t_k >= 0: 6 + m unknowns,
    and constraints whose gradients never vanish (1 + t_k >= 1): some 10 to 20 iterations. (The primal in the
    form of :func:`_solve`, whose cones lose their gradient at the apex w_k = 0 and whose optimum is degenerate
    without the smoothing term, took IPOPT hundreds of iterations, up to its limit, and stopped as much as 2e-4
    above the optimum.) D is evaluated here at IPOPT's lambda, so the bound holds whatever the solver's
    accuracy; it is NaN, with the status, if IPOPT did not converge (D would still be a bound, maybe a loose one).
    """
    m = len(gains)
    solver = _dual_solver(m)
    matrix = gains.transpose(1, 0, 2).reshape(6, 3 * m)  # [G_0 ... G_m-1]
    result = solver(
        x0=np.zeros(6 + m),
        p=np.concatenate([matrix.ravel(order="F"), target]),
        lbx=[-np.inf] * 6 + [0.0] * m,
        ubx=np.inf,
        lbg=-np.inf,
        ubg=0.0,
    )
    status = str(solver.stats().get("return_status", "unknown"))
    lam = np.asarray(result["x"][:6]).reshape(6)
    primer = np.linalg.norm(np.einsum("kij,i->kj", gains, lam), axis=1)  # |G_k^T lambda|
    value = float(lam @ target - np.maximum(primer - 1.0, 0.0).sum())
    if status not in _ACCEPTED_STATUS or not math.isfinite(value):
        return math.nan, status
    return value, status


@functools.lru_cache(maxsize=8)
def _dual_solver(m: int) -> ca.Function:
    """The dual of :func:`_dual_lower_bound` for m steps, its data (the G_k, r) parameters: built once per m,
    in MX, whose derivatives stay matrix products (in SX, the Hessian's sum over the G_k alone took 30 ms)."""
    lam = ca.MX.sym("lam", 6)
    t = ca.MX.sym("t", m)
    gains = ca.MX.sym("gains", 6, 3 * m)
    target = ca.MX.sym("target", 6)
    projected = ca.reshape(gains.T @ lam, 3, m)  # column k: G_k^T lambda
    nlp = {
        "x": ca.vertcat(lam, t),
        "p": ca.vertcat(ca.vec(gains), target),
        "f": ca.sum1(t) - ca.dot(target, lam),
        "g": ca.sum1(projected**2).T - (1.0 + t) ** 2,
    }
    return ca.nlpsol("transfer_bound", "ipopt", nlp, _IPOPT_OPTIONS)
