"""The heterogeneous small body: station keeping, and what today's code learns of what a shape model misses.

The truth is SmallBodyLobeTruth (``plant.density_region = "dense-lobe"``): the Eros-like shape with a lobe 20 %
denser in its +x end (``fmu.tools.polyhedron.lobed_body``). The flight software flies exactly as about the
homogeneous body (GM 1 % off, the rotation; it learns the rest). Per scenario (``eros-heterogeneous-hovering``,
6 h; ``eros-heterogeneous-terminator``, 48 h judged from 24 h) and seed, one commissioning shared by both modes:

* the commissioning model's coefficients beside the truth's and beside the *shape's* (the same shape at one
  density with the same GM, about the body's centre of mass: the field a shape model implies), and the
  differences from the shape: the truth's is what the density adds, the learned one what learning found;
* per mode, the station keeping after the approach (and in the judged window): mean error, delta-v / floor and
  the excess per day;
* per mode, the same along the flown orbit as accelerations (rms per axis over the after-approach nodes, or the
  judged window's): the density's field (truth - shape), the learned correction (learned - shape: the deployed
  model's gravitational terms plus, in the adaptive mode of the terminator, the in-flight estimate's fed
  correction) and what learning leaves of the field (learned - truth). The truth and the shape are the two C
  polyhedra (``fmu.tools.polyhedron_c``, the module the FMU flies) in the body frame, the shape's degree 1 (its
  centroid is ~110 m from the centre of mass) removed, as no library term has it.

    python -m benchmarks.small_body_heterogeneous [--scenarios NAME ...] [--seeds 3 4] [--hours H]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.small_body_field_estimation import estimate_along
from controllers.kernel.harmonics import rotate_z
from controllers.kernel.small_body_library import gravity_field
from cosim.config import load_scenario
from cosim.master.assembly import Mission
from cosim.runner import run, run_commissioning
from cosim.world.small_body import lobe_constants, lobe_shape_constants
from fmu.build import build_fmu
from fmu.tools import polyhedron as P
from fmu.tools.polyhedron_c import CPolyhedron, compile_library

SCENARIOS = {"eros-heterogeneous-hovering": 6.0, "eros-heterogeneous-terminator": 48.0}
_COEFFICIENTS = (("C20", "c20"), ("C22", "c22"), ("C40", "c40"), ("C42", "c42"), ("C44", "c44"))


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan


class Fields:
    """The truth (shape + lobe) and the shape at one density, body frame, in the C module."""

    def __init__(self) -> None:
        body = P.lobed_body()
        k = P.composite_constants(body)
        props = P.mass_properties(body.shape.vertices, body.shape.faces)
        self._tmp = tempfile.TemporaryDirectory(prefix="polyhedron-")
        lib = compile_library(Path(self._tmp.name), "-O3")
        self.shape = CPolyhedron(lib, body.shape.vertices, body.shape.faces, k["g_rho"])
        self.lobe = CPolyhedron(lib, body.region.vertices, body.region.faces, k["g_rho_region"])
        self.uniform = CPolyhedron(lib, body.shape.vertices, body.shape.faces, P.EROS_GM / props.volume)
        self.centroid = props.centroid  # the shape's, in the body's frame

    def truth(self, r_body: np.ndarray) -> np.ndarray:
        return np.array([self.shape.gravity(x)[0] + self.lobe.gravity(x)[0] for x in r_body])

    def shape_model(self, r_body: np.ndarray) -> np.ndarray:
        """The shape at one density with the body's GM, its degree 1 removed: a = grad(U - GM c.r / r^3)."""
        a = np.array([self.uniform.gravity(x)[0] for x in r_body])
        r = np.linalg.norm(r_body, axis=1)[:, None]
        c = self.centroid
        dipole = P.EROS_GM * (c / r**3 - 3.0 * (r_body @ c)[:, None] * r_body / r**5)
        return a - dipole

    def close(self) -> None:
        for poly in (self.shape, self.lobe, self.uniform):
            poly.close()
        self._tmp.cleanup()


def coefficient_rows(model) -> list[tuple[str, float, float, float]]:
    """(name, shape, truth, learned) of the library's coefficients (unnormalised, R = 16 km)."""
    learned, truth, shape = gravity_field(model), lobe_constants(), lobe_shape_constants()
    return [(label, getattr(shape, attr), getattr(truth, attr), learned[label]) for label, attr in _COEFFICIENTS]


def field_report(series, model, theta0: float, omega: float, start_s: float, fields: Fields) -> dict[str, float]:
    """rms per axis over the nodes t >= start_s of the density's field, the learned correction and the rest."""
    t = series.column("time_s")
    sel = t >= start_s - 1e-6
    t = t[sel]
    states = np.hstack([series.column("r_true")[sel], series.column("v_true")[sel]])
    theta = theta0 + omega * t
    r_body = rotate_z(-theta, states[:, :3, None])[:, :, 0]
    truth = rotate_z(theta, fields.truth(r_body)[:, :, None])[:, :, 0]
    shape = rotate_z(theta, fields.shape_model(r_body)[:, :, None])[:, :, 0]
    learned = estimate_along(series, model, t, states)
    return {
        "density": _rms(truth - shape),
        "learned_correction": _rms(learned - shape),
        "learned_minus_truth": _rms(learned - truth),
        "shape_minus_truth": _rms(shape - truth),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=list(SCENARIOS))
    parser.add_argument("--seeds", type=int, nargs="*", default=None, help="default: each scenario's own seed")
    parser.add_argument("--hours", type=float, default=None, help="operations [h] (default: the scenario's)")
    parser.add_argument("--out", default="recordings/benchmarks/small-body-heterogeneous")
    args = parser.parse_args(argv)
    wall0 = time.perf_counter()
    fields = Fields()
    try:
        for name in args.scenarios:
            sc = load_scenario(name)
            hours = args.hours or SCENARIOS[name]
            mission = Mission.assemble(sc, build_fmu(3, model="smallbody-lobe"))
            theta0, omega = mission.body.rotation()
            for seed in args.seeds or [sc.scenario.seed]:
                started = time.perf_counter()
                commissioning = run_commissioning(name, seed=seed)
                print(f"\n{name}, seed {seed}: commissioning learned (unnormalised, R = 16 km)")
                print(f"  {'':5} {'shape':>11} {'truth':>11} {'learned':>11} {'truth-shape':>12} {'learned-shape':>13}")
                for label, shape, truth, learned in coefficient_rows(commissioning.model):
                    print(
                        f"  {label:5} {shape:+11.4e} {truth:+11.4e} {learned:+11.4e} "
                        f"{truth - shape:+12.3e} {learned - shape:+13.3e}"
                    )
                result = run(
                    name,
                    seed=seed,
                    duration_h=hours,
                    commissioning=commissioning,
                    out_dir=args.out,
                    progress=False,
                    record=False,
                )
                judged = result.scenario.orbit.judge_from_h
                start_h = judged if judged is not None and hours > judged else result.scenario.orbit.approach_h
                print(
                    f"  operations ({hours:g} h, wall {time.perf_counter() - started:.0f} s); fields from {start_h:g} h"
                )
                print(
                    f"  {'mode':<9} {'mean [m]':>8} {'dv/floor':>9} {'excess/day':>11} {'judged: mean':>12} "
                    f"{'dv/floor':>9} {'excess/day':>11} | {'density':>8} {'learned':>8} {'left':>8} {'shape left':>10}"
                )
                for mode, m in result.metrics.items():
                    w = m.judged_window
                    f = field_report(result.series[mode], commissioning.model, theta0, omega, 3600.0 * start_h, fields)
                    cells = (
                        f"{w['mean_position_error_m']:12.3f} {w['delta_v_ratio']:9.3f} "
                        f"{1e3 * w['excess_delta_v_per_day_m_s']:8.2f} mm"
                        if w and w.get("delta_v_ratio") is not None and math.isfinite(w["delta_v_ratio"])
                        else f"{'-':>12} {'-':>9} {'-':>11}"
                    )
                    after = (
                        f"{m.mean_position_error_after_approach_m:8.3f} {m.delta_v_floor_ratio_after_approach:9.4f} "
                        f"{1e3 * m.excess_delta_v_per_day_after_approach_m_s:8.2f} mm"
                    )
                    print(
                        f"  {mode:<9} {after} {cells} | "
                        f"{f['density']:8.2e} {f['learned_correction']:8.2e} {f['learned_minus_truth']:8.2e} "
                        f"{f['shape_minus_truth']:10.2e}"
                    )
    finally:
        fields.close()
    print(
        "\n(excess/day: delta-v beyond the floor per day [mm/s]; fields: rms per axis [m/s^2] along the flown orbit: "
        "density = truth - shape, learned = learned - shape, left = learned - truth, shape left = shape - truth)"
    )
    print(f"wall time {time.perf_counter() - wall0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
