"""Generate the SmallBodyTruth FMU's interface and mesh from one table, at build time.

:func:`write_generated` writes, into a build's staging directory,

* ``modelDescription.xml`` (FMI 3.0 arrays or FMI 2.0 scalarised ``r[1]`` ... names),
* ``sources/buildDescription.xml`` (FMI 3.0),
* ``sources/smallbody_variables.h`` (value references, storage offsets and start values for C),
* ``sources/smallbody_constants.h`` and ``sources/smallbody_mesh.h`` (:mod:`fmu.tools.polyhedron`),
* ``sources/orbit_instance.h``, a one-line include of ``smallbody_instance.h`` for the shared wrappers.

The constants in the model description (``mu``, ``equatorial_radius``, ``j2``, ``j3``, ``c20``, ``c22``,
...) are computed from the same mesh object that is written into the C header, so the XML and the C
cannot disagree. Nothing generated is committed. Value references follow ``make_interface.py``: FMI 3.0
uses the variable id; FMI 2.0 element k of variable id uses ``10 * id + k``.
"""

from __future__ import annotations

import math
from pathlib import Path

from fmu.tools import polyhedron
from fmu.tools.make_interface import (
    UNITS,
    ModelIdentity,
    Variable,
    _f,
    render_c_header,
    render_fmi2,
    render_fmi3,
    render_fmi3_build_description,
)

MODEL_IDENTIFIER = "SmallBodyTruth"
INSTANTIATION_TOKEN = "{5b1f0c3e-7e7a-4d43-9f1e-433e405b0d1a}"
DESCRIPTION = (
    "Small-body truth orbit (433 Eros-like): constant-density polyhedron gravity (Werner-Scheeres), "
    "rotation about the pole, SRP with the mesh's shadow, solar tide, thrust; DOP853 integration"
)
#: The heterogeneous variant (``fmu.tools.polyhedron.lobed_body``): the same shape with a denser lobe inside,
#: a second model (its own constants) rather than a parameter, so that every constant it exposes is its own.
LOBE_MODEL_IDENTIFIER = "SmallBodyLobeTruth"
LOBE_INSTANTIATION_TOKEN = "{9d2e61a4-3c5b-4f0e-8a71-1b6c0e4d7f29}"
LOBE_DESCRIPTION = (
    "Small-body truth orbit (433 Eros-like shape, heterogeneous): polyhedron gravity of the shape plus a "
    "denser lobe (a second polyhedron, +20 % density; Werner-Scheeres), rotation about the composite's "
    "principal axis, SRP with the mesh's shadow, solar tide, thrust; DOP853 integration"
)
#: The body variants :func:`write_generated` builds.
BODIES = ("homogeneous", "lobe")

#: C sources compiled into the FMU with the shared FMI wrapper (fmu/build.py stages the shared ones).
SOURCE_FILES = ("polyhedron.c", "smallbody_core.c", "smallbody_instance.c", "fmu_instance.c", "integrator.c")

# Default orbit: 40 km circular (point-mass speed), equatorial and prograde in the inertial frame N.
_R0 = 40.0e3
_V0 = math.sqrt(polyhedron.EROS_GM / _R0)

_UNITS = {**UNITS, "rad": {"rad": 1}}  # the Earth FMU's units and a plain angle


def variables(constants: dict) -> tuple[Variable, ...]:
    """The variable table; ``constants`` is :func:`fmu.tools.polyhedron.body_constants` of the mesh."""
    k = constants
    return (
        _f("time", "independent", "continuous", "Simulation time since the epoch", unit="s"),
        _f("u", "input", "continuous", "Commanded thrust acceleration, inertial frame N", (0.0, 0.0, 0.0), "m/s2", 3),
        # outputs with the names of the Earth FMU's, so the unchanged master can drive this plant
        _f("r", "output", "continuous", "Position, inertial frame N (body-centred, z = pole)", unit="m", size=3),
        _f("v", "output", "continuous", "Velocity, inertial frame N", unit="m/s", size=3),
        _f("a_natural", "output", "continuous", "Gravity + SRP + solar tide, N", unit="m/s2", size=3),
        _f("a_gravity", "output", "continuous", "Gravity of the selected model, N", unit="m/s2", size=3),
        _f("a_drag", "output", "continuous", "Always zero: no atmosphere", unit="m/s2", size=3),
        _f("a_srp", "output", "continuous", "SRP (cannonball, mesh shadow), N", unit="m/s2", size=3),
        _f(
            "a_third_body",
            "output",
            "continuous",
            "Solar tide (the Sun's pull relative to the body's), N",
            unit="m/s2",
            size=3,
        ),
        _f("altitude", "output", "continuous", "Distance to the mesh surface (negative inside)", unit="m"),
        _f("density", "output", "continuous", "Always zero: no atmosphere", unit="kg/m3"),
        _f("mass", "output", "continuous", "Spacecraft mass", unit="kg"),
        _f("delta_v", "output", "continuous", "Integral of |u| dt", unit="m/s"),
        _f("gravity_potential", "output", "continuous", "Gravity potential U (a_gravity = grad U)", unit="m2/s2"),
        # small-body extras
        _f("r_bf", "output", "continuous", "Position, body-fixed frame B (principal axes)", unit="m", size=3),
        _f("v_bf", "output", "continuous", "Velocity relative to the rotating frame, in B", unit="m/s", size=3),
        _f("a_gravity_bf", "output", "continuous", "Gravity acceleration in B", unit="m/s2", size=3),
        _f("rotation_angle", "output", "continuous", "Rotation angle of B about z_N, in [0, 2 pi)", unit="rad"),
        _f("sun_direction", "output", "continuous", "Unit vector from the body centre to the Sun, N", size=3),
        _f("sun_distance", "output", "continuous", "Sun-body distance", unit="m"),
        _f("sunlit", "output", "continuous", "1 in sunlight, 0 in the body's shadow (SRP on)"),
        # constants of the body (from the mesh, at build time)
        _f("mu", "output", "constant", "GM of the body (NEAR-Shoemaker)", (k["gm"],), "m3/s2"),
        _f(
            "equatorial_radius",
            "output",
            "constant",
            "Reference radius of the harmonic coefficients",
            (k["reference_radius"],),
            "m",
        ),
        _f("j2", "output", "constant", "Unnormalised J2 = -C20 of the body", (k["J2"],)),
        _f("j3", "output", "constant", "Unnormalised J3 = -C30 of the body", (k["J3"],)),
        _f("rotation_rate", "output", "constant", "Spin rate about z (5.27 h)", (k["rotation_rate"],), "rad/s"),
        _f("c20", "output", "constant", "Unnormalised C20 of the body (R = equatorial_radius)", (k["C20"],)),
        _f("c22", "output", "constant", "Unnormalised C22 of the body (R = equatorial_radius)", (k["C22"],)),
        _f("bulk_density", "output", "constant", "Base density of the mesh that gives mu", (k["density"],), "kg/m3"),
        _f(
            "density_contrast",
            "output",
            "constant",
            "Density of the interior region over the base density, minus 1 (0: homogeneous, no region)",
            (k.get("density_contrast", 0.0),),
        ),
        _f("bounding_radius", "output", "constant", "Largest vertex distance", (k["bounding_radius"],), "m"),
        # parameters
        _f("r0", "parameter", "fixed", "Initial position, N", (_R0, 0.0, 0.0), "m", 3),
        _f("v0", "parameter", "fixed", "Initial velocity, N", (0.0, _V0, 0.0), "m/s", 3),
        _f("mass0", "parameter", "fixed", "Initial spacecraft mass", (1000.0,), "kg"),
        _f("reflectivity_coefficient", "parameter", "fixed", "SRP reflectivity coefficient Cr", (1.3,)),
        _f("srp_area", "parameter", "fixed", "SRP cross-section area", (10.0,), "m2"),
        _f("isp", "parameter", "fixed", "Specific impulse; 0 means no mass flow", (0.0,), "s"),
        _f(
            "epoch_jd",
            "parameter",
            "fixed",
            "Epoch of time = 0 as a Julian date (TDB); sets the heliocentric mean anomaly",
            (2451545.0,),
        ),
        _f("rtol", "parameter", "fixed", "Relative tolerance of the DOP853 integrator", (1e-10,)),
        _f("atol", "parameter", "fixed", "Absolute tolerance of the DOP853 integrator (SI units)", (1e-8,)),
        _f("rotation_angle0", "parameter", "fixed", "Rotation angle of B at t = 0", (0.0,), "rad"),
        _f(
            "heliocentric_eccentricity",
            "parameter",
            "fixed",
            "Eccentricity of the heliocentric orbit (a = 1.458 AU); 0 = circular, Eros: 0.2227",
            (0.0,),
        ),
        _f(
            "heliocentric_mean_anomaly",
            "parameter",
            "fixed",
            "Heliocentric mean anomaly at J2000.0 [deg]",
            (0.0,),
        ),
        Variable("enable_srp", "Boolean", "parameter", "fixed", "Solar radiation pressure on", (True,)),
        Variable("enable_third_body", "Boolean", "parameter", "fixed", "Solar tide on", (True,)),
        Variable(
            "gravity_model",
            "Int32",
            "parameter",
            "fixed",
            "0 = point mass, 1 = polyhedron, 2 = degree-2 harmonics (c20, c22)",
            (1,),
        ),
        Variable(
            "shadow_model",
            "Int32",
            "parameter",
            "fixed",
            "0 = none, 1 = cylindrical shadow of the mesh (2 is accepted as 1)",
            (1,),
        ),
    )


SMALLBODY_TRUTH = ModelIdentity(
    identifier=MODEL_IDENTIFIER,
    token=INSTANTIATION_TOKEN,
    description=DESCRIPTION,
    generator="fmu/tools/smallbody_interface.py",
    source_files=SOURCE_FILES,
    units=_UNITS,
    stop_time="75600",
    header_guard="SMALLBODY_VARIABLES_H",
    header_comment=(
        "/* Variable table of SmallBodyTruth, generated at build time by fmu/tools/smallbody_interface.py */"
    ),
)


SMALLBODY_LOBE_TRUTH = ModelIdentity(
    identifier=LOBE_MODEL_IDENTIFIER,
    token=LOBE_INSTANTIATION_TOKEN,
    description=LOBE_DESCRIPTION,
    generator="fmu/tools/smallbody_interface.py",
    source_files=SOURCE_FILES,
    units=_UNITS,
    stop_time="75600",
    header_guard="SMALLBODY_VARIABLES_H",
    header_comment=(
        "/* Variable table of SmallBodyLobeTruth, generated at build time by fmu/tools/smallbody_interface.py */"
    ),
)


def write_generated(staging: Path, fmi_version: int, body: str = "homogeneous") -> dict:
    """Write the generated model description and headers into an unpacked source FMU; returns the constants.

    ``body``: ``"homogeneous"`` (SmallBodyTruth, the Eros-like mesh at one density) or ``"lobe"``
    (SmallBodyLobeTruth, :func:`fmu.tools.polyhedron.lobed_body`: the shape and its denser lobe)."""
    if body not in BODIES:
        raise ValueError(f"body must be one of {BODIES}, got {body!r}")
    staging = Path(staging)
    sources = staging / "sources"
    sources.mkdir(parents=True, exist_ok=True)
    if body == "lobe":
        composite = polyhedron.lobed_body()
        constants = polyhedron.composite_constants(composite)
        polyhedron.write_c_headers(sources, composite.shape, constants, composite.region)
        identity = SMALLBODY_LOBE_TRUTH
    else:
        mesh = polyhedron.eros_like_mesh()
        constants = polyhedron.body_constants(mesh)
        polyhedron.write_c_headers(sources, mesh, constants)
        identity = SMALLBODY_TRUTH
    table = variables(constants)
    (sources / "smallbody_variables.h").write_text(render_c_header(table, identity))
    (sources / "orbit_instance.h").write_text(
        "/* The shared FMI wrappers and fmu_instance.c include orbit_instance.h; for SmallBodyTruth it is this\n"
        " * (generated) file. */\n"
        '#include "smallbody_instance.h"\n'
    )
    if fmi_version == 3:
        (staging / "modelDescription.xml").write_text(render_fmi3(table, identity))
        (sources / "buildDescription.xml").write_text(render_fmi3_build_description(identity))
    else:
        (staging / "modelDescription.xml").write_text(render_fmi2(table, identity))
    return constants
