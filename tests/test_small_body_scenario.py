"""The small body through the scenario and the assembly: keys, checks, initial states, sensor and front end.

The end-to-end run of the same loop, assembly and CLI is in tests/test_small_body_loop.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.flight import FlightSoftware
from controllers.flight.feeds import reference_field_residual
from controllers.navigation.measurements import GnssFix, LandmarkFix
from cosim.config import ScenarioError, load_scenario, parse_scenario


@pytest.fixture(scope="module")
def terminator():
    return load_scenario("eros-terminator")


class _NoController:
    """Stands in for the NMPC where a test builds the flight software and never commands: it is only reset."""

    def reset(self) -> None:
        pass


def _problems(sc, **changes) -> list[str]:
    """The problems of ``sc`` with ``changes`` (dotted keys; None removes the key from the file)."""
    doc = sc.to_dict()
    for path, value in changes.items():
        if path == "space_weather":
            doc[path] = value
            continue
        table, key = path.split(".")
        if value is None:
            doc[table].pop(key, None)
        else:
            doc[table][key] = value
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, source="test.toml")
    return info.value.problems


def test_the_small_body_scenarios_are_shipped_and_valid(terminator):
    hover = load_scenario("eros-hovering")
    assert terminator.plant.body == hover.plant.body == "small-body"
    assert terminator.orbit.plane == "terminator" and hover.reference.kind == "hovering"


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"orbit.radius_km": None}, 'orbit.radius_km: required with plant.body = "small-body"'),
        ({"commissioning.radius_km": 10.0}, "commissioning.radius_km: 10 km is inside the body's bounding sphere"),
        (
            {"navigation.prior": "known-field", "navigation.known_field_degree": 4},
            "navigation.known_field_degree: a small body's known field is the plant's whole polyhedron field",
        ),
        ({"reference.kind": "circular"}, 'reference.kind: "circular" is a Keplerian circle'),
        ({"reference.kind": "hovering"}, 'orbit.hover_point_km: required with reference.kind = "hovering"'),
        ({"identification.terms": ["gravity", "j2"]}, "identification.terms: 'j2' is not a term of the small-body"),
        ({"identification.terms": ["c20", "c22"]}, "identification.terms: the library needs the central 'gravity'"),
        ({"orbit.initial_velocity_offset_rtn_m_s": [0.0, 4.0, 0.0]}, "can reach escape"),
        ({"space_weather": [{"start_h": 1.0, "end_h": 2.0, "density_scale": 2.0}]}, "a small body has no atmosphere"),
    ],
)
def test_bad_small_body_settings_are_refused_naming_the_key(terminator, changes, fragment):
    assert any(fragment in p for p in _problems(terminator, **changes)), _problems(terminator, **changes)


def test_earth_scenarios_refuse_the_small_body_keys():
    sc = load_scenario("vleo-250km")
    assert any(p.startswith("orbit.radius_km: only for") for p in _problems(sc, **{"orbit.radius_km": 30.0}))
    assert any(p.startswith("orbit.plane:") for p in _problems(sc, **{"orbit.plane": "terminator"}))
    assert any(p.startswith("reference.kind:") for p in _problems(sc, **{"reference.kind": "hovering"}))


@pytest.fixture(scope="module")
def mission(terminator, smallbody_fmu3):
    from cosim.master.assembly import Mission

    return Mission.assemble(terminator, smallbody_fmu3)


def test_the_flight_software_is_given_only_the_a_priori_gm(mission, terminator):
    """The library's canonical units and its a priori point mass come from GM 1 % off; the theory is the
    mesh's, relative to it (so a learned gravity coefficient of -1/1.01 is the true GM)."""
    body = mission.body
    assert body.a_priori.mu == pytest.approx(body.truth.mu * 1.01, rel=1e-12)
    assert body.a_priori.c20 == body.a_priori.c22 == 0.0
    assert mission.library.units.mu == pytest.approx(body.a_priori.mu, rel=1e-12)
    theory = dict(zip(mission.library.term_names, mission.theory, strict=True))
    assert theory["gravity"] == pytest.approx(-1.0 / 1.01, rel=1e-12)
    assert theory["c20"] == pytest.approx(body.truth.c20 / 1.01, rel=1e-12)
    assert math.isfinite(theory["c44"])  # the mesh's degree-4 coefficients
    model = body.a_priori_model(mission.library, include_j2=False)
    assert [n for n, on in zip(mission.library.term_names, model.active, strict=True) if on] == ["gravity"]


def test_the_terminator_orbit_is_normal_to_the_sun_line_and_retrograde(mission, terminator):
    x0 = mission.reference_start()
    r, v = x0[:3], x0[3:]
    h = np.cross(r, v)
    h /= np.linalg.norm(h)
    sun = mission.body.sun.direction(0.0)
    assert abs(abs(float(h @ sun)) - 1.0) < 1e-12
    assert h[2] < 0.0  # retrograde about the spin (+z)
    assert np.linalg.norm(r) == pytest.approx(terminator.orbit.radius_km * 1e3, rel=1e-12)
    assert np.linalg.norm(v) == pytest.approx(math.sqrt(mission.body.truth.mu / np.linalg.norm(r)), rel=1e-12)


def test_the_sensor_observes_the_body_frame_and_the_front_end_turns_it_inertial(mission, smallbody_fmu3):
    """The landmark fix is r_bf plus noise; the flight side's front end rotates it with the known rotation
    into the filter's position-only inertial fix, which then lies within the noise of the inertial truth."""
    from cosim.world.plant import FmuPlant

    x0 = mission.reference_start()
    sensor = mission.body.sensor(commissioning=False, seed=5)
    front_end = mission.body.front_end()
    with FmuPlant(smallbody_fmu3, mission.plant_parameters(x0, commissioning=False)) as plant:
        truth = plant.step(3000.0, np.zeros(3))
        raw = sensor.observe(truth)
        fix = front_end(raw)
    assert isinstance(raw, LandmarkFix) and isinstance(fix, GnssFix)
    assert np.linalg.norm(raw.r_body - truth.r_bf) < 5.0  # 1 m per axis
    assert np.linalg.norm(fix.z[:3] - truth.r) < 5.0
    assert np.all(np.isnan(fix.z[3:]))
    assert np.linalg.norm(truth.r_bf - truth.r) > 1e3  # the body has turned: the frames differ by kilometres


def test_a_landmark_sensor_refuses_a_plant_without_body_frame_output(truth_fmu3):
    from cosim.world.landmark_sensor import LandmarkSensor
    from cosim.world.plant import FmuPlant

    with FmuPlant(truth_fmu3) as plant, pytest.raises(ValueError, match="no output 'r_bf'"):
        LandmarkSensor().observe(plant.outputs())


def test_the_hovering_reference_is_fixed_in_the_body_frame(smallbody_fmu3):
    from cosim.master.assembly import Mission

    sc = load_scenario("eros-hovering")
    mission = Mission.assemble(sc, smallbody_fmu3)
    ref = mission.reference()
    angle0, rate = mission.body.rotation()
    point = np.asarray(sc.orbit.hover_point_km) * 1e3
    for k in (0, 7, len(ref) - 1):
        theta = angle0 + rate * k * ref.step_s
        c, s = math.cos(theta), math.sin(theta)
        body_frame = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ ref.at(k)[:3]
        np.testing.assert_allclose(body_frame, point, atol=1e-8)
        np.testing.assert_allclose(ref.at(k)[3:], rate * np.array([-ref.at(k)[1], ref.at(k)[0], 0.0]), atol=1e-12)
    # the kinematic acceleration is the finite difference of the velocity (a rotating vector)
    dv = (ref.states[2, 3:] - ref.states[0, 3:]) / (2.0 * ref.step_s)
    np.testing.assert_allclose(ref.acceleration[1], dv, rtol=1e-3)


def test_a_small_body_scenario_refuses_an_earth_plant_naming_what_it_lacks(terminator, truth_fmu3):
    from cosim.master.assembly import Mission
    from cosim.world.plant import FmuInterfaceError

    with pytest.raises(FmuInterfaceError, match=r"is not a rotating-body plant .* no r_bf, .*c20, c22"):
        Mission.assemble(terminator, truth_fmu3)


def test_a_known_field_needs_a_natural_reference():
    hover = load_scenario("eros-hovering")
    problems = _problems(hover, **{"navigation.prior": "known-field"})
    assert any(p.startswith('navigation.prior: "known-field" about a small body') for p in problems), problems


def test_a_known_field_is_the_polyhedron_along_the_reference_and_is_reported_as_given(terminator, smallbody_fmu3):
    """The diagnostic "field given" (navigation.prior = "known-field"): the filter flies the a priori point mass
    and is fed the rest of the truth field along the natural reference, which it then holds exactly there; and
    every gravitational term counts as given, not learned."""
    from cosim.master.assembly import Mission

    sc = terminator.replace({"navigation.prior": "known-field", "navigation.field_estimation_degree": 0})
    given = Mission.assemble(sc, smallbody_fmu3)
    assert given.policy.reference_gravity
    assert given.prior_terms(None) == {t.name for t in given.library.terms if t.gravitational}
    reference = given.reference(n_nodes=31)
    point_mass = given.body.a_priori_model(given.library, include_j2=False)
    known = reference_field_residual(reference, point_mass)
    times = reference.step_s * np.arange(len(reference.states))
    for k in (0, 7, 30):
        fed = known(times[k]) + point_mass.predict_si(reference.states[k : k + 1], times[k : k + 1])[0]
        np.testing.assert_allclose(fed, reference.acceleration[k], rtol=0, atol=1e-12)
    # What is fed is the polyhedron's field beyond the a priori point mass: degree 2 at 30 km, ~1e-5 m/s^2.
    assert 1e-6 < np.linalg.norm(known(times[7])) < 1e-4
    # The learned-field mission is fed nothing: the navigation learns it.
    assert not Mission.assemble(terminator, smallbody_fmu3).flight_config("adaptive").feed_reference_gravity


@pytest.mark.parametrize(
    "changes, fragment",
    [
        (
            {"navigation.field_estimation_degree": 8, "navigation.prior": "two-body"},
            'navigation.field_estimation_degree: needs navigation.prior = "deployed"',
        ),
        (
            {"navigation.field_estimation_degree": None, "navigation.field_estimation_interval_h": 1.0},
            "navigation.field_estimation_interval_h: only with navigation.field_estimation_degree",
        ),
        ({"navigation.field_estimation_degree": 13}, "navigation.field_estimation_degree"),
        ({"navigation.field_estimation_degree": 1}, "navigation.field_estimation_degree: 1 is no field"),
    ],
)
def test_bad_field_estimation_settings_are_refused_naming_the_key(terminator, changes, fragment):
    assert any(fragment in p for p in _problems(terminator, **changes)), _problems(terminator, **changes)


def test_the_earth_refuses_the_in_flight_field_estimate():
    sc = load_scenario("vleo-250km")
    problems = _problems(sc, **{"navigation.field_estimation_degree": 6})
    assert any(
        p.startswith("navigation.field_estimation_degree: the in-flight field estimate is for") for p in problems
    )


def test_the_field_estimate_is_the_adaptive_modes_only(terminator, smallbody_fmu3):
    """Off with degree 0 (the shipped terminator has it on); on, the adaptive mode estimates and the fixed mode
    keeps the commissioning model."""
    from cosim.master.assembly import Mission

    assert terminator.navigation.field_estimation_degree == 8
    off = terminator.replace({"navigation.field_estimation_degree": 0})
    reference_mission = Mission.assemble(off, smallbody_fmu3)
    reference = reference_mission.reference(n_nodes=31)
    model = reference_mission.body.a_priori_model(reference_mission.library, include_j2=False)
    assert reference_mission.flight_config("adaptive").field_estimation is None
    on = Mission.assemble(terminator.replace({"navigation.field_estimation_degree": 6}), smallbody_fmu3)
    settings = on.flight_config("adaptive").field_estimation
    assert settings is not None and settings.estimator.degree == 6
    adaptive = FlightSoftware(on.flight_config("adaptive"), model, reference, _NoController())
    assert adaptive.field_estimation is not None
    assert adaptive.known_acceleration is None  # nothing is fed before the first informative solve
    assert on.flight_config("fixed").field_estimation is None
