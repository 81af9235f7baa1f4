"""Physics of the truth FMU: conservation, J2 secular drift, harmonics, drag, SRP, third body, accuracy."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.world.plant import FmuPlant, PlantStepError
from tests import reference_propagator as ref

ASTRONOMICAL_UNIT = 1.495978707e11
SOLAR_PRESSURE = 4.56e-6  # N/m^2 at 1 AU
WGS84_A = 6378137.0
SECONDS_PER_CENTURY = 36525.0 * 86400.0
J2000_JD = 2451545.0


def _jd(seconds_since_j2000: float) -> float:
    return J2000_JD + seconds_since_j2000 / 86400.0


TWO_BODY = dict(enable_drag=False, enable_srp=False, enable_third_body=False, gravity_degree=0, gravity_order=0)
J2_ONLY = dict(TWO_BODY, gravity_degree=2)
J2_DRAG = dict(J2_ONLY, enable_drag=True, density_model=1)


@pytest.fixture
def plant3(truth_fmu3):
    plants = []

    def make(parameters):
        plant = FmuPlant(truth_fmu3, parameters)
        plants.append(plant)
        return plant

    yield make
    for plant in plants:
        plant.close()


def _sun_vallado(t_j2000: float) -> np.ndarray:
    """Vallado's low-precision Sun (Algorithm 29), independent of the FMU's Montenbruck-Gill version."""
    T = t_j2000 / SECONDS_PER_CENTURY
    lam_m = math.radians(280.460 + 36000.771 * T)
    M = math.radians(357.5291092 + 35999.05034 * T)
    lam = lam_m + math.radians(1.914666471 * math.sin(M) + 0.019994643 * math.sin(2 * M))
    eps = math.radians(23.439291 - 0.0130042 * T)
    r = (1.000140612 - 0.016708617 * math.cos(M) - 0.000139589 * math.cos(2 * M)) * ASTRONOMICAL_UNIT
    return r * np.array([math.cos(lam), math.cos(eps) * math.sin(lam), math.sin(eps) * math.sin(lam)])


def _moon_vallado(t_j2000: float) -> np.ndarray:
    """Vallado's low-precision Moon (Algorithm 31)."""
    T = t_j2000 / SECONDS_PER_CENTURY
    d = math.radians
    lam = d(
        218.32
        + 481267.8813 * T
        + 6.29 * math.sin(d(134.9 + 477198.85 * T))
        - 1.27 * math.sin(d(259.2 - 413335.38 * T))
        + 0.66 * math.sin(d(235.7 + 890534.23 * T))
        + 0.21 * math.sin(d(269.9 + 954397.70 * T))
        - 0.19 * math.sin(d(357.5 + 35999.05 * T))
        - 0.11 * math.sin(d(186.6 + 966404.05 * T))
    )
    phi = d(
        5.13 * math.sin(d(93.3 + 483202.03 * T))
        + 0.28 * math.sin(d(228.2 + 960400.87 * T))
        - 0.28 * math.sin(d(318.3 + 6003.18 * T))
        - 0.17 * math.sin(d(217.6 - 407332.20 * T))
    )
    parallax = d(
        0.9508
        + 0.0518 * math.cos(d(134.9 + 477198.85 * T))
        + 0.0095 * math.cos(d(259.2 - 413335.38 * T))
        + 0.0078 * math.cos(d(235.7 + 890534.23 * T))
        + 0.0028 * math.cos(d(269.9 + 954397.70 * T))
    )
    eps = d(23.439291 - 0.0130042 * T)
    r = WGS84_A / math.sin(parallax)
    ecl = np.array([math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)])
    return r * np.array(
        [ecl[0], math.cos(eps) * ecl[1] - math.sin(eps) * ecl[2], math.sin(eps) * ecl[1] + math.cos(eps) * ecl[2]]
    )


# --- conservation and secular drift ----------------------------------------------------------------------


def test_point_mass_energy_is_conserved_over_one_day(plant3):
    plant = plant3(TWO_BODY)
    mu = plant.read_constants().mu
    history = plant.propagate(1440, 60.0)
    energy = 0.5 * np.sum(history["v"] ** 2, axis=1) - mu / np.linalg.norm(history["r"], axis=1)
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-10


def test_j2_raan_drift_matches_the_secular_rate(plant3):
    plant = plant3(J2_ONLY)
    c = plant.read_constants()
    history = plant.propagate(1440, 60.0)
    h = np.cross(history["r"], history["v"])
    raan = np.unwrap(np.arctan2(h[:, 0], -h[:, 1]))
    measured = np.polyfit(history["time"], raan, 1)[0]
    r0, v0 = history["r"][0], history["v"][0]
    a = 1.0 / (2.0 / np.linalg.norm(r0) - v0 @ v0 / c.mu)
    inclination = math.acos(h[0, 2] / np.linalg.norm(h[0]))
    n = math.sqrt(c.mu / a**3)
    # dRAAN/dt = -3/2 n J2 (R/p)^2 cos i, with p = a for the circular start
    secular = -1.5 * n * c.j2 * (c.equatorial_radius / a) ** 2 * math.cos(inclination)
    # Osculating vs mean elements differ at O(J2) ~ 1e-3, times factors of a few: 1 % is first-order accuracy.
    assert measured == pytest.approx(secular, rel=1e-2, abs=0.0)


# --- gravity field ---------------------------------------------------------------------------------------

R_TEST = np.array([4.1e6, -3.3e6, 4.4e6])  # about 500 km altitude, 40 deg latitude


def _gravity_at(plant: FmuPlant, r) -> tuple[np.ndarray, float]:
    plant.reset({"r0": list(r)})
    return plant.outputs().a_gravity, plant.read("gravity_potential")


def test_j2_field_matches_the_closed_form(plant3):
    plant = plant3(dict(J2_ONLY, epoch_jd=_jd(3.1e8)))
    c = plant.read_constants()
    a_fmu, _ = _gravity_at(plant, R_TEST)
    model = ref.ReferenceModel(c.mu, c.equatorial_radius, c.j2, c.rotation_rate, 0.0, enable_drag=False)
    a_ref = ref.acceleration(model, R_TEST, np.zeros(3))
    np.testing.assert_allclose(a_fmu, a_ref, rtol=0, atol=1e-13 * np.linalg.norm(a_ref))


@pytest.mark.parametrize("degree, order", [(4, 4), (8, 8), (20, 20)])
def test_harmonic_acceleration_is_the_gradient_of_the_potential(plant3, degree, order):
    plant = plant3(dict(TWO_BODY, gravity_degree=degree, gravity_order=order, epoch_jd=_jd(3.1e8)))
    a_fmu, _ = _gravity_at(plant, R_TEST)
    step = 50.0
    gradient = np.empty(3)
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = step
        u = [_gravity_at(plant, R_TEST + k * e)[1] for k in (-2, -1, 1, 2)]
        gradient[axis] = (u[0] - 8 * u[1] + 8 * u[2] - u[3]) / (12 * step)  # 4th-order central difference
    # Round-off of U (6e7 m^2/s^2) over the stencil gives ~1e-10 m/s^2; the degree >= 3 terms are >= 1e-7.
    np.testing.assert_allclose(a_fmu, gradient, rtol=0, atol=1e-9)
    a_j2, _ = _gravity_at(plant3(dict(J2_ONLY, epoch_jd=_jd(3.1e8))), R_TEST)
    assert np.linalg.norm(a_fmu - a_j2) > 1e-6  # the check above sees the higher harmonics


def test_earth_rotation_moves_the_tesseral_field(plant3):
    field_8x8 = dict(TWO_BODY, gravity_degree=8, gravity_order=8)
    a_epoch0, _ = _gravity_at(plant3(dict(field_8x8, epoch_jd=_jd(0.0))), R_TEST)
    a_later, _ = _gravity_at(plant3(dict(field_8x8, epoch_jd=_jd(6 * 3600.0))), R_TEST)
    assert np.linalg.norm(a_epoch0 - a_later) > 1e-6


# --- drag ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "altitude_km, rho0, h0_km, scale_height_km",
    [(250.5, 7.248e-11, 250.0, 45.546), (262.0, 7.248e-11, 250.0, 45.546), (430.0, 3.725e-12, 400.0, 58.515)],
)
def test_exponential_drag_matches_a_hand_computation(plant3, altitude_km, rho0, h0_km, scale_height_km):
    mass, cd, area, scale = 500.0, 2.2, 4.0, 1.7
    longitude = math.radians(40.0)  # on the equator (geodetic = |r| - a), off the x axis
    r0 = (WGS84_A + altitude_km * 1e3) * np.array([math.cos(longitude), math.sin(longitude), 0.0])
    v0 = np.array([-4950.0, 5900.0, 150.0])
    plant = plant3(
        dict(J2_DRAG, r0=list(r0), v0=list(v0), mass0=mass, drag_coefficient=cd, drag_area=area, density_scale=scale)
    )
    out = plant.outputs()
    rho = scale * rho0 * math.exp(-(altitude_km - h0_km) / scale_height_km)
    w = plant.read_constants().rotation_rate
    v_rel = v0 - np.cross([0.0, 0.0, w], r0)
    expected = -0.5 * rho * cd * area / mass * np.linalg.norm(v_rel) * v_rel
    assert out.altitude == pytest.approx(altitude_km * 1e3, abs=1e-6)  # away from the band edges
    assert out.density == pytest.approx(rho, rel=1e-12, abs=0.0)
    np.testing.assert_allclose(out.a_drag, expected, rtol=1e-12)


def test_density_scale_input_scales_drag_during_a_step(plant3):
    plant = plant3(J2_DRAG)
    one = plant.step(1.0, [0.0, 0.0, 0.0], density_scale=1.0)
    two = plant.step(1.0, [0.0, 0.0, 0.0], density_scale=2.0)
    # one second apart the altitude changes by < 50 m: density ratio 2 within 0.1 %
    assert two.density / one.density == pytest.approx(2.0, rel=1e-3)


def test_harris_priester_density_peaks_at_the_bulge_apex(plant3):
    epoch = 86400.0 * 10
    sun = _sun_vallado(epoch)
    ra, dec = math.atan2(sun[1], sun[0]), math.asin(sun[2] / np.linalg.norm(sun))
    apex = np.array(
        [
            math.cos(dec) * math.cos(ra + math.radians(30)),
            math.cos(dec) * math.sin(ra + math.radians(30)),
            math.sin(dec),
        ]
    )
    densities = []
    for direction in (apex, -apex):
        # 400 km geodetic altitude is a table node: rho_max = 7.492e-12, rho_min = 2.249e-12 kg/m^3
        r = direction * (6378e3 + 400e3)
        plant = plant3(dict(J2_DRAG, density_model=2, epoch_jd=_jd(epoch), r0=list(r), harris_priester_exponent=4.0))
        altitude = plant.outputs().altitude
        r *= (6378e3 + 400e3 + (400e3 - altitude)) / np.linalg.norm(r)
        plant.reset({"r0": list(r)})
        out = plant.outputs()
        assert out.altitude == pytest.approx(400e3, abs=1.0)
        densities.append(out.density)
    assert densities[0] == pytest.approx(7.492e-12, rel=1e-3, abs=0.0)
    assert densities[1] == pytest.approx(2.249e-12, rel=1e-3, abs=0.0)


# --- solar radiation pressure and third bodies ---------------------------------------------------------


def test_srp_matches_a_hand_computation_in_sunlight(plant3):
    epoch = 86400.0 * 40
    sun = _sun_vallado(epoch)
    r = 7.0e6 * sun / np.linalg.norm(sun)
    mass, cr, area = 800.0, 1.4, 6.0
    plant = plant3(
        dict(
            TWO_BODY,
            enable_srp=True,
            shadow_model=2,
            epoch_jd=_jd(epoch),
            r0=list(r),
            mass0=mass,
            reflectivity_coefficient=cr,
            srp_area=area,
        )
    )
    a_srp = plant.outputs().a_srp
    d = r - sun
    expected = SOLAR_PRESSURE * cr * area / mass * (ASTRONOMICAL_UNIT / np.linalg.norm(d)) ** 2 * d / np.linalg.norm(d)
    # the two low-precision Sun models agree to ~1e-4 in distance and ~0.01 deg in direction
    assert np.linalg.norm(a_srp) == pytest.approx(np.linalg.norm(expected), rel=1e-3, abs=0.0)
    cos_angle = a_srp @ expected / (np.linalg.norm(a_srp) * np.linalg.norm(expected))
    assert math.acos(min(cos_angle, 1.0)) < math.radians(0.05)


@pytest.mark.parametrize("shadow_model", [1, 2])
def test_srp_vanishes_in_the_earth_shadow(plant3, shadow_model):
    sun = _sun_vallado(0.0)
    r = -7.0e6 * sun / np.linalg.norm(sun)
    plant = plant3(dict(TWO_BODY, enable_srp=True, shadow_model=shadow_model, r0=list(r)))
    assert np.all(plant.outputs().a_srp == 0.0)
    plant.reset({"shadow_model": 0})
    assert np.linalg.norm(plant.outputs().a_srp) > 1e-8


def test_conical_shadow_has_a_penumbra_where_the_cylinder_is_sharp(plant3):
    sun_hat = _sun_vallado(0.0)
    sun_hat /= np.linalg.norm(sun_hat)
    perp = np.cross(sun_hat, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    fractions = {}
    for model in (0, 1, 2):
        for offset in (-2e3, 2e3):
            r = -7.0e6 * sun_hat + (WGS84_A + offset) * perp
            plant = plant3(dict(TWO_BODY, enable_srp=True, shadow_model=model, r0=list(r)))
            fractions[(model, offset)] = np.linalg.norm(plant.outputs().a_srp)
    full = fractions[(0, 2e3)]
    assert fractions[(1, -2e3)] == 0.0 and fractions[(1, 2e3)] == pytest.approx(full, rel=1e-12, abs=0.0)
    assert 0.05 * full < fractions[(2, -2e3)] < fractions[(2, 2e3)] < 0.95 * full


def test_third_body_acceleration_matches_independent_ephemerides(plant3):
    epoch = 86400.0 * 100
    r = np.array([6.9e6, 1.0e5, -2.0e5])
    plant = plant3(dict(TWO_BODY, enable_third_body=True, epoch_jd=_jd(epoch), r0=list(r)))
    a_fmu = plant.outputs().a_third_body
    expected = np.zeros(3)
    for gm, s in ((1.32712440018e20, _sun_vallado(epoch)), (4.9028000661e12, _moon_vallado(epoch))):
        d = s - r
        expected += gm * (d / np.linalg.norm(d) ** 3 - s / np.linalg.norm(s) ** 3)
    # Vallado's Moon is good to ~0.3 deg and ~0.5 % in distance: the tidal term agrees to a few %.
    assert np.linalg.norm(a_fmu - expected) < 0.03 * np.linalg.norm(expected)
    assert 1e-7 < np.linalg.norm(a_fmu) < 3e-6


# --- thrust and mass -------------------------------------------------------------------------------------


def test_thrust_accumulates_delta_v_and_burns_mass(plant3):
    isp, mass0 = 300.0, 1000.0
    plant = plant3(dict(J2_ONLY, isp=isp, mass0=mass0))
    u = np.array([3e-4, -4e-4, 0.0])  # |u| = 5e-4 m/s^2
    history = plant.propagate(10, 60.0, u)
    assert history["delta_v"][-1] == pytest.approx(5e-4 * 600.0, rel=1e-12)
    assert history["mass"][-1] == pytest.approx(mass0 * math.exp(-0.3 / (isp * 9.80665)), rel=1e-12)
    plant.reset({"isp": 0.0})
    assert plant.propagate(10, 60.0, u)["mass"][-1] == mass0


def test_thrust_changes_the_orbit_energy_by_the_work_done(plant3):
    plant = plant3(TWO_BODY)
    mu = plant.read_constants().mu
    start = plant.outputs()
    u_mag = 1e-3
    history = plant.propagate(5, 60.0, u_mag * start.v / np.linalg.norm(start.v))
    energy = 0.5 * np.sum(history["v"] ** 2, axis=1) - mu / np.linalg.norm(history["r"], axis=1)
    # constant-direction thrust along the initial velocity: dE ~ |u| v t (cos of a small angle)
    assert energy[-1] - energy[0] == pytest.approx(u_mag * np.linalg.norm(start.v) * 300.0, rel=0.05)


# --- errors ----------------------------------------------------------------------------------------------


def test_reentry_is_an_error_with_time_and_altitude(plant3):
    plant = plant3(dict(J2_DRAG, min_altitude=395e3))  # the default orbit dips to ~389 km geodetic
    with pytest.raises(
        PlantStepError,
        match=r"re-entry: geodetic altitude 39\d\.\d+ km fell below min_altitude "
        r"395\.000 km at t = \d+",
    ):
        plant.propagate(100, 60.0)


def test_initial_state_below_the_floor_fails_at_initialization(truth_fmu3):
    with pytest.raises(PlantStepError, match=r"initial altitude 50\.000 km is below min_altitude 80\.000 km"):
        FmuPlant(truth_fmu3, {"r0": [WGS84_A + 50e3, 0.0, 0.0]})


@pytest.mark.parametrize("fixture", ["truth_fmu3", "truth_fmu2"])
@pytest.mark.parametrize(
    "u, density_scale, match",
    [
        ([0.0, math.nan, 0.0], None, r"input u\[2\] is not finite"),
        ([0.0, 0.0, 0.0], math.nan, "density_scale must be finite"),
    ],
)
def test_nan_input_is_an_error(request, fixture, u, density_scale, match):
    with FmuPlant(request.getfixturevalue(fixture), J2_DRAG) as plant:
        plant.step(60.0, [0.0, 0.0, 0.0])
        with pytest.raises(PlantStepError, match=match) as info:
            plant.step(60.0, u, density_scale=density_scale)
    assert info.value.time == 60.0 and info.value.status == 3
    assert info.value.function.endswith("DoStep")


def test_reset_after_an_error_reproduces_a_fresh_run(plant3, truth_fmu3):
    plant = plant3(J2_DRAG)
    first = plant.propagate(20, 60.0)
    with pytest.raises(PlantStepError):
        plant.step(60.0, [math.nan, 0.0, 0.0])
    plant.reset()
    again = plant.propagate(20, 60.0)
    np.testing.assert_array_equal(first["r"], again["r"])
    np.testing.assert_array_equal(first["time"], again["time"])


# --- FMI versions and accuracy ---------------------------------------------------------------------------


def test_fmi2_and_fmi3_builds_agree_to_round_off(truth_fmu2, truth_fmu3):
    with FmuPlant(truth_fmu2) as p2, FmuPlant(truth_fmu3) as p3:  # full default force model
        h2, h3 = p2.propagate(200, 60.0, [1e-5, 0.0, 0.0]), p3.propagate(200, 60.0, [1e-5, 0.0, 0.0])
    for name in ("r", "v", "a_natural", "a_srp", "a_third_body", "density", "mass", "delta_v"):
        np.testing.assert_allclose(h2[name], h3[name], rtol=1e-14, atol=1e-20, err_msg=name)


def test_any_communication_step_size_keeps_the_accuracy(plant3):
    plant = plant3(J2_DRAG)
    c = plant.read_constants()
    start = plant.outputs()
    # irregular steps, from milliseconds to more than an orbit; internal steps must stop at each point
    steps = [1e-3, 0.5, 7.3, 60.0, 333.3, 1.0, 6000.0, 2.5e-2, 4321.0]
    times, positions = [0.0], [start.r]
    for h in steps:
        out = plant.step(h, [0.0, 0.0, 0.0])
        times.append(out.time)
        positions.append(out.r)
    assert times[-1] == pytest.approx(sum(steps), abs=1e-9)
    model = ref.ReferenceModel(c.mu, c.equatorial_radius, c.j2, c.rotation_rate, ballistic_coefficient=0.022)
    r_ref, _ = ref.propagate(model, start.r, start.v, np.array(times))
    assert np.linalg.norm(np.array(positions) - r_ref, axis=1).max() < 0.01


@pytest.mark.parametrize("step", [60.0, 900.0])
def test_one_day_j2_drag_matches_an_independent_scipy_propagation(plant3, step):
    plant = plant3(J2_DRAG)
    c = plant.read_constants()
    n_steps = int(86400.0 / step)
    history = plant.propagate(n_steps, step)
    ballistic_coefficient = 2.2 * 10.0 / 1000.0  # the FMU defaults: Cd A / m
    model = ref.ReferenceModel(c.mu, c.equatorial_radius, c.j2, c.rotation_rate, ballistic_coefficient)
    r_ref, _ = ref.propagate(model, history["r"][0], history["v"][0], history["time"])
    error = np.linalg.norm(history["r"] - r_ref, axis=1)
    assert error.max() < 0.1


def test_degree_2_potential_matches_an_independent_evaluation_at_the_epoch_rotation(plant3):
    """Checks the Earth rotation angle (IAU 2000 ERA at the epoch plus w t) and the tesseral terms."""
    from fmu.tools.make_gravity_table import GravityField

    # EIGEN-6S degree-2 coefficients as published in its ICGEM .gfc file (fully normalised), typed in here
    # so that the check does not depend on the FMU's generated table nor on the 100 MB data package.
    field = GravityField(
        name="EIGEN-6S",
        mu=3.986004415e14,
        radius=6378136.46,
        degree=2,
        c={(2, 0): -4.8416529982e-4, (2, 1): -2.81659771626e-10, (2, 2): 2.43935822272e-06},
        s={(2, 0): 0.0, (2, 1): 1.44256587723e-09, (2, 2): -1.40028526124e-06},
    )
    epoch_s, t = 123456.0 * 86400.0 / 100.0, 900.0
    plant = plant3(dict(TWO_BODY, gravity_degree=2, gravity_order=2, epoch_jd=_jd(epoch_s), r0=list(R_TEST)))
    plant.step(t, [0.0, 0.0, 0.0])
    r_eci, u_fmu = plant.outputs().r, plant.read("gravity_potential")
    days = epoch_s / 86400.0
    theta = 2 * math.pi * (0.7790572732640 + 1.00273781191135448 * days) + 7.292115e-5 * t
    x, y, z = (
        np.array([[math.cos(theta), math.sin(theta), 0], [-math.sin(theta), math.cos(theta), 0], [0, 0, 1]]) @ r_eci
    )
    rn = math.sqrt(x * x + y * y + z * z)
    sin_phi, lon = z / rn, math.atan2(y, x)
    cos_phi = math.sqrt(1.0 - sin_phi**2)
    legendre = {0: 0.5 * (3 * sin_phi**2 - 1), 1: 3 * sin_phi * cos_phi, 2: 3 * cos_phi**2}
    norm = {0: math.sqrt(5.0), 1: math.sqrt(5.0 / 3.0), 2: math.sqrt(5.0 / 12.0)}
    harmonic = sum(
        norm[m] * legendre[m] * (field.c[(2, m)] * math.cos(m * lon) + field.s[(2, m)] * math.sin(m * lon))
        for m in range(3)
    )
    u_ref = field.mu / rn * (1.0 + (field.radius / rn) ** 2 * harmonic)
    # The C22 part is ~200 m^2/s^2: a rotation-angle error of 1e-8 rad would show as 4e-6 m^2/s^2.
    assert abs(u_fmu - u_ref) < 1e-6


# --- the Sun ephemeris against an independent reference ---------------------------------------------------
@pytest.fixture(scope="module")
def ephemeris_library(tmp_path_factory):
    """fmu/sources/ephemeris.c compiled alone, so its Sun is tested without the integrator in between."""
    import ctypes
    import shutil
    import subprocess

    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler")
    sources = Path(__file__).resolve().parent.parent / "fmu" / "sources"
    library = tmp_path_factory.mktemp("ephemeris") / "ephemeris.so"
    subprocess.run(
        [
            compiler,
            "-O2",
            "-shared",
            "-fPIC",
            "-I",
            str(sources),
            str(sources / "ephemeris.c"),
            "-o",
            str(library),
            "-lm",
        ],
        check=True,
    )
    lib = ctypes.CDLL(str(library))
    lib.sun_position.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double * 3)]
    lib.sun_position.restype = None

    def sun(t_j2000: float) -> np.ndarray:
        out = (ctypes.c_double * 3)()
        lib.sun_position(t_j2000, ctypes.byref(out))
        return np.array(out[:])

    return sun


@pytest.mark.parametrize("jd", [2447892.5, 2453536.5, 2461010.5, 2469885.5, 2480000.5])  # 1990 ... 2077
def test_the_sun_ephemeris_is_within_a_minute_of_arc_of_erfa(ephemeris_library, jd):
    """The geocentric Sun (mean equator and equinox of J2000) against ERFA's epv00 (SOFA; a few km over
    1900-2100), for dates decades apart: within 0.7 arcmin in direction and 2e-4 in distance. Before the
    perihelion's precession was added the error was 4.9 arcmin in 2025 and grew 0.19 arcmin a year."""
    erfa = pytest.importorskip("erfa")
    heliocentric, _ = erfa.epv00(jd, 0.0)  # the Earth about the Sun, au (BCRS, ICRS axes ~ J2000 within 0.02")
    reference = -np.asarray(heliocentric["p"] if heliocentric.dtype.names else heliocentric[0]) * ASTRONOMICAL_UNIT
    ours = ephemeris_library((jd - 2451545.0) * 86400.0)
    angle = math.acos(min(1.0, float(ours @ reference / np.linalg.norm(ours) / np.linalg.norm(reference))))
    print(f"JD {jd}: {math.degrees(angle) * 60:.3f} arcmin")
    assert math.degrees(angle) * 60.0 < 0.7
    assert abs(np.linalg.norm(ours) / np.linalg.norm(reference) - 1.0) < 2e-4
