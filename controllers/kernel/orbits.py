"""Circular orbits (SI units, ECI frame): the initial states of scenarios and references."""

from __future__ import annotations

import math

import numpy as np

from controllers.kernel.units import EARTH, PlanetConstants

__all__ = ["circular_state"]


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
