"""What one NMPC step returns, what it records when it falls back, and the NMPC's errors and warnings (SI units).

These are the controller's outcome types, apart from :class:`~controllers.control.nmpc.Nmpc` itself so that a
reader (the flight executive, the recorder through the step record) needs only them;
:mod:`controllers.control.nmpc` re-exports them as its public interface.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from controllers.kernel.compile_cache import CompilationWarning

__all__ = [
    "NmpcSolution",
    "NmpcEvent",
    "NmpcError",
    "NmpcModelMismatchError",
    "NmpcFallbackWarning",
    "NmpcCompilationWarning",
]


class NmpcError(Exception):
    """Base class of the NMPC's errors."""


class NmpcModelMismatchError(NmpcError, ValueError):
    """A model whose library does not match the one the NMPC was built for."""


class NmpcCompilationWarning(CompilationWarning):
    """The NMPC could not compile its functions and runs them uncompiled (slower, same results)."""


class NmpcFallbackWarning(RuntimeWarning):
    """A step's solution was rejected; the shifted previous plan (or zero thrust) was applied."""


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
        method: what produced the solution: 'riccati' (the Riccati step, see ``NmpcConfig.riccati_step``),
            'sqpmethod' or 'ipopt'.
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
    method: str = "sqpmethod"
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
