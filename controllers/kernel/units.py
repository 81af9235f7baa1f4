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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PlanetConstants", "EARTH", "CanonicalUnits"]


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
class CanonicalUnits:
    """A canonical unit system: DU (length), TU = sqrt(DU^3/mu) (time).

    Build it with :meth:`for_body`; the default length unit is the body's equatorial radius.
    """

    mu: float
    length_unit: float

    @classmethod
    def for_body(cls, body: PlanetConstants = EARTH, length_unit: float | None = None) -> CanonicalUnits:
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
