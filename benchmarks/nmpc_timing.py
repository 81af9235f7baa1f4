"""NMPC solve time in closed loop against the truth FMU, and the IPOPT-rebuilt-every-step baseline.

Scenario: 250 km circular equatorial orbit, 100 kg, 1 m^2, Cd 2.2 (drag ~5e-5 m/s^2), thrust bound
2e-4 m/s^2, 60 s control steps. The plant is the truth FMU (J2, exponential drag); the reference is the
drag-free truth trajectory; the NMPC's model is gravity + J2 + drag at their theoretical coefficients.
By default the loop starts on the reference (station keeping, the main scenario: the NMPC
cancels drag continuously at ~25 % of the bound); ``--offset 1000`` starts 1 km along track, so the
timings include a saturated acquisition of about 3 h.

For each horizon and each way of calling the solver (``--call``: ``buffer``, the default path, a
preallocated :meth:`casadi.Function.buffer`; ``kwargs``, CasADi's keyword call, which allocates and zeroes
the solver's work vector every call; ``both``, the default) it reports, over all closed-loop steps:

* ``solver``: the CasADi solver call alone (what the solver's speed is),
* ``solve()``: the whole :meth:`Nmpc.solve` (unit conversion, warm start, independent feasibility and
  bound checks): what a closed loop pays,

as median / p95 / max, plus the iteration count, the fallbacks and the hold accuracy; then the ratio of the
``solve()`` medians between the largest and the smallest horizon, and, with ``both``, the kwargs/buffer
ratios and whether the two paths applied the same thrust at every step (they must: same solver, same
inputs). Each (horizon, call) runs its own closed loop, so the paths do not disturb each other's caches.
The baseline builds a fresh IPOPT NLP (uncompiled) at every step and solves it cold, as a naive
implementation would; its time includes the build. ``speed-up`` = baseline median / ``solve()`` median
(``--baseline-steps 0`` skips it).

Run: ``python -m benchmarks.nmpc_timing [--steps 600] [--baseline-steps 30] [--horizons 20 80]
[--call both|buffer|kwargs]``. Compiled code goes to the usual cache (``$ORBIT_COSIM_CACHE`` or
~/.cache/orbit-cosim); the first run of a horizon compiles for a few seconds (reported), later runs reuse it.
"""

from __future__ import annotations

import argparse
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
    solver_call: str = "buffer",
) -> dict:
    """Closed loop of ``steps`` steps; returns timing lists, the applied thrust and accuracy figures."""
    build_start = time.perf_counter()
    nmpc = Nmpc(library, config, solver_call=solver_call)
    build_s = time.perf_counter() - build_start
    n = config.horizon_steps
    x = _along_track(reference[0], offset_m)
    solver_s, call_s, iterations, errors, thrust, fallbacks = [], [], [], [], [], 0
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
            out = plant.step(STEP, solution.u_si)
            x = np.concatenate([out.r, out.v])
            errors.append(float(np.linalg.norm(out.r - reference[k + 1, :3])))
    compiled = nmpc.compiled
    return dict(
        solver_s=solver_s, call_s=call_s, iterations=iterations, errors=np.array(errors), thrust=np.array(thrust),
        fallbacks=fallbacks, build_s=build_s, build_count=nmpc.build_count,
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
        "--call",
        choices=("both", "buffer", "kwargs"),
        default="both",
        help="how solve() calls the solver: buffer (the default path), kwargs (CasADi's keyword call), or both",
    )
    args = parser.parse_args(argv)
    calls = ("buffer", "kwargs") if args.call == "both" else (args.call,)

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
          "sqpmethod + qrqp, compiled; times in ms")  # fmt: skip
    results: dict[tuple[int, str], dict] = {}
    for horizon in args.horizons:
        config = NmpcConfig(horizon_steps=horizon, max_thrust_accel=THRUST_BOUND, **MODEL_PLANT_TUNING)
        for call in calls:
            result = results[horizon, call] = run_closed_loop(
                fmu_path, library, model, config, reference, args.steps, args.offset, call
            )
            print(f"  N = {horizon} {call}: build {result['build_s']:.2f} s, compile {result['compile_s']:.2f} s, "
                  f"cache hit {result['cache_hit']}, builds {result['build_count']}")  # fmt: skip

    print(f"\n{'N':>4} {'call':<7} {'solver median / p95 / max':>26} {'solve() median / p95 / max':>28} "
          f"{'iter':>5} {'fallbacks':>9} {'max err [m]':>11} {'last hour [cm]':>14}")  # fmt: skip
    for (horizon, call), r in results.items():
        errors = r["errors"]
        print(f"{horizon:4d} {call:<7} {_percentiles(r['solver_s']):>26} {_percentiles(r['call_s']):>28} "
              f"{np.mean(r['iterations']):5.2f} {r['fallbacks']:9d} {np.max(errors):11.3f} "
              f"{np.max(errors[-60:]) * 100:14.2f}")  # fmt: skip

    smallest, largest = min(args.horizons), max(args.horizons)
    if largest != smallest:
        ratios = ", ".join(
            f"{call} {np.median(results[largest, call]['call_s']) / np.median(results[smallest, call]['call_s']):.1f}x"
            for call in calls
        )
        print(f"solve() median, N = {largest} / N = {smallest}: {ratios}")
    if len(calls) == 2:
        for horizon in args.horizons:
            buffered, keyword = results[horizon, "buffer"], results[horizon, "kwargs"]
            same = np.array_equal(buffered["thrust"], keyword["thrust"])
            solver_ratio = np.median(keyword["solver_s"]) / np.median(buffered["solver_s"])
            call_ratio = np.median(keyword["call_s"]) / np.median(buffered["call_s"])
            print(f"N = {horizon}: kwargs / buffer medians: solver {solver_ratio:.1f}x, solve() {call_ratio:.1f}x; "
                  f"applied thrust identical at every step: {same}")  # fmt: skip

    if args.baseline_steps > 0:
        for horizon in args.horizons:
            baseline = run_rebuilt_ipopt(fmu_path, library, model, horizon, reference, args.baseline_steps, args.offset)
            speedup = np.median(baseline) / np.median(results[horizon, calls[0]]["call_s"])
            print(f"N = {horizon}: IPOPT rebuilt every step ({args.baseline_steps} steps) median / p95 / max "
                  f"{_percentiles(baseline)} ms; speed-up over {calls[0]} solve(): {speedup:.0f}x")  # fmt: skip


if __name__ == "__main__":
    main()
