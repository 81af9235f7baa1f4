"""An independent SciPy propagation of the truth FMU's point-mass + J2 + exponential-drag model.

Written from the textbook formulas, not from the C sources: the J2 acceleration in closed form, the
geodetic altitude by Heikkinen's closed-form solution (the FMU iterates), and Vallado's Table 8-4
typed again here. Used by the accuracy tests, with the constants read from the FMU itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563

# Vallado, "Fundamentals of Astrodynamics and Applications", Table 8-4: base altitude [km],
# nominal density [kg/m^3], scale height [km].
VALLADO_TABLE_8_4 = np.array(
    [
        (0, 1.225, 7.249),
        (25, 3.899e-2, 6.349),
        (30, 1.774e-2, 6.682),
        (40, 3.972e-3, 7.554),
        (50, 1.057e-3, 8.382),
        (60, 3.206e-4, 7.714),
        (70, 8.770e-5, 6.549),
        (80, 1.905e-5, 5.799),
        (90, 3.396e-6, 5.382),
        (100, 5.297e-7, 5.877),
        (110, 9.661e-8, 7.263),
        (120, 2.438e-8, 9.473),
        (130, 8.484e-9, 12.636),
        (140, 3.845e-9, 16.149),
        (150, 2.070e-9, 22.523),
        (180, 5.464e-10, 29.740),
        (200, 2.789e-10, 37.105),
        (250, 7.248e-11, 45.546),
        (300, 2.418e-11, 53.628),
        (350, 9.518e-12, 53.298),
        (400, 3.725e-12, 58.515),
        (450, 1.585e-12, 60.828),
        (500, 6.967e-13, 63.822),
        (600, 1.454e-13, 71.835),
        (700, 3.614e-14, 88.667),
        (800, 1.170e-14, 124.64),
        (900, 5.245e-15, 181.05),
        (1000, 3.019e-15, 268.00),
    ]
)


def geodetic_altitude(r: np.ndarray) -> float:
    """Heikkinen's closed-form geodetic height over WGS-84 (exact to round-off)."""
    a = WGS84_A
    b = a * (1.0 - WGS84_F)
    e2 = WGS84_F * (2.0 - WGS84_F)
    p = math.hypot(r[0], r[1])
    z = r[2]
    F = 54.0 * b * b * z * z
    G = p * p + (1.0 - e2) * z * z - e2 * (a * a - b * b)
    c = e2 * e2 * F * p * p / (G**3)
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    P = F / (3.0 * k * k * G * G)
    Q = math.sqrt(1.0 + 2.0 * e2 * e2 * P)
    r0 = -P * e2 * p / (1.0 + Q) + math.sqrt(
        0.5 * a * a * (1.0 + 1.0 / Q) - P * (1.0 - e2) * z * z / (Q * (1.0 + Q)) - 0.5 * P * p * p
    )
    U = math.hypot(p - e2 * r0, z)
    V = math.sqrt((p - e2 * r0) ** 2 + (1.0 - e2) * z * z)
    return U * (1.0 - b * b / (a * V))


def exponential_density(altitude: float) -> float:
    h_km = altitude / 1e3
    index = max(int(np.searchsorted(VALLADO_TABLE_8_4[:, 0], h_km, side="right")) - 1, 0)
    h0, rho0, scale_height = VALLADO_TABLE_8_4[index]
    return rho0 * math.exp(-(h_km - h0) / scale_height)


@dataclass(frozen=True)
class ReferenceModel:
    """Constants and spacecraft data of the reference force model (SI units)."""

    mu: float
    equatorial_radius: float
    j2: float
    rotation_rate: float
    ballistic_coefficient: float  # Cd A / m [m^2/kg]
    enable_j2: bool = True
    enable_drag: bool = True


def acceleration(model: ReferenceModel, r: np.ndarray, v: np.ndarray) -> np.ndarray:
    x, y, z = r
    rn2 = x * x + y * y + z * z
    rn = math.sqrt(rn2)
    a = -model.mu / (rn2 * rn) * r
    if model.enable_j2:
        # a_J2 = -(3/2) J2 mu R^2 / r^5 [x (1 - 5 z^2/r^2), y (1 - 5 z^2/r^2), z (3 - 5 z^2/r^2)]
        k = -1.5 * model.j2 * model.mu * model.equatorial_radius**2 / (rn2 * rn2 * rn)
        zz = 5.0 * z * z / rn2
        a = a + k * np.array([x * (1.0 - zz), y * (1.0 - zz), z * (3.0 - zz)])
    if model.enable_drag:
        w = model.rotation_rate
        v_rel = np.array([v[0] + w * y, v[1] - w * x, v[2]])
        rho = exponential_density(geodetic_altitude(r))
        a = a - 0.5 * rho * model.ballistic_coefficient * np.linalg.norm(v_rel) * v_rel
    return a


def propagate(model: ReferenceModel, r0, v0, times: np.ndarray, rtol: float = 1e-13, atol: float = 1e-9):
    """Positions and velocities at `times` (seconds from the initial state), shape (n, 3) each."""

    def rhs(_t, state):
        return np.concatenate([state[3:], acceleration(model, state[:3], state[3:])])

    state0 = np.concatenate([np.asarray(r0, float), np.asarray(v0, float)])
    solution = solve_ivp(rhs, (times[0], times[-1]), state0, method="DOP853", t_eval=times, rtol=rtol, atol=atol)
    if not solution.success:
        raise RuntimeError(f"reference propagation failed: {solution.message}")
    return solution.y[:3].T, solution.y[3:].T
