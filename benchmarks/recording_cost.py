"""Cost of recording a run: synthetic station-keeping signals through :class:`cosim.outputs.recording.Recorder`.

The signals are made up (a circular 250 km orbit with small deviations, noisy coefficients), but have
the sizes and shapes of the real loop's: 3,060 control steps of 60 s (51 h) per mode, a 5-term model
and a 21-node NMPC plan. Run with ``python -m benchmarks.recording_cost [--steps N] [--modes a,b]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.master.step import StepRecord
from cosim.outputs.recording import Recorder

EARTH_RADIUS = 6378136.3  # m
MU = 3.986004415e14  # m^3/s^2
COEFFICIENT_NAMES = ("gravity", "j2", "drag", "j3", "dummy")
THEORETICAL_COEFFICIENTS = np.array([-1.0, 1.6239e-3, -5.3e-6, -6.0e-6, 0.0])
STEP_S = 60.0


def synthetic_signals(
    rng: np.random.Generator, mode_index: int, step: int, *, plan_nodes: int = 21, adaptive: bool = True
) -> StepRecord:
    """Plausible signals for one step: a circular 250 km, 96.5 deg orbit, metre-level errors."""
    radius = EARTH_RADIUS + 250e3
    rate = math.sqrt(MU / radius**3)
    t = step * STEP_S
    r_ref, v_ref = _circular_state(radius, rate, t)
    deviation = (20.0 + 10.0 * mode_index) * np.array([math.sin(1e-4 * t), math.cos(3e-4 * t), 0.2])
    r_true = r_ref + deviation
    r_est = r_true + rng.normal(0.0, 0.5, 3)
    v_est = v_ref + rng.normal(0.0, 0.01, 3)
    thrust = np.array([0.0, 5e-5, 0.0]) + rng.normal(0.0, 2e-6, 3)
    settle = math.exp(-step / 300.0)
    coefficients = THEORETICAL_COEFFICIENTS * (1.0 + 0.02 * settle) + 1e-7 * settle
    plan_t = t + STEP_S * np.arange(plan_nodes)
    plan = np.stack([_circular_state(radius, rate, s)[0] for s in plan_t])
    return StepRecord(
        step=step,
        time_s=t,
        r_true=r_true,
        v_true=v_ref,
        r_estimate=r_est,
        v_estimate=v_est,
        r_reference=r_ref,
        v_reference=v_ref,
        position_error_rtn=np.array([deviation[2], deviation[0], deviation[1]]),
        navigation_position_error=float(np.linalg.norm(r_est - r_true)),
        navigation_velocity_error=float(np.linalg.norm(v_est - v_ref)),
        thrust_rtn=thrust,
        delta_v=float(step * STEP_S * 5e-5),
        delta_v_lower_bound=float(step * STEP_S * 4.6e-5),
        delta_v_floor=float(step * STEP_S * 4.6e-5),
        # the drag's work at constant speed: the energy bound is the floor here (cosim.master.bound)
        orbital_work=-float(step * STEP_S * 4.6e-5) * radius * rate,
        coefficients=coefficients,
        candidate_coefficients=coefficients + rng.normal(0.0, 1e-6, coefficients.size) if adaptive else None,
        covariance_trace=1e-2 * settle + 1e-6 if adaptive else math.nan,
        prediction_gap=abs(rng.normal(1e-3, 3e-4)) if adaptive else math.nan,
        prediction_gap_threshold=2e-3 if adaptive else math.nan,
        nmpc_solve_time=abs(rng.normal(1e-3, 2e-4)),
        nmpc_status=int(step % 97 == 0),
        nmpc_plan=plan,
    )


def _circular_state(radius: float, rate: float, t: float) -> tuple[np.ndarray, np.ndarray]:
    inclination = math.radians(96.5)
    u = rate * t
    in_plane = np.array([math.cos(u), math.sin(u) * math.cos(inclination), math.sin(u) * math.sin(inclination)])
    along = np.array([-math.sin(u), math.cos(u) * math.cos(inclination), math.cos(u) * math.sin(inclination)])
    return radius * in_plane, radius * rate * along


def run(path: Path, n_steps: int, modes: tuple[str, ...], seed: int = 7) -> dict[str, float]:
    """Record ``n_steps`` per mode; returns the timings [s]."""
    rng = np.random.default_rng(seed)
    signals = {
        mode: [synthetic_signals(rng, m, k, adaptive=(mode != "fixed")) for k in range(n_steps)]
        for m, mode in enumerate(modes)
    }
    start = time.perf_counter()
    with Recorder(
        path, modes=modes, coefficient_names=COEFFICIENT_NAMES, theoretical_coefficients=THEORETICAL_COEFFICIENTS
    ) as recorder:
        opened = time.perf_counter()
        for k in range(n_steps):
            for mode in modes:
                recorder.log_step(mode, signals[mode][k])
            if k % 500 == 250:
                recorder.log_event(modes[0], k, k * STEP_S, "model_update", "deployed the candidate model")
        logged = time.perf_counter()
    closed = time.perf_counter()
    return {
        "open": opened - start,
        "log_steps": logged - opened,
        "close": closed - logged,
        "total": closed - start,
        "per_step_us": 1e6 * (closed - opened) / (n_steps * len(modes)),
        "file_mb": path.stat().st_size / 1e6,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3060)
    parser.add_argument("--modes", default="adaptive,fixed")
    parser.add_argument("--out", type=Path, default=None, help="keep the recording here")
    args = parser.parse_args()
    modes = tuple(args.modes.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        path = args.out or Path(tmp) / "recording_cost.rrd"
        timings = run(path, args.steps, modes)
    print(
        f"{args.steps} steps x {len(modes)} modes: "
        f"open {timings['open']:.3f} s, log_step {timings['log_steps']:.3f} s, close {timings['close']:.3f} s, "
        f"total {timings['total']:.3f} s, {timings['per_step_us']:.1f} us per logged step, "
        f"{timings['file_mb']:.1f} MB"
    )


if __name__ == "__main__":
    main()
