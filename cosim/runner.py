"""``cosim.run``: one run of a scenario, from its inputs to ``metrics.json`` and the recording.

It resolves the inputs (scenario, overrides, plant), assembles the mission (:mod:`cosim.assembly`), runs the
phases (:mod:`cosim.loop`) with the listeners (the series, the recorder, the console), and writes the files.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from controllers.control.nmpc import Nmpc
from cosim.assembly import Mission
from cosim.loop import MODES, CommissioningResult, Operations, commission
from cosim.metrics import ModeMetrics, RunContext, compute_metrics, format_table, write_metrics_json
from cosim.output import OutputError, RunFolder, file_digest, run_folder_name
from cosim.scenario import Scenario, load_scenario
from cosim.signals import terminating_signals_raise
from cosim.step import ModeSeries, RunEvent, StepRecord
from cosim.workers import ModeOutcome, parallel_available, run_modes
from cosim.world.plant import FmuInterfaceError, probe_fmu

__all__ = ["run", "RunResult", "ProgressInfo", "MODES"]

RECORDING, METRICS = "recording.rrd", "metrics.json"


# --- results -----------------------------------------------------------------------------------------
@dataclass
class RunResult:
    """What :func:`run` returns: metrics per mode, the time series, and where the files are."""

    scenario: Scenario
    metrics: dict[str, ModeMetrics]
    series: dict[str, ModeSeries]
    commissioning: CommissioningResult | None
    recording_path: Path
    metrics_path: Path
    complete: bool

    def table(self) -> str:
        return format_table(self.metrics)


@dataclass(frozen=True)
class ProgressInfo:
    mode: str
    step: int
    n_steps: int
    sim_time_s: float
    position_error_m: float
    delta_v_m_s: float
    wall_time_s: float


class _Progress:
    """The console listener: a line every 5 % of a mode, and the user's per-step callback."""

    def __init__(self, enabled: bool, callback: Callable[[ProgressInfo], None] | None, n_steps: int = 0):
        self.enabled, self.callback, self.n_steps = enabled, callback, n_steps
        self.t0 = time.perf_counter()

    def say(self, text: str) -> None:
        if self.enabled:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=sys.stderr, flush=True)

    def on_step(self, mode: str, record: StepRecord) -> None:
        info = ProgressInfo(
            mode,
            record.step,
            self.n_steps,
            record.time_s,
            record.position_error,
            record.delta_v,
            time.perf_counter() - self.t0,
        )
        if self.callback is not None:
            self.callback(info)
        every = max(1, info.n_steps // 20)
        if self.enabled and (info.step % every == 0 or info.step == info.n_steps):
            self.say(
                f"{mode:8s} {100 * info.step / info.n_steps:5.1f} %  t = {info.sim_time_s / 3600:6.2f} h  "
                f"|r - r_ref| = {info.position_error_m:9.3f} m  delta-v = {info.delta_v_m_s:7.3f} m/s"
            )

    def on_event(self, event: RunEvent) -> None:
        pass


# --- the run -----------------------------------------------------------------------------------------
def run(
    scenario: str | Path | Scenario = "vleo-250km",
    *,
    mode: str = "both",
    plant: str | Path | None = None,
    seed: int | None = None,
    duration_h: float | None = None,
    overrides: Mapping[str, object] | None = None,
    out_dir: str | Path = "recordings",
    progress: bool = True,
    callback: Callable[[ProgressInfo], None] | None = None,
    record: bool = True,
    parallel: bool | None = None,
) -> RunResult:
    """Run a scenario: commissioning once, then the operations phase in each mode.

    Args:
        scenario: a shipped scenario name, a TOML path, or a :class:`Scenario`.
        mode: ``adaptive``, ``fixed`` or ``both``.
        plant: a plant FMU (any FMU with the required variables); default: the built-in FMI 3.0 truth FMU.
        seed, duration_h: overrides of the scenario's seed and operations duration [h].
        overrides: dotted ``table.key`` overrides, validated like the file (see :meth:`Scenario.replace`),
            e.g. ``{"sensor.sigma_position_m": 3.0}``.
        out_dir: where the run folder ``<scenario>-<mode>-seed<N>-<hash>/`` is made, holding
            ``recording.rrd``, ``metrics.json`` and ``scenario.toml`` (the effective scenario, which
            ``orbit-cosim run`` reruns); see :mod:`cosim.output`.
        progress: print progress lines to stderr.
        callback: called with a :class:`ProgressInfo` after every control step (notebooks, tests).
        record: write the Rerun recording.
        parallel: fly the modes in parallel processes; default: where there are two cores and ``fork``.

    On an exception, Ctrl-C, SIGTERM or SIGHUP the recording is flushed and closed, partial metrics
    (``"complete": false``) are written to ``<run folder>.incomplete/``, a previous complete result stays as it
    was, and the exception propagates with a note naming both files.
    """
    from fmu.build import build_fmu

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.replace(overrides or {}).with_overrides(duration_h=duration_h, seed=seed)
    if mode not in (*MODES, "both"):
        raise ValueError(f"mode must be 'adaptive', 'fixed' or 'both', got {mode!r}")
    modes = MODES if mode == "both" else (mode,)
    plant_path = Path(plant).resolve() if plant is not None else build_fmu(fmi_version=3)
    mission = Mission.assemble(sc, plant_path)
    # Refuse an unusable FMU before anything runs; a user's FMU is first loaded in a child process.
    plant_info = probe_fmu(
        plant_path, mission.plant_parameters(mission.reference_start(), commissioning=False), isolate=plant is not None
    )
    if sc.space_weather and not plant_info["has_density_scale"]:
        raise FmuInterfaceError(f"space_weather needs the plant input 'density_scale', which {plant_path} lacks")
    reporter = _Progress(progress, callback, mission.n_steps)
    identity = {
        "scenario": sc.to_dict(),
        "mode": mode,
        "plant": str(plant_path),
        "plant_sha256": file_digest(plant_path),
    }
    folder = RunFolder(out_dir, run_folder_name(sc.name, mode, sc.scenario.seed, identity))
    (folder.path / "scenario.toml").write_text(sc.to_toml(), encoding="utf-8")

    series = {m: ModeSeries(m) for m in modes}
    outcomes: dict[str, ModeOutcome] = {}
    commissioning: CommissioningResult | None = None
    recorder = None

    def metrics(complete: bool) -> dict[str, ModeMetrics]:
        c = commissioning
        context = RunContext(
            sc.orbit.approach_h * 3600.0,
            mission.library.coefficient_names,
            *((c.discovery_time_s, c.dataset_size, c.dataset_bytes) if c else (math.nan, 0, 0)),
            max_error_after_approach_m=sc.orbit.max_error_after_approach_m,
        )
        return {
            m: compute_metrics(
                series[m],
                context,
                complete=complete and m in outcomes,
                wall_time_s=outcomes[m].wall_time_s if m in outcomes else math.nan,
                worker_peak_memory_mb=outcomes[m].peak_memory_mb if m in outcomes else math.nan,
            )
            for m in modes
            if len(series[m])
        }

    try:
        with terminating_signals_raise():
            commissioning = commission(mission, reporter.say)
            reference = mission.reference()
            nmpc = Nmpc(mission.library, mission.nmpc_config())
            ops = Operations(mission, commissioning.model, reference, nmpc, reporter.say)
            use_processes = parallel_available(len(modes)) if parallel is None else parallel and len(modes) > 1
            if record:
                recorder = _open_recorder(folder.path / RECORDING, mission, modes, commissioning)
            listeners = [*series.values(), *([recorder] if recorder else []), reporter]
            run_modes(modes, ops.fly, listeners, parallel=use_processes, on_done=outcomes.__setitem__)
            if recorder is not None:
                recorder.close()
    except BaseException as exc:
        _close_after_failure(recorder, exc)
        _write_metrics(
            folder.path / METRICS, metrics(False), _run_info(sc, plant_path, complete=False, error=repr(exc))
        )
        where = folder.keep_incomplete()
        exc.add_note(f"partial metrics: {where / METRICS}" + (f"; recording: {where / RECORDING}" if recorder else ""))
        raise
    result = metrics(True)
    write_metrics_json(folder.path / METRICS, result, _run_info(sc, plant_path, complete=True))
    final = folder.commit()
    return RunResult(sc, result, series, commissioning, final / RECORDING, final / METRICS, complete=True)


def _close_after_failure(recorder, exc: BaseException) -> None:
    """Close the recording after a failure; a second failure (a full disk) becomes a note, not a new error."""
    if recorder is None:
        return
    try:
        recorder.close(error=exc)
    except Exception as close_error:  # the run's own error is the one to report
        exc.add_note(f"the recording could not be closed: {close_error}")


def _write_metrics(path: Path, metrics: dict[str, ModeMetrics], info: dict) -> None:
    try:
        write_metrics_json(path, metrics, info)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _open_recorder(path: Path, mission: Mission, modes, commissioning: CommissioningResult):
    from cosim.recording import Recorder

    recorder = Recorder(
        path, modes=modes, coefficient_names=mission.library.coefficient_names, theoretical_coefficients=mission.theory
    )
    recorder.log_scenario(
        _describe(mission.scenario, mission.plant_path) + "\n\n## Commissioning model selection"
        "\n\n```\n" + commissioning.selection.table() + "\n```\n"
    )
    return recorder


def _run_info(sc: Scenario, plant_path: Path, *, complete: bool, error: str | None = None) -> dict:
    info = {
        "scenario": sc.name,
        "source": sc.source,
        "seed": sc.scenario.seed,
        "plant": str(plant_path),
        "duration_h": sc.scenario.duration_h,
        "complete": complete,
    }
    if error:
        info["error"] = error
    return info


def _describe(sc: Scenario, plant_path: Path) -> str:
    return (
        f"# {sc.name}\n\n{sc.scenario.description}\n\n"
        f"* plant: `{plant_path.name}`\n* operations: {sc.orbit.altitude_km:g} km, "
        f"{sc.orbit.inclination_deg:g} deg, {sc.scenario.duration_h:g} h, reference `{sc.reference.kind}`\n"
        f"* spacecraft: {sc.spacecraft.mass_kg:g} kg, Cd A/m = {sc.spacecraft.ballistic_coefficient:.4g} m^2/kg, "
        f"thrust <= {sc.spacecraft.max_thrust_n * 1e3:g} mN\n"
        f"* sensor: sigma_r = {sc.sensor.sigma_position_m:g} m, sigma_v = {sc.sensor.sigma_velocity_m_s:g} m/s "
        f"every {sc.sensor.interval_s:g} s\n* seed: {sc.scenario.seed}"
    )
