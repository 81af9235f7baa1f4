"""Full disks (issue 29, item 2): exit 2 with "no space left on ... (needed about N MB)", no hidden partial
folder, earlier results untouched, and a run that clearly does not fit refused before it starts.

ENOSPC is injected where the files are written (the unit tests), and provoked for real on a small tmpfs
where this user may mount one (root); elsewhere those tests skip and say why.
"""

from __future__ import annotations

import errno
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import EXIT_BAD_INPUT, main
from cosim.outputs.output import NoSpaceError, RunFolder, estimate_run_bytes, is_disk_full
from tests.cli_process import finish, metrics_of, run_folders, start, tiny_scenario


def _run(*args) -> int:
    return main(["run", *map(str, args), "--quiet"])


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def _full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def _assert_refused_for_space(err: str, out: Path, earlier: dict[str, bytes] | None = None, earlier_dir=None):
    assert "no space left on" in err and "needed about" in err and " MB" in err, err
    assert "Traceback" not in err
    assert not [p for p in run_folders(out) if p.name.startswith(".")], "a hidden partial folder was left"
    if earlier is not None:
        assert _snapshot(earlier_dir) == earlier, "an earlier result was touched"


# --- the estimate ----------------------------------------------------------------------------------------
def test_a_run_that_clearly_does_not_fit_is_refused_before_anything_is_built(tmp_path, capsys, monkeypatch):
    import cosim.outputs.output

    monkeypatch.setattr(cosim.outputs.output, "free_bytes", lambda path: 80_000)
    built = []
    monkeypatch.setattr("fmu.build.build_fmu", lambda *a, **k: built.append(1))
    out = tmp_path / "out"
    assert _run(tiny_scenario(tmp_path), "--out", out) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "the run was not started" in err and "0.1 MB free" in err
    _assert_refused_for_space(err, out)
    assert not built and not out.exists()


@pytest.mark.slow
def test_the_size_estimate_covers_what_a_run_writes(tmp_path, truth_fmu3):
    """The estimate is an upper bound of what a run writes, and not a meaningless one (within 3x)."""
    import cosim

    for mode, n_modes, hours in (("fixed", 1, 1.0), ("both", 2, 3.0)):
        scenario = tiny_scenario(tmp_path, **{"scenario.duration_h": hours})
        result = cosim.run(scenario, mode=mode, plant=truth_fmu3, out_dir=tmp_path / mode, progress=False)
        written = sum(p.stat().st_size for p in result.metrics_path.parent.iterdir())
        estimate = estimate_run_bytes(round(hours * 60), n_modes, record=True, report=True)
        assert written <= estimate <= 3 * written, (mode, written, estimate)


# --- ENOSPC where the files are written ------------------------------------------------------------------
@pytest.fixture(scope="module")
def earlier_result(tmp_path_factory, truth_fmu3):
    """A complete result (seed 1) that a full disk must leave untouched: each test copies it into its --out."""
    tmp = tmp_path_factory.mktemp("earlier")
    assert _run(tiny_scenario(tmp), "--mode", "fixed", "--plant", truth_fmu3, "--out", tmp / "out", "--seed", 1) == 0
    (folder,) = run_folders(tmp / "out")
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("where", ["scenario.toml", "metrics.json", "series.npz", "report"])
def test_enospc_while_writing_is_exit_2_and_keeps_nothing_hidden(
    tmp_path, capsys, monkeypatch, truth_fmu3, earlier_result, where
):
    out = tmp_path / "out"
    scenario = tiny_scenario(tmp_path)
    earlier_dir = out / earlier_result.name
    shutil.copytree(earlier_result, earlier_dir)
    earlier = _snapshot(earlier_dir)
    if where == "series.npz":
        monkeypatch.setattr(np, "savez", _full)
    elif where == "report":
        from matplotlib.figure import Figure

        monkeypatch.setattr(Figure, "savefig", _full)  # in the forked figure processes too
    else:
        original = Path.write_text

        def write_text(self, *args, **kwargs):
            if self.name == where and ".partial-" in str(self):
                _full()
            return original(self, *args, **kwargs)

        monkeypatch.setattr(Path, "write_text", write_text)
    capsys.readouterr()
    assert _run(scenario, "--mode", "fixed", "--plant", truth_fmu3, "--out", out, "--seed", 2) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    _assert_refused_for_space(err, out, earlier, earlier_dir)
    kept = [p for p in run_folders(out) if p != earlier_dir]
    if where in ("scenario.toml", "metrics.json"):
        assert kept == [], kept  # nothing fits, not even metrics.json: nothing is kept
    else:
        (incomplete,) = kept  # only the small metrics.json is kept; what filled the disk is removed
        assert incomplete.name.endswith(".incomplete") and sorted(p.name for p in incomplete.iterdir()) == [
            "metrics.json"
        ]
        doc = metrics_of(incomplete)
        assert doc["run"]["complete"] is False and doc["fixed"]["complete"] is True  # computed, not saved


def test_what_counts_as_a_full_disk(tmp_path):
    assert is_disk_full(OSError(errno.ENOSPC, "No space left on device"))
    assert is_disk_full(OSError(errno.EDQUOT, "Disk quota exceeded"))
    wrapped = RuntimeError("cannot write the recording")
    wrapped.__cause__ = RuntimeError("Failed to write: No space left on device (os error 28)")
    assert is_disk_full(wrapped)
    assert not is_disk_full(OSError(errno.EACCES, "Permission denied"), tmp_path)
    # Rerun's writer thread says only that it stopped: a full disk when the filesystem is (nearly) full.
    rerun = RuntimeError("File-writer thread shut down prematurely")
    assert not is_disk_full(rerun, tmp_path)
    assert str(NoSpaceError(tmp_path, 12.3e6, 0)) == f"no space left on {tmp_path} (needed about 12 MB, 0.0 MB free)"


def test_a_full_disk_removes_what_filled_it_and_keeps_metrics_json(tmp_path):
    folder = RunFolder(tmp_path, "run-a")
    (folder.path / "recording.rrd").write_bytes(b"x" * 10_000)
    (folder.path / "series.npz").write_bytes(b"x" * 10_000)
    kept = folder.discard_for_space(lambda path: (path / "metrics.json").write_text("{}"))
    assert kept == tmp_path / "run-a.incomplete" and [p.name for p in kept.iterdir()] == ["metrics.json"]
    other = RunFolder(tmp_path, "run-b")
    (other.path / "recording.rrd").write_bytes(b"x")
    assert other.discard_for_space(_full) is None  # no room even for metrics.json: nothing is kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run-a.incomplete"]


# --- a real small disk (tmpfs) -------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    """Mount a tmpfs of the asked size; skip where this user may not mount one."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        target = tmp_path / f"disk-{size}"
        target.mkdir()
        if shutil.which("mount") is None:
            pytest.skip("no mount command here: the full-disk cases are covered by the injected ENOSPC above")
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(target)],
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            pytest.skip(
                f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode}; it needs root or "
                "CAP_SYS_ADMIN): the full-disk cases are covered by the injected ENOSPC above"
            )
        mounted.append(target)
        return target

    yield mount
    for target in mounted:
        subprocess.run(["umount", "-l", str(target)], capture_output=True)


def test_a_64_kib_disk_is_refused_at_once(tmp_path, capsys, small_disk):
    disk = small_disk("64k")
    out = disk / "out"
    assert _run(tiny_scenario(tmp_path), "--out", out) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "the run was not started" in err
    _assert_refused_for_space(err, out)
    assert not out.exists()


@pytest.mark.slow
def test_a_disk_that_fills_during_the_run_gives_exit_2_and_is_left_with_room(tmp_path, truth_fmu3, small_disk):
    """Another process fills the disk once the run has started: exit 2 with the message, no hidden folder,
    the earlier result byte for byte, and the disk not left full by the run (only its metrics.json)."""
    disk = small_disk("16m")
    out = disk / "out"
    scenario = tiny_scenario(tmp_path)
    first = start(["run", str(scenario), "--mode", "fixed", "--out", str(out), "--quiet", "--seed", "1"], tmp_path)
    assert finish(first, []).returncode == 0
    (earlier_dir,) = run_folders(out)
    earlier = _snapshot(earlier_dir)

    filler = disk / "filler"
    second = start(["run", str(scenario), "--mode", "fixed", "--out", str(out), "--quiet", "--seed", "2"], tmp_path)

    def fill_once_started() -> None:
        while second.poll() is None and not list(out.glob(".*.partial-*/scenario.toml")):
            time.sleep(0.005)
        try:
            with filler.open("wb") as f:
                while True:
                    f.write(b"\0" * 65536)
        except OSError:
            pass

    thread = threading.Thread(target=fill_once_started)
    thread.start()
    ended = finish(second, [])
    thread.join()
    assert ended.returncode == EXIT_BAD_INPUT, ended.stderr
    _assert_refused_for_space(ended.stderr, out, earlier, earlier_dir)
    filler.unlink()
    used = sum(p.stat().st_size for p in disk.rglob("*") if p.is_file()) - sum(len(v) for v in earlier.values())
    assert used < 100_000, f"the stopped run left {used} bytes on the disk"
