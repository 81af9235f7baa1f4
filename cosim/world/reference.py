"""Reference trajectories for station keeping, sampled at the control interval.

* ``natural`` (default): the drag-free trajectory of the gravity field, propagated by a second instance of the
  plant FMU with the non-gravitational forces (drag, SRP) switched off. This is station keeping in GOCE's
  sense: fly the gravitational orbit and cancel everything else. Its cost floor is the integral of
  |a_drag + a_srp|.
* ``circular``: a Keplerian circular orbit, the simplest reference (holding it against J2 costs thrust).

Both are computed once for the whole run plus one horizon, as an array of states, because the reference
does not depend on what the spacecraft does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.kernel.units import EARTH, PlanetConstants

__all__ = ["ReferenceTrajectory", "ApproachGovernor", "natural_reference", "circular_reference"]


@dataclass(frozen=True)
class ReferenceTrajectory:
    """Reference states (M, 6) [m, m/s] at times ``t0 + k * step_s``.

    ``acceleration`` (M, 3) [m/s^2], for a natural reference, is the gravitational acceleration (field and
    third bodies) the reference plant applied at each node; None for a reference without one.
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


def natural_reference(
    fmu_path: str | Path,
    initial_state: np.ndarray,
    step_s: float,
    n_nodes: int,
    plant_parameters: Mapping[str, float | Sequence[float] | bool | int],
) -> ReferenceTrajectory:
    """Propagate the drag-free, SRP-free trajectory with a second plant instance.

    ``plant_parameters`` are the plant's own settings (gravity field, third bodies, epoch, tolerances);
    drag and SRP are switched off here, whatever they say.
    """
    from cosim.world.plant import FmuPlant

    params = dict(plant_parameters)
    params.update(
        r0=[float(c) for c in initial_state[:3]],
        v0=[float(c) for c in initial_state[3:6]],
        enable_drag=False,
        enable_srp=False,
    )
    with FmuPlant(fmu_path, instance_name="reference") as plant:
        # An FMU sets only the parameters it has (a plant without ``isp`` keeps its own mass model).
        known = set(plant.parameter_names)
        plant.reset(parameters={k: v for k, v in params.items() if k in known})
        data = plant.propagate(n_nodes - 1, step_s)
    states = np.hstack([np.asarray(data["r"]), np.asarray(data["v"])])
    return ReferenceTrajectory("natural", step_s, states, acceleration=np.asarray(data["a_natural"]))


def circular_reference(
    initial_state: np.ndarray, step_s: float, n_nodes: int, body: PlanetConstants = EARTH
) -> ReferenceTrajectory:
    """A Keplerian circular orbit through the initial position, in the plane of the initial velocity."""
    r0 = np.asarray(initial_state[:3], dtype=float)
    v0 = np.asarray(initial_state[3:6], dtype=float)
    radius = float(np.linalg.norm(r0))
    e_r = r0 / radius
    h = np.cross(r0, v0)
    e_n = h / np.linalg.norm(h)
    e_t = np.cross(e_n, e_r)
    n = math.sqrt(body.mu / radius**3)
    theta = n * step_s * np.arange(n_nodes)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    r = radius * (c * e_r + s * e_t)
    v = radius * n * (-s * e_r + c * e_t)
    return ReferenceTrajectory("circular", step_s, np.hstack([r, v]))


@dataclass(frozen=True)
class ApproachGovernor:
    """Shapes what the NMPC tracks during the approach: a slow phasing instead of a dash.

    A 20-minute horizon cannot plan a fuel-efficient phasing over several orbits: given a 2 km along-track
    error it thrusts at the bound and overshoots. The governor instead hands the NMPC the reference
    shifted along-track by d(t) = d0 (1 + cos(pi t / T)) / 2 for t < T (and 0 after), with the radial
    offset x = -2 d'/(3 n) that makes that drift natural (Hill-Clohessy-Wiltshire: a lower orbit drifts
    ahead at -1.5 n x). The shaped reference is then nearly a natural relative orbit, so following it costs
    about 2 * n * max|x| / 2 of delta-v (0.1 m/s for 2 km in 6 h at 250 km) rather than metres per second.
    Metrics are still computed against the true reference.

    Attributes:
        along_track_offset_m: d0, the initial along-track offset of the spacecraft from the reference [m].
        duration_s: T, the approach duration [s]; 0 disables the governor.
    """

    along_track_offset_m: float
    duration_s: float

    def shift(self, t_s: float) -> tuple[float, float, float]:
        """Along-track offset d [m] and its first two time derivatives at t."""
        if self.duration_s <= 0.0 or t_s >= self.duration_s:
            return 0.0, 0.0, 0.0
        w = math.pi / self.duration_s
        d0 = self.along_track_offset_m
        return (
            0.5 * d0 * (1.0 + math.cos(w * t_s)),
            -0.5 * d0 * w * math.sin(w * t_s),
            -0.5 * d0 * w * w * math.cos(w * t_s),
        )

    def shaped(self, state: np.ndarray, t_s: float) -> np.ndarray:
        """The reference state at t, moved to the governed relative position (unchanged after T)."""
        d, d_dot, d_ddot = self.shift(t_s)
        if d == 0.0 and d_dot == 0.0:
            return state
        return self._shaped_rows(np.asarray(state, dtype=float)[None, :], np.array([[d, d_dot, d_ddot]]))[0]

    def window(self, reference: ReferenceTrajectory, k: int, n_steps: int) -> np.ndarray:
        """The shaped reference over an NMPC horizon (n_steps + 1 nodes from node k)."""
        states = reference.window(k, n_steps)
        t0 = k * reference.step_s
        if self.duration_s <= 0.0 or t0 >= self.duration_s:
            return states
        shifts = np.array([self.shift(t0 + j * reference.step_s) for j in range(n_steps + 1)])
        moved = (shifts[:, 0] != 0.0) | (shifts[:, 1] != 0.0)  # as in shaped(): nodes after T stay unchanged
        if moved.all():
            return self._shaped_rows(states, shifts)
        out = np.array(states, dtype=float)
        out[moved] = self._shaped_rows(out[moved], shifts[moved])
        return out

    # Whole-window arithmetic: shaped() for all nodes at once, with the 3-vector cross and dot products
    # written out per row (np.cross and np.linalg.norm on single 3-vectors cost microseconds each).
    @staticmethod
    def _shaped_rows(states: np.ndarray, shifts: np.ndarray) -> np.ndarray:
        """shaped() for rows of states (N, 6) with their shifts [d, d', d''] (N, 3)."""
        cross, dot = ApproachGovernor._cross, ApproachGovernor._dot
        r, v = states[:, 0:3], states[:, 3:6]
        d, d_dot, d_ddot = shifts[:, 0:1], shifts[:, 1:2], shifts[:, 2:3]
        radius = np.sqrt(dot(r, r))
        h = cross(r, v)
        h_norm = np.sqrt(dot(h, h))
        e_n = h / h_norm
        n = h_norm / radius**2  # local orbital rate
        # Along-track shift: rotate the natural state about the orbit normal (another natural state), by
        # Rodrigues' formula.
        theta = d / radius
        c, s = np.cos(theta), np.sin(theta)
        r_s = r * c + cross(e_n, r) * s + e_n * dot(e_n, r) * (1.0 - c)
        v_s = v * c + cross(e_n, v) * s + e_n * dot(e_n, v) * (1.0 - c)
        e_r = r_s / radius
        e_t = cross(e_n, e_r)
        x = -2.0 * d_dot / (3.0 * n)
        x_dot = -2.0 * d_ddot / (3.0 * n)
        # Relative velocity in the rotating frame is (x', d', 0); add the transport term w x (x e_r).
        return np.hstack([r_s + x * e_r, v_s + x_dot * e_r + (d_dot + n * x) * e_t])

    @staticmethod
    def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Row-wise a x b of (N, 3) arrays."""
        a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
        b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
        return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)

    @staticmethod
    def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Row-wise a . b of (N, 3) arrays, as a column (N, 1)."""
        return a[:, 0:1] * b[:, 0:1] + a[:, 1:2] * b[:, 1:2] + a[:, 2:3] * b[:, 2:3]
