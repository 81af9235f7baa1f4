"""The NMPC's configuration, apart from the controller so that the OCP builder can read it without importing it.

:mod:`controllers.control.ocp` builds the optimal control problem from an :class:`NmpcConfig` and
:mod:`controllers.control.nmpc` builds the solver around it; both import this module, which imports neither.
``from controllers.control.nmpc import NmpcConfig`` still works (re-exported).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

__all__ = ["NmpcConfig", "NmpcConfigError", "QP_OPTIONS"]

BoundKind = Literal["norm", "box"]
TerminalCostKind = Literal["weighted", "lqr"]
EffortKind = Literal["l2", "l1"]
TransverseEffortKind = Literal["fixed", "fuel"]
SolverKind = Literal["sqp", "ipopt"]
PredictionKind = Literal["absolute", "differential"]
_DEFAULT_MAX_ITER = {"sqp": 20, "ipopt": 200}
QpSolverKind = Literal["qrqp", "hpipm", "osqp", "daqp"]
QP_OPTIONS: dict[str, dict] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False},
    "hpipm": {"error_on_fail": False, "hpipm.warm_start": 1},
    "osqp": {
        "error_on_fail": False,
        "warm_start_primal": True,
        "osqp.verbose": False,
        "osqp.eps_abs": 1e-9,
        "osqp.eps_rel": 1e-9,
    },
    "daqp": {"error_on_fail": False},
}


class NmpcConfigError(ValueError):
    """An invalid :class:`NmpcConfig`; ``problems`` lists (field, message) pairs, all of them at once."""

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = problems
        super().__init__("invalid NmpcConfig: " + "; ".join(f"{name}: {message}" for name, message in problems))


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
        velocity_tolerance_m_s: the same for velocity [m/s].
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
        transverse_effort: 'fixed' (the radial and cross-track effort weights as given) or 'fuel' (at each
            step, stage k's are multiplied by clip(w*_T,k / w_T,k, 1, ``transverse_effort_max_scale``), with
            w_T,k the warm start's along-track thrust and w*_T,k the thrust target's, i.e. the drag
            cancellation the weights were tuned at: thrust across the track costs |w| - w_T ~
            |w_perp|^2 / (2 w_T) of fuel, far more where the along-track thrust is small). Needs effort='l2'
            and a thrust target with along-track thrust (``guidance.feedforward``); elsewhere it does nothing.
        transverse_effort_max_scale: the largest multiplier of ``transverse_effort='fuel'``.
        l1_smoothing: epsilon of the smooth norm sqrt(|w|^2 + eps^2) - eps in the l1/norm slack row,
            relative to u_max.
        along_track_braking: whether the along-track thrust may point against the motion. False bounds it
            below by zero in station keeping (by the guidance's planned thrust where that is lower): with a
            drag to cancel, along-track thrust that varies above zero costs no fuel on average, while
            every braking impulse is fuel spent twice (once to brake, once more to cancel the drag);
            the drag itself then brakes. The bound is a solver input, so it changes nothing in the build.
        prediction: 'absolute' (track the given reference with the model's absolute motion) or
            'differential' (the reference is a natural orbit of the gravity field: predict the deviation
            from it with the model, so that the model's gravity errors cancel; see ``controllers.control.ocp``).
        solver: 'sqp' (sqpmethod, Gauss-Newton Hessian, qrqp QPs; the fast default) or 'ipopt'
            (exact Hessian; the reference for checking).
        riccati_step: with solver='sqp' and effort='l2', first take the SQP step whose QP has no active
            inequality, solved exactly by a Riccati recursion, and keep it when the NLP check at the new
            point finds every bound and inequality satisfied and the defects within sqpmethod's own
            tolerance; otherwise (a saturated plan, an active multiplier in the warm start) run
            sqpmethod. Where it is kept it is the step sqpmethod takes (to rounding), at a fraction of
            the cost (see ``controllers.control.ocp``).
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
    velocity_tolerance_m_s: float = 0.05
    terminal_cost: TerminalCostKind = "weighted"
    terminal_weight: float = 10.0
    effort_weight: float = 600.0
    effort_axis_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    transverse_effort: TransverseEffortKind = "fixed"
    transverse_effort_max_scale: float = 100.0
    l1_smoothing: float = 1e-3
    along_track_braking: bool = True
    prediction: PredictionKind = "absolute"
    solver: SolverKind = "sqp"
    qp_solver: QpSolverKind = "qrqp"
    riccati_step: bool = True
    max_iter: int | None = None
    feasibility_tolerance: float = 1e-3
    bound_tolerance: float = 1e-6
    jit: bool = True
    cache_dir: str | Path | None = None

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise NmpcConfigError(problems)

    def problems(self) -> list[tuple[str, str]]:
        """Every invalid field as (field name, what is wrong); the one place these invariants are checked."""
        problems: list[tuple[str, str]] = []
        if not (isinstance(self.horizon_steps, int) and self.horizon_steps >= 1):
            problems.append(("horizon_steps", f"must be an integer >= 1, got {self.horizon_steps!r}"))
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            problems.append(("substeps", f"must be an integer >= 1, got {self.substeps!r}"))
        if self.max_iter is not None and not (isinstance(self.max_iter, int) and self.max_iter >= 0):
            problems.append(("max_iter", f"must be None or an integer >= 0, got {self.max_iter!r}"))
        positive = {
            "step_s": self.step_s,
            "max_thrust_accel": self.max_thrust_accel,
            "position_tolerance_m": self.position_tolerance_m,
            "velocity_tolerance_m_s": self.velocity_tolerance_m_s,
            "terminal_weight": self.terminal_weight,
            "effort_weight": self.effort_weight,
            "l1_smoothing": self.l1_smoothing,
            "transverse_effort_max_scale": self.transverse_effort_max_scale,
            "feasibility_tolerance": self.feasibility_tolerance,
            "bound_tolerance": self.bound_tolerance,
        }
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                problems.append((name, f"must be a positive finite number, got {value!r}"))
        axes = tuple(self.effort_axis_weights) if np.ndim(self.effort_axis_weights) == 1 else ()
        if len(axes) != 3 or not all(isinstance(a, (int, float)) and math.isfinite(a) and a > 0.0 for a in axes):
            problems.append(
                (
                    "effort_axis_weights",
                    f"must be three positive finite numbers (R, T, N), got {self.effort_axis_weights!r}",
                )
            )
        elif self.effort == "l1" and self.bound == "norm" and len(set(axes)) != 1:
            problems.append(
                (
                    "effort_axis_weights",
                    'must be equal with effort = "l1" and bound = "norm" (one fuel slack bounds |u|)',
                )
            )
        if not isinstance(self.along_track_braking, bool):
            problems.append(("along_track_braking", f"must be true or false, got {self.along_track_braking!r}"))
        if not isinstance(self.riccati_step, bool):
            problems.append(("riccati_step", f"must be true or false, got {self.riccati_step!r}"))
        if self.terminal_cost == "lqr" and self.effort != "l2":
            problems.append(
                ("terminal_cost", '"lqr" needs effort = "l2" (the Riccati equation prices a quadratic effort)')
            )
        if self.transverse_effort == "fuel" and self.effort != "l2":
            problems.append(("transverse_effort", '"fuel" needs effort = "l2" (it reweighs the quadratic effort)'))
        choices = {
            "transverse_effort": ("fixed", "fuel"),
            "bound": ("norm", "box"),
            "effort": ("l2", "l1"),
            "solver": ("sqp", "ipopt"),
            "qp_solver": tuple(QP_OPTIONS),
            "prediction": ("absolute", "differential"),
            "terminal_cost": ("weighted", "lqr"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                problems.append((name, f"must be one of {allowed}, got {getattr(self, name)!r}"))
        return problems

    @property
    def primal_tolerance(self) -> float:
        """sqpmethod's stopping tolerance on the primal infeasibility, well inside the acceptance check
        (``feasibility_tolerance``); the Riccati step is kept only within it too."""
        return 1e-3 * self.feasibility_tolerance

    @property
    def uses_riccati_step(self) -> bool:
        """Whether :meth:`Nmpc.solve` tries the Riccati step first (it needs sqpmethod's QP without slacks)."""
        return self.riccati_step and self.solver == "sqp" and self.effort == "l2"

    @property
    def iteration_limit(self) -> int:
        return _DEFAULT_MAX_ITER[self.solver] if self.max_iter is None else self.max_iter
