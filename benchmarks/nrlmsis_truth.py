"""Does the plant apply NRLMSIS? The density the FMU integrates against pymsis at the same points and times.

The truth FMU integrates drag with its exponential table times ``density_scale``, which the world sets once
per 10 s plant step (:class:`cosim.world.truth_atmosphere.NrlmsisAtmosphere`). This flies the plant (no
thrust) through a day from ``--epoch`` as the master does, but reads its outputs ``--sub`` times inside
every step, with the step's multiplier held, and compares the density it applied there with pymsis
evaluated independently at the same positions and times. The error is what the held, tabulated ratio
misses inside the steps; the acceptance is <= 1 % RMS and <= 3 % at worst.

It also reports what the atmosphere costs per plant step (thread CPU time and wall time).

Run: ``python -m benchmarks.nrlmsis_truth [--epoch 2024-05-10T12:00:00Z] [--hours 24] [--sub 5]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cosim.config import load_scenario
from cosim.master.assembly import Mission
from cosim.world.plant import FmuPlant
from cosim.world.truth_atmosphere import NrlmsisAtmosphere, truth_atmosphere
from fmu.build import build_fmu


def fly(epoch: str, hours: float, step_s: float = 10.0, sub: int = 5, version: str = "nrlmsis2.1") -> dict:
    """Fly ``hours`` from ``epoch`` without thrust; the applied density and pymsis's at every sub-point."""
    sc = load_scenario("vleo-gannon-2024").replace(
        {"scenario.epoch": epoch, "scenario.duration_h": hours, "plant.atmosphere": version}
    )
    plant_path = build_fmu(fmi_version=3)
    mission = Mission.assemble(sc, plant_path)
    atmosphere = truth_atmosphere(sc)
    assert isinstance(atmosphere, NrlmsisAtmosphere)
    n = round(hours * 3600.0 / step_s)
    times, positions, applied = np.empty(n * sub), np.empty((n * sub, 3)), np.empty(n * sub)
    cpu = wall = 0.0
    zero = np.zeros(3)
    with FmuPlant(plant_path, mission.plant_parameters(mission.reference_start(), commissioning=False)) as plant:
        truth = plant.outputs()
        for k in range(n):
            c0, w0 = time.thread_time(), time.perf_counter()
            scale = atmosphere.density_scale(k * step_s, step_s, truth)
            cpu += time.thread_time() - c0
            wall += time.perf_counter() - w0
            for j in range(sub):
                truth = plant.step(step_s / sub, zero, density_scale=scale)
                i = k * sub + j
                times[i], positions[i], applied[i] = truth.time, truth.r, truth.density
    # pymsis at the same points, in one independent call. NRLMSIS jumps where its indices change (every 3 h);
    # the plant's output at t closes the interval before t, so it is compared with the limit from the left.
    reference = atmosphere.density(times - 1e-6, positions)
    error = applied / reference - 1.0
    ends = error[sub - 1 :: sub]  # at the communication points alone
    return {
        "steps": n,
        "rms": float(np.sqrt(np.mean(error**2))),
        "max": float(np.max(np.abs(error))),
        "rms_at_steps": float(np.sqrt(np.mean(ends**2))),
        "max_at_steps": float(np.max(np.abs(ends))),
        "density_range": (float(reference.min()), float(reference.max())),
        "cpu_us_per_step": 1e6 * cpu / n,
        "wall_us_per_step": 1e6 * wall / n,
        "tables": atmosphere.tables,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epoch", default="2024-05-10T12:00:00Z", help="start (the Gannon storm's onset by default)")
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--sub", type=int, default=5, help="outputs read inside each 10 s plant step")
    parser.add_argument("--version", default="nrlmsis2.1", choices=("nrlmsis2.1", "nrlmsis2.0"))
    args = parser.parse_args()
    r = fly(args.epoch, args.hours, sub=args.sub, version=args.version)
    lo, hi = r["density_range"]
    head = f"{args.version} from {args.epoch} for {args.hours:g} h: {r['steps']} plant steps of 10 s"
    print(f"{head}, {args.sub} points each")
    print(f"  density along the flight: {lo:.3g} ... {hi:.3g} kg/m^3")
    print(f"  applied / pymsis - 1, inside the steps: RMS {100 * r['rms']:.3f} %, max {100 * r['max']:.3f} %")
    rms, worst = 100 * r["rms_at_steps"], 100 * r["max_at_steps"]
    print(f"  at the communication points:          RMS {rms:.3f} %, max {worst:.3f} %")
    print(
        f"  cost: {r['cpu_us_per_step']:.1f} us thread CPU, {r['wall_us_per_step']:.1f} us wall per plant step "
        f"({r['tables']} tables of the orbit ahead)"
    )


if __name__ == "__main__":
    main()
