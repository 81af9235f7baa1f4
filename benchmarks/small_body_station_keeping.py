"""The small-body study: commissioning learns the field, then adaptive and fixed hold a terminator orbit and
a hovering point about the Eros-like body, through the same loop, assembly and CLI as the Earth studies.

For each scenario (``eros-terminator``, 24 h; ``eros-hovering``, 6 h) and seed: one commissioning (two days
at 40 km, landmark fixes, batch SINDy on the rotating-body library; the flight software is given the rotation,
R = 16 km, the Sun line and GM 1 % off) shared by both modes, then the operations of each mode. Printed:

* what commissioning learned, relative to the polyhedron's own coefficients (the mesh's exact harmonics, an
  independent reference computed by integration over the mesh): GM, C20, C22, C40, C42, C44;
* per mode: the mean and max position error after the approach, delta-v over its floor (terminator: the
  integral of |a_srp| along the flown orbit; hovering: of |a_kin - a_natural|), the RMS navigation error, the
  accepted model updates, NMPC fallbacks and wall time;
* for the terminator orbit, one diagnostic row with the field given to the navigation ("field given",
  ``KNOWN_FIELD``): what the fuel goal needs, against what learning the field achieves;
* the truth model's cost: one polyhedron evaluation and one FMU step (``benchmarks.polyhedron_cost``).

Run: ``python -m benchmarks.small_body_station_keeping [--seeds 3 4] [--quick] [--no-cost] [--no-known-field]``
(``--quick``: 9 h and 2 h of operations).
"""

from __future__ import annotations

import argparse
import math
import time

from controllers.kernel.small_body_library import gravity_field
from cosim.config import load_scenario
from cosim.runner import run, run_commissioning
from cosim.world.small_body import mesh_constants

SCENARIOS = {"eros-terminator": 24.0, "eros-hovering": 6.0}
#: The diagnostic row: the terminator orbit flown with the field *given* to the navigation (the polyhedron's
#: field along the natural reference, as at the Earth's known field), not learned. What is then left for the
#: empirical acceleration is the SRP (5.6e-8 m/s^2, nearly constant on the terminator orbit): a small random
#: walk with a long correlation time. It shows what the fuel goal needs, not what the method achieves.
KNOWN_FIELD = {
    "eros-terminator": {
        "navigation.prior": "known-field",
        "navigation.field_estimation_degree": 0,  # nothing to estimate: the field is given
        "navigation.unmodelled_acceleration_sigma_m_s2": 1e-8,
        "navigation.unmodelled_correlation_time_s": 1e4,
    }
}
QUICK = {"eros-terminator": 9.0, "eros-hovering": 2.0}  # the terminator: its 6 h approach + 3 h
_LEARNED = (("GM", "mu", "mu"), ("C20", "C20", "c20"), ("C22", "C22", "c22"))
_DEGREE4 = (("C40", "C40", "c40"), ("C42", "C42", "c42"), ("C44", "C44", "c44"))


def learned_row(model) -> dict[str, float]:
    """Relative errors of the commissioning model against the mesh's exact coefficients."""
    got, truth = gravity_field(model), mesh_constants()
    out = {}
    for label, key, attr in _LEARNED + _DEGREE4:
        if key in got:
            out[label] = got[key] / getattr(truth, attr) - 1.0
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="*", default=None, help="default: each scenario's own seed")
    parser.add_argument("--quick", action="store_true", help="shorter operations (a smoke run)")
    parser.add_argument("--no-cost", action="store_true", help="skip the truth model's cost table")
    parser.add_argument(
        "--no-known-field", action="store_true", help="skip the diagnostic run with the field given (not learned)"
    )
    parser.add_argument("--out", default="recordings/benchmarks/small-body")
    args = parser.parse_args(argv)
    durations = QUICK if args.quick else SCENARIOS
    wall0 = time.perf_counter()
    rows, learned = [], []
    for name, hours in durations.items():
        for seed in args.seeds or [load_scenario(name).scenario.seed]:
            started = time.perf_counter()
            commissioning = run_commissioning(name, seed=seed)
            learned.append((name, seed, learned_row(commissioning.model), str(commissioning.model)))
            result = run(
                name,
                seed=seed,
                duration_h=hours,
                commissioning=commissioning,
                out_dir=args.out,
                progress=False,
                record=False,
            )
            wall = time.perf_counter() - started
            for mode, m in result.metrics.items():
                rows.append((name, seed, mode, m, wall))
            print(f"done: {name} seed {seed} ({wall:.0f} s)", flush=True)
            if name in KNOWN_FIELD and not args.no_known_field:
                started = time.perf_counter()
                given = KNOWN_FIELD[name]
                result = run(
                    name,
                    mode="fixed",  # with the field given, the filter does not fly the deployed model
                    seed=seed,
                    duration_h=hours,
                    overrides=given,
                    commissioning=run_commissioning(name, seed=seed, overrides=given),
                    out_dir=args.out,
                    progress=False,
                    record=False,
                )
                wall = time.perf_counter() - started
                rows.append((name, seed, "field given", result.metrics["fixed"], wall))
                print(f"done: {name} seed {seed}, field given ({wall:.0f} s)", flush=True)

    print("\nCommissioning (2 days at r = 40 km, landmark fixes 1 m): learned - mesh, relative")
    print(f"{'scenario':<16} {'seed':>4} " + " ".join(f"{label:>9}" for label, *_ in _LEARNED + _DEGREE4))
    for name, seed, errors, _ in learned:
        cells = [f"{errors[label]:+9.1e}" if label == "GM" else f"{errors[label]:+8.2%}" for label in errors]
        print(f"{name:<16} {seed:>4} " + " ".join(f"{c:>9}" for c in cells))

    print("\nOperations (after the approach)")
    header = f"{'scenario':<16} {'seed':>4} {'mode':<11} {'mean [m]':>9} {'max [m]':>8} {'dv/floor':>9} "
    print(header + f"{'dv [m/s]':>9} {'nav [m]':>8} {'updates':>7} {'fallb.':>6} {'kept':>5} {'wall [s]':>8}")
    for name, seed, mode, m, wall in rows:
        print(
            f"{name:<16} {seed:>4} {mode:<11} {m.mean_position_error_after_approach_m:>9.3f} "
            f"{m.max_position_error_after_approach_m:>8.2f} {m.delta_v_floor_ratio_after_approach:>9.4f} "
            f"{m.delta_v_after_approach_m_s:>9.4f} {m.rms_navigation_position_error_m:>8.3f} "
            f"{m.accepted_model_updates:>7d} {m.nmpc_failures:>6d} {'yes' if m.station_kept else 'NO':>5} {wall:>8.0f}"
        )
    if not args.no_cost:
        from benchmarks.polyhedron_cost import fmu_costs, gravity_costs

        print("\nTruth model cost (polyhedron.c -O3 per evaluation; FmuPlant.step(60 s) at 40 km)")
        for faces, _edges, _verts, gravity, *_ in gravity_costs(500):
            print(f"  polyhedron gravity, {faces} faces: {gravity * 1e6:7.1f} us")
        for label, cost in fmu_costs(100):
            print(f"  FMU step, {label:<34} {cost * 1e3:7.3f} ms")
    print(f"\nwall time {time.perf_counter() - wall0:.0f} s")
    return 0 if all(math.isfinite(r[3].mean_position_error_after_approach_m) for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
