"""What the navigation receives from its sensors: the flight software's side of the sensor interface.

The world's sensor models (``cosim.world.sensor``, ``cosim.world.landmark_sensor``) produce these; the filter
consumes them. Defining the types here keeps the dependency pointing from the world to the flight software,
never back.

Around a small body the relative measurement is a *landmark-derived position*: optical navigation matches
surface landmarks of known body-fixed coordinates in a camera image and solves for the spacecraft's
position in the body frame B (Gaskell et al., Meteorit. Planet. Sci. 43, 2008; the NEAR and OSIRIS-REx
landmark navigation). :class:`LandmarkFix` carries it; :func:`landmark_to_inertial` turns it into the
position-only :class:`GnssFix` the filter takes (velocity NaN: the filter updates on the measured components
only) with the body's known rotation, r_N = R_z(theta(t)) r_B, theta(t) = theta0 + omega t
(:class:`BodyRotation`: theta0 and omega are constants given to the flight software, as for
:class:`~controllers.kernel.units.SmallBodyConstants`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.kernel.units import SmallBodyConstants

__all__ = ["GnssFix", "LandmarkFix", "BodyRotation", "landmark_to_inertial", "gnss_front_end", "LandmarkFrontEnd"]


@dataclass(frozen=True)
class GnssFix:
    """One receiver output: time [s], measurement z = [r, v] (6,) [m, m/s] (NaN if missing), 1-sigma (6,)."""

    t: float
    z: np.ndarray
    sigma: np.ndarray

    @property
    def available(self) -> bool:
        """True when every component is finite."""
        return bool(np.all(np.isfinite(self.z)))


@dataclass(frozen=True)
class LandmarkFix:
    """A landmark-derived position: time [s], position in the body frame r_B (3,) [m] (NaN if no fix), and
    its claimed 1-sigma per body axis (3,) [m]."""

    t: float
    r_body: np.ndarray
    sigma: np.ndarray

    @property
    def available(self) -> bool:
        """True when every component is finite."""
        return bool(np.all(np.isfinite(self.r_body)))


@dataclass(frozen=True)
class BodyRotation:
    """The body's uniform rotation about z_N = z_B: theta(t) = angle0 + rate t, t [s] since the epoch
    (the filter time minus ``epoch``); r_N = R_z(theta) r_B.

    Attributes:
        angle0: theta at the epoch [rad].
        rate: omega [rad/s] (3.3118e-4 for the Eros-like body).
        epoch: the time [s] (on the fixes' clock) at which theta = angle0.
    """

    angle0: float
    rate: float
    epoch: float = 0.0

    def __post_init__(self) -> None:
        for name in ("angle0", "rate", "epoch"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"BodyRotation.{name} must be finite, got {getattr(self, name)!r}")

    @classmethod
    def of(cls, body: SmallBodyConstants, epoch: float = 0.0) -> BodyRotation:
        """The rotation of a body's constants (``rotation_angle0``, ``rotation_rate``)."""
        return cls(float(body.rotation_angle0), float(body.rotation_rate), float(epoch))

    def angle(self, t: float) -> float:
        """theta(t) [rad] (not wrapped)."""
        return self.angle0 + self.rate * (float(t) - self.epoch)

    def body_to_inertial(self, t: float) -> np.ndarray:
        """R_z(theta(t)) (3, 3): r_N = R r_B."""
        c, s = math.cos(self.angle(t)), math.sin(self.angle(t))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def landmark_to_inertial(fix: LandmarkFix, rotation: BodyRotation) -> GnssFix:
    """The position-only inertial fix of a landmark fix: z = [R_z(theta(t)) r_B, NaN, NaN, NaN].

    The filter's fix carries a diagonal noise (one sigma per component). R diag(s_x^2, s_y^2, s_z^2) R^T is
    diagonal only for s_x = s_y (a rotation about z mixes x and y), so the equatorial sigma reported is
    max(s_x, s_y): exact for equal equatorial sigmas, conservative otherwise. A missing fix stays missing
    (all NaN: a prediction-only step).
    """
    r_body = np.asarray(fix.r_body, float).reshape(3)
    sigma_b = np.asarray(fix.sigma, float).reshape(3)
    equatorial = max(float(sigma_b[0]), float(sigma_b[1]))
    sigma = np.array([equatorial, equatorial, float(sigma_b[2]), math.nan, math.nan, math.nan])
    if not fix.available:
        return GnssFix(float(fix.t), np.full(6, np.nan), sigma)
    r_n = rotation.body_to_inertial(fix.t) @ r_body
    return GnssFix(float(fix.t), np.concatenate([r_n, np.full(3, np.nan)]), sigma)


# --- front ends: a sensor's output -> the fix the filter takes ----------------------------------------
def gnss_front_end(fix: GnssFix) -> GnssFix:
    """A GNSS receiver's fix is already the filter's (inertial position and velocity)."""
    return fix


@dataclass(frozen=True)
class LandmarkFrontEnd:
    """Landmark fixes (body frame) -> the filter's inertial position-only fixes, with the known rotation."""

    rotation: BodyRotation

    def __call__(self, fix: LandmarkFix) -> GnssFix:
        return landmark_to_inertial(fix, self.rotation)
