"""A fast CasADi NMPC for station keeping on an identified (SINDy) acceleration model.

The optimal control problem is built once per :class:`NmpcConfig` (see :mod:`controllers.control.ocp` for the
formulation); the model coefficients, the state estimate and the reference trajectory are NLP
*parameters*, so an online model update never rebuilds or recompiles anything. The construction (the OCP,
its solver and the arrays a step works in) is :mod:`controllers.control.nmpc_workspace`, the outcome types
:mod:`controllers.control.nmpc_solution`; this module is the step. Typical use, once per control step::

    nmpc = Nmpc(library, NmpcConfig(max_thrust_accel=2e-4))
    solution = nmpc.solve(t, x_estimate_si, reference_si, model)   # reference_si: (N+1, 6) [m, m/s]
    plant.step(60.0, solution.u_si)

Every solution is checked before it is applied, whatever the solver reports: solver status, primal
feasibility of the shooting constraints (re-evaluated here) and the thrust bound (clipped within a
tolerance, rejected beyond). A rejected step applies the shifted previous plan (zero thrust once it runs
out), is recorded in :attr:`Nmpc.events` with a :class:`NmpcFallbackWarning`, and the next step starts
afresh from the shifted plan.

A step allocates almost nothing: the solver reads and writes arrays allocated once, through a
:meth:`casadi.Function.buffer` (CasADi's keyword call converts every argument and allocates and zeroes the
solver's whole work vector, 4 MB at N = 20 and 54 MB at N = 80, on every call; ``solver_call='kwargs'``
keeps that path as the reference), and so do the independent feasibility evaluation, the warm start's
tail propagation and the rotation of the plan into inertial thrust. The numbers are the keyword call's.

A time-dependent library (a rotating small body's C22, the Sun line of SRP; see the time seam of
:mod:`controllers.kernel.library`) needs the time in every model evaluation: :meth:`Nmpc.solve` writes
``t - library_epoch`` into the OCP's runtime parameter t0 (so a new time, like new coefficients, rebuilds
nothing), and the rollouts, the warm start's tail, the cold start's feed-forward and :meth:`Nmpc.predict`
evaluate each stage at its own time. A time-free (Earth) library takes none of these paths.

Public interfaces are SI (m, m/s, m/s^2, s); canonical units only inside.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from controllers.control.config import NmpcConfig
from controllers.control.nmpc_solution import (
    NmpcCompilationWarning,
    NmpcError,
    NmpcEvent,
    NmpcFallbackWarning,
    NmpcModelMismatchError,
    NmpcSolution,
)
from controllers.control.nmpc_workspace import NmpcWorkspace, _bind_arg, _bind_res
from controllers.control.ocp import N_CONTROL, N_STATE, hcw_cost_to_go
from controllers.kernel.compile_cache import CompiledFunctions
from controllers.kernel.frames import rtn_matrices
from controllers.kernel.library import CandidateLibrary, SindyModel, TimeRequiredError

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

SolverCall = Literal["buffer", "kwargs"]
_DEFAULT_CONFIG = NmpcConfig()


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
        return round((t - self.t) / step_s)


class Nmpc(NmpcWorkspace):
    """Nonlinear MPC on a :class:`~controllers.kernel.library.CandidateLibrary` model with runtime coefficients.

    Args:
        library: the candidate library whose coefficient vector the models carry.
        config: controller configuration.
        solver_call: how :meth:`solve` calls the compiled solver. 'buffer' (default) evaluates it through a
            :meth:`casadi.Function.buffer` on arrays allocated once, whose work vector is allocated once
            too; 'kwargs' is CasADi's keyword call ``solver(x0=..., p=..., ...)``, which converts every
            argument and allocates and zeroes the solver's whole work vector (4 MB at N = 20, 54 MB at
            N = 80) on every call. Both give the same solution; 'kwargs' is kept as the reference.
        library_epoch: the solve time [s] of the library's epoch (where theta = theta0 for a rotating body),
            as the navigation filter's; only a time-dependent library uses it: its model time is
            ``t - library_epoch``.
    """

    def __init__(
        self,
        library: CandidateLibrary,
        config: NmpcConfig = _DEFAULT_CONFIG,
        *,
        solver_call: SolverCall = "buffer",
        library_epoch: float = 0.0,
    ) -> None:
        if not isinstance(config, NmpcConfig):
            raise TypeError(f"config must be an NmpcConfig, got {type(config).__name__}")
        if solver_call not in ("buffer", "kwargs"):
            raise ValueError(f"solver_call must be 'buffer' or 'kwargs', got {solver_call!r}")
        if not math.isfinite(library_epoch):
            raise ValueError(f"library_epoch must be a finite time in seconds, got {library_epoch!r}")
        self.library = library
        self.library_epoch = float(library_epoch)
        self._timed = library.time_dependent
        self.config = config
        self.solver_call: SolverCall = solver_call
        self.events: list[NmpcEvent] = []
        self.compiled: CompiledFunctions | None = None
        self._build_count = 0
        self._plan: _Plan | None = None  # last accepted solution: the fallback plan
        self._warm: _Plan | None = None  # last iterate (accepted or not): the warm start
        self._build()

    # --- construction (the arrays and the solver: controllers.control.nmpc_workspace) --------------
    @property
    def build_count(self) -> int:
        """How many times this controller built its NLP solver (1 unless the configuration changed)."""
        return self._build_count

    @property
    def solver(self) -> ca.Function:
        """The CasADi NLP solver object (the same object for the controller's lifetime)."""
        return self._solver

    # --- public API -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the warm start and the fallback plan (e.g. after a large state jump)."""
        self._plan = None
        self._warm = None

    def predict(
        self, x0_si: np.ndarray, plan_u_si: np.ndarray, model: SindyModel, t: float | None = None
    ) -> np.ndarray:
        """The model's prediction (N+1, 6) [m, m/s] of a thrust plan (N, 3) [m/s^2] from ``x0_si`` at time ``t``
        [s] (the solve time; required for a time-dependent library, ignored otherwise)."""
        self._check_model(model)
        u = self._units
        x0_c = u.state_to_canonical(np.asarray(x0_si, dtype=float).reshape(N_STATE))
        plan_c = u.acceleration_to_canonical(np.asarray(plan_u_si, dtype=float).reshape(-1, N_CONTROL))
        if plan_c.shape[0] != self.config.horizon_steps:
            raise ValueError(f"plan_u_si must have {self.config.horizon_steps} rows, got {plan_c.shape[0]}")
        times = None
        if self._timed:
            if t is None:
                raise TimeRequiredError(
                    "Nmpc.predict: the library is time-dependent; pass t, the time [s] of x0_si "
                    f"(the model time is t - library_epoch, library_epoch = {self.library_epoch} s)"
                )
            times = self._horizon_times(float(t))
        return u.state_to_si(self._rollout_c(x0_c, plan_c, model.coefficients, times))

    def solve(
        self,
        t: float,
        x0_si: np.ndarray,
        reference_si: np.ndarray,
        model: SindyModel,
        *,
        target_si: np.ndarray | None = None,
        thrust_target_rtn_si: np.ndarray | None = None,
        effort_scale: float = 1.0,
        disturbance_rtn_si: np.ndarray | None = None,
    ) -> NmpcSolution:
        """One NMPC step.

        Args:
            t: current time [s]; the warm start shifts by the control steps elapsed since the last plan.
            x0_si: state estimate [r, v] (6,) [m, m/s].
            reference_si: reference states at t, t + step, ..., t + N step, shape (N+1, 6) [m, m/s]. With
                ``prediction='differential'`` it must be a natural orbit of the model's gravity field.
            model: the prediction model (its library must match the controller's).
            target_si: the deviation from the reference to track at those nodes, (N+1, 6) inertial
                [m, m/s] (a guidance plan); None tracks the reference itself.
            thrust_target_rtn_si: the thrust that flies that deviation, (N, 3) [m/s^2] in the reference's
                RTN frame; the effort is priced on the difference from it. None: zero.
            effort_scale: multiplier (> 0) of the effort weight for this step (the noise-aware rule).
            disturbance_rtn_si: a known acceleration the model lacks, (N, 3) [m/s^2] in the reference's RTN
                frame, added to the thrust in the prediction (a transfer's planned disturbance). None: zero.

        Returns:
            The checked solution; ``u_si`` is safe to apply for one control step.

        Raises:
            ValueError: badly shaped or non-finite inputs.
            NmpcModelMismatchError: the model belongs to another library.
        """
        t = float(t)
        x0_c, ref_c = self._canonical_inputs(x0_si, reference_si)  # views of the parameter vector p
        if self._timed:
            self._stage_times[:] = self._horizon_times(t)
            self._p_t0[0] = self._stage_times[0]
        self._set_target(target_si, thrust_target_rtn_si, effort_scale)
        self._set_disturbance(disturbance_rtn_si)
        if self.config.terminal_cost == "lqr":
            self._set_cost_to_go(ref_c[-1])
        self._check_model(model)
        xi = self._p_xi
        xi[:] = model.coefficients
        self._initial_guess(t, x0_c, ref_c, xi)  # written into the solver's x0, lam_x0, lam_g0
        if self.config.transverse_effort == "fuel":
            self._weigh_transverse_effort()

        solve_time, infeasibility = self._run_riccati_step()
        if math.isnan(infeasibility):  # not tried, or not kept: the full solver from the same warm start
            sqp_time, stats = self._run_solver()
            solve_time += sqp_time
            status = str(stats.get("return_status", "unknown"))
            success = bool(stats.get("success", False))
            iterations = int(stats.get("iter_count", -1))
            method = self._method
            infeasibility = self._primal_infeasibility()
        else:
            status, success, iterations, method = "Solve_Succeeded", True, 1, "riccati"
        # A non-finite z makes the violation NaN or inf, so a finite infeasibility proves z finite.
        finite = math.isfinite(infeasibility) or bool(np.isfinite(self._outputs["x"]).all())
        w = self._z_w.copy()
        excess = self._bound_excess(w) if finite else math.inf
        reason = self._rejection_reason(success, status, infeasibility, excess, finite)
        iterate = self._as_plan(t, ref_c, w) if finite else None
        if reason is not None or iterate is None:  # (no iterate: rejected as non-finite)
            # A rejected iterate is never applied, but it is the best warm start: the next step continues
            # the iterations from it (otherwise a hard cold start would fail forever).
            self._warm = iterate
            return self._fallback(
                t, reason, status, success, solve_time, iterations, infeasibility, x0_c, ref_c, xi, method
            )

        # An excess within bound_tolerance is the solver's own tolerance on an active bound: project it
        # onto the bound and report it in the solution (routine while saturated, so no warning).
        clipped = excess > 0.0
        if clipped:
            w = self._clip(w)
            iterate.w = w
        self._plan = self._warm = iterate
        plan_u = self._thrust_si(w)
        return NmpcSolution(
            u_si=plan_u[0].copy(),
            plan_u_si=plan_u,
            plan_x_si=iterate.states_c * self._state_units,  # CanonicalUnits.state_to_si in one product
            status=status,
            success=success,
            solve_time_s=solve_time,
            iterations=iterations,
            fallback=False,
            primal_infeasibility=infeasibility,
            method=method,
            clipped=clipped,
            bound_excess=excess,
            t=t,
        )

    # --- the solver call ------------------------------------------------------------------------
    def _run_riccati_step(self) -> tuple[float, float]:
        """Try the Riccati step from ``_inputs`` into ``_outputs``; returns its wall time [s] and the primal
        infeasibility of its point, or NaN when it was not tried or not kept.

        It is kept when the NLP, re-evaluated at the new point, satisfies every bound and inequality row
        and has its defects within sqpmethod's own tolerance: then it is the step sqpmethod would take,
        and where sqpmethod would stop (its QP at the warm start has the same solution, with the
        inequalities inactive). The dual residual at the new point, (J(z+) - J(z))^T lam, is not
        evaluated; it is second order in the step (the cost is quadratic, so its gradient is exact).
        """
        if self._riccati is None or self._inputs["lam_x0"].any() or self._lam_g0_bounds.any():
            return 0.0, math.nan
        start = time.perf_counter()
        self._riccati_trigger()
        solve_time = time.perf_counter() - start
        infeasibility = self._primal_infeasibility()
        if not infeasibility <= self.config.primal_tolerance:  # (NaN too)
            return solve_time, math.nan
        self._outputs["lam_x"].fill(0.0)
        return solve_time, infeasibility

    def _run_solver(self) -> tuple[float, dict]:
        """Solve from ``_inputs`` into ``_outputs``; returns the wall time of the call [s] and the solver's stats."""
        if self.solver_call == "buffer":
            start = time.perf_counter()
            self._solver_trigger()
            solve_time = time.perf_counter() - start
            return solve_time, self._solver_buffer.stats()
        inputs = self._inputs
        start = time.perf_counter()
        result = self._solver(
            x0=inputs["x0"], p=inputs["p"], lam_x0=inputs["lam_x0"], lam_g0=inputs["lam_g0"], **self._bounds
        )
        solve_time = time.perf_counter() - start
        for name, out in self._outputs.items():
            out[:] = np.asarray(result[name], dtype=float).ravel()
        return solve_time, self._solver.stats()

    def _thrust_si(self, w: np.ndarray) -> np.ndarray:
        """Inertial thrust acceleration (N, 3) [m/s^2] of a scaled RTN plan w (N, 3) on this step's reference.

        The same numbers as ``acceleration_to_si(einsum('kij,kj->ki', rtn_matrices(ref_c[:-1]), w) * u_max)``
        (see :func:`~controllers.control.ocp.plan_thrust_function`), in one call instead of ~80 us of NumPy.
        """
        w = np.ascontiguousarray(w, dtype=float)
        u = np.empty_like(w)
        _bind_arg(self._thrust_buffer, 1, w)
        _bind_res(self._thrust_buffer, 0, u)
        self._thrust_trigger()
        return u

    # --- input handling -------------------------------------------------------------------------
    def _canonical_inputs(self, x0_si: np.ndarray, reference_si: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Checks the inputs and writes them, canonical, into the parameter vector; returns those views."""
        n = self.config.horizon_steps
        x0 = np.asarray(x0_si, dtype=float).reshape(-1)
        ref = np.asarray(reference_si, dtype=float)
        if x0.shape != (N_STATE,):
            raise ValueError(f"x0_si must have 6 entries [r, v], got shape {np.shape(x0_si)}")
        if ref.shape != (n + 1, N_STATE):
            raise ValueError(f"reference_si must have shape ({n + 1}, 6), got {ref.shape}")
        # CanonicalUnits.state_to_canonical (r / DU, v / VU), written in place. Non-finite values stay
        # non-finite, so the converted values are checked (one that overflows is as unusable).
        x0_c, ref_c = self._p_x0, self._p_ref
        np.divide(x0, self._state_units, out=x0_c)
        np.divide(ref, self._state_units, out=ref_c)
        if not np.isfinite(self._p_states).all():
            raise ValueError("x0_si and reference_si must be finite")
        return x0_c, ref_c

    def _set_target(self, target_si: np.ndarray | None, thrust_rtn_si: np.ndarray | None, effort_scale: float) -> None:
        """Writes the scaled target deviation and thrust and the effort scale into p (checked)."""
        scale = float(effort_scale)
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(f"effort_scale must be a positive finite number, got {effort_scale!r}")
        self._p_effort.fill(scale)
        if thrust_rtn_si is None:
            self._p_target_w.fill(0.0)
        else:
            thrust = np.asarray(thrust_rtn_si, dtype=float)
            if thrust.shape != self._p_target_w.shape or not np.isfinite(thrust).all():
                raise ValueError(f"thrust_target_rtn_si must be finite with shape {self._p_target_w.shape}")
            np.divide(thrust, self._thrust_scale[0] * self._thrust_scale[1], out=self._p_target_w)
        if not self.config.along_track_braking:
            # No thrust against the motion, except where the guidance's plan brakes (a phasing).
            np.minimum(self._p_target_w[:, 1], 0.0, out=self._lbx_along)
            self._lower_along[:] = self._lbx_along
        if target_si is None:
            self._p_target.fill(0.0)
            return
        target = np.asarray(target_si, dtype=float)
        if target.shape != self._p_target.shape:
            raise ValueError(f"target_si must have shape {self._p_target.shape}, got {target.shape}")
        if not np.isfinite(target).all():
            raise ValueError("target_si must be finite")
        np.divide(target, self._state_units * self._d, out=self._p_target)

    def _weigh_transverse_effort(self) -> None:
        """Multiplies stage k's radial and cross-track effort by clip(w*_T,k / w_T,k, 1, max): the fuel of
        thrust across the track is |w| - w_T ~ |w_perp|^2 / (2 w_T), so its price per unit of the l2 effort
        grows as the along-track thrust w_T (the warm start's) falls below the target's w*_T (the drag
        cancellation, at which the weights were tuned), and is first order, the most it can be, at w_T = 0.
        Stages whose target has no positive along-track thrust keep their weights."""
        along = self._z0_w[:, 1]
        target = self._p_target_w[:, 1]
        limit = self.config.transverse_effort_max_scale
        ratio = np.divide(target, np.maximum(along, target / limit), out=np.ones_like(target), where=target > 0.0)
        np.clip(ratio, 1.0, limit, out=ratio)
        self._p_effort[:, 0] *= ratio
        self._p_effort[:, 2] *= ratio

    def _set_disturbance(self, disturbance_rtn_si: np.ndarray | None) -> None:
        """Writes the scaled disturbance (N, 3) RTN into p (checked); None: zero."""
        if disturbance_rtn_si is None:
            self._p_delta.fill(0.0)
            return
        dist = np.asarray(disturbance_rtn_si, dtype=float)
        if dist.shape != self._p_delta.shape or not np.isfinite(dist).all():
            raise ValueError(f"disturbance_rtn_si must be finite with shape {self._p_delta.shape}")
        np.divide(dist, self._thrust_scale[0] * self._thrust_scale[1], out=self._p_delta)

    def _set_cost_to_go(self, ref_c: np.ndarray) -> None:
        """The LQR terminal matrix at the reference's own orbital rate |r x v| / |r|^2 at the horizon's end,
        recomputed only when that rate moves by more than 1e-6 (relative): a circular reference never does."""
        r, v = ref_c[0:3], ref_c[3:6]
        h = np.cross(r, v)
        rate = math.sqrt(float(h @ h)) / float(r @ r)
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError("the reference's orbital rate at the horizon's end is not a positive number")
        if abs(rate - self._lqr_rate) <= 1e-6 * rate:
            return
        p = hcw_cost_to_go(self.library, self.config, self._problem.scaling, mean_motion=rate)
        self._p_lqr[:] = p.ravel()
        self._lqr_rate = rate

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
    def _as_plan(self, t: float, ref_c: np.ndarray, w: np.ndarray) -> _Plan:
        """The solver's iterate (in ``_outputs``) as a plan; copies what the next call overwrites."""
        return _Plan(
            states_c=ref_c + self._z_dx * self._d,
            w=w,
            s=self._z_s.copy(),
            lam_x=self._outputs["lam_x"].copy(),
            lam_g=self._outputs["lam_g"].copy(),
            t=t,
        )

    def _horizon_times(self, t: float) -> np.ndarray:
        """The control stages' start times (N,), SI seconds since the library epoch, for a solve at ``t`` [s]."""
        if not math.isfinite(t):
            raise ValueError(f"t must be a finite time [s] for a time-dependent library, got {t!r}")
        return (t - self.library_epoch) + np.arange(self.config.horizon_steps) * self.config.step_s

    def _rollout_c(
        self, x0_c: np.ndarray, w_or_u_c: np.ndarray, xi: np.ndarray, times: np.ndarray | None = None
    ) -> np.ndarray:
        """States (N+1, 6) from x0 under canonical thrust (N, 3) (``times``: the stages' starts, timed library)."""
        args = [x0_c, w_or_u_c.T, np.repeat(xi[:, None], self.config.horizon_steps, 1)]
        if self._timed:
            args.append(np.asarray(times, dtype=float)[None, :])
        xs = np.asarray(self._rollout(*args))
        return np.vstack([x0_c, xs.T])

    def _rollout_dx(self, dx0: np.ndarray, w: np.ndarray, ref_c: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Scaled deviations (N+1, 6) from dx0 under scaled thrust w (N, 3), as the shooting constraints predict
        (with this step's disturbance)."""
        n = self.config.horizon_steps
        args = [dx0, w.T, ref_c[:-1].T, ref_c[1:].T, np.repeat(xi[:, None], n, 1), self._p_delta.T]
        if self._timed:
            args.append(self._stage_times[None, :])
        xs = self._deviation_rollout(*args)
        return np.vstack([dx0, np.asarray(xs).T])

    def _initial_guess(self, t: float, x0_c: np.ndarray, ref_c: np.ndarray, xi: np.ndarray) -> None:
        """Writes the initial guess and multipliers into the solver's x0, lam_x0 and lam_g0."""
        layout = self._problem.layout
        n = layout.horizon_steps
        inputs = self._inputs
        dx0 = (x0_c - ref_c[0]) / self._d
        # Prefer the last accepted plan; the last (rejected) iterate only when no accepted plan covers
        # this step, e.g. a hard cold start, whose SQP iterations then continue from step to step.
        plan, age = None, 0
        for candidate in (self._plan, self._warm):
            if candidate is not None:
                age = candidate.age(t, self.config.step_s)
                if 0 <= age < n:
                    plan = candidate
                    break
        if plan is None:
            # Cold start: the rollout, from the estimate, of the thrust that cancels the model's
            # non-gravitational acceleration along the reference (clipped to the bound). It is dynamically
            # feasible and, unlike w = 0, gives the first QP a linearisation of the norm bound that is not
            # vacuous; a saturating drag then starts on the bound instead of far outside it.
            w = self._clip(self._feedforward_w(ref_c, xi))
            if layout.slacks_per_stage == 1:
                s = np.linalg.norm(w, axis=1, keepdims=True)
            else:
                s = np.abs(w) if layout.slacks_per_stage == 3 else np.zeros((n, 0))
            inputs["x0"][:] = layout.pack_z(self._rollout_dx(dx0, w, ref_c, xi), w, s)
            inputs["lam_x0"].fill(0.0)
            inputs["lam_g0"].fill(0.0)
            return
        nodes, stages, lam_x_index, lam_g_index = self._shift_indices(age)
        # The shifted plan, gathered straight into z0: dx = (x_shifted - x_ref)/D, w, s.
        dx, w = self._z0_dx, self._z0_w
        np.take(plan.states_c, nodes, axis=0, out=dx)
        np.subtract(dx, ref_c, out=dx)
        np.divide(dx, self._d, out=dx)
        dx[0] = dx0
        np.take(plan.w, stages, axis=0, out=w)
        if layout.slacks_per_stage:
            np.take(plan.s, stages, axis=0, out=self._z0_s)
        # The padded tail must be dynamically consistent: repeating x_N would leave a 60 s defect
        # (~460 km) at the end of the horizon, which the first QP step would have to undo.
        for k in range(n - age, n):
            self._bind_step(k)
            self._step_trigger()
        # Multipliers shift the same way. Costates: the initial-state row block and the N defect blocks
        # are one sequence of N+1 nodes; the bound rows' and the variables' multipliers shift by stage.
        np.take(plan.lam_x, lam_x_index, out=inputs["lam_x0"])
        np.take(plan.lam_g, lam_g_index, out=inputs["lam_g0"])

    def _bind_step(self, k: int) -> None:
        """Bind the tail's shooting interval to stage k: (dx_k, w_k, x_ref,k, x_ref,k+1) of z0 and p -> dx_k+1."""
        if k != self._step_bound:  # in steady state (age 1) always the last stage: bound once
            step, dx = self._step_buffer, self._z0_dx
            _bind_arg(step, 0, dx[k])
            _bind_arg(step, 1, self._z0_w[k])
            _bind_arg(step, 2, self._p_ref[k])
            _bind_arg(step, 3, self._p_ref[k + 1])
            if self._timed:
                _bind_arg(step, 6, self._stage_times[k : k + 1])
            _bind_res(step, 0, dx[k + 1])
            self._step_bound = k

    def _shift_indices(self, age: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Gathers of the horizon shift by ``age`` steps (see :func:`_shift_rows`), computed once per age.

        Returns the node rows (N+1,), the stage rows (N,), and the flat gathers of the z-shaped and the
        g-shaped multiplier vectors.
        """
        cached = self._shift_cache.get(age)
        if cached is None:
            layout = self._problem.layout
            n, slacks, rows = layout.horizon_steps, layout.slacks_per_stage, layout.bound_rows_per_stage
            nodes = _shift_rows(n + 1, age)
            stages = _shift_rows(n, age)

            def flat(block_rows: np.ndarray, width: int, offset: int) -> np.ndarray:
                return (offset + block_rows[:, None] * width + np.arange(width)).ravel()

            lam_x_index = np.concatenate(
                [
                    flat(nodes, N_STATE, 0),
                    flat(stages, N_CONTROL, layout.n_dx),
                    flat(stages, slacks, layout.n_dx + layout.n_w),
                ]
            )
            lam_g_index = np.concatenate([flat(nodes, N_STATE, 0), flat(stages, rows, N_STATE * (n + 1))])
            cached = self._shift_cache[age] = (nodes, stages, lam_x_index, lam_g_index)
        return cached

    def _feedforward_w(self, ref_c: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Scaled RTN thrust (N, 3) that cancels the model's non-gravitational acceleration on the reference."""
        non_gravitational = np.where(self.library.gravitational_mask, 0.0, xi)
        times = self._units.time_to_canonical(self._stage_times) if self._timed else None
        a_c = self.library.acceleration(ref_c[:-1], non_gravitational, times)
        frames = rtn_matrices(ref_c[:-1])
        return -np.einsum("kji,kj->ki", frames, a_c) / self._problem.scaling.thrust

    # --- checks ---------------------------------------------------------------------------------
    def _primal_infeasibility(self) -> float:
        """Largest violation of the NLP's constraints and variable bounds at the solver's z, evaluated independently.

        The oracle re-evaluates g at z into ``_gz[:n_g]`` (z is ``_gz[n_g:]``); the violation is then
        max([lbg | lbz] - [g | z], [g | z] - [ubg | ubz], 0), and inf unless that is a finite number (a
        NaN or infinite entry of z or g makes an entry NaN or +inf: inf - inf, -inf - -inf, inf - u).
        """
        self._check_trigger()
        gz, m, violation = self._gz, self._gz.size, self._violation
        np.subtract(self._lower, gz, out=violation[:m])
        np.subtract(gz, self._upper, out=violation[m:])
        value = max(float(violation.max()), 0.0)  # a NaN comes first and stays: inf below
        return value if math.isfinite(value) else math.inf

    def _bound_excess(self, w: np.ndarray) -> float:
        """Relative excess of the (finite) thrust plan over its bound (0 if within): per stage |w_k| (norm)
        or max_i |w_k,i| (box), and max |w_k,i| for the variable box."""
        largest = float(np.abs(w).max())
        if self.config.bound == "norm":
            # max_k np.linalg.norm(w, axis=1)[k], which is sqrt(add.reduce(w * w, axis=1)); sqrt is monotonic
            # and correctly rounded, so it commutes with the max.
            magnitude = math.sqrt(float(np.add.reduce(w * w, axis=1).max()))
        else:
            magnitude = largest
        return max(magnitude - 1.0, largest - 1.0, 0.0)

    def _clip(self, w: np.ndarray) -> np.ndarray:
        w = np.clip(w, -1.0, 1.0)
        if self.config.bound == "norm":
            w = w / np.maximum(np.linalg.norm(w, axis=1), 1.0)[:, None]
        return w

    def _rejection_reason(
        self, success: bool, status: str, infeasibility: float, excess: float, finite: bool
    ) -> str | None:
        cfg = self.config
        if not finite:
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
        self, t, reason, status, success, solve_time, iterations, infeasibility, x0_c, ref_c, xi, method
    ) -> NmpcSolution:
        """Apply the shifted previous plan, zero thrust once it runs out; record and warn."""
        n = self.config.horizon_steps
        plan = self._plan
        w = np.zeros((n, N_CONTROL))
        age = plan.age(t, self.config.step_s) if plan is not None else n
        if plan is not None and 0 <= age < n:
            remaining = plan.w[age:]
            w[: remaining.shape[0]] = remaining
        self._record(t, "fallback", status, reason)
        warnings.warn(
            f"t={t:.1f} s: NMPC solution rejected: {reason}; applying fallback plan", NmpcFallbackWarning, stacklevel=3
        )
        plan_u = self._thrust_si(w)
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
            method=method,
            t=float(t),
        )

    def _record(self, t: float, kind, status: str, detail: str) -> None:
        self.events.append(NmpcEvent(float(t), kind, status, detail))


def _shift_rows(n: int, age: int) -> np.ndarray:
    """Row gather of the shifted horizon: drop the first ``age`` of ``n`` rows, repeat the last to keep the length."""
    return np.minimum(np.arange(age, age + n), n - 1)
