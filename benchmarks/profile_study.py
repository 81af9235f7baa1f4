"""Where the default study's time goes: per-part timers over one run, and the whole study's wall time.

Wraps the per-step calls of each part (navigation filter and its change detection's shadow, guidance, NMPC,
sensor, plant FMU, identification with its supervisor, recorder) with a timer, runs one mode in-process (no parallel
children, so that every call is seen), and prints each part's total, its share of the operations phase, and
its cost per call. The guidance's transfer plans (a few per run, each an IPOPT solve) are timed apart from its
per-step command, whose row is then without them. The shares add up to less than 100 %: the rest is the loop
itself and the step record.

Then, unless ``--no-study``, it times the whole study as a user runs it (``cosim.run`` with both modes, in
parallel where there are cores, recording on), the figure the README quotes.

Each part's time is given as wall time and as this thread's CPU time (the machine may be shared; the run is
in-process, so the thread's CPU time is the mode's). With ``--scenario vleo-gannon-2024`` the truth's
NRLMSIS atmosphere (its per-step multiplier, the tabulation of the orbit ahead included) is a part.

Run: ``python -m benchmarks.profile_study [--scenario vleo-250km] [--duration 12] [--mode adaptive]``.
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time
from collections import defaultdict

import cosim
from controllers.control.nmpc import Nmpc
from controllers.flight.learning import AccelerationLearning, FixesLearning
from controllers.guidance import guidance
from controllers.guidance.guidance import Guidance
from controllers.navigation import NavigationFilter
from cosim import runner
from cosim.outputs.recording import Recorder
from cosim.world.plant import FmuPlant
from cosim.world.sensor import GnssSensor
from cosim.world.truth_atmosphere import NrlmsisAtmosphere, TableAtmosphere

PARTS = (
    ("navigation filter", NavigationFilter, "step"),
    ("navigation shadow", NavigationFilter, "assimilate"),  # the change detection's shadow filter, if any
    ("guidance per step", Guidance, "command"),
    ("guidance plans", guidance, "plan_transfer"),  # called within Guidance.command
    ("NMPC solve()", Nmpc, "solve"),
    ("sensor", GnssSensor, "measure"),
    ("plant FMU step", FmuPlant, "step"),
    ("identification from the fixes", FixesLearning, "on_fix"),  # the arcs' orbit determination + supervisor
    ("RSINDy + supervisor", AccelerationLearning, "on_sample"),  # adaptation.method = "acceleration"
    ("recorder", Recorder, "log_step"),
    ("truth atmosphere: NRLMSIS", NrlmsisAtmosphere, "density_scale"),
    ("truth atmosphere: table", TableAtmosphere, "density_scale"),
)

# A part timed within another (child: parent): its time is taken out of the parent's, so none counts twice.
NESTED = {"guidance plans": "guidance per step"}


def _instrument(totals: dict, counts: dict, cpu: dict):
    """Wrap each part's method with a timer (wall and thread CPU); returns a function that restores them."""
    originals = []
    for name, cls, method in PARTS:
        original = getattr(cls, method)

        @functools.wraps(original)
        def timed(*args, __original=original, __name=name, **kwargs):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return __original(*args, **kwargs)
            finally:
                totals[__name] += time.perf_counter() - t0
                cpu[__name] += time.thread_time() - c0
                counts[__name] += 1

        setattr(cls, method, timed)
        originals.append((cls, method, original))

    def restore() -> None:
        for cls, method, original in originals:
            setattr(cls, method, original)

    return restore


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="vleo-250km")
    parser.add_argument("--duration", type=float, default=12.0, help="operations hours of the profiled run")
    parser.add_argument("--mode", default="adaptive", choices=("adaptive", "fixed"))
    parser.add_argument("--no-study", action="store_true", help="skip timing the whole study")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as out:
        # Warm-up: builds the FMU and compiles the NMPC if the caches are cold, so neither is profiled.
        cosim.run(args.scenario, mode=args.mode, duration_h=0.1, out_dir=out, progress=False, record=False)
        totals: dict[str, float] = defaultdict(float)
        counts: dict[str, int] = defaultdict(int)
        cpu: dict[str, float] = defaultdict(float)
        restore = _instrument(totals, counts, cpu)
        # Commissioning also steps the filter, sensor and plant: time it apart and count only operations.
        at_commissioning: dict[str, tuple[float, int]] = {}
        commission = runner.commission

        def timed_commission(*a, **kw):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return commission(*a, **kw)
            finally:
                at_commissioning.update({k: (totals[k], counts[k], cpu[k]) for k in list(totals)})
                at_commissioning["commissioning"] = (time.perf_counter() - t0, 1, time.thread_time() - c0)

        runner.commission = timed_commission
        c_run = time.thread_time()
        try:
            result = cosim.run(
                args.scenario,
                mode=args.mode,
                duration_h=args.duration,
                out_dir=out,
                progress=False,
                parallel=False,
                report=False,  # the figures are not the operations phase
            )
        finally:
            restore()
            runner.commission = commission
        run_cpu = time.thread_time() - c_run
        for k, (total, count, c) in at_commissioning.items():
            if k != "commissioning":
                totals[k] -= total
                counts[k] -= count
                cpu[k] -= c
        for child, parent in NESTED.items():
            totals[parent] -= totals[child]
            cpu[parent] -= cpu[child]
        operations = result.metrics[args.mode].wall_time_s
        # the run's thread CPU less the commissioning's: the operations phase, its recording and metrics
        operations_cpu = run_cpu - at_commissioning["commissioning"][2]
        print(
            f"\n{args.scenario}, {args.mode}, {args.duration:g} h: operations phase {operations:.2f} s wall "
            f"(thread CPU {operations_cpu:.2f} s, with the recording and the metrics); commissioning "
            f"{at_commissioning['commissioning'][0]:.2f} s\n"
        )
        print(
            f"{'part':26s} {'wall [s]':>9s} {'share':>7s} {'CPU [s]':>8s} {'share':>7s} {'calls':>8s} {'us/call':>8s}"
        )
        print("-" * 80)
        for name, _, _ in PARTS:
            if counts[name] == 0:
                continue
            total = totals[name]
            print(
                f"{name:26s} {total:9.3f} {100 * total / operations:6.1f}% {cpu[name]:8.3f} "
                f"{100 * cpu[name] / operations_cpu:6.1f}% {counts[name]:8d} {1e6 * total / counts[name]:8.1f}"
            )

        if not args.no_study:
            t0 = time.perf_counter()
            study = cosim.run(args.scenario, mode="both", out_dir=out, progress=False)
            wall = time.perf_counter() - t0
            print(
                f"\nwhole study ({args.scenario}, both modes, {study.scenario.scenario.duration_h:g} h, "
                f"recording on): {wall:.1f} s wall"
            )
            for mode, metrics in study.metrics.items():
                print(
                    f"  {mode:8s} operations {metrics.wall_time_s:5.1f} s, error after approach "
                    f"{metrics.mean_position_error_after_approach_m:.3f} m, "
                    f"delta-v ratio {metrics.delta_v_ratio:.4f}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
