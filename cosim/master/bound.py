"""The delta-v lower bound that no run can undercut, from the orbit's energy (docs/control.md, "A bound that
bounds"), and the impulsive minimum of a transfer in Hill's frame.

The thrust acceleration u changes the specific kinetic energy KE = |v|^2 / 2 together with the natural forces:
dKE/dt = v . (a_natural + u), exactly (whatever the field: the plant's a_natural is all of its gravity, drag and
SRP). So over any window [a, b]

    |KE(b) - KE(a) - W(a, b)| = |int_a^b v . u dt| <= max_[a, b] |v| int_a^b |u| dt,    W = int v . a_natural dt,

and B(a, b) = |KE(b) - KE(a) - W(a, b)| / max |v| is a lower bound of the delta-v flown in [a, b], for every
window, the approach included: where drag does useful work (an orbit too high lowered by it, or phasing that
dips below the station), W says so and B is below the drag impulse. The drag impulse int |a_drag + a_srp| dt
(the *floor*) is no bound during a transfer, and after one only to within the energy of the arrival's residual
state. Sums of B over disjoint windows bound the sum of their delta-v.

W needs no quadrature: the thrust is held over each control step, so int v . u dt = u_k . (r_k+1 - r_k) there,
exactly, and the dynamics process (``cosim.master.loop``) takes W from the identity, W(t) = KE(t) - KE(0) -
sum_k u_k . (r_k+1 - r_k), with r and v the plant's outputs at the control nodes. (A trapezoid of v . a_natural
at the sensor rate undercut the delta-v by 1.6e-6 m/s over 18 h, and by 1.2e-4 m/s at a density step.) The
largest |v| is raised by 1e-6 of itself for its excursion between nodes (at most (h/2)^2 |d^2 v / dt^2| / 2 ~
1e-8 of |v| on a near-circular orbit at h = 60 s).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["energy_bound", "window_bounds", "impulsive_minimum", "SPEED_EXCURSION"]

SPEED_EXCURSION = 1e-6  # relative allowance of |v| between two nodes


def energy_bound(ke_a: float, ke_b: float, work_ab: float, speed_max: float) -> float:
    """B(a, b) = |KE(b) - KE(a) - W(a, b)| / max|v| [m/s] (module docstring); 0 for a spacecraft at rest."""
    if not speed_max > 0.0:
        return 0.0
    return abs(ke_b - ke_a - work_ab) / (speed_max * (1.0 + SPEED_EXCURSION))


def window_bounds(v: np.ndarray, work: np.ndarray, start: int) -> np.ndarray:
    """B(t_start, t_k) for every node k >= start (NaN before): ``v`` (n, 3) the truth's velocities [m/s] at the
    nodes, ``work`` (n,) the cumulative W(0, t_k) [m^2/s^2]."""
    v = np.asarray(v, dtype=float).reshape(-1, 3)
    work = np.asarray(work, dtype=float).reshape(-1)
    out = np.full(len(work), np.nan)
    if not 0 <= start < len(work):
        return out
    ke = 0.5 * np.einsum("ij,ij->i", v, v)
    speed = np.maximum.accumulate(np.linalg.norm(v[start:], axis=1)) * (1.0 + SPEED_EXCURSION)
    gained = np.abs(ke[start:] - ke[start] - (work[start:] - work[start]))
    out[start:] = np.divide(gained, speed, out=np.zeros_like(gained), where=speed > 0)
    return out


def impulsive_minimum(dr_rtn: np.ndarray, dv_rtn: np.ndarray, n: float) -> tuple[float, float]:
    """The delta-v that removes a relative state in Hill's frame, without drag [m/s]: (bound, sum form).

    In the HCW motion the drift's centre x_c = 4x + 2 y'/n changes only by along-track thrust, dx_c/dt = 2 u_T / n,
    and the cross-track amplitude A_z = sqrt(z^2 + (z'/n)^2) at most by |u_N| / n. Removing both needs
    int |u_T| >= n |x_c| / 2 and int |u_N| >= n A_z, so int |u| >= sqrt((n x_c / 2)^2 + (n A_z)^2) (Minkowski's
    inequality): the bound. The sum form n |x_c| / 2 + n A_z (= n (2|x| + |z|) at zero relative velocity) is
    what two separate impulses cost, an upper estimate of the minimum. ``dv_rtn`` is the velocity relative to the
    rotating frame."""
    x, _, z = (float(c) for c in np.asarray(dr_rtn, dtype=float).reshape(3))
    _, vy, vz = (float(c) for c in np.asarray(dv_rtn, dtype=float).reshape(3))
    in_plane = n * abs(4.0 * x + 2.0 * vy / n) / 2.0
    cross = n * math.hypot(z, vz / n)
    return math.hypot(in_plane, cross), in_plane + cross
