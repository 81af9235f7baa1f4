"""The rotating-body candidate library: a small body's gravity field in its body-fixed frame, and SRP.

The terms, in the canonical units of :class:`controllers.kernel.units.CanonicalUnits` built from
:class:`~controllers.kernel.units.SmallBodyConstants` (mu = 1; DU = the reference radius R of the harmonic
coefficients by default, 16 km for the Eros-like body; TU = sqrt(DU^3/mu)):

========  =============================================================  ===============================
name      field f_k (N frame, canonical; r_B = R_z(-theta) r_N)           theoretical xi_k
========  =============================================================  ===============================
gravity   r / |r|^3                                                       -mu/mu_DU
c20       grad V20, V20 = P20(sin phi)/r^3 = (3z^2 - r^2)/(2 r^5)         (mu/mu_DU) C20 (R/DU)^2
c22       R_z(theta) grad_B V22(r_B), V22 = P22 cos 2 lambda / r^3        (mu/mu_DU) C22 (R/DU)^2
          = 3 (x_B^2 - y_B^2)/r^5, theta(t) = theta0 + omega t
c30       grad V30, V30 = P30(sin phi)/r^4 = (5z^3 - 3z r^2)/(2 r^7)      (mu/mu_DU) C30 (R/DU)^3
c40       grad V40, V40 = (35z^4 - 30z^2 r^2 + 3r^4)/(8 r^9)              (mu/mu_DU) C40 (R/DU)^4
c42       R_z(theta) grad_B [7.5 (7z^2 - r^2)(x_B^2 - y_B^2)/r^9]         (mu/mu_DU) C42 (R/DU)^4
c44       R_z(theta) grad_B [105 (x_B^4 - 6x_B^2 y_B^2 + y_B^4)/r^9]       (mu/mu_DU) C44 (R/DU)^4
srp       s(t), the unit vector from the body to the Sun                  -P_sun (Cr A/m) / AU
dummy     (1, 1, 1)/sqrt(3), a constant field with no physics             0
========  =============================================================  ===============================

The gravity terms are the gradients of the body-fixed solid harmonics of
``U = GM/r [1 + (R/r)^2 (C20 P20 + C22 P22 cos 2 lambda) + (R/r)^3 C30 P30 + ...]``, unnormalised, geodesy
convention without the Condon-Shortley phase (P20 = (3 s^2 - 1)/2, P22 = 3 (1 - s^2), P30 = (5 s^3 - 3 s)/2,
P40 = (35 s^4 - 30 s^2 + 3)/8, P42 = 7.5 (7 s^2 - 1)(1 - s^2), P44 = 105 (1 - s^2)^2, s = sin phi;
Heiskanen & Moritz 1967, Sec. 1-14; Kaula 1966), exactly the convention of
``fmu.tools.polyhedron.harmonic_coefficients``. With r^2 cos^2 phi cos 2 lambda = x_B^2 - y_B^2 the
harmonics are polynomials over powers of r (the Cartesian forms above), so every field is rational in
the state and evaluates alike in NumPy, ``math`` and CasADi. The fields carry the unit reference radius
(1 DU); the radius enters the theory as (R/DU)^n, as in the Earth library, so with the default DU = R the
coefficients read -1, C20, C22, C30 directly. C21, S21 and S22 vanish in the principal frame and are not
terms; the body is assumed to spin uniformly about its axis of maximum inertia z_N = z_B. The degree-4
terms (C40, C42, C44: the even, equatorially symmetric part an elongated body has most of) are there
because at a few body radii they are larger than degree 3 and a degree-2 library aliases them (see
docs/small_body.md, "The candidate library"); the degree-4 fields use grad(p/r^9) = grad p/r^9 - 9 p r/r^11
for the homogeneous quartic p = r^4 P4m cos m lambda.

Time-dependent terms (the time seam of :mod:`controllers.kernel.library`): ``c22`` needs the rotation
angle theta(t) = theta0 + omega t, ``srp`` the Sun direction s(t). The zonal terms (``c20``, ``c30``) are
invariant under the rotation about the pole and need no time. The time is canonical (TU) since the
library's epoch, the instant at which theta = theta0 and s = s0.

The Sun line (:class:`SunLine`) is a uniform rotation of s0 about a fixed axis h: s(t) = cos(n t) s0 +
sin(n t) (h x s0). That is exact for a circular heliocentric orbit (the small-body FMU's default, n = the
heliocentric mean motion, 1.13e-7 rad/s at 1.458 AU; h the orbit normal in N), and for an eccentric orbit
a first-order model over a fit window; rate 0 holds the direction fixed (:meth:`SunLine.fixed`). The SRP
term has no shadow: behind the body the true SRP is zero while the field is not, so the identified
coefficient is the projection of the true SRP onto the always-lit shape (compare with the lit fraction of
the theory, as for the Earth library's drag).

Numbers only: the flight software is given a :class:`SmallBodyConstants` and a :class:`SunLine`; filling
them from a shape model or the truth FMU is the job of the world side (``cosim``) or of the tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers.kernel.harmonics import FieldConstants
from controllers.kernel.library import (
    CandidateLibrary,
    SindyModel,
    SpacecraftProperties,
    Term,
    _dummy,
    _gravity,
)
from controllers.kernel.units import CanonicalUnits, SmallBodyConstants

__all__ = [
    "SunLine",
    "SmallBodyContext",
    "SMALL_BODY_TERM_NAMES",
    "small_body_terms",
    "small_body_library",
    "gravity_field",
    "harmonic_field_constants",
]

_ROTATION = "the body's rotation angle theta(t) = theta0 + omega t (body-fixed C22)"
_SUN = "the Sun direction s(t) of the SRP term"


@dataclass(frozen=True)
class SunLine:
    """The unit vector from the body to the Sun in N as a known function of time (SI).

    ``s(t) = cos(rate t) direction0 + sin(rate t) (axis x direction0)``, t in seconds since the epoch.

    Attributes:
        direction0: s at the epoch (unit vector, N frame).
        axis: unit axis of the apparent motion, perpendicular to direction0 (the heliocentric orbit normal).
        rate: apparent angular rate of the Sun about the axis [rad/s].
    """

    direction0: tuple[float, float, float]
    axis: tuple[float, float, float]
    rate: float

    def __post_init__(self) -> None:
        s0, h = np.asarray(self.direction0, float), np.asarray(self.axis, float)
        if s0.shape != (3,) or h.shape != (3,):
            raise ValueError("SunLine: direction0 and axis must be 3-vectors")
        if abs(np.linalg.norm(s0) - 1.0) > 1e-9 or abs(np.linalg.norm(h) - 1.0) > 1e-9:
            raise ValueError(
                f"SunLine: direction0 and axis must be unit vectors, got |s0| = {np.linalg.norm(s0)}, "
                f"|h| = {np.linalg.norm(h)}"
            )
        if abs(float(s0 @ h)) > 1e-9:
            raise ValueError(f"SunLine: the axis must be perpendicular to direction0 (s0 . h = {float(s0 @ h):.3g})")
        if not math.isfinite(self.rate):
            raise ValueError(f"SunLine: rate must be finite, got {self.rate!r}")
        object.__setattr__(self, "direction0", tuple(float(c) for c in s0))
        object.__setattr__(self, "axis", tuple(float(c) for c in h))
        object.__setattr__(self, "rate", float(self.rate))

    @classmethod
    def fixed(cls, direction: Sequence[float]) -> SunLine:
        """A Sun direction held constant (e.g. over a fit window short against the heliocentric motion)."""
        s = np.asarray(direction, float)
        s = s / np.linalg.norm(s)
        helper = np.eye(3)[int(np.argmin(np.abs(s)))]
        h = np.cross(s, helper)
        return cls(tuple(s), tuple(h / np.linalg.norm(h)), 0.0)

    @classmethod
    def through(cls, direction0: Sequence[float], direction1: Sequence[float], dt: float) -> SunLine:
        """The uniform rotation that carries ``direction0`` to ``direction1`` in ``dt`` seconds."""
        s0 = np.asarray(direction0, float) / np.linalg.norm(direction0)
        s1 = np.asarray(direction1, float) / np.linalg.norm(direction1)
        h = np.cross(s0, s1)
        if not (dt > 0.0) or np.linalg.norm(h) == 0.0:
            raise ValueError("SunLine.through needs dt > 0 and two distinct directions")
        angle = math.atan2(float(np.linalg.norm(h)), float(s0 @ s1))
        return cls(tuple(s0), tuple(h / np.linalg.norm(h)), angle / dt)

    def direction(self, t: float | np.ndarray) -> np.ndarray:
        """s(t) [N frame], shape (3,) or (N, 3) for t in seconds since the epoch."""
        a = self.rate * np.asarray(t, float)[..., None]
        s0, h = np.asarray(self.direction0), np.asarray(self.axis)
        return np.cos(a) * s0 + np.sin(a) * np.cross(h, s0)


@dataclass(frozen=True)
class SmallBodyContext:
    """Known constants the rotating-body fields use, in canonical units (rad/TU, DU)."""

    rotation_rate: float  # omega [rad/TU]
    rotation_angle0: float  # theta at the epoch [rad]
    reference_radius: float  # R [DU] (for reading coefficients back, see gravity_field)
    sun_direction0: tuple[float, float, float] = (1.0, 0.0, 0.0)
    sun_cross: tuple[float, float, float] = (0.0, 1.0, 0.0)  # h x s0
    sun_rate: float = 0.0  # [rad/TU]


def _c20(x, y, z, vx, vy, vz, ctx, xp):
    # grad[(3z^2 - r^2)/(2 r^5)] = 3/(2 r^5) [x(1 - 5z^2/r^2), y(1 - 5z^2/r^2), z(3 - 5z^2/r^2)]
    r2 = x * x + y * y + z * z
    k = 1.5 / (r2 * r2 * xp.sqrt(r2))
    s = 5.0 * z * z / r2
    return x * (1.0 - s) * k, y * (1.0 - s) * k, z * (3.0 - s) * k


def _c22(x, y, z, vx, vy, vz, ctx, xp, t):
    theta = ctx.rotation_angle0 + ctx.rotation_rate * t
    c, s = xp.cos(theta), xp.sin(theta)
    xb, yb = c * x + s * y, -s * x + c * y  # r_B = R_z(-theta) r_N
    r2 = x * x + y * y + z * z
    k = 3.0 / (r2 * r2 * xp.sqrt(r2))
    q = 5.0 * (xb * xb - yb * yb) / r2
    # grad_B [3 (x^2 - y^2)/r^5] = 3/r^5 [x (2 - q), -y (2 + q), -z q], q = 5 (x^2 - y^2)/r^2
    gx, gy, gz = xb * (2.0 - q) * k, -yb * (2.0 + q) * k, -z * q * k
    return c * gx - s * gy, s * gx + c * gy, gz  # back to N: R_z(theta)


def _c30(x, y, z, vx, vy, vz, ctx, xp):
    # grad[(5z^3 - 3z r^2)/(2 r^7)] = 5/(2 r^7) [x h, y h, 6z^2 - 7z^4/r^2 - 0.6 r^2], h = 3z - 7z^3/r^2
    r2 = x * x + y * y + z * z
    k = 2.5 / (r2 * r2 * r2 * xp.sqrt(r2))
    h = 3.0 * z - 7.0 * z * z * z / r2
    return x * h * k, y * h * k, (6.0 * z * z - 7.0 * z * z * z * z / r2 - 0.6 * r2) * k


def _quartic_field(p, px, py, pz, x, y, z, r2, xp):
    """grad(p / r^9) for a homogeneous quartic p with gradient (px, py, pz): grad p/r^9 - 9 p r/r^11."""
    inv_r9 = 1.0 / (r2 * r2 * r2 * r2 * xp.sqrt(r2))
    k = 9.0 * p / r2
    return (px - k * x) * inv_r9, (py - k * y) * inv_r9, (pz - k * z) * inv_r9


def _c40(x, y, z, vx, vy, vz, ctx, xp):
    # p = r^4 P40 = (35z^4 - 30z^2 r^2 + 3r^4)/8
    r2 = x * x + y * y + z * z
    z2 = z * z
    p = (35.0 * z2 * z2 - 30.0 * z2 * r2 + 3.0 * r2 * r2) / 8.0
    g = 1.5 * r2 - 7.5 * z2  # dp/dx = x g, dp/dy = y g
    return _quartic_field(p, x * g, y * g, 10.0 * z2 * z - 6.0 * z * r2, x, y, z, r2, xp)


def _sectorial4(x, y, z, ctx, xp, t, order: int):
    theta = ctx.rotation_angle0 + ctx.rotation_rate * t
    c, s = xp.cos(theta), xp.sin(theta)
    xb, yb = c * x + s * y, -s * x + c * y  # r_B = R_z(-theta) r_N
    r2 = x * x + y * y + z * z
    if order == 2:  # p = r^4 P42 cos 2 lambda = 7.5 (7z^2 - r^2)(x^2 - y^2)
        w, d = 7.0 * z * z - r2, xb * xb - yb * yb
        p, px, py, pz = 7.5 * w * d, 15.0 * xb * (w - d), -15.0 * yb * (w + d), 90.0 * z * d
    else:  # p = r^4 P44 cos 4 lambda = 105 (x^4 - 6x^2 y^2 + y^4)
        x2, y2 = xb * xb, yb * yb
        p = 105.0 * (x2 * x2 - 6.0 * x2 * y2 + y2 * y2)
        px, py, pz = 420.0 * xb * (x2 - 3.0 * y2), 420.0 * yb * (y2 - 3.0 * x2), 0.0 * z
    gx, gy, gz = _quartic_field(p, px, py, pz, xb, yb, z, r2, xp)
    return c * gx - s * gy, s * gx + c * gy, gz  # back to N: R_z(theta)


def _c42(x, y, z, vx, vy, vz, ctx, xp, t):
    return _sectorial4(x, y, z, ctx, xp, t, 2)


def _c44(x, y, z, vx, vy, vz, ctx, xp, t):
    return _sectorial4(x, y, z, ctx, xp, t, 4)


def _srp(x, y, z, vx, vy, vz, ctx, xp, t):
    a = ctx.sun_rate * t
    c, s = xp.cos(a), xp.sin(a)
    zero = 0.0 * x  # keeps the sample shape when t is one number
    (s0x, s0y, s0z), (hx, hy, hz) = ctx.sun_direction0, ctx.sun_cross
    return zero + c * s0x + s * hx, zero + c * s0y + s * hy, zero + c * s0z + s * hz


def _body(b) -> SmallBodyConstants:
    if not isinstance(b, SmallBodyConstants):
        raise TypeError(
            f"the rotating-body library's theoretical coefficients need SmallBodyConstants, got {type(b).__name__}"
            f" {getattr(b, 'name', '')!r}"
        )
    return b


def _harmonic_theory(attr: str, degree: int):
    def theory(b, u: CanonicalUnits, s: SpacecraftProperties) -> float:
        body = _body(b)
        return body.mu / u.mu * getattr(body, attr) * (body.equatorial_radius / u.length_unit) ** degree

    return theory


_TERMS: dict[str, Term] = {
    "gravity": Term("gravity", "r/|r|^3", _gravity, lambda b, u, s: -_body(b).mu / u.mu, gravitational=True),
    "c20": Term("c20", "f_C20", _c20, _harmonic_theory("c20", 2), gravitational=True),
    "c22": Term("c22", "f_C22(t)", _c22, _harmonic_theory("c22", 2), gravitational=True, needs_time=_ROTATION),
    "c30": Term("c30", "f_C30", _c30, _harmonic_theory("c30", 3), gravitational=True),
    "c40": Term("c40", "f_C40", _c40, _harmonic_theory("c40", 4), gravitational=True),
    "c42": Term("c42", "f_C42(t)", _c42, _harmonic_theory("c42", 4), gravitational=True, needs_time=_ROTATION),
    "c44": Term("c44", "f_C44(t)", _c44, _harmonic_theory("c44", 4), gravitational=True, needs_time=_ROTATION),
    "srp": Term(
        "srp",
        "s_sun(t)",
        _srp,
        lambda b, u, s: -_body(b).solar_pressure * s.srp_area_to_mass / u.acceleration_unit,
        needs_time=_SUN,
    ),
    "dummy": Term("dummy", "f_dummy", _dummy, lambda b, u, s: 0.0),
}
SMALL_BODY_TERM_NAMES: tuple[str, ...] = tuple(_TERMS)


def small_body_terms(names: Sequence[str] | None = None) -> tuple[Term, ...]:
    """The rotating-body terms, all (default) or the named ones, in the library's order."""
    if names is None:
        return tuple(_TERMS.values())
    unknown = [n for n in names if n not in _TERMS]
    if unknown:
        raise KeyError(f"no rotating-body term(s) {unknown} (terms: {', '.join(SMALL_BODY_TERM_NAMES)})")
    return tuple(t for n, t in _TERMS.items() if n in names)


def small_body_library(
    body: SmallBodyConstants,
    sun: SunLine | None = None,
    length_unit: float | None = None,
    per_axis: bool = False,
    terms: Sequence[Term] | None = None,
) -> CandidateLibrary:
    """The rotating-body library, built from SI inputs.

    Args:
        body: the body's a priori constants (mu, R, omega, theta0; the C_nm only enter the theory).
        sun: the Sun line; required when the library has the ``srp`` term.
        length_unit: canonical length unit [m]; default the reference radius R.
        per_axis: one coefficient per term and axis instead of one per term.
        terms: override the term list (default: every term of :func:`small_body_terms`; the degree-4 terms'
            theory is NaN unless the body constants give C40, C42, C44, as mesh_constants does).
    """
    chosen = small_body_terms() if terms is None else tuple(terms)
    if sun is None and any(t.needs_time == _SUN for t in chosen):
        raise ValueError("the srp term needs the Sun line: pass sun=SunLine(...) (or leave the srp term out)")
    if not (body.mu > 0.0 and body.equatorial_radius > 0.0 and math.isfinite(body.rotation_rate)):
        raise ValueError(f"SmallBodyConstants need mu > 0, R > 0 and a finite rotation rate, got {body}")
    units = CanonicalUnits.for_body(body, length_unit)
    line = sun if sun is not None else SunLine.fixed((1.0, 0.0, 0.0))  # unused without an srp term
    hs = np.cross(np.asarray(line.axis), np.asarray(line.direction0))
    ctx = SmallBodyContext(
        rotation_rate=units.rate_to_canonical(body.rotation_rate),
        rotation_angle0=float(body.rotation_angle0),
        reference_radius=body.equatorial_radius / units.length_unit,
        sun_direction0=line.direction0,
        sun_cross=(float(hs[0]), float(hs[1]), float(hs[2])),
        sun_rate=units.rate_to_canonical(line.rate),
    )
    return CandidateLibrary(chosen, units, ctx, per_axis)


def gravity_field(model: SindyModel) -> dict[str, float]:
    """The physical GM [m^3/s^2] and unnormalised C20, C22, C30, C4m (reference radius R) of a shared-coefficient
    rotating-body model: GM = -xi_gravity mu_DU, C_nm = xi_nm / (-xi_gravity) (DU/R)^n.

    A harmonic coefficient multiplies GM in the potential, so it is read relative to the identified GM, not
    the a priori one. Terms the model lacks are omitted.
    """
    lib = model.library
    if lib.per_axis or not isinstance(lib.context, SmallBodyContext):
        raise ValueError("gravity_field needs a shared-coefficient rotating-body library model")
    xi_g = model.coefficient("gravity") if "gravity" in lib.term_names else 0.0
    if not xi_g < 0.0:
        raise ValueError(f"the model's gravity coefficient must be negative (attractive), got {xi_g}")
    out = {"mu": -float(xi_g) * lib.units.mu}
    for name, degree in (("c20", 2), ("c22", 2), ("c30", 3), ("c40", 4), ("c42", 4), ("c44", 4)):
        if name in lib.term_names:
            out[name.upper()] = float(model.coefficient(name)) / -float(xi_g) / lib.context.reference_radius**degree
    return out


_LEARNED_HARMONICS = {"C20": (2, 0), "C22": (2, 2), "C30": (3, 0), "C40": (4, 0), "C42": (4, 2), "C44": (4, 4)}


def harmonic_field_constants(model: SindyModel) -> FieldConstants:
    """The frame and constants of a full harmonic expansion on top of a rotating-body model
    (:mod:`controllers.kernel.harmonics`): the model's GM, the library's reference radius and rotation (SI), and
    the harmonics it has learned (:func:`gravity_field`)."""
    lib = model.library
    ctx = lib.context
    if not isinstance(ctx, SmallBodyContext):
        raise ValueError("harmonic_field_constants needs a rotating-body library model")
    values = gravity_field(model)
    known = {("C", n, m): float(values[name]) for name, (n, m) in _LEARNED_HARMONICS.items() if name in values}
    return FieldConstants(
        gm=float(values["mu"]),
        radius=float(ctx.reference_radius * lib.units.length_unit),
        rotation_angle0=float(ctx.rotation_angle0),
        rotation_rate=float(ctx.rotation_rate / lib.units.time_unit),
        known=known,
    )
