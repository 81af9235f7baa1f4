"""The onboard prior about the atmosphere: Vallado's piecewise exponential model (Table 8-4).

The identification library's drag shape needs an assumed scale height and the theoretical drag coefficient
needs a reference density. Both come from this table, which is what a mission designer would assume before
flight. The truth FMU has its own copy of the table in C (and Harris-Priester besides): the plant and the
onboard prior are deliberately separate models.
"""

from __future__ import annotations

import bisect
import math

__all__ = ["VALLADO_TABLE_8_4", "exponential_density", "scale_height"]

# (base altitude [km], base density [kg/m^3], scale height [km]); Vallado, Fundamentals of Astrodynamics
# and Applications, 4th ed., Table 8-4.
VALLADO_TABLE_8_4: tuple[tuple[float, float, float], ...] = (
    (0.0, 1.225, 7.249),
    (25.0, 3.899e-2, 6.349),
    (30.0, 1.774e-2, 6.682),
    (40.0, 3.972e-3, 7.554),
    (50.0, 1.057e-3, 8.382),
    (60.0, 3.206e-4, 7.714),
    (70.0, 8.770e-5, 6.549),
    (80.0, 1.905e-5, 5.799),
    (90.0, 3.396e-6, 5.382),
    (100.0, 5.297e-7, 5.877),
    (110.0, 9.661e-8, 7.263),
    (120.0, 2.438e-8, 9.473),
    (130.0, 8.484e-9, 12.636),
    (140.0, 3.845e-9, 16.149),
    (150.0, 2.070e-9, 22.523),
    (180.0, 5.464e-10, 29.740),
    (200.0, 2.789e-10, 37.105),
    (250.0, 7.248e-11, 45.546),
    (300.0, 2.418e-11, 53.628),
    (350.0, 9.518e-12, 53.298),
    (400.0, 3.725e-12, 58.515),
    (450.0, 1.585e-12, 60.828),
    (500.0, 6.967e-13, 63.822),
    (600.0, 1.454e-13, 71.835),
    (700.0, 3.614e-14, 88.667),
    (800.0, 1.170e-14, 124.64),
    (900.0, 5.245e-15, 181.05),
    (1000.0, 3.019e-15, 268.00),
)
_BASES = [row[0] for row in VALLADO_TABLE_8_4]


def _band(altitude_km: float) -> tuple[float, float, float]:
    if not (0.0 <= altitude_km <= 1000.0 and math.isfinite(altitude_km)):
        raise ValueError(f"the exponential atmosphere covers 0-1000 km, got {altitude_km!r} km")
    return VALLADO_TABLE_8_4[bisect.bisect_right(_BASES, altitude_km) - 1]


def exponential_density(altitude_km: float) -> float:
    """Density [kg/m^3] at a geometric altitude [km]."""
    h0, rho0, big_h = _band(altitude_km)
    return rho0 * math.exp(-(altitude_km - h0) / big_h)


def scale_height(altitude_km: float) -> float:
    """Scale height [m] of the band that contains the altitude."""
    return _band(altitude_km)[2] * 1e3
