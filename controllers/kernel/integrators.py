"""Fixed-step integrators for the symbolic (CasADi) dynamics of the navigation filter and the NMPC.

One classical Runge-Kutta 4 step (Butcher 1964; e.g. Montenbruck and Gill, *Satellite Orbits*, 4.1) is written
here once, for any rate function ``rate(x) -> dx/dt``; the filter and the NMPC wrap it with their own states.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, TypeVar

__all__ = ["rk4_step", "rk4_step_timed", "rk4"]

_V = TypeVar("_V", bound="VectorLike")


class VectorLike(Protocol):
    """What RK4 needs of a state: sums, products and scaling by numbers (CasADi SX/MX, ndarray, float)."""

    def __add__(self: _V, other: _V, /) -> _V: ...

    def __mul__(self: _V, other: _V, /) -> _V: ...

    def __rmul__(self: _V, other: float, /) -> _V: ...

    def __truediv__(self: _V, other: float, /) -> _V: ...


X = TypeVar("X", bound=VectorLike)


def rk4_step(rate: Callable[[X], X], x: X, h: float | X) -> X:
    """x(t + h) by one RK4 step of dx/dt = rate(x) (autonomous; inputs are held constant over the step).

    The step ``h`` is a number or, for a symbolic step, an expression of the state's type.
    """
    k1 = rate(x)
    k2 = rate(x + 0.5 * h * k1)
    k3 = rate(x + 0.5 * h * k2)
    k4 = rate(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step_timed(rate: Callable[[X, Any], X], x: X, t: Any, h: Any) -> X:
    """x(t + h) by one RK4 step of the non-autonomous dx/dt = rate(x, t): the stages at t, t + h/2 (twice)
    and t + h (Butcher 1964). ``t`` and ``h`` are numbers or symbolic scalars."""
    half = 0.5 * h
    k1 = rate(x, t)
    k2 = rate(x + half * k1, t + half)
    k3 = rate(x + half * k2, t + half)
    k4 = rate(x + h * k3, t + h)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4(rate: Callable[[X], X], x: X, step: float, substeps: int) -> X:
    """x(t + step) by ``substeps`` equal RK4 steps."""
    h = step / substeps
    for _ in range(substeps):
        x = rk4_step(rate, x, h)
    return x
