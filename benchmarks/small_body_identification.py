"""Offline identification of the rotating-body library from the small-body truth: the library's upper bound.

Samples the SmallBodyTruth FMU (polyhedron gravity, Werner & Scheeres 1997) through
:class:`cosim.world.plant.FmuPlant` along inclined orbits at 35-50 km, takes the FMU's *truth* gravity
acceleration (``a_gravity``; with SRP and the solar tide on, ``a_natural``) at every communication point,
and fits the rotating-body library (:mod:`controllers.kernel.small_body_library`) by the project's
:class:`~controllers.identification.sindy.BatchSindy` (threshold 0: plain least squares over the chosen
terms). The learned GM, C20, C22, C30, C40, C42, C44 are compared with the mesh's exact coefficients
(:func:`fmu.tools.polyhedron.harmonic_coefficients`), for four libraries: degree 2 (point mass, C20, C22),
degree 2 + C30, degree 2 + degree 4 (C40, C42, C44), and both.

Noise-free, the error is the aliasing of the polyhedron's unmodelled degrees into the library's terms; it is
the best the library can do from that orbit (the upper bound for a fit from navigation). With Gaussian
acceleration noise of sigma per axis and sample, the table gives the formal 1-sigma of least squares,
sigma (Theta^T Theta)^-1/2 propagated to the physical coefficients, checked by 20 noisy fits. Last, SRP and
the solar tide are switched on and the library gets the srp term (the Sun line from the FMU's own
``sun_direction``), against the FMU's degree-2 gravity (gravity inside the library) and the polyhedron.

    python -m benchmarks.small_body_identification [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from controllers.identification.sindy import BatchSindy
from controllers.kernel.library import CandidateLibrary, SindyModel, SpacecraftProperties
from controllers.kernel.small_body_library import gravity_field, small_body_library, small_body_terms
from controllers.kernel.units import SmallBodyConstants
from cosim.world.plant import FmuPlant
from cosim.world.small_body import mesh_constants, plant_constants, plant_sun_line
from fmu.build import build_fmu
from fmu.tools import polyhedron as P

QUIET = {"enable_srp": False, "enable_third_body": False}
STEP_S = 120.0
NOISE_LEVELS = (1e-9, 1e-8, 1e-7)  # m/s^2 per axis and sample
N_REALISATIONS = 20


def circular_start(radius: float, inclination_deg: float) -> dict:
    speed = math.sqrt(P.EROS_GM / radius)
    inc = math.radians(inclination_deg)
    return {"r0": [radius, 0.0, 0.0], "v0": [0.0, speed * math.cos(inc), speed * math.sin(inc)]}


def sample_orbit(fmu, radius: float, inclination_deg: float, n_orbits: float, forces: dict) -> dict:
    """Truth samples every STEP_S seconds over n_orbits periods of the circular orbit of that radius."""
    period = 2.0 * math.pi * math.sqrt(radius**3 / P.EROS_GM)
    n = round(n_orbits * period / STEP_S)
    with FmuPlant(fmu, {**forces, **circular_start(radius, inclination_deg)}) as plant:
        body = plant_constants(plant)
        s_start = plant.read("sun_direction")
        out = plant.propagate(n, STEP_S)
        sun = plant_sun_line(np.array([s_start, plant.read("sun_direction")]), out["time"][[0, -1]])
    return {"t": out["time"], "x": np.hstack([out["r"], out["v"]]), "body": body, "sun": sun, **out}


def _p3m(m: int, s: np.ndarray) -> np.ndarray:
    """Unnormalised associated Legendre functions of degree 3, no Condon-Shortley phase (Heiskanen-Moritz)."""
    c2 = 1.0 - s * s
    return [0.5 * (5 * s**3 - 3 * s), 1.5 * (5 * s * s - 1) * np.sqrt(c2), 15 * s * c2, 15 * c2**1.5][m]


def degree3_acceleration(r_bf: np.ndarray, gm: float, coeffs: dict, radius: float) -> np.ndarray:
    """The full degree-3 acceleration (C30 ... S33) in B, by central differences of the potential (h = 1 m)."""

    def potential(p):
        r = np.linalg.norm(p, axis=1)
        s, lon = p[:, 2] / r, np.arctan2(p[:, 1], p[:, 0])
        total = sum(
            _p3m(m, s) * (coeffs[f"C3{m}"] * np.cos(m * lon) + (coeffs[f"S3{m}"] if m else 0.0) * np.sin(m * lon))
            for m in range(4)
        )
        return gm / r * (radius / r) ** 3 * total

    out = np.empty_like(r_bf)
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        out[:, i] = (potential(r_bf + e) - potential(r_bf - e)) / 2.0
    return out


def to_body(t: np.ndarray, vectors: np.ndarray, body: SmallBodyConstants) -> np.ndarray:
    th = body.rotation_angle0 + body.rotation_rate * t
    c, s = np.cos(th), np.sin(th)
    x, y = vectors[:, 0], vectors[:, 1]
    return np.column_stack([c * x + s * y, -s * x + c * y, vectors[:, 2]])


def rms(v: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.sum(v * v, axis=1))))


_DEGREE = {"c20": 2, "c22": 2, "c30": 3, "c40": 4, "c42": 4, "c44": 4}


def formal_sigma(lib: CandidateLibrary, t: np.ndarray, x: np.ndarray, xi: np.ndarray, sigma: float) -> dict:
    """Formal 1-sigma of the physical coefficients: sigma^2 (Theta^T Theta)^-1 through the Jacobian of
    GM = -xi_g mu_DU, C_nm = xi_nm / (-xi_g) (DU/R)^n (canonical Theta, sigma in canonical units)."""
    u = lib.units
    theta = lib.regression_matrix(u.state_to_canonical(x), u.time_to_canonical(t))
    cov = (sigma / u.acceleration_unit) ** 2 * np.linalg.inv(theta.T @ theta)
    g = lib.index("gravity")
    out = {"mu": math.sqrt(cov[g, g]) * u.mu}
    for name in lib.term_names:
        if name not in _DEGREE:
            continue
        k = lib.index(name)
        scale = lib.context.reference_radius ** _DEGREE[name]
        jac = np.zeros(lib.n_coefficients)
        jac[k] = 1.0 / -xi[g] / scale
        jac[g] = xi[k] / xi[g] ** 2 / scale
        out[name.upper()] = math.sqrt(jac @ cov @ jac)
    return out


def fit(lib: CandidateLibrary, data: dict, accel: np.ndarray) -> SindyModel:
    return BatchSindy(lib, threshold=0.0).fit(data["x"], accel, times_si=data["t"]).model_


def rel(value: float, truth: float) -> str:
    return f"{(value - truth) / abs(truth):+.2e}"


LIBRARIES = {
    "2": ("gravity", "c20", "c22"),
    "2+C30": ("gravity", "c20", "c22", "c30"),
    "2+4": ("gravity", "c20", "c22", "c40", "c42", "c44"),
    "2+C30+4": ("gravity", "c20", "c22", "c30", "c40", "c42", "c44"),
}
KEYS = ("mu", "C20", "C22", "C30", "C40", "C42", "C44")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one radius, one orbit (a smoke run)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    fmu = build_fmu(fmi_version=3, model="smallbody")
    mesh = P.eros_like_mesh()
    truth = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    theory = mesh_constants(mesh)
    exact = {"mu": theory.mu, **{k: truth[k] for k in KEYS[1:]}}
    radii = (40e3,) if args.quick else (35e3, 40e3, 50e3)
    n_orbits, inclination = (1.0 if args.quick else 2.0), 70.0
    print(f"truth: the FMU's polyhedron (a_gravity); mesh coefficients (R = 16 km, unnormalised): GM {theory.mu:.6g},")
    print(f"  C20 {truth['C20']:.6f}, C22 {truth['C22']:.6f}, C30 {truth['C30']:.4e}; C31 {truth['C31']:.2e}, ")
    print(f"  C33 {truth['C33']:.2e}; C40 {truth['C40']:.4e}, C42 {truth['C42']:.4e}, C44 {truth['C44']:.4e}")
    print(f"orbits: circular start, i = {inclination:g} deg, {n_orbits:g} periods, a sample every {STEP_S:g} s")
    print()
    print("noise-free (relative errors of the learned coefficients = aliasing of the unmodelled degrees)")
    print(
        f"{'r km':>4} {'N':>5} {'library':<8} {'GM':>10} {'C20':>10} {'C22':>10} {'C30':>10} "
        f"{'C40':>9} {'C42':>9} {'C44':>9} {'resid':>8}  (learned C40, C42, C44)"
    )
    samples = {}
    for radius in radii:
        data = samples[radius] = sample_orbit(fmu, radius, inclination, n_orbits, QUIET)
        a = data["a_gravity"]
        for label, names in LIBRARIES.items():
            model = fit(small_body_library(theory, terms=small_body_terms(names)), data, a)
            got = gravity_field(model)
            cells = [rel(got[k], exact[k]) if k in got else "-" for k in KEYS]
            resid = rms(a - model.predict_si(data["x"], data["t"]))
            print(
                f"{radius / 1e3:4.0f} {len(a):5d} {label:<8} "
                + " ".join(f"{c:>10}" for c in cells[:4])
                + " "
                + " ".join(f"{c:>9}" for c in cells[4:])
                + f" {resid:8.1e}"
                + ("  " + ", ".join(f"{got[k]:+.3e}" for k in KEYS[4:]) if "C40" in got else "")
            )
    print("  resid: rms |a - a_model| on the fitted samples [m/s^2]")
    print()
    print("the truth beyond the theory degree 2 / beyond the full degree 3 (mesh C3m, S3m), rms [m/s^2]:")
    lib2 = small_body_library(theory, terms=small_body_terms(LIBRARIES["2"]))
    for radius, data in samples.items():
        deg2 = SindyModel(lib2, lib2.theoretical_coefficients(theory)).predict_si(data["x"], data["t"])
        beyond2 = to_body(data["t"], data["a_gravity"] - deg2, data["body"])
        r_bf = to_body(data["t"], data["x"][:, :3], data["body"])
        beyond3 = beyond2 - degree3_acceleration(r_bf, theory.mu, truth, theory.equatorial_radius)
        total = rms(data["a_gravity"])
        print(
            f"  {radius / 1e3:.0f} km: |a| {total:.3e}, beyond 2 {rms(beyond2):.2e} ({rms(beyond2) / total:.2e}), "
            f"beyond 3 {rms(beyond3):.2e} ({rms(beyond3) / total:.2e})"
        )

    data_40 = samples[40e3]
    print()
    print(f"Gaussian acceleration noise at 40 km (sigma per axis and sample, N = {len(data_40['t'])}):")
    print("  formal 1-sigma / |truth| (MC: std of 20 noisy fits / |truth|)")
    print(f"{'':2}{'library':<8} {'sigma':>7} {'GM':>18} {'C20':>18} {'C22':>18}")
    rng = np.random.default_rng(16)
    for label in ("2", "2+4"):
        lib = small_body_library(theory, terms=small_body_terms(LIBRARIES[label]))
        clean = fit(lib, data_40, data_40["a_gravity"])
        for sigma in NOISE_LEVELS:
            formal = formal_sigma(lib, data_40["t"], data_40["x"], clean.coefficients, sigma)
            runs = [
                gravity_field(
                    fit(lib, data_40, data_40["a_gravity"] + sigma * rng.standard_normal((len(data_40["t"]), 3)))
                )
                for _ in range(N_REALISATIONS)
            ]
            spread = {k: float(np.std([r[k] for r in runs], ddof=1)) for k in ("mu", "C20", "C22")}
            cells = [f"{formal[k] / abs(exact[k]):.1e} ({spread[k] / abs(exact[k]):.1e})" for k in ("mu", "C20", "C22")]
            print(f"  {label:<8} {sigma:7.0e} " + " ".join(f"{c:>18}" for c in cells))

    print()
    print("SRP (Cr A/m = 0.013 m^2/kg) and solar tide on, 40 km; the srp term has no shadow")
    craft = SpacecraftProperties(srp_area_to_mass=1.3 * 10.0 / 1000.0)  # the FMU's default Cr, A, m
    for gravity_model, label in ((2, "2"), (1, "2"), (1, "2+4")):
        data = sample_orbit(fmu, 40e3, inclination, n_orbits, {"gravity_model": gravity_model})
        lit = float(np.mean(np.linalg.norm(data["a_srp"], axis=1) > 0.0))
        lib = small_body_library(data["body"], sun=data["sun"], terms=small_body_terms((*LIBRARIES[label], "srp")))
        model = fit(lib, data, data["a_natural"])
        k = lib.index("srp")
        th = lib.theoretical_coefficients(data["body"], craft)[k] * lit
        got = gravity_field(model)
        kind = {1: "polyhedron", 2: "FMU degree 2"}[gravity_model]
        print(
            f"  truth {kind:<12} library {label + '+srp':<8} srp {model.coefficients[k]:+.4e} vs theory x lit "
            f"{th:+.4e} ({rel(model.coefficients[k], th)}, lit {lit:.3f}); "
            + ", ".join(f"{key} {rel(got[key], exact[key])}" for key in ("mu", "C20", "C22"))
        )
        if gravity_model == 1 and label == "2+4":
            print("  " + model.equations(precision=6).replace("\n", "\n  "))
    print(f"\n({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
