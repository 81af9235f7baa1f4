"""Faults and bad input as a user meets them: the CLI's exit status and message, and the files left behind.

Each test names the item of the reliability issue it covers. The runs are a tiny version of the short
scenario (a few hundred commissioning samples, minutes of operations), so the whole file stays fast.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from cosim.cli import EXIT_BAD_INPUT, EXIT_STATION_LOST, main
from cosim.config import dumps_toml, load_scenario

ROOT = Path(__file__).resolve().parent.parent
SHORT = Path(__file__).parent / "data" / "short-250km.toml"


def _tiny(tmp_path: Path, name: str = "tiny", **changes) -> Path:
    """The short scenario, cut down, with dotted-key changes; written as a TOML file."""
    base = {
        "scenario.name": name,
        "commissioning.samples": 400,
        "commissioning.warmup_samples": 30,
        "scenario.duration_h": 0.75,
        "orbit.approach_h": 0.5,
    }
    sc = load_scenario(SHORT).replace({**base, **changes})
    path = tmp_path / f"{name}.toml"
    path.write_text(sc.to_toml(), encoding="utf-8")
    return path


def _run(*args) -> int:
    return main(["run", *map(str, args), "--quiet"])


def _folders(out: Path) -> dict[str, Path]:
    return {p.name: p for p in out.iterdir()} if out.exists() else {}


# --- 1, 3, 4: the run folder ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../x", "/tmp/abs", "a" * 300, "has space", ".hidden", "nul\u0000byte"])
def test_unsafe_scenario_names_are_refused(tmp_path, capsys, name):
    path = tmp_path / "bad.toml"
    path.write_text(SHORT.read_text().replace('name = "short-250km"', f"name = {json.dumps(name)}"))
    assert _run(path, "--out", tmp_path / "out") == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "scenario.name" in err and str(path.resolve()) in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_failed_run_leaves_the_previous_result_intact(tmp_path, truth_fmu3):
    import cosim
    from cosim.runner import ProgressInfo

    scenario = _tiny(tmp_path)
    out = tmp_path / "out"
    first = cosim.run(scenario, mode="fixed", plant=truth_fmu3, out_dir=out, progress=False)
    before = {p.name: p.read_bytes() for p in first.metrics_path.parent.iterdir()}

    def stop(info: ProgressInfo) -> None:
        if info.step == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        cosim.run(scenario, mode="fixed", plant=truth_fmu3, out_dir=out, progress=False, callback=stop)
    after = {p.name: p.read_bytes() for p in first.metrics_path.parent.iterdir()}
    assert after == before, "the complete result was touched by a failed rerun"
    incomplete = first.metrics_path.parent.with_name(first.metrics_path.parent.name + ".incomplete")
    assert json.loads((incomplete / "metrics.json").read_text())["run"]["complete"] is False
    assert not [p for p in out.iterdir() if ".partial-" in p.name]


def test_runs_of_different_length_never_share_a_folder(tmp_path, truth_fmu3):
    import cosim

    scenario = _tiny(tmp_path)
    out = tmp_path / "out"
    short = cosim.run(scenario, mode="fixed", plant=truth_fmu3, out_dir=out, progress=False, duration_h=0.6)
    longer = cosim.run(scenario, mode="fixed", plant=truth_fmu3, out_dir=out, progress=False, duration_h=0.75)
    assert short.metrics_path.parent != longer.metrics_path.parent
    for result in (short, longer):  # each folder's files belong together
        doc = json.loads(result.metrics_path.read_text())
        effective = load_scenario(result.metrics_path.parent / "scenario.toml")
        assert doc["run"]["duration_h"] == effective.scenario.duration_h == result.scenario.scenario.duration_h


# --- 2, 6: signals -------------------------------------------------------------------------------------
def _start_cli(tmp_path: Path, scenario: Path, out: Path) -> subprocess.Popen:
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"), PYTHONUNBUFFERED="1")
    (tmp_path / "tmp").mkdir(exist_ok=True)
    return subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "run", str(scenario), "--out", str(out)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_operations(process: subprocess.Popen, mode: str = "fixed") -> None:
    assert process.stderr is not None
    for line in process.stderr:
        if line.split("]", 1)[-1].strip().startswith(mode):
            return
    pytest.fail("the run ended before its operations phase")


def _rrd_verifies(path: Path) -> bool:
    rerun = Path(sys.executable).parent / "rerun"
    done = subprocess.run(
        [str(rerun if rerun.exists() else "rerun"), "rrd", "verify", str(path)], capture_output=True, text=True
    )
    return done.returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_end_a_run_like_ctrl_c(tmp_path, truth_fmu3, signum):
    scenario = _tiny(tmp_path, **{"scenario.duration_h": 400.0})  # still flying when the signal comes
    out = tmp_path / "out"
    process = _start_cli(tmp_path, scenario, out)
    _wait_for_operations(process)
    assert process.poll() is None, "the run ended before the signal: make it longer"
    process.send_signal(signum)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, err
    (incomplete,) = [p for p in out.iterdir() if p.name.endswith(".incomplete")]
    doc = json.loads((incomplete / "metrics.json").read_text())
    assert doc["run"]["complete"] is False and doc["fixed"]["complete"] is False
    assert _rrd_verifies(incomplete / "recording.rrd")
    assert not list((tmp_path / "tmp").glob("fmuplant-*")), "the FMU's temporary folder was left behind"


@pytest.mark.slow
def test_sigkill_loses_at_most_the_last_seconds(tmp_path, truth_fmu3):
    from rerun.chunk import RrdReader

    from cosim.outputs.output import salvage_abandoned

    # Long enough to still be flying 4 s into the operations (40 h took under 4 s once the loop got faster);
    # the run is killed then, so the length costs nothing.
    scenario = _tiny(tmp_path, **{"scenario.duration_h": 400.0})
    out = tmp_path / "out"
    process = _start_cli(tmp_path, scenario, out)
    _wait_for_operations(process)
    time.sleep(4.0)
    assert process.poll() is None, "the run ended before it could be killed: make it longer"
    process.kill()
    process.communicate(timeout=60)  # the mode processes end with their parent (PR_SET_PDEATHSIG)
    assert not [p for p in out.iterdir() if not p.name.startswith(".")], "a killed run must not look complete"
    # The next run in the same --out salvages the killed one: NAME.incomplete, a recording that verifies.
    (salvaged,) = salvage_abandoned(out)
    assert salvaged.name.endswith(".incomplete")
    assert json.loads((salvaged / "metrics.json").read_text())["run"]["complete"] is False
    assert _rrd_verifies(salvaged / "recording.rrd")
    entity = "/metrics/position_error/norm/fixed"
    steps = [
        s
        for chunk in RrdReader(salvaged / "recording.rrd").stream().filter(content=entity, is_static=False).to_chunks()
        for s in chunk.to_record_batch().column("step").to_pylist()
    ]
    # The recorder writes at least every 2 s of wall time: after 4 s of operations, steps are on disk.
    assert len(steps) > 10


@pytest.mark.slow
def test_fault_injection_never_loses_a_completed_result(tmp_path, truth_fmu3):
    """Runs into one --out, stopped with SIGTERM or SIGKILL at random points: every completed result
    survives byte for byte, and every stopped run ends as NAME.incomplete that verifies and says so."""
    import random

    from cosim.outputs.output import salvage_abandoned

    rng = random.Random(20261216)
    out = tmp_path / "out"
    scenario = _tiny(tmp_path, **{"scenario.duration_h": 20.0})
    assert _run(scenario, "--mode", "fixed", "--plant", truth_fmu3, "--out", out) == 0
    (done,) = [p for p in out.iterdir() if not p.name.startswith(".")]
    kept = {p.name: p.read_bytes() for p in done.iterdir()}
    for signum in (signal.SIGTERM, signal.SIGKILL, signal.SIGTERM):
        process = _start_cli(tmp_path, scenario, out)
        _wait_for_operations(process)
        time.sleep(rng.uniform(0.2, 2.0))
        process.send_signal(signum)
        process.communicate(timeout=120)
        salvage_abandoned(out)
        assert {p.name: p.read_bytes() for p in done.iterdir()} == kept
        incomplete = [p for p in out.iterdir() if p.name.endswith(".incomplete")]
        assert len(incomplete) == 1 and not [p for p in out.iterdir() if ".partial-" in p.name]
        assert json.loads((incomplete[0] / "metrics.json").read_text())["run"]["complete"] is False
        assert _rrd_verifies(incomplete[0] / "recording.rrd")


# --- 7-9, 16: scenario input ---------------------------------------------------------------------------
def test_a_gnss_gap_at_the_start_of_operations_does_not_break_commissioning(tmp_path, truth_fmu3):
    import cosim

    scenario = _tiny(tmp_path, **{"sensor.gaps_h": [[0.0, 0.1]]})
    result = cosim.run(scenario, mode="fixed", plant=truth_fmu3, out_dir=tmp_path / "out", progress=False, record=False)
    assert result.commissioning is not None and result.commissioning.dataset_size == 400
    assert result.metrics["fixed"].complete


@pytest.mark.parametrize(
    "changes, key",
    [
        ({"sensor.dropout_probability": 1.0}, "sensor.dropout_probability"),
        ({"orbit.altitude_km": 1200.0}, "orbit.altitude_km"),
        ({"orbit.altitude_km": 250000.0}, "orbit.altitude_km"),
        ({"spacecraft.isp_s": 0.001}, "spacecraft.isp_s"),
        ({"spacecraft.max_thrust_n": 1e-9}, "spacecraft.max_thrust_n"),
        ({"orbit.initial_velocity_offset_rtn_m_s": [0.0, 4000.0, 0.0]}, "orbit.initial_velocity_offset_rtn_m_s"),
        ({"commissioning.samples": 10**9}, "commissioning.samples"),
        ({"space_weather": [{"start_h": 0.0, "end_h": 1.0, "density_scale": 10.0}]}, "spacecraft.max_thrust_n"),
    ],
)
def test_impossible_scenarios_are_refused_naming_the_key(tmp_path, capsys, changes, key):
    # Written into the file itself, as a user would (replace() would refuse it before there is a file).
    doc = load_scenario(SHORT).to_dict()
    for dotted, value in changes.items():
        table, _, name = dotted.partition(".")
        if name:
            doc[table][name] = value
        else:
            doc[table] = value
    path = tmp_path / "bad.toml"
    path.write_text(dumps_toml(doc))
    assert _run(path, "--out", tmp_path / "out") == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert key in err and str(path.resolve()) in err
    assert "Traceback" not in err


def test_all_problems_come_in_one_round(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    text = SHORT.read_text().replace("mass_kg = 100.0", "mass_kg = -1.0")
    text = text.replace("altitude_km = 250.0", "altitude_km = 1500.0")
    path.write_text(text)
    assert _run(path) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "spacecraft.mass_kg" in err and "orbit.altitude_km" in err


@pytest.mark.parametrize("content", [b"\x00\xff\xfe binary \x89PNG", b"", b"# only a comment\n"])
def test_binary_or_empty_scenario_files_are_refused(tmp_path, capsys, content):
    path = tmp_path / "odd.toml"
    path.write_bytes(content)
    assert _run(path) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(path.resolve()) in err and "Traceback" not in err


@pytest.mark.slow
def test_a_run_that_loses_station_says_so_and_exits_3(tmp_path, capsys, truth_fmu3):
    # One SQP iteration per step cannot hold the 250 km orbit: every step falls back.
    scenario = _tiny(
        tmp_path, **{"control.max_iterations": 1, "orbit.max_error_after_approach_m": 5.0, "scenario.duration_h": 1.0}
    )
    assert _run(scenario, "--mode", "fixed", "--plant", truth_fmu3, "--out", tmp_path / "out") == EXIT_STATION_LOST
    out = capsys.readouterr().out
    assert "STATION LOST (fixed)" in out
    (folder,) = (tmp_path / "out").iterdir()
    doc = json.loads((folder / "metrics.json").read_text())
    assert (
        doc["fixed"]["station_kept"] is False
        and "orbit.max_error_after_approach_m" in doc["fixed"]["station_kept_reason"]
    )
    assert doc["fixed"]["fallback_fraction"] > 0.5


def test_metrics_json_is_strict_json(tmp_path, truth_fmu3):
    import cosim

    result = cosim.run(
        _tiny(tmp_path), mode="fixed", plant=truth_fmu3, out_dir=tmp_path / "out", progress=False, record=False
    )

    def refuse(token: str):
        raise ValueError(f"bare {token} in metrics.json")

    doc = json.loads(result.metrics_path.read_text(), parse_constant=refuse)
    assert doc["fixed"]["model_discovery_time_s"] is not None


# --- 10-12, 15: FMUs and the output folder ---------------------------------------------------------------
def _edited_fmu(source: Path, target: Path, edit) -> Path:
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = edit(item.filename, zin.read(item.filename))
            if data is not None:
                zout.writestr(item, data)
    return target


def _xml(replace_from: str, replace_to: str):
    def edit(name: str, data: bytes):
        if name == "modelDescription.xml":
            text = data.decode()
            assert replace_from in text
            return text.replace(replace_from, replace_to).encode()
        return data

    return edit


@pytest.mark.parametrize(
    "kind, expected",
    [
        ("not-a-zip", "not an FMU"),
        ("truncated-binary", "crashed a test process"),
        ("missing-binary", "did not instantiate"),
        ("wrong-identifier", "did not instantiate"),
        ("wrong-token", "did not instantiate"),
        ("fmi-1", "modelDescription.xml"),
    ],
)
def test_broken_plant_fmus_are_refused_before_the_run(tmp_path, capsys, truth_fmu3, kind, expected):
    bad = tmp_path / f"{kind}.fmu"
    if kind == "not-a-zip":
        bad.write_bytes(b"this is not an FMU")
    elif kind in ("truncated-binary", "missing-binary"):

        def edit(name: str, data: bytes):
            if name.endswith(".so"):
                return data[: len(data) // 3] if kind == "truncated-binary" else None
            return data

        _edited_fmu(truth_fmu3, bad, edit)
    elif kind == "wrong-identifier":
        _edited_fmu(truth_fmu3, bad, _xml('modelIdentifier="OrbitTruth"', 'modelIdentifier="Elsewhere"'))
    elif kind == "wrong-token":
        import re

        md = zipfile.ZipFile(truth_fmu3).read("modelDescription.xml").decode()
        token = re.search(r'instantiationToken="([^"]+)"', md).group(1)
        _edited_fmu(truth_fmu3, bad, _xml(token, "{00000000-0000-0000-0000-000000000000}"))
    else:
        _edited_fmu(truth_fmu3, bad, _xml('fmiVersion="3.0"', 'fmiVersion="1.0"'))
    out = tmp_path / "out"
    assert _run(_tiny(tmp_path), "--plant", bad, "--out", out) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert expected in err and str(bad.resolve()) in err
    assert "Traceback" not in err and "fmuplant-" not in err
    assert not out.exists()


def test_an_fmu_without_density_scale_or_isp_runs_and_one_without_r0_is_refused(tmp_path, capsys, truth_fmu3):
    import re

    import cosim

    def without(variable: str):
        def edit(name: str, data: bytes):
            if name != "modelDescription.xml":
                return data
            text = data.decode()
            match = re.search(
                rf'<Float64 name="{variable}"[^>]*?valueReference="(\d+)"[^>]*?(/>|>.*?</Float64>)', text, flags=re.S
            )
            text = text.replace(match.group(0), "")
            return re.sub(rf'<(Output|InitialUnknown)[^>]*valueReference="{match.group(1)}"[^>]*/>', "", text).encode()

        return edit

    plain = _edited_fmu(truth_fmu3, tmp_path / "plain.fmu", without("density_scale"))
    plain = _edited_fmu(plain, tmp_path / "plainer.fmu", without("isp"))
    result = cosim.run(
        _tiny(tmp_path), mode="fixed", plant=plain, out_dir=tmp_path / "out", progress=False, record=False
    )
    assert result.metrics["fixed"].complete
    no_r0 = _edited_fmu(truth_fmu3, tmp_path / "no-r0.fmu", without("r0"))
    assert _run(_tiny(tmp_path), "--plant", no_r0, "--out", tmp_path / "out2") == EXIT_BAD_INPUT
    assert "r0" in capsys.readouterr().err


def test_an_unusable_out_directory_is_a_clear_error(tmp_path, capsys, truth_fmu3):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for out in (a_file, a_file / "below"):
        assert _run(_tiny(tmp_path), "--plant", truth_fmu3, "--out", out) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert "--out" in err and "Traceback" not in err


def test_the_built_fmu_is_readable_by_everyone(truth_fmu3):
    for path in (truth_fmu3, truth_fmu3.with_name(truth_fmu3.name + ".sha256")):
        assert stat.S_IMODE(path.stat().st_mode) & 0o044 == 0o044, oct(path.stat().st_mode)


def test_the_exit_status_table_in_the_docs_matches_the_cli():
    from cosim import cli

    outputs = (ROOT / "docs" / "outputs.md").read_text()  # moved from the README, which links to it
    table = outputs[outputs.index("## Exit statuses and failures") :]
    for status in (0, cli.EXIT_BAD_INPUT, cli.EXIT_STATION_LOST, cli.EXIT_INTERRUPTED, 143, 129):
        assert f"| {status} |" in table, status


def test_no_temporary_plant_folders_are_left(tmp_path, truth_fmu3, monkeypatch):
    import tempfile

    import cosim

    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    cosim.run(_tiny(tmp_path), mode="both", plant=truth_fmu3, out_dir=tmp_path / "out", progress=False, record=False)
    assert not list(temp.glob("fmuplant-*"))
    shutil.rmtree(temp)


# --- 13, 14: the compile cache ---------------------------------------------------------------------------
def _tiny_function():
    import casadi as ca

    x = ca.SX.sym("x", 2)
    return ca.Function("cache_probe", [x], [ca.sin(x) * 2.0])


@pytest.mark.parametrize("damage", ["empty", "garbage", "truncated"])
def test_a_damaged_cache_entry_is_compiled_again(tmp_path, damage):
    from controllers.kernel.compile_cache import compile_cached

    cache = tmp_path / "cache"
    first = compile_cached([_tiny_function()], cache, prefix="probe")
    assert first is not None and not first.cache_hit
    data = first.library_path.read_bytes()
    # Damaged as a crash or a full disk leaves it: a new file under the entry's name (this process has the
    # old one mapped, and writing into a mapped library would crash it, which is not the case tested).
    damaged = tmp_path / "damaged.so"
    damaged.write_bytes({"empty": b"", "garbage": b"\x7fELF garbage" * 50, "truncated": data[: len(data) // 2]}[damage])
    os.replace(damaged, first.library_path)
    again = compile_cached([_tiny_function()], cache, prefix="probe")
    assert again is not None and not again.cache_hit, "a damaged library was taken for a hit"
    assert float(again.functions["cache_probe"]([0.5, 0.0])[0]) == pytest.approx(2.0 * 0.479425538604203)
    assert compile_cached([_tiny_function()], cache, prefix="probe").cache_hit  # and it is a hit from then on


def test_a_cache_others_can_write_or_own_is_refused(tmp_path, capsys, truth_fmu3, monkeypatch):
    from controllers.kernel.compile_cache import CompileCacheError, compile_cached

    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    with pytest.raises(CompileCacheError, match="group or others can write"):
        compile_cached([_tiny_function()], shared, prefix="probe")
    monkeypatch.setenv("ORBIT_COSIM_CACHE", str(shared))
    assert _run(_tiny(tmp_path), "--plant", truth_fmu3, "--out", tmp_path / "out") == EXIT_BAD_INPUT
    assert "refusing the compile cache" in capsys.readouterr().err
    if os.getuid() == 0:  # as root, a directory of another user's can be made to check the owner
        mine = tmp_path / "theirs"
        mine.mkdir(mode=0o700)
        os.chown(mine, 65534, 65534)
        with pytest.raises(CompileCacheError, match="owned by uid 65534"):
            compile_cached([_tiny_function()], mine, prefix="probe")


# --- 5: a full disk ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_full_disk_still_gives_the_metrics_and_a_clear_message(tmp_path, capsys, truth_fmu3, monkeypatch):
    """Rerun's file sink fails with "No space left on device" while the run goes on: the run stops with exit
    2 and a message naming the problem, and the metrics of what was flown are written."""
    import rerun as rr

    def full(self, *args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rr.RecordingStream, "flush", full)
    out = tmp_path / "out"
    # Long enough for the recorder's periodic (2 s) flush to hit the full disk during the run, not at its end.
    scenario = _tiny(tmp_path, **{"scenario.duration_h": 30.0})
    assert _run(scenario, "--mode", "fixed", "--plant", truth_fmu3, "--out", out) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "No space left on device" in err and "Traceback" not in err
    (incomplete,) = [p for p in out.iterdir() if p.name.endswith(".incomplete")]
    doc = json.loads((incomplete / "metrics.json").read_text())
    assert doc["run"]["complete"] is False and "No space left" in doc["run"]["error"]


@pytest.mark.slow
def test_a_long_gnss_outage_that_loses_station_is_reported(tmp_path, capsys, truth_fmu3):
    # Six hours without fixes after the approach: the filter coasts on its force model and the NMPC follows
    # it; the drag it does not know carries the truth kilometres away. Exit 3, not a quiet success.
    scenario = _tiny(tmp_path, **{"scenario.duration_h": 7.0, "sensor.gaps_h": [[0.75, 6.75]]})
    assert _run(scenario, "--mode", "fixed", "--plant", truth_fmu3, "--out", tmp_path / "out") == EXIT_STATION_LOST
    assert "STATION LOST (fixed)" in capsys.readouterr().out


def test_an_interruption_while_the_fmu_unpacks_leaves_no_copy(tmp_path, truth_fmu3, monkeypatch):
    """Ctrl-C or a terminating signal (raised as an exception, cosim.master.signals) can arrive while fmpy unpacks the
    archive into the plant's temporary folder: the folder goes with it."""
    import tempfile

    import fmpy

    from cosim.world.plant import FmuPlant

    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))

    def interrupted(filename, unzipdir=None, **kwargs):
        Path(unzipdir, "modelDescription.xml").write_text("half unpacked")
        raise KeyboardInterrupt

    monkeypatch.setattr(fmpy, "extract", interrupted)
    with pytest.raises(KeyboardInterrupt) as info:
        FmuPlant(truth_fmu3)
    # While the exception propagates (held here, as by the runner that writes the partial metrics), its
    # traceback keeps the half-made plant alive: no finaliser may be what removes the folder.
    assert info.traceback and not list(temp.glob("fmuplant-*"))


def test_a_killed_mode_process_leaves_no_temporary_folder(tmp_path, monkeypatch):
    """A mode's process killed outright (SIGKILL: no finaliser, no context manager runs) still leaves nothing in
    the temporary directory: its files live under the parent's folder for the modes, which the parent removes."""
    import multiprocessing
    import tempfile

    from cosim.master import workers

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork here: the modes fly in one process")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def killed(mode, listener):
        Path(tempfile.mkdtemp(prefix="fmuplant-"), "binary").write_text("unpacked")
        os.kill(os.getpid(), signal.SIGKILL)

    with pytest.raises(RuntimeError, match="ended without a result"):
        workers.run_modes(["fixed"], killed, [], parallel=True, on_done=lambda mode, outcome: None)
    assert list(tmp_path.iterdir()) == []
