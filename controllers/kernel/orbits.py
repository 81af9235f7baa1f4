"""Small orbit utilities shared by the scenarios, the reference and the metrics (SI units, ECI frame)."""

from __future__ import annotations

import math

import numpy as np

from controllers.kernel.units import EARTH, PlanetConstants

__all__ = ["circular_state", "rtn_basis", "to_rtn", "from_rtn"]


def circular_state(
    altitude_m: float,
    inclination_deg: float = 0.0,
    raan_deg: float = 0.0,
    argument_of_latitude_deg: float = 0.0,
    body: PlanetConstants = EARTH,
    j2_corrected: bool = True,
) -> np.ndarray:
    """State [r, v] (6,) of a circular orbit of radius R + altitude.

    With ``j2_corrected`` the speed balances the equatorial J2 pull, v^2 = mu/r (1 + 1.5 J2 (R/r)^2), which
    makes an equatorial orbit exactly circular; otherwise the two-body speed sqrt(mu/r).
    """
    r = body.equatorial_radius + altitude_m
    speed2 = body.mu / r
    if j2_corrected:
        speed2 *= 1.0 + 1.5 * body.j2 * (body.equatorial_radius / r) ** 2
    u = math.radians(argument_of_latitude_deg)
    inc = math.radians(inclination_deg)
    raan = math.radians(raan_deg)
    # Perifocal-like frame of the circular orbit: in-plane radial and along-track directions.
    p = np.array([math.cos(u), math.sin(u), 0.0])
    q = np.array([-math.sin(u), math.cos(u), 0.0])
    rot_i = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(inc), -math.sin(inc)], [0.0, math.sin(inc), math.cos(inc)]])
    rot_o = np.array([[math.cos(raan), -math.sin(raan), 0.0], [math.sin(raan), math.cos(raan), 0.0], [0.0, 0.0, 1.0]])
    rot = rot_o @ rot_i
    return np.concatenate([r * (rot @ p), math.sqrt(speed2) * (rot @ q)])


def rtn_basis(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows are the radial, transverse (along-track) and normal unit vectors; works on (3,) or (N, 3)."""
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    e_r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    e_n = h / np.linalg.norm(h, axis=-1, keepdims=True)
    e_t = np.cross(e_n, e_r)
    return np.stack([e_r, e_t, e_n], axis=-2)


def to_rtn(vec: np.ndarray, r_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
    """Components of inertial vector(s) in the RTN frame of the reference state(s)."""
    basis = rtn_basis(r_ref, v_ref)
    return np.einsum("...ij,...j->...i", basis, np.asarray(vec, dtype=float))


def from_rtn(vec_rtn: np.ndarray, r_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
    """Inertial vector(s) from RTN components in the frame of the reference state(s)."""
    basis = rtn_basis(r_ref, v_ref)
    return np.einsum("...ji,...j->...i", basis, np.asarray(vec_rtn, dtype=float))
