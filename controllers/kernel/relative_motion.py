"""Linear relative motion about a circular orbit: the Hill-Clohessy-Wiltshire (HCW) equations, written once.

Relative state s = [x, y, z, x', y', z'] of a deputy about a chief, in the chief's rotating RTN frame
(x radial, y along-track, z cross-track; velocities as seen in that frame). With mean motion n and a
relative acceleration a = (a_R, a_T, a_N) (thrust, drag, ...):

    x'' = 3 n^2 x + 2 n y' + a_R,    y'' = -2 n x' + a_T,    z'' = -n^2 z + a_N

(Clohessy & Wiltshire 1960; Vallado, *Fundamentals of Astrodynamics and Applications*, sec. 6.8). Used by
the NMPC's LQR cost-to-go (:func:`controllers.control.ocp.hcw_cost_to_go`) and by the guidance's transfer
planner (:mod:`controllers.guidance.transfer`), in whatever units the caller's n and step are in.

The map between an inertial deviation (dr, dv) = x - x_ref and s is
dr_rtn = M^T dr, dv_rot = M^T dv - omega x dr_rtn with M = [e_R e_T e_N] of the reference and
omega = (0, 0, |r x v| / |r|^2): the transport term of the rotating frame.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from controllers.kernel.frames import rtn_matrices

__all__ = ["hcw_system", "hcw_discrete", "to_hcw", "from_hcw", "orbital_rate"]


def hcw_system(mean_motion: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous HCW dynamics (A 6x6, B 6x3): s' = A s + B a."""
    n = float(mean_motion)
    a = np.zeros((6, 6))
    a[0:3, 3:6] = np.eye(3)
    a[3, 0], a[5, 2] = 3.0 * n * n, -n * n
    a[3, 4], a[4, 3] = 2.0 * n, -2.0 * n
    b = np.zeros((6, 3))
    b[3:6, :] = np.eye(3)
    return a, b


def hcw_discrete(mean_motion: float, step: float, b_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``step``: s_k+1 = Phi s_k + Gamma a_k (a held over the step).

    ``b_scale`` multiplies B (the unit of a in units of the state's velocity rate).
    """
    a, b = hcw_system(mean_motion)
    block = np.zeros((9, 9))
    block[:6, :6], block[:6, 6:] = a * step, b * b_scale * step
    phi = expm(block)
    return phi[:6, :6], phi[:6, 6:]


def orbital_rate(states: np.ndarray) -> np.ndarray:
    """|r x v| / |r|^2 of each row of ``states`` (n, 6): the rotation rate of the RTN frame."""
    r, v = states[:, 0:3], states[:, 3:6]
    return np.linalg.norm(np.cross(r, v), axis=1) / np.einsum("ij,ij->i", r, r)


def to_hcw(deviation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """HCW states (n, 6) of inertial deviations x - x_ref (n, 6) about reference states (n, 6)."""
    deviation = np.atleast_2d(np.asarray(deviation, dtype=float))
    reference = np.atleast_2d(np.asarray(reference, dtype=float))
    m = rtn_matrices(reference)
    dr = np.einsum("kji,kj->ki", m, deviation[:, 0:3])
    dv = np.einsum("kji,kj->ki", m, deviation[:, 3:6])
    w = orbital_rate(reference)[:, None]
    transport = w * np.stack([-dr[:, 1], dr[:, 0], np.zeros(len(dr))], axis=1)
    return np.hstack([dr, dv - transport])


def from_hcw(states: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Inertial deviations (n, 6) of HCW states (n, 6) about reference states (n, 6); inverse of :func:`to_hcw`."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    reference = np.atleast_2d(np.asarray(reference, dtype=float))
    m = rtn_matrices(reference)
    w = orbital_rate(reference)[:, None]
    dr_rtn = states[:, 0:3]
    transport = w * np.stack([-dr_rtn[:, 1], dr_rtn[:, 0], np.zeros(len(dr_rtn))], axis=1)
    dr = np.einsum("kij,kj->ki", m, dr_rtn)
    dv = np.einsum("kij,kj->ki", m, states[:, 3:6] + transport)
    return np.hstack([dr, dv])
