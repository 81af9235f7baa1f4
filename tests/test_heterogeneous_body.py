"""The heterogeneous small body (SmallBodyLobeTruth): the Eros-like shape plus a denser lobe inside it.

Each homogeneous part (the shape at the base density, the lobe at the density excess) is held against
``polyhedral-gravity`` 3.3.1 (Tsoulis's line-integral method, another implementation than the project's
Werner-Scheeres one) from near the surface to 100 km; the FMU is held against the sum of the two parts; the
composite's frame (centre of mass, principal axes) and its harmonics against a far-field fit of its own
potential.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import lpmv

from fmu.tools import polyhedron as P
from fmu.tools.polyhedron_c import CPolyhedron, compile_library

pg = pytest.importorskip("polyhedral_gravity", reason="the independent polyhedron (test extra polyhedral-gravity)")

G_POLYHEDRAL_GRAVITY = 6.67430e-11  # the library's G (CODATA 2018), the project's too


@pytest.fixture(scope="module")
def body():
    return P.lobed_body()


@pytest.fixture(scope="module")
def constants(body):
    return P.composite_constants(body)


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    try:
        return compile_library(tmp_path_factory.mktemp("polyhedron"))
    except RuntimeError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def parts(library, body, constants):
    """The two homogeneous parts in the C module: the shape at G rho, the lobe at G rho contrast."""
    with (
        CPolyhedron(library, body.shape.vertices, body.shape.faces, constants["g_rho"]) as shape,
        CPolyhedron(library, body.region.vertices, body.region.faces, constants["g_rho_region"]) as lobe,
    ):
        yield shape, lobe


def _exterior_points(mesh: P.Mesh) -> np.ndarray:
    """Points from ~1 % of the radius above surface vertices out to 100 km (the mesh is star-shaped, so a vertex
    pushed out radially is outside), 160 of them."""
    rng = np.random.default_rng(11)
    vertices = mesh.vertices[rng.choice(len(mesh.vertices), 40, replace=False)]
    out = []
    for factor in (1.01, 1.1, 1.6):
        out.append(vertices * factor)
    directions = vertices / np.linalg.norm(vertices, axis=1)[:, None]
    out.append(directions * rng.uniform(30e3, 100e3, (40, 1)))
    return np.vstack(out)


def test_the_lobe_is_inside_and_the_composite_is_centred_and_principal(body, parts, constants):
    shape, _ = parts
    # every vertex and face centre of the lobe is inside the shape, at least 400 m below its surface
    tri = body.region.vertices[body.region.faces]
    for p in (*body.region.vertices, *tri.mean(axis=1)):
        assert shape.contains(p)
        assert shape.surface_distance(p) > 400.0
    # the composite's centre of mass is the origin and its axes are principal (z: maximum inertia)
    ws, wr = body.weights
    ps = P.mass_properties(body.shape.vertices, body.shape.faces)
    pr = P.mass_properties(body.region.vertices, body.region.faces)
    assert wr == pytest.approx(P.LOBE_CONTRAST * pr.volume / (ps.volume + P.LOBE_CONTRAST * pr.volume), rel=1e-14)
    assert 0.005 < wr < 0.03  # 1 % of the mass beyond the base density
    centroid = ws * ps.centroid + wr * pr.centroid
    assert np.abs(centroid).max() < 1e-6
    second = ws * ps.second_moments + wr * pr.second_moments
    inertia = np.trace(second) * np.eye(3) - second
    assert np.abs(inertia - np.diag(np.diag(inertia))).max() < 1e-9 * np.abs(inertia).max()
    assert inertia[0, 0] < inertia[1, 1] < inertia[2, 2]
    # ... which the shape alone is not: its own centroid is ~110 m off, toward the light end
    assert 50.0 < np.linalg.norm(ps.centroid) < 300.0 and ps.centroid[0] < 0.0
    c = constants
    for name in ("C10", "C11", "S11", "C21", "S21", "S22"):
        assert abs(c[name]) < 1e-12, name
    assert c["g_rho"] * (ps.volume + P.LOBE_CONTRAST * pr.volume) == pytest.approx(P.EROS_GM, rel=1e-14)
    assert c["g_rho_region"] == pytest.approx(P.LOBE_CONTRAST * c["g_rho"], rel=1e-15)


@pytest.mark.parametrize("part", ["shape", "lobe"])
def test_each_homogeneous_part_is_polyhedral_gravity(part, body, parts, constants):
    """The C polyhedron of each part against polyhedral-gravity 3.3.1 (Tsoulis 2012), to 1e-9 relative.

    polyhedral-gravity's normal-orientation check is given the mesh in km (in metres it flags faces wrongly);
    its results are then in km^2/s^2 and km/s^2. Its G is the project's, so the density is G rho / G."""
    mesh, g_rho, c_poly = (
        (body.shape, constants["g_rho"], parts[0])
        if part == "shape"
        else (body.region, constants["g_rho_region"], parts[1])
    )
    reference = pg.Polyhedron(
        (mesh.vertices / 1e3, mesh.faces),
        g_rho / G_POLYHEDRAL_GRAVITY * 1e9,  # kg/km^3
        pg.NormalOrientation.OUTWARDS,
        pg.PolyhedronIntegrity.VERIFY,  # raises if the mesh is not closed and outward
        pg.MetricUnit.KILOMETER,
    )
    points = _exterior_points(body.shape)
    worst_a = worst_u = 0.0
    for x, (u_ref, a_ref, _) in zip(points, pg.evaluate(reference, points / 1e3, parallel=False), strict=True):
        a, u = c_poly.gravity(x)[0], c_poly.potential(x)
        a_ref, u_ref = 1e3 * np.asarray(a_ref), 1e6 * u_ref
        worst_a = max(worst_a, float(np.linalg.norm(a - a_ref) / np.linalg.norm(a_ref)))
        worst_u = max(worst_u, abs(u - u_ref) / abs(u_ref))
    print(f"{part}: max relative difference, acceleration {worst_a:.1e}, potential {worst_u:.1e}")
    assert worst_a < 1e-9 and worst_u < 1e-9


def test_the_fmu_flies_the_sum_of_the_parts(parts, constants):
    from cosim.world.plant import FmuPlant
    from fmu.build import build_fmu

    shape, lobe = parts
    rng = np.random.default_rng(3)
    with FmuPlant(build_fmu(3, model="smallbody-lobe")) as plant:
        assert plant.read("density_contrast") == P.LOBE_CONTRAST
        assert plant.read("c20") == pytest.approx(constants["C20"], rel=1e-14)
        assert plant.read("mu") == P.EROS_GM
        for _ in range(5):
            d = rng.standard_normal(3)
            r0 = rng.uniform(25e3, 60e3) * d / np.linalg.norm(d)
            plant.reset(parameters={"r0": list(r0), "v0": [0.0, 0.0, 0.0], "rotation_angle0": 0.0})
            expected = shape.gravity(r0)[0] + lobe.gravity(r0)[0]
            got = np.asarray(plant.read("a_gravity_bf"))
            assert np.linalg.norm(got - expected) < 1e-12 * np.linalg.norm(expected)
            u = shape.potential(r0) + lobe.potential(r0)
            assert float(plant.read("gravity_potential")) == pytest.approx(u, rel=1e-12)
            # the lobe is 1 % of the field: a plant without it would be off by far more than the tolerance
            assert np.linalg.norm(lobe.gravity(r0)[0]) > 1e-3 * np.linalg.norm(expected)
    with FmuPlant(build_fmu(3, model="smallbody")) as plant:  # the homogeneous body has no region
        assert plant.read("density_contrast") == 0.0


def test_the_composite_harmonics_fit_its_far_potential(parts, constants):
    """The mass-weighted harmonics of the two parts are those of the composite's own potential: a degree-14
    least-squares fit on a 60 km sphere (as tests/test_polyhedron.py for the homogeneous mesh), within the
    bound on the unmodelled degrees."""
    shape, lobe = parts
    shell, degree, radius, n_points = 60e3, 14, P.EROS_REFERENCE_RADIUS, 3000
    i = np.arange(n_points) + 0.5
    z = 1.0 - 2.0 * i / n_points
    lon = math.pi * (1.0 + math.sqrt(5.0)) * i
    rho = np.sqrt(1.0 - z * z)
    points = shell * np.column_stack([rho * np.cos(lon), rho * np.sin(lon), z])
    potential = np.array([shape.potential(p) + lobe.potential(p) for p in points])
    sin_lat, lon = points[:, 2] / shell, np.arctan2(points[:, 1], points[:, 0])
    columns, names = [], []
    for n in range(degree + 1):
        for m in range(n + 1):
            pnm = lpmv(m, n, sin_lat) * (-1) ** m * (radius / shell) ** n
            columns.append(pnm * np.cos(m * lon))
            names.append(f"C{n}{m}")
            if m:
                columns.append(pnm * np.sin(m * lon))
                names.append(f"S{n}{m}")
    fit = dict(zip(names, np.linalg.lstsq(np.column_stack(columns), potential * shell / P.EROS_GM)[0], strict=True))
    x = constants["bounding_radius"] / shell
    leak = x ** (degree + 1) / (1.0 - x)
    homogeneous = P.harmonic_coefficients(P.eros_like_mesh().vertices, P.eros_like_mesh().faces)
    for name in ("C20", "C22", "C30", "C31", "C33", "C40", "C42", "C44", "C11", "C21", "S22"):
        n = int(name[1])
        assert abs(fit[name] - constants[name]) < leak / (radius / shell) ** n, name
    # the lobe moves the low degrees by far more than that bound (what a homogeneous prior would miss)
    for name in ("C20", "C22", "C30"):
        n = int(name[1])
        assert abs(constants[name] - homogeneous[name]) > 100 * leak / (radius / shell) ** n, name


def test_a_scenario_selects_the_lobed_plant_and_is_judged_against_its_own_field():
    """plant.density_region = "dense-lobe" flies SmallBodyLobeTruth; the theory is the composite's exact
    harmonics (not the homogeneous mesh's); the flight software is given GM and the rotation only."""
    from cosim.config import ScenarioError, load_scenario
    from cosim.master.bodies import SmallBody, fmu_model
    from cosim.world.small_body import lobe_constants, lobe_shape_constants, mesh_constants
    from fmu.build import build_fmu

    sc = load_scenario("eros-heterogeneous-hovering")
    assert sc.plant.density_region == "dense-lobe" and fmu_model(sc) == "smallbody-lobe"
    assert fmu_model(load_scenario("eros-hovering")) == "smallbody"
    body = SmallBody.from_plant(sc, build_fmu(3, model="smallbody-lobe"))
    truth, lobe, shape, mesh = body.truth, lobe_constants(), lobe_shape_constants(), mesh_constants()
    for name in ("c20", "c22", "c30", "c40", "c42", "c44"):
        assert getattr(truth, name) == pytest.approx(getattr(lobe, name), rel=1e-12), name
    # the density's part of the field is what the composite has beyond its shape at one density
    assert abs(truth.c20 - shape.c20) > 5e-4 and abs(truth.c22 - shape.c22) > 2e-4
    assert abs(truth.c20 - mesh.c20) > 5e-4  # and the homogeneous plant's theory would be another body
    assert body.a_priori.c20 == 0.0 and body.a_priori.c22 == 0.0
    with pytest.raises(ScenarioError, match=r"plant.density_region: 'dense-lobe' is a small body's interior"):
        load_scenario("vleo-250km").replace({"plant.density_region": "dense-lobe"})
