"""Canonical units for identification and control.

Everything outside ``controllers`` is SI. Inside identification and control we work in canonical
(normalised) units so that coefficients are of order one and can be read physically:

* length unit ``DU`` = a reference radius (by default the planet's equatorial radius ``R``),
* time unit ``TU`` = sqrt(DU**3 / mu), so that mu = 1 DU**3/TU**2,
* velocity unit ``VU`` = DU/TU, acceleration unit ``AU`` = DU/TU**2.

With these units the central-gravity coefficient is exactly -1 in theory, the J2 coefficient is
1.5 J2 (R/DU)**2 (= 1.6239e-3 for the Earth with DU = R), and a drag coefficient is a pure number
-0.5 rho_ref (Cd A/m) DU.

Convert at the boundary with :meth:`CanonicalUnits.to_canonical` / :meth:`CanonicalUnits.to_si`.

A small body (:class:`SmallBodyConstants`) gets the same construction with DU = the reference radius R of
its harmonic coefficients (16 km for the Eros-like body, TU = sqrt(R^3/GM) = 3029 s, AU = 1.743 mm/s^2), so
that the coefficients of the rotating-body library (:mod:`controllers.kernel.small_body_library`) read
-1, C20, C22, C30 directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PlanetConstants", "EARTH", "SmallBodyConstants", "CanonicalUnits"]


@dataclass(frozen=True)
class PlanetConstants:
    """Physical constants of the central body (SI units).

    Attributes:
        mu: gravitational parameter [m^3/s^2].
        equatorial_radius: reference radius of the gravity field [m].
        j2: unnormalised zonal coefficient J2 = -sqrt(5) * C20bar [-].
        j3: unnormalised zonal coefficient J3 = -sqrt(7) * C30bar [-].
        rotation_rate: sidereal rotation rate about +z [rad/s].
        name: a label for printouts.
    """

    mu: float
    equatorial_radius: float
    j2: float
    j3: float
    rotation_rate: float
    name: str = "body"


# EIGEN-6S (the truth FMU's embedded field): fully normalised C20bar = -4.84165299820e-4,
# C30bar = 9.57211326674e-7; the same constants the FMU exposes in its modelDescription.xml.
EARTH = PlanetConstants(
    mu=3.986004415e14,
    equatorial_radius=6378136.46,
    j2=math.sqrt(5.0) * 4.84165299820e-4,
    j3=-math.sqrt(7.0) * 9.57211326674e-7,
    rotation_rate=7.292115e-5,
    name="Earth",
)


@dataclass(frozen=True)
class SmallBodyConstants:
    """What the flight software is given about a rotating small body (SI units).

    The gravity field is the body-fixed expansion ``U = GM/r [1 + sum_n (R/r)^n sum_m P_nm(sin phi)
    (C_nm cos m lambda + S_nm sin m lambda)]``, unnormalised, geodesy convention (no Condon-Shortley phase;
    Heiskanen & Moritz 1967, Sec. 1-14), in the body frame B of the principal axes, which turns about the pole
    z_N = z_B by theta(t) = rotation_angle0 + rotation_rate t (r_B = R_z(-theta) r_N). C21 = S21 = S22 = 0 in
    the principal frame. These are a priori numbers (e.g. from a shape model): identification refines them.

    Attributes:
        mu: GM [m^3/s^2].
        equatorial_radius: reference radius R of the coefficients [m] (named like PlanetConstants's).
        c20, c22, c30: unnormalised coefficients for the reference radius R [-].
        c40, c42, c44: the degree-4 ones (unnormalised, R), NaN (the default) when not known: the theory of
            the library's c40, c42, c44 is then NaN. The mesh gives them (cosim.world.small_body.mesh_constants);
            the small-body FMU does not expose them (plant_constants leaves them NaN).
        rotation_rate: spin rate omega about +z_N [rad/s].
        rotation_angle0: theta at the epoch t = 0 [rad].
        solar_pressure: solar radiation pressure at the body's heliocentric distance [N/m^2]
            (P_1AU (1 AU/d)^2; constant on a circular heliocentric orbit).
        name: a label for printouts.
    """

    mu: float
    equatorial_radius: float
    c20: float
    c22: float
    rotation_rate: float
    c30: float = 0.0
    c40: float = math.nan
    c42: float = math.nan
    c44: float = math.nan
    rotation_angle0: float = 0.0
    solar_pressure: float = 0.0
    name: str = "small body"


@dataclass(frozen=True)
class CanonicalUnits:
    """A canonical unit system: DU (length), TU = sqrt(DU^3/mu) (time).

    Build it with :meth:`for_body`; the default length unit is the body's equatorial radius.
    """

    mu: float
    length_unit: float

    @classmethod
    def for_body(
        cls, body: PlanetConstants | SmallBodyConstants = EARTH, length_unit: float | None = None
    ) -> CanonicalUnits:
        du = body.equatorial_radius if length_unit is None else float(length_unit)
        if not (du > 0.0 and math.isfinite(du)):
            raise ValueError(f"length_unit must be a positive finite length in metres, got {length_unit!r}")
        return cls(mu=body.mu, length_unit=du)

    @property
    def time_unit(self) -> float:
        """TU in seconds."""
        return math.sqrt(self.length_unit**3 / self.mu)

    @property
    def velocity_unit(self) -> float:
        """VU = DU/TU in m/s."""
        return self.length_unit / self.time_unit

    @property
    def acceleration_unit(self) -> float:
        """AU = DU/TU^2 in m/s^2."""
        return self.length_unit / self.time_unit**2

    # --- state conversions (arrays of shape (..., 6) = [r, v]) -------------------------------------
    def state_to_canonical(self, x_si: np.ndarray) -> np.ndarray:
        x = np.asarray(x_si, dtype=float)
        out = np.empty_like(x)
        out[..., :3] = x[..., :3] / self.length_unit
        out[..., 3:6] = x[..., 3:6] / self.velocity_unit
        return out

    def state_to_si(self, x_c: np.ndarray) -> np.ndarray:
        x = np.asarray(x_c, dtype=float)
        out = np.empty_like(x)
        out[..., :3] = x[..., :3] * self.length_unit
        out[..., 3:6] = x[..., 3:6] * self.velocity_unit
        return out

    def acceleration_to_canonical(self, a_si: np.ndarray) -> np.ndarray:
        return np.asarray(a_si, dtype=float) / self.acceleration_unit

    def acceleration_to_si(self, a_c: np.ndarray) -> np.ndarray:
        return np.asarray(a_c, dtype=float) * self.acceleration_unit

    def time_to_canonical(self, t_si: float | np.ndarray) -> float | np.ndarray:
        return np.asarray(t_si, dtype=float) / self.time_unit if np.ndim(t_si) else float(t_si) / self.time_unit

    def time_to_si(self, t_c: float | np.ndarray) -> float | np.ndarray:
        return np.asarray(t_c, dtype=float) * self.time_unit if np.ndim(t_c) else float(t_c) * self.time_unit

    def rate_to_canonical(self, omega_si: float) -> float:
        """An angular rate [rad/s] in rad/TU."""
        return float(omega_si) * self.time_unit
