"""The run folder: where one run writes, made visible only when the run is complete.

A run writes into a hidden sibling of its folder (``.NAME.partial-PID-XXXX``) and renames it into place when it
has finished, so a previous result is never deleted before the new one is complete, a crash never leaves
a half-written folder under the final name, and two concurrent runs never share a folder. A run that fails
or is interrupted moves its partial files to ``NAME.incomplete`` beside the (untouched) previous result.

A full disk (``ENOSPC``, ``EDQUOT``) is an :class:`OutputError` saying where and how much was needed: the run's
size is estimated before it starts (:func:`estimate_run_bytes`, :func:`check_room`), and a run that fills the
disk anyway keeps only its small ``metrics.json`` as ``NAME.incomplete`` (or nothing, when even that does not
fit): the recording and series it could not finish are removed, so that the disk is not left full.

The folder's name is derived safely from the scenario: its name reduced to letters, digits, ``.``, ``_``
and ``-``, the mode and the seed, plus a short hash of everything that makes the run what it is (the
effective scenario, duration and seed included, the mode and the plant). A 1 h and a 30 h run of the same
scenario therefore never share a folder, and the same inputs always land in the same one.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "OutputError",
    "NoSpaceError",
    "RecordingError",
    "RecorderClosedError",
    "RunFolder",
    "run_folder_name",
    "salvage_abandoned",
    "estimate_run_bytes",
    "check_room",
    "is_disk_full",
    "free_bytes",
]

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_HOST = _UNSAFE.sub("_", socket.gethostname()) or "host"
_PARTIAL = re.compile(r"^\.(?P<name>.+)\.partial-(?P<host>[^-]+)-(?P<pid>\d+)-[0-9a-f]+$")
_MAX_NAME = 80


class OutputError(OSError):
    """The output directory cannot be used (not a directory, not writable, no space)."""


class NoSpaceError(OutputError):
    """No space left (``ENOSPC``, ``EDQUOT``): where, how much the run needs, and how much is free."""

    def __init__(self, where: Path, needed_bytes: float, free: int | None, what: str = ""):
        self.where, self.needed_bytes, self.free = Path(where), float(needed_bytes), free
        room = f", {_mb(free)} free" if free is not None else ""
        super().__init__(
            errno.ENOSPC,
            f"no space left on {self.where} (needed about {_mb(needed_bytes)}{room})" + (f": {what}" if what else ""),
        )

    def __str__(self) -> str:
        return str(self.strerror)


class RecordingError(RuntimeError):
    """A recording could not be written as asked."""


class RecorderClosedError(RecordingError):
    """The recorder was used after :meth:`cosim.outputs.recording.Recorder.close`."""


def _mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB" if n < 10e6 else f"{n / 1e6:.0f} MB"


# What a run writes, measured on tests/data/short-250km.toml (1 h and 4 h, one and two modes) and rounded up
# by 40-70 %: the recording 385-460 kB a mode plus 1.7 kB a control step a mode (the 3D points, the
# NMPC plans, every scalar series); series.npz 23 kB plus 430 B a step a mode; the report's three PNGs and
# report.md about 270 kB; metrics.json and scenario.toml a few kB.
_RECORDING_MODE_BYTES, _RECORDING_STEP_BYTES = 600e3, 2.5e3
_SERIES_BYTES, _SERIES_STEP_BYTES = 40e3, 0.6e3
_REPORT_BYTES, _SMALL_FILES_BYTES = 400e3, 30e3
_FULL_DISK_FREE_BYTES = 1 << 20  # a writer's error with less than this left is taken for a full disk


def estimate_run_bytes(n_steps: int, n_modes: int, *, record: bool, report: bool) -> float:
    """About how many bytes a run of ``n_steps`` control steps in each of ``n_modes`` modes writes."""
    total = _SMALL_FILES_BYTES + _SERIES_BYTES + _SERIES_STEP_BYTES * n_steps * n_modes
    if record:
        total += n_modes * (_RECORDING_MODE_BYTES + _RECORDING_STEP_BYTES * n_steps)
    if report:
        total += _REPORT_BYTES
    return total


def free_bytes(path: str | Path) -> int | None:
    """Bytes free for this user on the filesystem of ``path`` (or of its nearest existing parent)."""
    here = Path(path).absolute()
    for candidate in (here, *here.parents):
        try:
            return shutil.disk_usage(candidate).free
        except OSError:
            continue
    return None


def check_room(out_dir: str | Path, needed_bytes: float) -> None:
    """Refuse a run at once when its output directory clearly lacks the room for it (:class:`NoSpaceError`)."""
    free = free_bytes(out_dir)
    if free is not None and free < needed_bytes:
        raise NoSpaceError(Path(out_dir).absolute(), needed_bytes, free, "the run was not started")


_FULL_ERRNOS = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}
_FULL_TEXTS = ("no space left on device", "disk quota exceeded", "os error 28)", "os error 122)")


def is_disk_full(exc: BaseException, where: str | Path | None = None) -> bool:
    """Whether ``exc`` (or an exception it was raised from) says the disk or the quota is full.

    Rerun's file writer reports a full disk on its own thread and then fails the caller with "File-writer
    thread shut down prematurely", without an errno: an error of a writer (``OSError``, ``RuntimeError``) with
    less than 1 MiB left on the filesystem of ``where`` is taken for a full disk too.
    """
    seen: set[int] = set()
    error: BaseException | None = exc
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, NoSpaceError):
            return True
        if isinstance(error, OSError) and error.errno in _FULL_ERRNOS:
            return True
        text = str(error).lower()
        if any(t in text for t in _FULL_TEXTS):
            return True
        error = error.__cause__ or error.__context__
    if where is not None and isinstance(exc, (OSError, RuntimeError)):
        free = free_bytes(where)
        return free is not None and free < _FULL_DISK_FREE_BYTES
    return False


def run_folder_name(scenario_name: str, mode: str, seed: int, identity: dict[str, Any]) -> str:
    """``<name>-<mode>-seed<N>-<hash8>``; the name is sanitised, so it can never leave the output folder."""
    safe = _UNSAFE.sub("_", scenario_name).lstrip(".")[:_MAX_NAME] or "scenario"
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return f"{safe}-{mode}-seed{seed}-{digest}"


def file_digest(path: Path) -> str:
    """SHA-256 of a file's content, or of a directory's path (an unpacked FMU)."""
    if path.is_dir():
        return hashlib.sha256(str(path).encode()).hexdigest()
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class RunFolder:
    """One run's output folder: :attr:`path` while running, :meth:`commit` or :meth:`keep_incomplete` at the end.

    Args:
        out_dir: the output directory (created if missing).
        name: the run folder's name (see :func:`run_folder_name`).
    """

    def __init__(self, out_dir: str | Path, name: str):
        self.out_dir = Path(out_dir)
        if "/" in name or name in ("", ".", "..") or "\0" in name:
            raise ValueError(f"unsafe run folder name {name!r}")
        try:
            missing = [d for d in (self.out_dir, *self.out_dir.parents) if not d.exists()]
            self.out_dir.mkdir(parents=True, exist_ok=True)
            for made in missing:
                _not_writable_by_others(made)
            if not self.out_dir.is_dir():
                raise NotADirectoryError(f"{self.out_dir} is not a directory")
            self.final = self.out_dir / name
            salvage_abandoned(self.out_dir)
            self.path = self.out_dir / f".{name}.partial-{_HOST}-{os.getpid()}-{secrets.token_hex(3)}"
            self.path.mkdir(mode=0o755)
            _not_writable_by_others(self.path)
        except OSError as exc:
            raise OutputError(
                f"cannot write results to --out {self.out_dir.resolve()}: {exc.strerror or exc}"
            ) from None
        self.state = "running"

    def commit(self) -> Path:
        """Make the run visible under its final name, replacing a previous result of the same inputs.

        Two runs of the same inputs that finish at once (a campaign started twice) each put a complete
        folder in place, the last one staying: a rename onto a folder that appeared meanwhile is tried again.
        """
        for entry in self.path.iterdir():  # whatever the umask and whoever wrote them (Rerun, NumPy, matplotlib)
            _not_writable_by_others(entry)
        for _ in range(8):
            old = None
            if self.final.exists():
                old = self.out_dir / f".{self.final.name}.old-{os.getpid()}-{secrets.token_hex(3)}"
                try:
                    self.final.rename(old)
                except FileNotFoundError:  # the other run moved it aside first
                    old = None
            try:
                self.path.rename(self.final)
            except OSError as exc:
                if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                    raise
                continue  # another run's result took the name between the two renames: move it aside too
            finally:
                if old is not None:
                    shutil.rmtree(old, ignore_errors=True)
            self.path, self.state = self.final, "complete"
            return self.final
        raise OutputError(errno.EBUSY, f"cannot put {self.final} in place: other runs keep replacing it")

    def discard_for_space(self, write_metrics: Callable[[Path], object] | None) -> Path | None:
        """After a full disk: remove every file, write ``metrics.json`` again (``write_metrics(folder)``) and keep
        it as ``NAME.incomplete``; with no room even for that, remove the folder. Returns what is kept, or None."""
        for entry in list(self.path.iterdir()) if self.path.is_dir() else []:
            try:
                shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
            except OSError:
                pass
        if write_metrics is not None:
            try:
                write_metrics(self.path)
                kept = self.keep_incomplete()
                if self.state == "incomplete":
                    return kept
            except OSError:
                pass
        shutil.rmtree(self.path, ignore_errors=True)
        self.state = "discarded"
        return None

    def keep_incomplete(self) -> Path:
        """Keep a failed or interrupted run's files as ``NAME.incomplete``; a complete result stays as it was."""
        target = self.out_dir / f"{self.final.name}.incomplete"
        for entry in self.path.iterdir() if self.path.is_dir() else ():
            _not_writable_by_others(entry)
        for _ in range(8):
            try:
                if target.exists():
                    shutil.rmtree(target, ignore_errors=True)
                self.path.rename(target)
                break
            except OSError as exc:
                if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
                    continue  # another stopped run of the same inputs, at the same moment
                return self.path  # leave the files where they are, and say where
        else:
            return self.path
        self.path, self.state = target, "incomplete"
        return target


def _not_writable_by_others(path: Path) -> None:
    """Drop the group and others' write bits (a umask of 000 gives 0777 folders and 0666 files); a stricter
    umask's choice is kept."""
    try:
        mode = path.lstat().st_mode
        if not stat.S_ISLNK(mode) and mode & 0o022:
            os.chmod(path, stat.S_IMODE(mode) & ~0o022)
    except OSError:
        pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def salvage_abandoned(out_dir: Path) -> list[Path]:
    """Turn the partial folders of runs on this host that died without cleaning up (SIGKILL, the OOM killer,
    a power cut) into ``NAME.incomplete``: the recording is rewritten with its footer (``rerun rrd merge``, so
    that it verifies) and ``metrics.json`` says ``complete: false``. Returns the salvaged folders."""
    salvaged = []
    for partial in sorted(Path(out_dir).glob(".*.partial-*")):
        match = _PARTIAL.match(partial.name)
        if not match or match["host"] != _HOST or _alive(int(match["pid"])):
            continue
        target = partial.with_name(f"{match['name']}.incomplete")
        try:
            if target.exists():
                shutil.rmtree(target)
            partial.rename(target)
        except OSError:
            continue
        _repair_recording(target / "recording.rrd")
        metrics = target / "metrics.json"
        if not metrics.exists():
            error = (
                f"the run's process ({match['pid']}) ended without cleaning up (killed); its recording holds "
                "what was written up to then"
            )
            metrics.write_text(
                json.dumps({"run": {"complete": False, "error": error}}, indent=2) + "\n", encoding="utf-8"
            )
        salvaged.append(target)
    return salvaged


def _repair_recording(rrd: Path) -> None:
    """Rewrite a recording cut off without its footer into one that ``rerun rrd verify`` accepts."""
    rerun = Path(sys.executable).parent / "rerun"
    binary = str(rerun) if rerun.exists() else shutil.which("rerun")
    if not rrd.exists() or binary is None:
        return
    repaired = rrd.with_suffix(".repaired.rrd")
    done = subprocess.run([binary, "rrd", "merge", str(rrd), "-o", str(repaired)], capture_output=True, timeout=300)
    if done.returncode == 0 and repaired.exists():
        os.replace(repaired, rrd)
    else:
        repaired.unlink(missing_ok=True)
