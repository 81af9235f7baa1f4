"""A documented test hook onto one :class:`~controllers.control.nmpc.Nmpc`: its compiled problem, the arrays its
solver reads and writes, its plan, and the two places where a faulty result can be injected.

The controller's interface is :meth:`Nmpc.solve` and :meth:`Nmpc.predict`, and what they return is checked and
final. Some of its properties can only be seen inside it: the terminal matrix is the cost-to-go of the
reference's own orbit, the Riccati step is the step sqpmethod takes from the same point, the warm start is the
shifted plan, and a wrong solver result is never applied (which takes a wrong result to show). Tests see these
through :class:`NmpcProbe`, one named surface, instead of the controller's private attributes, so that a change
inside the controller breaks one module, not the tests. Tools may use it too. Flight code must not: it
bypasses every check the controller makes.

Arrays are the controller's own (live) unless a docstring says *copy*: writing them changes its next solve.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import casadi as ca
import numpy as np

from controllers.control.nmpc import Nmpc, _Plan
from controllers.control.ocp import OcpProblem
from controllers.kernel.library import SindyModel

__all__ = ["NmpcProbe"]

Corruption = Callable[[Mapping[str, np.ndarray]], None]


class NmpcProbe:
    """The test hook of one controller (see the module docstring).

    Args:
        nmpc: the controller to look into.
    """

    def __init__(self, nmpc: Nmpc) -> None:
        self.nmpc = nmpc

    # --- what the controller built ----------------------------------------------------------------
    @property
    def problem(self) -> OcpProblem:
        """The OCP the controller solves: its variable and parameter ``layout`` and its ``scaling``."""
        return self.nmpc._problem

    @property
    def deviation_step(self) -> ca.Function:
        """The shooting interval of scaled deviations the warm start propagates its tail with (the compiled one
        when the controller compiled its functions)."""
        return self.nmpc._deviation_step

    # --- the solver's arrays ----------------------------------------------------------------------
    @property
    def inputs(self) -> Mapping[str, np.ndarray]:
        """The solver's inputs by name (``x0``, ``p``, ``lam_x0``, ``lam_g0``, ``lbx``, ...), live: what
        :meth:`Nmpc.solve` wrote for its last solve (the warm start in ``x0``, the parameters in ``p``)."""
        return self.nmpc._inputs

    @property
    def outputs(self) -> Mapping[str, np.ndarray]:
        """The solver's outputs by name (``x``, ``lam_g``, ``lam_x``, ...), live: the last solver call's (or the
        kept Riccati step's)."""
        return self.nmpc._outputs

    @property
    def lqr_cost_to_go(self) -> np.ndarray:
        """A copy of the terminal matrix P (6, 6) in the parameter vector (scaled deviations; set by the last
        solve with ``terminal_cost = "lqr"``)."""
        return self.nmpc._p_lqr.reshape(6, 6).copy()

    @property
    def effort_multipliers(self) -> np.ndarray:
        """A copy of the effort weight's multipliers (N, 3) per stage and RTN axis in the parameter vector."""
        return self.nmpc._p_effort.copy()

    @property
    def plan(self) -> _Plan | None:
        """The last accepted plan (the fallback plan): ``states_c`` (N+1, 6) and ``w`` (N, 3) canonical and
        scaled, the multipliers ``lam_x`` and ``lam_g``, and its time ``t`` [s]; None before the first."""
        return self.nmpc._plan

    # --- the steps of a solve, one at a time -------------------------------------------------------
    def warm_start(
        self, t: float, x0_si: np.ndarray, reference_si: np.ndarray, model: SindyModel
    ) -> tuple[np.ndarray, np.ndarray]:
        """Write the estimate and the reference into ``p`` and the initial guess into ``x0``, ``lam_x0`` and
        ``lam_g0``, as :meth:`Nmpc.solve` does before it solves, without solving. Returns the canonical
        estimate (6,) and reference (N+1, 6), views of ``p``."""
        nmpc = self.nmpc
        x0_c, ref_c = nmpc._canonical_inputs(x0_si, reference_si)
        nmpc._initial_guess(float(t), x0_c, ref_c, model.coefficients)
        return x0_c, ref_c

    def transverse_effort_multipliers(
        self, warm_w: np.ndarray, target_w: np.ndarray, effort_scale: float
    ) -> np.ndarray:
        """The effort multipliers (a copy, (N, 3)) the ``transverse_effort = "fuel"`` rule gives for a warm start's
        scaled thrust ``warm_w`` (N, 3) and the scaled thrust target ``target_w`` ((N, 3) or (3,)), from
        ``effort_scale``; the three are written into the controller's arrays, as a solve writes them."""
        nmpc = self.nmpc
        nmpc._z0_w[:] = warm_w
        nmpc._p_target_w[:] = target_w
        nmpc._p_effort.fill(effort_scale)
        nmpc._weigh_transverse_effort()
        return nmpc._p_effort.copy()

    def run_solver(self) -> tuple[float, dict]:
        """Call the solver again from the current ``inputs`` into ``outputs``, by the controller's
        ``solver_call``, with no check and no plan update. Returns the call's wall time [s] and the solver's
        stats."""
        return self.nmpc._run_solver()

    # --- fault injection ----------------------------------------------------------------------------
    def corrupt_solver(self, corrupt: Corruption) -> None:
        """From now on, every solver call of the controller is followed by ``corrupt(outputs)``: a solver that
        reports what it reported but returned what ``corrupt`` wrote (for the checks after a solve)."""
        real = self.nmpc._run_solver

        def corrupted() -> tuple[float, dict]:
            result = real()
            corrupt(self.outputs)
            return result

        vars(self.nmpc)["_run_solver"] = corrupted  # the instance's attribute shadows the method

    def corrupt_riccati_step(self, corrupt: Corruption) -> None:
        """From now on, every Riccati step of the controller is followed by ``corrupt(outputs)`` (the step's
        point is in ``outputs["x"]``), before the controller decides whether to keep it."""
        if self.nmpc._riccati is None:
            raise ValueError("this controller takes no Riccati step (NmpcConfig.uses_riccati_step is False)")
        real = self.nmpc._riccati_trigger

        def corrupted() -> None:
            real()
            corrupt(self.outputs)

        vars(self.nmpc)["_riccati_trigger"] = corrupted
