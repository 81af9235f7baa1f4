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

The HCW equations hold to first order in rectilinear coordinates (the above) and in curvilinear ones
(:func:`to_curvilinear`: radius difference, arc lengths along and across the reference's orbit). They
differ at second order: a deputy 15 km ahead on the reference's own circle is a natural state, but
rectilinear HCW places "15 km along-track" on the tangent line, 17 m above the circle, where holding it
takes 1.5 n^2 y^2 / r = 7e-5 m/s^2 of radial thrust (more than the drag at 250 km). Long transfers, whose
optimum drifts tens of km along-track, are therefore planned and flown in curvilinear coordinates.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from controllers.kernel.frames import rtn_matrices

__all__ = [
    "hcw_system",
    "hcw_discrete",
    "stiffness_from_gradient",
    "to_hcw",
    "from_hcw",
    "to_curvilinear",
    "from_curvilinear",
    "orbital_rate",
]


def hcw_system(mean_motion: float, stiffness: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous HCW dynamics (A 6x6, B 6x3): s' = A s + B a.

    ``stiffness`` (3x3) replaces the position block of the acceleration, diag(3 n^2, 0, -n^2) for a point
    mass (see :func:`stiffness_from_gradient` for a field with J2); the Coriolis block stays 2 n.
    """
    n = float(mean_motion)
    a = np.zeros((6, 6))
    a[0:3, 3:6] = np.eye(3)
    if stiffness is None:
        a[3, 0], a[5, 2] = 3.0 * n * n, -n * n
    else:
        a[3:6, 0:3] = np.asarray(stiffness, dtype=float).reshape(3, 3)
    a[3, 4], a[4, 3] = 2.0 * n, -2.0 * n
    b = np.zeros((6, 3))
    b[3:6, :] = np.eye(3)
    return a, b


def hcw_discrete(
    mean_motion: float, step: float, b_scale: float = 1.0, stiffness: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``step``: s_k+1 = Phi s_k + Gamma a_k (a held over the step).

    ``b_scale`` multiplies B (the unit of a in units of the state's velocity rate); ``stiffness`` as in
    :func:`hcw_system`.
    """
    a, b = hcw_system(mean_motion, stiffness)
    block = np.zeros((9, 9))
    block[:6, :6], block[:6, 6:] = a * step, b * b_scale * step
    phi = expm(block)
    return phi[:6, :6], phi[:6, 6:]


def stiffness_from_gradient(gradient_rtn: np.ndarray) -> np.ndarray:
    """The position block of the relative acceleration (3x3) from the gravity gradient dg/dr in RTN axes.

    In the rotating frame it is G + w^2 diag(1, 1, 0), w the frame's rate. For a central in-plane field
    (point mass, J2 on an equatorial orbit) a circular reference has w^2 = -G_TT, which is used here: a
    deputy elsewhere on the reference's own orbit then feels nothing, as it does in the field, even where
    the model's gravity is slightly off the reference's rate (the NMPC's differential prediction cancels
    that error the same way). A point mass gives HCW's diag(3 n^2, 0, -n^2); J2 at 250 km adds
    3 n^2 J2 (R/r)^2 = 4e-9 s^-2 radially, which on the kilometre-sized relative ellipse of a long transfer is
    a resonant 6e-6 m/s^2 that HCW ignores and the tracking controller had to cancel with radial thrust.
    """
    g = np.asarray(gradient_rtn, dtype=float).reshape(3, 3)
    g = 0.5 * (g + g.T)  # a conservative field's gradient is symmetric; drop the finite-difference asymmetry
    return g + (-g[1, 1]) * np.diag([1.0, 1.0, 0.0])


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


def _reference_frame(reference: np.ndarray) -> tuple[np.ndarray, ...]:
    """Reference states (n, 6), their RTN matrices, radius r0, radial rate dr0/dt and orbital rate."""
    reference = np.atleast_2d(np.asarray(reference, dtype=float))
    r0 = np.linalg.norm(reference[:, 0:3], axis=1)
    r0_rate = np.einsum("ij,ij->i", reference[:, 0:3], reference[:, 3:6]) / r0
    return reference, rtn_matrices(reference), r0, r0_rate, orbital_rate(reference)


def to_curvilinear(deviation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Curvilinear HCW states (n, 6) of inertial deviations x - x_ref (n, 6) about reference states (n, 6).

    With rho = M^T r the deputy's position in the reference's RTN axes (origin at the Earth's centre) and
    q = M^T v - omega x rho its velocity seen in the rotating frame, the state is spherical coordinates of
    rho scaled by the reference radius r0: x = |rho| - r0, y = r0 theta, z = r0 phi (theta = atan2(rho_T,
    rho_R) along the orbit, phi = asin(rho_N / |rho|) across it), and their rates x' = d|rho|/dt - r0',
    y' = r0 theta', z' = r0 phi'. To first order in the deviation it is :func:`to_hcw`; a deputy on the
    reference's orbit at any phase is (0, y, 0, 0, 0, 0) exactly. Inverse: :func:`from_curvilinear`.
    """
    deviation = np.atleast_2d(np.asarray(deviation, dtype=float))
    reference, m, r0, r0_rate, w = _reference_frame(reference)
    d = np.einsum("kji,kj->ki", m, deviation[:, 0:3])  # rho - (r0, 0, 0)
    rho = d + np.stack([r0, np.zeros_like(r0), np.zeros_like(r0)], axis=1)
    v_rtn = np.einsum("kji,kj->ki", m, reference[:, 3:6] + deviation[:, 3:6])
    q = v_rtn - w[:, None] * np.stack([-rho[:, 1], rho[:, 0], np.zeros_like(r0)], axis=1)
    radius = np.linalg.norm(rho, axis=1)
    x = (2.0 * r0 * d[:, 0] + np.einsum("ij,ij->i", d, d)) / (radius + r0)  # |rho| - r0 without cancellation
    theta = np.arctan2(rho[:, 1], rho[:, 0])
    phi = np.arcsin(rho[:, 2] / radius)
    radius_rate = np.einsum("ij,ij->i", rho, q) / radius
    theta_rate = (rho[:, 0] * q[:, 1] - rho[:, 1] * q[:, 0]) / (rho[:, 0] ** 2 + rho[:, 1] ** 2)
    phi_rate = (q[:, 2] - rho[:, 2] * radius_rate / radius) / (radius * np.cos(phi))
    return np.stack([x, r0 * theta, r0 * phi, radius_rate - r0_rate, r0 * theta_rate, r0 * phi_rate], axis=1)


def from_curvilinear(states: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Inertial deviations (n, 6) of curvilinear HCW states (n, 6) about reference states (n, 6); inverse of
    :func:`to_curvilinear`."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    reference, m, r0, r0_rate, w = _reference_frame(reference)
    radius = r0 + states[:, 0]
    theta, phi = states[:, 1] / r0, states[:, 2] / r0
    radius_rate, theta_rate, phi_rate = states[:, 3] + r0_rate, states[:, 4] / r0, states[:, 5] / r0
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    unit = np.stack([cp * ct, cp * st, sp], axis=1)
    rho = radius[:, None] * unit
    q = radius_rate[:, None] * unit + radius[:, None] * np.stack(
        [-cp * st * theta_rate - sp * ct * phi_rate, cp * ct * theta_rate - sp * st * phi_rate, cp * phi_rate], axis=1
    )
    # rho - (r0, 0, 0) formed without cancelling r0 against |rho| cos(phi) cos(theta); likewise the velocity
    # against the reference's, whose RTN components are (r0', w r0, 0) by the frame's definition
    d = rho.copy()
    d[:, 0] = states[:, 0] * cp * ct - r0 * (1.0 - cp * ct)
    dv_rtn = np.stack([q[:, 0] - r0_rate - w * rho[:, 1], q[:, 1] + w * d[:, 0], q[:, 2]], axis=1)
    dr = np.einsum("kij,kj->ki", m, d)
    dv = np.einsum("kij,kj->ki", m, dv_rtn)
    return np.hstack([dr, dv])
