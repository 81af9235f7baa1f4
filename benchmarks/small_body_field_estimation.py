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

The cheap experiment (issue 30, item 1), ``--given`` (on by default): the field *given* to the navigation as
in the study's diagnostic (``navigation.prior = "known-field"``, sigma_m 1e-8, tau_m 1e4 s, the fixed mode:
``KNOWN_FIELD``), but given with the degree-N estimate's *actual* error. The truth's field along the reference
plus the estimate's error there is the estimate itself: the deployed model's gravitational terms plus the
correction, along the reference, fed in place of the truth's (the flight software's feed of the reference's
field, ``controllers.flight.operations.reference_field_residual``, replaced for these runs only). Three rows:

* ``given``: the truth's field (the diagnostic, what a perfect field buys);
* ``given+est``: the estimates as the shipped adaptive run made them (each fed solve's correction from its
  solve on, on the model deployed then; before the first fed solve, the deployed model alone);
* ``given+last``: the run's last fed estimate (a day of fixes at 24 h), along the whole reference.

So the fuel is the NMPC answering a navigation whose random walk keeps what the fixes know (sigma_m 1e-8 instead
of the estimate's rms error), with the estimate's error left in its force model: what the fuel goal needs.

    python -m benchmarks.small_body_field_estimation [--seeds 3 5] [--hours 24] [--degree 8] [--interval 1]
        [--no-given]
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from collections.abc import Callable, Iterator

import numpy as np

from controllers.flight import operations as flight_operations
from controllers.kernel.harmonics import coefficient_list, field_basis, rotate_z
from controllers.kernel.library import SindyModel
from cosim.master.step import ModeSeries
from cosim.runner import run, run_commissioning
from cosim.world.reference import ReferenceTrajectory, interpolate_nodes

SCENARIO = "eros-terminator"
WINDOWS_H = ((6.0, 11.0), (11.0, 24.0), (18.0, 24.0))
#: The field-given diagnostic's navigation (benchmarks.small_body_station_keeping.KNOWN_FIELD): the field fed
#: along the reference, the random walk sized for the SRP alone.
KNOWN_FIELD = {
    "navigation.prior": "known-field",
    "navigation.field_estimation_degree": 0,
    "navigation.unmodelled_acceleration_sigma_m_s2": 1e-8,
    "navigation.unmodelled_correlation_time_s": 1e4,
}


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else float("nan")


def summary(seed: int, label: str, mode: str, result, wall: float) -> str:
    """The row of one run: after the approach, by window, and the navigation's position and velocity error."""
    m = result.metrics[mode]
    s = result.series[mode]
    t, dv, floor, err = (
        s.column("time_s"),
        s.column("delta_v"),
        s.column("delta_v_floor"),
        s.column("position_error"),
    )
    after = t >= 3600.0 * m.arrival_h if math.isfinite(m.arrival_h) else np.zeros(t.size, dtype=bool)
    error_v = (s.column("v_estimate") - s.column("v_true"))[after]
    held = np.all(np.isfinite(error_v), axis=1)  # nodes with an estimate (none while a diverged filter restarts)
    velocity = _rms(error_v[held])  # truth-based, rms per axis
    windows = []
    for a, b in WINDOWS_H:
        i, j = int(np.searchsorted(t, a * 3600.0)), min(int(np.searchsorted(t, b * 3600.0)), len(t) - 1)
        if j > i:
            windows.append(f"{a:g}-{b:g} h {(dv[j] - dv[i]) / (floor[j] - floor[i]):.2f}x {np.mean(err[i:j]):.2f} m")
    return (
        f"seed {seed} {label:10s} mean error {m.mean_position_error_after_approach_m:.3f} m, "
        f"dv/floor {m.delta_v_floor_ratio_after_approach:.2f}, "
        f"excess {1e3 * m.excess_delta_v_per_day_after_approach_m_s:.1f}"
        f" mm/s/day (by window: {'; '.join(windows)}), nav {m.rms_navigation_position_error_m:.3f} m, "
        f"{1e3 * velocity:.3f} mm/s per axis"
        + (f" ({int(np.sum(~held))} nodes without an estimate)" if not held.all() else "")
        + f", {m.accepted_model_updates} model updates, wall {wall:.0f} s"
    )


def estimate_along_reference(
    series: ModeSeries, model: SindyModel, reference: ReferenceTrajectory, last: bool
) -> np.ndarray:
    """The gravitational field the shipped adaptive run's estimate gives along the reference's nodes (M, 3)
    (:func:`estimate_along`; the reference starts at the library epoch)."""
    times = reference.step_s * np.arange(len(reference.states))
    return estimate_along(series, model, times, reference.states, last)


def estimate_along(
    series: ModeSeries, model: SindyModel, times: np.ndarray, states: np.ndarray, last: bool = False
) -> np.ndarray:
    """The gravitational field an adaptive run's estimate gives at ``states`` (M, 6) and ``times`` (M,) [s]
    (M, 3): the deployed model's gravitational terms (its coefficients at each time) plus the latest fed solve's
    degree-N correction (``last``: the run's last fed solve and last model at every time)."""
    lib = model.library
    gravitational = np.array([t.gravitational for t in lib.terms])
    r = states[:, :3]
    t_run, coefficients = series.column("time_s"), series.column("coefficients")
    k = np.clip(np.searchsorted(t_run, times, side="right") - 1, 0, len(t_run) - 1)
    if last:
        k[:] = len(t_run) - 1
    field = np.zeros_like(r)
    for c in np.unique(coefficients[k], axis=0):
        sel = np.all(coefficients[k] == c, axis=1)
        cg = c.reshape(lib.n_terms, -1).copy()
        cg[~gravitational] = 0.0
        field[sel] = model.with_coefficients(cg.reshape(-1)).predict_si(states[sel], times[sel])
    fed = [e for e in series.events if e.kind == "field_estimate" and e.values["fed"]]
    for n, e in enumerate(fed):
        if last and n < len(fed) - 1:
            continue
        end = fed[n + 1].time_s if n + 1 < len(fed) and not last else np.inf
        sel = (times >= (0.0 if last else e.time_s) - 1e-9) & (times < end - 1e-9)
        val = e.values
        degree = next(d for d in range(2, 21) if len(coefficient_list(d)) == len(val["delta_c"]))
        theta = val["rotation_angle0"] + val["rotation_rate"] * times[sel]
        r_body = rotate_z(-theta, r[sel][:, :, None])[:, :, 0]
        basis = rotate_z(theta, field_basis(r_body, coefficient_list(degree), val["gm"], val["radius_m"]))
        field[sel] += np.einsum("kip,p->ki", basis, np.asarray(val["delta_c"]))
    return field


@contextlib.contextmanager
def field_fed(along_reference: Callable[[ReferenceTrajectory], np.ndarray]) -> Iterator[None]:
    """Within it, a "known-field" navigation is fed ``along_reference(reference)`` (M, 3) as the gravity field
    along the reference, in place of the truth's: the flight software's feed
    (:func:`controllers.flight.feeds.reference_field_residual`, the field minus what the filter's own force
    model has, as the executive calls it) plus ``along_reference(reference)`` minus the truth's there."""
    original = flight_operations.reference_field_residual

    def fed(reference: ReferenceTrajectory, model: SindyModel):
        truth_fed = original(reference, model)
        if truth_fed is None or reference.acceleration is None:
            return truth_fed
        change = along_reference(reference) - reference.acceleration
        return lambda t: truth_fed(t) + interpolate_nodes(change, reference.step_s, t)

    flight_operations.reference_field_residual = fed  # type: ignore[assignment]
    try:
        yield
    finally:
        flight_operations.reference_field_residual = original  # type: ignore[assignment]


def given_study(seed: int, hours: float, shipped: ModeSeries, model: SindyModel, out_dir: str) -> None:
    """The cheap experiment's three rows (the module docstring): the field given, exactly or with the
    shipped run's estimate's error."""
    comm = run_commissioning(SCENARIO, overrides={"scenario.seed": seed, **KNOWN_FIELD})
    fields: dict[str, Callable[[ReferenceTrajectory], np.ndarray] | None] = {
        "given": None,
        "given+est": lambda ref: estimate_along_reference(shipped, model, ref, last=False),
        "given+last": lambda ref: estimate_along_reference(shipped, model, ref, last=True),
    }
    for label, along in fields.items():
        started = time.perf_counter()
        with field_fed(along) if along is not None else contextlib.nullcontext():
            result = run(
                SCENARIO,
                mode="fixed",  # with the field given, the filter does not fly the deployed model
                duration_h=hours,
                overrides={"scenario.seed": seed, **KNOWN_FIELD},
                out_dir=f"{out_dir}/{label}",  # the fed field is no scenario key: one folder per row
                progress=False,
                record=False,
                report=False,
                commissioning=comm,
            )
        print(summary(seed, label, "fixed", result, time.perf_counter() - started), flush=True)


def study(seed: int, hours: float, variants: dict[str, dict], out_dir: str, given: bool = True) -> None:
    comm = run_commissioning(SCENARIO, overrides={"scenario.seed": seed})
    lib = comm.model.library
    gravitational = np.array([t.gravitational for t in lib.terms])
    shipped = None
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
        print(summary(seed, label, "adaptive", result, time.perf_counter() - started), flush=True)
        s = result.series["adaptive"]
        t, r, v = s.column("time_s"), s.column("r_true"), s.column("v_true")
        solves = [e for e in s.events if e.kind == "field_estimate"]
        if not solves:
            continue
        shipped = s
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
    if given and shipped is not None:
        given_study(seed, hours, shipped, comm.model, out_dir)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[3])
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--degree", type=int, default=8)
    parser.add_argument("--interval", type=float, default=1.0, help="re-solve interval [h]")
    parser.add_argument("--out", default="recordings")
    parser.add_argument(
        "--no-given", action="store_true", help="skip the cheap experiment (the field given, with the estimate's error)"
    )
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
        study(seed, args.hours, variants, args.out, given=not args.no_given)
    print(f"\nwall time {time.perf_counter() - wall:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
