"""The numbers the flight software is given about the small body, filled from the truth's mesh or FMU.

``controllers`` never imports ``fmu``: its rotating-body library (:mod:`controllers.kernel.small_body_library`)
takes a :class:`~controllers.kernel.units.SmallBodyConstants` and a
:class:`~controllers.kernel.small_body_library.SunLine`. These helpers fill them on the world side:

* :func:`mesh_constants` — from the polyhedron's exact harmonic coefficients
  (:func:`fmu.tools.polyhedron.harmonic_coefficients`), the "theory" values of the library's coefficients;
* :func:`lobe_constants` — the same for the heterogeneous body (SmallBodyLobeTruth: the shape and its denser
  lobe, :func:`fmu.tools.polyhedron.lobed_body`), and :func:`lobe_shape_constants` for its shape at one
  density about the same centre of mass: the field a shape model implies, what the density adds is the rest;
* :func:`plant_constants` — from the constants a small-body FMU exposes (mu, R, c20, c22, j3 = -C30,
  rotation rate) and its current rotation angle and Sun distance; the FMU exposes no degree-4 coefficients,
  so C40, C42, C44 stay NaN there (take them from :func:`mesh_constants` of the same mesh);
* :func:`plant_sun_line` — the Sun line through the FMU's ``sun_direction`` now and after a coast.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from controllers.kernel.small_body_library import SunLine
from controllers.kernel.units import SmallBodyConstants

if TYPE_CHECKING:  # only for the annotation: the scenario's checks use this module without fmpy
    from cosim.world.plant import FmuPlant
from fmu.tools import polyhedron as P

__all__ = [
    "shipped_body_limits",
    "shipped_body_extent",
    "SOLAR_PRESSURE_1AU",
    "ASTRONOMICAL_UNIT",
    "mesh_constants",
    "lobe_constants",
    "lobe_shape_constants",
    "shipped_theories",
    "plant_constants",
    "plant_sun_line",
]

SOLAR_PRESSURE_1AU = 4.56e-6  # N/m^2, as in both FMUs
ASTRONOMICAL_UNIT = 1.495978707e11  # m
DEFAULT_SUN_DISTANCE = 1.458 * ASTRONOMICAL_UNIT  # the small-body FMU's circular heliocentric orbit


def mesh_constants(
    mesh: P.Mesh | None = None,
    gm: float = P.EROS_GM,
    reference_radius: float = P.EROS_REFERENCE_RADIUS,
    rotation_angle0: float = 0.0,
    sun_distance: float = DEFAULT_SUN_DISTANCE,
) -> SmallBodyConstants:
    """The body constants of a mesh (default: the FMU's Eros-like mesh) with its exact C20, C22, C30, C40, C42, C44."""
    mesh = P.eros_like_mesh() if mesh is None else mesh
    c = P.harmonic_coefficients(mesh.vertices, mesh.faces, reference_radius)
    return _from_coefficients(c, gm, reference_radius, rotation_angle0, sun_distance, "Eros-like mesh")


@functools.lru_cache(maxsize=1)
def _lobed_body() -> P.CompositeBody:
    return P.lobed_body()


def lobe_constants(
    gm: float = P.EROS_GM,
    reference_radius: float = P.EROS_REFERENCE_RADIUS,
    rotation_angle0: float = 0.0,
    sun_distance: float = DEFAULT_SUN_DISTANCE,
) -> SmallBodyConstants:
    """The heterogeneous body's constants (SmallBodyLobeTruth): the composite's exact harmonics."""
    c = P.composite_harmonic_coefficients(_lobed_body(), reference_radius)
    return _from_coefficients(
        c, gm, reference_radius, rotation_angle0, sun_distance, "Eros-like shape with a dense lobe"
    )


def lobe_shape_constants(
    gm: float = P.EROS_GM,
    reference_radius: float = P.EROS_REFERENCE_RADIUS,
    rotation_angle0: float = 0.0,
    sun_distance: float = DEFAULT_SUN_DISTANCE,
) -> SmallBodyConstants:
    """The heterogeneous body's *shape* at one density with the same GM, about the body's centre of mass (the
    frame it spins in): the field a shape model implies (degree 1, the offset of the shape's centroid from the
    centre of mass, is not a library term). Truth minus this is what the density adds."""
    return mesh_constants(_lobed_body().shape, gm, reference_radius, rotation_angle0, sun_distance)


def _from_coefficients(
    c: dict, gm: float, reference_radius: float, rotation_angle0: float, sun_distance: float, name: str
) -> SmallBodyConstants:
    return SmallBodyConstants(
        mu=gm,
        equatorial_radius=reference_radius,
        c20=c["C20"],
        c22=c["C22"],
        c30=c["C30"],
        c40=c["C40"],
        c42=c["C42"],
        c44=c["C44"],
        rotation_rate=2.0 * np.pi / P.EROS_ROTATION_PERIOD,
        rotation_angle0=rotation_angle0,
        solar_pressure=SOLAR_PRESSURE_1AU * (ASTRONOMICAL_UNIT / sun_distance) ** 2,
        name=name,
    )


def shipped_theories(gm: float, rotation_angle0: float) -> tuple[SmallBodyConstants, ...]:
    """The shipped bodies' exact constants (the homogeneous mesh, the lobed body): a plant is judged against
    the one whose C20 and C22 it flies."""
    return (
        mesh_constants(gm=gm, rotation_angle0=rotation_angle0),
        lobe_constants(gm=gm, rotation_angle0=rotation_angle0),
    )


def plant_constants(plant: FmuPlant) -> SmallBodyConstants:
    """The constants a small-body FMU flies, with its rotation angle and Sun distance at the current time.

    The epoch of the returned constants is the plant's current time (rotation_angle0 = its rotation angle
    now), so a library built from them takes times since now. C40, C42, C44 are NaN: the FMU does not expose
    them (its model description has c20, c22 and j3 only); :func:`mesh_constants` has the mesh's.
    """

    def scalar(name: str) -> float:
        return float(plant.read(name))

    return SmallBodyConstants(
        mu=scalar("mu"),
        equatorial_radius=scalar("equatorial_radius"),
        c20=scalar("c20"),
        c22=scalar("c22"),
        c30=-scalar("j3"),
        rotation_rate=scalar("rotation_rate"),
        rotation_angle0=scalar("rotation_angle"),
        solar_pressure=SOLAR_PRESSURE_1AU * (ASTRONOMICAL_UNIT / scalar("sun_distance")) ** 2,
        name=plant.model_description.modelName,
    )


def plant_sun_line(directions: np.ndarray, times: np.ndarray) -> SunLine:
    """The uniform rotation through the first and last of the FMU's ``sun_direction`` samples (N, 3) at
    ``times`` (N,) [s]; times are then taken since ``times[0]``. Exact for the circular heliocentric orbit."""
    d, t = np.asarray(directions, float), np.asarray(times, float)
    return SunLine.through(d[0], d[-1], float(t[-1] - t[0]))


@functools.lru_cache(maxsize=1)
def shipped_body_limits() -> tuple[float, float]:
    """(GM [m^3/s^2], bounding radius [m]) of the shipped Eros-like body, for the scenario's checks."""
    mesh = P.eros_like_mesh()
    return P.EROS_GM, float(np.linalg.norm(mesh.vertices, axis=1).max())


@functools.lru_cache(maxsize=1)
def shipped_body_extent() -> tuple[float, float, float]:
    """Half the extent of the shipped mesh along its principal axes x, y, z [m] (for drawing it)."""
    v = P.eros_like_mesh().vertices
    half = 0.5 * (v.max(axis=0) - v.min(axis=0))
    return float(half[0]), float(half[1]), float(half[2])
