"""Helpers of the fault tests: the CLI in a process of its own, its descendants, and the files it leaves.

The CLI is started in a new session (its own process group), so that "no process is left behind" can be
checked on the group as well as on the descendants seen before a signal; its output goes to pipes, so that
a child that outlives it holding them makes :func:`finish` time out instead of passing.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import psutil

from cosim.config import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SHORT = Path(__file__).parent / "data" / "short-250km.toml"
HANG_GUARD_S = 600.0  # only against a hang: a loaded 2-core machine may take minutes for a short run


def tiny_scenario(tmp_path: Path, name: str = "tiny", **changes) -> Path:
    """The short scenario cut down to a few seconds (300 commissioning samples, 1 h of operations)."""
    base = {
        "scenario.name": name,
        "commissioning.samples": 300,
        "commissioning.warmup_samples": 30,
        "scenario.duration_h": 1.0,
        "orbit.approach_h": 0.5,
    }
    sc = load_scenario(SHORT).replace({**base, **changes})
    path = tmp_path / f"{name}.toml"
    path.write_text(sc.to_toml(), encoding="utf-8")
    return path


def start(args: list[str], tmp_path: Path, *, python_code: str | None = None, **env: str) -> subprocess.Popen:
    """``python -m cosim.cli ARGS`` (or ``python -c CODE ARGS``) in a new session, TMPDIR under ``tmp_path``."""
    temp = tmp_path / "tmp"
    temp.mkdir(exist_ok=True)
    command = [sys.executable, *(["-c", python_code] if python_code else ["-m", "cosim.cli"]), *args]
    return subprocess.Popen(
        command,
        cwd=ROOT,
        env={**os.environ, "TMPDIR": str(temp), "PYTHONUNBUFFERED": "1", **env},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for_handlers(process: subprocess.Popen) -> bool:
    """Wait until the process catches SIGINT, SIGTERM and SIGHUP (main's first line); False if it ended first."""
    wanted = (1 << (signal.SIGINT - 1)) | (1 << (signal.SIGTERM - 1)) | (1 << (signal.SIGHUP - 1))
    deadline = time.monotonic() + HANG_GUARD_S
    while time.monotonic() < deadline and process.poll() is None:
        try:
            status = Path(f"/proc/{process.pid}/status").read_text()
        except OSError:
            return False
        caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
        if caught & wanted == wanted:
            return True
        time.sleep(0.005)
    return False


def descendants(process: subprocess.Popen) -> list[psutil.Process]:
    try:
        return psutil.Process(process.pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@dataclass
class Ended:
    returncode: int
    stdout: str
    stderr: str
    left_behind: list[str]


def finish(process: subprocess.Popen, seen: list[psutil.Process]) -> Ended:
    """Wait for the process and its pipes (a child holding them would make this time out), then check that
    none of ``seen`` and nothing of its process group is left (a grace of seconds for the kernel's reaping)."""
    try:
        out, err = process.communicate(timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        for child in seen:
            child.kill()
        raise AssertionError("the run or a child holding its pipes did not end") from None
    deadline = time.monotonic() + 30.0
    left: list[str] = []
    while time.monotonic() < deadline:
        left = [_describe(p) for p in seen if _alive(p)] + _group_members(process.pid)
        if not left:
            break
        time.sleep(0.1)
    return Ended(process.returncode, out, err, left)


def _alive(p: psutil.Process) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _describe(p: psutil.Process) -> str:
    try:
        return f"{p.pid} {' '.join(p.cmdline())[:120]}"
    except psutil.Error:
        return str(p.pid)


def _group_members(pgid: int) -> list[str]:
    members = []
    for p in psutil.process_iter():
        try:
            if os.getpgid(p.pid) == pgid and p.status() != psutil.STATUS_ZOMBIE:
                members.append(_describe(p))
        except (ProcessLookupError, psutil.Error):
            continue
    return members


def run_folders(out: Path) -> list[Path]:
    return sorted(out.iterdir()) if out.exists() else []


def metrics_of(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def rrd_verifies(path: Path) -> bool:
    rerun = Path(sys.executable).parent / "rerun"
    done = subprocess.run(
        [str(rerun if rerun.exists() else "rerun"), "rrd", "verify", str(path)], capture_output=True, text=True
    )
    return done.returncode == 0
