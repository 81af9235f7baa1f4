"""Cost of the small-body truth model: one polyhedron gravity evaluation, and one FMU communication step.

Part 1 compiles ``fmu/smallbody/polyhedron.c`` with ``-O3`` (the flags of the FMU's CMake Release build)
and times, through ctypes, one gravity evaluation (potential, acceleration, Laplacian), one solid-angle
sum (the inside test) and one shadow ray for meshes of several sizes; the cost of a bare ctypes call
(measured on a point outside the bounding sphere, where ``polyhedron_contains`` returns at once) is
subtracted. Part 2 times ``FmuPlant.step(60 s)`` of the built SmallBodyTruth FMU on a 40 km orbit.

Run: ``python -m benchmarks.polyhedron_cost [--calls 2000] [--steps 300]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.world.plant import FmuPlant
from fmu.build import build_fmu
from fmu.tools import polyhedron as P
from fmu.tools.polyhedron_c import CPolyhedron, compile_library

SUBDIVISIONS = (6, 10, 14)  # 720, 2000 (the FMU's mesh), 3920 faces
FMU_CASES = {
    "point mass, no SRP/tide": dict(gravity_model=0, enable_srp=False, enable_third_body=False),
    "degree-2 harmonics": dict(gravity_model=2, enable_srp=False, enable_third_body=False),
    "polyhedron, no SRP/tide": dict(gravity_model=1, enable_srp=False, enable_third_body=False),
    "polyhedron + SRP + tide (default)": {},
}


def _per_call(function, calls: int, repeats: int = 5) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def _mesh_costs(body: CPolyhedron, calls: int) -> tuple[float, float, float, float]:
    x, far, back = np.array([40e3, 1e3, 2e3]), np.array([1e6, 0.0, 0.0]), [-1.0, 0.0, 0.0]
    overhead = _per_call(lambda: body.contains(far), calls)
    gravity = _per_call(lambda: body.gravity(x), calls) - overhead
    solid = _per_call(lambda: body.solid_angle(x), calls) - overhead
    ray = _per_call(lambda: body.ray_hits(x, back), calls) - overhead
    return gravity, solid, ray, overhead


def gravity_costs(calls: int) -> list[tuple]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        library = compile_library(Path(tmp), optimisation="-O3")
        for n in SUBDIVISIONS:
            mesh = P.eros_like_mesh(n)
            k = P.body_constants(mesh)
            with CPolyhedron(library, mesh.vertices, mesh.faces, k["g_rho"]) as body:
                rows.append((len(mesh.faces), mesh.n_edges, len(mesh.vertices), *_mesh_costs(body, calls)))
    return rows


def fmu_costs(steps: int) -> list[tuple]:
    path = build_fmu(3, model="smallbody")
    radius = 40e3
    start = {"r0": [radius, 0.0, 0.0], "v0": [0.0, 0.0, math.sqrt(P.EROS_GM / radius)]}  # polar
    rows = []
    for label, case in FMU_CASES.items():
        with FmuPlant(path, {**start, **case}) as plant:
            best = math.inf
            for _ in range(3):
                plant.reset()
                begin = time.perf_counter()
                for _ in range(steps):
                    plant.step(60.0)
                best = min(best, (time.perf_counter() - begin) / steps)
            rows.append((label, best))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args(argv)

    print("polyhedron.c (-O3), per call, ctypes overhead subtracted")
    print(f"{'faces':>6} {'edges':>6} {'verts':>6} {'gravity':>10} {'solid ang':>10} {'ray':>10} {'ctypes':>8}")
    for faces, edges, verts, gravity, solid, ray, overhead in gravity_costs(args.calls):
        print(
            f"{faces:>6} {edges:>6} {verts:>6} {gravity * 1e6:>8.1f}us {solid * 1e6:>8.1f}us "
            f"{ray * 1e6:>8.1f}us {overhead * 1e6:>6.1f}us"
        )
    print()
    print(f"SmallBodyTruth FMU (FMI 3.0, 2000 faces), FmuPlant.step(60 s), 40 km polar orbit, {args.steps} steps")
    for label, cost in fmu_costs(args.steps):
        print(f"  {label:<36} {cost * 1e3:8.3f} ms/step")


if __name__ == "__main__":
    main()
