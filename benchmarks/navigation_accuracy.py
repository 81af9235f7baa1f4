"""Navigation accuracy against the truth FMU at three GNSS noise levels.

Truth: the OrbitTruth FMU on a 250 km, 51.6 deg circular orbit with a degree-8 gravity field and drag, so
the filter's two-body + J2 force model misses about 1e-4 m/s^2 per axis (tesseral and higher zonal
harmonics, drag) that the DMC states must pick up. For sigma_r in {0.1, 1, 10} m (sigma_v = sigma_r / 100 s,
the ratio of the default 1 m / 1 cm/s receiver) the script prints, after a 30-minute settling time:

* RMS position, velocity and natural-acceleration errors (3D),
* mean NEES (6 dof: r, v), mean NIS (6 dof) and mean acceleration NEES (3 dof),
* what the acceleration error does to drag identification: the least-squares projection of the error onto
  the library's drag field, relative to the projection of the FMU's true drag onto the same field (signed
  mean over the runs: the bias; and RMS), and the orbit-averaged along-track error,
* the consistency of P_a: the mean acceleration NEES (3 expected) and the ratio of the mean squared error
  to the mean trace of P_a (1 expected),
* the median cost of one filter step (``NavigationFilter.step`` alone: propagation, gate, update and the
  estimate, not the sensor),

and, at the end, the median cost of a filter step over all levels and of one guidance command during a
planned transfer (``Guidance.command``: the target the NMPC gets at each control step of the approach).

The same :class:`controllers.navigation.filter.NavigationConfig` (the default tuning) is used at every noise level.

Run: ``python -m benchmarks.navigation_accuracy [--orbits 4] [--runs 3] [--model random-walk]``; ``--model``
picks the empirical-acceleration model (:data:`controllers.navigation.filter.EMPIRICAL_MODELS`); ``--timing``
prints only the two costs (``--timing --orbits 1 --runs 5``: 5 runs of 537 fixes, a few seconds);
``--shadow 2e-6`` adds the change-detection shadow filter (``NavigationConfig.change_detection_sigma``).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from controllers.kernel.frames import rtn_basis
from controllers.kernel.library import CandidateLibrary
from controllers.kernel.orbits import circular_state
from controllers.navigation.filter import (
    EMPIRICAL_MODELS,
    NavigationConfig,
    NavigationEstimate,
    NavigationFilter,
    two_body_j2_model,
)
from cosim.world.reference import circular_reference
from cosim.world.sensor import GnssSensor, SensorConfig

ORBIT_PERIOD_250KM = 5370.0  # s
NOISE_LEVELS_M = (0.1, 1.0, 10.0)
VELOCITY_TO_POSITION_SIGMA = 0.01  # 1/s: sigma_v = sigma_r / 100 s, as for the default 1 m / 1 cm/s
SETTLING_TIME = 1800.0  # s, excluded from the statistics (DMC states start at zero)


@dataclass(frozen=True)
class TruthTrajectory:
    """Truth sampled at the fix epochs (SI, ECI): t (N,), x = [r, v] (N, 6), a_natural and a_drag (N, 3)."""

    t: np.ndarray
    x: np.ndarray
    a_natural: np.ndarray
    a_drag: np.ndarray


def fmu_truth(
    fmu_path,
    duration: float,
    fix_interval: float = 10.0,
    altitude: float = 250e3,
    inclination_deg: float = 51.6,
    gravity_degree: int = 8,
    ballistic_area: float = 4.5,
    mass: float = 1000.0,
) -> TruthTrajectory:
    """Coast the truth FMU from a circular orbit and sample it at the fix interval.

    Args:
        fmu_path: the truth FMU (e.g. the ``truth_fmu3`` fixture).
        duration: length [s].
        fix_interval: sampling interval [s].
        altitude: initial altitude [m].
        inclination_deg: orbit inclination [deg].
        gravity_degree: degree and order of the truth gravity field.
        ballistic_area: drag area [m^2] (Cd = 2.2), with ``mass`` [kg]: B = 2.2 * area / mass.
        mass: spacecraft mass [kg].
    """
    from cosim.world.plant import FmuPlant

    x0 = circular_state(altitude, inclination_deg=inclination_deg)
    parameters: dict[str, float | list[float] | bool | int] = {
        "r0": list(x0[:3]),
        "v0": list(x0[3:]),
        "mass0": mass,
        "drag_coefficient": 2.2,
        "drag_area": ballistic_area,
        "gravity_degree": gravity_degree,
        "gravity_order": gravity_degree,
        "enable_drag": True,
        "enable_srp": False,
        "enable_third_body": False,
    }
    n_steps = round(duration / fix_interval)
    with FmuPlant(fmu_path, parameters=parameters) as plant:
        out = plant.propagate(n_steps, fix_interval)
    return TruthTrajectory(out["time"], np.hstack([out["r"], out["v"]]), out["a_natural"], out["a_drag"])


def sensor_config(position_sigma: float) -> SensorConfig:
    """White-noise receiver with sigma_v = sigma_r / 100 s."""
    return SensorConfig(position_sigma=position_sigma, velocity_sigma=VELOCITY_TO_POSITION_SIGMA * position_sigma)


@dataclass(frozen=True)
class RunStatistics:
    """Per-epoch statistics of one filter run over a truth trajectory (settled epochs only)."""

    t: np.ndarray
    position_error: np.ndarray  # (K, 3) m
    velocity_error: np.ndarray  # (K, 3) m/s
    acceleration_error: np.ndarray  # (K, 3) m/s^2
    nees: np.ndarray  # (K,) 6 dof
    nees_acceleration: np.ndarray  # (K,) 3 dof
    trace_p_a: np.ndarray  # (K,) trace of P_a [m^2/s^4]
    nis: np.ndarray  # (K,) NaN where no fix was processed
    step_seconds: np.ndarray  # (N,) wall time of each step
    rejected: int
    resets: int = 0  # the filter's re-initialisations after a divergence
    shadow_resets: int = 0  # its change-detection shadow's (0 without one)
    changes_detected: int = 0


_DEFAULT_NAVIGATION_CONFIG = NavigationConfig()


def run_filter(
    truth: TruthTrajectory,
    sensor: GnssSensor,
    config: NavigationConfig = _DEFAULT_NAVIGATION_CONFIG,
    settling_time: float = SETTLING_TIME,
) -> RunStatistics:
    """Run a fresh filter over the truth and collect errors and consistency statistics."""
    nav = NavigationFilter(config)
    estimates: list[NavigationEstimate] = []
    durations = np.empty(truth.t.size)
    for k, (tk, xk) in enumerate(zip(truth.t, truth.x, strict=True)):
        fix = sensor.measure(tk, xk[:3], xk[3:])
        t0 = time.perf_counter()
        estimates.append(nav.step(fix))
        durations[k] = time.perf_counter() - t0
    keep = np.flatnonzero(truth.t >= settling_time)
    x_est = np.array([estimates[k].x for k in keep])
    a_est = np.array([estimates[k].a_natural for k in keep])
    err = x_est - truth.x[keep]
    a_err = a_est - truth.a_natural[keep]
    nees = np.array([e @ np.linalg.solve(estimates[k].P, e) for e, k in zip(err, keep, strict=True)])
    nees_a = np.array([e @ np.linalg.solve(estimates[k].P_a, e) for e, k in zip(a_err, keep, strict=True)])
    nis = np.array([estimates[k].nis for k in keep])
    trace_p_a = np.array([np.trace(estimates[k].P_a) for k in keep])
    shadow = nav.shadow_counters
    return RunStatistics(
        truth.t[keep],
        err[:, :3],
        err[:, 3:],
        a_err,
        nees,
        nees_a,
        trace_p_a,
        nis,
        durations,
        nav.counters.rejected,
        nav.counters.resets,
        0 if shadow is None else shadow.resets,
        nav.counters.changes_detected,
    )


def filter_step_cost_us(runs: list[RunStatistics], skip: int = 10) -> float:
    """Median wall time of one filter step [us] over the steps of ``runs`` (the first ``skip`` of each left out)."""
    return 1e6 * float(np.median(np.concatenate([s.step_seconds[skip:] for s in runs])))


def guidance_command_cost_ms(
    along_track_offset_m: float = -2000.0,
    approach_s: float = 6 * 3600.0,
    step_s: float = 60.0,
    horizon_steps: int = 20,
    repeats: int = 3,
) -> float:
    """Median wall time of one :meth:`Guidance.command` call [ms] during a planned transfer (the plan itself,
    made once, excluded).

    Defaults as in the ``vleo-250km`` scenario: 2 km behind the reference, a 6 h approach, 60 s nodes and a
    20-node horizon; the reference is a circular orbit at 250 km (the cost does not depend on its kind).
    """
    from controllers.guidance.guidance import Guidance, GuidanceConfig
    from controllers.guidance.transfer import TransferConfig
    from controllers.kernel.frames import from_rtn
    from controllers.kernel.library import SindyModel, default_library

    n_windows = int(approach_s / step_s)
    reference = circular_reference(circular_state(250e3, inclination_deg=51.6), step_s, n_windows + horizon_steps + 1)
    from controllers.kernel.units import EARTH

    library = default_library(EARTH.equatorial_radius + 250e3, 45.546e3)
    model = SindyModel.from_terms(library, {"gravity": -1.0})
    x_ref = reference.at(0)
    x0 = x_ref + np.concatenate([from_rtn(np.array([0.0, along_track_offset_m, 0.0]), x_ref[:3], x_ref[3:]), [0, 0, 0]])
    covariance = np.diag([0.25] * 3 + [1e-6] * 3)
    durations = []
    for _ in range(repeats):
        guidance = Guidance(
            GuidanceConfig(transfer=TransferConfig(duration_s=approach_s)), 2e-4, reference.states, step_s
        )
        guidance.command(0, x0, covariance, model, horizon_steps)  # plans
        for k in range(1, n_windows):
            t0 = time.perf_counter()
            guidance.command(k, reference.at(k), covariance, model, horizon_steps)
            durations.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(durations))


def _print_costs(runs: list[RunStatistics]) -> None:
    steps = sum(s.step_seconds.size for s in runs)
    print(
        f"re-initialisations: filter {sum(s.resets for s in runs)}, shadow {sum(s.shadow_resets for s in runs)}; "
        f"changes detected {sum(s.changes_detected for s in runs)} ({len(runs)} runs)"
    )
    print(
        f"cost: filter step median {filter_step_cost_us(runs):.1f} us ({steps} steps, {len(runs)} runs); "
        f"guidance command median {guidance_command_cost_ms():.3f} ms (20-node horizon, during a transfer)"
    )


def drag_projection(library: CandidateLibrary, truth: TruthTrajectory, t: np.ndarray, vectors: np.ndarray) -> float:
    """Least-squares coefficient (canonical) of ``vectors`` (K, 3) [m/s^2] on the library's drag field."""
    units = library.units
    idx = np.searchsorted(truth.t, t)
    field = library.evaluate(units.state_to_canonical(truth.x[idx]))[:, library.index("drag"), :]
    a_c = units.acceleration_to_canonical(vectors)
    return float(np.sum(field * a_c) / np.sum(field * field))


def orbit_averaged_along_track_rms(truth: TruthTrajectory, t: np.ndarray, vectors: np.ndarray) -> float:
    """RMS of the along-track component of ``vectors`` after a one-orbit moving average [m/s^2]."""
    idx = np.searchsorted(truth.t, t)
    along = np.einsum("nj,nj->n", rtn_basis(truth.x[idx, :3], truth.x[idx, 3:])[:, 1, :], vectors)
    window = max(1, round(float(ORBIT_PERIOD_250KM / np.median(np.diff(t)))))
    if along.size < window:
        return float("nan")
    return float(np.sqrt(np.mean(np.convolve(along, np.ones(window) / window, mode="valid") ** 2)))


def _rms3(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(v**2, axis=1))))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--orbits", type=float, default=4.0, help="length of each run in orbits")
    parser.add_argument("--runs", type=int, default=3, help="noise seeds per level")
    parser.add_argument("--model", choices=EMPIRICAL_MODELS, default=NavigationConfig().empirical_model)
    parser.add_argument(
        "--shadow",
        type=float,
        default=None,
        metavar="SIGMA",
        help="fly a change-detection shadow filter with this DMC sigma [m/s^2] (change_detection_sigma)",
    )
    parser.add_argument(
        "--timing",
        action="store_true",
        help="only the costs of a filter step (1 m fixes, --runs seeds) and of a guidance command",
    )
    args = parser.parse_args(argv)

    from fmu.build import build_fmu

    truth = fmu_truth(build_fmu(fmi_version=3), duration=args.orbits * ORBIT_PERIOD_250KM)
    config = NavigationConfig(empirical_model=args.model, change_detection_sigma=args.shadow)
    if args.timing:
        runs = [run_filter(truth, GnssSensor(sensor_config(1.0), seed=100 + i), config) for i in range(args.runs)]
        _print_costs(runs)
        return
    library = two_body_j2_model().library
    settled = truth.t >= SETTLING_TIME
    missed = truth.a_natural - two_body_j2_model().predict_si(truth.x)
    drag_ref = drag_projection(library, truth, truth.t[settled], truth.a_drag[settled])
    print(
        f"truth: {args.orbits:g} orbits at 250 km, degree-8 gravity + drag; RMS |a_drag| "
        f"{_rms3(truth.a_drag):.2e} m/s^2, RMS missed acceleration per axis "
        f"{np.sqrt(np.mean(missed**2, axis=0)).round(7)} m/s^2"
    )
    print(
        f"tuning: sigma_m = {config.unmodelled_acceleration_sigma:g} m/s^2, tau_m = "
        f"{config.unmodelled_correlation_time:g} s, {config.empirical_model} model (GM time constant "
        f"{config.gauss_markov_time_constant:g} s), "
        f"{config.dmc_frame} frame; "
        f"{args.runs} runs per level; drag coefficient of the true drag: {drag_ref:.3e} (canonical)"
    )
    header = (
        f"{'sigma_r':>8} {'sigma_v':>8} | {'rms r':>7} {'rms v':>8} {'rms a':>8} | {'NEES':>5} {'NIS':>5} "
        f"{'NEES_a':>6} {'e2/trP_a':>8} | {'drag bias':>9} {'drag rms':>8} {'orb-avg a_t':>11} | {'step':>6}"
    )
    print(header)
    print("-" * len(header))
    all_runs: list[RunStatistics] = []
    for sigma_r in NOISE_LEVELS_M:
        runs = [run_filter(truth, GnssSensor(sensor_config(sigma_r), seed=100 + i), config) for i in range(args.runs)]
        all_runs += runs
        r_err = np.vstack([s.position_error for s in runs])
        v_err = np.vstack([s.velocity_error for s in runs])
        a_err = np.vstack([s.acceleration_error for s in runs])
        drag_err = [drag_projection(library, truth, s.t, s.acceleration_error) / drag_ref for s in runs]
        along = [orbit_averaged_along_track_rms(truth, s.t, s.acceleration_error) for s in runs]
        step_us = filter_step_cost_us(runs)
        p_a_ratio = np.mean(np.sum(a_err**2, axis=1)) / np.mean(np.concatenate([s.trace_p_a for s in runs]))
        print(
            f"{sigma_r:8.1f} {VELOCITY_TO_POSITION_SIGMA * sigma_r:8.3f} | {_rms3(r_err):7.3f} {_rms3(v_err):8.2e} "
            f"{_rms3(a_err):8.2e} | {np.mean([s.nees.mean() for s in runs]):5.2f} "
            f"{np.mean([np.nanmean(s.nis) for s in runs]):5.2f} "
            f"{np.mean([s.nees_acceleration.mean() for s in runs]):6.2f} {p_a_ratio:8.2f} | "
            f"{np.mean(drag_err):+9.1%} {np.sqrt(np.mean(np.square(drag_err))):8.1%} {np.mean(along):11.2e} | "
            f"{step_us:4.0f}us"
        )
    print(
        "units: m, m/s, m/s^2; 'drag bias' / 'drag rms' = mean / RMS over runs of the drag-coefficient error "
        "caused by the acceleration error, relative to the true drag; NEES/NIS expected 6, NEES_a expected 3, "
        "e2/trP_a (mean squared acceleration error / mean trace of P_a) expected 1"
    )
    _print_costs(all_runs)


if __name__ == "__main__":
    main()
