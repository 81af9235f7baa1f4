"""The NMPC's construction: its OCP built once per configuration (compiled where asked), its solver, and the
arrays every step works in, with the buffered evaluations bound to them.

:class:`NmpcWorkspace` is the half of :class:`~controllers.control.nmpc.Nmpc` that runs once, when the
controller is made; the other half (:mod:`controllers.control.nmpc`: the solve, the warm start, the checks and
the fallback) runs every step in what is allocated here. See the module docstring of
:mod:`controllers.control.nmpc` for why a step allocates almost nothing.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from controllers.control.config import QP_OPTIONS, NmpcConfig
from controllers.control.nmpc_solution import NmpcCompilationWarning
from controllers.control.ocp import N_CONTROL, N_STATE, OcpProblem, build_ocp, plan_thrust_function
from controllers.kernel.compile_cache import CompiledFunctions, compile_cached
from controllers.kernel.library import CandidateLibrary

__all__ = ["NmpcWorkspace"]


class NmpcWorkspace:
    """The construction half of :class:`~controllers.control.nmpc.Nmpc` (see the module docstring)."""

    # set by Nmpc.__init__ before it calls _build
    library: CandidateLibrary
    config: NmpcConfig
    compiled: CompiledFunctions | None
    _timed: bool
    _build_count: int

    def _build(self) -> None:
        cfg = self.config
        problem = build_ocp(self.library, cfg)
        self._problem: OcpProblem = problem
        functions = [problem.nlp, problem.jac_fg, problem.hess_lag, problem.shooting, problem.deviation_step]
        riccati = problem.riccati_step if cfg.uses_riccati_step else None
        if riccati is not None:
            functions.append(riccati)
        if cfg.jit:
            self.compiled = compile_cached(
                functions, cfg.cache_dir, prefix="nmpc", what="the NMPC", warning=NmpcCompilationWarning
            )
            if self.compiled is not None:
                functions = [self.compiled.functions[f.name()] for f in functions]
        nlp, jac_fg, hess_lag, shooting, deviation_step = functions[:5]
        self._riccati = functions[5] if riccati is not None else None
        self._check_function = nlp
        self._deviation_step = deviation_step
        self._solver = self._make_solver(problem, nlp, jac_fg, hess_lag)
        self._method = "ipopt" if cfg.solver == "ipopt" else "sqpmethod"
        self._rollout = shooting.mapaccum(cfg.horizon_steps)
        self._deviation_rollout = deviation_step.mapaccum(cfg.horizon_steps)
        self._bounds = {  # converted once: the bounds never change (keyword call)
            "lbx": ca.DM(problem.lbz), "ubx": ca.DM(problem.ubz), "lbg": ca.DM(problem.lbg), "ubg": ca.DM(problem.ubg),
        }  # fmt: skip
        self._units = self.library.units
        self._state_units = np.array([self._units.length_unit] * 3 + [self._units.velocity_unit] * 3)
        self._d = problem.scaling.state
        self._allocate(problem, nlp, deviation_step)
        self._build_count += 1

    def _allocate(self, problem: OcpProblem, nlp: ca.Function, deviation_step: ca.Function) -> None:
        """The arrays every step works in, allocated once, and the buffered evaluations bound to them.

        The solver reads its inputs from ``_inputs`` (``solve`` writes the canonical estimate, reference and
        coefficients into ``p``, the warm start into ``x0``, ``lam_x0`` and ``lam_g0``; the bounds are
        written here once) and writes its outputs into ``_outputs``. The oracle's re-evaluated g and the
        solver's x share one array ``[g | z]`` so that the feasibility check is one comparison with the
        stacked bounds ``[lbg | lbz]`` and ``[ubg | ubz]``.
        """
        layout = problem.layout
        n, n_g, n_z, n_dx, n_w = layout.horizon_steps, layout.n_g, layout.n_z, layout.n_dx, layout.n_w
        solver = self._solver
        self._inputs = {name: np.zeros(solver.nnz_in(i)) for i, name in enumerate(solver.name_in())}
        for name, value in (("lbx", problem.lbz), ("ubx", problem.ubz), ("lbg", problem.lbg), ("ubg", problem.ubg)):
            self._inputs[name][:] = value
        self._gz = np.zeros(n_g + n_z)
        self._outputs = {name: np.zeros(solver.nnz_out(i)) for i, name in enumerate(solver.name_out())}
        self._outputs["x"] = self._gz[n_g:]
        self._solver_buffer, self._solver_trigger = solver.buffer()
        for i, name in enumerate(solver.name_in()):
            _bind_arg(self._solver_buffer, i, self._inputs[name])
        for i, name in enumerate(solver.name_out()):
            _bind_res(self._solver_buffer, i, self._outputs[name])

        p, z0, z = self._inputs["p"], self._inputs["x0"], self._outputs["x"]
        self._p_states = p[: N_STATE * (n + 2)]  # [x0 | x_ref,0..N]
        self._p_x0 = p[:N_STATE]
        self._p_ref = p[N_STATE : N_STATE * (n + 2)].reshape(n + 1, N_STATE)
        self._p_xi = p[N_STATE * (n + 2) : N_STATE * (n + 2) + layout.n_coefficients]
        i_target = N_STATE * (n + 2) + layout.n_coefficients
        self._p_target = p[i_target : i_target + N_STATE * (n + 1)].reshape(n + 1, N_STATE)
        i_thrust = i_target + N_STATE * (n + 1)
        self._p_target_w = p[i_thrust : i_thrust + N_CONTROL * n].reshape(n, N_CONTROL)
        i_delta = i_thrust + N_CONTROL * n
        self._p_delta = p[i_delta : i_delta + N_CONTROL * n].reshape(n, N_CONTROL)
        i_effort = p.size - N_CONTROL * n - (1 if self._timed else 0)
        self._p_lqr = p[i_delta + N_CONTROL * n : i_effort]  # the LQR cost-to-go P, row-major (see _set_cost_to_go)
        self._lqr_rate = math.nan  # the mean motion P was computed for (canonical)
        self._p_effort = p[i_effort : i_effort + N_CONTROL * n].reshape(n, N_CONTROL)  # kappa per stage and RTN axis
        self._p_effort.fill(1.0)
        # A time-dependent library: t0 (p's last entry) and the stages' start times, SI since the library epoch.
        self._p_t0 = p[p.size - 1 :] if self._timed else np.zeros(0)
        self._stage_times = np.zeros(n)
        self._z0_dx = z0[:n_dx].reshape(n + 1, N_STATE)
        self._z0_w = z0[n_dx : n_dx + n_w].reshape(n, N_CONTROL)
        self._z0_s = z0[n_dx + n_w :].reshape(n, layout.slacks_per_stage)
        self._z_dx = z[:n_dx].reshape(n + 1, N_STATE)
        self._z_w = z[n_dx : n_dx + n_w].reshape(n, N_CONTROL)
        self._z_s = z[n_dx + n_w :].reshape(n, layout.slacks_per_stage)

        # The Riccati step reads the same x0 and p as the solver and writes its x and lam_g; it is tried only
        # when the warm start has no active inequality (zero multipliers on the bound rows and the box),
        # so that its QP is the one sqpmethod would solve.
        if self._riccati is not None:
            self._riccati_buffer, self._riccati_trigger = self._riccati.buffer()
            _bind_arg(self._riccati_buffer, 0, z0)
            _bind_arg(self._riccati_buffer, 1, p)
            _bind_res(self._riccati_buffer, 0, z)
            _bind_res(self._riccati_buffer, 1, self._outputs["lam_g"])
            self._lam_g0_bounds = self._inputs["lam_g0"][N_STATE + layout.n_defects :]

        # Independent feasibility check: the oracle (x, p) -> (f, g) at the solver's z.
        self._f_check = np.zeros(1)
        self._check_buffer, self._check_trigger = nlp.buffer()
        _bind_arg(self._check_buffer, 0, z)
        _bind_arg(self._check_buffer, 1, p)
        _bind_res(self._check_buffer, 0, self._f_check)
        _bind_res(self._check_buffer, 1, self._gz[:n_g])
        self._lower = np.concatenate([problem.lbg, problem.lbz])
        self._upper = np.concatenate([problem.ubg, problem.ubz])
        self._violation = np.empty(2 * (n_g + n_z))
        # The along-track thrust's lower bounds, in the solver's lbx and in the check's copy (strided views).
        w_t = slice(n_dx + 1, n_dx + n_w, N_CONTROL)
        self._lbx_along = self._inputs["lbx"][w_t]
        self._lower_along = self._lower[n_g:][w_t]

        # One shooting interval of the warm start's padded tail, bound to rows of z0 and p per call.
        self._step_buffer, self._step_trigger = deviation_step.buffer()
        _bind_arg(self._step_buffer, 4, self._p_xi)
        self._step_bound = -1  # the stage the other arguments are bound to (see _bind_step)

        # The thrust of a plan in m/s^2 on the reference (rows 0..N-1 of p's reference); w and u per call.
        self._thrust_scale = np.array([problem.scaling.thrust, self._units.acceleration_unit])
        self._thrust_buffer, self._thrust_trigger = plan_thrust_function(n).buffer()
        _bind_arg(self._thrust_buffer, 0, self._p_ref[:-1])
        _bind_arg(self._thrust_buffer, 2, self._thrust_scale)
        self._shift_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def _make_solver(
        self, problem: OcpProblem, nlp: ca.Function, jac_fg: ca.Function, hess_lag: ca.Function
    ) -> ca.Function:
        cfg = self.config
        common: dict[str, Any] = {"print_time": False, "calc_lam_p": False, "error_on_fail": False}
        if cfg.solver == "ipopt":
            options: dict[str, Any] = {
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
            "qpsol_options": QP_OPTIONS[cfg.qp_solver],
            "hessian_approximation": "exact",
            "hess_lag": hess_lag,
            "jac_fg": jac_fg,
            "max_iter": cfg.iteration_limit,
            "tol_pr": cfg.primal_tolerance,
            "tol_du": 1e-6,
            "max_iter_ls": 3,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
        }
        return ca.nlpsol("nmpc_sqp", "sqpmethod", nlp, options)


def _bind_arg(buffer: ca.FunctionBuffer, i: int, array: np.ndarray) -> None:
    """Bind input ``i`` of a FunctionBuffer to the memory of a C-contiguous float64 array (not a copy)."""
    buffer.set_arg(i, array.data)  # type: ignore[call-arg]  # casadi's stub lists the size the buffer carries


def _bind_res(buffer: ca.FunctionBuffer, i: int, array: np.ndarray) -> None:
    """Bind output ``i`` of a FunctionBuffer to the memory of a C-contiguous float64 array (not a copy)."""
    buffer.set_res(i, array.data)  # type: ignore[call-arg]
