"""Generate the FMU interface from one table: both modelDescription.xml files and the C variable table.

The variables are declared once, below. Running ``python -m fmu.tools.make_interface`` writes

* ``fmu/model3/modelDescription.xml`` (FMI 3.0, 3-vectors as ``<Dimension start="3"/>`` arrays),
* ``fmu/model2/modelDescription.xml`` (FMI 2.0, scalarised ``r[1]``, ``r[2]``, ``r[3]``),
* ``fmu/sources/orbit_variables.h`` (value references, storage offsets and start values for C).

Value references: FMI 3.0 uses the variable id; FMI 2.0 element k (0-based) of variable id uses
``10 * id + k``, so both wrappers decode a reference without a lookup table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

MODEL_IDENTIFIER = "OrbitTruth"
INSTANTIATION_TOKEN = "{8c4e810f-3df1-4d2a-9b3e-4f5a6b7c8d9e}"
FMI2_ELEMENTS_PER_ID = 10

SOURCE_FILES = (
    "orbit_core.c",
    "atmosphere.c",
    "ephemeris.c",
    "gravity_table.c",
    "integrator.c",
    "orbit_instance.c",
    "fmu_instance.c",
)
FMI3_WRAPPER = "fmi3_wrapper.c"
FMI2_WRAPPER = "fmi2_wrapper.c"

# Default spacecraft/orbit: ISS-like, 400 km circular (two-body speed), 51.6 deg inclination.
_MU = 3.986004415e14
_R0 = 6378137.0 + 400e3
_V0 = math.sqrt(_MU / _R0)
_INC = math.radians(51.6)

UNITS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "s": {"s": 1},
    "kg/m3": {"kg": 1, "m": -3},
    "m2": {"m": 2},
    "m2/s2": {"m": 2, "s": -2},
    "m3/s2": {"m": 3, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
}


@dataclass(frozen=True)
class Variable:
    name: str
    type: str  # "Float64", "Int32" or "Boolean"
    causality: str  # independent, input, output, parameter
    variability: str  # continuous, fixed, constant, discrete
    description: str
    start: tuple = ()
    unit: str | None = None
    size: int = 1


def _f(name, causality, variability, description, start=(), unit=None, size=1):
    return Variable(name, "Float64", causality, variability, description, tuple(start), unit, size)


VARIABLES: tuple[Variable, ...] = (
    _f("time", "independent", "continuous", "Simulation time since the epoch", unit="s"),
    # inputs, held constant over a communication step
    _f("u", "input", "continuous", "Commanded thrust acceleration, ECI", (0.0, 0.0, 0.0), "m/s2", 3),
    _f("density_scale", "input", "continuous", "Multiplier on the atmospheric density", (1.0,)),
    # outputs at the current state
    _f("r", "output", "continuous", "Position, ECI", unit="m", size=3),
    _f("v", "output", "continuous", "Velocity, ECI", unit="m/s", size=3),
    _f("a_natural", "output", "continuous", "Total natural (non-thrust) acceleration, ECI", unit="m/s2", size=3),
    _f(
        "a_gravity",
        "output",
        "continuous",
        "Earth gravity acceleration (point mass + harmonics), ECI",
        unit="m/s2",
        size=3,
    ),
    _f("a_drag", "output", "continuous", "Atmospheric drag acceleration, ECI", unit="m/s2", size=3),
    _f("a_srp", "output", "continuous", "Solar radiation pressure acceleration, ECI", unit="m/s2", size=3),
    _f("a_third_body", "output", "continuous", "Sun + Moon third-body acceleration, ECI", unit="m/s2", size=3),
    _f("altitude", "output", "continuous", "Geodetic altitude over WGS-84", unit="m"),
    _f("density", "output", "continuous", "Atmospheric density (after density_scale)", unit="kg/m3"),
    _f("mass", "output", "continuous", "Spacecraft mass", unit="kg"),
    _f("delta_v", "output", "continuous", "Integral of |u| dt", unit="m/s"),
    _f(
        "gravity_potential",
        "output",
        "continuous",
        "Gravity potential U (a_gravity = grad U) of the selected degree/order",
        unit="m2/s2",
    ),
    # constants of the gravity model in force
    _f("mu", "output", "constant", "Gravitational parameter of the gravity model", unit="m3/s2"),
    _f("equatorial_radius", "output", "constant", "Reference radius of the gravity model", unit="m"),
    _f("j2", "output", "constant", "Unnormalised J2 = -sqrt(5) C20bar"),
    _f("j3", "output", "constant", "Unnormalised J3 = -sqrt(7) C30bar"),
    _f("rotation_rate", "output", "constant", "Earth rotation rate about ECI z", unit="rad/s"),
    # parameters
    _f("r0", "parameter", "fixed", "Initial position, ECI", (_R0, 0.0, 0.0), "m", 3),
    _f(
        "v0", "parameter", "fixed", "Initial velocity, ECI", (0.0, _V0 * math.cos(_INC), _V0 * math.sin(_INC)), "m/s", 3
    ),
    _f("mass0", "parameter", "fixed", "Initial spacecraft mass", (1000.0,), "kg"),
    _f("drag_coefficient", "parameter", "fixed", "Drag coefficient Cd", (2.2,)),
    _f("drag_area", "parameter", "fixed", "Drag reference area", (10.0,), "m2"),
    _f("reflectivity_coefficient", "parameter", "fixed", "SRP reflectivity coefficient Cr", (1.3,)),
    _f("srp_area", "parameter", "fixed", "SRP cross-section area", (10.0,), "m2"),
    _f("isp", "parameter", "fixed", "Specific impulse; 0 means no mass flow", (0.0,), "s"),
    _f(
        "epoch_jd",
        "parameter",
        "fixed",
        "Epoch of time = 0 as a Julian date (UT1, UTC and TT not distinguished); 2451545.0 = J2000.0",
        (2451545.0,),
    ),
    _f("rtol", "parameter", "fixed", "Relative tolerance of the DOP853 integrator", (1e-10,)),
    _f("atol", "parameter", "fixed", "Absolute tolerance of the DOP853 integrator (SI units of each state)", (1e-6,)),
    _f("min_altitude", "parameter", "fixed", "Re-entry floor: doStep fails below this geodetic altitude", (80e3,), "m"),
    _f(
        "harris_priester_exponent",
        "parameter",
        "fixed",
        "Harris-Priester bulge exponent n (2 low inclination ... 6 polar)",
        (4.0,),
    ),
    Variable("enable_drag", "Boolean", "parameter", "fixed", "Atmospheric drag on", (True,)),
    Variable("enable_srp", "Boolean", "parameter", "fixed", "Solar radiation pressure on", (True,)),
    Variable("enable_third_body", "Boolean", "parameter", "fixed", "Sun and Moon point masses on", (True,)),
    Variable("gravity_degree", "Int32", "parameter", "fixed", "Spherical-harmonic degree (0 = point mass)", (8,)),
    Variable("gravity_order", "Int32", "parameter", "fixed", "Spherical-harmonic order (<= degree)", (8,)),
    Variable(
        "density_model",
        "Int32",
        "parameter",
        "fixed",
        "1 = piecewise exponential (Vallado 8-4), 2 = Harris-Priester",
        (1,),
    ),
    Variable("shadow_model", "Int32", "parameter", "fixed", "0 = no shadow, 1 = cylindrical, 2 = conical", (2,)),
)

# Constants are written from the gravity table so the XML and the C code cannot disagree.
SOURCES = Path(__file__).resolve().parents[1] / "sources"


def _gravity_constants() -> dict[str, float]:
    lines = (SOURCES / "gravity_table.c").read_text().splitlines()

    def assigned(name: str) -> float:  # e.g. "const double GRAVITY_MU = 398600441500000.0;"
        line = next(text for text in lines if text.startswith(f"const double {name} ="))
        return float(line.split("=")[1].strip(" ;"))

    def coefficient(tag: str) -> float:  # e.g. "    -0.00048416529982, /* C(2,0) */"
        return float(next(text for text in lines if f"/* {tag} */" in text).split(",")[0])

    return {
        "mu": assigned("GRAVITY_MU"),
        "equatorial_radius": assigned("GRAVITY_RADIUS"),
        "j2": -math.sqrt(5.0) * coefficient("C(2,0)"),
        "j3": -math.sqrt(7.0) * coefficient("C(3,0)"),
        "rotation_rate": 7.292115e-5,  # IERS nominal, the same as ORBIT_ROTATION_RATE in orbit_core.h
    }


def _with_constants() -> list[Variable]:
    constants = _gravity_constants()
    out = []
    for var in VARIABLES:
        if var.name in constants:
            var = Variable(**{**var.__dict__, "start": (constants[var.name],)})
        out.append(var)
    return out


@dataclass(frozen=True)
class ModelIdentity:
    """What tells one truth FMU's generated interface from another's; the renderers below serve them all."""

    identifier: str
    token: str
    description: str
    generator: str  # the generationTool attribute and the header's comment
    source_files: tuple[str, ...]  # compiled with the FMI wrapper of each version
    units: dict
    stop_time: str  # DefaultExperiment stopTime [s]
    header_guard: str
    header_comment: str


ORBIT_TRUTH = ModelIdentity(
    identifier=MODEL_IDENTIFIER,
    token=INSTANTIATION_TOKEN,
    description="Truth orbit: EIGEN-6S gravity, drag, SRP, Sun/Moon, thrust; DOP853 integration",
    generator="fmu/tools/make_interface.py",
    source_files=SOURCE_FILES,
    units=UNITS,
    stop_time="5400",
    header_guard="ORBIT_VARIABLES_H",
    header_comment="/* Variable table of the OrbitTruth FMU. Generated by fmu/tools/make_interface.py; do not edit. */",
)


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _unit_definitions(units: dict) -> list[str]:
    lines = ["  <UnitDefinitions>"]
    for name, base in units.items():
        attrs = " ".join(f'{k}="{v}"' for k, v in base.items())
        lines.append(f'    <Unit name="{name}"><BaseUnit {attrs}/></Unit>')
    lines.append("  </UnitDefinitions>")
    return lines


def _needs_start(var: Variable) -> bool:
    return var.causality in ("input", "parameter") or var.variability == "constant"


def _head_and_log(identity: ModelIdentity) -> list[str]:
    """The unit definitions, log categories and default experiment every model description carries."""
    return [
        *_unit_definitions(identity.units),
        "  <LogCategories>",
        '    <Category name="logStatusError" description="Failed steps and bad states"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0" stopTime="{identity.stop_time}" stepSize="60"/>',
        "  <ModelVariables>",
    ]


def render_fmi3(variables, identity: ModelIdentity = ORBIT_TRUTH) -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="{identity.identifier}" '
        f'instantiationToken="{identity.token}"',
        f'  description="{escape(identity.description)}"',
        f'  generationTool="{identity.generator}" variableNamingConvention="structured">',
        f'  <CoSimulation modelIdentifier="{identity.identifier}" canHandleVariableCommunicationStepSize="true"',
        '    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false"',
        '    canSerializeFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>',
        *_head_and_log(identity),
    ]
    for vr, var in enumerate(variables):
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
            start = " ".join(_fmt(v) for v in var.start)
            attrs.append(f'start="{start}"')
        body = '<Dimension start="3"/>' if var.size == 3 else ""
        if body:
            lines.append(f"    <{var.type} {' '.join(attrs)}>{body}</{var.type}>")
        else:
            lines.append(f"    <{var.type} {' '.join(attrs)}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    for vr, var in enumerate(variables):
        if var.causality == "output":
            lines.append(f'    <Output valueReference="{vr}"/>')
    for vr, var in enumerate(variables):
        if var.causality == "output" and var.variability != "constant":
            lines.append(f'    <InitialUnknown valueReference="{vr}"/>')
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_fmi3_build_description(identity: ModelIdentity = ORBIT_TRUTH) -> str:
    files = "\n".join(f'      <SourceFile name="{name}"/>' for name in (*identity.source_files, FMI3_WRAPPER))
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f'  <BuildConfiguration modelIdentifier="{identity.identifier}">',
            '    <SourceFileSet language="C99">',
            files,
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


_FMI2_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}


def render_fmi2(variables, identity: ModelIdentity = ORBIT_TRUTH) -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{identity.identifier}" guid="{identity.token}"',
        f'  description="{escape(identity.description)}"',
        f'  generationTool="{identity.generator}" variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{identity.identifier}" canHandleVariableCommunicationStepSize="true"',
        '    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false"',
        '    canSerializeFMUstate="false">',
        "    <SourceFiles>",
        *(f'      <File name="{name}"/>' for name in (*identity.source_files, FMI2_WRAPPER)),
        "    </SourceFiles>",
        "  </CoSimulation>",
        *_head_and_log(identity),
    ]
    index = 0
    outputs, initial_unknowns = [], []
    for vid, var in enumerate(variables):
        if var.causality == "independent":
            continue  # FMI 2.0 has no explicit time variable
        for k in range(var.size):
            index += 1
            name = f"{var.name}[{k + 1}]" if var.size == 3 else var.name
            vr = FMI2_ELEMENTS_PER_ID * vid + k
            attrs = [
                f'name="{name}"',
                f'valueReference="{vr}"',
                f'causality="{var.causality}"',
                f'variability="{var.variability}"',
                f'description="{escape(var.description)}"',
            ]
            if var.causality == "output" and var.variability == "continuous":
                outputs.append(index)
                initial_unknowns.append(index)
            elif var.causality == "output":
                outputs.append(index)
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


def render_c_header(variables, identity: ModelIdentity = ORBIT_TRUTH) -> str:
    offsets = {"Float64": 0, "Int32": 0, "Boolean": 0}
    defines, table = [], []
    starts: dict[str, list[str]] = {"Float64": [], "Int32": [], "Boolean": []}
    for vid, var in enumerate(variables):
        upper = var.name.upper()
        offset = offsets[var.type]
        defines.append(f"#define VR_{upper} {vid}")
        defines.append(f"#define OFF_{upper} {offset}")
        table.append(
            f"    {{{vid}, {_C_TYPES[var.type]}, {_C_ACCESS[var.causality]}, {var.size}, {offset}}}, /* {var.name} */"
        )
        values = var.start if var.start else (0,) * var.size
        for value in values:
            if var.type == "Float64":
                starts["Float64"].append(repr(float(value)))
            else:
                starts[var.type].append(str(int(value)))
        offsets[var.type] += var.size
    return "\n".join(
        [
            identity.header_comment,
            f"#ifndef {identity.header_guard}",
            f"#define {identity.header_guard}",
            "",
            f'#define ORBIT_MODEL_IDENTIFIER "{identity.identifier}"',
            f'#define ORBIT_INSTANTIATION_TOKEN "{identity.token}"',
            f"#define ORBIT_FMI2_ELEMENTS_PER_ID {FMI2_ELEMENTS_PER_ID}",
            f"#define ORBIT_N_VARIABLES {len(variables)}",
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
            *table,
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


def main() -> None:
    variables = _with_constants()
    root = Path(__file__).resolve().parents[1]
    (root / "model3").mkdir(exist_ok=True)
    (root / "model2").mkdir(exist_ok=True)
    (root / "model3" / "modelDescription.xml").write_text(render_fmi3(variables))
    (root / "model3" / "buildDescription.xml").write_text(render_fmi3_build_description())
    (root / "model2" / "modelDescription.xml").write_text(render_fmi2(variables))
    (SOURCES / "orbit_variables.h").write_text(render_c_header(variables))
    print("wrote model3/, model2/ modelDescription.xml and sources/orbit_variables.h")


if __name__ == "__main__":
    main()
