"""Running a campaign: one Dask task per run, results appended as runs finish, resume, the summary.

The client (this process) expands and validates the campaign, writes each run's effective scenario to
``runs/<run_id>/scenario.toml``, skips the runs whose part file already exists (resume), and submits one
task per remaining run (``retries=1``) to an embedded :class:`distributed.LocalCluster` (processes, one
thread each) or to an existing scheduler. A task calls :func:`cosim.run` with ``progress=False,
parallel=False`` and returns the metrics; the client writes ``results/<run_id>.parquet`` as each run
finishes. A failed run (an exception, a lost station) is a row with its error; a run whose worker died is
retried once on another worker by the scheduler (``allowed-failures``), and then recorded as failed.

With ``share_commissioning`` the runs to do are grouped by the digest of their commissioning inputs
(:func:`cosim.runner.commissioning_inputs`); a group of two or more runs gets one commissioning task, an
argument of each of its run tasks (a Dask dependency: the scheduler runs it first, moves its result to the
workers that need it, and computes it again if the worker holding it dies).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import pickle
import secrets
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.campaign import results as res
from cosim.campaign.spec import Campaign, RunSpec, expand

__all__ = [
    "RunTask",
    "CommissioningTask",
    "execute_run",
    "execute_commissioning",
    "result_rows",
    "commissioning_groups",
    "run_campaign",
    "CampaignOutcome",
    "reproduce_command",
]

CAMPAIGN_FILE, SUMMARY = "campaign.toml", "summary.md"
LOOPBACK = "127.0.0.1"  # the embedded cluster listens here only
_ATTEMPTS = ".attempts"  # runs/<run_id>/.attempts/<token>.json: an attempt in flight (left behind if it dies)
_ALLOWED_FAILURES = 1  # a run whose worker dies is tried once more on another worker, then recorded failed


# --- the task (runs on a worker) ----------------------------------------------------------------------
@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run: small, plain, and the same on any machine."""

    run_id: str
    scenario_toml: str
    scenario_path: str
    mode: str  # "adaptive", "fixed" or "both"
    out_dir: str
    record: bool
    record_failures: bool
    timeout_s: float = 1800.0


@dataclass(frozen=True)
class CommissioningTask:
    """The commissioning shared by a group of runs: the effective scenario of the group's first run."""

    group: str  # the digest of the group's commissioning inputs (without the plant)
    scenario_toml: str
    scenario_path: str
    runs: int


class RunTimeout(RuntimeError):
    """A run went over the campaign's ``run_timeout_s``: stopped, and recorded as failed."""


def _deadline(timeout_s: float):
    """A per-step callback for cosim.run that stops the run once its wall-clock budget is spent.

    A Dask task runs in a worker thread, where no signal can interrupt it; the loop calls this after every
    control step, so a run that slows to a crawl (an NMPC solve of seconds, every step) ends within a step.
    """
    start = time.perf_counter()

    def check(info) -> None:
        elapsed = time.perf_counter() - start
        if elapsed > timeout_s:
            raise RunTimeout(
                f"the run took more than run_timeout_s = {timeout_s:g} s (at {info.mode} step "
                f"{info.step} of {info.n_steps}, t = {info.sim_time_s / 3600:.2f} h)"
            )

    return check


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return socket.gethostname()


def _worker_name() -> str:
    return f"{_worker_address()} pid {os.getpid()}"


def _pid_alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ProcessLookupError, ValueError, TypeError, OverflowError):
        return False
    except PermissionError:
        return True
    return True


def dead_attempts(run_dir: Path, *, remove: bool = False) -> list[str]:
    """The earlier attempts of a run whose worker died before finishing it (their marker in
    ``runs/<run_id>/.attempts/`` is still there, and their process is gone): ``"worker tcp://... died"``.

    A marker of a live process on this host is an attempt in flight (the same campaign started twice), not
    a death. ``remove`` deletes the markers reported.
    """
    said = []
    for marker in sorted((run_dir / _ATTEMPTS).glob("*.json")):
        try:
            info = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if info.get("host") == socket.gethostname() and _pid_alive(info.get("pid")):
            continue
        said.append(f"worker {info.get('worker', '?')} (pid {info.get('pid', '?')} on {info.get('host', '?')}) died")
        if remove:
            marker.unlink(missing_ok=True)
    if remove:
        with suppress(OSError):
            (run_dir / _ATTEMPTS).rmdir()
    return said


@contextmanager
def _attempt(run_dir: Path) -> Iterator[list[str]]:
    """Mark this attempt of a run while it runs (its worker, pid and host; removed at the end, left behind if
    the worker dies) and yield why it is a redo: the earlier attempts whose worker died."""
    died = dead_attempts(run_dir, remove=True)
    marker = run_dir / _ATTEMPTS / f"{secrets.token_hex(4)}.json"
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        info = {"worker": _worker_address(), "pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        marker.write_text(json.dumps(info), encoding="utf-8")
    except OSError:  # a full or read-only disk: the run itself will say so
        pass
    try:
        yield died
    finally:
        marker.unlink(missing_ok=True)
        with suppress(OSError):  # the last attempt out removes the folder (another's marker keeps it)
            marker.parent.rmdir()


def _describe(exc: BaseException) -> str:
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    notes = [n for n in getattr(exc, "__notes__", []) if n not in text]
    return "; ".join([text, *notes])


def execute_commissioning(task: CommissioningTask) -> dict[str, Any]:
    """The shared commissioning of a group of runs (in a Dask worker): :func:`cosim.runner.run_commissioning`.

    Returns the sealed entry (:func:`seal_commissioning`: ``"entry"``, the pickled
    :class:`~cosim.runner.CommissioningWithInputs`, and its ``"sha256"``) with ``"error": str, "worker": str,
    "wall_time_s": float``; an exception is returned as ``error`` (each run then commissions alone and
    records the error as it would without sharing).
    """
    from cosim.config import parse_scenario, tomllib
    from cosim.runner import run_commissioning

    t0 = time.perf_counter()
    out: dict[str, Any] = {"entry": None, "sha256": "", "error": "", "worker": _worker_name()}
    try:
        sc = parse_scenario(tomllib.loads(task.scenario_toml), source=task.scenario_path)
        out.update(seal_commissioning(run_commissioning(sc)))
    except Exception as exc:
        out["error"] = _describe(exc)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def seal_commissioning(commissioning: Any) -> dict[str, Any]:
    """A shared commissioning as an entry that says when it is damaged: its pickle and the pickle's SHA-256
    (Dask moves it between workers and may spill it to disk). cloudpickle, as Dask's own: the candidate
    library holds lambdas."""
    import cloudpickle

    entry = cloudpickle.dumps(commissioning, protocol=pickle.HIGHEST_PROTOCOL)
    return {"entry": entry, "sha256": hashlib.sha256(entry).hexdigest()}


def unseal_commissioning(shared: dict[str, Any]) -> tuple[Any, str]:
    """The commissioning of a shared entry, checked: ``(commissioning, "")``, or ``(None, why not)`` when the
    commissioning task failed or its entry is missing, damaged (its digest), unreadable or of another kind.
    (A commissioning of other inputs is refused by :func:`cosim.run` itself.)"""
    from cosim.runner import CommissioningWithInputs

    if shared.get("error"):
        return None, f"the shared commissioning failed ({shared['error']})"
    entry, digest = shared.get("entry"), shared.get("sha256")
    if not isinstance(entry, bytes) or not isinstance(digest, str):
        return None, "the shared commissioning entry is missing"
    if hashlib.sha256(entry).hexdigest() != digest:
        return None, "the shared commissioning entry is damaged (its SHA-256 does not match)"
    try:
        commissioning = pickle.loads(entry)
    except Exception as exc:
        return None, f"the shared commissioning entry does not load ({type(exc).__name__}: {exc})"
    if not isinstance(commissioning, CommissioningWithInputs):
        return None, f"the shared commissioning entry holds a {type(commissioning).__name__}, not a commissioning"
    return commissioning, ""


def commissioning_groups(runs: Sequence[RunSpec]) -> dict[str, list[RunSpec]]:
    """The runs by the digest of their commissioning inputs (:func:`cosim.runner.commissioning_inputs`,
    without the plant: a campaign's runs share it), each group in run order."""
    from cosim.config import parse_scenario, tomllib
    from cosim.runner import commissioning_digest, commissioning_inputs

    groups: dict[str, list[RunSpec]] = {}
    for run in runs:
        sc = parse_scenario(tomllib.loads(run.scenario_toml))
        groups.setdefault(commissioning_digest(commissioning_inputs(sc)), []).append(run)
    return groups


def execute_run(task: RunTask, shared: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run one campaign run (in a Dask worker): :func:`cosim.run`, one core, no progress lines.

    ``shared``: the result of :func:`execute_commissioning` of the run's group (share_commissioning).
    Returns ``{"metrics": {mode: ModeMetrics dict}, "error": str, "note": str, "worker": str,
    "wall_time_s": float, "run_folder": str}``. Exceptions of the run are caught and returned as ``error``;
    a failed or lost run is run again with the recording on when ``record_failures`` (and not ``record``).
    """
    with _attempt(Path(task.out_dir)) as died:
        out = _execute_run(task, shared)
    if died:  # the scheduler gave the run to this worker again because the one running it died
        out["note"] = "; ".join([f"redone: {', '.join(died)}", *filter(None, [out["note"]])])
    return out


def _execute_run(task: RunTask, shared: dict[str, Any] | None) -> dict[str, Any]:
    import cosim
    from cosim.config import parse_scenario, tomllib
    from cosim.runner import CommissioningMismatchError

    t0 = time.perf_counter()
    from cosim.master.feasibility import InfeasibleRunError

    out: dict[str, Any] = {
        "metrics": {},
        "error": "",
        "note": "",
        "worker": _worker_name(),
        "run_folder": "",
        "infeasible": "",
    }
    notes: list[str] = []
    # One core per task (parallel=False), no console, no per-run static report (the campaign has its own).
    kwargs: dict[str, Any] = dict(mode=task.mode, out_dir=task.out_dir, progress=False, parallel=False, report=False)
    if shared is not None:
        commissioning, problem = unseal_commissioning(shared)
        if commissioning is not None:
            kwargs["commissioning"] = commissioning
            took = shared.get("wall_time_s", math.nan)
            notes.append(f"commissioning shared ({took:.1f} s on {shared.get('worker')})")
        else:  # commissioning alone gives this run's own result, as without sharing
            notes.append(f"{problem}: commissioned alone")
    failed, sc = True, None
    try:
        sc = parse_scenario(tomllib.loads(task.scenario_toml), source=task.scenario_path)
        try:
            result = cosim.run(sc, record=task.record, callback=_deadline(task.timeout_s), **kwargs)
        except CommissioningMismatchError as exc:  # another plant on this worker: commission here
            notes.append(f"not shared: {exc}")
            kwargs.pop("commissioning")
            result = cosim.run(sc, record=task.record, callback=_deadline(task.timeout_s), **kwargs)
        out["metrics"] = {m: v.as_dict() for m, v in result.metrics.items()}
        out["run_folder"] = str(result.metrics_path.parent)
        failed = any(v.station_kept is False for v in result.metrics.values())
    except InfeasibleRunError as exc:  # refused before flight: not flown, and no failure
        out["infeasible"] = exc.reason
        failed = timed_out = False
    except Exception as exc:
        out["error"] = _describe(exc)
        timed_out = isinstance(exc, RunTimeout)
    else:
        timed_out = False
    # A run that timed out would only time out again: it is not re-run for its recording.
    if failed and sc is not None and task.record_failures and not task.record and not timed_out:
        try:  # the same inputs again, recorded: the failure is deterministic for a seed
            again = cosim.run(sc, record=True, callback=_deadline(task.timeout_s), **kwargs)
            notes.append(f"recorded again: {again.recording_path}")
        except Exception as exc:
            where = [n for n in getattr(exc, "__notes__", []) if "recording:" in n]
            notes.append(f"recorded again: {where[0]}" if where else f"could not record: {_describe(exc)}")
    out["note"] = "; ".join(notes)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


# --- rows ---------------------------------------------------------------------------------------------
def result_rows(run: RunSpec, outcome: dict[str, Any]) -> list[dict[str, Any]]:
    """A run's rows of the results table, one per mode, from its task's outcome (:func:`execute_run`'s, or
    ``{"error": ...}``): what the client writes to ``results/<run_id>.parquet``."""
    rows = []
    for mode in run.modes:
        metrics = dict(outcome.get("metrics", {}).get(mode) or {})
        metrics.pop("mode", None)
        error = outcome.get("error", "")
        if outcome.get("infeasible"):
            status, error = "infeasible", str(outcome["infeasible"])
        elif not metrics:
            status = "failed"
            error = error or "the run produced no metrics for this mode"
        elif not metrics.get("complete", False):
            status = "failed"
        else:
            kept = metrics.get("station_kept")
            status = "ok" if kept else "not-judged" if kept is None else "lost-station"
            if status != "ok" and not error:
                error = str(metrics.get("station_kept_reason", ""))
        rows.append(
            {
                "run_id": run.run_id,
                "run_index": run.index,
                "grid_point": run.grid_point,
                "grid_label": run.grid_label,
                "seed": run.seed,
                "mode": mode,
                "status": status,
                "error": error,
                "run_wall_time_s": outcome.get("wall_time_s"),
                "worker": outcome.get("worker", ""),
                "attempt_note": outcome.get("note", ""),
                "run_folder": outcome.get("run_folder", ""),
                **run.params,
                **metrics,
            }
        )
    return rows


def reproduce_command(folder: Path, run: RunSpec, mode: str) -> str:
    return f"orbit-cosim run {folder / 'runs' / run.run_id / 'scenario.toml'} --mode {mode}"


# --- the client ---------------------------------------------------------------------------------------
@dataclass
class CampaignOutcome:
    folder: Path
    runs: list[RunSpec]
    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    skipped: int = 0
    submitted: int = 0
    figures: list[Path] = field(default_factory=list)

    def count(self, status: str) -> int:
        return len({r["run_id"] for r in self.rows if r["status"] == status})

    @property
    def all_ok(self) -> bool:
        # An infeasible draw (refused before flight) and a run that ended before arrival are no failures.
        finished = {r["run_id"] for r in self.rows}
        return len(finished) == len(self.runs) and all(
            r["status"] in ("ok", "infeasible", "not-judged") for r in self.rows
        )


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@contextmanager
def _client(workers: int | None, scheduler: str | None, n_tasks: int, say: Callable[[str], None]) -> Iterator[Any]:
    import importlib.util

    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        with _connect(Client, scheduler) as client:
            n = len(client.scheduler_info().get("workers", {}))
            say(f"scheduler {scheduler}: {n} worker(s); dashboard: {client.dashboard_link or 'none'}")
            yield client
        return
    n = max(1, min(workers or _cores(), n_tasks))
    bokeh = importlib.util.find_spec("bokeh") is not None
    # Everything on the loopback interface. The scheduler always serves HTTP (health, metrics, and the
    # dashboard when bokeh is installed) at dashboard_address, and ":0" or ":8787" mean every interface
    # (0.0.0.0, measured): 127.0.0.1:0 is a free loopback port. The workers and their nannies bind to
    # ``host``, and worker_dashboard_address=None serves no worker dashboard (tests/test_reliability_cluster.py
    # lists the listening sockets).
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": _ALLOWED_FAILURES}),
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host=LOOPBACK,
            dashboard_address=f"{LOOPBACK}:0",
            worker_dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        link = client.dashboard_link if bokeh else "none (pip install bokeh for the Dask dashboard)"
        say(f"local cluster: {n} worker process(es), 1 thread each; dashboard: {link}")
        yield client


def _connect(client_class, scheduler: str):
    """A client of an existing scheduler; one that cannot be reached, or a ``tls://`` one without this side's
    certificates, is a :class:`CampaignError` naming ``--scheduler`` (exit 2), not a traceback."""
    from cosim.campaign.spec import CampaignError

    try:
        return client_class(scheduler, timeout="30s")
    except (OSError, TimeoutError, TypeError, ValueError) as exc:
        hint = ""
        if scheduler.startswith("tls://"):
            hint = (
                "; a tls:// scheduler needs this client's certificates: set DASK_DISTRIBUTED__COMM__TLS__CA_FILE, "
                "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT and DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY "
                "(docs/campaigns.md)"
            )
        reason = str(exc).split("\n")[0] or type(exc).__name__
        raise CampaignError("--scheduler", [f"--scheduler {scheduler}: cannot connect ({reason}){hint}"]) from None


def _prepare(folder: Path, campaign: Campaign, runs: list[RunSpec]) -> None:
    (folder / "results").mkdir(parents=True, exist_ok=True)
    for stale in (folder / "results").glob(".*.tmp"):  # a part file cut off by an interruption
        stale.unlink(missing_ok=True)
    if campaign.text:
        (folder / CAMPAIGN_FILE).write_text(campaign.text, encoding="utf-8")
    for run in runs:
        path = folder / "runs" / run.run_id / "scenario.toml"
        if not path.is_file() or path.read_text(encoding="utf-8") != run.scenario_toml:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(run.scenario_toml, encoding="utf-8")


def _finished(folder: Path, runs: list[RunSpec]) -> dict[str, set[str]]:
    table = res.read_results(folder / "results", [r.run_id for r in runs])
    statuses: dict[str, set[str]] = {}
    if table is not None:
        for run_id, status in zip(table.column("run_id").to_pylist(), table.column("status").to_pylist(), strict=True):
            statuses.setdefault(run_id, set()).add(status)
    return statuses


def run_campaign(
    campaign: Campaign,
    *,
    out_root: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    echo: Callable[[str], None] | None = None,
) -> CampaignOutcome:
    """Run (or resume) a campaign into ``<out_root>/<name>/`` and write its summary; returns the outcome."""
    say = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    runs = expand(campaign)  # every run validated before anything is submitted
    folder = Path(out_root).resolve() / campaign.name
    _prepare(folder, campaign, runs)
    columns = res.param_types(r.params for r in runs)
    done = _finished(folder, runs)
    todo = [r for r in runs if r.run_id not in done or (retry_failed and "failed" in done[r.run_id])]
    skipped = len(runs) - len(todo)
    say(
        f"campaign {campaign.name}: {len(runs)} runs x {len(campaign.modes)} mode(s) into {folder}"
        + (f"; {skipped} already finished (skipped)" if skipped else "")
    )
    if todo:
        _submit_all(campaign, folder, todo, columns, workers, scheduler, say)
    table = res.read_results(folder / "results", [r.run_id for r in runs])
    rows = table.to_pylist() if table is not None else []
    summary = res.robustness_table(rows)
    outcome = CampaignOutcome(folder, runs, rows, summary, skipped=skipped, submitted=len(todo))
    outcome.figures = res.write_figures(
        folder,
        rows,
        [k for k in campaign.grid_keys if columns.get(k) in ("float64", "string")],
        campaign.dispersed_keys,
    )
    _write_summary(campaign, outcome)
    return outcome


def _submit_all(campaign, folder: Path, todo: list[RunSpec], columns, workers, scheduler, say) -> None:
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    t0 = time.perf_counter()
    # share_commissioning: one commissioning task per group of two or more runs to do (a resumed campaign
    # commissions again the groups with unfinished runs); a run alone in its group commissions in its task.
    group_of: dict[str, str] = {}
    left: dict[str, int] = {}
    if campaign.share_commissioning:
        groups = commissioning_groups(todo)
        left = {g: len(rs) for g, rs in groups.items() if len(rs) > 1}
        group_of = {r.run_id: g for g, rs in groups.items() if len(rs) > 1 for r in rs}
        say(
            f"share_commissioning: {len(groups)} set(s) of commissioning inputs among {len(todo)} runs; "
            f"{len(left)} commissioning task(s) shared by {len(group_of)} runs"
        )
    with _client(workers, scheduler, len(todo), say) as client:
        futures = {}
        shared: dict[str, Any] = {}  # group -> the future of its commissioning, until its last run is done
        for run in todo:
            group = group_of.get(run.run_id)
            if group is not None and group not in shared:  # submitted before the group's runs: it goes first
                task0 = CommissioningTask(
                    group=group,
                    scenario_toml=run.scenario_toml,
                    scenario_path=str(folder / "runs" / run.run_id / "scenario.toml"),
                    runs=left[group],
                )
                key0 = f"orbit-cosim-{campaign.name}-commissioning-{group[:12]}-{secrets.token_hex(3)}"
                shared[group] = client.submit(execute_commissioning, task0, key=key0, retries=1, pure=False)
            task = RunTask(
                run_id=run.run_id,
                scenario_toml=run.scenario_toml,
                scenario_path=str(folder / "runs" / run.run_id / "scenario.toml"),
                mode=campaign.mode_arg,
                out_dir=str(folder / "runs" / run.run_id),
                record=campaign.record,
                record_failures=campaign.record_failures,
                timeout_s=campaign.run_timeout_s,
            )
            key = f"orbit-cosim-{campaign.name}-{run.run_id}-{secrets.token_hex(3)}"
            args = (task,) if group is None else (task, shared[group])  # a future: the task depends on it
            futures[client.submit(execute_run, *args, key=key, retries=1, pure=False)] = run
        n_done = n_failed = 0
        for future in _as_completed_checking(as_completed(futures)):
            run = futures.pop(future)
            group = group_of.get(run.run_id)
            try:
                outcome = future.result()
            except Exception as exc:
                outcome = {"error": _task_error(exc, shared.get(group) if group else None, KilledWorker)}
                died = dead_attempts(folder / "runs" / run.run_id, remove=True)  # the workers it died on
                outcome["note"] = f"attempts: {', '.join(died)}" if died else ""
            if group is not None:
                left[group] -= 1
                if not left[group]:
                    shared.pop(group).release()
            rows = result_rows(run, outcome)
            res.write_part(folder / "results", run.run_id, rows, columns)
            n_done += 1
            n_failed += any(r["status"] in ("failed", "lost-station") for r in rows)
            elapsed = time.perf_counter() - t0
            eta = elapsed / n_done * (len(todo) - n_done)
            states = ", ".join(f"{r['mode']} {r['status']}" for r in rows)
            say(
                f"[{elapsed:7.1f} s] {n_done}/{len(todo)} done, {min(len(futures), _running(client))} running, "
                f"{n_failed} failed or lost; ETA {_duration(eta)}  (run {run.run_id} {run.grid_label}, "
                f"seed {run.seed}: {states})"
            )
            future.release()


def _as_completed_checking(completed, poll_s: float = 0.2):
    """The futures as they complete, with a signal check between short polls: a signal that lands inside
    distributed's client waits there (:func:`cosim.master.signals.unsafe_to_raise`; raised inside its ``sync`` it
    left a cancel callback failing with a traceback) and is raised here within ``poll_s``."""
    from cosim.master import signals

    while not completed.is_empty():
        batch = completed.next_batch(block=False) if completed.has_ready() else []
        if not batch:
            signals.check()
            time.sleep(poll_s)
            continue
        yield from batch
    signals.check()


def _task_error(exc: Exception, commissioning_future, killed_worker: type) -> str:
    """The error of a run task that raised: its shared commissioning's, a dead worker's, or its own."""
    if commissioning_future is not None and commissioning_future.status == "error":
        return f"the shared commissioning task failed: {_describe(commissioning_future.exception())}"
    if isinstance(exc, killed_worker):
        return f"the worker died while running it, each time it was tried (KilledWorker: {exc})"
    return f"the task failed: {_describe(exc)}"  # a failure outside cosim.run: the task could not be run at all


def _running(client) -> int:
    """Runs executing now: the tasks on the workers, at most one per worker thread."""
    try:
        threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
        return min(threads, sum(len(keys) for keys in client.processing().values()))
    except Exception:  # progress is best effort
        return 0


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _write_summary(campaign: Campaign, outcome: CampaignOutcome) -> None:
    folder = outcome.folder
    by_id = {r.run_id: r for r in outcome.runs}
    finished = {r["run_id"] for r in outcome.rows}
    lines = [
        f"# Campaign `{campaign.name}`",
        "",
        campaign.description,
        "",
        f"* base scenario: `{campaign.base_name}` ({campaign.base.scenario.duration_h:g} h of operations)",
        f"* {len(outcome.runs)} runs ({len(finished)} finished: {outcome.count('ok')} ok, "
        f"{outcome.count('lost-station')} lost station, {outcome.count('failed')} failed, "
        f"{outcome.count('not-judged')} not judged; {outcome.count('infeasible')} infeasible, not flown), "
        f"modes: {', '.join(campaign.modes)}, seeds: {len(campaign.seeds)}",
        f"* varied: {', '.join([*campaign.grid_keys, *campaign.dispersed_keys]) or 'the seed only'}",
        f"* results: `{folder / 'results'}` (one Parquet part file per run; read with `pyarrow.dataset.dataset(path)`)",
        "",
        "Counted over the feasible draws only (an infeasible draw is refused before flight, with its reason "
        "below). Error: mean position error after the actual arrival; Δv ratio: delta-v over its lower bound "
        "(cosim.master.bound) after the arrival; both over the runs that completed. Success: the run completed (no "
        "exception, no dead worker); station kept: the error after the arrival stayed within "
        "`orbit.max_error_after_approach_m`.",
        "",
        res.format_markdown_table(outcome.summary) if outcome.summary else "(no finished runs)",
        "",
    ]
    found = [r.get("delta_v_bound_margin_m_s") for r in outcome.rows if r["status"] != "infeasible"]
    margins = [float(m) for m in found if m is not None and m == m]
    if margins:
        lines += [
            f"Smallest delta-v above its lower bound over every node of every flown run: {min(margins):.4g} m/s "
            f"({sum(m < 0 for m in margins)} run(s) below it).",
            "",
        ]
    infeasible = [r for r in outcome.rows if r["status"] == "infeasible"]
    if infeasible:
        lines += ["## Infeasible draws (refused before flight, not flown)", ""]
        for r in infeasible:
            run = by_id[r["run_id"]]
            lines.append(f"* `{r['run_id']}` {r['mode']} (seed {run.seed}): {r['error']}")
        lines.append("")
    bad = [r for r in outcome.rows if r["status"] not in ("ok", "infeasible")]
    if bad:
        lines += ["## Failed, lost and not judged runs", ""]
        for r in bad:
            run = by_id[r["run_id"]]
            lines.append(
                f"* `{r['run_id']}` {r['mode']} **{r['status']}** ({run.grid_label}, seed {run.seed}): "
                f"{r['error'] or '-'}{'; ' + r['attempt_note'] if r['attempt_note'] else ''}\n"
                f"  reproduce: `{reproduce_command(folder, run, r['mode'])}`"
            )
        lines.append("")
    missing = [r for r in outcome.runs if r.run_id not in finished]
    if missing:
        lines += [f"{len(missing)} run(s) not finished: rerun the same command to resume.", ""]
    if outcome.runs:
        first = outcome.runs[0]
        command = reproduce_command(folder, first, campaign.mode_arg).replace(first.run_id, "<run_id>")
        lines += [f"Any run alone, from its effective scenario: `{command}`", ""]
    if outcome.figures:
        lines += ["## Figures", "", *(f"![{p.stem}]({p.name})" for p in outcome.figures), ""]
    (folder / SUMMARY).write_text("\n".join(lines), encoding="utf-8")
