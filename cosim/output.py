"""The run folder: where one run writes, made visible only when the run is complete.

A run writes into a hidden sibling of its folder (``.NAME.partial-PID-XXXX``) and renames it into place when it
has finished, so a previous result is never deleted before the new one is complete, a crash never leaves
a half-written folder under the final name, and two concurrent runs never share a folder. A run that fails
or is interrupted moves its partial files to ``NAME.incomplete`` beside the (untouched) previous result.

The folder's name is derived safely from the scenario: its name reduced to letters, digits, ``.``, ``_``
and ``-``, the mode and the seed, plus a short hash of everything that makes the run what it is (the
effective scenario, duration and seed included, the mode and the plant). A 1 h and a 30 h run of the same
scenario therefore never share a folder, and the same inputs always land in the same one.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["OutputError", "RunFolder", "run_folder_name", "salvage_abandoned"]

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_HOST = _UNSAFE.sub("_", socket.gethostname()) or "host"
_PARTIAL = re.compile(r"^\.(?P<name>.+)\.partial-(?P<host>[^-]+)-(?P<pid>\d+)-[0-9a-f]+$")
_MAX_NAME = 80


class OutputError(OSError):
    """The output directory cannot be used (not a directory, not writable, no space)."""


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
            self.out_dir.mkdir(parents=True, exist_ok=True)
            if not self.out_dir.is_dir():
                raise NotADirectoryError(f"{self.out_dir} is not a directory")
            self.final = self.out_dir / name
            salvage_abandoned(self.out_dir)
            self.path = self.out_dir / f".{name}.partial-{_HOST}-{os.getpid()}-{secrets.token_hex(3)}"
            self.path.mkdir()
        except OSError as exc:
            raise OutputError(
                f"cannot write results to --out {self.out_dir.resolve()}: {exc.strerror or exc}"
            ) from None
        self.state = "running"

    def commit(self) -> Path:
        """Make the run visible under its final name, replacing a previous result of the same inputs."""
        old = None
        if self.final.exists():
            old = self.out_dir / f".{self.final.name}.old-{os.getpid()}-{secrets.token_hex(3)}"
            self.final.rename(old)
        self.path.rename(self.final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self.path, self.state = self.final, "complete"
        return self.final

    def keep_incomplete(self) -> Path:
        """Keep a failed or interrupted run's files as ``NAME.incomplete``; a complete result stays as it was."""
        target = self.out_dir / f"{self.final.name}.incomplete"
        try:
            if target.exists():
                shutil.rmtree(target)
            self.path.rename(target)
        except OSError:
            return self.path  # e.g. the disk is full: leave the files where they are, and say where
        self.path, self.state = target, "incomplete"
        return target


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
