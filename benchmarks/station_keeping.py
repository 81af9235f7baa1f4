"""The closed-loop study over several seeds: is the headline a property of the method or of one seed?

Runs a scenario (default ``vleo-250km``, the thesis study) in both modes for each seed, without a
recording, and prints one row per seed and mode plus the mean and the spread (min-max) over the seeds:
mean position error after the approach, delta-v over its lower bound (whole run and after the approach),
NMPC median time and fallbacks, accepted model updates, and wall time. The seed sets the sensor noise of
commissioning and operations; the truth plant and the reference are the same for every seed.

Run: ``python -m benchmarks.station_keeping [--scenario vleo-250km] [--seeds 1 2 3] [--duration H]``.
51 h in both modes takes about 30 s per seed on the 2-core development machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np

import cosim
from cosim.master.loop import MODES

_COLUMNS = (
    ("mean_position_error_after_approach_m", "error after approach [m]", "{:.3f}"),
    ("delta_v_ratio", "dv/bound", "{:.4f}"),
    ("delta_v_ratio_after_approach", "dv/bound after approach", "{:.4f}"),
    ("nmpc_time_median_ms", "NMPC median [ms]", "{:.3f}"),
    ("nmpc_failures", "fallbacks", "{:.0f}"),
    ("accepted_model_updates", "updates", "{:.0f}"),
    ("wall_time_s", "wall [s]", "{:.1f}"),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="vleo-250km", help="shipped scenario name or TOML path")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument(
        "--duration", type=float, default=None, help="operations duration [h] (default: the scenario's)"
    )
    args = parser.parse_args(argv)

    rows: dict[str, list[dict]] = {mode: [] for mode in MODES}
    start = time.perf_counter()
    for seed in args.seeds:
        print(f"[{time.perf_counter() - start:6.1f} s] seed {seed} ...", file=sys.stderr, flush=True)
        result = cosim.run(
            args.scenario,
            mode="both",
            seed=seed,
            duration_h=args.duration,
            progress=False,
            record=False,
            out_dir="recordings/benchmarks",
        )
        if not result.complete:
            print(f"seed {seed}: the run did not complete", file=sys.stderr)
            return 1
        for mode in MODES:
            rows[mode].append(result.metrics[mode].as_dict())

    header = f"{'mode':9s} {'seed':>5s} " + " ".join(f"{title:>{max(len(title), 9)}s}" for _, title, _ in _COLUMNS)
    print(f"\n{args.scenario}, seeds {' '.join(map(str, args.seeds))}\n")
    print(header)
    print("-" * len(header))
    for mode in MODES:
        for seed, row in zip(args.seeds, rows[mode], strict=True):
            print(f"{mode:9s} {seed:5d} " + _cells(row.__getitem__))
        values = {key: np.array([row[key] for row in rows[mode]], dtype=float) for key, _, _ in _COLUMNS}
        means = {key: float(np.mean(column)) for key, column in values.items()}
        ranges = {key: float(np.ptp(column)) for key, column in values.items()}
        print(f"{mode:9s} {'mean':>5s} " + _cells(means.__getitem__))
        print(f"{mode:9s} {'range':>5s} " + _cells(ranges.__getitem__))
    print(f"\ntotal wall time {time.perf_counter() - start:.1f} s")
    return 0


def _cells(value_of: Callable[[str], float]) -> str:
    return " ".join(f"{fmt.format(value_of(key)):>{max(len(title), 9)}s}" for key, title, fmt in _COLUMNS)


if __name__ == "__main__":
    raise SystemExit(main())
