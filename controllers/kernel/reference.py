"""The station the flight software is given: reference states at the control nodes.

A reference is data, not a model: the world computes it once for the whole run (``cosim.world.reference``:
a natural orbit propagated in the truth's gravity field, a circular orbit, or a point fixed in a rotating
body), and the flight software's guidance and control track it. It lives in the kernel because both sides
read it and neither owns its meaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ReferenceTrajectory", "interpolate_nodes"]


@dataclass(frozen=True)
class ReferenceTrajectory:
    """Reference states (M, 6) [m, m/s] at times ``k * step_s``, k = 0 .. M - 1.

    ``acceleration`` (M, 3) [m/s^2], for a natural reference, is the gravitational acceleration (field and
    third bodies) the reference plant applied at each node; for a hovering reference the kinematic
    acceleration of the body-fixed point; None for a reference without one.
    """

    kind: str
    step_s: float
    states: np.ndarray
    acceleration: np.ndarray | None = None

    def __len__(self) -> int:
        return self.states.shape[0]

    def window(self, k: int, n_steps: int) -> np.ndarray:
        """States at nodes k .. k + n_steps (n_steps + 1 rows) for an NMPC horizon."""
        if k < 0 or k + n_steps >= len(self):
            raise IndexError(
                f"reference has {len(self)} nodes; the horizon at node {k} needs nodes up to {k + n_steps}"
            )
        return self.states[k : k + n_steps + 1]

    def at(self, k: int) -> np.ndarray:
        return self.states[k]

    @property
    def times(self) -> np.ndarray:
        """The node times k * step_s [s] (the reference starts at the library epoch)."""
        return self.step_s * np.arange(len(self.states))


def interpolate_nodes(values: np.ndarray, step_s: float, t: float) -> np.ndarray:
    """Node values (M, ...) at the nodes k * step_s, at time t [s]: linear between nodes, held at the ends
    (as np.interp), in one operation (this runs at every sensor sub-step)."""
    last = len(values) - 1
    x = min(max(t / step_s, 0.0), float(last))
    k = min(int(x), last - 1) if last > 0 else 0
    f = x - k
    return values[k] * (1.0 - f) + values[min(k + 1, last)] * f
