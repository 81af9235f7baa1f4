"""Reference trajectories for station keeping, sampled at the control interval.

* ``natural`` (default): the drag-free trajectory of the gravity field, propagated by a second instance of the
  plant FMU with the non-gravitational forces (drag, SRP) switched off. This is station keeping in GOCE's
  sense: fly the gravitational orbit and cancel everything else. Its cost floor is the integral of
  |a_drag + a_srp|.
* ``circular``: a Keplerian circular orbit, the simplest reference (holding it against J2 costs thrust).
* ``hovering``: a point fixed in a rotating body's frame, r(t) = R_z(theta(t)) r_B, v = omega z x r. Thrust
  holds it against the natural acceleration: its cost floor is the integral of |a_kin - a_natural| along it,
  with a_kin = -omega^2 (x, y, 0) the acceleration of the body-fixed point (``acceleration`` carries a_kin).

Both are computed once for the whole run plus one horizon, as an array of states, because the reference
does not depend on what the spacecraft does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from controllers.kernel.reference import ReferenceTrajectory, interpolate_nodes
from controllers.kernel.units import EARTH, PlanetConstants

__all__ = [
    "ReferenceTrajectory",
    "natural_reference",
    "circular_reference",
    "hovering_reference",
    "interpolate_nodes",
]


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


def hovering_reference(
    point_body: np.ndarray, rotation_angle0: float, rotation_rate: float, step_s: float, n_nodes: int
) -> ReferenceTrajectory:
    """A point ``point_body`` [m] fixed in the frame of a body that turns about the inertial z axis by
    theta(t) = rotation_angle0 + rotation_rate t: r = R_z(theta) r_B, v = omega z x r, a = -omega^2 (x, y, 0)."""
    p = np.asarray(point_body, dtype=float).reshape(3)
    theta = rotation_angle0 + rotation_rate * step_s * np.arange(n_nodes)
    c, s = np.cos(theta), np.sin(theta)
    r = np.column_stack([c * p[0] - s * p[1], s * p[0] + c * p[1], np.full(n_nodes, p[2])])
    v = rotation_rate * np.column_stack([-r[:, 1], r[:, 0], np.zeros(n_nodes)])
    a = -(rotation_rate**2) * np.column_stack([r[:, 0], r[:, 1], np.zeros(n_nodes)])
    return ReferenceTrajectory("hovering", step_s, np.hstack([r, v]), acceleration=a)
