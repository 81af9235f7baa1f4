"""The rotating-body candidate library and the library's time seam.

The harmonic fields are held against an independent evaluation of the body-fixed potential (spherical
coordinates and scipy's Legendre functions, the Condon-Shortley phase removed to match the geodesy
convention of ``fmu.tools.polyhedron``) differentiated numerically; the theory coefficients against the
FMU's own degree-2 model and, far away, the polyhedron; the Sun line against the FMU's Sun direction.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.special import lpmv

from controllers.identification.sindy import BatchSindy
from controllers.kernel.library import SindyModel, SpacecraftProperties, TimeRequiredError, default_library
from controllers.kernel.small_body_library import (
    SMALL_BODY_TERM_NAMES,
    SunLine,
    gravity_field,
    small_body_library,
    small_body_terms,
)
from controllers.kernel.units import EARTH
from cosim.world.plant import FmuPlant
from cosim.world.small_body import mesh_constants, plant_constants, plant_sun_line
from fmu.tools import polyhedron as P
from fmu.tools.polyhedron_c import CPolyhedron, compile_library

QUIET = {"enable_srp": False, "enable_third_body": False}
HARMONICS = {"c20": (2, 0), "c22": (2, 2), "c30": (3, 0), "c40": (4, 0), "c42": (4, 2), "c44": (4, 4)}
THETA0 = 0.7


@pytest.fixture(scope="module")
def mesh():
    return P.eros_like_mesh()


@pytest.fixture(scope="module")
def body(mesh):
    return mesh_constants(mesh, rotation_angle0=THETA0)


@pytest.fixture(scope="module")
def library(body):
    sun = SunLine.through((1.0, 0.0, 0.0), (math.cos(0.3), 0.2 * math.sin(0.3), math.sqrt(0.96) * math.sin(0.3)), 1e6)
    return small_body_library(body, sun=sun)


def legendre(n: int, m: int, s):
    """Unnormalised P_nm without the Condon-Shortley phase (scipy's lpmv has it: (-1)^m)."""
    return (-1.0) ** m * lpmv(m, n, s)


def test_legendre_convention_is_that_of_the_mesh_coefficients():
    # polyhedron.harmonic_coefficients: C22 = (<x^2> - <y^2>)/(4 R^2) <=> P22 = 3 cos^2 phi;
    # C21 = <xz>/R^2 <=> P21 = 3 sin phi cos phi (no Condon-Shortley sign)
    s = np.linspace(-0.9, 0.9, 7)
    c = np.sqrt(1 - s * s)
    np.testing.assert_allclose(legendre(2, 2, s), 3 * c * c, rtol=1e-14)
    np.testing.assert_allclose(legendre(2, 1, s), 3 * s * c, rtol=1e-14)
    np.testing.assert_allclose(legendre(4, 4, s), 105 * c**4, rtol=1e-14)
    np.testing.assert_allclose(legendre(3, 0, s), 0.5 * (5 * s**3 - 3 * s), rtol=1e-14, atol=1e-15)


def _potential(n: int, m: int, r_n: np.ndarray, theta: float) -> float:
    """V_nm = P_nm(sin phi_B) cos(m lambda_B) / r^(n+1), canonical (R = 1 DU), at r_N with r_B = R_z(-theta) r_N."""
    c, s = math.cos(theta), math.sin(theta)
    xb, yb, z = c * r_n[0] + s * r_n[1], -s * r_n[0] + c * r_n[1], r_n[2]
    r = math.sqrt(xb * xb + yb * yb + z * z)
    return float(legendre(n, m, z / r)) * math.cos(m * math.atan2(yb, xb)) / r ** (n + 1)


def _gradient4(f, x: np.ndarray, h: float) -> np.ndarray:
    """Fourth-order central differences (truncation ~h^4)."""
    out = np.empty(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        out[i] = (-f(x + 2 * e) + 8 * f(x + e) - 8 * f(x - e) + f(x - 2 * e)) / (12 * h)
    return out


def _points(n: int, radius_range: tuple[float, float], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * rng.uniform(*radius_range, size=(n, 1))


@pytest.mark.parametrize("name", list(HARMONICS))
def test_harmonic_fields_are_gradients_of_the_body_fixed_potential(library, name):
    n, m = HARMONICS[name]
    k = library.index(name)
    pts = _points(12, (1.5, 6.0), seed=n * 10 + m)  # 24 ... 96 km
    times = np.linspace(0.0, 9.0, len(pts))  # canonical: 0 ... 7.6 h, more than one body rotation
    fields = library.evaluate(np.hstack([pts, np.zeros_like(pts)]), times)[:, k, :]
    ctx = library.context
    for p, t, f in zip(pts, times, fields, strict=True):
        theta = ctx.rotation_angle0 + ctx.rotation_rate * t
        # h = 2.5e-4 r: the 4th-order truncation is 1e-12 here (measured: it falls 16x per halving of h)
        fd = _gradient4(lambda q, nn=n, mm=m, th=theta: _potential(nn, mm, q, th), p, 2.5e-4 * np.linalg.norm(p))
        np.testing.assert_allclose(f, fd, rtol=0, atol=1e-10 * np.linalg.norm(fd))


def test_numpy_math_and_casadi_evaluations_agree(library):
    pts = _points(8, (1.5, 4.0), seed=3)
    states = np.hstack([pts, 0.3 * _points(8, (0.5, 1.0), seed=4)])
    times = np.linspace(-3.0, 40.0, 8)
    fields = library.evaluate(states, times)
    xi = np.linspace(-1.0, 1.0, library.n_coefficients)
    x_sym, t_sym = ca.SX.sym("x", 6), ca.SX.sym("t")
    fields_fn = ca.Function("f", [x_sym, t_sym], [library.casadi_fields(x_sym, t_sym)])
    accel_fn = library.casadi_function()
    assert accel_fn.name_in() == ["x", "xi", "t"]
    for x, t, f in zip(states, times, fields, strict=True):
        scalar = np.array(
            [term.field(*x, library.context, math, *((t,) if term.needs_time else ())) for term in library.terms]
        )
        np.testing.assert_allclose(scalar, f, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(np.array(fields_fn(x, t)).T, f, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(
            np.array(accel_fn(x, xi, t)).ravel(), library.acceleration(x[None], xi, t)[0], rtol=1e-13, atol=1e-16
        )


def test_theory_equals_the_direct_degree2_potential_to_1e_10(body):
    """a = grad U, U = mu/r [1 + (R/r)^2 (C20 P20 + C22 P22 cos 2 lambda)] in SI, 24 ... 80 km, several epochs."""
    lib = small_body_library(body, terms=small_body_terms(["gravity", "c20", "c22"]))
    model = SindyModel(lib, lib.theoretical_coefficients(body))
    pts = _points(10, (24e3, 80e3), seed=7)
    times = np.linspace(0.0, 30000.0, len(pts))
    predicted = model.predict_si(np.hstack([pts, np.zeros_like(pts)]), times)
    mu, R = body.mu, body.equatorial_radius
    for p, t, a in zip(pts, times, predicted, strict=True):
        theta = body.rotation_angle0 + body.rotation_rate * t

        def u(q, th=theta):
            r = np.linalg.norm(q)
            degree2 = body.c20 * _potential(2, 0, q / R, th) + body.c22 * _potential(2, 2, q / R, th)
            return mu / r + mu / R * degree2  # V_2m(q/R) = P_2m cos / (r/R)^3

        fd = _gradient4(u, p, 1e-3 * np.linalg.norm(p))
        np.testing.assert_allclose(a, fd, rtol=0, atol=1e-10 * np.linalg.norm(fd))


def test_theory_equals_the_fmu_degree2_model_and_sindy_recovers_it(smallbody_fmu3, mesh):
    params = {**QUIET, "gravity_model": 2, "rotation_angle0": THETA0, "r0": [38e3, 9e3, 12e3], "v0": [-0.4, 2.6, 1.9]}
    with FmuPlant(smallbody_fmu3, params) as plant:
        body = plant_constants(plant)
        out = plant.propagate(60, 300.0)
    assert body.rotation_angle0 == pytest.approx(THETA0, abs=1e-15)
    exact = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    assert (body.c20, body.c22, body.c30) == pytest.approx((exact["C20"], exact["C22"], exact["C30"]), rel=1e-14)
    states, times = np.hstack([out["r"], out["v"]]), out["time"]
    degree2 = small_body_library(body, terms=small_body_terms(["gravity", "c20", "c22"]))
    predicted = SindyModel(degree2, degree2.theoretical_coefficients(body)).predict_si(states, times)
    np.testing.assert_allclose(predicted, out["a_gravity"], rtol=0, atol=1e-12 * np.abs(out["a_gravity"]).max())
    lib = small_body_library(body, terms=small_body_terms(["gravity", "c20", "c22", "c30"]))
    fitted = BatchSindy(lib, threshold=0.0).fit(states, out["a_gravity"], times_si=times).model_
    got = gravity_field(fitted)
    assert got["mu"] == pytest.approx(body.mu, rel=1e-12)
    assert (got["C20"], got["C22"]) == pytest.approx((body.c20, body.c22), rel=1e-10)
    assert abs(got["C30"]) < 1e-10 * abs(exact["C30"]) + 1e-14  # the FMU's model has no degree 3
    text = fitted.equations()
    assert "f_C22(t)" in text and "r/|r|^3" in text


@pytest.fixture(scope="module")
def polyhedron(tmp_path_factory, mesh):
    try:
        library = compile_library(tmp_path_factory.mktemp("polyhedron"))
    except RuntimeError as exc:
        pytest.skip(str(exc))
    with CPolyhedron(library, mesh.vertices, mesh.faces, P.body_constants(mesh)["g_rho"]) as body:
        yield body


@pytest.mark.parametrize("radius", [50e3, 100e3])
def test_far_from_the_body_the_theory_matches_the_polyhedron_to_the_neglected_degrees(polyhedron, mesh, radius):
    """Degree 2 (and 3) with the mesh's coefficients against the polyhedron, on a sphere of `radius`.

    The residual must lie below the bound on the unmodelled degrees, sum_{n >= n0} (2n+1) (R_b/r)^n GM/r^2
    (R_b the bounding radius; see tests/test_polyhedron.py).
    Measured (max over 40 directions, printed with -s): degree 2 leaves 4.2e-3 GM/r^2 at 50 km and 3.0e-4 at
    100 km (the bound: 0.57 and 0.051); C30 takes away only 1e-5 of it: the rest is degree 4 (next test)."""
    body = mesh_constants(mesh, rotation_angle0=0.0)
    pts = _points(40, (radius, radius), seed=11)
    truth = np.array([polyhedron.gravity(p)[0] for p in pts])
    gm_r2 = body.mu / radius**2
    x = P.body_constants(mesh)["bounding_radius"] / radius
    for names, first_missing in ((("gravity", "c20", "c22"), 3), (("gravity", "c20", "c22", "c30"), 3)):
        lib = small_body_library(body, terms=small_body_terms(names))
        model = SindyModel(lib, lib.theoretical_coefficients(body))
        a = model.predict_si(np.hstack([pts, np.zeros_like(pts)]), np.zeros(len(pts)))
        residual = np.linalg.norm(a - truth, axis=1).max() / gm_r2
        bound = sum((2 * n + 1) * x**n for n in range(first_missing, first_missing + 200))
        print(
            f"r = {radius / 1e3:.0f} km, {'+'.join(names)}: max |a - a_poly| = {residual:.2e} GM/r^2 "
            f"(bound {bound:.2e})"
        )
        assert residual < bound


def test_the_residual_beyond_degree_2_falls_like_degree_4(polyhedron, mesh):
    """At 50 ... 200 km the polyhedron's departure from the degree-2 theory is dominated by degree 4 (the
    elongated body's C40, C42, C44), not degree 3: it falls like r^-6 (acceleration of degree n ~ r^-(n+2))."""
    body = mesh_constants(mesh)
    lib = small_body_library(body, terms=small_body_terms(["gravity", "c20", "c22"]))
    model = SindyModel(lib, lib.theoretical_coefficients(body))
    rms = {}
    for radius in (100e3, 200e3):
        pts = _points(200, (radius, radius), seed=5)
        a = model.predict_si(np.hstack([pts, np.zeros_like(pts)]), np.zeros(len(pts)))
        truth = np.array([polyhedron.gravity(p)[0] for p in pts])
        rms[radius] = math.sqrt(np.mean(np.sum((a - truth) ** 2, axis=1)))
    slope = math.log(rms[100e3] / rms[200e3]) / math.log(2.0)
    assert 5.3 < slope < 6.2  # degree 3 alone would give 5, degree 4 alone 6


@pytest.mark.parametrize(
    "call",
    [
        lambda lib, x: lib.evaluate(x),
        lambda lib, x: lib.regression_matrix(x),
        lambda lib, x: lib.acceleration(x, np.ones(lib.n_coefficients)),
        lambda lib, x: lib.casadi_acceleration(ca.SX.sym("x", 6), ca.SX.sym("xi", lib.n_coefficients)),
        lambda lib, x: lib.casadi_fields(ca.SX.sym("x", 6)),
        lambda lib, x: SindyModel(lib, np.ones(lib.n_coefficients)).predict_si(x * 16e3),
        lambda lib, x: BatchSindy(lib, threshold=0.0).fit(x * 16e3, np.ones((len(x), 3))),
    ],
    ids=["evaluate", "regression_matrix", "acceleration", "casadi_acceleration", "casadi_fields", "predict", "fit"],
)
def test_a_time_dependent_library_without_time_raises_naming_the_term(body, call):
    lib = small_body_library(body, terms=small_body_terms(["gravity", "c20", "c22"]))
    x = np.hstack([_points(4, (2.0, 3.0), seed=1), np.zeros((4, 3))])
    with pytest.raises(TimeRequiredError, match=r"'c22' needs the body's rotation angle theta\(t\)"):
        call(lib, x)


def test_zonal_terms_need_no_time_and_the_srp_term_needs_the_sun(body):
    zonal = small_body_library(body, terms=small_body_terms(["gravity", "c20", "c30", "c40"]))
    assert not zonal.time_dependent
    x = np.hstack([_points(3, (2.0, 3.0), seed=2), np.zeros((3, 3))])
    assert np.array_equal(zonal.evaluate(x), zonal.evaluate(x, np.array([0.0, 5.0, 9.0])))
    assert zonal.casadi_function().n_in() == 2
    with pytest.raises(ValueError, match="srp term needs the Sun line"):
        small_body_library(body)
    with pytest.raises(KeyError, match="c21"):
        small_body_terms(["gravity", "c21"])
    with pytest.raises(TypeError, match="need SmallBodyConstants, got PlanetConstants"):
        zonal.theoretical_coefficients(EARTH)
    assert SMALL_BODY_TERM_NAMES == ("gravity", "c20", "c22", "c30", "c40", "c42", "c44", "srp", "dummy")


def test_the_earth_library_ignores_the_time_seam():
    lib = default_library(EARTH.equatorial_radius + 250e3, 40e3)
    assert not lib.time_dependent
    x = np.hstack([_points(5, (1.02, 1.1), seed=9), 0.9 * _points(5, (0.95, 1.0), seed=10)])
    assert np.array_equal(lib.evaluate(x), lib.evaluate(x, np.arange(5.0)))
    assert np.array_equal(lib.regression_matrix(x), lib.regression_matrix(x, 3.0))
    fn = lib.casadi_function()
    assert fn.name_in() == ["x", "xi"]
    xi = lib.theoretical_coefficients()
    np.testing.assert_array_equal(np.array(fn(x[0], xi)).ravel(), np.array(lib.casadi_function()(x[0], xi)).ravel())


def test_sun_line_and_srp_term_follow_the_fmu(smallbody_fmu3, mesh):
    """The uniform rotation through the FMU's Sun direction now and in 20 days predicts it at 7 days, and the
    srp term with its theory coefficient is the FMU's SRP in sunlight."""
    params = {"enable_third_body": False, "gravity_model": 0, "r0": [0.0, 0.0, 60e3], "v0": [0.0, 0.0, 0.0]}
    with FmuPlant(smallbody_fmu3, params) as plant:  # above the pole: always lit; a radial fall, fine for days
        body = plant_constants(plant)
        s_start = plant.read("sun_direction")
        first = plant.step(600.0)
        s_first = plant.read("sun_direction")
    with FmuPlant(smallbody_fmu3, {**params, "r0": [0.0, 0.0, 1e9]}) as far:  # no impact over 20 days
        far.propagate(24 * 7, 3600.0)
        s_week = far.read("sun_direction")
        far.propagate(24 * 13, 3600.0)
        s_end = far.read("sun_direction")
    line = plant_sun_line(np.array([s_start, s_end]), np.array([0.0, 20 * 86400.0]))
    assert line.rate == pytest.approx(math.sqrt(1.32712440018e20 / (1.458 * 1.495978707e11) ** 3), rel=1e-9)  # n
    np.testing.assert_allclose(line.direction(7 * 86400.0), s_week, rtol=0, atol=1e-12)
    np.testing.assert_allclose(line.direction(600.0), s_first, rtol=0, atol=1e-12)
    lib = small_body_library(body, sun=line, terms=small_body_terms(["srp"]))
    craft = SpacecraftProperties(srp_area_to_mass=1.3 * 10.0 / 1000.0)  # the FMU's default Cr, A, m
    model = SindyModel(lib, lib.theoretical_coefficients(body, craft))
    a = model.predict_si(np.hstack([first.r, first.v])[None], 600.0)[0]
    np.testing.assert_allclose(a, first.a_srp, rtol=1e-6)  # body-Sun vs spacecraft-Sun distance: 60 km / 2.2e8 km
