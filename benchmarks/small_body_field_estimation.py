"""What in-flight gravity estimation buys the terminator orbit's station keeping, in the closed loop.

``eros-terminator`` (24 h after commissioning, adaptive mode) with and without the in-flight field estimate
(``navigation.field_estimation_degree``: a batch orbit determination of a full degree-N harmonic correction on
top of the deployed degree-4 model, over the operations' landmark fixes and thrust, re-solved every interval
and fed to the filter along the reference once its formal error ahead is below sigma_m; docs/small_body.md,
"In-flight field estimation"). One commissioning per seed is shared by the variants (the estimate's keys are
not commissioning inputs).

Printed per run: the mean position error and delta-v / floor after the approach, both by window; per solve
its cost, the fit's residual, the formal error ahead (with the Kaula omission beyond N), the sigma_m set, and
against them the true error of the estimate along the flown orbit over the next interval: the truth's
a_natural there (the run's ``a_natural_true``, the study's only use of the truth) minus the deployed model's
gravitational terms minus the correction.

    python -m benchmarks.small_body_field_estimation [--seeds 3 5] [--hours 24] [--degree 8] [--interval 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controllers.kernel.harmonics import coefficient_list, field_basis, rotate_z
from cosim.runner import run, run_commissioning

SCENARIO = "eros-terminator"
WINDOWS_H = ((6.0, 11.0), (11.0, 24.0), (18.0, 24.0))


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else float("nan")


def study(seed: int, hours: float, variants: dict[str, dict], out_dir: str) -> None:
    comm = run_commissioning(SCENARIO, overrides={"scenario.seed": seed})
    lib = comm.model.library
    gravitational = np.array([t.gravitational for t in lib.terms])
    for label, overrides in variants.items():
        started = time.perf_counter()
        result = run(
            SCENARIO,
            mode="adaptive",
            duration_h=hours,
            overrides={"scenario.seed": seed, **overrides},
            out_dir=out_dir,
            progress=False,
            record=False,
            report=False,
            commissioning=comm,
        )
        wall = time.perf_counter() - started
        m = result.metrics["adaptive"]
        s = result.series["adaptive"]
        t, r, v = s.column("time_s"), s.column("r_true"), s.column("v_true")
        dv, floor, err = s.column("delta_v"), s.column("delta_v_lower_bound"), s.column("position_error")
        windows = []
        for a, b in WINDOWS_H:
            i, j = int(np.searchsorted(t, a * 3600.0)), min(int(np.searchsorted(t, b * 3600.0)), len(t) - 1)
            if j > i:
                windows.append(
                    f"{a:g}-{b:g} h {(dv[j] - dv[i]) / (floor[j] - floor[i]):.2f}x {np.mean(err[i:j]):.2f} m"
                )
        print(
            f"seed {seed} {label:10s} mean error {m.mean_position_error_after_approach_m:.3f} m, "
            f"dv/floor {m.delta_v_ratio_after_approach:.2f} (by window: {'; '.join(windows)}), "
            f"nav {m.rms_navigation_position_error_m:.3f} m, {m.accepted_model_updates} model updates, "
            f"wall {wall:.0f} s",
            flush=True,
        )
        solves = [e for e in s.events if e.kind == "field_estimate"]
        if not solves:
            continue
        # the deployed model's gravitational terms along the flown orbit, with its coefficients node by node
        coefficients = s.column("coefficients")
        states = np.hstack([r, v])
        a_model = np.empty_like(r)
        for c in np.unique(coefficients, axis=0):
            sel = np.all(coefficients == c, axis=1)
            cg = c.reshape(lib.n_terms, -1).copy()
            cg[~gravitational] = 0.0
            a_model[sel] = comm.model.with_coefficients(cg.reshape(-1)).predict_si(states[sel], t[sel])
        miss = s.column("a_natural_true") - a_model
        print(
            "    solve [h]  fixes  it  cost [s]  resid [m]  formal+omission ahead  sigma_m   fed  |  next interval: "
            "true error of the estimate, of what is fed, the miss without"
        )
        for k, e in enumerate(solves):
            val = e.values
            degree = next(n for n in range(2, 21) if len(coefficient_list(n)) == len(val["delta_c"]))
            end = solves[k + 1].time_s if k + 1 < len(solves) else t[-1] + 1.0
            sel = (t >= e.time_s - 1e-9) & (t < end - 1e-9)
            theta = val["rotation_angle0"] + val["rotation_rate"] * t[sel]
            r_body = rotate_z(-theta, r[sel][:, :, None])[:, :, 0]
            basis = rotate_z(theta, field_basis(r_body, coefficient_list(degree), val["gm"], val["radius_m"]))
            estimate = np.einsum("kip,p->ki", basis, np.asarray(val["delta_c"]))
            fed = estimate * np.asarray(val["weight_along_reference"])[: len(t)][sel][:, None]
            ahead = float(np.hypot(val["formal_sigma_m_s2"], val["omission_sigma_m_s2"]))
            print(
                f"    {e.time_s / 3600:8.2f} {val['n_fixes']:6d} {val['iterations']:3d} {val['solve_time_s']:9.2f} "
                f"{val['residual_rms_m']:10.3f}  {ahead:21.2e}  {val['sigma_m_s2']:.2e}  "
                f"{'yes' if val['fed'] else 'no ':3s}"
                f"  |  {_rms(miss[sel] - estimate):.2e}  {_rms(miss[sel] - fed):.2e}  {_rms(miss[sel]):.2e}"
            )
        cost = [e.values["solve_time_s"] for e in solves]
        print(f"    estimator: {np.mean(cost):.2f} s per solve (max {np.max(cost):.2f}), {np.sum(cost):.1f} s per run")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[3])
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--degree", type=int, default=8)
    parser.add_argument("--interval", type=float, default=1.0, help="re-solve interval [h]")
    parser.add_argument("--out", default="recordings")
    args = parser.parse_args(argv)
    variants = {
        "off": {"navigation.field_estimation_degree": 0},
        f"degree {args.degree}": {
            "navigation.field_estimation_degree": args.degree,
            "navigation.field_estimation_interval_h": args.interval,
        },
    }
    wall = time.perf_counter()
    for seed in args.seeds:
        study(seed, args.hours, variants, args.out)
    print(f"\nwall time {time.perf_counter() - wall:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
