"""How well the flight software could learn the Eros-like field *at the station* from its own landmark fixes.

A linear covariance (Fisher information) analysis of batch orbit determination with dynamic parameters, the
standard tool of small-body radio science (Miller et al. 2002, "Determination of the shape, gravity and
rotational state of asteroid 433 Eros", Icarus 155; Scheeres 2012, *Orbital Motion in Strongly Perturbed
Environments*): along the 30 km terminator orbit of the shipped scenario ``eros-terminator``, with its landmark
position fixes (1 m per axis, every 10 s, 2 % dropouts), what formal 1-sigma error would a batch estimate of
[initial state (6), a constant empirical acceleration in N (3, the SRP), a full degree-N field] leave on the
acceleration along the orbit, after 3, 6, 12 and 24 h of fixes?

Why: the terminator orbit's delta-v is within ~1.06-1.11x its SRP-only floor (5.6e-8 m/s^2) only when the
navigation knows the field along the orbit to ~1e-8 m/s^2, while the degree-4 model learned at commissioning
misses ~1.3e-6 m/s^2 there. Two numbers per degree N answer whether an in-flight full-field estimate could:

* the truncation residual: the rms (per axis) of the truth's non-point-mass field minus its least-squares
  fit by the degree-N basis along the orbit (the best any degree-N field can do there), beside the tail of
  the mesh's own exact coefficients beyond N (without the fit's aliasing);
* the formal error: sqrt(J C J^T / 3) per axis, C the inverse information, J = d a / d(parameters) = [0, I,
  B(t)] (constant acceleration and field; the field error the navigation would carry), rms over the arc of
  fixes and at its end; with a Kaula-type prior on the coefficients and, where the information alone is
  invertible, without one. Formal means the data noise alone: the truncation adds on top.

Set-up, the project's own: the nominal is the scenario's natural reference (``Mission.reference_start``,
``natural_reference``: the shipped SmallBodyTruth FMU, SRP off, solar tide on) sampled at the fix interval.
The truth field is the C polyhedron (``fmu.tools.polyhedron_c``, the module the FMU flies) on the Eros-like
mesh in the body frame r_B = R_z(-theta(t)) r_N, theta = theta0 + omega t from ``SmallBody.rotation()``.
Printed frame check: a_polyhedron - a_natural along the orbit is the solar tide (~2e-10 m/s^2 per axis at
30 km; the reference flies without SRP), and a_polyhedron + a_tide - a_natural vanishes to rounding.

The field basis: the unnormalised, geodesy-convention (no Condon-Shortley phase) C_nm, S_nm of degrees
2..N, reference radius R = 16 km, without C21, S21, S22 (zero in the principal frame), as in
``controllers.kernel.small_body_library``; accelerations analytic (``controllers.kernel.harmonics``, the flight
software's own basis), from the Cunningham recursion for
V_nm, W_nm = (R/r)^(n+1) P_nm(sin phi) {cos, sin} m lambda (Montenbruck & Gill 2000, Satellite Orbits,
eqs. 3.29-3.33); checked against the library's c20, c22, c40, c42, c44 fields. The mesh's exact coefficients
to degree N are volume integrals of the interior solid harmonics r^n P_nm {cos, sin} m lambda (same
recursion) by a conical-product Gauss rule exact for degree N over each face's tetrahedron; checked against
``fmu.tools.polyhedron.harmonic_coefficients`` (degree <= 4).

The prior (Kaula 1966's rule, for this body): sigma(C̄_nm) = sigma(S̄_nm) = K / n^2 on the fully
normalised coefficients, K fitted to the mesh's own degree rms sigma_n = sqrt(sum_m (C̄_nm^2 + S̄_nm^2) /
(2n + 1)), n = 2..10, on their mean power: K^2 = mean_n (n^2 sigma_n)^2 (the elongated body's even degrees
follow K/n^2 closely, its odd ones lie well below). No prior on the state and the constant acceleration.

Sensitivities: the variational equations d/dt [dr/dp; dv/dp] = [dv/dp; G dr/dp + da/dp] by RK4 at the fix
interval (every fix is a node; the RK4 midpoints from the cubic Hermite interpolant of the nominal's r, v),
with the point-mass gradient G = GM (3 r r^T / r^5 - I / r^3). The harmonics change G by ~18 % at 30 km,
so dr/dx0 is off by a few % after hours (printed: against the FMU's own response to a 1 m offset in x0, and
with the polyhedron's gradient by central differences, h = 1 m, instead); but the formal errors then move by
< 0.1 % (printed), so the point mass is enough for the state transition. Information: (1 - dropout) / sigma^2
sum_k H_k^T H_k over the fixes, H_k = dr(t_k)/dp (a body-frame fix of 1 m per axis is 1 m per axis in N);
inverted in units of [1 m, 1 mm/s, |a_srp|, the prior sigmas], "not invertible" beyond condition 1e14.

    python -m benchmarks.small_body_field_information [--degrees 4 6 8 10] [--arcs 3 6 12 24] [--quick]
        [--seeds 3] [--runs RUN_DIR ...] [--no-navigation]

The navigation against the state's bound (issue 30): the same Fisher information read for the *state* with a
co-estimated degree-8 field (:func:`state_bound`: at each control node from the fixes up to it, the bound of
a causal estimator such as the navigation filter, and from all of the arc's fixes), beside the shipped
navigation's truth-based error over the same arc, both modes of ``eros-terminator`` run as shipped over the
longest arc (``--seeds``) or read from saved run folders (``--runs``, e.g. the 48 h runs; the arc is theirs),
rms per axis over the after-approach nodes and over the last quarter (the judged window when the arc reaches
it).

Outputs (table as JSON and CSV) go to ``--out`` (default ``benchmarks/results/small_body_field_information``,
ignored by git).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from scipy.special import roots_jacobi, roots_legendre

from controllers.kernel.harmonics import Coefficient, coefficient_list, field_basis, kaula_sigma, rotate_z
from cosim.config import load_scenario
from cosim.master.assembly import Mission
from cosim.master.bodies import SmallBody
from cosim.world.reference import ReferenceTrajectory, natural_reference
from cosim.world.small_body import ASTRONOMICAL_UNIT, SOLAR_PRESSURE_1AU
from fmu.tools import polyhedron as P
from fmu.tools.polyhedron_c import CPolyhedron, compile_library

SCENARIO = "eros-terminator"
DEGREES = (4, 6, 8, 10)
ARCS_H = (3.0, 6.0, 12.0, 24.0)
NEEDED = 1e-8  # m/s^2: the field knowledge the terminator's delta-v near its SRP floor needs
SINGULAR_CONDITION = 1e14  # beyond it, rounding (eps cond ~ 2 %) moves the weakest direction: "not invertible"
KAULA_DEGREE = 10  # the Kaula constant is fitted to the mesh's degrees 2..10, whatever degrees are studied
GRADIENT_STEP_M = 1.0
OFFSET_M, STM_CHECK_H = 1.0, 3.0  # the initial offset and the span of the variational equations' check
NAVIGATION_DEGREE = 8  # the field co-estimated in the state's bound (the shipped in-flight estimate's degree)
GM_SUN = 1.32712440018e20  # m^3/s^2, as the SmallBodyTruth FMU (smallbody_core.h)
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "small_body_field_information"


# --- the field basis: the flight software's own (controllers.kernel.harmonics) -------------------------------
def _interior_table(p: np.ndarray, nmax: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Interior V_nm, W_nm (nmax+1, nmax+1, K) = (r/R)^n P_nm {cos, sin} m lambda at points p (K, 3), by the
    exterior table's Cartesian recursions (Montenbruck & Gill 2000, eqs. 3.29-3.31, P_nm without the
    Condon-Shortley phase) with (x', y', z') = p / R and rho = r^2 / R^2, V_00 = 1."""
    r2 = np.einsum("ij,ij->i", p, p)
    rho = r2 / radius**2
    x, y, z = (p[:, i] / radius for i in range(3))
    V = np.zeros((nmax + 1, nmax + 1, len(p)))
    W = np.zeros_like(V)
    V[0, 0] = 1.0
    for m in range(nmax + 1):
        if m > 0:
            V[m, m] = (2 * m - 1) * (x * V[m - 1, m - 1] - y * W[m - 1, m - 1])
            W[m, m] = (2 * m - 1) * (x * W[m - 1, m - 1] + y * V[m - 1, m - 1])
        for n in range(m + 1, nmax + 1):
            older = (n + m - 1) * rho * V[n - 2, m] if n - 2 >= m else 0.0
            V[n, m] = ((2 * n - 1) * z * V[n - 1, m] - older) / (n - m)
            older = (n + m - 1) * rho * W[n - 2, m] if n - 2 >= m else 0.0
            W[n, m] = ((2 * n - 1) * z * W[n - 1, m] - older) / (n - m)
    return V, W


# --- the mesh's exact coefficients --------------------------------------------------------------------------
def _tetrahedron_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric points (q, 3) and weights (q,) exact for polynomials of ``degree`` on the unit tetrahedron
    (volume 1/6): Stroud's conical product, xi = (u, v(1-u), w(1-u)(1-v)), Gauss-Jacobi in u (weight (1-u)^2)
    and v (weight 1-v), Gauss-Legendre in w; k points each are exact to degree 2k - 1."""
    k = degree // 2 + 1
    (tu, wu), (tv, wv), (tw, ww) = roots_jacobi(k, 2.0, 0.0), roots_jacobi(k, 1.0, 0.0), roots_legendre(k)
    u, v, w = np.meshgrid((1 + tu) / 2, (1 + tv) / 2, (1 + tw) / 2, indexing="ij")
    weight = np.einsum("i,j,k->ijk", wu / 8, wv / 4, ww / 2).ravel()
    u, v, w = u.ravel(), v.ravel(), w.ravel()
    return np.column_stack([u, v * (1 - u), w * (1 - u) * (1 - v)]), weight


def mesh_harmonics(mesh: P.Mesh, degree: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Unnormalised C_nm, S_nm (degree+1, degree+1) of the uniform-density mesh about its origin:
    C_nm = (2 - delta_m0) (n-m)!/(n+m)! <(r/R)^n P_nm {cos, sin} m lambda> (the volume average), the
    convention of ``fmu.tools.polyhedron.harmonic_coefficients``; each face (a, b, c) spans the tetrahedron
    with the origin, of signed Jacobian det[a b c]."""
    points, weights = _tetrahedron_rule(degree)
    v = np.asarray(mesh.vertices, float)
    faces = np.asarray(mesh.faces, int)
    c_sum = np.zeros((degree + 1, degree + 1))
    s_sum = np.zeros_like(c_sum)
    volume = 0.0
    for start in range(0, len(faces), 200):  # chunks keep the (n, m, points) table small
        tri = v[faces[start : start + 200]]  # (f, 3 vertices, 3 coordinates)
        det = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
        x = np.einsum("qk,fkc->fqc", points, tri).reshape(-1, 3)
        w = (det[:, None] * weights[None, :]).ravel()
        V, W = _interior_table(x, degree, radius)
        c_sum += V @ w
        s_sum += W @ w
        volume += float(det.sum()) / 6.0
    n, m = np.meshgrid(np.arange(degree + 1), np.arange(degree + 1), indexing="ij")
    factor = np.zeros_like(c_sum)
    for i, j in zip(n.ravel(), m.ravel(), strict=True):
        if j <= i:
            factor[i, j] = (1 if j == 0 else 2) * math.factorial(i - j) / math.factorial(i + j)
    return factor * c_sum / volume, factor * s_sum / volume


def coefficient_values(c: np.ndarray, s: np.ndarray, coefficients: Sequence[Coefficient]) -> np.ndarray:
    return np.array([(c if kind == "C" else s)[n, m] for kind, n, m in coefficients])


def kaula_fit(c: np.ndarray, s: np.ndarray, degree: int) -> tuple[float, dict[int, float]]:
    """K of sigma_n = K / n^2 matched to the mean power, K^2 = mean_n (n^2 sigma_n)^2 (n = 2..degree), and the
    degree rms sigma_n of the fully normalised coefficients, sigma_n^2 = sum_m (C̄_nm^2 + S̄_nm^2) / (2n + 1)."""
    sigma = {}
    for n in range(2, degree + 1):
        power = sum((c[n, m] ** 2 + s[n, m] ** 2) / P.normalisation(n, m) ** 2 for m in range(n + 1))
        sigma[n] = math.sqrt(power / (2 * n + 1))
    return math.sqrt(float(np.mean([(n * n * v) ** 2 for n, v in sigma.items()]))), sigma


# --- the nominal -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Nominal:
    """The scenario's natural reference at the fix times, and what the analysis takes from the scenario."""

    t: np.ndarray  # (M,) [s]
    r: np.ndarray  # (M, 3) [m], N frame
    v: np.ndarray  # (M, 3) [m/s]
    a_natural: np.ndarray  # (M, 3) [m/s^2]: the FMU's field + solar tide along the reference
    sun: np.ndarray  # (M, 3) [m]: the Sun's position in N (the body's Sun line at its distance)
    theta0: float
    omega: float
    gm: float
    radius: float
    srp: float  # |a_srp| [m/s^2] in sunlight: P_sun Cr A / m
    sigma_m: float
    dropout: float

    @property
    def step(self) -> float:
        return float(self.t[1] - self.t[0])

    def theta(self, t: np.ndarray) -> np.ndarray:
        return self.theta0 + self.omega * np.asarray(t, float)


def _mission(plant_path: Path) -> tuple[Mission, SmallBody]:
    mission = Mission.assemble(load_scenario(SCENARIO), Path(plant_path))
    if not isinstance(mission.body, SmallBody):
        raise TypeError(f"{SCENARIO}: expected a small-body mission, got {type(mission.body).__name__}")
    return mission, mission.body


def natural_states(plant_path: Path, x0: np.ndarray, step: float, n_nodes: int) -> ReferenceTrajectory:
    """The natural trajectory from x0 with the scenario's plant parameters (``Mission.reference``'s way)."""
    mission, _ = _mission(plant_path)
    return natural_reference(plant_path, x0, step, n_nodes, mission.plant_parameters(x0, commissioning=False))


def nominal_trajectory(plant_path: Path, hours: float, step_s: float | None = None) -> Nominal:
    """The scenario's natural reference (as ``Mission.reference``, but at the fix interval) over ``hours``."""
    mission, body = _mission(plant_path)
    sc = mission.scenario
    step = float(step_s or sc.sensor.interval_s)
    n_nodes = round(hours * 3600.0 / step) + 1
    ref = natural_states(plant_path, mission.reference_start(), step, n_nodes)
    theta0, omega = body.rotation()
    craft = sc.spacecraft
    assert ref.acceleration is not None  # a natural reference carries the applied acceleration
    t = step * np.arange(n_nodes)
    # the Sun's distance from the solar pressure the body was given, P = P_1AU (AU / d)^2
    distance = ASTRONOMICAL_UNIT * math.sqrt(SOLAR_PRESSURE_1AU / body.truth.solar_pressure)
    return Nominal(
        t=t,
        r=ref.states[:, :3].copy(),
        v=ref.states[:, 3:].copy(),
        a_natural=ref.acceleration,
        sun=distance * body.sun.direction(t),
        theta0=theta0,
        omega=omega,
        gm=body.truth.mu,
        radius=body.truth.equatorial_radius,
        srp=body.truth.solar_pressure * craft.reflectivity_coefficient * craft.srp_area_m2 / craft.mass_kg,
        sigma_m=sc.sensor.sigma_position_m,
        dropout=sc.sensor.dropout_probability,
    )


def solar_tide(r: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """GM_sun ((s - r)/|s - r|^3 - s/|s|^3), the Sun's tidal acceleration (K, 3) [m/s^2]."""
    d = sun - r
    return GM_SUN * (d / np.linalg.norm(d, axis=1)[:, None] ** 3 - sun / np.linalg.norm(sun, axis=1)[:, None] ** 3)


def hermite_midpoints(nominal: Nominal) -> np.ndarray:
    """r at the interval midpoints from the cubic Hermite interpolant of (r, v): (r0 + r1)/2 + h (v0 - v1)/8."""
    h = nominal.step
    return 0.5 * (nominal.r[:-1] + nominal.r[1:]) + h / 8.0 * (nominal.v[:-1] - nominal.v[1:])


class TruthField:
    """The C polyhedron (the module the FMU flies) on the Eros-like mesh, evaluated in the body frame."""

    def __init__(self, mesh: P.Mesh, gm: float):
        props = P.mass_properties(mesh.vertices, mesh.faces)
        self._tmp = tempfile.TemporaryDirectory(prefix="polyhedron-")
        library = compile_library(Path(self._tmp.name), "-O3")
        self.poly = CPolyhedron(library, mesh.vertices, mesh.faces, gm / props.volume)

    def acceleration(self, r_body: np.ndarray) -> np.ndarray:
        return np.array([self.poly.gravity(x)[0] for x in r_body])

    def gradient(self, r_body: np.ndarray, h: float = GRADIENT_STEP_M) -> np.ndarray:
        """d a / d r (K, 3, 3) by central differences (relative truncation ~ (h / distance)^2 ~ 1e-8)."""
        out = np.empty((len(r_body), 3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            out[:, :, j] = (self.acceleration(r_body + e) - self.acceleration(r_body - e)) / (2 * h)
        return out

    def close(self) -> None:
        self.poly.close()
        self._tmp.cleanup()


def point_mass_gradient(r: np.ndarray, gm: float) -> np.ndarray:
    """GM (3 r r^T / r^5 - I / r^3) (K, 3, 3)."""
    d = np.linalg.norm(r, axis=1)[:, None, None]
    return gm * (3.0 * np.einsum("ki,kj->kij", r, r) / d**5 - np.eye(3) / d**3)


# --- the variational equations and the information -------------------------------------------------------
def position_partials(
    step: float, g_nodes: np.ndarray, g_mid: np.ndarray, f_nodes: np.ndarray, f_mid: np.ndarray
) -> np.ndarray:
    """dr(t_k)/dp (M, 3, P) for p = [r0, v0, the dynamic parameters] (:func:`state_partials`' first rows)."""
    return state_partials(step, g_nodes, g_mid, f_nodes, f_mid, rows=3)


def state_partials(
    step: float, g_nodes: np.ndarray, g_mid: np.ndarray, f_nodes: np.ndarray, f_mid: np.ndarray, rows: int = 6
) -> np.ndarray:
    """d[r; v](t_k)/dp (M, rows, P) for p = [r0, v0, the dynamic parameters]: RK4 at ``step`` of
    d/dt [S_r; S_v] = [S_v; G S_r + F], S(0) = [I 0], with G (gradient) and F = d a / d p (3, P) at the
    nodes and the midpoints; ``rows = 3`` keeps dr/dp only."""
    n_par = f_nodes.shape[2]
    s = np.zeros((6, n_par))
    s[:, :6] = np.eye(6)
    out = np.empty((len(f_nodes), rows, n_par))
    out[0] = s[:rows]

    def rate(s: np.ndarray, g: np.ndarray, f: np.ndarray) -> np.ndarray:
        return np.vstack([s[3:], g @ s[:3] + f])

    for k in range(len(f_nodes) - 1):
        k1 = rate(s, g_nodes[k], f_nodes[k])
        k2 = rate(s + 0.5 * step * k1, g_mid[k], f_mid[k])
        k3 = rate(s + 0.5 * step * k2, g_mid[k], f_mid[k])
        k4 = rate(s + step * k3, g_nodes[k + 1], f_nodes[k + 1])
        s = s + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = s[:rows]
    return out


def forcing(basis_n: np.ndarray) -> np.ndarray:
    """d a / d p (K, 3, 6 + 3 + p): zero for the initial state, I for the constant acceleration, the basis."""
    k = len(basis_n)
    return np.concatenate([np.zeros((k, 3, 6)), np.broadcast_to(np.eye(3), (k, 3, 3)), basis_n], axis=2)


@dataclass(frozen=True)
class ArcNormals:
    """Sums over the fixes 0..end of H_k^T H_k and J_k^T J_k, and J at the end, in the scaled parameters."""

    end: int
    hth: np.ndarray
    jtj: np.ndarray
    j_end: np.ndarray


def arc_normals(h: np.ndarray, j: np.ndarray, scale: np.ndarray, ends: Sequence[int]) -> list[ArcNormals]:
    """h, j (M, 3, P): position and acceleration partials; scale (P,): the parameters' units (the information is
    inverted in p / scale, where it is well scaled). A lower degree's normals are the leading block."""
    hs, js = h * scale, j * scale
    hth, jtj = np.zeros((len(scale), len(scale))), np.zeros((len(scale), len(scale)))
    out, done = [], 0
    for end in sorted(ends):
        hth = hth + np.einsum("kip,kiq->pq", hs[done : end + 1], hs[done : end + 1])
        jtj = jtj + np.einsum("kip,kiq->pq", js[done : end + 1], js[done : end + 1])
        out.append(ArcNormals(end, hth, jtj, js[end]))
        done = end + 1
    return out


@dataclass(frozen=True)
class FormalError:
    rms: float | None  # per axis, rms over the arc's fixes [m/s^2]; None where the information is singular
    end: float | None  # per axis, at the arc's last fix [m/s^2]
    condition: float  # of the scaled information (prior included)


def formal_error(arc: ArcNormals, n_par: int, weight: float, prior: np.ndarray) -> FormalError:
    """C = (weight H^T H + prior)^-1 over the first n_par parameters; sigma_a^2 = trace(J C J^T) / 3, its mean
    over the arc trace(C sum J^T J) / (3 n)."""
    info = weight * arc.hth[:n_par, :n_par] + np.diag(prior[:n_par])
    values, vectors = np.linalg.eigh(info)
    condition = float(values[-1] / values[0]) if values[0] > 0 else math.inf
    if condition > SINGULAR_CONDITION:
        return FormalError(None, None, condition)
    cov = (vectors / values) @ vectors.T
    je = arc.j_end[:, :n_par]
    return FormalError(
        rms=math.sqrt(float(np.sum(cov * arc.jtj[:n_par, :n_par])) / (3 * (arc.end + 1))),
        end=math.sqrt(float(np.trace(je @ cov @ je.T)) / 3),
        condition=condition,
    )


# --- the study ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DegreeRow:
    degree: int
    n_coefficients: int
    truncation: float  # rms per axis of (truth - point mass) minus its degree-N least-squares fit [m/s^2]
    tail: float  # rms per axis of (truth - point mass) minus the mesh's exact degree-2..N field [m/s^2]
    kaula: list[FormalError]
    no_prior: list[FormalError]
    kaula_truth_gradient: list[FormalError] | None  # the same with the polyhedron's gradient


@dataclass(frozen=True)
class Study:
    arcs_h: tuple[float, ...]
    step_s: float
    frame_check: float  # rms of a_polyhedron - a_natural per axis [m/s^2]: the solar tide
    frame_check_tide: float  # rms of a_polyhedron + a_tide - a_natural per axis [m/s^2]: ~0
    a_natural_rms: float
    non_point_mass_rms: float
    srp: float
    kaula_k: float
    degree_sigma: dict[int, float]
    library_check: dict[str, float]
    stm_check: dict[str, float]  # rms relative error of dr/dx0 against the FMU, per gradient
    harmonics_check: float
    rows: list[DegreeRow]


def rms(values: np.ndarray) -> float:
    """rms per component."""
    return math.sqrt(float(np.mean(np.square(values))))


def library_check(
    t: np.ndarray, r: np.ndarray, gm: float, radius: float, theta0: float, omega: float
) -> dict[str, float]:
    """max_k |a_basis - a_library| / |a_library| at (t, r_N) for the library's c20, c22, c40, c42, c44 fields
    with the mesh's coefficients (``controllers.kernel.small_body_library``, its own Cartesian forms) against
    the basis columns times the same coefficients."""
    from controllers.kernel.library import SindyModel
    from controllers.kernel.small_body_library import small_body_library, small_body_terms
    from cosim.world.small_body import mesh_constants

    body = replace(
        mesh_constants(gm=gm, reference_radius=radius, rotation_angle0=theta0), rotation_rate=omega, name="mesh"
    )
    theta = theta0 + omega * np.asarray(t, float)
    r_body = rotate_z(-theta, r[:, :, None])[:, :, 0]
    states = np.hstack([r, np.zeros_like(r)])
    out = {}
    for n, m in ((2, 0), (2, 2), (4, 0), (4, 2), (4, 4)):
        name = f"c{n}{m}"
        lib = small_body_library(body, terms=small_body_terms(("gravity", name)))
        a_lib = SindyModel.from_terms(lib, {name: lib.theoretical_coefficients(body)[lib.index(name)]}).predict_si(
            states, t
        )
        a_basis = rotate_z(theta, field_basis(r_body, [("C", n, m)], gm, radius))[:, :, 0] * getattr(body, name)
        out[name.upper()] = float(np.max(np.linalg.norm(a_basis - a_lib, axis=1) / np.linalg.norm(a_lib, axis=1)))
    return out


def analyse(
    plant_path: Path,
    degrees: Sequence[int] = DEGREES,
    arcs_h: Sequence[float] = ARCS_H,
    step_s: float | None = None,
    gradient_check: bool = True,
    progress: Callable[[str], None] = lambda text: None,
) -> Study:
    degrees, arcs_h = sorted(degrees), sorted(arcs_h)
    nmax = degrees[-1]
    started = time.perf_counter()

    def say(text: str) -> None:
        progress(f"  [{time.perf_counter() - started:6.1f} s] {text}")

    nominal = nominal_trajectory(plant_path, arcs_h[-1], step_s)
    say(f"natural reference: {arcs_h[-1]:g} h at {nominal.step:g} s ({len(nominal.t)} nodes, SmallBodyTruth FMU)")
    mesh = P.eros_like_mesh()
    truth = TruthField(mesh, nominal.gm)
    theta = nominal.theta(nominal.t)
    r_body = rotate_z(-theta, nominal.r[:, :, None])[:, :, 0]
    try:
        a_body = truth.acceleration(r_body)
        g_truth = None
        if gradient_check:
            g_body = truth.gradient(r_body)
            # G_N = R G_B R^T
            g_truth = rotate_z(theta, np.swapaxes(rotate_z(theta, g_body), 1, 2))
    finally:
        truth.close()
    a_poly = rotate_z(theta, a_body[:, :, None])[:, :, 0]
    say("polyhedron along the orbit" + (" (and its gradient)" if gradient_check else ""))
    frame = rms(a_poly - nominal.a_natural)
    frame_tide = rms(a_poly + solar_tide(nominal.r, nominal.sun) - nominal.a_natural)
    point_mass = -nominal.gm * r_body / np.linalg.norm(r_body, axis=1)[:, None] ** 3
    beyond = a_body - point_mass  # the non-point-mass field, body frame

    # the basis of the largest degree in N; every lower degree's parameters are a prefix of it
    coefficients = coefficient_list(nmax)
    basis_b = field_basis(r_body, coefficients, nominal.gm, nominal.radius)
    basis_n = rotate_z(theta, basis_b)
    r_mid = hermite_midpoints(nominal)
    t_mid = nominal.t[:-1] + 0.5 * nominal.step
    theta_mid = nominal.theta(t_mid)
    r_mid_b = rotate_z(-theta_mid, r_mid[:, :, None])[:, :, 0]
    basis_mid = rotate_z(theta_mid, field_basis(r_mid_b, coefficients, nominal.gm, nominal.radius))
    f_nodes, f_mid = forcing(basis_n), forcing(basis_mid)
    g_nodes, g_mid = point_mass_gradient(nominal.r, nominal.gm), point_mass_gradient(r_mid, nominal.gm)
    partials = position_partials(nominal.step, g_nodes, g_mid, f_nodes, f_mid)
    partials_truth = None
    if g_truth is not None:  # midpoints: linear between the nodes (good to ~1e-5 at 10 s steps)
        partials_truth = position_partials(nominal.step, g_truth, 0.5 * (g_truth[:-1] + g_truth[1:]), f_nodes, f_mid)
    say(f"sensitivities: RK4 at {nominal.step:g} s, {f_nodes.shape[2]} parameters")
    stm_check = {}
    if partials_truth is not None:  # the FMU's own response to 1 m in x0, over the first 3 h at most
        n_check = min(len(nominal.t), round(STM_CHECK_H * 3600.0 / nominal.step) + 1)
        x0 = np.concatenate([nominal.r[0] + [OFFSET_M, 0.0, 0.0], nominal.v[0]])
        moved = (natural_states(plant_path, x0, nominal.step, n_check).states[:, :3] - nominal.r[:n_check]) / OFFSET_M
        for label, h in (("point mass", partials), ("polyhedron", partials_truth)):
            stm_check[label] = rms(moved - h[:n_check, :, 0]) / rms(moved)
        say(f"variational equations vs the FMU's response to {OFFSET_M:g} m in x0 ({STM_CHECK_H:g} h)")

    c_mesh, s_mesh = mesh_harmonics(mesh, max(nmax, KAULA_DEGREE), nominal.radius)
    exact4 = P.harmonic_coefficients(mesh.vertices, mesh.faces, nominal.radius)
    harmonics_check = max(
        abs((c_mesh if key[0] == "C" else s_mesh)[int(key[1]), int(key[2])] - value) / abs(exact4["C20"])
        for key, value in exact4.items()
        if key[0] in "CS" and int(key[1]) >= 2
    )
    kaula_k, degree_sigma = kaula_fit(c_mesh, s_mesh, KAULA_DEGREE)
    prior_sigma = kaula_sigma(coefficients, kaula_k)
    truth_values = coefficient_values(c_mesh, s_mesh, coefficients)
    say(f"mesh harmonics to degree {max(nmax, KAULA_DEGREE)} (quadrature), Kaula K = {kaula_k:.3g}")

    ends = [round(h * 3600.0 / nominal.step) for h in arcs_h]
    weight = (1.0 - nominal.dropout) / nominal.sigma_m**2
    # units: 1 m, 1 mm/s, the SRP for the constant acceleration, the Kaula sigma for each coefficient
    scale = np.concatenate([np.ones(3), np.full(3, 1e-3), np.full(3, nominal.srp), prior_sigma])
    kaula = np.concatenate([np.zeros(9), np.ones(len(coefficients))])
    normals = arc_normals(partials, f_nodes, scale, ends)
    normals_truth = None if partials_truth is None else arc_normals(partials_truth, f_nodes, scale, ends)
    say("information matrices")
    rows = []
    for degree in degrees:
        p = len(coefficient_list(degree))
        fit_matrix = basis_b[:, :, :p].reshape(-1, p)
        solution, *_ = np.linalg.lstsq(fit_matrix, beyond.reshape(-1), rcond=None)
        rows.append(
            DegreeRow(
                degree=degree,
                n_coefficients=p,
                truncation=rms(beyond.reshape(-1) - fit_matrix @ solution),
                tail=rms(beyond.reshape(-1) - fit_matrix @ truth_values[:p]),
                kaula=[formal_error(a, 9 + p, weight, kaula) for a in normals],
                no_prior=[formal_error(a, 9 + p, weight, 0.0 * kaula) for a in normals],
                kaula_truth_gradient=None
                if normals_truth is None
                else [formal_error(a, 9 + p, weight, kaula) for a in normals_truth],
            )
        )
    say("truncation fits and formal errors")
    return Study(
        arcs_h=tuple(arcs_h),
        step_s=nominal.step,
        frame_check=frame,
        frame_check_tide=frame_tide,
        a_natural_rms=rms(nominal.a_natural),
        non_point_mass_rms=rms(beyond),
        srp=nominal.srp,
        kaula_k=kaula_k,
        degree_sigma=degree_sigma,
        library_check=library_check(
            nominal.t[::10], nominal.r[::10], nominal.gm, nominal.radius, nominal.theta0, nominal.omega
        ),
        harmonics_check=harmonics_check,
        stm_check=stm_check,
        rows=rows,
    )


# --- the state's bound, against the shipped navigation -------------------------------------------------------
@dataclass(frozen=True)
class StateBound:
    """The formal 1-sigma of the state along the arc, per axis, from the fixes with the field co-estimated.

    ``filtered``: at each node from the fixes up to it (what a causal estimator, such as the navigation filter,
    could know there); ``smoothed``: from every fix of the arc (a batch over the whole arc)."""

    t: np.ndarray  # (K,) the nodes [s]
    degree: int
    prior_position_m: float
    prior_velocity_m_s: float
    prior_acceleration_m_s2: float
    filtered_position: np.ndarray  # (K,) [m]
    filtered_velocity: np.ndarray  # (K,) [m/s]
    smoothed_position: np.ndarray
    smoothed_velocity: np.ndarray


def state_bound(
    plant_path: Path,
    hours: float,
    degree: int = 8,
    node_step_s: float = 60.0,
    prior_position_m: float = 1.0,
    prior_velocity_m_s: float = 1e-3,
    prior_acceleration_m_s2: float = 1e-6,
    step_s: float | None = None,
) -> StateBound:
    """The Fisher bound of the state along the scenario's natural reference over ``hours``, at nodes every
    ``node_step_s`` (the control nodes): parameters [r0, v0, a constant acceleration, the degree-N field] as in
    :func:`analyse`, the fixes' information, the Kaula prior on the coefficients, a prior on the initial state
    (the navigation's hand-over: ``prior_*``, 1 m and 1 mm/s as the scenario's) and on the constant acceleration
    (the navigation's sigma_m, 1e-6 m/s^2: without one it is undetermined before the fixes have seen it).
    sigma^2 per axis at node k is trace(S_k C S_k^T) / 3 over its position or velocity rows,
    S_k = d[r; v](t_k)/dp; C from the fixes up to t_k (filtered) or from all of them (smoothed)."""
    nominal = nominal_trajectory(plant_path, hours, step_s)
    coefficients = coefficient_list(degree)
    theta = nominal.theta(nominal.t)
    r_body = rotate_z(-theta, nominal.r[:, :, None])[:, :, 0]
    basis_n = rotate_z(theta, field_basis(r_body, coefficients, nominal.gm, nominal.radius))
    r_mid = hermite_midpoints(nominal)
    theta_mid = nominal.theta(nominal.t[:-1] + 0.5 * nominal.step)
    r_mid_b = rotate_z(-theta_mid, r_mid[:, :, None])[:, :, 0]
    basis_mid = rotate_z(theta_mid, field_basis(r_mid_b, coefficients, nominal.gm, nominal.radius))
    partials = state_partials(
        nominal.step,
        point_mass_gradient(nominal.r, nominal.gm),
        point_mass_gradient(r_mid, nominal.gm),
        forcing(basis_n),
        forcing(basis_mid),
    )
    mesh = P.eros_like_mesh()
    kaula_k, _ = kaula_fit(*mesh_harmonics(mesh, KAULA_DEGREE, nominal.radius), KAULA_DEGREE)
    # scaled parameters: 1 m, 1 mm/s, the SRP, the Kaula sigmas; the prior information in them
    scale = np.concatenate([np.ones(3), np.full(3, 1e-3), np.full(3, nominal.srp), kaula_sigma(coefficients, kaula_k)])
    prior = np.concatenate(
        [
            np.full(3, (1.0 / prior_position_m) ** 2),
            np.full(3, (1e-3 / prior_velocity_m_s) ** 2),
            np.full(3, (nominal.srp / prior_acceleration_m_s2) ** 2),
        ]
    )
    prior = np.concatenate([prior, np.ones(len(coefficients))])
    weight = (1.0 - nominal.dropout) / nominal.sigma_m**2
    scaled = partials * scale
    stride = max(1, round(node_step_s / nominal.step))
    nodes = np.arange(0, len(nominal.t), stride)

    def sigmas(cov: np.ndarray, k: int) -> tuple[float, float]:
        c = scaled[k] @ cov @ scaled[k].T
        return math.sqrt(np.trace(c[:3, :3]) / 3.0), math.sqrt(np.trace(c[3:, 3:]) / 3.0)

    info, done = np.diag(prior), 0
    filtered = []
    for k in nodes:
        h = scaled[done : k + 1, :3]
        info = info + weight * np.einsum("kip,kiq->pq", h, h)
        done = k + 1
        filtered.append(sigmas(np.linalg.inv(info), k))
    h = scaled[done:, :3]
    cov = np.linalg.inv(info + weight * np.einsum("kip,kiq->pq", h, h))
    smoothed = [sigmas(cov, k) for k in nodes]
    fr, fv = np.array(filtered).T
    sr, sv = np.array(smoothed).T
    return StateBound(
        nominal.t[nodes], degree, prior_position_m, prior_velocity_m_s, prior_acceleration_m_s2, fr, fv, sr, sv
    )


@dataclass(frozen=True)
class FlownRun:
    """One mode of one run of the scenario: its control-node signals and its delta-v ratio after the approach."""

    seed: int
    mode: str
    signals: dict[str, np.ndarray]  # time_s, r_true, v_true, r_estimate, v_estimate
    dv_ratio_after_approach: float


def shipped_runs(seeds: Sequence[int], hours: float, out: Path) -> list[FlownRun]:
    """Both modes of ``eros-terminator`` as shipped over ``hours``, one run per seed."""
    from cosim.runner import run

    runs = []
    for seed in seeds:
        result = run(SCENARIO, seed=seed, duration_h=hours, out_dir=out / "runs", progress=False, record=False)
        for mode, series in result.series.items():
            signals = {k: series.column(k) for k in ("time_s", "r_true", "v_true", "r_estimate", "v_estimate")}
            runs.append(FlownRun(seed, mode, signals, result.metrics[mode].delta_v_floor_ratio_after_approach))
    return runs


def saved_runs(folders: Sequence[Path]) -> list[FlownRun]:
    """Both modes of saved ``eros-terminator`` run folders (``series.npz``, ``metrics.json``, ``scenario.toml``)."""
    from cosim.outputs.metrics import metrics_from_json
    from cosim.outputs.series_io import SERIES_FILE, load_series

    runs = []
    for folder in folders:
        sc = load_scenario(Path(folder) / "scenario.toml")
        if sc.name != SCENARIO:
            raise ValueError(f"{folder}: a run of {sc.name!r}, not of {SCENARIO!r}")
        saved = load_series(Path(folder) / SERIES_FILE)
        metrics = metrics_from_json(json.loads((Path(folder) / "metrics.json").read_text()))
        for mode in saved.modes:
            runs.append(
                FlownRun(sc.scenario.seed, mode, saved.signals[mode], metrics[mode].delta_v_floor_ratio_after_approach)
            )
    return runs


def navigation_against_bound(
    bound: StateBound, runs: Sequence[FlownRun], windows_h: Sequence[tuple[float, float]]
) -> list[dict]:
    """The navigation's truth-based error (rms per axis of estimate - truth over the control nodes of each
    window) against the bound's rms over the same nodes."""
    rows = []
    for flown in runs:
        t = flown.signals["time_s"]
        for start_h, end_h in windows_h:
            sel = (t >= start_h * 3600.0 - 1e-6) & (t <= end_h * 3600.0 + 1e-6)
            k = np.searchsorted(bound.t, t[sel] - 1e-6)
            if k.size == 0 or k[-1] >= len(bound.t) or not np.allclose(bound.t[k], t[sel]):
                raise ValueError(f"seed {flown.seed}: the bound's nodes are not the run's control nodes")
            error_r = flown.signals["r_estimate"][sel] - flown.signals["r_true"][sel]
            error_v = flown.signals["v_estimate"][sel] - flown.signals["v_true"][sel]
            row = {
                "seed": flown.seed,
                "mode": flown.mode,
                "from_h": start_h,
                "to_h": end_h,
                "navigation_position_m": rms(error_r),
                "navigation_velocity_m_s": rms(error_v),
                "bound_filtered_position_m": rms(bound.filtered_position[k]),
                "bound_filtered_velocity_m_s": rms(bound.filtered_velocity[k]),
                "bound_smoothed_velocity_m_s": rms(bound.smoothed_velocity[k]),
                "dv_ratio_after_approach": flown.dv_ratio_after_approach,
            }
            row["velocity_ratio"] = row["navigation_velocity_m_s"] / row["bound_filtered_velocity_m_s"]
            rows.append(row)
    return rows


def print_navigation(bound: StateBound, rows: Sequence[dict]) -> None:
    end = -1
    print(
        f"\nnavigation against the Fisher bound of the state (the same arc: the natural reference, fixes every "
        f"10 s; degree-{bound.degree} field co-estimated with the Kaula prior, a constant acceleration, the hand-over "
        f"prior {bound.prior_position_m:g} m, {1e3 * bound.prior_velocity_m_s:g} mm/s, "
        f"{bound.prior_acceleration_m_s2:g} m/s^2); per axis, rms over the "
        "control nodes of the window; 'filtered': from the fixes up to each node (a causal estimator's bound)"
    )
    print(
        f"  the bound at {bound.t[end] / 3600:g} h: filtered {bound.filtered_position[end]:.3f} m, "
        f"{1e3 * bound.filtered_velocity[end]:.3f} mm/s; smoothed over the whole arc "
        f"{bound.smoothed_position[end]:.3f} m, {1e3 * bound.smoothed_velocity[end]:.3f} mm/s"
    )
    print(
        f"  {'seed':>4} {'mode':<9} {'window':>9} {'nav r [m]':>9} {'bound r':>8} {'nav v [mm/s]':>12} "
        f"{'bound v':>8} {'(smoothed)':>10} {'v / bound':>9} {'dv/floor':>8}"
    )
    for r in rows:
        window = f"{r['from_h']:g}-{r['to_h']:g} h"
        print(
            f"  {r['seed']:>4} {r['mode']:<9} {window:>9} "
            f"{r['navigation_position_m']:9.3f} {r['bound_filtered_position_m']:8.3f} "
            f"{1e3 * r['navigation_velocity_m_s']:12.3f} {1e3 * r['bound_filtered_velocity_m_s']:8.3f} "
            f"{1e3 * r['bound_smoothed_velocity_m_s']:10.3f} {r['velocity_ratio']:9.1f} "
            f"{r['dv_ratio_after_approach']:8.2f}"
        )


# --- output ------------------------------------------------------------------------------------------------
def _cell(e: FormalError) -> str:
    if e.rms is None or e.end is None:
        return f"{f'(cond {e.condition:.0e})':>17}"
    return f"{e.rms:8.1e} ({e.end:6.1e})"


def print_table(study: Study) -> None:
    arcs = " ".join(f"{f'{h:g} h':>17}" for h in study.arcs_h)
    print(
        f"\nformal 1-sigma per axis, rms over the arc (at its end) [m/s^2]; fixes every {study.step_s:g} s; "
        "trunc: degree-N least-squares residual, tail: beyond the mesh's exact degree N"
    )
    print(f"{'N':>3} {'p':>4} {'trunc':>8} {'tail':>8} {'prior':<6} {arcs}")
    for row in study.rows:
        lead = f"{row.degree:>3} {row.n_coefficients:>4} {row.truncation:8.2e} {row.tail:8.2e}"
        print(f"{lead} {'Kaula':<6} " + " ".join(_cell(e) for e in row.kaula))
        print(f"{'':>26} {'none':<6} " + " ".join(_cell(e) for e in row.no_prior))
    per_axis = study.srp / math.sqrt(3)
    print(
        f"compare: SRP |a| {study.srp:.2g} m/s^2 ({per_axis:.2g} per axis); needed ~{NEEDED:.0e} m/s^2 "
        f"(the terminator's delta-v within ~1.1x its SRP floor)"
    )


def _row_dict(row: DegreeRow, arcs_h: Sequence[float]) -> dict:
    def arcs(errors: list[FormalError] | None) -> dict | None:
        if errors is None:
            return None
        # strict JSON has no Infinity: a numerically singular information gets condition null
        return {
            f"{h:g}h": {**asdict(e), "condition": e.condition if math.isfinite(e.condition) else None}
            for h, e in zip(arcs_h, errors, strict=True)
        }

    return {
        "degree": row.degree,
        "n_coefficients": row.n_coefficients,
        "truncation_m_s2": row.truncation,
        "tail_m_s2": row.tail,
        "formal_kaula": arcs(row.kaula),
        "formal_no_prior": arcs(row.no_prior),
        "formal_kaula_polyhedron_gradient": arcs(row.kaula_truth_gradient),
    }


def save(study: Study, out: Path, wall_s: float, navigation: dict | None = None) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    info = {
        "scenario": SCENARIO,
        "fix_interval_s": study.step_s,
        "arcs_h": list(study.arcs_h),
        "frame_check_m_s2": study.frame_check,
        "frame_check_with_tide_m_s2": study.frame_check_tide,
        "non_point_mass_rms_m_s2": study.non_point_mass_rms,
        "srp_m_s2": study.srp,
        "needed_m_s2": NEEDED,
        "kaula_k": study.kaula_k,
        "degree_rms_normalised": {str(n): v for n, v in study.degree_sigma.items()},
        "library_check_relative": study.library_check,
        "harmonics_check_relative": study.harmonics_check,
        "stm_check_relative": study.stm_check,
        "wall_s": wall_s,
        "rows": [_row_dict(row, study.arcs_h) for row in study.rows],
        "navigation_against_state_bound": navigation,
    }
    json_path = out / "field_information.json"
    json_path.write_text(json.dumps(info, indent=2, allow_nan=False) + "\n")
    csv_path = out / "field_information.csv"
    with csv_path.open("w", newline="") as f:
        writer = csv.writer(f)
        header = ["degree", "n_coefficients", "truncation_m_s2", "tail_m_s2"]
        for prior in ("kaula", "no_prior"):
            header += [f"{prior}_{h:g}h_{kind}_m_s2" for h in study.arcs_h for kind in ("rms", "end")]
        writer.writerow(header)
        for row in study.rows:
            cells: list = [row.degree, row.n_coefficients, f"{row.truncation:.4e}", f"{row.tail:.4e}"]
            for errors in (row.kaula, row.no_prior):
                for e in errors:
                    cells += ["", ""] if e.rms is None or e.end is None else [f"{e.rms:.4e}", f"{e.end:.4e}"]
            writer.writerow(cells)
    return json_path, csv_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--degrees", type=int, nargs="+", default=list(DEGREES))
    parser.add_argument("--arcs", type=float, nargs="+", default=list(ARCS_H), help="arc lengths [h]")
    parser.add_argument("--step", type=float, default=None, help="fix interval [s] (default: the scenario's)")
    parser.add_argument("--quick", action="store_true", help="N = 4, 6; arcs 3, 6 h; fixes every 60 s")
    parser.add_argument("--no-gradient-check", action="store_true", help="skip the polyhedron-gradient STM check")
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[3], help="seeds of the shipped runs held against the state's bound"
    )
    parser.add_argument(
        "--runs",
        type=Path,
        nargs="+",
        default=None,
        metavar="RUN_DIR",
        help=f"saved {SCENARIO} run folders to hold against the state's bound (instead of running --seeds; "
        "the bound's arc is theirs)",
    )
    parser.add_argument(
        "--no-navigation",
        action="store_true",
        help="skip the shipped navigation against the state's bound (it runs the scenario over the longest arc)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.quick:
        args.degrees, args.arcs, args.step = [4, 6], [3.0, 6.0], args.step or 60.0
        args.no_navigation = True
    if min(args.degrees) < 2 or min(args.arcs) <= 0:
        parser.error("degrees must be >= 2 and arcs > 0")
    wall0 = time.perf_counter()
    from fmu.build import build_fmu

    plant = build_fmu(fmi_version=3, model="smallbody")
    print(f"{SCENARIO}: formal field knowledge from landmark fixes along the natural 30 km terminator orbit")
    study = analyse(
        plant,
        args.degrees,
        args.arcs,
        args.step,
        gradient_check=not args.no_gradient_check,
        progress=lambda text: print(text, flush=True),
    )
    print(
        f"\nframe check (rms per axis along the orbit): a_polyhedron - a_natural {study.frame_check:.2e} m/s^2, the "
        f"solar tide (a_natural {study.a_natural_rms:.2e});\n  a_polyhedron + a_tide - a_natural "
        f"{study.frame_check_tide:.1e}; the field beyond the point mass {study.non_point_mass_rms:.2e}"
    )
    print(
        "basis vs the library's fields, max relative: "
        + ", ".join(f"{k} {v:.1e}" for k, v in study.library_check.items())
        + f"; quadrature harmonics vs harmonic_coefficients (degree <= 4): {study.harmonics_check:.1e} of |C20|"
    )
    sig = study.degree_sigma
    print(
        f"Kaula prior: sigma(C̄_nm) = K / n^2, K = {study.kaula_k:.3g} (the mesh's degree rms sigma_n; n^2 sigma_n: "
        + ", ".join(f"{n} {n * n * v:.2g}" for n, v in sig.items())
        + ")"
    )
    print_table(study)
    checked = [
        a.rms / b.rms
        for row in study.rows
        if row.kaula_truth_gradient is not None
        for a, b in zip(row.kaula_truth_gradient, row.kaula, strict=True)
        if a.rms is not None and b.rms is not None
    ]
    if checked:
        print(
            f"the variational equations against the FMU's response to {OFFSET_M:g} m in x0 over {STM_CHECK_H:g} h, "
            "rms relative: "
            + ", ".join(f"{k} gradient {v:.1e}" for k, v in study.stm_check.items())
            + f";\n  the polyhedron's gradient instead of the point mass moves the Kaula-prior errors by x "
            f"{min(checked):.4f} .. {max(checked):.4f}"
        )
    navigation: dict | None = None
    if not args.no_navigation:
        sc = load_scenario(SCENARIO)
        runs = saved_runs(args.runs) if args.runs else []
        end = float(max(r.signals["time_s"][-1] for r in runs) / 3600.0) if runs else max(args.arcs)
        bound = state_bound(
            plant,
            end,
            degree=NAVIGATION_DEGREE,
            node_step_s=sc.control.interval_s,
            prior_position_m=sc.navigation.handover_position_sigma_m,
            prior_velocity_m_s=sc.navigation.handover_velocity_sigma_m_s,
            prior_acceleration_m_s2=sc.navigation.unmodelled_acceleration_sigma_m_s2,
            step_s=args.step,
        )
        judged = sc.orbit.judge_from_h if sc.orbit.judge_from_h is not None and end > sc.orbit.judge_from_h else None
        windows = [(sc.orbit.approach_h, end), (judged if judged is not None else 0.75 * end, end)]
        runs = runs or shipped_runs(args.seeds, end, args.out)
        rows = navigation_against_bound(bound, runs, windows)
        print_navigation(bound, rows)
        navigation = {"degree": bound.degree, "rows": rows}
    wall = time.perf_counter() - wall0
    json_path, csv_path = save(study, args.out, wall, navigation)
    print(f"saved {json_path} and {csv_path.name}")
    print(f"\nwall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
