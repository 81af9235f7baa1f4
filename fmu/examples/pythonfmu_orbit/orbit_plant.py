"""A truth-orbit plant written in Python and exported with PythonFMU (FMI 2.0 Co-Simulation).

This plant was not made by this project's C build: it is a second, independent implementation of the
Earth plant's interface (docs/plant-interface.md), exported by an independent FMI exporter. Build and run:

    pythonfmu build -f fmu/examples/pythonfmu_orbit/orbit_plant.py -d build/
    orbit-cosim run vleo-250km --plant build/PythonOrbitTruth.fmu

The importing Python needs the ``pythonfmu`` package (``pip install pythonfmu``): the FMU's binary runs this
file in the host's interpreter.

Physics (ECI, SI units; the state is [r, v, mass, delta_v]):

* gravity: a point mass, or a point mass and J2 (``gravity_degree`` 0 or 2, ``gravity_order`` 0), with the
  EIGEN-6S GM, radius and C20 of the C plant (fmu/sources/gravity_table.c);
* drag: -1/2 rho Cd A/m |v_rel| v_rel with the co-rotating atmosphere v_rel = v - w x r, and rho from the
  piecewise exponential atmosphere of Vallado's Table 8-4 (all 28 bands, at the geodetic altitude over
  WGS-84), times the input ``density_scale``;
* thrust: the input ``u`` (an acceleration) held over the communication step; mass flow m |u| / (Isp g0);
* no SRP and no third bodies: this plant has no ``enable_srp`` or ``enable_third_body`` switch, so a scenario
  that asks for them is refused before it flies.

Integrator: classical fourth-order Runge-Kutta with a fixed step, the communication step split into
ceil(h / max_step) equal steps (``max_step`` = 10 s by default). Its global error is O(step^4): halving
``max_step`` estimates it (Richardson: err(h) ~ 16/15 |x(h) - x(h/2)|), as tests/test_pythonfmu_plant.py does.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

# EIGEN-6S, as in fmu/sources/gravity_table.c: GM, reference radius, and J2 = -sqrt(5) C20 (normalised C20).
MU = 398600441500000.0
EQUATORIAL_RADIUS = 6378136.46
J2 = -math.sqrt(5.0) * -0.00048416529982
ROTATION_RATE = 7.292115e-5  # rad/s, IERS nominal: the atmosphere co-rotates at this rate
STANDARD_GRAVITY = 9.80665  # m/s^2, converts Isp to exhaust velocity
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
DENSITY_EXPONENTIAL = 1

# Vallado, "Fundamentals of Astrodynamics and Applications", Table 8-4: base altitude [km], base density
# [kg/m^3], scale height [km].
EXPONENTIAL_BANDS = (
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

# Units as the C plant declares them (fmu/tools/make_interface.py UNITS); PythonFMU 0.7 writes none itself.
UNITS = {
    "m": {"m": "1"},
    "m/s": {"m": "1", "s": "-1"},
    "m/s2": {"m": "1", "s": "-2"},
    "kg": {"kg": "1"},
    "s": {"s": "1"},
    "kg/m3": {"kg": "1", "m": "-3"},
    "m2": {"m": "2"},
    "m3/s2": {"m": "3", "s": "-2"},
    "rad/s": {"rad": "1", "s": "-1"},
}


def density_exponential(altitude: float) -> float:
    """Vallado's piecewise exponential density [kg/m^3] at a geodetic altitude [m] (below 0: band 0)."""
    h_km = altitude * 1e-3
    base, rho0, scale = next((band for band in reversed(EXPONENTIAL_BANDS) if h_km >= band[0]), EXPONENTIAL_BANDS[0])
    return rho0 * math.exp(-(h_km - base) / scale)


def geodetic_altitude(x: float, y: float, z: float) -> float:
    """Height over the WGS-84 ellipsoid [m]: fixed-point iteration on the normal (Montenbruck & Gill, 5.5)."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    rho2 = x * x + y * y
    dz, n_radius, nh = e2 * z, WGS84_A, 0.0
    for _ in range(20):
        zdz = z + dz
        nh = math.sqrt(rho2 + zdz * zdz)
        sin_phi = zdz / nh
        n_radius = WGS84_A / math.sqrt(1.0 - e2 * sin_phi * sin_phi)
        dz_new = n_radius * e2 * sin_phi
        converged = abs(dz - dz_new) < 1e-6
        dz = dz_new
        if converged:
            break
    return nh - n_radius


class PythonOrbitTruth(Fmi2Slave):
    """Two-body + J2 + exponential drag + thrust, with the Earth plant's variable names, units and causalities."""

    author = "orbit-cosim"
    description = "Truth orbit in Python: point mass + J2 (EIGEN-6S), Vallado 8-4 exponential drag, thrust; RK4"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.units: dict[str, str] = {}
        # parameters (the loop sets them before every initialization)
        self.r0 = [6778136.46, 0.0, 0.0]
        self.v0 = [0.0, 7668.6, 0.0]
        self.mass0, self.isp = 1000.0, 0.0
        self.drag_coefficient, self.drag_area = 2.2, 10.0
        self.enable_drag, self.density_model = True, DENSITY_EXPONENTIAL
        self.gravity_degree, self.gravity_order = 2, 0
        self.max_step = 10.0
        # inputs, held over a communication step
        self.u = [0.0, 0.0, 0.0]
        self.density_scale = 1.0
        # state and outputs
        self.y = [*self.r0, *self.v0, self.mass0, 0.0]
        self.outputs: dict[str, list[float]] = {}
        self._evaluate_outputs()

        P, In, Out = Fmi2Causality.parameter, Fmi2Causality.input, Fmi2Causality.output
        fixed, continuous = Fmi2Variability.fixed, Fmi2Variability.continuous
        self._vector("u", In, continuous, "m/s2", "Commanded thrust acceleration, ECI", self.u)
        self._real("density_scale", In, continuous, None, "Multiplier on the atmospheric density")
        for name, unit, text in (
            ("r", "m", "Position, ECI"),
            ("v", "m/s", "Velocity, ECI"),
            ("a_natural", "m/s2", "Total natural (non-thrust) acceleration, ECI"),
            ("a_gravity", "m/s2", "Gravity (point mass + J2), ECI"),
            ("a_drag", "m/s2", "Atmospheric drag acceleration, ECI"),
            ("a_srp", "m/s2", "Solar radiation pressure: always zero, this plant has none"),
        ):
            self._vector(name, Out, continuous, unit, text, self.outputs[name])
        for name, unit, text in (
            ("altitude", "m", "Geodetic altitude over WGS-84"),
            ("density", "kg/m3", "Atmospheric density (after density_scale)"),
            ("mass", "kg", "Spacecraft mass"),
            ("delta_v", "m/s", "Integral of |u| dt"),
        ):
            self._output(name, unit, text)
        constants: tuple[tuple[str, float, str | None, str], ...] = (
            ("mu", MU, "m3/s2", "Gravitational parameter (EIGEN-6S)"),
            ("equatorial_radius", EQUATORIAL_RADIUS, "m", "Reference radius of J2"),
            ("j2", J2, None, "Unnormalised J2 = -sqrt(5) C20bar"),
            ("j3", 0.0, None, "Unnormalised J3: zero, this plant has no J3"),
            ("rotation_rate", ROTATION_RATE, "rad/s", "Earth rotation rate about ECI z (the atmosphere's)"),
        )
        for name, value, constant_unit, text in constants:
            self._constant(name, value, constant_unit, text)
        self._vector("r0", P, fixed, "m", "Initial position, ECI", self.r0)
        self._vector("v0", P, fixed, "m/s", "Initial velocity, ECI", self.v0)
        self._real("mass0", P, fixed, "kg", "Initial spacecraft mass")
        self._real("isp", P, fixed, "s", "Specific impulse; 0 means no mass flow")
        self._real("drag_coefficient", P, fixed, None, "Drag coefficient Cd")
        self._real("drag_area", P, fixed, "m2", "Drag reference area")
        self._real("max_step", P, fixed, "s", "Largest RK4 step; the communication step is split into equal steps")
        self.register_variable(Boolean("enable_drag", causality=P, variability=fixed, description="Drag on"))
        self.register_variable(
            Integer("density_model", causality=P, variability=fixed, description="1 = exponential (Vallado 8-4)")
        )
        self.register_variable(
            Integer("gravity_degree", causality=P, variability=fixed, description="0 = point mass, 2 = with J2")
        )
        self.register_variable(
            Integer("gravity_order", causality=P, variability=fixed, description="0 (zonal J2 only)")
        )

    # --- the interface ------------------------------------------------------------------------------
    def _real(self, name, causality, variability, unit, description) -> None:
        self.register_variable(Real(name, causality=causality, variability=variability, description=description))
        if unit:
            self.units[name] = unit

    def _output(self, name, unit, description) -> None:
        self.register_variable(
            Real(
                name,
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous,
                description=description,
                getter=lambda: self.outputs[name][0],
            )
        )
        self.units[name] = unit

    def _constant(self, name, value, unit, description) -> None:
        self.register_variable(
            Real(
                name,
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.constant,
                description=description,
                getter=lambda: value,
            )
        )
        if unit:
            self.units[name] = unit

    def _vector(self, name, causality, variability, unit, description, store: list[float]) -> None:
        """A 3-vector as the FMI 2.0 scalars name[1], name[2], name[3] (the C plant's FMI 2.0 naming)."""
        for k in range(3):

            def setter(value, k=k):
                store[k] = float(value)

            self.register_variable(
                Real(
                    f"{name}[{k + 1}]",
                    causality=causality,
                    variability=variability,
                    description=description,
                    getter=lambda k=k: store[k],
                    setter=None if causality == Fmi2Causality.output else setter,
                )
            )
            self.units[f"{name}[{k + 1}]"] = unit

    def to_xml(self, model_options=None) -> Element:
        """PythonFMU's model description, with the units of the Earth plant's interface added."""
        root = super().to_xml(model_options or {})
        definitions = Element("UnitDefinitions")
        for unit in sorted(set(self.units.values())):
            element = Element("Unit", {"name": unit})
            element.append(Element("BaseUnit", UNITS[unit]))
            definitions.append(element)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, definitions)
        for variable in root.find("ModelVariables"):
            declared = self.units.get(variable.get("name") or "")
            if declared:
                variable[0].set("unit", declared)
        return root

    # --- FMI calls ------------------------------------------------------------------------------------
    def exit_initialization_mode(self) -> None:
        problems = []
        if (self.gravity_degree, self.gravity_order) not in ((0, 0), (2, 0)):
            problems.append(
                f"gravity_degree = {self.gravity_degree}, gravity_order = {self.gravity_order}: this plant has a "
                "point mass (0, 0) or a point mass and J2 (2, 0) only"
            )
        if self.enable_drag and self.density_model != DENSITY_EXPONENTIAL:
            problems.append(f"density_model = {self.density_model}: this plant has the exponential atmosphere (1) only")
        if not (self.mass0 > 0.0 and self.isp >= 0.0 and self.max_step > 0.0):
            problems.append("mass0 and max_step must be > 0 and isp >= 0")
        if not (self.drag_coefficient >= 0.0 and self.drag_area >= 0.0):
            problems.append("drag_coefficient and drag_area must be >= 0")
        if not all(math.isfinite(c) for c in (*self.r0, *self.v0)) or math.hypot(*self.r0) == 0.0:
            problems.append("r0 and v0 must be finite and r0 not the origin")
        if problems:
            raise ValueError("PythonOrbitTruth: " + "; ".join(problems))
        self.y = [*self.r0, *self.v0, self.mass0, 0.0]
        self._evaluate_outputs()

    def do_step(self, current_time: float, step_size: float) -> bool:
        n = max(1, math.ceil(step_size / self.max_step - 1e-9))
        h = step_size / n
        for _ in range(n):
            self.y = self._rk4(self.y, h)
        self._evaluate_outputs()
        return True

    # --- physics --------------------------------------------------------------------------------------
    def _accelerations(self, y: list[float]) -> tuple[list[float], list[float], float, float]:
        """(a_gravity, a_drag, altitude, density) at the state y."""
        x, yy, z = y[0], y[1], y[2]
        r2 = x * x + yy * yy + z * z
        r = math.sqrt(r2)
        k = -MU / (r2 * r)
        a_g = [k * x, k * yy, k * z]
        if self.gravity_degree >= 2:
            # a_J2 = -3/2 J2 mu R^2 / r^5 [x (1 - 5 z^2/r^2), y (1 - 5 z^2/r^2), z (3 - 5 z^2/r^2)]
            c = -1.5 * J2 * MU * EQUATORIAL_RADIUS**2 / (r2 * r2 * r)
            s = 5.0 * z * z / r2
            a_g[0] += c * x * (1.0 - s)
            a_g[1] += c * yy * (1.0 - s)
            a_g[2] += c * z * (3.0 - s)
        altitude = geodetic_altitude(x, yy, z)
        a_d, density = [0.0, 0.0, 0.0], 0.0
        if self.enable_drag:
            density = density_exponential(altitude) * self.density_scale
            v_rel = (y[3] + ROTATION_RATE * yy, y[4] - ROTATION_RATE * x, y[5])
            kd = -0.5 * density * self.drag_coefficient * self.drag_area / y[6] * math.hypot(*v_rel)
            a_d = [kd * v_rel[0], kd * v_rel[1], kd * v_rel[2]]
        return a_g, a_d, altitude, density

    def _derivative(self, y: list[float]) -> list[float]:
        a_g, a_d, _, _ = self._accelerations(y)
        u = self.u
        u_norm = math.hypot(*u)
        mass_flow = -y[6] * u_norm / (self.isp * STANDARD_GRAVITY) if self.isp > 0.0 else 0.0
        return [y[3], y[4], y[5], *(a_g[i] + a_d[i] + u[i] for i in range(3)), mass_flow, u_norm]

    def _rk4(self, y: list[float], h: float) -> list[float]:
        k1 = self._derivative(y)
        k2 = self._derivative([a + 0.5 * h * b for a, b in zip(y, k1, strict=True)])
        k3 = self._derivative([a + 0.5 * h * b for a, b in zip(y, k2, strict=True)])
        k4 = self._derivative([a + h * b for a, b in zip(y, k3, strict=True)])
        return [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4, strict=True)]

    def _evaluate_outputs(self) -> None:
        """The outputs at the current state, written into the lists the getters read (kept, not replaced)."""
        a_g, a_d, altitude, density = self._accelerations(self.y)
        values = {
            "r": self.y[0:3],
            "v": self.y[3:6],
            "a_natural": [a_g[i] + a_d[i] for i in range(3)],
            "a_gravity": a_g,
            "a_drag": a_d,
            "a_srp": [0.0, 0.0, 0.0],
            "altitude": [altitude],
            "density": [density],
            "mass": [self.y[6]],
            "delta_v": [self.y[7]],
        }
        for name, value in values.items():
            self.outputs.setdefault(name, [0.0] * len(value))[:] = value
