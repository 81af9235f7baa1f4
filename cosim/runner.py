"""``cosim.run``: one run of a scenario, from its inputs to ``metrics.json`` and the recording.

It resolves the inputs (scenario, overrides, plant), assembles the mission (:mod:`cosim.master.assembly`), runs the
phases (:mod:`cosim.master.loop`) with the listeners (the series, the recorder, the console), and writes the files.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controllers.control.nmpc import Nmpc
from cosim.config import Scenario, load_scenario
from cosim.master import signals
from cosim.master.assembly import Mission
from cosim.master.feasibility import check_feasibility
from cosim.master.loop import MODE_GROUPS, MODES, CommissioningResult, Operations, commission
from cosim.master.step import ModeSeries, RunEvent, StepRecord
from cosim.master.workers import ModeOutcome, parallel_available, run_modes
from cosim.outputs.events import phase_edges_h, scenario_windows
from cosim.outputs.judging import RunContext
from cosim.outputs.metrics import ModeMetrics, compute_metrics, format_table, write_metrics_json
from cosim.outputs.output import RunFolder, check_room, estimate_run_bytes, file_digest, run_folder_name
from cosim.outputs.report import format_coefficients
from cosim.outputs.saving import METRICS, RECORDING, bounded, output_error, stop_run
from cosim.outputs.saving import report as report_run
from cosim.outputs.series_io import SERIES_FILE, RunSeries, save_series
from cosim.world.plant import probe_fmu
from cosim.world.plant_interface import check_plant
from cosim.world.truth_atmosphere import atmosphere_phases_h

__all__ = [
    "run",
    "RunResult",
    "ProgressInfo",
    "ConsoleProgress",
    "MODES",
    "run_commissioning",
    "commissioning_inputs",
    "commissioning_digest",
    "CommissioningWithInputs",
    "CommissioningMismatchError",
]

COMPILE_NOTICE = "compiling the NMPC (first run only) ..."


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
    report_path: Path | None = None
    #: the signal (``"SIGTERM"``) that came after every mode had finished: the result is complete all the same
    stopped_by: str | None = None
    #: a report was asked for but not written (a signal while saving, or a failing matplotlib: a warning)
    report_skipped: bool = False

    def table(self) -> str:
        return format_table(self.metrics)

    def headline(self) -> str:
        """The answer of this scenario in a few lines: the modes compared after the approach, and for the
        commissioning scenario the thesis's Table 1 (full library) against Table 2 (the selected model)."""
        lines = []
        m = self.metrics
        if len(m) > 1 and all(x.station_kept is not None for x in m.values()):
            vs = " vs ".join(m)

            def cells(key: str, fmt: str) -> str:
                return " vs ".join(fmt.format(getattr(x, key)) for x in m.values())

            lines.append(
                f"{vs} after the arrival at {cells('arrival_h', '{:.2f}')} h: mean error "
                f"{cells('mean_position_error_after_approach_m', '{:.2f}')} m, max "
                f"{cells('max_position_error_after_approach_m', '{:.2f}')} m, delta-v / bound "
                f"{cells('delta_v_ratio_after_approach', '{:.4f}')}, model updates "
                f"{cells('accepted_model_updates', '{:d}')}"
            )
        headline = _HEADLINES.get(self.scenario.name)
        if headline is not None and self.commissioning is not None:
            lines.append(headline(self))
        return "\n".join(lines)


@dataclass(frozen=True)
class ProgressInfo:
    mode: str
    step: int
    n_steps: int
    sim_time_s: float
    position_error_m: float
    delta_v_m_s: float
    wall_time_s: float


class ConsoleProgress:
    """The console listener :func:`run` uses: commissioning progress, a line every 5 % of a mode with an ETA,
    a line per accepted model update, and the user's per-step callback. A tool (or a test) may drive it with
    step records and events of its own (``on_step``, ``on_event``)."""

    def __init__(
        self,
        enabled: bool,
        callback: Callable[[ProgressInfo], None] | None,
        n_steps: int = 0,
        coefficient_names: Sequence[str] = (),
    ):
        self.enabled, self.callback, self.n_steps = enabled, callback, n_steps
        self.coefficient_names = tuple(coefficient_names)
        self.t0 = time.perf_counter()
        self.mode_started: dict[str, float] = {}
        self.updates: dict[str, int] = {}

    def say(self, text: str) -> None:
        if self.enabled:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=sys.stderr, flush=True)

    def commissioning(self, done: int, total: int, started: float) -> None:
        """A commissioning progress line: ``done`` of ``total`` navigation samples, with the time left."""
        signals.check()
        elapsed = time.perf_counter() - started
        left = elapsed * (total - done) / done if done else math.nan
        self.say(f"commissioning {100 * done / total:5.1f} %  {done:6d} / {total} samples  ETA {left:5.1f} s")

    def on_step(self, mode: str, record: StepRecord) -> None:
        signals.check()  # a signal whose exception a library swallowed still stops the run (cosim.master.signals)
        now = time.perf_counter()
        info = ProgressInfo(
            mode,
            record.step,
            self.n_steps,
            record.time_s,
            record.position_error,
            record.delta_v,
            now - self.t0,
        )
        if self.callback is not None:
            self.callback(info)
        started = self.mode_started.setdefault(mode, now)
        every = max(1, info.n_steps // 20)
        if self.enabled and (info.step % every == 0 or info.step == info.n_steps):
            done = info.step / info.n_steps if info.n_steps else 1.0
            eta = f"ETA {(now - started) * (1 - done) / done:5.1f} s" if done > 0 else "ETA   ... "
            self.say(
                f"{mode:8s} {100 * done:5.1f} %  t = {info.sim_time_s / 3600:6.2f} h  "
                f"|r - r_ref| = {info.position_error_m:9.3f} m  delta-v = {info.delta_v_m_s:7.3f} m/s  {eta}"
            )

    def on_event(self, event: RunEvent) -> None:
        if event.kind != "model_update":
            return
        n = self.updates[event.mode] = self.updates.get(event.mode, 0) + 1
        coefficients = (
            format_coefficients(self.coefficient_names, event.coefficients)
            if event.coefficients is not None and len(self.coefficient_names) == len(event.coefficients)
            else event.message.splitlines()[0]
        )
        self.say(f"{event.mode:8s} model update #{n} at t = {event.time_s / 3600:6.2f} h: {coefficients}")


def _build_nmpc(mission: Mission, say: Callable[[str], None]) -> Nmpc:
    """The NMPC, with a notice before its C code is compiled (the first run of a configuration only)."""
    config = mission.nmpc_config()
    timer = None
    if config.jit:
        from controllers.kernel.compile_cache import default_cache_dir

        cache = Path(config.cache_dir) if config.cache_dir is not None else default_cache_dir("nmpc")
        if not any(cache.glob("nmpc_*.so")):
            say(COMPILE_NOTICE)
        else:  # another configuration is cached; this one may not be: say so if the build takes a while
            timer = threading.Timer(1.5, say, [COMPILE_NOTICE.replace("first run only", "new configuration")])
            timer.daemon = True
            timer.start()
    try:
        nmpc = Nmpc(mission.library, config)
    finally:
        if timer is not None:
            timer.cancel()
            timer.join()
    compiled = nmpc.compiled
    if compiled is not None and not compiled.cache_hit:
        say(f"NMPC compiled in {compiled.compile_time_s:.1f} s (cached in {compiled.library_path.parent})")
    return nmpc


# --- commissioning inputs (a commissioning shared between runs) -------------------------------------
# What commission() reads (cosim.master.loop.commission, cosim.master.assembly.Mission.commissioning_config,
# plant_parameters with commissioning=True, sensor_config, navigation_config, selection_config, the library and
# the theory):
# the [commissioning] and [identification] tables whole, the seed, and the other tables but for the keys
# listed here, which only the operations phase reads. The commissioning sensor takes its interval from
# commissioning.sample_interval_s and has no scheduled gaps; the commissioning plant takes its force switches
# from [commissioning]; the thrust bounds act only on thrust, and there is none. A key added to a table later
# counts as an input until it is listed here (a false "differs" costs a commissioning, a false "same" a result);
# [navigation] counts whole (its prior sets the commissioning filter's force model). Guarded by
# tests/test_campaign.py::test_the_keys_left_out_of_the_commissioning_inputs_do_not_change_it.
_NOT_COMMISSIONING = {
    "spacecraft": frozenset({"max_thrust_n", "min_thrust_n"}),
    "plant": frozenset({"gravity_degree", "gravity_order", "enable_drag", "enable_srp", "enable_third_body"}),
    "sensor": frozenset({"interval_s", "gaps_h"}),
    # The in-flight field estimate runs in the operations' adaptive mode only (Mission.field_estimation).
    "navigation": frozenset(
        {
            "field_estimation_degree",
            "field_estimation_interval_h",
            "field_estimation_start_h",
            "field_estimation_kaula_k",
            "field_estimation_sigma",
            "field_estimation_blend",
        }
    ),
}
_COMMISSIONING_TABLES = ("commissioning", "identification", "spacecraft", "plant", "sensor", "navigation")


def commissioning_inputs(sc: Scenario, plant_sha256: str | None = None) -> dict[str, Any]:
    """Every input of the commissioning of ``sc``, by scenario key (``plant_sha256``: the plant FMU's digest).

    ``identification.reference_altitude_km`` is the effective one (unset: ``orbit.altitude_km``), the only
    operations key the commissioning reads (the library's drag shape and the theoretical coefficients).
    """
    inputs: dict[str, Any] = {"scenario.seed": sc.scenario.seed}
    for table in _COMMISSIONING_TABLES:
        values = getattr(sc, table)
        for f in dataclasses.fields(values):
            if f.name not in _NOT_COMMISSIONING.get(table, ()):
                value = getattr(values, f.name)
                inputs[f"{table}.{f.name}"] = list(value) if isinstance(value, tuple) else value
    inputs["identification.reference_altitude_km"] = sc.identification.reference_altitude_km or sc.orbit.altitude_km
    if plant_sha256 is not None:
        inputs["plant_sha256"] = plant_sha256
    return inputs


def commissioning_digest(inputs: Mapping[str, Any]) -> str:
    """The SHA-256 of commissioning inputs (:func:`commissioning_inputs`): equal inputs, equal digests."""
    return hashlib.sha256(json.dumps(dict(inputs), sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class CommissioningWithInputs(CommissioningResult):
    """A commissioning result with the inputs it was made from: what :func:`run` accepts as ``commissioning``."""

    inputs: dict[str, Any] = field(default_factory=dict)

    @property
    def digest(self) -> str:
        return commissioning_digest(self.inputs)


class CommissioningMismatchError(ValueError):
    """``run(commissioning=...)`` was given a commissioning made from other inputs than the run's."""


def _check_commissioning(given: CommissioningResult, inputs: Mapping[str, Any]) -> None:
    made_from = getattr(given, "inputs", None)
    if not isinstance(made_from, Mapping):
        raise CommissioningMismatchError(
            "commissioning: this CommissioningResult does not say which inputs it was made from; pass "
            "RunResult.commissioning or the result of cosim.runner.run_commissioning"
        )
    differ = [k for k in sorted({*inputs, *made_from}) if inputs.get(k) != made_from.get(k)]
    if differ:
        shown = "; ".join(f"{k}: {made_from.get(k)!r} in the commissioning, {inputs.get(k)!r} here" for k in differ)
        raise CommissioningMismatchError(
            f"commissioning: made from other inputs than this run's ({len(differ)} differ: {shown})"
        )


def run_commissioning(
    scenario: str | Path | Scenario = "vleo-250km",
    *,
    plant: str | Path | None = None,
    seed: int | None = None,
    overrides: Mapping[str, object] | None = None,
    progress: bool = False,
) -> CommissioningWithInputs:
    """The commissioning of a scenario alone, with its inputs: ``run(..., commissioning=...)`` of every
    scenario with the same commissioning inputs (:func:`commissioning_inputs`) can use it."""
    from fmu.build import build_fmu

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.replace(overrides or {}).with_overrides(seed=seed)
    plant_path = Path(plant).resolve() if plant is not None else build_fmu(fmi_version=3, model=_fmu_model(sc))
    check_plant(plant_path, sc)
    mission = Mission.assemble(sc, plant_path)
    reporter = ConsoleProgress(progress, None)
    started = time.perf_counter()
    result = commission(mission, reporter.say, lambda done, total: reporter.commissioning(done, total, started))
    return _with_inputs(result, commissioning_inputs(sc, file_digest(plant_path)))


def _with_inputs(result: CommissioningResult, inputs: dict[str, Any]) -> CommissioningWithInputs:
    fields = {f.name: getattr(result, f.name) for f in dataclasses.fields(CommissioningResult)}
    return CommissioningWithInputs(**fields, inputs=inputs)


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
    report: bool = True,
    commissioning: CommissioningResult | None = None,
) -> RunResult:
    """Run a scenario: commissioning once, then the operations phase in each mode.

    Args:
        scenario: a shipped scenario name, a TOML path, or a :class:`Scenario`.
        mode: ``adaptive``, ``fixed``, ``navigation-only`` (the ablation: no identification, the filter's
            empirical acceleration in the NMPC's prediction), ``both`` (adaptive and fixed) or ``all`` (the three).
        plant: a plant FMU (any FMU with the required variables); default: the built-in FMI 3.0 truth FMU.
        seed, duration_h: overrides of the scenario's seed and operations duration [h].
        overrides: dotted ``table.key`` overrides, validated like the file (see :meth:`Scenario.replace`),
            e.g. ``{"sensor.sigma_position_m": 3.0}``.
        out_dir: where the run folder ``<scenario>-<mode>-seed<N>-<hash>/`` is made, holding
            ``recording.rrd``, ``metrics.json`` and ``scenario.toml`` (the effective scenario, which
            ``orbit-cosim run`` reruns); see :mod:`cosim.outputs.output`.
        progress: print progress lines to stderr.
        callback: called with a :class:`ProgressInfo` after every control step (notebooks, tests).
        record: write the Rerun recording.
        parallel: fly the modes in parallel processes; default: where there are two cores and ``fork``.
        report: write the static report (``report.md`` and its PNG figures, :mod:`cosim.outputs.report`) beside
            ``metrics.json``. Each mode's series is saved as ``series.npz`` either way, so that
            ``orbit-cosim report RUN_DIR`` can make the report later.
        commissioning: a commissioning made before (:func:`run_commissioning`, or ``RunResult.commissioning``
            of another run) from the same commissioning inputs (:func:`commissioning_inputs`), used instead
            of commissioning again; other inputs raise :class:`CommissioningMismatchError` naming them. Its
            discovery time and data set are reported, and ``metrics.json`` says ``"commissioning_shared": true``.

    On an exception, Ctrl-C, SIGTERM or SIGHUP the recording is flushed and closed, partial metrics
    (``"complete": false``) are written to ``<run folder>.incomplete/``, a previous complete result stays as it
    was, and the exception propagates with a note naming both files. A signal that comes once every mode has
    finished does not lose the result: it is saved and committed (without the report, which ``orbit-cosim
    report`` can make later), and :attr:`RunResult.stopped_by` names the signal. A full disk (ENOSPC, EDQUOT)
    raises :class:`~cosim.outputs.output.NoSpaceError`; a run whose output clearly does not fit is refused before it
    starts.
    """
    with signals.handled():
        return _run(
            scenario, mode, plant, seed, duration_h, overrides, out_dir, progress, callback, record, parallel, report,
            commissioning,
        )  # fmt: skip


def _run(
    scenario, mode, plant, seed, duration_h, overrides, out_dir, progress, callback, record, parallel, report, shared
) -> RunResult:
    from fmu.build import build_fmu

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.replace(overrides or {}).with_overrides(duration_h=duration_h, seed=seed)
    if mode not in (*MODES, "both", "all"):
        raise ValueError(f"mode must be one of {', '.join(MODES)}, 'both' (adaptive and fixed) or 'all', got {mode!r}")
    modes = MODE_GROUPS.get(mode, (mode,))
    steps = round(sc.scenario.duration_h * 3600.0 / sc.control.interval_s)
    needed = estimate_run_bytes(steps, len(modes), record=record, report=report)
    check_room(out_dir, needed)  # before anything is built: a disk that clearly lacks the room is refused at once
    # Refuse a plant that does not fit the scenario (its model description) before anything is compiled or
    # written; then load it (a user's FMU in a child process) and initialise it with the operations' and the
    # commissioning's parameters.
    plant_path = Path(plant).resolve() if plant is not None else build_fmu(fmi_version=3, model=_fmu_model(sc))
    signals.check()
    check_plant(plant_path, sc)
    mission = Mission.assemble(sc, plant_path)
    commissioning_parameters = mission.plant_parameters(mission.body.commissioning_state(), commissioning=True)
    probe_fmu(
        plant_path,
        mission.plant_parameters(mission.reference_start(), commissioning=False),
        isolate=plant is not None,
        also=[commissioning_parameters],
    )
    reporter = ConsoleProgress(progress, callback, mission.n_steps, mission.library.coefficient_names)
    plant_sha256 = file_digest(plant_path)
    identity = {"scenario": sc.to_dict(), "mode": mode, "plant": str(plant_path), "plant_sha256": plant_sha256}
    inputs = commissioning_inputs(sc, plant_sha256)
    if shared is not None:
        _check_commissioning(shared, inputs)
    run_info: dict[str, Any] = {
        "commissioning_shared": shared is not None,
        "commissioning_digest": commissioning_digest(inputs),
    }
    # Feasibility before flight (cosim.master.feasibility): an infeasible run is refused before its folder exists.
    reference = mission.reference()
    check_feasibility(sc, reference.states)
    series = {m: ModeSeries(m) for m in modes}
    outcomes: dict[str, ModeOutcome] = {}
    preloading: list[threading.Thread] = []

    # From the moment the last mode is done, a signal is only remembered: the result is complete, and it is
    # finished and kept (recording, metrics.json, series.npz, committed); only the report, which `orbit-cosim
    # report` can make later, is then left out.
    saving = contextlib.ExitStack()

    def mode_done(mode: str, outcome: ModeOutcome) -> None:
        outcomes[mode] = outcome
        if len(outcomes) == len(modes):
            saving.enter_context(signals.deferred())
        if report and not preloading:  # a core is free once a mode is done: import matplotlib meanwhile
            preloading.append(threading.Thread(target=_preload_report, name="report-preload", daemon=True))
            preloading[0].start()

    commissioning = None  # until the commissioning is done or taken from ``shared``
    recorder = None

    def metrics(complete: bool) -> dict[str, ModeMetrics]:
        c = commissioning
        context = RunContext(
            sc.approach_deadline_s or 0.0,
            mission.library.coefficient_names,
            *((c.discovery_time_s, c.dataset_size, c.dataset_bytes) if c else (math.nan, 0, 0)),
            max_error_after_approach_m=sc.orbit.max_error_after_approach_m,
            library=mission.library,
            theory=mission.theory,
            prior_terms=mission.prior_terms(c.model if c else None),
            max_thrust_accel=sc.max_thrust_acceleration,
            plan_step_s=sc.guidance.plan_step_s,
            deadline_s=sc.approach_deadline_s,
            approach_budget_s=sc.approach_budget_s,
            phases_h=tuple(atmosphere_phases_h(sc)) if sc.plant.body == "earth" else (),
            judge_from_s=None if sc.orbit.judge_from_h is None else sc.orbit.judge_from_h * 3600.0,
            expects_transfer=sc.guidance.plan_transfer and sc.approach_budget_s > 0.0,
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

    def run_series(arrival_s: float | None = None) -> RunSeries:
        return RunSeries.from_series(
            series,
            coefficient_names=mission.library.coefficient_names,
            theory=mission.theory,
            # the report's "after the approach": from the last of the modes' arrivals
            approach_s=sc.approach_deadline_s or 0.0 if arrival_s is None else arrival_s,
            max_thrust_acceleration=sc.max_thrust_acceleration,
            max_error_after_approach_m=sc.orbit.max_error_after_approach_m,
            scenario=sc.name,
            library=mission.library,
            windows=scenario_windows(sc),
            phase_edges_h=phase_edges_h(sc),
        )

    def keep_incomplete(run_folder: RunFolder, exc: BaseException, modes_complete: bool) -> BaseException:
        """The stopped or failed run's files as ``NAME.incomplete``: the exception to raise (see stop_run)."""

        def write_metrics(folder_path: Path) -> None:
            info = _run_info(sc, plant_path, complete=False, error=repr(exc), **run_info)
            write_metrics_json(folder_path / METRICS, metrics(modes_complete), info)

        return stop_run(run_folder, exc, recorder, write_metrics, run_series, needed)

    stopped: BaseException | None = None  # a signal that came once every mode was done
    folder: RunFolder | None = None
    saving.__enter__()
    try:
        with signals.deferred():  # the folder is made whole, or not at all
            folder = RunFolder(out_dir, run_folder_name(sc.name, mode, sc.scenario.seed, identity))
            try:
                (folder.path / "scenario.toml").write_text(sc.to_toml(), encoding="utf-8")
            except OSError as exc:
                folder.discard_for_space(None)
                raise output_error(exc, folder, needed) from None
        signals.check()
        started = time.perf_counter()
        if shared is None:
            commissioning = _with_inputs(
                commission(mission, reporter.say, lambda done, total: reporter.commissioning(done, total, started)),
                inputs,
            )
        else:
            commissioning = shared
            reporter.say(f"commissioning: shared ({run_info['commissioning_digest'][:12]}), not run again")
        signals.check()
        nmpc = _build_nmpc(mission, reporter.say)
        signals.check()
        ops = Operations(mission, commissioning.model, reference, nmpc, reporter.say)
        use_processes = parallel_available(len(modes)) if parallel is None else parallel and len(modes) > 1
        if record:
            c = commissioning
            recorder = bounded(lambda: _open_recorder(folder.path / RECORDING, mission, modes, c), 60.0, "opening")
        listeners = [*series.values(), *([recorder] if recorder else []), reporter]
        run_modes(modes, ops.fly, listeners, parallel=use_processes, on_done=mode_done)
    except BaseException as exc:
        if folder is None or folder.state != "running":
            saving.close()
            raise
        if not (isinstance(exc, KeyboardInterrupt) and len(outcomes) == len(modes)):
            with saving:
                raise keep_incomplete(folder, exc, modes_complete=False) from None
        stopped = exc  # everything was computed before the signal: finish the result and keep it
    with saving, signals.deferred():
        try:
            if recorder is not None:
                bounded(recorder.close, 300.0, "closing")
            result = metrics(True)
            write_metrics_json(folder.path / METRICS, result, _run_info(sc, plant_path, complete=True, **run_info))
            for thread in preloading:
                thread.join()
            arrivals = [3600.0 * x.arrival_h for x in result.values() if math.isfinite(x.arrival_h)]
            saved = run_series(max(arrivals) if arrivals else None)  # the report's "after": the last arrival
            save_series(folder.path / SERIES_FILE, saved)
            report_written = None
            if report and stopped is None and signals.pending() is None:
                report_written = report_run(folder.path, saved, result, reporter.say)
            final = folder.commit()
        except BaseException as exc:
            raise keep_incomplete(folder, exc, modes_complete=True) from None
    signum = getattr(stopped, "signum", signal.SIGINT) if stopped is not None else signals.pending()
    stopped_by = signal.Signals(signum).name if signum is not None else None
    if stopped_by:
        reporter.say(f"{stopped_by} came after the run had finished: its result is complete in {final}")
    return RunResult(
        sc,
        result,
        series,
        commissioning,
        final / RECORDING,
        final / METRICS,
        complete=True,
        report_path=final / report_written.name if report_written is not None else None,
        stopped_by=stopped_by,
        report_skipped=report and report_written is None,
    )


def _preload_report() -> None:
    try:
        from cosim.outputs.report import preload

        preload()
    except Exception:
        pass


def _selection_headline(result: RunResult) -> str:
    """Table 1 (every term, fitted together) against Table 2 (the selected model), with condition numbers."""
    assert result.commissioning is not None
    selection = result.commissioning.selection
    full = max(selection.candidates, key=lambda c: c.n_terms)
    chosen = selection.selected
    bound = selection.config.condition_bound

    def row(label: str, c) -> str:
        terms = format_coefficients(c.model.library.coefficient_names, c.model.coefficients)
        return f"  {label:<34} cond {c.condition_number:9.3g}  held-out {c.heldout_error:.3e} m/s^2  {terms}" + (
            "" if c.selected else f"  ({c.rejection})"
        )

    lines = [
        f"Commissioning model selection (thesis Table 1 vs Table 2; condition bound {bound:g}):",
        row(f"Table 1, full library ({'+'.join(full.terms)})", full),
        row(f"Table 2, selected ({'+'.join(chosen.terms)})", chosen),
    ]
    if full.condition_number > bound:
        lines.append(
            f"  the full library's condition number {full.condition_number:.3g} exceeds {bound:g}: its split "
            "between collinear terms is arbitrary, and the selection keeps the simplest well-conditioned model"
        )
    return "\n".join(lines)


_HEADLINES: dict[str, Callable[[RunResult], str]] = {"commissioning-900km": _selection_headline}


def _open_recorder(path: Path, mission: Mission, modes, commissioning: CommissioningResult):
    from cosim.outputs.recording import Recorder

    sc = mission.scenario
    recorder = Recorder(
        path,
        modes=modes,
        coefficient_names=mission.library.coefficient_names,
        theoretical_coefficients=mission.theory,
        # With "auto" the arrival is the flight's (its guidance_arrived event); the deadline otherwise.
        approach_s=sc.approach_deadline_s or 0.0,
        max_thrust_acceleration=sc.max_thrust_acceleration,
        central_body=mission.body.central_body(),
        library=mission.library,
        windows=scenario_windows(sc),
        prior_terms=mission.prior_terms(commissioning.model),
    )
    recorder.log_scenario(
        _describe(mission.scenario, mission.plant_path) + "\n\n## Commissioning model selection"
        "\n\n```\n" + commissioning.selection.table() + "\n```\n"
    )
    return recorder


def _run_info(sc: Scenario, plant_path: Path, *, complete: bool, error: str | None = None, **extra: Any) -> dict:
    info = {
        "scenario": sc.name,
        "source": sc.source,
        "seed": sc.scenario.seed,
        "plant": str(plant_path),
        "duration_h": sc.scenario.duration_h,
        "complete": complete,
        **extra,  # commissioning_shared, commissioning_digest
    }
    if error:
        info["error"] = error
    return info


def _fmu_model(sc: Scenario) -> str:
    """The built-in truth FMU of the scenario's body (``plant.body``, ``plant.density_region``)."""
    from cosim.master.bodies import fmu_model

    return fmu_model(sc)


def _describe(sc: Scenario, plant_path: Path) -> str:
    return (
        f"# {sc.name}\n\n{sc.scenario.description}\n\n"
        f"* plant: `{plant_path.name}`\n* operations: "
        + (f"r = {sc.orbit.radius_km:g} km" if sc.orbit.radius_km is not None else f"{sc.orbit.altitude_km:g} km")
        + f", {sc.orbit.plane if sc.orbit.plane == 'terminator' else f'{sc.orbit.inclination_deg:g} deg'}, "
        f"{sc.scenario.duration_h:g} h, reference `{sc.reference.kind}`\n"
        f"* spacecraft: {sc.spacecraft.mass_kg:g} kg, Cd A/m = {sc.spacecraft.ballistic_coefficient:.4g} m^2/kg, "
        f"thrust <= {sc.spacecraft.max_thrust_n * 1e3:g} mN\n"
        f"* sensor: sigma_r = {sc.sensor.sigma_position_m:g} m, sigma_v = {sc.sensor.sigma_velocity_m_s:g} m/s "
        f"every {sc.sensor.interval_s:g} s\n* seed: {sc.scenario.seed}"
    )
