"""The small-body shape: a deterministic Eros-like mesh, its exact mass properties and harmonic coefficients.

Everything here is exact arithmetic on the mesh (no sampling):

* :func:`geodesic_sphere` — a class-I geodesic subdivision of the icosahedron (``20 n^2`` faces).
* :func:`eros_like_mesh` — that sphere mapped onto a triaxial ellipsoid with deterministic low-order radial
  bumps and one concave dent, then translated so the centre of mass (uniform density) is the origin and
  rotated so the principal axes are the coordinate axes: x = minimum inertia (long axis), z = maximum
  inertia (the spin axis).
* :func:`mass_properties` — volume, centroid, second- and third-moment tensors by decomposing the
  polyhedron into tetrahedra (origin, face); each tetrahedron's moments are closed-form in its vertices
  (barycentric monomial integrals, ``∫ λ^α dV = 3! V α! / (3 + |α|)!``).
* :func:`monomial_moments` — ``∫ x^a y^b z^c dV`` of any degree, from the same tetrahedra by the multinomial
  expansion of ``x = λ1 a + λ2 b + λ3 c`` over the barycentric integrals.
* :func:`harmonic_coefficients` — the degree-1 to degree-4 spherical-harmonic coefficients of the
  constant-density polyhedron, **unnormalised**, geodesy convention (no Condon–Shortley phase):
  ``U = GM/r Σ (R/r)^n P_nm(sin φ) (C_nm cos mλ + S_nm sin mλ)``, relative to a stated reference radius
  ``R``. :func:`normalisation` converts to the fully normalised ``C̄_nm = C_nm / N_nm``.
* :func:`lobed_body` — the heterogeneous variant: the same shape with a denser lobe inside it (a second,
  closed polyhedron of density contrast ``LOBE_CONTRAST``), both moved into the composite body's own principal
  frame through its centre of mass; :func:`composite_harmonic_coefficients` and :func:`composite_constants`
  are its exact coefficients and constants (mass-weighted sums of the two homogeneous parts').
* :func:`write_c_headers` — the mesh and its constants as C headers for the small-body FMU (written into
  the build's staging directory; never committed).

Run ``python -m fmu.tools.polyhedron`` for a summary of the default mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "GRAVITATIONAL_CONSTANT",
    "EROS_GM",
    "EROS_MASS",
    "EROS_BULK_DENSITY",
    "EROS_SEMI_AXES",
    "EROS_REFERENCE_RADIUS",
    "EROS_ROTATION_PERIOD",
    "EROS_POLE_RA_DEG",
    "EROS_POLE_DEC_DEG",
    "DEFAULT_SUBDIVISION",
    "Mesh",
    "MassProperties",
    "geodesic_sphere",
    "eros_like_mesh",
    "mass_properties",
    "monomial_moments",
    "harmonic_coefficients",
    "normalisation",
    "inertia_tensor",
    "body_constants",
    "LOBE_CENTRE",
    "LOBE_SEMI_AXES",
    "LOBE_CONTRAST",
    "LOBE_SUBDIVISION",
    "CompositeBody",
    "ellipsoid_mesh",
    "lobed_body",
    "composite_harmonic_coefficients",
    "composite_constants",
    "write_c_headers",
]

GRAVITATIONAL_CONSTANT = 6.67430e-11  # m^3 kg^-1 s^-2 (CODATA 2018)
#: NEAR-Shoemaker (Yeomans et al. 2000, Science 289; Miller et al. 2002, Icarus 155).
EROS_MASS = 6.687e15  # kg
EROS_GM = 4.463e5  # m^3/s^2 (G * M = 4.4631e5)
EROS_BULK_DENSITY = 2670.0  # kg/m^3
EROS_ROTATION_PERIOD = 5.27 * 3600.0  # s
EROS_POLE_RA_DEG = 11.37
EROS_POLE_DEC_DEG = 17.22
#: Semi-axes of the base ellipsoid [m] (34 x 11.2 x 10.8 km): b slightly larger than c so that the spin axis
#: z is unambiguously the axis of maximum inertia.
EROS_SEMI_AXES = (17.0e3, 5.6e3, 5.4e3)
#: Reference radius of the harmonic coefficients [m]; 16 km is the one of the NEAR gravity solutions.
EROS_REFERENCE_RADIUS = 16.0e3
#: 20 n^2 faces: n = 10 gives 2000 faces, 1002 vertices, 3000 edges.
DEFAULT_SUBDIVISION = 10
#: The heterogeneous variant's density region (in the homogeneous shape's frame): an ellipsoidal lobe in the
#: +x end, a little off the long axis so that it moves the centre of mass and tilts the principal axes, 20 %
#: denser than the rest (the size of the contrast suggested for Bennu's interior: Scheeres et al. 2020,
#: Science Advances 6, eabc3350). Its volume is 5.6 % of the shape's, 1.1 % of the mass beyond the base density.
LOBE_CENTRE = (10.0e3, 0.6e3, 0.4e3)
LOBE_SEMI_AXES = (4.5e3, 2.6e3, 2.5e3)
LOBE_CONTRAST = 0.2
#: 20 n^2 faces: the region is exactly its polyhedron, so its resolution only shapes it (n = 4: 320 faces).
LOBE_SUBDIVISION = 4


@dataclass(frozen=True)
class Mesh:
    """A closed triangle mesh, faces counter-clockwise seen from outside (outward normals)."""

    vertices: np.ndarray  # (nv, 3) [m]
    faces: np.ndarray  # (nf, 3) int

    @property
    def n_edges(self) -> int:
        return len(self.faces) * 3 // 2


@dataclass(frozen=True)
class MassProperties:
    """Exact volume integrals of a closed mesh (uniform density)."""

    volume: float  # m^3
    centroid: np.ndarray  # (3,) m
    second_moments: np.ndarray  # (3, 3): ∫ x_i x_j dV / V  [m^2]
    third_moments: np.ndarray  # (3, 3, 3): ∫ x_i x_j x_k dV / V [m^3]


# --- the mesh ---------------------------------------------------------------------------------------------


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    p = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array(
        [
            *([-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0]),
            *([0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p]),
            *([p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]),
        ],
        dtype=float,
    )
    f = np.array(
        [
            *([0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4]),
            *([11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8]),
            *([3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]),
        ],
        dtype=int,
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def geodesic_sphere(n: int) -> Mesh:
    """Unit sphere: each icosahedron face split into n^2 triangles, points projected radially.

    Shared vertices on the icosahedron's edges are merged exactly (by their integer lattice coordinates),
    so the mesh is closed with ``10 n^2 + 2`` vertices and ``20 n^2`` faces.
    """
    if n < 1:
        raise ValueError(f"subdivision must be >= 1, got {n}")
    ico_v, ico_f = _icosahedron()
    index: dict[tuple, int] = {}
    points: list[np.ndarray] = []

    def vertex(face, i, j) -> int:
        # barycentric lattice point (n-i-j, i, j)/n of the face; the key is canonical across faces
        a, b, c = ico_f[face]
        weights = {a: n - i - j, b: i, c: j}
        key = tuple(sorted((k, w) for k, w in weights.items() if w))
        if key not in index:
            p = sum(w * ico_v[k] for k, w in key)
            index[key] = len(points)
            points.append(np.asarray(p, float) / np.linalg.norm(p))
        return index[key]

    faces = []
    for face in range(len(ico_f)):
        for i in range(n):
            for j in range(n - i):
                v0, v1, v2 = vertex(face, i, j), vertex(face, i + 1, j), vertex(face, i, j + 1)
                faces.append((v0, v1, v2))
                if i + j < n - 1:
                    faces.append((v1, vertex(face, i + 1, j + 1), v2))
    return Mesh(np.array(points), np.array(faces, dtype=int))


def _radial_factor(d: np.ndarray) -> np.ndarray:
    """Deterministic low-order lumps of the unit direction d (shape (n, 3)); mean about 1, range about ±12 %."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    lon = np.arctan2(y, x)
    f = (
        1.0
        + 0.06 * x**3  # one end fatter than the other
        + 0.05 * x * y  # a twist of the long axis in the equatorial plane
        + 0.05 * z * (x * x - y * y)  # a north-south asymmetry of the ends (C32-like)
        + 0.04 * 0.5 * (5.0 * z**3 - 3.0 * z)  # pear shape along the spin axis (C30)
        + 0.03 * (1.0 - z * z) * np.cos(4.0 * lon + 0.7)
    )
    # a saddle-like dent on the -y flank, a little off-centre (Eros's Himeros is on one side)
    centre = np.array([0.25, -1.0, 0.15]) / np.linalg.norm([0.25, -1.0, 0.15])
    f -= 0.10 * np.exp(-np.sum((d - centre) ** 2, axis=1) / 0.12)
    return f


def inertia_tensor(props: MassProperties) -> np.ndarray:
    """Inertia tensor per unit mass about the centroid [m^2]."""
    c = props.centroid
    s = props.second_moments - np.outer(c, c)
    return np.trace(s) * np.eye(3) - s


def eros_like_mesh(
    subdivision: int = DEFAULT_SUBDIVISION, semi_axes: tuple[float, float, float] = EROS_SEMI_AXES
) -> Mesh:
    """The elongated, lumpy Eros-like mesh, centred on its centre of mass and aligned with its principal axes.

    The vertices are ``f(d) * (a d_x, b d_y, c d_z)`` for the unit directions d of
    :func:`geodesic_sphere`, with the radial factor ``f`` of :func:`_radial_factor` (star-shaped, hence
    closed and outward-oriented like the sphere). The result is translated to its uniform-density centre of
    mass and rotated onto its principal axes (x: minimum inertia, z: maximum), a proper rotation chosen
    closest to the identity.
    """
    sphere = geodesic_sphere(subdivision)
    d = sphere.vertices
    v = _radial_factor(d)[:, None] * d * np.asarray(semi_axes, float)
    props = mass_properties(v, sphere.faces)
    v = v - props.centroid
    props = mass_properties(v, sphere.faces)
    v = v @ principal_axes(inertia_tensor(props))  # coordinates in the principal frame
    # one more exact re-centring pass removes the last rounding of the translation
    v = v - mass_properties(v, sphere.faces).centroid
    return Mesh(v, sphere.faces.copy())


def principal_axes(inertia: np.ndarray) -> np.ndarray:
    """The proper rotation (columns: the principal axes, x minimum and z maximum inertia) closest to the identity."""
    _, vectors = np.linalg.eigh(inertia)  # ascending: x = minimum inertia, z = maximum
    for k in range(3):  # columns point along +x, +y, +z as far as possible
        if vectors[np.argmax(np.abs(vectors[:, k])), k] < 0.0:
            vectors[:, k] = -vectors[:, k]
    if np.linalg.det(vectors) < 0.0:
        vectors[:, 1] = -vectors[:, 1]
    return vectors


# --- the heterogeneous variant -------------------------------------------------------------------------


@dataclass(frozen=True)
class CompositeBody:
    """A homogeneous shape of base density rho with a region inside it of density (1 + contrast) rho, both
    meshes in the composite body's principal frame through its centre of mass (x minimum, z maximum inertia).

    Its gravity is the shape's polyhedron at G rho plus the region's at G rho contrast (superposition: the
    region's excess over the base), its mass M = rho (V_shape + contrast V_region)."""

    shape: Mesh
    region: Mesh
    contrast: float

    @property
    def weights(self) -> tuple[float, float]:
        """The parts' masses over M: V_shape / V_eff and contrast V_region / V_eff, with
        V_eff = V_shape + contrast V_region."""
        vs = mass_properties(self.shape.vertices, self.shape.faces).volume
        vr = mass_properties(self.region.vertices, self.region.faces).volume
        effective = vs + self.contrast * vr
        return vs / effective, self.contrast * vr / effective


def ellipsoid_mesh(
    semi_axes: tuple[float, float, float], centre: tuple[float, float, float] = (0.0, 0.0, 0.0), subdivision: int = 4
) -> Mesh:
    """A geodesic sphere (:func:`geodesic_sphere`) scaled onto the axis-aligned ellipsoid, moved to ``centre``
    (closed and outward, like the sphere)."""
    sphere = geodesic_sphere(subdivision)
    return Mesh(sphere.vertices * np.asarray(semi_axes, float) + np.asarray(centre, float), sphere.faces.copy())


def _composite_moments(shape: Mesh, region: Mesh, contrast: float) -> tuple[np.ndarray, np.ndarray]:
    """The composite's centroid (3,) and second moments per unit mass about the origin (3, 3)."""
    ps, pr = mass_properties(shape.vertices, shape.faces), mass_properties(region.vertices, region.faces)
    ws, wr = ps.volume, contrast * pr.volume
    centroid = (ws * ps.centroid + wr * pr.centroid) / (ws + wr)
    second = (ws * ps.second_moments + wr * pr.second_moments) / (ws + wr)
    return centroid, second


def lobed_body(
    contrast: float = LOBE_CONTRAST,
    centre: tuple[float, float, float] = LOBE_CENTRE,
    semi_axes: tuple[float, float, float] = LOBE_SEMI_AXES,
    subdivision: int = LOBE_SUBDIVISION,
) -> CompositeBody:
    """The Eros-like shape with an ellipsoidal lobe of density contrast ``contrast`` (the shipped heterogeneous
    truth: +20 % in the +x end), both moved so that the composite's centre of mass is the origin and its
    principal axes are the coordinate axes (the frame the body spins in, as for the homogeneous body).

    The lobe is placed in the homogeneous shape's frame; the move (a shift of 110 m and a tilt of 0.5 deg)
    is applied to both meshes alike, so the lobe stays where it was in the shape."""
    if not contrast > -1.0:
        raise ValueError(f"contrast must be above -1 (a region of positive density), got {contrast}")
    shape = eros_like_mesh()
    region = ellipsoid_mesh(semi_axes, centre, subdivision)
    for _ in range(2):  # the second pass removes the rounding of the first
        centroid, second = _composite_moments(shape, region, contrast)
        s = second - np.outer(centroid, centroid)
        rotation = principal_axes(np.trace(s) * np.eye(3) - s)
        shape = Mesh((shape.vertices - centroid) @ rotation, shape.faces)
        region = Mesh((region.vertices - centroid) @ rotation, region.faces)
    return CompositeBody(shape, region, contrast)


def composite_harmonic_coefficients(
    body: CompositeBody, reference_radius: float = EROS_REFERENCE_RADIUS, degree: int = 4
) -> dict[str, float]:
    """The composite's unnormalised C_nm, S_nm (:func:`harmonic_coefficients`' keys): the mass-weighted sum of
    the two homogeneous parts' (each a volume average, so C = w_shape C_shape + w_region C_region)."""
    ws, wr = body.weights
    cs = harmonic_coefficients(body.shape.vertices, body.shape.faces, reference_radius, degree)
    cr = harmonic_coefficients(body.region.vertices, body.region.faces, reference_radius, degree)
    return {k: ws * cs[k] + wr * cr[k] for k in cs}


# --- exact volume integrals ---------------------------------------------------------------------------


def mass_properties(vertices: np.ndarray, faces: np.ndarray) -> MassProperties:
    """Volume, centroid and second/third moments of a closed, outward-oriented mesh (uniform density).

    Each face (a, b, c) spans a tetrahedron with the origin of signed volume ``a·(b×c)/6``; with
    ``s = a + b + c`` (the origin contributes nothing) the exact tetrahedron integrals are

    * ``∫ x dV = V s / 4``,
    * ``∫ x_i x_j dV = V/20 (s_i s_j + Σ_p p_i p_j)``,
    * ``∫ x_i x_j x_k dV = V/120 (s_i s_j s_k + Σ_p (p_i p_j s_k + p_i s_j p_k + s_i p_j p_k) + 2 Σ_p p_i p_j p_k)``,

    p running over a, b, c. The signed sum over faces is exact for any closed polyhedron.
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, int)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    s = a + b + c
    volume = float(vol.sum())
    first = (vol[:, None] * s).sum(axis=0) / 4.0
    pp = sum(np.einsum("ni,nj->nij", p, p) for p in (a, b, c))
    second = np.einsum("n,nij->ij", vol, np.einsum("ni,nj->nij", s, s) + pp) / 20.0
    ppp = sum(np.einsum("ni,nj,nk->nijk", p, p, p) for p in (a, b, c))
    cross = sum(
        np.einsum("ni,nj,nk->nijk", p, p, s)
        + np.einsum("ni,nj,nk->nijk", p, s, p)
        + np.einsum("ni,nj,nk->nijk", s, p, p)
        for p in (a, b, c)
    )
    third = np.einsum("n,nijk->ijk", vol, np.einsum("ni,nj,nk->nijk", s, s, s) + cross + 2.0 * ppp) / 120.0
    return MassProperties(volume, first / volume, second / volume, third / volume)


def _compositions(n: int) -> list[tuple[int, int, int]]:
    """All (i, j, k) >= 0 with i + j + k = n."""
    return [(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)]


def _multinomial(counts: tuple[int, ...]) -> int:
    out = math.factorial(sum(counts))
    for c in counts:
        out //= math.factorial(c)
    return out


def monomial_moments(
    vertices: np.ndarray, faces: np.ndarray, exponents: list[tuple[int, int, int]]
) -> dict[tuple[int, int, int], float]:
    """``∫ x^a y^b z^c dV`` over a closed, outward-oriented mesh for each (a, b, c) in ``exponents`` [m^(3+n)].

    Each face (p1, p2, p3) spans a tetrahedron with the origin; a point of it is ``x = λ1 p1 + λ2 p2 + λ3 p3``
    (λ0 = 1 − λ1 − λ2 − λ3 goes with the origin and contributes nothing). Expanding every coordinate power by
    the multinomial theorem, ``x^a = Σ_{i1+i2+i3=a} a!/(i1! i2! i3!) Π_k (λ_k p_k,x)^{i_k}`` (y^b, z^c alike),
    leaves barycentric monomials ``λ1^e1 λ2^e2 λ3^e3`` with ``e_k = i_k + j_k + l_k``, whose integrals are
    exact: ``∫ λ^e dV = 3! V e1! e2! e3! / (3 + n)!``, n = a + b + c. Summed with the signed tetrahedron volumes
    ``V = p1·(p2×p3)/6`` this is exact for any closed polyhedron (to rounding), at every degree.
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, int)
    p = np.stack([v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]], axis=1)  # (nf, 3 vertices, 3 coordinates)
    vol = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0
    out = {}
    for a, b, c in exponents:
        n = a + b + c
        total = np.zeros(len(f))
        for i in _compositions(a):
            for j in _compositions(b):
                for k in _compositions(c):
                    e = [i[q] + j[q] + k[q] for q in range(3)]
                    weight = _multinomial(i) * _multinomial(j) * _multinomial(k)
                    weight *= math.factorial(e[0]) * math.factorial(e[1]) * math.factorial(e[2])
                    term = np.full(len(f), float(weight))
                    for q in range(3):  # vertex q carries x^i_q y^j_q z^k_q
                        term *= p[:, q, 0] ** i[q] * p[:, q, 1] ** j[q] * p[:, q, 2] ** k[q]
                    total += term
        out[(a, b, c)] = float(np.sum(vol * total)) * 6.0 / math.factorial(3 + n)
    return out


def normalisation(n: int, m: int) -> float:
    """N_nm with C_nm = N_nm C̄_nm (fully normalised, geodesy convention): sqrt((2-δ_m0)(2n+1)(n-m)!/(n+m)!)."""
    return math.sqrt((1 if m == 0 else 2) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))


#: The degree-4 coefficients as volume averages of quartic monomials x^a y^b z^c, ``{(a, b, c): weight}``:
#: ``(2-δ_m0) (4-m)!/(4+m)! r^4 P_4m(sin φ) {cos, sin}(mλ)`` expanded (no Condon–Shortley phase), with
#: r^4 P40 = (35z^4 - 30z^2 r^2 + 3r^4)/8, r^4 P41 cos λ = 5/2 (7z^3 - 3z r^2) x,
#: r^4 P42 cos 2λ = 15/2 (7z^2 - r^2)(x^2 - y^2), r^4 P43 cos 3λ = 105 z (x^3 - 3xy^2),
#: r^4 P44 cos 4λ = 105 (x^4 - 6x^2 y^2 + y^4) (sin: 2xy, 3x^2 y - y^3, 4x^3 y - 4xy^3) and the factors
#: 1, 1/10, 1/180, 1/2520, 1/20160 for m = 0 ... 4.
_DEGREE4: dict[str, dict[tuple[int, int, int], float]] = {
    "C40": {(4, 0, 0): 3 / 8, (0, 4, 0): 3 / 8, (0, 0, 4): 1.0, (2, 2, 0): 6 / 8, (2, 0, 2): -3.0, (0, 2, 2): -3.0},
    "C41": {(1, 0, 3): 1.0, (3, 0, 1): -3 / 4, (1, 2, 1): -3 / 4},
    "S41": {(0, 1, 3): 1.0, (2, 1, 1): -3 / 4, (0, 3, 1): -3 / 4},
    "C42": {(2, 0, 2): 1 / 4, (0, 2, 2): -1 / 4, (4, 0, 0): -1 / 24, (0, 4, 0): 1 / 24},
    "S42": {(1, 1, 2): 1 / 2, (3, 1, 0): -1 / 12, (1, 3, 0): -1 / 12},
    "C43": {(3, 0, 1): 1 / 24, (1, 2, 1): -1 / 8},
    "S43": {(2, 1, 1): 1 / 8, (0, 3, 1): -1 / 24},
    "C44": {(4, 0, 0): 1 / 192, (2, 2, 0): -1 / 32, (0, 4, 0): 1 / 192},
    "S44": {(3, 1, 0): 1 / 48, (1, 3, 0): -1 / 48},
}


def harmonic_coefficients(
    vertices: np.ndarray, faces: np.ndarray, reference_radius: float = EROS_REFERENCE_RADIUS, degree: int = 4
) -> dict[str, float]:
    """Unnormalised C_nm, S_nm (n = 1 ... ``degree``, 3 or 4) of the uniform-density polyhedron about the origin.

    ``C_nm = (2-δ_m0) (n-m)!/(n+m)! / (M R^n) ∫ ρ r^n P_nm(sin φ) cos(mλ) dV`` (S with sin), evaluated
    from the exact moments of :func:`mass_properties` (n ≤ 3) and :func:`monomial_moments` (n = 4) with the
    Cartesian solid harmonics (no Condon–Shortley phase):

    * n = 1: ``C10 = z̄/R, C11 = x̄/R, S11 = ȳ/R`` (zero for a centred mesh),
    * n = 2: ``C20 = (⟨z²⟩ - (⟨x²⟩+⟨y²⟩)/2)/R², C21 = ⟨xz⟩/R², S21 = ⟨yz⟩/R², C22 = (⟨x²⟩-⟨y²⟩)/(4R²),
      S22 = ⟨xy⟩/(2R²)``,
    * n = 3: ``C30 = ⟨z(2z² - 3x² - 3y²)⟩/(2R³), C31 = ⟨x(4z² - x² - y²)⟩/(4R³)`` (S31 with y),
      ``C32 = ⟨z(x² - y²)⟩/(4R³), S32 = ⟨xyz⟩/(2R³), C33 = ⟨x³ - 3xy²⟩/(24R³), S33 = ⟨3x²y - y³⟩/(24R³)``,
    * n = 4: ``C40 = ⟨3x⁴ + 3y⁴ + 8z⁴ + 6x²y² - 24x²z² - 24y²z²⟩/(8R⁴)``,
      ``C41 = ⟨xz(4z² - 3x² - 3y²)⟩/(4R⁴)`` (S41 with y), ``C42 = ⟨(6z² - x² - y²)(x² - y²)⟩/(24R⁴)``,
      ``S42 = ⟨(6z² - x² - y²)xy⟩/(12R⁴)``, ``C43 = ⟨z(x³ - 3xy²)⟩/(24R⁴)``, ``S43 = ⟨z(3x²y - y³)⟩/(24R⁴)``,
      ``C44 = ⟨x⁴ - 6x²y² + y⁴⟩/(192R⁴)``, ``S44 = ⟨x³y - xy³⟩/(48R⁴)``,

    where ⟨·⟩ is the volume average. Keys are ``"C20"``, ``"S22"``, ...; also ``"J2" = -C20``, ``"J3" = -C30``
    (and ``"J4" = -C40``). The degree-4 C40, C42, C44 are exactly the theory of the rotating-body library's
    ``c40``, ``c42``, ``c44`` terms (:mod:`controllers.kernel.small_body_library`).
    """
    if degree not in (3, 4):
        raise ValueError(f"degree must be 3 or 4, got {degree}")
    p = mass_properties(vertices, faces)
    R = float(reference_radius)
    m1, m2, m3 = p.centroid, p.second_moments, p.third_moments
    X, Y, Z = 0, 1, 2
    out = {
        "C10": m1[Z] / R,
        "C11": m1[X] / R,
        "S11": m1[Y] / R,
        "C20": (m2[Z, Z] - 0.5 * (m2[X, X] + m2[Y, Y])) / R**2,
        "C21": m2[X, Z] / R**2,
        "S21": m2[Y, Z] / R**2,
        "C22": (m2[X, X] - m2[Y, Y]) / (4.0 * R**2),
        "S22": m2[X, Y] / (2.0 * R**2),
        "C30": (2.0 * m3[Z, Z, Z] - 3.0 * m3[X, X, Z] - 3.0 * m3[Y, Y, Z]) / (2.0 * R**3),
        "C31": (4.0 * m3[X, Z, Z] - m3[X, X, X] - m3[X, Y, Y]) / (4.0 * R**3),
        "S31": (4.0 * m3[Y, Z, Z] - m3[X, X, Y] - m3[Y, Y, Y]) / (4.0 * R**3),
        "C32": (m3[X, X, Z] - m3[Y, Y, Z]) / (4.0 * R**3),
        "S32": m3[X, Y, Z] / (2.0 * R**3),
        "C33": (m3[X, X, X] - 3.0 * m3[X, Y, Y]) / (24.0 * R**3),
        "S33": (3.0 * m3[X, X, Y] - m3[Y, Y, Y]) / (24.0 * R**3),
    }
    out = {k: float(v) for k, v in out.items()}
    if degree == 4:
        monomials = sorted({e for weights in _DEGREE4.values() for e in weights})
        m4 = monomial_moments(vertices, faces, monomials)
        for name, weights in _DEGREE4.items():
            out[name] = sum(w * m4[e] for e, w in weights.items()) / (p.volume * R**4)
    out["J2"] = -out["C20"]
    out["J3"] = -out["C30"]
    if degree == 4:
        out["J4"] = -out["C40"]
    return out


# --- the C header -------------------------------------------------------------------------------------


def body_constants(mesh: Mesh, gm: float = EROS_GM, reference_radius: float = EROS_REFERENCE_RADIUS) -> dict:
    """The constants the FMU is built with: GM, density, G*rho, harmonics, bounding radius, counts."""
    props = mass_properties(mesh.vertices, mesh.faces)
    coeffs = harmonic_coefficients(mesh.vertices, mesh.faces, reference_radius)
    density = gm / (GRAVITATIONAL_CONSTANT * props.volume)
    return {
        "gm": gm,
        "volume": props.volume,
        "density": density,
        "g_rho": gm / props.volume,
        "reference_radius": reference_radius,
        "bounding_radius": float(np.linalg.norm(mesh.vertices, axis=1).max()),
        "rotation_rate": 2.0 * math.pi / EROS_ROTATION_PERIOD,
        "n_vertices": len(mesh.vertices),
        "n_faces": len(mesh.faces),
        "n_edges": mesh.n_edges,
        "extent": (mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)).tolist(),
        **coeffs,
    }


def composite_constants(body: CompositeBody, gm: float = EROS_GM, reference_radius: float = EROS_REFERENCE_RADIUS):
    """:func:`body_constants` of a composite body: GM, the base density and G rho of the shape, G rho contrast of
    the region, the composite's harmonics, the shape's bounding radius and extent."""
    shape = body_constants(body.shape, gm, reference_radius)
    ws, wr = body.weights
    volume = shape["volume"] / ws  # V_eff = V_shape + contrast V_region
    g_rho = gm / volume
    return {
        **shape,
        **composite_harmonic_coefficients(body, reference_radius),
        "volume": shape["volume"],
        "density": g_rho / GRAVITATIONAL_CONSTANT,
        "g_rho": g_rho,
        "density_contrast": body.contrast,
        "g_rho_region": g_rho * body.contrast,
        "region_volume": volume * wr / body.contrast if body.contrast else 0.0,
        "n_region_vertices": len(body.region.vertices),
        "n_region_faces": len(body.region.faces),
    }


def write_c_headers(directory: Path, mesh: Mesh, constants: dict, region: Mesh | None = None) -> list[Path]:
    """Write ``smallbody_constants.h`` (the body constants) and ``smallbody_mesh.h`` (vertex and face arrays,
    and those of the density region, if any: a second polyhedron of G rho ``constants["g_rho_region"]``).

    Doubles are written with ``repr`` (round-trip exact), so the C code flies exactly this mesh.
    """
    directory = Path(directory)
    n_region = (0, 0) if region is None else (len(region.vertices), len(region.faces))
    header = "Generated at build time by fmu/tools/polyhedron.py; do not edit."
    defines = [
        f"/* The small body's constants. {header} */",
        "#ifndef SMALLBODY_CONSTANTS_H",
        "#define SMALLBODY_CONSTANTS_H",
        "",
        f"#define SMALLBODY_N_VERTICES {len(mesh.vertices)}",
        f"#define SMALLBODY_N_FACES {len(mesh.faces)}",
        f"#define SMALLBODY_GM {constants['gm']!r} /* m^3/s^2 */",
        f"#define SMALLBODY_G_RHO {constants['g_rho']!r} /* G * density [1/s^2] = GM / volume */",
        f"#define SMALLBODY_DENSITY {constants['density']!r} /* kg/m^3 that gives GM with G = 6.67430e-11 */",
        f"#define SMALLBODY_REFERENCE_RADIUS {constants['reference_radius']!r} /* m */",
        f"#define SMALLBODY_BOUNDING_RADIUS {constants['bounding_radius']!r} /* m, max vertex distance */",
        f"#define SMALLBODY_ROTATION_RATE {constants['rotation_rate']!r} /* rad/s */",
        f"#define SMALLBODY_POLE_RA_DEG {EROS_POLE_RA_DEG!r}",
        f"#define SMALLBODY_POLE_DEC_DEG {EROS_POLE_DEC_DEG!r}",
        f"#define SMALLBODY_C20 {constants['C20']!r} /* unnormalised, R = SMALLBODY_REFERENCE_RADIUS */",
        f"#define SMALLBODY_C22 {constants['C22']!r} /* unnormalised */",
        "/* The density region: a second polyhedron inside the first, of G times its density excess (none: 0) */",
        f"#define SMALLBODY_N_REGION_VERTICES {n_region[0]}",
        f"#define SMALLBODY_N_REGION_FACES {n_region[1]}",
        f"#define SMALLBODY_G_RHO_REGION {float(constants.get('g_rho_region', 0.0))!r} /* [1/s^2] */",
        "",
        "#endif",
        "",
    ]
    arrays = [
        f"/* The small-body mesh (faces counter-clockwise from outside). {header} */",
        "#ifndef SMALLBODY_MESH_H",
        "#define SMALLBODY_MESH_H",
        "",
        '#include "smallbody_constants.h"',
        "",
        "static const double SMALLBODY_VERTICES[3 * SMALLBODY_N_VERTICES] = {",
        *(f"    {x!r}, {y!r}, {z!r}," for x, y, z in mesh.vertices.tolist()),
        "};",
        "",
        "static const int SMALLBODY_FACES[3 * SMALLBODY_N_FACES] = {",
        *(f"    {a}, {b}, {c}," for a, b, c in mesh.faces.tolist()),
        "};",
        "",
    ]
    if region is not None:
        arrays += [
            "static const double SMALLBODY_REGION_VERTICES[3 * SMALLBODY_N_REGION_VERTICES] = {",
            *(f"    {x!r}, {y!r}, {z!r}," for x, y, z in region.vertices.tolist()),
            "};",
            "",
            "static const int SMALLBODY_REGION_FACES[3 * SMALLBODY_N_REGION_FACES] = {",
            *(f"    {a}, {b}, {c}," for a, b, c in region.faces.tolist()),
            "};",
            "",
        ]
    arrays += [
        "#endif",
        "",
    ]
    paths = [directory / "smallbody_constants.h", directory / "smallbody_mesh.h"]
    paths[0].write_text("\n".join(defines))
    paths[1].write_text("\n".join(arrays))
    return paths


def main() -> None:
    mesh = eros_like_mesh()
    k = body_constants(mesh)
    ex, ey, ez = (e / 1e3 for e in k["extent"])
    print(f"faces {k['n_faces']}, vertices {k['n_vertices']}, edges {k['n_edges']}")
    print(f"extent {ex:.2f} x {ey:.2f} x {ez:.2f} km, bounding radius {k['bounding_radius'] / 1e3:.3f} km")
    print(f"volume {k['volume'] / 1e9:.1f} km^3, density {k['density']:.1f} kg/m^3 (published {EROS_BULK_DENSITY:.0f})")
    print(f"R = {k['reference_radius'] / 1e3:g} km (unnormalised):")
    names = ["C20", "C21", "S21", "C22", "S22", "C30", "C31", "S31", "C32", "S32", "C33", "S33"]
    names += ["C40", "C41", "S41", "C42", "S42", "C43", "S43", "C44", "S44"]
    for name in names:
        n, m = int(name[1]), int(name[2])
        print(f"  {name} = {k[name]: .6e}   (fully normalised {k[name] / normalisation(n, m): .6e})")


if __name__ == "__main__":
    main()
