"""What the navigation receives from its sensors: the flight software's side of the sensor interface.

The world's sensor models (``cosim.world.sensor``) produce these; the filter consumes them. Defining the type
here keeps the dependency pointing from the world to the flight software, never back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GnssFix"]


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
