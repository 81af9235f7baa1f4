"""The central body's half of the assembly: what differs between an Earth orbit and a small body.

:class:`cosim.master.assembly.Mission` asks its body (``plant.body``) for the few things that depend on it, and
nothing else in the loop knows which body it flies:

* the plant FMU (``fmu_model``) and its parameters;
* the candidate library and its theoretical coefficients (the figures identification is judged against);
* the initial states of the commissioning orbit and of the reference;
* the sensor (world side: GNSS, or landmark-derived positions in the body frame) and the flight software's
  front end that turns its output into the filter's inertial fix;
* what the navigation starts from (the first complete GNSS fix, or the approach's orbit determination) and
  the force model it is given before any data.

:class:`EarthBody` is the thesis's set-up (the OrbitTruth FMU, the physics-informed library of gravity, J2,
drag, J3 and a dummy, GNSS). :class:`SmallBody` is a spacecraft about the rotating, Eros-like
SmallBodyTruth FMU (docs/small_body.md): the flight software is given the body's rotation (theta0, omega),
the reference radius, the Sun line and an a priori GM (``navigation.a_priori_gm_relative_error``); the
harmonic coefficients are learned. The theory it is judged against is the mesh's own exact harmonics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from controllers.flight import StatePrior
from controllers.kernel.harmonics import FieldConstants
from controllers.kernel.library import (
    CandidateLibrary,
    SindyModel,
    SpacecraftProperties,
    default_library,
    default_terms,
)
from controllers.kernel.orbits import circular_state
from controllers.kernel.small_body_library import (
    SunLine,
    harmonic_field_constants,
    small_body_library,
    small_body_terms,
)
from controllers.kernel.units import EARTH, SmallBodyConstants
from controllers.navigation import two_body_j2_model
from controllers.navigation.measurements import BodyRotation, GnssFix, LandmarkFrontEnd, gnss_front_end
from cosim.config import Scenario
from cosim.world.atmosphere import exponential_density, scale_height
from cosim.world.landmark_sensor import LandmarkSensor, LandmarkSensorConfig
from cosim.world.plant_interface import INTERFACE, SMALL_BODY
from cosim.world.sensor import GnssSensor, SensorConfig

__all__ = [
    "Body", "EarthBody", "SmallBody", "body_of", "Sensor", "FMU_MODELS", "fmu_model", "CentralBody",
    "WGS84_SEMI_MAJOR_AXIS", "WGS84_FLATTENING",
]  # fmt: skip

WGS84_SEMI_MAJOR_AXIS = 6378137.0  # m
WGS84_FLATTENING = 1.0 / 298.257223563


@dataclass(frozen=True)
class CentralBody:
    """How the 3D views draw the central body: an ellipsoid of ``half_sizes`` [m] in its body frame, which
    turns about the inertial z axis by ``rotation_angle0 + rotation_rate t`` (0: drawn fixed, as the Earth)."""

    label: str = "Earth"
    half_sizes: tuple[float, float, float] = (
        WGS84_SEMI_MAJOR_AXIS,
        WGS84_SEMI_MAJOR_AXIS,
        WGS84_SEMI_MAJOR_AXIS * (1.0 - WGS84_FLATTENING),
    )
    rotation_rate: float = 0.0
    rotation_angle0: float = 0.0


#: ``plant.body`` -> the built-in truth FMU (``fmu.build.build_fmu(model=...)``).
FMU_MODELS = {"earth": "orbit", "small-body": "smallbody"}
#: ``plant.density_region`` of a small body -> its built-in truth FMU (a second model: its own constants).
_DENSITY_REGION_MODELS = {"none": "smallbody", "dense-lobe": "smallbody-lobe"}


def fmu_model(sc: Scenario) -> str:
    """The built-in truth FMU of a scenario (``plant.body``, and a small body's ``plant.density_region``)."""
    if sc.plant.body == "small-body":
        return _DENSITY_REGION_MODELS[sc.plant.density_region]
    return FMU_MODELS[sc.plant.body]


_DENSITY_MODELS = {"exponential": 1, "harris-priester": 2}
# What a small-body plant must expose beyond the loop's interface: its constants, rotation, Sun and r_bf (the
# contract's variables required with plant.body = "small-body", cosim.world.plant_interface).
_SMALL_BODY_VARIABLES = tuple(v.name for v in INTERFACE if v.need is SMALL_BODY and v.kind != "parameter")
_SHADOW_MODELS = {"cylindrical": 1, "conical": 2}


class Sensor(Protocol):
    """A world-side sensor: a plant output in, a fix out (``cosim.world.sensor``, ``landmark_sensor``)."""

    def observe(self, truth): ...


class Body(Protocol):
    """What the assembly asks of the central body (see the module docstring)."""

    @property
    def kind(self) -> str: ...
    @property
    def fmu_model(self) -> str: ...
    @property
    def rsindy_prior_sigma(self) -> tuple[tuple[str, float], ...]: ...

    def model_uncertainty(self, library: CandidateLibrary) -> dict[str, float]: ...

    def library(self) -> CandidateLibrary: ...
    def theory(self, library: CandidateLibrary) -> np.ndarray: ...
    def plant_parameters(self, state: np.ndarray, *, commissioning: bool) -> dict: ...
    def commissioning_state(self) -> np.ndarray: ...
    def reference_start(self, j2_corrected: bool) -> np.ndarray: ...
    def sensor(self, *, commissioning: bool, seed: int) -> Sensor: ...
    def front_end(self) -> Callable[..., GnssFix]: ...
    def a_priori_model(self, library: CandidateLibrary, include_j2: bool) -> SindyModel: ...
    def navigation_prior(
        self, t: float, true_state: np.ndarray, seed: int, *, commissioning: bool
    ) -> StatePrior | None: ...
    def central_body(self) -> CentralBody: ...
    def rotation(self) -> tuple[float, float]: ...
    def field_constants(self, model: SindyModel) -> FieldConstants: ...


def body_of(sc: Scenario, plant_path: Path) -> Body:
    """The body of a scenario (``plant.body``)."""
    if sc.plant.body == "small-body":
        return SmallBody.from_plant(sc, plant_path)
    return EarthBody(sc)


def _terms(names: tuple[str, ...] | None, available: tuple, key_body: str):
    if names is None:
        return None
    known = {t.name: t for t in available}
    unknown = [n for n in names if n not in known]
    if unknown:  # validated in the scenario; a library change would surface here
        raise ValueError(f"identification.terms: no {key_body} term(s) {unknown} (terms: {', '.join(known)})")
    return tuple(t for t in available if t.name in names)


# --- the Earth ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EarthBody:
    """An Earth orbit: the OrbitTruth FMU, GNSS, the thesis's library."""

    scenario: Scenario
    kind: str = "earth"
    fmu_model: str = "orbit"
    # Prior 1-sigma of each coefficient identification estimates (canonical): a few times its expected size at
    # VLEO (J3's and a constant field's: a few times J3's, some 5e-5 m/s^2), a weak prior the fixes override.
    rsindy_prior_sigma: tuple = (("gravity", 1e-2), ("j2", 1e-2), ("drag", 1e-4), ("j3", 1e-4), ("dummy", 5e-6))

    def model_uncertainty(self, library: CandidateLibrary) -> dict[str, float]:
        """What a term of a model no fix of its orbit has informed may be off by: its theoretical size (J2, J3,
        the drag at the library's reference density); central gravity's coefficient by J2's (an equatorial
        model absorbs J2 into it, by an amount that depends on the radius); a constant field has no size."""
        theory = np.abs(self.theory(library)).reshape(library.n_terms, -1).max(axis=1)
        sizes = {t.name: float(v) for t, v in zip(library.terms, theory, strict=True) if t.name != "gravity" and v > 0}
        if "gravity" in library.term_names and "j2" in sizes:
            sizes["gravity"] = sizes["j2"]
        return sizes

    @property
    def _reference_altitude_km(self) -> float:
        sc = self.scenario
        return sc.identification.reference_altitude_km or sc.orbit.altitude_km

    def library(self) -> CandidateLibrary:
        sc, ref_alt_km = self.scenario, self._reference_altitude_km
        h = sc.identification.scale_height_km
        return default_library(
            reference_radius=EARTH.equatorial_radius + ref_alt_km * 1e3,
            scale_height=h * 1e3 if h else scale_height(ref_alt_km),
            per_axis=sc.identification.per_axis,
            terms=_terms(sc.identification.terms, default_terms(), "Earth"),
        )

    def theory(self, library: CandidateLibrary) -> np.ndarray:
        """The constants, and the drag at the library's reference altitude."""
        craft = SpacecraftProperties(
            self.scenario.spacecraft.ballistic_coefficient, exponential_density(self._reference_altitude_km)
        )
        return library.theoretical_coefficients(EARTH, craft)

    def plant_parameters(self, state: np.ndarray, *, commissioning: bool) -> dict:
        sc = self.scenario
        forces = sc.commissioning if commissioning else sc.plant
        return {
            **_shared_parameters(sc, state, forces),
            "drag_coefficient": sc.spacecraft.drag_coefficient,
            "drag_area": sc.spacecraft.drag_area_m2,
            "gravity_degree": forces.gravity_degree,
            "gravity_order": forces.gravity_order,
            "enable_drag": forces.enable_drag,
            "density_model": _DENSITY_MODELS[sc.plant.density_model],
            "shadow_model": _SHADOW_MODELS[sc.plant.shadow_model],
        }

    def sensor_config(self) -> SensorConfig:
        s = self.scenario.sensor
        return SensorConfig(
            fix_interval=s.interval_s,
            position_sigma=s.sigma_position_m,
            velocity_sigma=s.sigma_velocity_m_s,
            white_noise=s.sigma_position_m > 0 or s.sigma_velocity_m_s > 0,
            bias=s.bias_sigma_position_m > 0 or s.bias_sigma_velocity_m_s > 0,
            position_bias_sigma=s.bias_sigma_position_m,
            velocity_bias_sigma=s.bias_sigma_velocity_m_s,
            bias_correlation_time=s.bias_time_constant_s,
            dropout_probability=s.dropout_probability,
            scheduled_gaps=tuple((a * 3600.0, b * 3600.0) for a, b in s.gaps_h),
            outlier_probability=s.outlier_probability,
            outlier_position_magnitude=s.outlier_magnitude_m,
        )

    def sensor(self, *, commissioning: bool, seed: int) -> GnssSensor:
        config = self.sensor_config()
        if commissioning:
            # sensor.gaps_h are hours of the operations phase: commissioning has no scheduled outage.
            config = replace(config, fix_interval=self.scenario.commissioning.sample_interval_s, scheduled_gaps=())
        return GnssSensor(config, seed=seed)

    def front_end(self) -> Callable[[GnssFix], GnssFix]:
        return gnss_front_end

    def commissioning_state(self) -> np.ndarray:
        c = self.scenario.commissioning
        return circular_state(c.altitude_km * 1e3, c.inclination_deg, j2_corrected=c.circular_speed == "j2")

    def reference_start(self, j2_corrected: bool) -> np.ndarray:
        """A circular orbit, at the J2-balanced speed where the field has J2."""
        o = self.scenario.orbit
        return circular_state(
            o.altitude_km * 1e3, o.inclination_deg, o.raan_deg, o.argument_of_latitude_deg, j2_corrected=j2_corrected
        )

    def a_priori_model(self, library: CandidateLibrary, include_j2: bool) -> SindyModel:
        """Two-body (+ J2) with the theoretical coefficients: what the mission knows of the Earth."""
        return two_body_j2_model(library, include_j2=include_j2)

    def navigation_prior(
        self, t: float, true_state: np.ndarray, seed: int, *, commissioning: bool
    ) -> StatePrior | None:
        """None: the filter starts on the first complete GNSS fix."""
        return None

    def central_body(self) -> CentralBody:
        return CentralBody()  # the WGS-84 ellipsoid, drawn in the inertial frame

    def rotation(self) -> tuple[float, float]:
        """A body-fixed reference about the Earth is not offered (the scenario refuses it)."""
        raise ValueError('reference.kind = "hovering" is for plant.body = "small-body"')

    def field_constants(self, model: SindyModel) -> FieldConstants:
        """The in-flight field estimate is not offered about the Earth (the scenario refuses it)."""
        raise ValueError('navigation.field_estimation_degree is for plant.body = "small-body"')


# --- a small body ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SmallBody:
    """A spacecraft about a rotating small body (SmallBodyTruth FMU, landmark navigation).

    Attributes:
        truth: the body as the truth has it (GM, the mesh's harmonics, rotation): the theory's numbers.
        a_priori: what the flight software is given: GM off by ``navigation.a_priori_gm_relative_error``, no
            harmonics, the rotation, the reference radius and the solar pressure at the body.
        sun: the Sun line at the plant's epoch (known from the body's ephemeris).
    """

    scenario: Scenario
    truth: SmallBodyConstants
    a_priori: SmallBodyConstants
    sun: SunLine
    kind: str = "small-body"
    fmu_model: str = "smallbody"
    # Canonical units are R = 16 km and the a priori GM: gravity ~ -1, C20 ~ -0.1, C4m ~ 0.03, SRP ~ 6e-5.
    rsindy_prior_sigma: tuple = (
        ("gravity", 1e-3),
        ("c20", 1e-2),
        ("c22", 1e-2),
        ("c40", 1e-2),
        ("c42", 1e-3),
        ("c44", 1e-3),
        ("srp", 1e-4),
    )

    @classmethod
    def from_plant(cls, sc: Scenario, plant_path: Path) -> SmallBody:
        """Read the body from the plant FMU once: its constants, its rotation at t = 0 and its Sun line."""
        from cosim.world.plant import FmuInterfaceError, FmuPlant
        from cosim.world.small_body import plant_constants, shipped_theories

        day = 86400.0
        with FmuPlant(plant_path, instance_name="body") as plant:
            names = set(plant.variable_names)
            missing = [n for n in _SMALL_BODY_VARIABLES if n not in names]
            if missing:
                raise FmuInterfaceError(
                    f'plant {Path(plant_path).name} is not a rotating-body plant (plant.body = "small-body"): it has '
                    f"no {', '.join(missing)}"
                )
            plant.reset(parameters=_known(plant, {"epoch_jd": sc.plant.epoch_jd, "gravity_model": 0}))
            fmu = plant_constants(plant)
            s0 = plant.outputs().sun_direction
            s1 = plant.step(day, np.zeros(3)).sun_direction
        if s0 is None or s1 is None:
            raise ValueError(f"plant {Path(plant_path).name}: a small-body plant needs the output 'sun_direction'")
        # The theory is a shipped body's exact harmonics when the FMU flies that body (its C20, C22 agree: the
        # homogeneous mesh or the lobed one); another plant's own degree-2/3 constants otherwise (and no
        # degree-4 theory).
        same = [
            body
            for body in shipped_theories(fmu.mu, fmu.rotation_angle0)
            if math.isclose(body.c20, fmu.c20, rel_tol=1e-9) and math.isclose(body.c22, fmu.c22, rel_tol=1e-9)
        ]
        truth = replace(same[0], solar_pressure=fmu.solar_pressure, name=fmu.name) if same else fmu
        a_priori = SmallBodyConstants(
            mu=fmu.mu * (1.0 + sc.navigation.a_priori_gm_relative_error),
            equatorial_radius=fmu.equatorial_radius,
            c20=0.0,
            c22=0.0,
            rotation_rate=fmu.rotation_rate,
            rotation_angle0=fmu.rotation_angle0,
            solar_pressure=fmu.solar_pressure,
            name="a priori point mass",
        )
        return cls(sc, truth, a_priori, SunLine.through(s0, s1, day))

    def library(self) -> CandidateLibrary:
        idc = self.scenario.identification
        return small_body_library(
            self.a_priori,
            sun=self.sun,
            per_axis=idc.per_axis,
            terms=_terms(idc.terms, small_body_terms(), "small-body"),
        )

    def theory(self, library: CandidateLibrary) -> np.ndarray:
        craft = self.scenario.spacecraft
        return library.theoretical_coefficients(
            self.truth,
            SpacecraftProperties(srp_area_to_mass=craft.reflectivity_coefficient * craft.srp_area_m2 / craft.mass_kg),
        )

    def plant_parameters(self, state: np.ndarray, *, commissioning: bool) -> dict:
        sc = self.scenario
        return _shared_parameters(sc, state, sc.commissioning if commissioning else sc.plant)

    def sensor(self, *, commissioning: bool, seed: int) -> LandmarkSensor:
        s, c = self.scenario.sensor, self.scenario.commissioning
        config = LandmarkSensorConfig(
            fix_interval=c.sample_interval_s if commissioning else s.interval_s,
            position_sigma=s.sigma_position_m,
            white_noise=s.sigma_position_m > 0,
            bias=s.bias_sigma_position_m > 0,
            bias_sigma=s.bias_sigma_position_m,
            bias_correlation_time=s.bias_time_constant_s,
            dropout_probability=s.dropout_probability,
        )
        return LandmarkSensor(config, seed=seed)

    def front_end(self) -> LandmarkFrontEnd:
        return LandmarkFrontEnd(BodyRotation.of(self.a_priori))

    def _circular(self, radius: float, normal: np.ndarray, phase_axis: np.ndarray) -> np.ndarray:
        """The circular state of radius r [m] with orbit normal ``normal``, starting along ``phase_axis``."""
        h = normal / np.linalg.norm(normal)
        e1 = phase_axis - np.dot(phase_axis, h) * h
        e1 /= np.linalg.norm(e1)
        speed = math.sqrt(self.truth.mu / radius)  # the world's choice: circular in the true GM
        return np.concatenate([radius * e1, speed * np.cross(h, e1)])

    def commissioning_state(self) -> np.ndarray:
        c = self.scenario.commissioning
        inc = math.radians(c.inclination_deg)
        return self._circular(
            self._radius("commissioning"), np.array([0.0, -math.sin(inc), math.cos(inc)]), np.eye(3)[0]
        )

    def reference_start(self, j2_corrected: bool) -> np.ndarray:
        """The circular start of the reference: a terminator orbit (normal along the Sun line, retrograde about
        the spin, which is the stable sense about a fast-spinning elongated body: Scheeres 2012, Ch. 9), or
        an inclined one (about the pole, node on x_N)."""
        o = self.scenario.orbit
        if o.plane == "terminator":
            s = self.sun.direction(0.0)
            normal = -s if s[2] > 0.0 else s
            node = np.cross(normal, np.array([0.0, 0.0, 1.0]))
            return self._circular(self._radius("orbit"), normal, node)
        inc, raan = math.radians(o.inclination_deg), math.radians(o.raan_deg)
        normal = np.array([math.sin(raan) * math.sin(inc), -math.cos(raan) * math.sin(inc), math.cos(inc)])
        node = np.array([math.cos(raan), math.sin(raan), 0.0])
        u = math.radians(o.argument_of_latitude_deg)
        start = math.cos(u) * node + math.sin(u) * np.cross(normal, node)
        return self._circular(self._radius("orbit"), normal, start)

    def _radius(self, table: str) -> float:
        radius_km = getattr(self.scenario, table).radius_km
        if radius_km is None:  # validated in the scenario
            raise ValueError(f'{table}.radius_km: required with plant.body = "small-body"')
        return radius_km * 1e3

    def a_priori_model(self, library: CandidateLibrary, include_j2: bool) -> SindyModel:
        """The a priori point mass (only the approach's GM is known)."""
        return SindyModel.from_terms(
            library, {"gravity": -self.a_priori.mu / library.units.mu}, label="a priori point mass"
        )

    def navigation_prior(
        self, t: float, true_state: np.ndarray, seed: int, *, commissioning: bool
    ) -> StatePrior | None:
        """Landmark fixes give positions only, so the filter starts from a prior: at commissioning the approach's
        orbit determination (``navigation.initial_*_sigma``), in operations the navigation handed over from the
        commissioning filter (``navigation.handover_*_sigma``): the true state plus an error drawn from that
        covariance, seeded (the world simulates what the flight software is handed)."""
        n = self.scenario.navigation
        if commissioning:
            sigma = np.array([n.initial_position_sigma_m] * 3 + [n.initial_velocity_sigma_m_s] * 3)
        else:
            sigma = np.array([n.handover_position_sigma_m] * 3 + [n.handover_velocity_sigma_m_s] * 3)
        rng = np.random.default_rng([seed, 0xA5])
        return StatePrior(t, np.asarray(true_state, float) + sigma * rng.standard_normal(6), np.diag(sigma**2))

    def model_uncertainty(self, library: CandidateLibrary) -> dict[str, float]:
        """None: about a small body the commissioning filter's sigma_m is the scenario's own
        (``navigation.commissioning_acceleration_sigma_m_s2``, sized to the elongated body's field)."""
        return {}

    def rotation(self) -> tuple[float, float]:
        """(theta0 [rad], omega [rad/s]) of the body frame, as the truth turns it."""
        return float(self.truth.rotation_angle0), float(self.truth.rotation_rate)

    def field_constants(self, model: SindyModel) -> FieldConstants:
        """The frame of the in-flight field estimate: the deployed model's GM, radius, rotation and harmonics."""
        return harmonic_field_constants(model)

    def central_body(self) -> CentralBody:
        """The body drawn as the ellipsoid of the mesh's extent (its principal axes), turning with the body."""
        from cosim.world.small_body import shipped_body_extent

        return CentralBody(self.truth.name, shipped_body_extent(), self.truth.rotation_rate, self.truth.rotation_angle0)


def _shared_parameters(sc: Scenario, state: np.ndarray, forces) -> dict:
    """The plant parameters both truth FMUs have: the initial state, the spacecraft, the force switches they
    share (``forces``: the [commissioning] or the [plant] table), the epoch and the tolerances."""
    craft = sc.spacecraft
    return {
        "r0": [float(c) for c in state[:3]],
        "v0": [float(c) for c in state[3:6]],
        "mass0": craft.mass_kg,
        "reflectivity_coefficient": craft.reflectivity_coefficient,
        "srp_area": craft.srp_area_m2,
        "isp": craft.isp_s,
        "enable_srp": forces.enable_srp,
        "enable_third_body": forces.enable_third_body,
        "epoch_jd": sc.plant.epoch_jd,
        "rtol": sc.plant.rtol,
        "atol": sc.plant.atol,
    }


def _known(plant, parameters: dict) -> dict:
    names = set(plant.parameter_names)
    return {k: v for k, v in parameters.items() if k in names}
