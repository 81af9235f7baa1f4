"""Where the default study's time goes: per-part timers over one run, and the whole study's wall time.

Wraps the per-step calls of each part (navigation filter and its change detection's shadow, guidance, NMPC,
sensor, plant FMU, RSINDy with the supervisor, recorder) with a timer, runs one mode in-process (no parallel
children, so that every call is seen), and prints each part's total, its share of the operations phase, and
its cost per call. The guidance's transfer plans (a few per run, each an IPOPT solve) are timed apart from its
per-step command, whose row is then without them. The shares add up to less than 100 %: the rest is the loop
itself and the step record.

Then, unless ``--no-study``, it times the whole study as a user runs it (``cosim.run`` with both modes, in
parallel where there are cores, recording on), the figure the README quotes.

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
from controllers.guidance import guidance
from controllers.guidance.guidance import Guidance
from controllers.identification.supervisor import UpdateSupervisor
from controllers.navigation import NavigationFilter
from cosim import runner
from cosim.recording import Recorder
from cosim.world.plant import FmuPlant
from cosim.world.sensor import GnssSensor

PARTS = (
    ("navigation filter", NavigationFilter, "step"),
    ("navigation shadow", NavigationFilter, "assimilate"),  # the change detection's shadow filter, if any
    ("guidance per step", Guidance, "command"),
    ("guidance plans", guidance, "plan_transfer"),  # called within Guidance.command
    ("NMPC solve()", Nmpc, "solve"),
    ("sensor", GnssSensor, "measure"),
    ("plant FMU step", FmuPlant, "step"),
    ("RSINDy + supervisor", UpdateSupervisor, "step"),
    ("recorder", Recorder, "log_step"),
)

# A part timed within another (child: parent): its time is taken out of the parent's, so none counts twice.
NESTED = {"guidance plans": "guidance per step"}


def _instrument(totals: dict, counts: dict):
    """Wrap each part's method with a timer; returns a function that restores the originals."""
    originals = []
    for name, cls, method in PARTS:
        original = getattr(cls, method)

        @functools.wraps(original)
        def timed(*args, __original=original, __name=name, **kwargs):
            t0 = time.perf_counter()
            try:
                return __original(*args, **kwargs)
            finally:
                totals[__name] += time.perf_counter() - t0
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
        restore = _instrument(totals, counts)
        # Commissioning also steps the filter, sensor and plant: time it apart and count only operations.
        at_commissioning: dict[str, tuple[float, int]] = {}
        commission = runner.commission

        def timed_commission(*a, **kw):
            t0 = time.perf_counter()
            try:
                return commission(*a, **kw)
            finally:
                at_commissioning.update({k: (totals[k], counts[k]) for k in list(totals)})
                at_commissioning["commissioning"] = (time.perf_counter() - t0, 1)

        runner.commission = timed_commission
        try:
            result = cosim.run(
                args.scenario, mode=args.mode, duration_h=args.duration, out_dir=out, progress=False, parallel=False
            )
        finally:
            restore()
            runner.commission = commission
        for k, (total, count) in at_commissioning.items():
            if k != "commissioning":
                totals[k] -= total
                counts[k] -= count
        for child, parent in NESTED.items():
            totals[parent] -= totals[child]
        operations = result.metrics[args.mode].wall_time_s
        print(
            f"\n{args.scenario}, {args.mode}, {args.duration:g} h: operations phase {operations:.2f} s; "
            f"commissioning {at_commissioning['commissioning'][0]:.2f} s\n"
        )
        print(f"{'part':22s} {'total [s]':>10s} {'share':>7s} {'calls':>8s} {'per call [us]':>14s}")
        print("-" * 65)
        for name, _, _ in PARTS:
            if counts[name] == 0:
                continue
            total = totals[name]
            print(
                f"{name:22s} {total:10.3f} {100 * total / operations:6.1f}% {counts[name]:8d} "
                f"{1e6 * total / counts[name]:14.1f}"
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
