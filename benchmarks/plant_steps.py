"""Plant steps per second through :class:`cosim.world.plant.FmuPlant`, and where the time goes.

For each force configuration, with 60 s communication steps, it times

* ``adapter``: ``FmuPlant.step`` (set u and density_scale, doStep, get all outputs, build PlantOutputs),
* ``doStep``: the raw ctypes ``fmi3DoStep`` alone, which is the physics plus one foreign call,
* ``call``: a raw one-value ``fmi3GetFloat64``, the cost of crossing into the FMU at all,

and reports ``overhead = adapter - doStep`` (the Python/FMI cost the adapter adds per step).

Run: ``python -m benchmarks.plant_steps [--steps 5000] [--fmi-version 3]``.
"""

from __future__ import annotations

import argparse
import ctypes
import time

import numpy as np

from cosim.world.plant import FmuPlant
from fmu.build import build_fmu

CONFIGURATIONS = {
    "point mass": dict(gravity_degree=0, gravity_order=0, enable_drag=False, enable_srp=False, enable_third_body=False),
    "J2 + exp. drag": dict(
        gravity_degree=2, gravity_order=0, enable_drag=True, density_model=1, enable_srp=False, enable_third_body=False
    ),
    "full 8x8 (default)": {},
    "full 8x8, Harris-Priester": dict(density_model=2),
    "full 20x20": dict(gravity_degree=20, gravity_order=20),
}
STEP = 60.0


def _best_of(repeats: int, run) -> float:
    return min(run() for _ in range(repeats))


def _time_adapter(plant: FmuPlant, n_steps: int) -> float:
    plant.reset()
    u = np.zeros(3)
    start = time.perf_counter()
    for _ in range(n_steps):
        plant.step(STEP, u)
    return (time.perf_counter() - start) / n_steps


def _time_raw_do_step(plant: FmuPlant, n_steps: int) -> float:
    plant.reset()
    calls, instance = plant._calls, plant._instance  # the adapter's own pre-resolved entry points
    t = plant.time
    start = time.perf_counter()
    for _ in range(n_steps):
        if calls.step(instance, t, STEP) != 0:
            raise RuntimeError(f"doStep failed: {plant.last_message}")
        t += STEP
    return (time.perf_counter() - start) / n_steps


def _time_raw_call(plant: FmuPlant, n_calls: int) -> float:
    calls, instance = plant._calls, plant._instance
    slot = plant._slots["altitude"]
    vr_type = ctypes.c_uint32 if plant.fmi_version == 3 else ctypes.c_uint
    vrs = (vr_type * 1)(*slot.value_references)
    value = (ctypes.c_double * 1)()
    start = time.perf_counter()
    for _ in range(n_calls):
        calls.get_real(instance, vrs, 1, value, 1)
    return (time.perf_counter() - start) / n_calls


def run(n_steps: int, fmi_version: int) -> list[dict[str, float | str]]:
    path = build_fmu(fmi_version)
    rows = []
    for name, parameters in CONFIGURATIONS.items():
        with FmuPlant(path, parameters) as plant:
            adapter = _best_of(3, lambda: _time_adapter(plant, n_steps))
            raw = _best_of(3, lambda: _time_raw_do_step(plant, n_steps))
            call = _best_of(3, lambda: _time_raw_call(plant, n_steps))
        rows.append(dict(configuration=name, adapter=adapter, do_step=raw, call=call))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="communication steps per timing")
    parser.add_argument("--fmi-version", type=int, choices=[2, 3], default=3)
    args = parser.parse_args(argv)
    rows = run(args.steps, args.fmi_version)
    print(f"FMI {args.fmi_version}, {STEP:.0f} s communication steps, best of 3 x {args.steps} steps")
    header = (
        f"{'configuration':28s} {'steps/s':>9s} {'adapter us':>11s} {'doStep us':>10s} "
        f"{'overhead us':>12s} {'call us':>8s}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        adapter, raw, call = row["adapter"], row["do_step"], row["call"]
        print(
            f"{row['configuration']:28s} {1.0 / adapter:9.0f} {adapter * 1e6:11.2f} {raw * 1e6:10.2f} "
            f"{(adapter - raw) * 1e6:12.2f} {call * 1e6:8.2f}"
        )
    print("doStep = physics + integration + one ctypes call; overhead = what the Python adapter adds.")


if __name__ == "__main__":
    main()
