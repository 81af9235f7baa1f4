"""The small-body (433 Eros-like) truth FMU: build, interface, physics (Jacobi integral, shadow, impact)."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.world.plant import (
    CONSTANT_NAMES,
    OPTIONAL_OUTPUTS,
    REQUIRED_OUTPUTS,
    FmuPlant,
    PlantStepError,
    probe_fmu,
)
from fmu import build
from fmu.tools import polyhedron as P

AU = 1.495978707e11
SOLAR_PRESSURE_1AU = 4.56e-6
GM_SUN = 1.32712440018e20
QUIET = dict(enable_srp=False, enable_third_body=False)


@pytest.fixture(params=[3, 2], ids=["fmi3", "fmi2"])
def smallbody_fmu(request):
    return request.getfixturevalue(f"smallbody_fmu{request.param}")


@pytest.fixture(scope="module")
def theory():
    mesh = P.eros_like_mesh()
    return P.body_constants(mesh)


def _circular(radius: float, inclination_deg: float = 0.0) -> dict:
    speed = math.sqrt(P.EROS_GM / radius)
    inc = math.radians(inclination_deg)
    return {"r0": [radius, 0.0, 0.0], "v0": [0.0, speed * math.cos(inc), speed * math.sin(inc)]}


def _jacobi(history: dict, rate: float) -> np.ndarray:
    """J = |v_rel|^2/2 - w^2 (x^2+y^2)/2 - U = |v|^2/2 - w (x v_y - y v_x) - U, from inertial r, v and U."""
    r, v = history["r"], history["v"]
    return 0.5 * (v * v).sum(axis=1) - rate * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) - history["gravity_potential"]


# --- build and interface ------------------------------------------------------------------------------


def test_both_versions_build_and_validate(smallbody_fmu):
    assert smallbody_fmu.name == "SmallBodyTruth.fmu"
    assert validate_fmu(str(smallbody_fmu)) == []


def test_archive_holds_the_generated_mesh_and_shared_integrator(smallbody_fmu3):
    with zipfile.ZipFile(smallbody_fmu3) as zf:
        names = set(zf.namelist())
        mesh_header = zf.read("sources/smallbody_mesh.h").decode()
    assert {"sources/polyhedron.c", "sources/integrator.c", "sources/smallbody_mesh.h"} <= names
    assert "binaries/x86_64-linux/SmallBodyTruth.so" in names
    assert "Generated at build time" in mesh_header
    assert build.source_hash(3, "smallbody") != build.source_hash(3)  # the two models are stamped apart


def test_default_build_is_unchanged_and_unknown_models_are_refused():
    assert build.build_fmu(3).name == "OrbitTruth.fmu"
    with pytest.raises(build.FmuBuildError, match="model must be one of"):
        build.build_fmu(3, model="comet")


def test_interface_has_the_earth_names_and_mesh_constants(smallbody_fmu, theory):
    md = read_model_description(smallbody_fmu)
    names = {v.name.split("[")[0] for v in md.modelVariables}
    assert set(REQUIRED_OUTPUTS) | set(OPTIONAL_OUTPUTS) | set(CONSTANT_NAMES) <= names
    assert {"r_bf", "v_bf", "a_gravity_bf", "rotation_angle", "sun_direction", "sun_distance", "c20", "c22"} <= names
    with FmuPlant(smallbody_fmu) as plant:
        constants = plant.read_constants()
        assert constants.mu == P.EROS_GM
        assert constants.equatorial_radius == P.EROS_REFERENCE_RADIUS
        assert constants.j2 == theory["J2"] and constants.j3 == theory["J3"]
        assert constants.rotation_rate == pytest.approx(2 * math.pi / (5.27 * 3600.0), rel=1e-15)
        assert plant.read("c20") == theory["C20"] and plant.read("c22") == theory["C22"]
        assert plant.read("bulk_density") == pytest.approx(theory["density"], rel=1e-15)


def test_the_unchanged_master_probe_accepts_the_plant(smallbody_fmu3):
    earth_style = {  # what cosim.master.assembly passes; the probe keeps what the FMU exposes
        **_circular(40e3),
        "mass0": 500.0,
        "drag_coefficient": 2.2,
        "gravity_degree": 2,
        "enable_drag": False,
        "enable_srp": True,
        "enable_third_body": True,
        "shadow_model": 2,
        "epoch_jd": 2460000.5,
        "rtol": 1e-10,
        "atol": 1e-8,
    }
    info = probe_fmu(smallbody_fmu3, earth_style, isolate=True)
    assert "error" not in info
    assert info["inputs"] == ["u"] and info["has_density_scale"] is False
    assert {"r0", "v0", "gravity_model", "shadow_model"} <= set(info["parameters"])


def _wrapper_messages(path, unzip_dir) -> list[str]:
    """What the shared FMI wrappers log when the FMU is instantiated as Model Exchange (refused) and when a
    Co-Simulation instance is asked for a function it does not provide (fmi*GetFMUState)."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException

    md = read_model_description(path)
    kwargs = dict(
        guid=md.guid,
        unzipDirectory=extract(path, unzipdir=unzip_dir),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="probe",
    )
    messages: list[str] = []
    if md.fmiVersion.startswith("3"):
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        log = lambda env, status, category, message: messages.append(message.decode())
        model = FMU3Model(**kwargs)
        with pytest.raises(Exception, match="Failed to instantiate"):
            model.instantiate(logMessage=log)
        model.freeLibrary()
        slave = FMU3Slave(**kwargs)
        slave.instantiate(logMessage=log)
        with pytest.raises(FMICallException):
            slave.getFMUState()
        slave.freeInstance()
        return messages
    from ctypes import byref

    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        fmi2ModelExchange,
    )
    from fmpy.logging import addLoggerProxy

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: messages.append(message.decode())
    )
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))  # formats the variadic message in C
    slave = FMU2Slave(**kwargs)  # the binary exports no Model Exchange functions: FMU2Model could not load it
    refused = slave.fmi2Instantiate(b"probe", fmi2ModelExchange, md.guid.encode(), b"", byref(callbacks), 0, 0)
    assert not refused
    slave.instantiate(callbacks=callbacks)
    with pytest.raises(FMICallException):
        slave.getFMUstate()
    slave.freeInstance()
    return messages


@pytest.mark.parametrize(
    "fixture, identifier",
    [
        ("smallbody_fmu3", "SmallBodyTruth"),
        ("smallbody_fmu2", "SmallBodyTruth"),
        ("truth_fmu3", "OrbitTruth"),
        ("truth_fmu2", "OrbitTruth"),
    ],
)
def test_the_shared_wrappers_name_their_own_model(fixture, identifier, request, tmp_path):
    """The shared wrappers' refusals name the FMU's own model identifier (the small body is not OrbitTruth)."""
    path = request.getfixturevalue(fixture)
    version = read_model_description(path).fmiVersion[0]
    messages = _wrapper_messages(path, tmp_path)
    assert messages == [
        f"{identifier} supports Co-Simulation only",
        f"fmi{version}GetFMU{'S' if version == '3' else 's'}tate is not supported by {identifier}",
    ]


# --- physics ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("inclination", [0.0, 60.0])
def test_jacobi_integral_is_conserved_over_one_revolution(smallbody_fmu3, inclination):
    """Polyhedron gravity in a uniformly rotating frame: J is the only integral; the inertial energy is not."""
    with FmuPlant(smallbody_fmu3, {**QUIET, **_circular(40e3, inclination)}) as plant:
        rate = plant.read_constants().rotation_rate
        period = 2 * math.pi * math.sqrt(40e3**3 / P.EROS_GM)
        history = plant.propagate(math.ceil(period / 600.0), 600.0)
    jacobi = _jacobi(history, rate)
    energy = 0.5 * (history["v"] ** 2).sum(axis=1) - history["gravity_potential"]
    assert history["time"][-1] >= period
    assert np.abs(jacobi - jacobi[0]).max() < 1e-10 * abs(jacobi[0])
    assert np.abs(energy - energy[0]).max() > 1e-2 * abs(energy[0])  # the rotating field does work
    assert history["altitude"].min() > 15e3


def test_srp_breaks_the_jacobi_integral(smallbody_fmu3):
    """The control of the test above: a non-conservative force shows up far above its tolerance."""
    with FmuPlant(smallbody_fmu3, {"enable_srp": True, "enable_third_body": False, **_circular(40e3)}) as plant:
        rate = plant.read_constants().rotation_rate
        jacobi = _jacobi(plant.propagate(60, 600.0), rate)
    assert np.abs(jacobi - jacobi[0]).max() > 1e-6 * abs(jacobi[0])


def test_srp_is_zero_in_the_shadow_and_nominal_in_sunlight(smallbody_fmu):
    with FmuPlant(smallbody_fmu, {"enable_srp": True, "enable_third_body": False}) as plant:
        sun = np.asarray(plant.read("sun_direction"))
        distance = plant.read("sun_distance")
        assert np.linalg.norm(sun) == pytest.approx(1.0, abs=1e-14)
        assert distance == pytest.approx(1.458 * AU, rel=1e-12)  # circular heliocentric orbit by default
        perpendicular = np.cross(sun, [0.0, 0.0, 1.0])
        perpendicular /= np.linalg.norm(perpendicular)
        slow = (0.05 * perpendicular).tolist()

        shadowed = plant.reset({"r0": (-30e3 * sun).tolist(), "v0": slow})
        assert np.all(shadowed.a_srp == 0.0) and plant.read("sunlit") == 0.0
        after = plant.step(60.0)
        assert np.all(after.a_srp == 0.0)

        lit = plant.reset({"r0": (30e3 * sun).tolist(), "v0": slow})
        k = SOLAR_PRESSURE_1AU * 1.3 * 10.0 / 1000.0 * (AU / np.linalg.norm(distance * sun - lit.r)) ** 2
        assert plant.read("sunlit") == 1.0
        np.testing.assert_allclose(lit.a_srp, -k * sun, rtol=1e-6)

        beside = plant.reset({"r0": (-30e3 * sun + 25e3 * perpendicular).tolist(), "v0": slow})
        assert np.linalg.norm(beside.a_srp) == pytest.approx(k, rel=1e-3)  # night side, outside the shadow


def test_do_step_fails_inside_the_body_with_a_clear_message(smallbody_fmu):
    with FmuPlant(smallbody_fmu, {**QUIET, "r0": [30e3, 0.0, 0.0], "v0": [-5.0, 0.0, 0.0]}) as plant:
        with pytest.raises(PlantStepError, match="inside the body") as info:
            for _ in range(200):
                plant.step(60.0)
        assert "impact" in info.value.fmu_message and "r_bf" in info.value.fmu_message
    with pytest.raises(PlantStepError, match="r0 is inside the body"):
        FmuPlant(smallbody_fmu, {"r0": [1e3, 0.0, 0.0], "v0": [0.0, 0.0, 0.0]})


def test_body_fixed_outputs_follow_the_rotation(smallbody_fmu3):
    theta0 = 0.7
    with FmuPlant(smallbody_fmu3, {**QUIET, **_circular(40e3, 30.0), "rotation_angle0": theta0}) as plant:
        rate = plant.read_constants().rotation_rate
        out = plant.propagate(7, 300.0)
        r, v = out["r"][-1], out["v"][-1]
        theta = plant.read("rotation_angle")
        assert theta == pytest.approx((theta0 + rate * 2100.0) % (2 * math.pi), abs=1e-12)
        c, s = math.cos(theta), math.sin(theta)
        to_body = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        np.testing.assert_allclose(plant.read("r_bf"), to_body @ r, rtol=1e-14, atol=1e-9)
        v_rel = v - np.cross([0.0, 0.0, rate], r)
        np.testing.assert_allclose(plant.read("v_bf"), to_body @ v_rel, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(plant.read("a_gravity_bf"), to_body @ out["a_gravity"][-1], rtol=1e-12)


def test_gravity_models_agree_far_away(smallbody_fmu3, theory):
    start = {**QUIET, "r0": [120e3, 90e3, 60e3], "v0": [0.0, 1.0, 0.0]}
    accelerations = {}
    with FmuPlant(smallbody_fmu3, start) as plant:
        for model in (0, 1, 2):
            accelerations[model] = plant.reset({"gravity_model": model}).a_gravity
    r = np.array(start["r0"])
    radius = np.linalg.norm(r)
    np.testing.assert_allclose(accelerations[0], -P.EROS_GM * r / radius**3, rtol=1e-15)
    x = theory["bounding_radius"] / radius
    higher = sum((2 * n + 1) * x**n for n in range(3, 100)) * P.EROS_GM / radius**2  # see test_polyhedron
    assert np.linalg.norm(accelerations[1] - accelerations[2]) < higher
    assert np.linalg.norm(accelerations[1] - accelerations[0]) > 10 * np.linalg.norm(
        accelerations[1] - accelerations[2]
    )


def test_thrust_with_mass_flow(smallbody_fmu3):
    with FmuPlant(smallbody_fmu3, {**QUIET, **_circular(40e3), "isp": 300.0}) as plant:
        out = plant.propagate(10, 60.0, u=[0.0, 1e-4, 0.0])
    assert out["delta_v"][-1] == pytest.approx(0.06, rel=1e-12)
    assert out["mass"][-1] == pytest.approx(1000.0 * math.exp(-0.06 / (9.80665 * 300.0)), rel=1e-10)


def test_sun_direction_follows_the_keplerian_heliocentric_orbit(smallbody_fmu3):
    """An independent evaluation of the documented frames: ecliptic J2000 Kepler orbit -> ICRF -> N."""
    e, mean_anomaly_deg, epoch_jd, t = 0.2227, 40.0, 2455000.5, 86400.0
    params = {**QUIET, "heliocentric_eccentricity": e, "heliocentric_mean_anomaly": mean_anomaly_deg}
    with FmuPlant(smallbody_fmu3, {**params, "epoch_jd": epoch_jd}) as plant:
        plant.propagate(1, t)
        direction, distance = np.asarray(plant.read("sun_direction")), plant.read("sun_distance")
    a = 1.458 * AU
    M = math.radians(mean_anomaly_deg) + math.sqrt(GM_SUN / a**3) * ((epoch_jd - 2451545.0) * 86400.0 + t)
    E = M
    for _ in range(50):
        E = M + e * math.sin(E)
    p = np.array([a * (math.cos(E) - e), a * math.sqrt(1 - e * e) * math.sin(E), 0.0])

    def rot(axis: int, angle: float) -> np.ndarray:  # active rotation about a coordinate axis
        c, s = math.cos(angle), math.sin(angle)
        i, j = [k for k in range(3) if k != axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    d = math.radians
    helio_ecliptic = rot(2, d(304.3)) @ rot(0, d(10.83)) @ rot(2, d(178.8)) @ p
    sun_icrf = -(rot(0, d(23.4392911)) @ helio_ecliptic)
    ra, dec = d(P.EROS_POLE_RA_DEG), d(P.EROS_POLE_DEC_DEG)
    pole = np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
    node = np.cross([0.0, 0.0, 1.0], pole)
    node /= np.linalg.norm(node)
    to_n = np.vstack([node, np.cross(pole, node), pole])
    expected = to_n @ sun_icrf
    assert distance == pytest.approx(np.linalg.norm(expected), rel=1e-12)
    assert a * (1 - e) < distance < a * (1 + e)
    np.testing.assert_allclose(direction, expected / np.linalg.norm(expected), atol=1e-12)


def test_solar_tide_is_the_difference_of_the_sun_pulls(smallbody_fmu3):
    with FmuPlant(smallbody_fmu3, {"enable_srp": False, "enable_third_body": True, **_circular(40e3)}) as plant:
        out = plant.outputs()
        sun = np.asarray(plant.read("sun_direction")) * plant.read("sun_distance")
    d = sun - out.r
    expected = GM_SUN * (d / np.linalg.norm(d) ** 3 - sun / np.linalg.norm(sun) ** 3)
    # the plain difference loses ~ |s|/|r| * eps ~ 1e-9 of its value; Battin's form does not
    np.testing.assert_allclose(out.a_third_body, expected, rtol=1e-5)
    assert np.linalg.norm(out.a_third_body) == pytest.approx(2 * GM_SUN / np.linalg.norm(sun) ** 3 * 40e3, rel=0.6)
