"""The constant-density polyhedron gravity of the small-body FMU (Werner & Scheeres 1997), tested on the C.

``fmu/smallbody/polyhedron.c`` — the file the SmallBodyTruth FMU compiles — is compiled here into a shared
library and called through ctypes (:mod:`fmu.tools.polyhedron_c`). The harmonic coefficients of
:mod:`fmu.tools.polyhedron` (exact tetrahedron moments) are held against two independent estimates: a
least-squares fit of the C potential on a far sphere, and a Monte Carlo integration that uses only the
C point-in-body test.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.special import lpmv

from fmu.tools import polyhedron as P
from fmu.tools.polyhedron_c import CPolyhedron, compile_library


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    try:
        return compile_library(tmp_path_factory.mktemp("polyhedron"))
    except RuntimeError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def mesh():
    return P.eros_like_mesh()


@pytest.fixture(scope="module")
def constants(mesh):
    return P.body_constants(mesh)


@pytest.fixture(scope="module")
def eros(library, mesh, constants):
    with CPolyhedron(library, mesh.vertices, mesh.faces, constants["g_rho"]) as body:
        yield body


def _degree_bound(x: float, n_min: int) -> float:
    """Bound on |a_n| / (GM/r^2) summed over n >= n_min for a body inside radius R_b, x = R_b/r.

    1/|r - r'| = sum r'^n / r^(n+1) P_n(cos γ) with |P_n| <= 1, |sin γ P_n'(cos γ)| <= n, so the gradient of
    degree n is at most sqrt((n+1)^2 + n^2) <= 2n + 1 times GM r'^n / r^(n+2).
    """
    return sum((2 * n + 1) * x**n for n in range(n_min, n_min + 200))


def _degree2_potential(x: np.ndarray, gm: float, c: dict, radius: float) -> float:
    """GM R^2 / r^5 [C20 (3z^2 - r^2)/2 + 3 C21 xz + 3 S21 yz + 3 C22 (x^2 - y^2) + 6 S22 xy] (unnormalised)."""
    px, py, pz = x
    r2 = px * px + py * py + pz * pz
    poly = (
        c["C20"] * (3 * pz * pz - r2) / 2
        + 3 * c["C21"] * px * pz
        + 3 * c["S21"] * py * pz
        + 3 * c["C22"] * (px * px - py * py)
        + 6 * c["S22"] * px * py
    )
    return gm * radius**2 * poly / r2**2.5


def _gradient(f, x: np.ndarray, h: float) -> np.ndarray:
    out = np.empty(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        out[i] = (f(x + e) - f(x - e)) / (2 * h)
    return out


# --- the mesh ------------------------------------------------------------------------------------------


def test_mesh_is_closed_centred_principal_and_eros_sized(eros, mesh, constants):
    props = P.mass_properties(mesh.vertices, mesh.faces)
    assert len(mesh.faces) <= 3000 and mesh.n_edges == 3 * len(mesh.faces) // 2
    assert eros.volume == pytest.approx(props.volume, rel=1e-12)  # C and Python agree on the same mesh
    assert np.abs(props.centroid).max() < 1e-6  # metres: the centre of mass is the origin
    inertia = P.inertia_tensor(props)
    off_diagonal = inertia - np.diag(np.diag(inertia))
    assert np.abs(off_diagonal).max() < 1e-9 * np.abs(inertia).max()  # principal axes are the frame axes
    assert inertia[0, 0] < inertia[1, 1] < inertia[2, 2]  # z: maximum inertia (the spin axis)
    extent = np.array(constants["extent"]) / 1e3
    assert extent == pytest.approx([34.0, 11.0, 11.0], rel=0.06)
    assert constants["gm"] == P.EROS_GM
    assert constants["g_rho"] * constants["volume"] == pytest.approx(P.EROS_GM, rel=1e-14)
    # an ellipsoid of these extents has less volume than Eros (2503 km^3), hence the higher density
    assert 2670.0 < constants["density"] < 3400.0


def test_open_or_inconsistently_oriented_meshes_are_refused(library, mesh):
    with pytest.raises(ValueError, match="not closed"):
        CPolyhedron(library, mesh.vertices, mesh.faces[1:], 1e-7)
    flipped = mesh.faces.copy()
    flipped[0] = flipped[0][::-1]
    with pytest.raises(ValueError, match="not closed"):
        CPolyhedron(library, mesh.vertices, flipped, 1e-7)


def test_solid_angle_is_four_pi_inside_and_zero_outside(eros):
    for inside in ([0.0, 0.0, 0.0], [12e3, 1e3, 0.5e3], [-10e3, 0.0, -1e3]):
        assert eros.solid_angle(inside) == pytest.approx(4 * math.pi, abs=1e-9)
        assert eros.contains(inside)
    for outside in ([0.0, 9e3, 0.0], [25e3, 0.0, 0.0], [0.0, 0.0, -8e3], [3e5, -2e5, 1e5]):
        assert abs(eros.solid_angle(outside)) < 1e-9
        assert not eros.contains(outside)


def test_ray_casting_and_surface_distance(eros, mesh):
    start = np.array([40e3, 1e3, 0.5e3])
    assert eros.ray_hits(start, [-1.0, 0.0, 0.0])  # looking back at the body
    assert not eros.ray_hits(start, [1.0, 0.0, 0.0])
    assert not eros.ray_hits(start, [0.0, 1.0, 0.0])
    nearest_vertex = np.linalg.norm(mesh.vertices - start, axis=1).min()
    edges = np.linalg.norm(mesh.vertices[mesh.faces] - mesh.vertices[np.roll(mesh.faces, 1, axis=1)], axis=2)
    distance = eros.surface_distance(start)
    assert nearest_vertex - edges.max() <= distance <= nearest_vertex


# --- the gravity field --------------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [300e3, 2000e3])
def test_far_field_is_the_point_mass_plus_the_quadrupole(eros, mesh, constants, radius):
    gm, coeffs = constants["gm"], P.harmonic_coefficients(mesh.vertices, mesh.faces)
    x_ratio = constants["bounding_radius"] / radius
    for direction in ([1.0, 0.0, 0.0], [0.2, -0.7, 0.5], [0.0, 0.3, -1.0]):
        x = radius * np.asarray(direction) / np.linalg.norm(direction)
        a = eros.gravity(x)[0]
        a_pm = -gm * x / radius**3
        a_2 = _gradient(lambda p: _degree2_potential(p, gm, coeffs, P.EROS_REFERENCE_RADIUS), x, 1e-4 * radius)
        scale = gm / radius**2
        higher = _degree_bound(x_ratio, 3) * scale
        # GM/r^2 up to the quadrupole (relative size |a_2|/|a_pm| ~ (R/r)^2) and a bounded rest
        assert np.linalg.norm(a - a_pm) <= np.linalg.norm(a_2) + higher
        assert np.linalg.norm(a - a_pm - a_2) <= higher, (np.linalg.norm(a - a_pm - a_2) / scale, higher / scale)
        assert eros.potential(x) == pytest.approx(gm / radius, rel=3 * x_ratio**2)


def _fd_laplacian(body: CPolyhedron, x: np.ndarray, h: float) -> float:
    u0 = body.potential(x)
    total = 0.0
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        total += body.potential(x + e) + body.potential(x - e) - 2.0 * u0
    return total / h**2


@pytest.mark.parametrize(
    ("point", "inside"),
    [
        ([25e3, 3e3, 2e3], False),  # 6 km beyond the tip of the long axis
        ([0.0, 12e3, 0.0], False),
        ([0.0, 0.0, 10e3], False),
        ([0.0, 0.0, 0.0], True),
        ([8e3, 1e3, 0.0], True),
    ],
)
def test_laplacian_is_zero_outside_and_minus_four_pi_g_rho_inside(eros, constants, point, inside):
    """FD Laplacian with h = 50 m, at least 2 km from the surface.

    Truncation: h^2/12 sum_i d^4U/dx_i^4; near a face or edge at distance d that is ~ G rho h^2/d^2 times a
    constant of order 10, i.e. < 1e-4 of 4 pi G rho here; round-off ~ 1e-14 U / h^2 < 1e-10 of it. The
    tolerance 1e-3 * 4 pi G rho leaves a margin of 10, and is far below the jump of 4 pi G rho.
    """
    scale = 4.0 * math.pi * constants["g_rho"]
    x = np.asarray(point)
    expected = -scale if inside else 0.0
    assert eros.contains(x) == inside
    assert abs(_fd_laplacian(eros, x, 50.0) - expected) < 1e-3 * scale
    assert eros.gravity(x)[2] == pytest.approx(expected, abs=1e-12 * scale)  # -G rho sum omega_f


@pytest.mark.parametrize(
    "point", [[40e3, 1e3, 2e3], [0.0, 9e3, 3e3], [-21e3, -2e3, 1e3], [5e3, 1e3, 1e3], [2e5, 0, 1e5]]
)
def test_acceleration_is_the_gradient_of_the_potential(eros, point):
    """Central differences, h = 1 m: truncation h^2/6 |d^3U| ~ 1e-9 |a| at >= 2 km from the surface;
    round-off ~ 1e-14 U / h ~ 1e-9 |a|. Tolerance 1e-6 |a|."""
    x = np.asarray(point, float)
    a = eros.gravity(x)[0]
    numeric = _gradient(eros.potential, x, 1.0)
    assert np.linalg.norm(numeric - a) < 1e-6 * np.linalg.norm(a)


@pytest.mark.parametrize("subdivision", [10, 20])
def test_a_sphere_mesh_reproduces_a_point_mass(library, subdivision):
    """A geodesic sphere of radius R: outside, the field of the mesh's own mass up to its degree-6 harmonics
    (icosahedral symmetry cancels degrees 1...5); against a true sphere, off by the mesh's volume deficit
    only, which shrinks like 1/n^2. Inside, -4/3 pi G rho x to the same order."""
    sphere = P.geodesic_sphere(subdivision)
    radius, g_rho = 10e3, 1e-7
    with CPolyhedron(library, sphere.vertices * radius, sphere.faces, g_rho) as body:
        gm_mesh = g_rho * body.volume
        gm_sphere = g_rho * 4.0 / 3.0 * math.pi * radius**3
        deficit = 1.0 - gm_mesh / gm_sphere
        assert 0.0 < deficit < 0.6 / subdivision**2  # discretisation error of the inscribed mesh
        direction = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        for r in (1.5 * radius, 2.0 * radius, 5.0 * radius):
            a = body.gravity(r * direction)[0]
            expected = -gm_mesh / r**2 * direction
            degree6 = _degree_bound(1.0 / (r / radius), 6) * deficit  # degree >= 6 scaled by the mesh error
            assert np.linalg.norm(a - expected) <= degree6 * gm_mesh / r**2
            assert np.linalg.norm(a) * r**2 / gm_sphere == pytest.approx(1.0 - deficit, abs=0.01 * deficit)
        x = 0.5 * radius * np.array([0.6, 0.0, 0.8])
        a_inside = body.gravity(x)[0]
        assert np.linalg.norm(a_inside + 4.0 / 3.0 * math.pi * g_rho * x) < 2 * deficit * np.linalg.norm(a_inside)


# --- harmonic coefficients of the mesh -----------------------------------------------------------------


def _fibonacci_sphere(n: int, radius: float) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    lon = math.pi * (1.0 + math.sqrt(5.0)) * i
    rho = np.sqrt(1.0 - z * z)
    return radius * np.column_stack([rho * np.cos(lon), rho * np.sin(lon), z])


def test_harmonics_equal_a_least_squares_fit_of_the_far_potential(eros, mesh, constants):
    """Fit U r / GM on a sphere of radius 60 km with all harmonics to degree L = 14.

    The unmodelled degrees n > L are bounded by x^n (x = R_b / 60 km ≈ 0.30), i.e. < x^15 / (1 - x) of
    GM/r in total; their worst possible leak into one coefficient of degree n is that divided by the basis
    function's size (R/r)^n: about 2e-7 for degree 2, 1e-6 for degree 3 and 3.5e-6 for degree 4 (1 % of C44,
    1e-4 of C40). Measured (printed with -s): |fit - theory| 1e-13 ... 6e-10 over degrees 2-4; C40, C42, C44
    2e-11, 4e-11, 8e-14.
    """
    shell, degree, radius = 60e3, 14, P.EROS_REFERENCE_RADIUS
    points = _fibonacci_sphere(3000, shell)
    potential = np.array([eros.potential(p) for p in points])
    sin_lat = points[:, 2] / shell
    lon = np.arctan2(points[:, 1], points[:, 0])
    columns, names = [], []
    for n in range(degree + 1):
        for m in range(n + 1):
            pnm = lpmv(m, n, sin_lat) * (-1) ** m * (radius / shell) ** n  # remove the Condon-Shortley phase
            columns.append(pnm * np.cos(m * lon))
            names.append(f"C{n}{m}")
            if m:
                columns.append(pnm * np.sin(m * lon))
                names.append(f"S{n}{m}")
    solution = np.linalg.lstsq(np.column_stack(columns), potential * shell / constants["gm"], rcond=None)[0]
    fit = dict(zip(names, solution, strict=True))
    theory = P.harmonic_coefficients(mesh.vertices, mesh.faces, radius)
    x = constants["bounding_radius"] / shell
    leak = x ** (degree + 1) / (1.0 - x)
    assert fit["C00"] == pytest.approx(1.0, abs=leak)
    names = ["C20", "C21", "S21", "C22", "S22", "C30", "C31", "S31", "C32", "S32", "C33", "S33"]
    names += ["C40", "C41", "S41", "C42", "S42", "C43", "S43", "C44", "S44"]
    for name in names:
        n = int(name[1])
        print(f"{name}: theory {theory[name]:+.6e}, fit - theory {fit[name] - theory[name]:+.1e}")
        assert abs(fit[name] - theory[name]) < leak / (radius / shell) ** n, name
    assert theory["C20"] < -0.05 and theory["C22"] > 0.02  # an elongated body: large, non-trivial values
    assert theory["C40"] > 0.02 and theory["C42"] < -1e-3 and theory["C44"] > 1e-4  # and its degree 4
    for name in ("C21", "S21", "S22", "C10", "C11", "S11"):  # principal axes and centre of mass
        assert abs(theory[name]) < 1e-12


@pytest.mark.slow
def test_harmonics_equal_a_monte_carlo_integration(eros, mesh):
    """Uniform points in the bounding box, kept by the C point-in-body test (solid angle), then the sample
    means of the degree-2 and degree-4 solid harmonics. Tolerance: 5 standard errors of each sample mean (the
    ratio estimator's error, from the samples themselves); with 40,000 points one standard error is 0.9 % of
    C20 and 1.5 % of C40, C42, C44 (measured: all within 0.9 of them)."""
    rng = np.random.default_rng(20240601)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    points = lo + (hi - lo) * rng.random((40_000, 3))
    inside = points[np.array([eros.contains(p) for p in points])]
    x, y, z = inside.T / P.EROS_REFERENCE_RADIUS
    theory = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    box_volume = float(np.prod(hi - lo))
    volume = box_volume * len(inside) / len(points)
    volume_error = box_volume * math.sqrt(len(inside) * (1 - len(inside) / len(points))) / len(points)
    assert abs(volume - P.mass_properties(mesh.vertices, mesh.faces).volume) < 5 * volume_error
    x2, y2, z2 = x * x, y * y, z * z
    samples = {
        "C20": z2 - 0.5 * (x2 + y2),
        "C22": 0.25 * (x2 - y2),
        # r^4 P4m(sin phi) cos m lambda (2 - delta_m0) (4-m)!/(4+m)!, written independently of the module
        "C40": (35 * z2 * z2 - 30 * z2 * (x2 + y2 + z2) + 3 * (x2 + y2 + z2) ** 2) / 8,
        "C42": 7.5 * (7 * z2 - (x2 + y2 + z2)) * (x2 - y2) / 180,
        "C44": 105 * (x2 * x2 - 6 * x2 * y2 + y2 * y2) / 20160,
    }
    for name, sample in samples.items():
        error = sample.std(ddof=1) / math.sqrt(len(sample))
        print(f"{name}: Monte Carlo {sample.mean():+.4e} +- {error:.1e}, theory {theory[name]:+.4e}")
        assert abs(sample.mean() - theory[name]) < 5 * error, (name, sample.mean(), theory[name], error)


def test_degree_4_leaves_degrees_2_3_unchanged_and_the_general_moments_reproduce_them(mesh):
    """The degree-4 extension adds keys only; the multinomial moments of :func:`P.monomial_moments` give the
    closed-form second and third moments of :func:`P.mass_properties` to rounding (measured 1.5e-16 of V R^n)."""
    four = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    three = P.harmonic_coefficients(mesh.vertices, mesh.faces, degree=3)
    assert {k: four[k] for k in three} == three  # bit-identical
    assert set(four) - set(three) == {"C40", "C41", "S41", "C42", "S42", "C43", "S43", "C44", "S44", "J4"}
    props = P.mass_properties(mesh.vertices, mesh.faces)
    exponents = [(a, b, c) for a in range(4) for b in range(4) for c in range(4) if a + b + c <= 3]
    moments = P.monomial_moments(mesh.vertices, mesh.faces, exponents)
    for e, value in moments.items():
        axes = tuple(q for q in range(3) for _ in range(e[q]))
        tensor = {0: 1.0, 1: props.centroid, 2: props.second_moments, 3: props.third_moments}[len(axes)]
        expected = props.volume * (tensor[axes] if axes else 1.0)
        assert abs(value - expected) < 1e-15 * props.volume * P.EROS_REFERENCE_RADIUS ** len(axes), e
    with pytest.raises(ValueError, match="degree"):
        P.harmonic_coefficients(mesh.vertices, mesh.faces, degree=5)


def _ellipsoid_coefficients(a: float, b: float, c: float, radius: float) -> dict[str, float]:
    """The homogeneous triaxial ellipsoid (semi-axes a, b, c along x, y, z), unnormalised: from the unit-ball
    averages <X^4> = 3/35, <X^2 Y^2> = 1/35, <X^2> = 1/5 scaled by the semi-axes (cf. Balmino 1994)."""
    a2, b2, c2 = a * a, b * b, c * c
    return {
        "C20": (2 * c2 - a2 - b2) / (10 * radius**2),
        "C22": (a2 - b2) / (20 * radius**2),
        "C40": 3
        * (3 * a2 * a2 + 3 * b2 * b2 + 8 * c2 * c2 + 2 * a2 * b2 - 8 * a2 * c2 - 8 * b2 * c2)
        / (280 * radius**4),
        "C42": (a2 - b2) * (2 * c2 - a2 - b2) / (280 * radius**4),
        "C44": (a2 - b2) ** 2 / (2240 * radius**4),
    }


def test_an_ellipsoid_mesh_converges_to_the_closed_form_degree_4():
    """A geodesic sphere (n = 10, 20, 40) stretched onto the 17 x 5.6 x 5.4 km ellipsoid (vertices on it).

    Icosahedral symmetry has no invariant harmonic below degree 6, so the unit mesh's moment tensors of degree
    2 and 4 are isotropic: the stretched mesh's C2m, C4m are *exactly* the ellipsoid's times one factor per
    degree, <r^n>_mesh / <r^n>_ball of the unit mesh (checked to 1e-13). That factor is the discretisation:
    1 - 0.74 %, 0.18 %, 0.046 % for degree 4, falling like 1/n^2 (error ratio 3.98, 4.00 per halving of the
    edge); every other coefficient up to degree 4 vanishes by the mesh's reflection symmetry."""
    radius = P.EROS_REFERENCE_RADIUS
    exact = _ellipsoid_coefficients(*P.EROS_SEMI_AXES, radius)
    errors = []
    for n in (10, 20, 40):
        sphere = P.geodesic_sphere(n)
        unit = P.monomial_moments(sphere.vertices, sphere.faces, [(0, 0, 0), (2, 0, 0), (4, 0, 0)])
        # isotropic: <X^2> = <r^2>/3 and <X^4> = <r^4>/5 (3/5 and 3/7 for the ball)
        kappa = {2: unit[2, 0, 0] / unit[0, 0, 0] / (1 / 5), 4: unit[4, 0, 0] / unit[0, 0, 0] / (3 / 35)}
        coeffs = P.harmonic_coefficients(sphere.vertices * np.asarray(P.EROS_SEMI_AXES), sphere.faces, radius)
        for name, value in exact.items():
            assert coeffs[name] == pytest.approx(kappa[int(name[1])] * value, rel=1e-13), (n, name)
        for name in ("C21", "S21", "S22", "C30", "C31", "S31", "C32", "S32", "C33", "S33"):
            assert abs(coeffs[name]) < 1e-15, (n, name)
        for name in ("C41", "S41", "S42", "C43", "S43", "S44"):
            assert abs(coeffs[name]) < 1e-15 * exact["C40"], (n, name)
        errors.append(max(abs(coeffs[k] / exact[k] - 1.0) for k in ("C40", "C42", "C44")))
        print(f"n = {n}: degree-4 relative error {errors[-1]:.2e}")
    assert errors[0] < 1e-2
    for coarse, fine in itertools.pairwise(errors):
        assert 3.8 < coarse / fine < 4.2  # second order in the edge length


def test_the_learned_degree_4_is_the_theory_within_the_aliasing(mesh):
    """The degree-4 coefficients learned by the noise-free fits of the identification benchmark
    (``python -m benchmarks.small_body_identification``, library 2 + C40, C42, C44 on the FMU's truth gravity;
    unnormalised with R = 16 km, as the library's ``gravity_field`` reads them) against the mesh's. Not a
    tight check: the degrees >= 5 the library lacks alias into them. Measured at 35, 40, 50 km: C40 -0.9 %,
    -3.2 %, +0.2 %; C42 -2.0 %, -1.9 %, -0.9 % (in magnitude); C44 -2.4 %, -0.9 %, +0.5 %."""
    theory = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    learned = {  # r: (C40, C42, C44), docs/small_body.md
        35e3: (3.415e-2, -3.753e-3, 4.676e-4),
        40e3: (3.333e-2, -3.755e-3, 4.746e-4),
        50e3: (3.453e-2, -3.796e-3, 4.815e-4),
    }
    for radius, values in learned.items():
        for name, value in zip(("C40", "C42", "C44"), values, strict=True):
            difference = value / theory[name] - 1.0
            print(f"{radius / 1e3:.0f} km {name}: learned {value:+.3e}, theory {theory[name]:+.4e}, {difference:+.1%}")
            assert abs(difference) < 0.05, (radius, name)
