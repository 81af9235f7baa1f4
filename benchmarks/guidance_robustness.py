"""Guidance and control off-nominal: initial offsets, navigation noise, a weak thruster (issue 14's table).

``python -m benchmarks.guidance_robustness [--only offsets|noise|sso] [--workers 2]`` runs, adaptive:

* **offsets**: vleo-250km for 24 h from the initial RTN offsets [300, 0, 200], [1000, 0, 0], [0, 5000, 0],
  [-500, 2000, 1000] and [0, 0, 2000] m, with a 10 h approach (three of them have no transfer within
  80 % of the thrust bound in 6 h; the planner says so and stretches, see docs/control.md);
* **noise**: vleo-250km for 12 h at sigma_r = 0.1, 1, 3 and 10 m (sigma_v = 0.01 sigma_r per second);
* **sso**: vleo-sso (a tenth of the default study's thrust authority) for 24 h.

For each run it prints the mean and max position error after the approach, the delta-v ratio to the
natural lower bound after the approach, the RMS navigation error, the approach's delta-v against the
guidance's own lower bound, whether station was reached within the approach, and the wall time. The
figures are the run's own ``metrics.json`` values: nothing here is computed differently from a user's run.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

OFFSETS = ([300.0, 0.0, 200.0], [1000.0, 0.0, 0.0], [0.0, 5000.0, 0.0], [-500.0, 2000.0, 1000.0], [0.0, 0.0, 2000.0])
NOISE = (0.1, 1.0, 3.0, 10.0)


def cases(only: str | None) -> list[tuple[str, str, dict]]:
    out: list[tuple[str, str, dict]] = []
    if only in (None, "offsets"):
        for off in OFFSETS:
            label = "offset [" + ", ".join(f"{c:g}" for c in off) + "] m"
            overrides = {"orbit.initial_offset_rtn_m": off, "orbit.approach_h": 10.0, "scenario.duration_h": 24.0}
            out.append((label, "vleo-250km", overrides))
    if only in (None, "noise"):
        for sigma in NOISE:
            overrides = {
                "sensor.sigma_position_m": sigma,
                "sensor.sigma_velocity_m_s": 0.01 * sigma,
                "scenario.duration_h": 12.0,
            }
            out.append((f"sigma_r = {sigma:g} m", "vleo-250km", overrides))
    if only in (None, "sso"):
        out.append(("vleo-sso", "vleo-sso", {}))
    return out


def run_case(case: tuple[str, str, dict]) -> dict:
    import cosim

    label, scenario, overrides = case
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        result = cosim.run(
            scenario,
            mode="adaptive",
            overrides=overrides,
            out_dir=out,
            progress=False,
            record=False,
            report=False,
            parallel=False,
        )
    m = result.metrics["adaptive"]
    g = m.guidance
    approach_h = float(overrides.get("orbit.approach_h", 6.0))
    return {
        "case": label,
        "mean_after_m": m.mean_position_error_after_approach_m,
        "max_after_m": m.max_position_error_after_approach_m,
        "dv_ratio_after": m.delta_v_ratio_after_approach,
        "rms_nav_m": m.rms_navigation_position_error_m,
        "approach_dv": g.get("approach_delta_v_m_s", math.nan),
        "approach_ratio": g.get("approach_delta_v_ratio", math.nan),
        "transfer_h": (g["transfers"][0]["t_end_s"] - g["transfers"][0]["t0_s"]) / 3600.0
        if g.get("transfers")
        else math.nan,
        "reached": bool(g.get("approach_complete")) and g.get("approach_end_h", math.inf) <= approach_h + 1e-6,
        "kept": m.station_kept,
        "fallbacks": m.nmpc_failures,
        "wall_s": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("offsets", "noise", "sso"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    todo = cases(args.only)
    print(f"{len(todo)} runs on {args.workers} workers ...", file=sys.stderr, flush=True)
    header = (
        f"{'case':<28} {'mean [m]':>9} {'max [m]':>8} {'dv/lb':>7} {'nav [m]':>8} {'transfer':>9} "
        f"{'appr dv':>8} {'/ own lb':>8} {'reached':>7} {'kept':>5} {'fallb.':>6} {'wall [s]':>8}"
    )
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for row in pool.map(run_case, todo):
            rows.append(row)
            print(f"done: {row['case']} ({row['wall_s']:.0f} s)", file=sys.stderr, flush=True)
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['case']:<28} {r['mean_after_m']:9.3f} {r['max_after_m']:8.2f} {r['dv_ratio_after']:7.4f} "
            f"{r['rms_nav_m']:8.3f} {r['transfer_h']:7.2f} h {r['approach_dv']:8.3f} {r['approach_ratio']:8.3f} "
            f"{'yes' if r['reached'] else 'NO':>7} {'yes' if r['kept'] else 'NO':>5} {r['fallbacks']:6d} "
            f"{r['wall_s']:8.1f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
