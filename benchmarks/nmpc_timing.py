"""NMPC solve time in closed loop against the truth FMU, and the IPOPT-rebuilt-every-step baseline.

Scenario: 250 km circular equatorial orbit, 100 kg, 1 m^2, Cd 2.2 (drag ~5e-5 m/s^2), thrust bound
2e-4 m/s^2, 60 s control steps. The plant is the truth FMU (J2, exponential drag); the reference is the
drag-free truth trajectory; the NMPC's model is gravity + J2 + drag at their theoretical coefficients.
By default the loop starts on the reference (station keeping, the main scenario: the NMPC
cancels drag continuously at ~25 % of the bound); ``--offset 1000`` starts 1 km along track, so the
timings include a saturated acquisition of about 3 h.

For each horizon and each variant of the step (``--variants``):

* ``riccati``: the default path: the Riccati step (``NmpcConfig.riccati_step``), sqpmethod where it is
  not kept, through a preallocated :meth:`casadi.Function.buffer`;
* ``sqp``: sqpmethod at every step, through the buffer;
* ``kwargs``: sqpmethod through CasADi's keyword call, which allocates and zeroes the solver's work
  vector every call;

it reports, over all closed-loop steps:

* ``solver``: the solver call alone (the Riccati step and, where it is not kept, sqpmethod),
* ``solve()``: the whole :meth:`Nmpc.solve` (unit conversion, warm start, independent feasibility and
  bound checks): what a closed loop pays,

as median / p95 / max, plus the iteration count, the share of steps the Riccati step produced, the
fallbacks and the hold accuracy; then the ratio of the ``solve()`` medians between the largest and the
smallest horizon, the ratios of the variants' medians, and how far their applied thrusts are apart (``sqp``
and ``kwargs`` must agree exactly: same solver, same inputs; ``riccati`` and ``sqp`` to rounding, since
the kept Riccati step is the step sqpmethod takes). Each (horizon, variant) runs its own closed loop, so
they do not disturb each other's caches. The baseline builds a fresh IPOPT NLP (uncompiled) at every step
and solves it cold, as a naive implementation would; its time includes the build. ``speed-up`` =
baseline median / ``solve()`` median of the first variant (``--baseline-steps 0`` skips it).

Run: ``python -m benchmarks.nmpc_timing [--steps 600] [--baseline-steps 30] [--horizons 20 80]
[--variants riccati sqp kwargs]``. Compiled code goes to the usual cache (``$ORBIT_COSIM_CACHE`` or
~/.cache/orbit-cosim); the first run of a horizon compiles for a few seconds (reported), later runs reuse it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
import warnings

import numpy as np

from controllers.control.nmpc import Nmpc, NmpcConfig, NmpcFallbackWarning
from controllers.kernel.library import SindyModel, SpacecraftProperties, default_library
from controllers.kernel.units import EARTH
from cosim.world.plant import FmuPlant
from fmu.build import build_fmu

ALTITUDE = 250e3
RADIUS = EARTH.equatorial_radius + ALTITUDE
SCALE_HEIGHT, DENSITY = 45.546e3, 7.248e-11  # Vallado Table 8-4, 250 km band
MASS, AREA, CD = 100.0, 1.0, 2.2
# The tuning the timings were measured with (a light effort weight, a tight velocity tolerance).
MODEL_PLANT_TUNING = {"effort_weight": 1e-2, "velocity_tolerance_m_s": 1e-3}
THRUST_BOUND = 2e-4
STEP = 60.0
VARIANTS = ("riccati", "sqp", "kwargs")


def _initial_state() -> np.ndarray:
    """Circular equatorial orbit at RADIUS (J2-corrected speed)."""
    j2_factor = 1.0 + 1.5 * EARTH.j2 * (EARTH.equatorial_radius / RADIUS) ** 2
    return np.array([RADIUS, 0.0, 0.0, 0.0, math.sqrt(EARTH.mu / RADIUS * j2_factor), 0.0])


def _along_track(state: np.ndarray, distance_m: float) -> np.ndarray:
    angle = distance_m / np.linalg.norm(state[:3])
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # equatorial orbit: normal is +z
    return np.concatenate([rot @ state[:3], rot @ state[3:]])


def _fmu_parameters(state: np.ndarray, drag: bool) -> dict:
    return dict(
        r0=list(state[:3]), v0=list(state[3:]), mass0=MASS, drag_coefficient=CD, drag_area=AREA,
        gravity_degree=2, gravity_order=0, enable_drag=drag, enable_srp=False, enable_third_body=False,
    )  # fmt: skip


def _stats_ms(values_s: list[float]) -> tuple[float, float, float]:
    ms = np.asarray(values_s) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 95)), float(np.max(ms))


def _percentiles(values_s: list[float]) -> str:
    median, p95, worst = _stats_ms(values_s)
    return f"{median:7.3f} / {p95:7.3f} / {worst:6.1f}"


def run_closed_loop(
    fmu_path,
    library,
    model,
    config: NmpcConfig,
    reference: np.ndarray,
    steps: int,
    offset_m: float,
    variant: str = "riccati",
) -> dict:
    """Closed loop of ``steps`` steps; returns timing lists, the applied thrust and accuracy figures."""
    build_start = time.perf_counter()
    config = dataclasses.replace(config, riccati_step=variant == "riccati")
    nmpc = Nmpc(library, config, solver_call="kwargs" if variant == "kwargs" else "buffer")
    build_s = time.perf_counter() - build_start
    n = config.horizon_steps
    x = _along_track(reference[0], offset_m)
    solver_s, call_s, iterations, errors, thrust, fallbacks, riccati = [], [], [], [], [], 0, 0
    with FmuPlant(fmu_path, _fmu_parameters(x, drag=True)) as plant, warnings.catch_warnings():
        warnings.simplefilter("ignore", NmpcFallbackWarning)
        for k in range(steps):
            start = time.perf_counter()
            solution = nmpc.solve(k * STEP, x, reference[k : k + n + 1], model)
            call_s.append(time.perf_counter() - start)
            solver_s.append(solution.solve_time_s)
            iterations.append(solution.iterations)
            thrust.append(solution.u_si)
            fallbacks += solution.fallback
            riccati += solution.method == "riccati"
            out = plant.step(STEP, solution.u_si)
            x = np.concatenate([out.r, out.v])
            errors.append(float(np.linalg.norm(out.r - reference[k + 1, :3])))
    compiled = nmpc.compiled
    return dict(
        solver_s=solver_s, call_s=call_s, iterations=iterations, errors=np.array(errors), thrust=np.array(thrust),
        fallbacks=fallbacks, riccati_share=riccati / steps, build_s=build_s, build_count=nmpc.build_count,
        cache_hit=None if compiled is None else compiled.cache_hit,
        compile_s=0.0 if compiled is None else compiled.compile_time_s,
    )  # fmt: skip


def run_rebuilt_ipopt(
    fmu_path, library, model, horizon: int, reference: np.ndarray, steps: int, offset_m: float
) -> list[float]:
    """The naive baseline: a new IPOPT NLP built and solved cold at every step (time includes the build)."""
    config = NmpcConfig(
        horizon_steps=horizon, max_thrust_accel=THRUST_BOUND, solver="ipopt", jit=False, **MODEL_PLANT_TUNING
    )
    x = _along_track(reference[0], offset_m)
    times = []
    with FmuPlant(fmu_path, _fmu_parameters(x, drag=True)) as plant, warnings.catch_warnings():
        warnings.simplefilter("ignore", NmpcFallbackWarning)
        for k in range(steps):
            start = time.perf_counter()
            solution = Nmpc(library, config).solve(k * STEP, x, reference[k : k + horizon + 1], model)
            times.append(time.perf_counter() - start)
            out = plant.step(STEP, solution.u_si)
            x = np.concatenate([out.r, out.v])
    return times


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="closed-loop steps per horizon (>= 500)")
    parser.add_argument("--baseline-steps", type=int, default=30, help="steps of the rebuilt-IPOPT baseline (0: skip)")
    parser.add_argument("--horizons", type=int, nargs="+", default=[20, 80])
    parser.add_argument("--offset", type=float, default=0.0, help="initial along-track offset [m]")
    parser.add_argument(
        "--variants",
        nargs="+",
        choices=VARIANTS,
        default=list(VARIANTS),
        help="riccati (the default path), sqp (sqpmethod every step), kwargs (sqpmethod, keyword call)",
    )
    args = parser.parse_args(argv)
    variants = tuple(args.variants)

    library = default_library(RADIUS, SCALE_HEIGHT)
    spacecraft = SpacecraftProperties(ballistic_coefficient=CD * AREA / MASS, reference_density=DENSITY)
    active = np.array([name in ("gravity", "j2", "drag") for name in library.term_names])
    model = SindyModel(library, library.theoretical_coefficients(spacecraft=spacecraft), active=active)
    fmu_path = build_fmu(fmi_version=3)
    longest = args.steps + max(args.horizons) + 1
    with FmuPlant(fmu_path, _fmu_parameters(_initial_state(), drag=False)) as free:
        history = free.propagate(longest, STEP)
    reference = np.hstack([history["r"], history["v"]])

    print(f"NMPC closed loop vs truth FMU: {args.steps} steps of {STEP:.0f} s, start {args.offset:.0f} m along track; "
          "compiled; times in ms")  # fmt: skip
    results: dict[tuple[int, str], dict] = {}
    for horizon in args.horizons:
        config = NmpcConfig(horizon_steps=horizon, max_thrust_accel=THRUST_BOUND, **MODEL_PLANT_TUNING)
        for variant in variants:
            result = results[horizon, variant] = run_closed_loop(
                fmu_path, library, model, config, reference, args.steps, args.offset, variant
            )
            print(f"  N = {horizon} {variant}: build {result['build_s']:.2f} s, compile {result['compile_s']:.2f} s, "
                  f"cache hit {result['cache_hit']}, builds {result['build_count']}")  # fmt: skip

    print(f"\n{'N':>4} {'variant':<8} {'solver median / p95 / max':>26} {'solve() median / p95 / max':>28} "
          f"{'iter':>5} {'Riccati':>7} {'fallbacks':>9} {'max err [m]':>11} {'last hour [cm]':>14}")  # fmt: skip
    for (horizon, variant), r in results.items():
        errors = r["errors"]
        print(f"{horizon:4d} {variant:<8} {_percentiles(r['solver_s']):>26} {_percentiles(r['call_s']):>28} "
              f"{np.mean(r['iterations']):5.2f} {r['riccati_share']:7.1%} {r['fallbacks']:9d} {np.max(errors):11.3f} "
              f"{np.max(errors[-60:]) * 100:14.2f}")  # fmt: skip

    smallest, largest = min(args.horizons), max(args.horizons)
    if largest != smallest:
        ratios = ", ".join(
            f"{v} {np.median(results[largest, v]['call_s']) / np.median(results[smallest, v]['call_s']):.1f}x"
            for v in variants
        )
        print(f"solve() median, N = {largest} / N = {smallest}: {ratios}")
    for horizon in args.horizons:
        first = results[horizon, variants[0]]
        for other in variants[1:]:
            r = results[horizon, other]
            gap = np.abs(r["thrust"] - first["thrust"]).max() / np.abs(first["thrust"]).max()
            print(f"N = {horizon}: {other} / {variants[0]} medians: solver "
                  f"{np.median(r['solver_s']) / np.median(first['solver_s']):.1f}x, solve() "
                  f"{np.median(r['call_s']) / np.median(first['call_s']):.1f}x; applied thrust apart by at most "
                  f"{gap:.1e} of its largest value")  # fmt: skip

    if args.baseline_steps > 0:
        for horizon in args.horizons:
            baseline = run_rebuilt_ipopt(fmu_path, library, model, horizon, reference, args.baseline_steps, args.offset)
            speedup = np.median(baseline) / np.median(results[horizon, variants[0]]["call_s"])
            print(f"N = {horizon}: IPOPT rebuilt every step ({args.baseline_steps} steps) median / p95 / max "
                  f"{_percentiles(baseline)} ms; speed-up over {variants[0]} solve(): {speedup:.0f}x")  # fmt: skip


if __name__ == "__main__":
    main()
