"""A fast CasADi NMPC for station keeping on an identified (SINDy) acceleration model.

The optimal control problem is built once per :class:`NmpcConfig` (see :mod:`controllers.control.ocp` for the
formulation); the model coefficients, the state estimate and the reference trajectory are NLP
*parameters*, so an online model update never rebuilds or recompiles anything. Typical use, once per
control step::

    nmpc = Nmpc(library, NmpcConfig(max_thrust_accel=2e-4))
    solution = nmpc.solve(t, x_estimate_si, reference_si, model)   # reference_si: (N+1, 6) [m, m/s]
    plant.step(60.0, solution.u_si)

Every solution is checked before it is applied, whatever the solver reports: solver status, primal
feasibility of the shooting constraints (re-evaluated here) and the thrust bound (clipped within a
tolerance, rejected beyond). A rejected step applies the shifted previous plan (zero thrust once it runs
out), is recorded in :attr:`Nmpc.events` with a :class:`NmpcFallbackWarning`, and the next step starts
afresh from the shifted plan.

Public interfaces are SI (m, m/s, m/s^2, s); canonical units only inside.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import casadi as ca
import numpy as np

from controllers.kernel.library import CandidateLibrary, SindyModel
from controllers.control.ocp import N_CONTROL, N_STATE, OcpProblem, build_ocp, local_orbital_frames
from controllers.control.ocp_cache import CompiledFunctions, NmpcCompilationWarning, compile_cached

__all__ = [
    "NmpcConfig",
    "NmpcSolution",
    "NmpcEvent",
    "Nmpc",
    "NmpcError",
    "NmpcModelMismatchError",
    "NmpcFallbackWarning",
    "NmpcCompilationWarning",
]

BoundKind = Literal["norm", "box"]
TerminalCostKind = Literal["weighted", "lqr"]
EffortKind = Literal["l2", "l1"]
SolverKind = Literal["sqp", "ipopt"]
PredictionKind = Literal["absolute", "differential"]
_DEFAULT_MAX_ITER = {"sqp": 20, "ipopt": 200}
QpSolverKind = Literal["qrqp", "hpipm", "osqp", "daqp"]
_QP_OPTIONS: dict[str, dict] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False},
    "hpipm": {"error_on_fail": False, "hpipm.warm_start": 1},
    "osqp": {"error_on_fail": False, "warm_start_primal": True, "osqp.verbose": False, "osqp.eps_abs": 1e-9, "osqp.eps_rel": 1e-9},
    "daqp": {"error_on_fail": False},
}


class NmpcError(Exception):
    """Base class of the NMPC's errors."""


class NmpcModelMismatchError(NmpcError, ValueError):
    """A model whose library does not match the one the NMPC was built for."""


class NmpcFallbackWarning(RuntimeWarning):
    """A step's solution was rejected; the shifted previous plan (or zero thrust) was applied."""


@dataclass(frozen=True)
class NmpcConfig:
    """Configuration of the NMPC (SI units). Changing any field means building a new solver.

    Attributes:
        horizon_steps: number N of control steps in the prediction horizon.
        step_s: control step (zero-order hold on thrust) [s].
        substeps: RK4 sub-steps per control step in the prediction model.
        max_thrust_accel: thrust acceleration bound u_max [m/s^2] (thrust / mass).
        bound: 'norm' (|u| <= u_max, one gimballed thruster) or 'box' (|u_i| <= u_max per axis of the
            reference's local orbital frame RTN, thrusters fixed in an LVLH-pointed body).
        effort: 'l2' (rho sum |u/u_max|^2) or 'l1' (fuel: rho sum |u|/u_max for 'norm', or the per-axis
            sum of |u_i|/u_max for 'box', with slack variables).
        position_tolerance_m: position error that costs as much as one unit of effort [m]; also the
            scale of the decision variables.
        velocity_tolerance_mps: the same for velocity [m/s].
        terminal_cost: 'weighted' (the stage weights times ``terminal_weight`` at the end of the horizon)
            or 'lqr' (the infinite-horizon LQR cost-to-go of the Hill-Clohessy-Wiltshire relative motion at
            the library's reference radius, with the same weights: a horizon shorter than the orbit then
            still sees that an energy deficit becomes an along-track drift later; requires effort='l2').
        terminal_weight: multiplier of the tracking weights at the end of the horizon ('weighted').
        effort_weight: rho, the effort weight relative to the thrust bound (see ``effort``).
        effort_axis_weights: multipliers (radial, along-track, cross-track) of ``effort_weight`` on the
            thrust components in the reference's RTN frame. Drag is cancelled along track; thrust across
            it costs fuel without doing that job, so weighting R and N up stops the controller from
            answering navigation noise with them. Must be equal with effort='l1' and bound='norm'.
        l1_smoothing: epsilon of the smooth norm sqrt(|w|^2 + eps^2) - eps in the l1/norm slack row,
            relative to u_max.
        prediction: 'absolute' (track the given reference with the model's absolute motion) or
            'differential' (the reference is a natural orbit of the gravity field: predict the deviation
            from it with the model, so that the model's gravity errors cancel; see ``controllers.control.ocp``).
        solver: 'sqp' (sqpmethod, Gauss-Newton Hessian, qrqp QPs; the fast default) or 'ipopt'
            (exact Hessian; the reference for checking).
        max_iter: solver iteration limit; None -> 20 for 'sqp', 200 for 'ipopt'.
        feasibility_tolerance: largest constraint violation accepted on a solution, in scaled units
            (1 = one position tolerance of shooting defect).
        bound_tolerance: relative thrust-bound excess that is clipped; beyond it a solution is rejected.
        jit: compile the derivative functions to C (cached) instead of running CasADi's virtual machine.
        cache_dir: directory of compiled libraries; None -> ``$ORBIT_COSIM_CACHE/nmpc`` or
            ``~/.cache/orbit-cosim/nmpc``.
    """

    horizon_steps: int = 20
    step_s: float = 60.0
    substeps: int = 3
    max_thrust_accel: float = 2e-4
    bound: BoundKind = "norm"
    effort: EffortKind = "l2"
    position_tolerance_m: float = 1.0
    velocity_tolerance_mps: float = 1e-3
    terminal_cost: TerminalCostKind = "weighted"
    terminal_weight: float = 10.0
    effort_weight: float = 1e-2
    effort_axis_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    l1_smoothing: float = 1e-3
    prediction: PredictionKind = "absolute"
    solver: SolverKind = "sqp"
    qp_solver: QpSolverKind = "qrqp"
    max_iter: int | None = None
    feasibility_tolerance: float = 1e-3
    bound_tolerance: float = 1e-6
    jit: bool = True
    cache_dir: str | Path | None = None

    def __post_init__(self) -> None:
        problems = []
        if not (isinstance(self.horizon_steps, int) and self.horizon_steps >= 1):
            problems.append(f"horizon_steps must be an integer >= 1, got {self.horizon_steps!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            problems.append(f"substeps must be an integer >= 1, got {self.substeps!r}")
        if self.max_iter is not None and not (isinstance(self.max_iter, int) and self.max_iter >= 0):
            problems.append(f"max_iter must be None or an integer >= 0, got {self.max_iter!r}")
        positive = {
            "step_s": self.step_s,
            "max_thrust_accel": self.max_thrust_accel,
            "position_tolerance_m": self.position_tolerance_m,
            "velocity_tolerance_mps": self.velocity_tolerance_mps,
            "terminal_weight": self.terminal_weight,
            "effort_weight": self.effort_weight,
            "l1_smoothing": self.l1_smoothing,
            "feasibility_tolerance": self.feasibility_tolerance,
            "bound_tolerance": self.bound_tolerance,
        }
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                problems.append(f"{name} must be a positive finite number, got {value!r}")
        axes = tuple(self.effort_axis_weights) if np.ndim(self.effort_axis_weights) == 1 else ()
        if len(axes) != 3 or not all(isinstance(a, (int, float)) and math.isfinite(a) and a > 0.0 for a in axes):
            problems.append(f"effort_axis_weights must be three positive finite numbers (R, T, N), got {self.effort_axis_weights!r}")
        elif self.effort == "l1" and self.bound == "norm" and len(set(axes)) != 1:
            problems.append("effort_axis_weights must be equal with effort='l1' and bound='norm' (one slack bounds |u|)")
        if self.terminal_cost == "lqr" and self.effort != "l2":
            problems.append("terminal_cost='lqr' needs effort='l2' (the Riccati equation prices a quadratic effort)")
        choices = {
            "bound": ("norm", "box"),
            "effort": ("l2", "l1"),
            "solver": ("sqp", "ipopt"),
            "qp_solver": tuple(_QP_OPTIONS),
            "prediction": ("absolute", "differential"),
            "terminal_cost": ("weighted", "lqr"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                problems.append(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if problems:
            raise ValueError("invalid NmpcConfig: " + "; ".join(problems))

    @property
    def iteration_limit(self) -> int:
        return _DEFAULT_MAX_ITER[self.solver] if self.max_iter is None else self.max_iter


@dataclass(frozen=True)
class NmpcSolution:
    """The outcome of one :meth:`Nmpc.solve` (SI units).

    Attributes:
        u_si: thrust acceleration to apply over the next control step (3,) [m/s^2].
        plan_u_si: the planned thrust over the horizon (N, 3) [m/s^2] (the fallback plan on fallback).
        plan_x_si: the predicted states (N+1, 6) [m, m/s] of that plan under the model.
        status: solver return status (or the reason of rejection).
        success: the solver's own verdict.
        solve_time_s: wall time of the solver call [s].
        iterations: solver iterations.
        fallback: True if this step applies the shifted previous plan (or zero thrust).
        primal_infeasibility: largest constraint violation of the returned iterate, re-evaluated here,
            in scaled units (1 = one position tolerance).
        clipped: the thrust plan exceeded the bound by less than ``bound_tolerance`` (solver tolerance on
            an active bound) and was projected onto it; see ``bound_excess``.
        bound_excess: relative excess of the solver's thrust plan over the bound before clipping.
        t: the time passed to solve [s].
    """

    u_si: np.ndarray
    plan_u_si: np.ndarray
    plan_x_si: np.ndarray
    status: str
    success: bool
    solve_time_s: float
    iterations: int
    fallback: bool
    primal_infeasibility: float
    clipped: bool = False
    bound_excess: float = 0.0
    t: float = 0.0


@dataclass(frozen=True)
class NmpcEvent:
    """A recorded soft failure: a rejected solution and the fallback applied instead."""

    t: float
    kind: Literal["fallback"]
    status: str
    detail: str


@dataclass
class _Plan:
    """A solution (accepted, or a rejected iterate), in absolute canonical units to survive a new reference."""

    states_c: np.ndarray  # (N+1, 6)
    w: np.ndarray  # (N, 3)
    s: np.ndarray  # (N, slacks)
    lam_x: np.ndarray
    lam_g: np.ndarray
    t: float  # the time it was computed for [s]

    def age(self, t: float, step_s: float) -> int:
        """Control steps elapsed since the plan was made (negative if time went back)."""
        return int(round((t - self.t) / step_s))


class Nmpc:
    """Nonlinear MPC on a :class:`~controllers.kernel.library.CandidateLibrary` model with runtime coefficients.

    Args:
        library: the candidate library whose coefficient vector the models carry.
        config: controller configuration.
    """

    def __init__(self, library: CandidateLibrary, config: NmpcConfig = NmpcConfig()) -> None:
        if not isinstance(config, NmpcConfig):
            raise TypeError(f"config must be an NmpcConfig, got {type(config).__name__}")
        self.library = library
        self.config = config
        self.events: list[NmpcEvent] = []
        self.compiled: CompiledFunctions | None = None
        self._build_count = 0
        self._plan: _Plan | None = None  # last accepted solution: the fallback plan
        self._warm: _Plan | None = None  # last iterate (accepted or not): the warm start
        self._build()

    # --- construction ---------------------------------------------------------------------------
    @property
    def build_count(self) -> int:
        """How many times this controller built its NLP solver (1 unless the configuration changed)."""
        return self._build_count

    @property
    def solver(self) -> ca.Function:
        """The CasADi NLP solver object (the same object for the controller's lifetime)."""
        return self._solver

    def _build(self) -> None:
        cfg = self.config
        problem = build_ocp(self.library, cfg)
        self._problem: OcpProblem = problem
        functions = [problem.nlp, problem.jac_fg, problem.hess_lag, problem.shooting, problem.deviation_step]
        if cfg.jit:
            self.compiled = compile_cached(functions, cfg.cache_dir)
            if self.compiled is not None:
                functions = [self.compiled.functions[f.name()] for f in functions]
        nlp, jac_fg, hess_lag, shooting, deviation_step = functions
        self._check_function = nlp
        self._deviation_step = deviation_step
        self._solver = self._make_solver(problem, nlp, jac_fg, hess_lag)
        self._rollout = shooting.mapaccum(cfg.horizon_steps)
        self._deviation_rollout = deviation_step.mapaccum(cfg.horizon_steps)
        self._bounds = {  # converted once: the bounds never change
            "lbx": ca.DM(problem.lbz), "ubx": ca.DM(problem.ubz), "lbg": ca.DM(problem.lbg), "ubg": ca.DM(problem.ubg),
        }  # fmt: skip
        self._units = self.library.units
        self._d = problem.scaling.state
        self._build_count += 1

    def _make_solver(
        self, problem: OcpProblem, nlp: ca.Function, jac_fg: ca.Function, hess_lag: ca.Function
    ) -> ca.Function:
        cfg = self.config
        common = {"print_time": False, "calc_lam_p": False, "error_on_fail": False}
        if cfg.solver == "ipopt":
            options = {
                **common,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.max_iter": cfg.iteration_limit,
                "ipopt.tol": 1e-8,
                "ipopt.warm_start_init_point": "yes",
            }
            # IPOPT is the reference: it differentiates the (uncompiled) oracle with its exact Hessian.
            return ca.nlpsol("nmpc_ipopt", "ipopt", problem.nlp, options)
        options = {
            **common,
            "qpsol": cfg.qp_solver,
            "qpsol_options": _QP_OPTIONS[cfg.qp_solver],
            "hessian_approximation": "exact",
            "hess_lag": hess_lag,
            "jac_fg": jac_fg,
            "max_iter": cfg.iteration_limit,
            "tol_pr": 1e-3 * cfg.feasibility_tolerance,  # converge well inside the acceptance check
            "tol_du": 1e-6,
            "max_iter_ls": 3,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
        }
        return ca.nlpsol("nmpc_sqp", "sqpmethod", nlp, options)

    # --- public API -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the warm start and the fallback plan (e.g. after a large state jump)."""
        self._plan = None
        self._warm = None

    def predict(self, x0_si: np.ndarray, plan_u_si: np.ndarray, model: SindyModel) -> np.ndarray:
        """The model's prediction (N+1, 6) [m, m/s] of a thrust plan (N, 3) [m/s^2] from ``x0_si``."""
        self._check_model(model)
        u = self._units
        x0_c = u.state_to_canonical(np.asarray(x0_si, dtype=float).reshape(N_STATE))
        plan_c = u.acceleration_to_canonical(np.asarray(plan_u_si, dtype=float).reshape(-1, N_CONTROL))
        if plan_c.shape[0] != self.config.horizon_steps:
            raise ValueError(f"plan_u_si must have {self.config.horizon_steps} rows, got {plan_c.shape[0]}")
        return u.state_to_si(self._rollout_c(x0_c, plan_c, model.coefficients))

    def solve(self, t: float, x0_si: np.ndarray, reference_si: np.ndarray, model: SindyModel) -> NmpcSolution:
        """One NMPC step.

        Args:
            t: current time [s]; the warm start shifts by the control steps elapsed since the last plan.
            x0_si: state estimate [r, v] (6,) [m, m/s].
            reference_si: reference states at t, t + step, ..., t + N step, shape (N+1, 6) [m, m/s].
            model: the prediction model (its library must match the controller's).

        Returns:
            The checked solution; ``u_si`` is safe to apply for one control step.

        Raises:
            ValueError: badly shaped or non-finite inputs.
            NmpcModelMismatchError: the model belongs to another library.
        """
        x0_c, ref_c = self._canonical_inputs(x0_si, reference_si)
        self._check_model(model)
        xi = model.coefficients
        layout = self._problem.layout
        p = layout.pack_p(x0_c, ref_c, xi)
        z0, lam_x0, lam_g0 = self._initial_guess(float(t), x0_c, ref_c, xi)

        start = time.perf_counter()
        result = self._solver(x0=z0, p=p, lam_x0=lam_x0, lam_g0=lam_g0, **self._bounds)
        solve_time = time.perf_counter() - start
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        success = bool(stats.get("success", False))
        iterations = int(stats.get("iter_count", -1))

        z = np.asarray(result["x"], dtype=float).ravel()
        infeasibility = self._primal_infeasibility(z, p)
        w = layout.w(z).copy()
        excess = self._bound_excess(w)
        reason = self._rejection_reason(success, status, infeasibility, excess, z)
        iterate = self._as_plan(float(t), z, ref_c, result) if np.all(np.isfinite(z)) else None
        if reason is not None:
            # A rejected iterate is never applied, but it is the best warm start: the next step continues
            # the iterations from it (otherwise a hard cold start would fail forever).
            self._warm = iterate
            return self._fallback(t, reason, status, success, solve_time, iterations, infeasibility, x0_c, ref_c, xi)

        # An excess within bound_tolerance is the solver's own tolerance on an active bound: project it
        # onto the bound and report it in the solution (routine while saturated, so no warning).
        clipped = excess > 0.0
        if clipped:
            w = self._clip(w)
            iterate.w = w
        states_c = iterate.states_c
        self._plan = self._warm = iterate
        plan_u = self._thrust_si(w, ref_c)
        return NmpcSolution(
            u_si=plan_u[0].copy(),
            plan_u_si=plan_u,
            plan_x_si=self._units.state_to_si(states_c),
            status=status,
            success=success,
            solve_time_s=solve_time,
            iterations=iterations,
            fallback=False,
            primal_infeasibility=infeasibility,
            clipped=clipped,
            bound_excess=excess,
            t=float(t),
        )

    def _thrust_si(self, w: np.ndarray, ref_c: np.ndarray) -> np.ndarray:
        """Inertial thrust acceleration (N, 3) [m/s^2] of a scaled RTN plan w on the reference ref_c."""
        u_c = np.einsum("kij,kj->ki", local_orbital_frames(ref_c[:-1]), w) * self._problem.scaling.thrust
        return self._units.acceleration_to_si(u_c)

    # --- input handling -------------------------------------------------------------------------
    def _canonical_inputs(self, x0_si: np.ndarray, reference_si: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.config.horizon_steps
        x0 = np.asarray(x0_si, dtype=float).reshape(-1)
        ref = np.asarray(reference_si, dtype=float)
        if x0.shape != (N_STATE,):
            raise ValueError(f"x0_si must have 6 entries [r, v], got shape {np.shape(x0_si)}")
        if ref.shape != (n + 1, N_STATE):
            raise ValueError(f"reference_si must have shape ({n + 1}, 6), got {ref.shape}")
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(ref))):
            raise ValueError("x0_si and reference_si must be finite")
        return self._units.state_to_canonical(x0), self._units.state_to_canonical(ref)

    def _check_model(self, model: SindyModel) -> None:
        lib = model.library
        if lib is self.library:
            return
        same = (
            lib.coefficient_names == self.library.coefficient_names
            and lib.units == self.library.units
            and lib.context == self.library.context
        )
        if not same:
            raise NmpcModelMismatchError(
                f"model library {lib.coefficient_names} in {lib.units} does not match the NMPC's "
                f"{self.library.coefficient_names} in {self.library.units}"
            )

    # --- warm start -----------------------------------------------------------------------------
    def _as_plan(self, t: float, z: np.ndarray, ref_c: np.ndarray, result: dict) -> _Plan:
        layout = self._problem.layout
        return _Plan(
            states_c=ref_c + layout.dx(z) * self._d,
            w=layout.w(z).copy(),
            s=layout.s(z).copy(),
            lam_x=np.asarray(result["lam_x"], dtype=float).ravel(),
            lam_g=np.asarray(result["lam_g"], dtype=float).ravel(),
            t=t,
        )

    def _rollout_c(self, x0_c: np.ndarray, w_or_u_c: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """States (N+1, 6) from x0 under canonical thrust (N, 3)."""
        xs = np.asarray(self._rollout(x0_c, w_or_u_c.T, np.repeat(xi[:, None], self.config.horizon_steps, 1)))
        return np.vstack([x0_c, xs.T])

    def _rollout_dx(self, dx0: np.ndarray, w: np.ndarray, ref_c: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Scaled deviations (N+1, 6) from dx0 under scaled thrust w (N, 3), as the shooting constraints predict."""
        n = self.config.horizon_steps
        xs = self._deviation_rollout(dx0, w.T, ref_c[:-1].T, ref_c[1:].T, np.repeat(xi[:, None], n, 1))
        return np.vstack([dx0, np.asarray(xs).T])

    def _initial_guess(self, t, x0_c, ref_c, xi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        layout = self._problem.layout
        n = layout.horizon_steps
        dx0 = (x0_c - ref_c[0]) / self._d
        # Prefer the last accepted plan; the last (rejected) iterate only when no accepted plan covers
        # this step, e.g. a hard cold start, whose SQP iterations then continue from step to step.
        candidates = [p for p in (self._plan, self._warm) if p is not None and 0 <= p.age(t, self.config.step_s) < n]
        if not candidates:
            # Cold start: the rollout, from the estimate, of the thrust that cancels the model's
            # non-gravitational acceleration along the reference (clipped to the bound). It is dynamically
            # feasible and, unlike w = 0, gives the first QP a linearisation of the norm bound that is not
            # vacuous; a saturating drag then starts on the bound instead of far outside it.
            w = self._clip(self._feedforward_w(ref_c, xi))
            if layout.slacks_per_stage == 1:
                s = np.linalg.norm(w, axis=1, keepdims=True)
            else:
                s = np.abs(w) if layout.slacks_per_stage == 3 else np.zeros((n, 0))
            return layout.pack_z(self._rollout_dx(dx0, w, ref_c, xi), w, s), np.zeros(layout.n_z), np.zeros(layout.n_g)
        plan = candidates[0]
        age = plan.age(t, self.config.step_s)
        w_guess = _shift(plan.w, age)
        dx = (_shift(plan.states_c, age) - ref_c) / self._d
        dx[0] = dx0
        # The padded tail must be dynamically consistent: repeating x_N would leave a 60 s defect
        # (~460 km) at the end of the horizon, which the first QP step would have to undo.
        for k in range(n - age, n):
            dx[k + 1] = np.asarray(self._deviation_step(dx[k], w_guess[k], ref_c[k], ref_c[k + 1], xi)).ravel()
        z0 = layout.pack_z(dx, w_guess, _shift(plan.s, age))
        return z0, self._shift_multipliers_x(plan.lam_x, age), self._shift_multipliers_g(plan.lam_g, age)

    def _feedforward_w(self, ref_c: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Scaled RTN thrust (N, 3) that cancels the model's non-gravitational acceleration on the reference."""
        non_gravitational = np.where(self.library.gravitational_mask, 0.0, xi)
        a_c = self.library.acceleration(ref_c[:-1], non_gravitational)
        frames = local_orbital_frames(ref_c[:-1])
        return -np.einsum("kji,kj->ki", frames, a_c) / self._problem.scaling.thrust

    def _shift_multipliers_x(self, lam_x: np.ndarray, age: int) -> np.ndarray:
        layout = self._problem.layout
        z = layout.pack_z(
            _shift(layout.dx(lam_x), age), _shift(layout.w(lam_x), age), _shift(layout.s(lam_x), age)
        )
        return z

    def _shift_multipliers_g(self, lam_g: np.ndarray, age: int) -> np.ndarray:
        layout = self._problem.layout
        n = layout.horizon_steps
        # Costates: the initial-state row block and the N defect blocks are one sequence of N+1 nodes.
        costates = _shift(lam_g[: N_STATE * (n + 1)].reshape(n + 1, N_STATE), age)
        bound_rows = lam_g[N_STATE * (n + 1) :].reshape(n, layout.bound_rows_per_stage)
        return np.concatenate([costates.ravel(), _shift(bound_rows, age).ravel()])

    # --- checks ---------------------------------------------------------------------------------
    def _primal_infeasibility(self, z: np.ndarray, p: np.ndarray) -> float:
        """Largest violation of the NLP's constraints and variable bounds at z, evaluated independently."""
        if not np.all(np.isfinite(z)):
            return math.inf
        g = np.asarray(self._check_function(z, p)[1], dtype=float).ravel()
        pr = self._problem
        violation = np.concatenate([pr.lbg - g, g - pr.ubg, pr.lbz - z, z - pr.ubz, [0.0]])
        value = float(np.max(violation))
        return value if math.isfinite(value) else math.inf

    def _bound_excess(self, w: np.ndarray) -> float:
        """Relative excess of the thrust plan over its bound (0 if within)."""
        if not np.all(np.isfinite(w)):
            return math.inf
        magnitude = np.linalg.norm(w, axis=1) if self.config.bound == "norm" else np.max(np.abs(w), axis=1)
        return max(float(np.max(magnitude)) - 1.0, float(np.max(np.abs(w))) - 1.0, 0.0)

    def _clip(self, w: np.ndarray) -> np.ndarray:
        w = np.clip(w, -1.0, 1.0)
        if self.config.bound == "norm":
            w = w / np.maximum(np.linalg.norm(w, axis=1), 1.0)[:, None]
        return w

    def _rejection_reason(self, success, status, infeasibility, excess, z) -> str | None:
        cfg = self.config
        if not np.all(np.isfinite(z)):
            return "non-finite solution"
        if not success:
            return f"solver failed ({status})"
        if infeasibility > cfg.feasibility_tolerance:
            return f"primal infeasibility {infeasibility:.2e} > {cfg.feasibility_tolerance:.2e}"
        if excess > cfg.bound_tolerance:
            return f"thrust bound exceeded by {excess:.2e} (relative) > {cfg.bound_tolerance:.2e}"
        return None

    # --- failure path ---------------------------------------------------------------------------
    def _fallback(
        self, t, reason, status, success, solve_time, iterations, infeasibility, x0_c, ref_c, xi
    ) -> NmpcSolution:
        """Apply the shifted previous plan, zero thrust once it runs out; record and warn."""
        n = self.config.horizon_steps
        plan = self._plan
        w = np.zeros((n, N_CONTROL))
        age = plan.age(t, self.config.step_s) if plan is not None else n
        if 0 <= age < n:
            remaining = plan.w[age:]
            w[: remaining.shape[0]] = remaining
        self._record(t, "fallback", status, reason)
        warnings.warn(f"t={t:.1f} s: NMPC solution rejected: {reason}; applying fallback plan", NmpcFallbackWarning, stacklevel=3)
        plan_u = self._thrust_si(w, ref_c)
        dx = self._rollout_dx((x0_c - ref_c[0]) / self._d, w, ref_c, xi)
        plan_x = self._units.state_to_si(ref_c + dx * self._d)
        return NmpcSolution(
            u_si=plan_u[0].copy(),
            plan_u_si=plan_u,
            plan_x_si=plan_x,
            status=status,
            success=success,
            solve_time_s=solve_time,
            iterations=iterations,
            fallback=True,
            primal_infeasibility=infeasibility,
            t=float(t),
        )

    def _record(self, t: float, kind, status: str, detail: str) -> None:
        self.events.append(NmpcEvent(float(t), kind, status, detail))


def _shift(blocks: np.ndarray, age: int) -> np.ndarray:
    """Drop the first ``age`` rows and repeat the last row to keep the length (the shifted horizon)."""
    n = blocks.shape[0]
    if n == 0 or blocks.shape[1] == 0:
        return blocks.copy()
    return blocks[np.minimum(np.arange(age, age + n), n - 1)]  # one gather: this runs 8 times a step
