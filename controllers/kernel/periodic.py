"""Harmonics of an orbit's phase, cos(k phi) and sin(k phi), k = 1..H, written once for NumPy and CasADi.

The phase phi is either

* the argument of latitude u of a state [r, v], measured in the orbit plane from the ascending node (from
  inertial x on an equatorial orbit): the Earth's day-night swing of the density comes back once per
  revolution in u; or
* the longitude lambda of the position in the frame of a rotating body, lambda = atan2(y_B, x_B) with
  r_B = R_z(-theta) r, theta = theta0 + omega t: a field fixed in the body comes back at the body's rotation
  relative to the orbit.

The navigation filter's periodic empirical accelerations (``NavigationConfig.periodic_harmonics``) are
sum_k c_k cos(k phi) + s_k sin(k phi); the guidance forecasts the along-track part of the same sum along its
reference. Each phase is written once: the same code runs on (n, 3) NumPy arrays (n states) and on one
symbolic CasADi state, through the few vector operations of :class:`_Vectors`. The multiples follow from
cos phi, sin phi by the angle-addition recurrence, cos (k+1) phi = cos k phi cos phi - sin k phi sin phi,
sin (k+1) phi = sin k phi cos phi + cos k phi sin phi.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "argument_of_latitude_phase",
    "body_longitude_phase",
    "phase_harmonics",
    "periodic_harmonics",
    "body_longitude_harmonics",
]

# A tiny inertial-x part of the node direction keeps the argument of latitude defined (as the true longitude)
# on an equatorial orbit, where the node line is not; at the 96.6 deg of vleo-sso it moves u by 1e-9 rad.
_NODE_FALLBACK = 1e-9


@dataclass(frozen=True)
class _Vectors:
    """The vector operations of one backend: NumPy on rows of (n, 3) arrays, or CasADi on a (3, 1) vector."""

    cross: Callable[[Any, Any], Any]
    norm: Callable[[Any], Any]  # one value per vector: (n,) or a scalar
    dot: Callable[[Any, Any], Any]
    component: Callable[[Any, int], Any]  # (n,) or a scalar
    per_vector: Callable[[Any, Any], Any]  # vectors divided by one value each
    in_xy_plane: Callable[[Any, Any], Any]  # the vector(s) (x, y, 0)
    cos: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]


_NUMPY = _Vectors(
    cross=np.cross,
    norm=lambda a: np.linalg.norm(a, axis=1),
    dot=lambda a, b: np.einsum("ij,ij->i", a, b),
    component=lambda a, i: a[:, i],
    per_vector=lambda a, s: a / s[:, None],
    in_xy_plane=lambda x, y: np.stack([x, y, np.zeros(len(x))], axis=1),
    cos=np.cos,
    sin=np.sin,
    sqrt=np.sqrt,
)
_CASADI = _Vectors(
    cross=ca.cross,
    norm=ca.norm_2,
    dot=ca.dot,
    component=lambda a, i: a[i],
    per_vector=lambda a, s: a / s,
    in_xy_plane=lambda x, y: ca.vertcat(x, y, 0.0),
    cos=ca.cos,
    sin=ca.sin,
    sqrt=ca.sqrt,
)


def _backend(a: Any) -> tuple[_Vectors, Any]:
    if isinstance(a, (ca.SX, ca.MX)):
        return _CASADI, a
    return _NUMPY, np.atleast_2d(np.asarray(a, dtype=float))


def argument_of_latitude_phase(r: Any, v: Any) -> tuple[Any, Any]:
    """(cos u, sin u) of the argument of latitude u of states (r, v): NumPy (n, 3) or (3,) [m, m/s], giving
    (n,) each, or one symbolic CasADi position and velocity (3, 1), giving scalars."""
    b, r = _backend(r)
    v = v if b is _CASADI else np.atleast_2d(np.asarray(v, dtype=float))
    h = b.cross(r, v)
    h_norm = b.norm(h)
    # The ascending node's direction z x h, with the equatorial fallback.
    node = b.in_xy_plane(-b.component(h, 1) + _NODE_FALLBACK * h_norm, b.component(h, 0))
    p = b.per_vector(node, b.norm(node))
    q = b.cross(b.per_vector(h, h_norm), p)
    r_norm = b.norm(r)
    return b.dot(r, p) / r_norm, b.dot(r, q) / r_norm


def body_longitude_phase(r: Any, t: Any, rotation: tuple[float, float]) -> tuple[Any, Any]:
    """(cos lambda, sin lambda) of the body-fixed longitude of positions ``r`` at times ``t`` [s since the
    epoch of ``rotation`` = (theta0 [rad], omega [rad/s])]: NumPy (n, 3) and (n,), or symbolic CasADi."""
    b, r = _backend(r)
    theta = rotation[0] + rotation[1] * t
    c, sn = b.cos(theta), b.sin(theta)
    x_b = c * b.component(r, 0) + sn * b.component(r, 1)  # r_B = R_z(-theta) r
    y_b = -sn * b.component(r, 0) + c * b.component(r, 1)
    rho = b.sqrt(x_b * x_b + y_b * y_b)
    return x_b / rho, y_b / rho


def phase_harmonics(cos_1: Any, sin_1: Any, harmonics: int) -> list[tuple[Any, Any]]:
    """[(cos k phi, sin k phi)], k = 1..H, from cos phi and sin phi (NumPy arrays or CasADi expressions)."""
    out, c, sn = [], cos_1, sin_1
    for _ in range(harmonics):
        out.append((c, sn))
        c, sn = c * cos_1 - sn * sin_1, sn * cos_1 + c * sin_1
    return out


def _stacked(phase: tuple[np.ndarray, np.ndarray], harmonics: int) -> np.ndarray:
    out = np.zeros((len(phase[0]), harmonics, 2))
    for k, (c, sn) in enumerate(phase_harmonics(*phase, harmonics)):
        out[:, k, 0], out[:, k, 1] = c, sn
    return out


def periodic_harmonics(r: np.ndarray, v: np.ndarray, harmonics: int) -> np.ndarray:
    """cos(k u) and sin(k u), k = 1..H, of the argument of latitude u of states (r, v) (n, 3) [m, m/s]:
    (n, H, 2), [:, k - 1, 0] = cos k u and [:, k - 1, 1] = sin k u."""
    return _stacked(argument_of_latitude_phase(r, v), harmonics)


def body_longitude_harmonics(r: np.ndarray, t: np.ndarray, rotation: tuple[float, float], harmonics: int) -> np.ndarray:
    """cos(k lambda) and sin(k lambda), k = 1..H, of the body-fixed longitude of positions (n, 3) [m] at
    times (n,) [s since the rotation's epoch]: (n, H, 2), as :func:`periodic_harmonics`."""
    return _stacked(body_longitude_phase(r, np.asarray(t, dtype=float), rotation), harmonics)
