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
from xml.sax.saxutils import escape

from fmu.tools import polyhedron
from fmu.tools.make_interface import UNITS, Variable, _f, _fmt, _needs_start

MODEL_IDENTIFIER = "SmallBodyTruth"
MODEL_NAME = "SmallBodyTruth"
INSTANTIATION_TOKEN = "{5b1f0c3e-7e7a-4d43-9f1e-433e405b0d1a}"
FMI2_ELEMENTS_PER_ID = 10
DESCRIPTION = (
    "Small-body truth orbit (433 Eros-like): constant-density polyhedron gravity (Werner-Scheeres), "
    "rotation about the pole, SRP with the mesh's shadow, solar tide, thrust; DOP853 integration"
)

#: Small-body C sources (fmu/smallbody) and the shared ones (fmu/sources) compiled into the FMU.
SOURCE_FILES = ("polyhedron.c", "smallbody_core.c", "smallbody_instance.c", "integrator.c")
SHARED_FILES = ("integrator.c", "integrator.h", "dop853_coefficients.h", "fmi3_wrapper.c", "fmi2_wrapper.c")
FMI3_WRAPPER = "fmi3_wrapper.c"
FMI2_WRAPPER = "fmi2_wrapper.c"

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
        _f("j2", "output", "constant", "Unnormalised J2 = -C20 of the mesh", (k["J2"],)),
        _f("j3", "output", "constant", "Unnormalised J3 = -C30 of the mesh", (k["J3"],)),
        _f("rotation_rate", "output", "constant", "Spin rate about z (5.27 h)", (k["rotation_rate"],), "rad/s"),
        _f("c20", "output", "constant", "Unnormalised C20 of the mesh (R = equatorial_radius)", (k["C20"],)),
        _f("c22", "output", "constant", "Unnormalised C22 of the mesh (R = equatorial_radius)", (k["C22"],)),
        _f("bulk_density", "output", "constant", "Density of the mesh that gives mu", (k["density"],), "kg/m3"),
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


def _model_description_head(fmi_version: int) -> list[str]:
    token_attr = "instantiationToken" if fmi_version == 3 else "guid"
    return [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="{fmi_version}.0" modelName="{MODEL_NAME}" '
        f'{token_attr}="{INSTANTIATION_TOKEN}"',
        f'  description="{escape(DESCRIPTION)}"',
        '  generationTool="fmu/tools/smallbody_interface.py" variableNamingConvention="structured"'
        + ("" if fmi_version == 3 else '\n  numberOfEventIndicators="0"')
        + ">",
    ]


def _units() -> list[str]:
    lines = ["  <UnitDefinitions>"]
    for name, base in _UNITS.items():
        attrs = " ".join(f'{k}="{v}"' for k, v in base.items())
        lines.append(f'    <Unit name="{name}"><BaseUnit {attrs}/></Unit>')
    lines.append("  </UnitDefinitions>")
    return lines


_TAIL = [
    "  <LogCategories>",
    '    <Category name="logStatusError" description="Failed steps and bad states"/>',
    "  </LogCategories>",
    '  <DefaultExperiment startTime="0" stopTime="75600" stepSize="60"/>',
    "  <ModelVariables>",
]


def render_fmi3(table: tuple[Variable, ...]) -> str:
    lines = [
        *_model_description_head(3),
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true"',
        '    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false"',
        '    canSerializeFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>',
        *_units(),
        *_TAIL,
    ]
    for vr, var in enumerate(table):
        attrs = [
            f'name="{var.name}"',
            f'valueReference="{vr}"',
            f'causality="{var.causality}"',
            f'variability="{var.variability}"',
            f'description="{escape(var.description)}"',
        ]
        if var.type == "Float64" and var.unit:
            attrs.append(f'unit="{var.unit}"')
        if _needs_start(var):
            attrs.append(f'start="{" ".join(_fmt(v) for v in var.start)}"')
        if var.size == 3:
            lines.append(f'    <{var.type} {" ".join(attrs)}><Dimension start="3"/></{var.type}>')
        else:
            lines.append(f"    <{var.type} {' '.join(attrs)}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [f'    <Output valueReference="{vr}"/>' for vr, var in enumerate(table) if var.causality == "output"]
    lines += [
        f'    <InitialUnknown valueReference="{vr}"/>'
        for vr, var in enumerate(table)
        if var.causality == "output" and var.variability != "constant"
    ]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_fmi3_build_description() -> str:
    files = "\n".join(f'      <SourceFile name="{name}"/>' for name in (*SOURCE_FILES, FMI3_WRAPPER))
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f'  <BuildConfiguration modelIdentifier="{MODEL_IDENTIFIER}">',
            '    <SourceFileSet language="C99">',
            files,
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


_FMI2_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}


def render_fmi2(table: tuple[Variable, ...]) -> str:
    lines = [
        *_model_description_head(2),
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true"',
        '    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false"',
        '    canSerializeFMUstate="false">',
        "    <SourceFiles>",
        *(f'      <File name="{name}"/>' for name in (*SOURCE_FILES, FMI2_WRAPPER)),
        "    </SourceFiles>",
        "  </CoSimulation>",
        *_units(),
        *_TAIL,
    ]
    index = 0
    outputs, initial_unknowns = [], []
    for vid, var in enumerate(table):
        if var.causality == "independent":
            continue  # FMI 2.0 has no explicit time variable
        for k in range(var.size):
            index += 1
            name = f"{var.name}[{k + 1}]" if var.size == 3 else var.name
            attrs = [
                f'name="{name}"',
                f'valueReference="{FMI2_ELEMENTS_PER_ID * vid + k}"',
                f'causality="{var.causality}"',
                f'variability="{var.variability}"',
                f'description="{escape(var.description)}"',
            ]
            if var.causality == "output":
                outputs.append(index)
                if var.variability == "continuous":
                    initial_unknowns.append(index)
            elem = [f'unit="{var.unit}"'] if (var.type == "Float64" and var.unit) else []
            if _needs_start(var):
                elem.append(f'start="{_fmt(var.start[k])}"')
            lines.append(f"    <ScalarVariable {' '.join(attrs)}>")
            lines.append(f"      <{_FMI2_TYPES[var.type]} {' '.join(elem)}/>")
            lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{i}"/>' for i in outputs]
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    lines += [f'      <Unknown index="{i}"/>' for i in initial_unknowns]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


_C_TYPES = {"Float64": "ORBIT_FLOAT64", "Int32": "ORBIT_INT32", "Boolean": "ORBIT_BOOLEAN"}
_C_ACCESS = {
    "independent": "ORBIT_READ_ONLY",
    "output": "ORBIT_READ_ONLY",
    "input": "ORBIT_INPUT",
    "parameter": "ORBIT_PARAMETER",
}


def render_c_header(table: tuple[Variable, ...]) -> str:
    """The variable table with the ``ORBIT_*`` names that the shared FMI wrappers expect."""
    offsets = {"Float64": 0, "Int32": 0, "Boolean": 0}
    defines, rows = [], []
    starts: dict[str, list[str]] = {"Float64": [], "Int32": [], "Boolean": []}
    for vid, var in enumerate(table):
        upper, offset = var.name.upper(), offsets[var.type]
        defines += [f"#define VR_{upper} {vid}", f"#define OFF_{upper} {offset}"]
        rows.append(
            f"    {{{vid}, {_C_TYPES[var.type]}, {_C_ACCESS[var.causality]}, {var.size}, {offset}}}, /* {var.name} */"
        )
        for value in var.start if var.start else (0,) * var.size:
            starts[var.type].append(repr(float(value)) if var.type == "Float64" else str(int(value)))
        offsets[var.type] += var.size
    return "\n".join(
        [
            "/* Variable table of SmallBodyTruth, generated at build time by fmu/tools/smallbody_interface.py */",
            "#ifndef SMALLBODY_VARIABLES_H",
            "#define SMALLBODY_VARIABLES_H",
            "",
            f'#define ORBIT_MODEL_IDENTIFIER "{MODEL_IDENTIFIER}"',
            f'#define ORBIT_INSTANTIATION_TOKEN "{INSTANTIATION_TOKEN}"',
            f"#define ORBIT_FMI2_ELEMENTS_PER_ID {FMI2_ELEMENTS_PER_ID}",
            f"#define ORBIT_N_VARIABLES {len(table)}",
            f"#define ORBIT_N_FLOAT64 {offsets['Float64']}",
            f"#define ORBIT_N_INT32 {offsets['Int32']}",
            f"#define ORBIT_N_BOOLEAN {offsets['Boolean']}",
            "",
            "typedef enum { ORBIT_FLOAT64, ORBIT_INT32, ORBIT_BOOLEAN } OrbitVariableType;",
            "typedef enum { ORBIT_READ_ONLY, ORBIT_INPUT, ORBIT_PARAMETER } OrbitVariableAccess;",
            "",
            "typedef struct {",
            "    unsigned int id;",
            "    OrbitVariableType type;",
            "    OrbitVariableAccess access;",
            "    int size;",
            "    int offset; /* into the value store of its type */",
            "} OrbitVariable;",
            "",
            *defines,
            "",
            "static const OrbitVariable ORBIT_VARIABLES[ORBIT_N_VARIABLES] = {",
            *rows,
            "};",
            "",
            "static const double ORBIT_FLOAT64_START[ORBIT_N_FLOAT64] = {" + ", ".join(starts["Float64"]) + "};",
            "static const int ORBIT_INT32_START[ORBIT_N_INT32] = {" + ", ".join(starts["Int32"]) + "};",
            "static const int ORBIT_BOOLEAN_START[ORBIT_N_BOOLEAN] = {" + ", ".join(starts["Boolean"]) + "};",
            "",
            "#endif",
            "",
        ]
    )


def write_generated(staging: Path, fmi_version: int) -> dict:
    """Write the generated model description and headers into an unpacked source FMU; returns the constants."""
    staging = Path(staging)
    sources = staging / "sources"
    sources.mkdir(parents=True, exist_ok=True)
    mesh = polyhedron.eros_like_mesh()
    constants = polyhedron.body_constants(mesh)
    polyhedron.write_c_headers(sources, mesh, constants)
    table = variables(constants)
    (sources / "smallbody_variables.h").write_text(render_c_header(table))
    (sources / "orbit_instance.h").write_text(
        "/* The shared FMI wrappers include orbit_instance.h; for SmallBodyTruth it is this (generated) file. */\n"
        '#include "smallbody_instance.h"\n'
    )
    if fmi_version == 3:
        (staging / "modelDescription.xml").write_text(render_fmi3(table))
        (sources / "buildDescription.xml").write_text(render_fmi3_build_description())
    else:
        (staging / "modelDescription.xml").write_text(render_fmi2(table))
    return constants
