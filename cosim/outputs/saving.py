"""How a run's files end: saved and committed, or kept as ``NAME.incomplete`` (never only in the hidden folder).

:func:`stop_run` keeps what a stopped or failed run computed, with signals deferred (:mod:`cosim.master.signals`); on
a full disk (ENOSPC, EDQUOT) it removes what filled it and keeps only ``metrics.json`` (:mod:`cosim.outputs.output`).
:func:`report` draws the report of a finished run, which a signal ends without losing the result.
:func:`bounded` waits for a Rerun call that could wait for ever on a full disk.
"""

from __future__ import annotations

import contextlib
import errno
import threading
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cosim.master import signals
from cosim.master.workers import parallel_available
from cosim.outputs.metrics import ModeMetrics
from cosim.outputs.output import NoSpaceError, OutputError, RecordingError, RunFolder, free_bytes, is_disk_full
from cosim.outputs.series_io import SERIES_FILE, RunSeries, save_series

__all__ = ["stop_run", "output_error", "bounded", "report", "close_after_failure", "METRICS", "RECORDING"]

RECORDING, METRICS = "recording.rrd", "metrics.json"


def stop_run(
    folder: RunFolder,
    exc: BaseException,
    recorder,
    write_metrics: Callable[[Path], None],
    run_series: Callable[[], RunSeries],
    needed: float,
) -> BaseException:
    """Keep what a stopped or failed run computed as ``NAME.incomplete`` (never only in the hidden folder), with
    signals deferred, and return the exception to raise: ``exc`` with a note naming the files, or on a full
    disk (ENOSPC, EDQUOT) a :class:`NoSpaceError` (unless ``exc`` is a signal, which stays the reason) after
    removing the files that filled it but ``metrics.json``; a write refused (EACCES, EPERM, EROFS) becomes
    an :class:`OutputError` (exit status 2)."""
    with signals.deferred():
        full = is_disk_full(exc, folder.path)
        if not full:
            try:
                close_error = close_after_failure(recorder, exc)
                if close_error is not None and is_disk_full(close_error, folder.path):
                    raise close_error
                write_metrics(folder.path)
                save_series(folder.path / SERIES_FILE, run_series())
            except Exception as save_error:
                if not is_disk_full(save_error, folder.path):
                    exc.add_note(f"the run's files could not all be written: {save_error}")
                else:
                    full, exc.__context__ = True, save_error
        if full:
            with contextlib.suppress(BaseException):
                close_after_failure(recorder, exc)
            kept = folder.discard_for_space(write_metrics)
            error = exc if isinstance(exc, KeyboardInterrupt) else output_error(exc, folder, needed)
            error.add_note(
                f"partial metrics: {kept / METRICS}" if kept else "nothing was kept (not even metrics.json fits)"
            )
            return error
        where = folder.keep_incomplete()
        # A write refused for another reason (read-only, permissions) is an environment problem: exit 2.
        unwritable = isinstance(exc, OSError) and exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS)
        raised: BaseException = output_error(exc, folder, needed) if unwritable else exc
        recording = f"; recording: {where / RECORDING}" if recorder else ""
        raised.add_note(f"partial metrics: {where / METRICS}{recording}")
        return raised


def output_error(exc: BaseException, folder: RunFolder, needed: float) -> OutputError:
    """A write that failed as an OutputError: NoSpaceError with the run's size on a full disk."""
    if is_disk_full(exc, folder.out_dir):
        return NoSpaceError(folder.out_dir.absolute(), needed, free_bytes(folder.out_dir), _reason(exc))
    return OutputError(f"cannot write the run's files in {folder.out_dir}: {_reason(exc)}")


def _reason(exc: BaseException) -> str:
    return (exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)) or type(exc).__name__


def bounded(call: Callable[[], Any], timeout_s: float, what: str) -> Any:
    """``call()`` on a helper thread, waited for at most ``timeout_s`` (a signal still reaches this thread).

    Rerun's file writer can wait for ever when the disk fills while a recording opens (seen in 4 of 12 tries
    with 2-20 kB left; it releases the GIL meanwhile): past the time limit the recording is given up as a
    :class:`RecordingError`, and Rerun's exit-time flush, which would wait on the same writer, is dropped.
    """
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["value"] = call()
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=target, name="recording-io", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        import rerun

        rerun.unregister_shutdown()
        raise RecordingError(f"{what} the recording did not finish within {timeout_s:g} s (is the disk full?)")
    if "error" in box:
        raise box["error"]
    return box.get("value")


def report(path: Path, saved: RunSeries, metrics: Mapping[str, ModeMetrics], say: Callable[[str], None]) -> Path | None:
    """Write the report; a report that fails is a warning, never a failed run (but a full disk is a full disk),
    and a signal while it is drawn ends the drawing: the run's result is kept without it."""
    from cosim.master.workers import Stopped
    from cosim.outputs.report import FIGURES, REPORT_FILE, make_report

    try:
        processes = 3 if parallel_available(2) else 1
        written = make_report(saved, metrics, path, processes=processes, stop=lambda: signals.pending() is not None)
    except Stopped:
        for name in (*(f"{f}.png" for f in FIGURES), REPORT_FILE):
            (path / name).unlink(missing_ok=True)
        return None
    except Exception as exc:  # matplotlib missing or broken: the run's results stand without the figures
        if is_disk_full(exc, path):
            raise
        warnings.warn(f"the report could not be written ({type(exc).__name__}: {exc})", RuntimeWarning, stacklevel=3)
        return None
    say(f"report: {len(written.figures)} figures and {written.path.name} in {written.elapsed_s:.2f} s")
    return written.path


def close_after_failure(recorder, exc: BaseException) -> Exception | None:
    """Close the recording after a failure; a second failure (a full disk) becomes a note, not a new error
    (it is returned, so that a full disk is told as one)."""
    if recorder is None or recorder.closed:
        return None
    try:
        bounded(lambda: recorder.close(error=exc), 120.0, "closing")
    except Exception as close_error:  # the run's own error is the one to report
        exc.add_note(f"the recording could not be closed: {close_error}")
        return close_error
    return None
