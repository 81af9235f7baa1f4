"""The field-information benchmark's code path, short: its basis, the mesh's harmonics, and a 3 h arc."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks import small_body_field_information as F
from fmu.tools import polyhedron as P

OMEGA = 2.0 * math.pi / P.EROS_ROTATION_PERIOD


def test_the_basis_reproduces_the_library_fields():
    """The recursion's C20 (and C22, C4m) columns times the mesh's coefficients are the library's own
    Cartesian fields, at random points 25-60 km out and random times."""
    rng = np.random.default_rng(7)
    d = rng.standard_normal((300, 3))
    r = d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(25e3, 60e3, (300, 1))
    t = rng.uniform(0.0, 86400.0, 300)
    errors = F.library_check(t, r, P.EROS_GM, P.EROS_REFERENCE_RADIUS, 0.4, OMEGA)
    assert errors["C20"] < 1e-9
    assert max(errors.values()) < 1e-9


def test_the_quadrature_harmonics_are_the_exact_ones():
    """The conical-product rule integrates the solid harmonics exactly: the mesh's degree <= 4 coefficients
    agree with harmonic_coefficients (exact moments), and the principal frame has C21 = S21 = S22 = 0."""
    mesh = P.eros_like_mesh()
    c, s = F.mesh_harmonics(mesh, 4, P.EROS_REFERENCE_RADIUS)
    exact = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    for key in ("C20", "C22", "C30", "C31", "S32", "C40", "C42", "C44", "S43"):
        got = (c if key[0] == "C" else s)[int(key[1]), int(key[2])]
        assert got == pytest.approx(exact[key], abs=1e-12 * abs(exact["C20"]))
    assert max(abs(c[2, 1]), abs(s[2, 1]), abs(s[2, 2])) < 1e-12 * abs(c[2, 0])


@pytest.fixture(scope="module")
def short_study(smallbody_fmu3):
    """N = 4, 6 on the first 3 h of the terminator orbit, fixes every 60 s (the benchmark: 10 s, 24 h)."""
    return F.analyse(smallbody_fmu3, degrees=(4, 6), arcs_h=(1.5, 3.0), step_s=60.0, gradient_check=False)


def test_the_frame_is_the_fmus(short_study):
    """a_polyhedron (body frame, rotated by the body's theta(t)) differs from the FMU's a_natural by the
    solar tide only (a wrong frame or angle would leave ~1e-5 m/s^2 of the rotating field)."""
    assert short_study.frame_check < 1e-9
    assert short_study.frame_check_tide < 1e-15
    assert short_study.non_point_mass_rms > 1e-5


def test_the_truncation_residual_falls_with_degree(short_study):
    four, six = short_study.rows
    assert (four.degree, six.degree) == (4, 6)
    assert four.truncation > 2.0 * six.truncation
    assert four.tail > 2.0 * six.tail
    # the least-squares fit does at least as well as the mesh's exact coefficients truncated at N
    assert four.truncation <= four.tail and six.truncation <= six.tail


def test_the_formal_error_falls_with_arc_length(short_study):
    for row in short_study.rows:
        short, long = row.kaula
        assert short.rms is not None and long.rms is not None
        assert long.rms < short.rms
    # a field of more coefficients is known less well from the same fixes
    assert short_study.rows[1].kaula[-1].rms > short_study.rows[0].kaula[-1].rms
