"""A small body's field as a full spherical-harmonic expansion: the analytic degree-N basis (flight side).

The body-frame exterior harmonics V_nm, W_nm = (R/r)^(n+1) P_nm(sin phi) {cos, sin} m lambda by the Cartesian
Cunningham recursion and the acceleration per unit coefficient from them (Montenbruck & Gill 2000, *Satellite
Orbits*, eqs. 3.29-3.33): unnormalised, geodesy convention without the Condon-Shortley phase, reference radius
R, exactly the convention of :mod:`controllers.kernel.small_body_library` (its c20, c22, c40, c42, c44 fields
are columns of this basis times GM / R^2 in SI). C21, S21 and S22 are left out (zero in the principal frame,
as in the library). The same recursion as ``benchmarks/small_body_field_information.py`` (which checks it
against the library and the mesh), written once more here because the flight software may not import the
benchmarks.

The recursion uses + - * / only, so :func:`harmonic_table` and :func:`basis_columns` evaluate alike on NumPy
arrays and CasADi symbols (:func:`field_acceleration_body`).

Also the Kaula rule a priori for the coefficients, sigma(C̄_nm) = K / n^2 on the fully normalised ones, and the
omission error it implies for a field truncated at degree N (:func:`kaula_omission_sigma`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Coefficient",
    "FieldConstants",
    "coefficient_list",
    "normalisation",
    "harmonic_table",
    "basis_columns",
    "field_basis",
    "field_acceleration_body",
    "kaula_sigma",
    "kaula_constant",
    "kaula_omission_sigma",
    "rotate_z",
]

Coefficient = tuple[str, int, int]  # ("C" or "S", n, m)


@dataclass(frozen=True)
class FieldConstants:
    """What a field expansion about a rotating body is relative to (SI), read from a deployed model.

    Attributes:
        gm: GM [m^3/s^2] (the model's own: a coefficient multiplies GM in the potential).
        radius: the reference radius R of the coefficients [m].
        rotation_angle0, rotation_rate: theta(t) = rotation_angle0 + rotation_rate t of the body frame, t [s]
            since the model library's epoch (r_B = R_z(-theta) r_N).
        known: the unnormalised coefficients the model has learned, {("C", n, m): value} (for a Kaula rule).
    """

    gm: float
    radius: float
    rotation_angle0: float
    rotation_rate: float
    known: Mapping[Coefficient, float] = field(default_factory=dict)


def coefficient_list(degree: int) -> list[Coefficient]:
    """C_nm, S_nm of degrees 2..degree without C21, S21, S22, ordered by degree (a lower degree is a prefix)."""
    if degree < 2:
        raise ValueError(f"a field expansion needs degree >= 2, got {degree}")
    out: list[Coefficient] = []
    for n in range(2, degree + 1):
        for m in range(n + 1):
            for kind in ("C", "S"):
                if (kind == "S" and m == 0) or (n == 2 and (m == 1 or (m == 2 and kind == "S"))):
                    continue
                out.append((kind, n, m))
    return out


def normalisation(n: int, m: int) -> float:
    """N_nm with C_nm = N_nm C̄_nm (fully normalised, geodesy convention): sqrt((2-δ_m0)(2n+1)(n-m)!/(n+m)!)."""
    return math.sqrt((1 if m == 0 else 2) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))


def harmonic_table(x, y, z, nmax: int, radius: float):
    """Exterior V_nm, W_nm (lists [n][m], n, m <= nmax) at body-frame points (x, y, z) [m] (arrays or symbols):
    V_mm = (2m-1)(x' V_m-1,m-1 - y' W_m-1,m-1), W_mm = (2m-1)(x' W_m-1,m-1 + y' V_m-1,m-1),
    V_nm = ((2n-1) z' V_n-1,m - (n+m-1) rho V_n-2,m) / (n-m), with (x', y', z') = R p / r^2, rho = R^2/r^2,
    V_00 = R / r."""
    r2 = x * x + y * y + z * z
    scale, rho = radius / r2, radius * radius / r2
    xs, ys, zs = x * scale, y * scale, z * scale
    zero = 0.0 * x
    V = [[zero] * (nmax + 1) for _ in range(nmax + 1)]
    W = [[zero] * (nmax + 1) for _ in range(nmax + 1)]
    V[0][0] = rho**0.5
    for m in range(nmax + 1):
        if m > 0:
            V[m][m] = (2 * m - 1) * (xs * V[m - 1][m - 1] - ys * W[m - 1][m - 1])
            W[m][m] = (2 * m - 1) * (xs * W[m - 1][m - 1] + ys * V[m - 1][m - 1])
        for n in range(m + 1, nmax + 1):
            v = (2 * n - 1) * zs * V[n - 1][m]
            w = (2 * n - 1) * zs * W[n - 1][m]
            if n - 2 >= m:
                v = v - (n + m - 1) * rho * V[n - 2][m]
                w = w - (n + m - 1) * rho * W[n - 2][m]
            V[n][m] = v / (n - m)
            W[n][m] = w / (n - m)
    return V, W


def basis_columns(x, y, z, coefficients: Sequence[Coefficient], gm: float, radius: float) -> list[tuple]:
    """Per coefficient, the body-frame acceleration (ax, ay, az) per unit coefficient [m/s^2]: the gradient of
    GM/r (R/r)^n P_nm(sin phi) {cos, sin} m lambda (Montenbruck & Gill 2000, eq. 3.33)."""
    nmax = max(n for _, n, _ in coefficients)
    V, W = harmonic_table(x, y, z, nmax + 1, radius)
    k = gm / radius**2
    out = []
    for kind, n, m in coefficients:
        if m == 0:  # C_n0 only
            ax, ay, az = -V[n + 1][1], -W[n + 1][1], -(n + 1) * V[n + 1][0]
        else:
            f = (n - m + 2) * (n - m + 1)  # (n-m+2)! / (n-m)!
            vp, wp, vm, wm = V[n + 1][m + 1], W[n + 1][m + 1], V[n + 1][m - 1], W[n + 1][m - 1]
            if kind == "C":
                ax, ay, az = 0.5 * (-vp + f * vm), 0.5 * (-wp - f * wm), -(n - m + 1) * V[n + 1][m]
            else:
                ax, ay, az = 0.5 * (-wp + f * wm), 0.5 * (vp + f * vm), -(n - m + 1) * W[n + 1][m]
        out.append((k * ax, k * ay, k * az))
    return out


def field_basis(r_body: np.ndarray, coefficients: Sequence[Coefficient], gm: float, radius: float) -> np.ndarray:
    """Acceleration per unit coefficient (K, 3, p) [m/s^2] in the body frame at r_body (K, 3) [m]."""
    r = np.asarray(r_body, float).reshape(-1, 3)
    columns = basis_columns(r[:, 0], r[:, 1], r[:, 2], coefficients, gm, radius)
    return np.stack([np.stack(c, axis=1) for c in columns], axis=2)


def field_acceleration_body(x, y, z, values, coefficients: Sequence[Coefficient], gm: float, radius: float):
    """sum_j values[j] * basis_j at (x, y, z) (symbols or arrays): the body-frame acceleration of the field."""
    ax = ay = az = 0.0 * x
    for j, (bx, by, bz) in enumerate(basis_columns(x, y, z, coefficients, gm, radius)):
        ax, ay, az = ax + values[j] * bx, ay + values[j] * by, az + values[j] * bz
    return ax, ay, az


def rotate_z(theta: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """R_z(theta) applied along axis 1 of vectors (K, 3, ...): body -> N for +theta, N -> body for -theta."""
    c, s = np.cos(theta), np.sin(theta)
    c, s = c.reshape(-1, *([1] * (vectors.ndim - 2))), s.reshape(-1, *([1] * (vectors.ndim - 2)))
    x, y = vectors[:, 0], vectors[:, 1]
    return np.stack([c * x - s * y, s * x + c * y, vectors[:, 2]], axis=1)


def kaula_sigma(coefficients: Sequence[Coefficient], k: float) -> np.ndarray:
    """The a priori 1-sigma of each unnormalised coefficient: N_nm K / n^2 (C_nm = N_nm C̄_nm)."""
    return np.array([normalisation(n, m) * k / n**2 for _, n, m in coefficients])


def kaula_constant(known: dict[Coefficient, float]) -> float:
    """K of the Kaula rule sigma_n = K / n^2 from known unnormalised coefficients (e.g. a learned C20, C22,
    C40, C42, C44): per degree present, the degree rms sigma_n^2 = sum_m (C̄_nm^2 + S̄_nm^2) / (2n + 1) over
    the coefficients given (the others counted as zero), and K^2 = mean_n (n^2 sigma_n)^2."""
    power: dict[int, float] = {}
    for (_, n, m), value in known.items():
        power[n] = power.get(n, 0.0) + (value / normalisation(n, m)) ** 2
    if not power:
        raise ValueError("kaula_constant needs at least one known coefficient")
    return math.sqrt(float(np.mean([n**4 * p / (2 * n + 1) for n, p in power.items()])))


def kaula_omission_sigma(k: float, degree: int, gm: float, radius: float, distance: float, nmax: int = 60) -> float:
    """The rms per axis, over a sphere of radius ``distance``, of the acceleration of degrees degree+1..nmax of a
    field whose normalised coefficients have sigma K / n^2 (the omission error of a degree-N field).

    A degree-n field of degree rms sigma_n has a mean-square gradient over the sphere of
    (GM/d^2)^2 (R/d)^(2n) (2n+1) sigma_n^2 [(n+1)^2 + n(n+1)] (radial plus horizontal)."""
    g = gm / distance**2
    total = 0.0
    for n in range(degree + 1, nmax + 1):
        sigma_n = k / n**2
        total += g**2 * (radius / distance) ** (2 * n) * (2 * n + 1) * sigma_n**2 * (n + 1) * (2 * n + 1)
    return math.sqrt(total / 3.0)
