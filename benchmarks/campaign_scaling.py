"""Campaign throughput: runs per minute with 1 and 2 local Dask workers on a small fixed campaign.

    python -m benchmarks.campaign_scaling [--runs 8] [--workers 1 2]

The campaign: tests/data/short-250km.toml with a 600-sample commissioning, 1 h of operations, both modes,
sigma_r in {0.1, 1, 3, 10} m x seeds (``--runs`` in all). Each configuration runs into a fresh folder, so
nothing is resumed; the wall time includes starting the cluster and the workers' first imports (what a
user waits for), and the table also gives the steady rate from the first to the last finished run.
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path

from cosim.campaign.execute import run_campaign
from cosim.campaign.spec import parse_campaign

SHORT = Path(__file__).resolve().parent.parent / "tests" / "data" / "short-250km.toml"


def campaign(n_runs: int):
    sigmas = [0.1, 1.0, 3.0, 10.0]
    seeds = max(1, n_runs // len(sigmas))
    return parse_campaign(
        {
            "campaign": {"name": "scaling", "base": str(SHORT), "seeds": seeds, "modes": "both"},
            "base": {"commissioning.samples": 600, "scenario.duration_h": 1.0, "orbit.approach_h": 0.5},
            "grid": [{"sensor.sigma_position_m": sigmas, "sensor.sigma_velocity_m_s": [s / 100 for s in sigmas]}],
        },
        source=str(Path(__file__).resolve()),
    )


def measure(n_runs: int, workers: int) -> dict:
    finished: list[float] = []
    t0 = time.perf_counter()

    def echo(line: str) -> None:
        if re.match(r"^\[\s*[\d.]+ s\] \d+/\d+ done", line):
            finished.append(time.perf_counter() - t0)

    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_campaign(campaign(n_runs), out_root=tmp, workers=workers, echo=echo)
    wall = time.perf_counter() - t0
    runs = len(outcome.runs)
    steady = (len(finished) - 1) / (finished[-1] - finished[0]) * 60 if len(finished) > 1 else float("nan")
    walls = sorted(r["run_wall_time_s"] for r in outcome.rows if r["mode"] == "adaptive")
    return {
        "workers": workers,
        "runs": runs,
        "wall_s": wall,
        "runs_per_min": runs / wall * 60,
        "steady_runs_per_min": steady,
        "median_run_s": walls[len(walls) // 2],
        "ok": outcome.all_ok,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    rows = [measure(args.runs, w) for w in args.workers]
    print(f"{'workers':>7s} {'runs':>5s} {'wall [s]':>9s} {'runs/min':>9s} {'steady runs/min':>16s} {'run [s]':>8s}")
    for r in rows:
        print(
            f"{r['workers']:7d} {r['runs']:5d} {r['wall_s']:9.1f} {r['runs_per_min']:9.1f} "
            f"{r['steady_runs_per_min']:16.1f} {r['median_run_s']:8.2f}" + ("" if r["ok"] else "  (some runs failed)")
        )


if __name__ == "__main__":
    main()
