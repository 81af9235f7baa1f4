"""Model discovery benchmark: selection over all library subsets, one RSINDy update, convergence.

``python -m benchmarks.discovery [--repeats N] [--no-fmu]``

Prints a compact table:

* the time of model selection over all 31 subsets of the five-term library on 24,000 samples (thesis:
  2.5 s; aim < 0.1 s), with and without the library evaluation, shared and per-axis coefficients;
* the time of one RSINDy update (aim < 50 us) and of one supervisor step;
* on truth-FMU data (unless ``--no-fmu``): the Table 1 selection and the Table 2 full library at 900 km,
  and the RSINDy convergence at 250 km / 51.6 deg from the gravity-only model (orbits until J2 is
  within 0.5 % of theory and drag within 5 % of the RLS-weighted projection of the truth's drag, staying there).
"""

from __future__ import annotations

import os

# The regressions are thin (24k x 6); multi-threaded BLAS only adds contention on a shared 2-core machine
# (measured: 13 ms single-threaded vs 40-70 ms with two busy threads). Override by setting the variable.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import functools
import math
import time
from collections.abc import Callable

import numpy as np

from controllers.identification.recursive import RecursiveSindy, RlsConfig
from controllers.identification.selection import select_model
from controllers.identification.sindy import TermProjection
from controllers.identification.supervisor import SupervisorConfig, UpdateSupervisor
from controllers.kernel.library import SindyModel, default_library
from controllers.kernel.units import EARTH

R = EARTH.equatorial_radius
N_SAMPLES = 24_000
STEP = 10.0
NOISE_SIGMA = 1e-7  # m/s^2, white per axis
RESIDUAL_SIGMA = 3e-6  # m/s^2: noise plus the geodetic-vs-spherical drag-shape mismatch at 250 km, 51.6 deg
PRIOR_SIGMA = {"gravity": 1e-2, "j2": 1e-2, "drag": 1e-4}


def _best_time(fn: Callable[[], object], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _synthetic_circle(n: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """A Keplerian circle sampled every STEP with gravity+J2 accelerations (timing data only)."""
    library = default_library(radius, 181.05e3)
    w = math.sqrt(EARTH.mu / radius**3)
    t = np.arange(n) * STEP
    states = np.column_stack(
        [radius * np.cos(w * t), radius * np.sin(w * t), np.zeros(n),
         -radius * w * np.sin(w * t), radius * w * np.cos(w * t), np.zeros(n)]
    )  # fmt: skip
    model = SindyModel.from_terms(library, {"gravity": -1.0, "j2": 1.6239e-3})
    rng = np.random.default_rng(0)
    return states, model.predict_si(states) + NOISE_SIGMA * rng.standard_normal((n, 3))


def _propagate(path, r0, v0, n_samples):
    from cosim.world.plant import FmuPlant

    parameters = dict(
        r0=list(r0), v0=list(v0), mass0=1000.0, drag_coefficient=2.2, drag_area=10.0, gravity_degree=2,
        gravity_order=0, enable_drag=True, enable_srp=False, enable_third_body=False, density_model=1,
    )  # fmt: skip
    with FmuPlant(path, parameters=parameters) as plant:
        return plant.propagate(n_samples - 1, STEP)


def timing_rows(repeats: int) -> list[tuple[str, float, str]]:
    radius = R + 900e3
    states, accel = _synthetic_circle(N_SAMPLES, radius)
    rows = []
    for per_axis in (False, True):
        library = default_library(radius, 181.05e3, per_axis=per_axis)
        seconds = _best_time(functools.partial(select_model, library, states, accel), repeats)
        label = "per-axis" if per_axis else "shared"
        rows.append((f"select_model, 31 subsets x 24k samples ({label})", seconds, "aim < 0.1 s, thesis 2.5 s"))
    library = default_library(radius, 181.05e3)
    seconds = _best_time(lambda: library.evaluate(library.units.state_to_canonical(states)), repeats)
    rows.append(("  of which: library evaluation (24k samples)", seconds, ""))

    lib250 = default_library(R + 250e3, 45.546e3)
    model = SindyModel.from_terms(lib250, {"gravity": -1.0, "j2": 1.6239e-3, "drag": -4.5e-6})
    x = np.array([R + 250e3, 1.0, 2.0, 3.0, 7.75e3, 1.0])
    a = model.predict_si(x[None])[0]
    rls = RecursiveSindy.from_prior_sigma(model, PRIOR_SIGMA, RlsConfig(measurement_sigma=RESIDUAL_SIGMA))
    n = 20_000
    seconds = _best_time(lambda: [rls.update(x, a) for _ in range(n)], repeats) / n
    rows.append(("RSINDy update (3 coefficients)", seconds, "aim < 50 us"))
    supervisor = UpdateSupervisor(SupervisorConfig(), rls)
    seconds = _best_time(lambda: [supervisor.step(0.0, x, a, 0.0, model) for _ in range(n)], repeats) / n
    rows.append(("supervisor step incl. RSINDy update (mean)", seconds, "checks every 6th sample"))
    return rows


def fmu_rows(path) -> list[tuple[str, str]]:
    rows = []
    # The thesis's Tables 1 and 2: 900 km equatorial, J2-corrected circular speed, noise 1e-7 m/s^2. Table 1 is
    # the selected gravity-only model, Table 2 the ill-conditioned full library.
    radius = R + 900e3
    absorbed = -(1.0 + 1.5 * EARTH.j2 * (R / radius) ** 2)
    d = _propagate(path, [radius, 0, 0], [0, math.sqrt(-absorbed * EARTH.mu / radius), 0], N_SAMPLES)
    states = np.hstack([d["r"], d["v"]])
    accel = d["a_natural"] + NOISE_SIGMA * np.random.default_rng(1).standard_normal(d["a_natural"].shape)
    result = select_model(default_library(radius, 181.05e3), states, accel)
    chosen, full = result.selected, result.candidate("gravity", "j2", "drag", "j3", "dummy")
    rows.append(
        (
            "Table 1 selection (900 km, sigma 1e-7)",
            f"{'+'.join(chosen.terms)}, c_g = {chosen.model.coefficient('gravity'):.8f} (theory {absorbed:.8f})",
        )
    )
    ties = " | ".join("+".join(t) for t in result.indistinguishable)
    rows.append(
        (
            "  indistinguishable within the noise",
            f"{ties} (cond of their union {result.indistinguishable_condition_number:.2e})"
            if result.tie_broken_by_priority
            else f"none: the data single out {'+'.join(chosen.terms)}",
        )
    )
    rows.append(
        (
            "Table 2 full library",
            f"cond {full.condition_number:.2e}, c_g {full.model.coefficient('gravity'):.6f}, "
            f"c_J2 {full.model.coefficient('j2'):.5e} (theory 1.62394e-03)",
        )
    )

    # RSINDy convergence at 250 km, 51.6 deg.
    r0 = R + 250e3
    inc = math.radians(51.6)
    v = math.sqrt(EARTH.mu / r0)
    n = 6000
    d = _propagate(path, [r0, 0, 0], [0, v * math.cos(inc), v * math.sin(inc)], n)
    states = np.hstack([d["r"], d["v"]])
    accel = d["a_natural"] + NOISE_SIGMA * np.random.default_rng(11).standard_normal((n, 3))
    library = default_library(r0, 45.546e3)
    j2 = library.theoretical_coefficients()[library.index("j2")]
    config = RlsConfig(forgetting_factor=0.9995, measurement_sigma=RESIDUAL_SIGMA)
    gravity_only = SindyModel.from_terms(library, {"gravity": absorbed})
    rls = RecursiveSindy.from_prior_sigma(gravity_only, PRIOR_SIGMA, config)
    weights = config.forgetting_factor ** np.arange(n)[::-1]
    checks = []
    for i in range(n):
        rls.update(states[i], accel[i])
        if (i + 1) % 50 == 0:
            ref = TermProjection.of(library, "drag", states[: i + 1], d["a_drag"][: i + 1], weights=weights[-(i + 1) :])
            c = rls.coefficients
            checks.append((i, abs(c[1] / j2 - 1), abs(c[2] / ref.coefficient - 1)))
    checks = np.array(checks)
    ok = (checks[:, 1] < 0.005) & (checks[:, 2] < 0.05)
    bad = np.flatnonzero(~ok)
    first = checks[bad[-1] + 1, 0] + 1 if bad.size else checks[0, 0] + 1
    period = 2 * math.pi * math.sqrt(r0**3 / EARTH.mu)
    tail = checks[checks[:, 0] + 1 >= first]
    rows.append(
        (
            "RSINDy converged (J2 0.5 %, drag 5 %)",
            f"after {first:.0f} samples = {first * STEP / period:.2f} orbits; "
            f"then max err J2 {tail[:, 1].max():.1e}, drag {tail[:, 2].max():.1e}; rejected {rls.n_rejected}",
        )
    )

    supervisor = UpdateSupervisor(
        SupervisorConfig(), RecursiveSindy.from_prior_sigma(gravity_only, PRIOR_SIGMA, config)
    )
    deployed, accepted = gravity_only, []
    for i in range(n):
        decision = supervisor.step(i * STEP, states[i], accel[i], 0.0, deployed)
        if decision.new_model is not None:
            deployed = decision.new_model
            accepted.append(i * STEP)
    rows.append(
        (
            "supervisor replacements over 11 orbits",
            f"{len(accepted)} at t = {[f'{t:.0f} s' for t in accepted]}; "
            f"final gap {supervisor.prediction_gap:.2e} (threshold 5e-7)",
        )
    )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="best-of repeats for each timing")
    parser.add_argument("--no-fmu", action="store_true", help="skip the truth-FMU studies")
    args = parser.parse_args(argv)

    print(f"{'timing (OPENBLAS_NUM_THREADS=' + os.environ['OPENBLAS_NUM_THREADS'] + ')':<52} {'best':>12}  note")
    for name, seconds, note in timing_rows(args.repeats):
        value = f"{seconds * 1e3:.2f} ms" if seconds >= 1e-3 else f"{seconds * 1e6:.1f} us"
        print(f"{name:<52} {value:>12}  {note}")
    if args.no_fmu:
        return
    from fmu.build import build_fmu

    print()
    for name, value in fmu_rows(build_fmu(fmi_version=3)):
        print(f"{name:<40} {value}")


if __name__ == "__main__":
    main()
