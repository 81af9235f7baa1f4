"""Run the modes of a run side by side, one process each, with the listeners in the parent.

The modes of a run are independent once commissioning, the reference and the NMPC are built: each flies its
own plant, sensor and filter from the same seed. On a machine with two or more cores and ``fork`` (Linux),
each mode runs in a forked child that inherits those shared objects (no second commissioning, no second
NMPC build) and streams its records and events back in batches through a pipe. The parent hands them to the
listeners (series, recorder, progress) in each mode's order, so what the listeners see is what the
sequential run gives them, interleaved between modes. Elsewhere the modes run one after the other in-process.

A child ignores SIGINT and SIGHUP (the parent decides), turns SIGTERM into ``SystemExit`` (once a CasADi call
it lands in has returned), so its plant's context manager still removes the FMU's temporary folder, and dies
with its parent (``PR_SET_PDEATHSIG``): no child outlives the run holding the caller's pipes. A failure in a
child is re-raised in the parent with the child's traceback as a note; a failure or interruption in the parent
terminates the children.

:func:`map_forked` runs independent jobs the same way, one forked child each (the report's figures).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import shutil
import signal
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, cast

from cosim.master import signals
from cosim.master.step import RunEvent, StepListener, StepRecord

__all__ = ["ModeOutcome", "ModeTarget", "run_modes", "parallel_available", "map_forked", "Stopped", "peak_memory_mb"]

_BATCH_RECORDS = 64
_BATCH_SECONDS = 0.5


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far [MiB] (NaN where the platform cannot tell)."""
    try:
        import resource
    except ImportError:  # pragma: no cover (Windows)
        return math.nan
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


@dataclass(frozen=True)
class ModeOutcome:
    """How one mode ended: wall time of its operations phase [s] and the peak memory of its process [MiB]."""

    wall_time_s: float
    peak_memory_mb: float


ModeTarget = Callable[[str, StepListener], None]  # fly one mode, telling the listener every step and event


def parallel_available(n_modes: int) -> bool:
    """Two or more modes, two or more usable cores, and ``fork``."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return n_modes >= 2 and cores >= 2 and "fork" in multiprocessing.get_all_start_methods()


class _Fanout:
    def __init__(self, listeners: Sequence[StepListener]):
        self.listeners = tuple(listeners)

    def on_step(self, mode: str, record: StepRecord) -> None:
        for listener in self.listeners:
            listener.on_step(mode, record)

    def on_event(self, event: RunEvent) -> None:
        for listener in self.listeners:
            listener.on_event(event)


def run_modes(
    modes: Sequence[str],
    target: ModeTarget,
    listeners: Sequence[StepListener],
    *,
    parallel: bool,
    on_done: Callable[[str, ModeOutcome], None],
) -> None:
    """Fly every mode with ``target``; each mode's records reach ``listeners`` in order.

    ``on_done(mode, outcome)`` is called once a mode has finished; a mode that raised re-raises here.
    """
    fanout = _Fanout(listeners)
    if not parallel:
        for mode in modes:
            t0 = time.perf_counter()
            target(mode, fanout)
            on_done(mode, ModeOutcome(time.perf_counter() - t0, peak_memory_mb()))
        return
    _run_forked(modes, target, fanout, on_done)


class _PipeListener:
    """In a child: batch the records and events and send them to the parent."""

    def __init__(self, conn: Connection):
        self.conn = conn
        self.batch: list[tuple] = []
        self.sent_at = time.perf_counter()

    def on_step(self, mode: str, record: StepRecord) -> None:
        if _TERMINATED:  # a SIGTERM deferred out of a CasADi solve (_sigterm)
            raise SystemExit(128 + _TERMINATED[0])
        self.batch.append(("step", mode, record))
        if len(self.batch) >= _BATCH_RECORDS or time.perf_counter() - self.sent_at > _BATCH_SECONDS:
            self.flush()

    def on_event(self, event: RunEvent) -> None:
        self.batch.append(("event", event))

    def flush(self) -> None:
        if self.batch:
            self.conn.send(self.batch)
            self.batch = []
        self.sent_at = time.perf_counter()


_TERMINATED: list[int] = []  # a SIGTERM that came inside a CasADi call, raised once it has returned (in a child)
_RETRY_S = 0.01


def _sigterm(signum, frame):  # pragma: no cover (runs in a child)
    # Inside a CasADi call (an IPOPT solve checks Python's signals from its callback) an exception is caught by
    # CasADi, which prints WARNING("KeyboardInterruptException") on the shared stderr or turns it into a
    # RuntimeError. The stop waits for the call to return: a timer looks again every 10 ms, and the next step
    # (_PipeListener.on_step) checks too.
    if signals.unsafe_to_raise(frame):
        _TERMINATED.append(signum)
        signal.signal(signal.SIGALRM, _sigterm_again)
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
        return
    raise SystemExit(128 + signum)


def _sigterm_again(_signum, frame):  # pragma: no cover (runs in a child)
    if signals.unsafe_to_raise(frame):
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
        return
    raise SystemExit(128 + _TERMINATED[0])


def _child(
    mode: str, target: ModeTarget, conn: Connection, inherited: Sequence[Connection], temp_root: str
) -> None:  # pragma: no cover (runs in a child)
    signals.reset_in_child(on_sigterm=_sigterm)
    # The plant's unpacked copy (and any other temporary file) goes under the parent's folder for the modes,
    # which the parent removes whatever becomes of this process (a SIGKILL leaves no finaliser to run).
    tempfile.tempdir = temp_root
    for other in inherited:  # the parent's read ends, copied by fork
        other.close()
    listener = _PipeListener(conn)
    t0 = time.perf_counter()
    try:
        try:
            target(mode, listener)
            listener.flush()
            conn.send([("done", ModeOutcome(time.perf_counter() - t0, peak_memory_mb()))])
        except SystemExit:
            # Terminated (SIGTERM from the parent, which has stopped reading): a last batch would only block
            # on a full pipe until the parent's SIGKILL. The exit status (128 + N) says why.
            raise
        except BaseException as exc:
            try:
                payload = pickle.dumps(exc)
            except Exception:
                payload = pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))
            listener.flush()
            conn.send([("error", payload, traceback.format_exc())])
    except OSError:
        # The parent is gone (its end of the pipe is closed): nobody is listening, so end quietly. The
        # plant's context manager has already removed its temporary folder.
        os._exit(1)
    finally:
        conn.close()


def _run_forked(
    modes: Sequence[str], target: ModeTarget, fanout: _Fanout, on_done: Callable[[str, ModeOutcome], None]
) -> None:
    context = multiprocessing.get_context("fork")
    children: dict[Connection, tuple[str, multiprocessing.process.BaseProcess]] = {}
    temp_root = tempfile.mkdtemp(prefix="fmuplant-modes-")
    try:
        for mode in modes:
            receive, send = context.Pipe(duplex=False)
            # The child closes every read end it inherits, its own included: a parent that dies must leave
            # its children's pipes without a reader, so that they notice and end.
            child = context.Process(
                target=_child,
                args=(mode, target, send, [receive, *children], temp_root),
                name=f"mode-{mode}",
                daemon=True,
            )
            child.start()
            send.close()
            children[receive] = (mode, child)
        while children:
            # wait() returns the subset of the objects passed in that are ready: here, Connections.
            ready = cast(list[Connection], wait(list(children)))
            for conn in ready:
                mode, process = children[conn]
                try:
                    batch = conn.recv()
                except EOFError:
                    process.join()
                    del children[conn]
                    _ended_without_result(f"the {mode} mode's process", process.exitcode)
                for item in batch:
                    if item[0] == "step":
                        fanout.on_step(item[1], item[2])
                    elif item[0] == "event":
                        fanout.on_event(item[1])
                    elif item[0] == "done":
                        # Every record of the mode has reached the listeners: it is done, whatever comes next.
                        del children[conn]
                        on_done(mode, item[1])
                        process.join()
                        conn.close()
                    else:
                        exc = pickle.loads(item[1])
                        exc.add_note(f"in the {mode} mode's process:\n{item[2]}")
                        raise exc
    finally:
        with signals.deferred():  # a second signal must not leave a child running
            _stop_children([(conn, process) for conn, (_, process) in children.items()])
            shutil.rmtree(temp_root, ignore_errors=True)


def _stop_children(children: Sequence[tuple[Connection, multiprocessing.process.BaseProcess]]) -> None:
    for _, process in children:
        if process.is_alive():
            process.terminate()
    for conn, process in children:
        process.join(timeout=5.0)
        if process.is_alive():
            process.kill()
            process.join()
        conn.close()


def _ended_without_result(what: str, exitcode: int | None) -> None:
    """A child ended without sending its result: the parent's own pending signal, a signal that stopped the
    child alone (someone stopped it, e.g. systemd stopping the whole group), or a crash."""
    signals.check()
    signum = -exitcode if exitcode is not None and exitcode < 0 else None
    if exitcode is not None and exitcode > 128:  # SystemExit(128 + N) from the child's SIGTERM handler
        signum = exitcode - 128
    if signum is not None and signum in (signal.SIGTERM, getattr(signal, "SIGHUP", None), signal.SIGINT):
        stopped = signals.exception_for(signum)
        stopped.add_note(f"{what} was stopped by {signal.Signals(signum).name}")
        raise stopped
    how = f"killed by {signal.Signals(signum).name}" if signum else f"exit status {exitcode}"
    hint = " (out of memory?)" if signum == signal.SIGKILL else ""
    raise RuntimeError(f"{what} ended without a result ({how}){hint}")


class Stopped(Exception):
    """:func:`map_forked` was stopped by its ``stop`` callback; the children were ended."""


def _map_child(function: Callable[..., Any], job: tuple, conn: Connection) -> None:  # pragma: no cover (a child)
    signals.reset_in_child()  # SIGTERM kills at once: nothing here needs cleaning up
    try:
        try:
            conn.send(("ok", function(*job)))
        except BaseException as exc:
            try:
                payload = pickle.dumps(exc)
            except Exception:
                payload = pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))
            conn.send(("error", payload, traceback.format_exc()))
    except OSError:  # the parent is gone
        os._exit(1)
    finally:
        conn.close()


def map_forked(
    function: Callable[..., Any],
    jobs: Sequence[tuple],
    *,
    stop: Callable[[], bool] | None = None,
    poll_s: float = 0.2,
) -> list[Any]:
    """``[function(*job) for job in jobs]``, each job in a forked child of its own (``fork`` only).

    A job that raises re-raises here (its traceback as a note). ``stop`` is asked every ``poll_s`` seconds:
    when it says True the children are ended and :class:`Stopped` is raised. An exception or a signal in
    the parent ends them too; they die with the parent in any case.
    """
    context = multiprocessing.get_context("fork")
    results: list[Any] = [None] * len(jobs)
    children: dict[Connection, tuple[int, multiprocessing.process.BaseProcess]] = {}
    try:
        for i, job in enumerate(jobs):
            receive, send = context.Pipe(duplex=False)
            child = context.Process(target=_map_child, args=(function, job, send), name=f"job-{i}", daemon=True)
            child.start()
            send.close()
            children[receive] = (i, child)
        while children:
            if stop is not None and stop():
                raise Stopped("stopped before every job had finished")
            for conn in cast(list[Connection], wait(list(children), timeout=poll_s)):
                i, process = children.pop(conn)
                try:
                    message = conn.recv()
                except EOFError:
                    process.join()
                    _ended_without_result(f"job {i}'s process", process.exitcode)
                finally:
                    conn.close()
                process.join()
                if message[0] == "error":
                    exc = pickle.loads(message[1])
                    exc.add_note(f"in job {i}'s process:\n{message[2]}")
                    raise exc
                results[i] = message[1]
    finally:
        with signals.deferred():
            _stop_children([(conn, process) for conn, (_, process) in children.items()])
    return results
