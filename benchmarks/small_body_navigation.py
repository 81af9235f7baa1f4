"""Identification of the small body's gravity from navigation: landmark fixes -> EKF/DMC -> RTS -> SINDy.

Truth: the SmallBodyTruth FMU (polyhedron gravity of the Eros-like mesh; SRP and the solar tide off unless
``--srp``) coasting from a circular start (radius ``--radius``, i = 70 deg) for ``--days`` days. Measurement:
landmark-derived positions in the body frame (:class:`cosim.world.landmark_sensor.LandmarkSensor`, 1 m white
noise per axis, a fix every 60 s, 2 % dropouts, seeded), converted on the flight side to inertial
position-only fixes with the known rotation (:func:`controllers.navigation.measurements.landmark_to_inertial`).

Given to the flight software: the rotation (theta0, omega), the reference radius R = 16 km, an a priori GM
1 % off (``--gm-error``), and the initial state with an approach-OD covariance (100 m, 5 cm/s per axis; the
start is drawn from it). Not given: C20, C22, C4m (the navigation force model is the point mass alone, a
rotating-body library model with only its ``gravity`` term active); the DMC random walk (RTN) absorbs the
rest. sigma_m is sized from what a point mass misses at that radius for an elongated body of unknown
C20, C22 ~ 0.1 (sigma_m ~ |a| 3 C (R/r)^2 / sqrt(3)), tau_m from the rotating C22's apparent period.

Identification: BatchSindy (threshold 0) fits the rotating-body library (degree 2; degree 2 + C40, C42, C44)
to the natural-acceleration estimates a_natural = a_model + C w at their epochs: the forward filter's
(after a settling time) and the RTS-smoothed ones (every epoch). The same fit to the FMU's *truth*
a_gravity at the same epochs is the library's own limit (its aliasing, no navigation error). Errors are
relative to the mesh's exact coefficients (GM, C20, C22, C40, C42, C44).

    python -m benchmarks.small_body_navigation [--radius 40e3] [--days 2] [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from controllers.identification.sindy import BatchSindy
from controllers.kernel.library import CandidateLibrary, SindyModel
from controllers.kernel.small_body_library import gravity_field, small_body_library, small_body_terms
from controllers.kernel.units import SmallBodyConstants
from controllers.navigation import NavigationConfig, NavigationFilter
from controllers.navigation.measurements import BodyRotation, landmark_to_inertial
from controllers.navigation.smoother import rts_smooth
from cosim.world.landmark_sensor import LandmarkSensor, LandmarkSensorConfig
from cosim.world.plant import FmuPlant
from cosim.world.small_body import mesh_constants
from fmu.build import build_fmu
from fmu.tools import polyhedron as P

FIX_INTERVAL = 60.0
PRIOR_SIGMA = np.array([100.0] * 3 + [0.05] * 3)  # approach OD: 100 m, 5 cm/s per axis
SETTLING_S = 6 * 3600.0  # forward-filter estimates before this are left out of its fit
LIBRARIES = {"2": ("gravity", "c20", "c22"), "2+C4m": ("gravity", "c20", "c22", "c40", "c42", "c44")}


def circular_start(radius: float, inclination_deg: float) -> dict:
    speed = math.sqrt(P.EROS_GM / radius)
    inc = math.radians(inclination_deg)
    return {"r0": [radius, 0.0, 0.0], "v0": [0.0, speed * math.cos(inc), speed * math.sin(inc)]}


def fly(fmu, radius: float, days: float, srp: bool, seed: int) -> dict:
    """Coast the FMU and take a landmark fix every FIX_INTERVAL; truth and fixes at every epoch."""
    forces = {"enable_srp": srp, "enable_third_body": srp, **circular_start(radius, 70.0)}
    n = round(days * 86400.0 / FIX_INTERVAL)
    sensor = LandmarkSensor(LandmarkSensorConfig(fix_interval=FIX_INTERVAL, dropout_probability=0.02), seed=seed)
    t, x, a_grav, fixes = np.empty(n + 1), np.empty((n + 1, 6)), np.empty((n + 1, 3)), []
    with FmuPlant(fmu, forces) as plant:
        angle0, rate = float(plant.read("rotation_angle")), float(plant.read("rotation_rate"))
        out = plant.outputs()
        for k in range(n + 1):
            if k:
                out = plant.step(FIX_INTERVAL)
            t[k], x[k], a_grav[k] = out.time, out.state, plant.read("a_gravity")
            fixes.append(sensor.measure(out.time, plant.read("r_bf")))
    rotation = BodyRotation(angle0, rate)
    return {"t": t, "x": x, "a_gravity": a_grav, "fixes": fixes, "rotation": rotation, "sensor": sensor}


def navigate(data: dict, prior_body: SmallBodyConstants, radius: float, seed: int) -> dict:
    """Run the filter on the converted fixes from a prior drawn around the truth; smooth the record."""
    lib = small_body_library(prior_body, terms=small_body_terms(LIBRARIES["2"]))
    model = SindyModel.from_terms(lib, {"gravity": -prior_body.mu / lib.units.mu}, label="a priori point mass")
    # sigma_m: what a point mass misses for an elongated body, C20 ~ -C22 ~ 0.1 (not the truth's values):
    # |a| 3 C (R/r)^2 per axis; tau_m: a quarter of the period of C22 seen from the orbit, pi/(2 (omega - n)).
    a_r = prior_body.mu / radius**2
    sigma_m = a_r * 3.0 * 0.1 * (prior_body.equatorial_radius / radius) ** 2 / math.sqrt(3.0)
    n_orbit = math.sqrt(prior_body.mu / radius**3)
    tau_m = 0.5 * math.pi / (2.0 * (prior_body.rotation_rate - n_orbit))
    # One RK4 step per fix: 60 s is 1/316 of the rotation period and 1/1250 of the orbit (error ~ (h omega)^5).
    config = NavigationConfig(
        unmodelled_acceleration_sigma=sigma_m, unmodelled_correlation_time=tau_m, max_integration_step=FIX_INTERVAL
    )
    nav = NavigationFilter(config, model)
    rng = np.random.default_rng(seed)
    x0 = data["x"][0] + PRIOR_SIGMA * rng.standard_normal(6)
    nav.initialize_from_prior(float(data["t"][0]), x0, np.diag(PRIOR_SIGMA**2))
    history = nav.record_history()
    fixes = [landmark_to_inertial(fix, data["rotation"]) for fix in data["fixes"][1:]]
    estimates, cost = [], []
    for fix in fixes:
        start = time.perf_counter()
        estimates.append(nav.step(fix))
        cost.append(time.perf_counter() - start)
    step_us = float(np.median(cost)) * 1e6  # NavigationFilter.step alone (recording its history)
    smoothed = rts_smooth(nav, history, covariance=False)
    t = np.array([e.t for e in estimates])
    return {
        "t": t,
        "x": np.array([e.x for e in estimates]),
        "p": np.array([e.P for e in estimates]),
        "a": np.array([e.a_natural for e in estimates]),
        "smoothed": smoothed,
        "config": config,
        "counters": nav.counters,
        "step_us": step_us,
    }


def rms(v: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.sum(v * v, axis=1))))


def fit(lib: CandidateLibrary, t: np.ndarray, x: np.ndarray, a: np.ndarray) -> dict:
    ok = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(a), axis=1)
    return gravity_field(BatchSindy(lib, threshold=0.0).fit(x[ok], a[ok], times_si=t[ok]).model_)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--radius", type=float, default=40e3, help="circular start radius [m]")
    parser.add_argument("--days", type=float, default=2.0)
    parser.add_argument("--gm-error", type=float, default=0.01, help="relative error of the a priori GM")
    parser.add_argument("--srp", action="store_true", help="SRP and the solar tide on in the truth")
    parser.add_argument("--seed", type=int, default=16)
    parser.add_argument("--quick", action="store_true", help="half a day (a smoke run)")
    args = parser.parse_args(argv)
    days = 0.5 if args.quick else args.days
    wall = time.perf_counter()
    fmu = build_fmu(fmi_version=3, model="smallbody")
    mesh = P.eros_like_mesh()
    exact = P.harmonic_coefficients(mesh.vertices, mesh.faces)
    truth = mesh_constants(mesh)
    data = fly(fmu, args.radius, days, args.srp, args.seed)
    rot = data["rotation"]
    # The flight software's a priori body: GM off by --gm-error, no harmonics; rotation and R known.
    prior = SmallBodyConstants(
        mu=truth.mu * (1.0 + args.gm_error),
        equatorial_radius=truth.equatorial_radius,
        c20=0.0,
        c22=0.0,
        rotation_rate=rot.rate,
        rotation_angle0=rot.angle0,
        name="a priori point mass",
    )
    nav = navigate(data, prior, args.radius, args.seed + 1)
    x_true, t = data["x"][1:], nav["t"]
    err = nav["x"] - x_true
    nees = np.array([e[:3] @ np.linalg.solve(p[:3, :3], e[:3]) for e, p in zip(err, nav["p"], strict=True)])
    settled = t >= SETTLING_S
    sm = nav["smoothed"]
    err_s = sm.x - x_true
    a_true = data["a_gravity"][1:]
    sensor = data["sensor"].counters
    print(
        "truth: SmallBodyTruth FMU, polyhedron (Eros-like mesh); "
        + ("SRP + solar tide on" if args.srp else "gravity only")
    )
    print(
        f"orbit: circular start r = {args.radius / 1e3:g} km, i = 70 deg, {days:g} days; landmark fixes every "
        f"{FIX_INTERVAL:g} s, 1 m/axis, {sensor.delivered}/{sensor.fixes} delivered"
    )
    print(
        f"given: rotation (theta0, omega), R = 16 km, GM a priori {args.gm_error:+.1%}, x0 ~ N(truth, "
        "diag(100 m, 5 cm/s)^2); no harmonics (point-mass navigation model)"
    )
    c = nav["config"]
    print(
        f"filter: DMC random walk (RTN), sigma_m {c.unmodelled_acceleration_sigma:.2e} m/s^2, tau_m "
        f"{c.unmodelled_correlation_time:.0f} s; {nav['counters'].updates} updates, {nav['counters'].rejected} "
        f"rejected, {nav['counters'].resets} resets; step median {nav['step_us']:.0f} us"
    )
    print(
        f"position error rms after {SETTLING_S / 3600:g} h: filter {rms(err[settled, :3]):.2f} m (mean NEES "
        f"{nees[settled].mean():.2f}, 3 expected), smoothed {rms(err_s[:, :3]):.2f} m; velocity: filter "
        f"{rms(err[settled, 3:]) * 1e3:.2f} mm/s, smoothed {rms(err_s[:, 3:]) * 1e3:.2f} mm/s"
    )
    print(
        f"acceleration error rms: filter {rms(nav['a'][settled] - a_true[settled]):.2e}, smoothed "
        f"{rms(sm.a_natural - a_true):.2e} m/s^2 (|a| {rms(a_true):.2e})"
    )
    print()
    print(f"{'library':<7} {'from':<18} {'GM':>10} {'C20':>9} {'C22':>9} {'C40':>9} {'C42':>9} {'C44':>9}")
    ref = {"mu": truth.mu, **{k: exact[k] for k in ("C20", "C22", "C40", "C42", "C44")}}
    sources = {
        "truth a_gravity": (t, x_true, a_true),
        "filter a_natural": (t[settled], nav["x"][settled], nav["a"][settled]),
        "RTS a_natural": (t, sm.x, sm.a_natural),
    }
    for label, names in LIBRARIES.items():
        lib = small_body_library(prior, terms=small_body_terms(names))
        for source, (ts, xs, as_) in sources.items():
            got = fit(lib, ts, xs, as_)
            cells = [f"{(got[k] - ref[k]) / abs(ref[k]):+.2%}" for k in ("mu", "C20", "C22")]
            cells[0] = f"{(got['mu'] - ref['mu']) / ref['mu']:+.1e}"
            cells += [f"{(got[k] - ref[k]) / abs(ref[k]):+.1%}" if k in got else "-" for k in ("C40", "C42", "C44")]
            print(f"{label:<7} {source:<18} {cells[0]:>10} " + " ".join(f"{v:>9}" for v in cells[1:]))
    print(
        f"relative errors against the mesh: GM {truth.mu:.6g} m^3/s^2, C20 {exact['C20']:.5f}, C22 "
        f"{exact['C22']:.5f}, C40 {exact['C40']:.5f}, C42 {exact['C42']:.3e}, C44 {exact['C44']:.3e} "
        f"(R = 16 km, unnormalised); the a priori GM error was {args.gm_error:+.1e}"
    )
    print(f"wall time {time.perf_counter() - wall:.0f} s")


if __name__ == "__main__":
    main()
