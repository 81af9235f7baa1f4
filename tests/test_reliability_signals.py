"""Signals over a run's whole life (issue 29, item 1): from main's first line to the last byte written.

Every try is a short run of the CLI in a process group of its own, stopped by one signal. It must end in
128 + N with ``NAME.incomplete`` holding partial metrics (or with nothing written, when the signal came before
the run had a folder), or in 0 with a complete result; never with a result left only in a hidden folder, a
traceback, or a process (mode, report figure, compiler) left behind or holding the caller's pipes.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import pytest

from cosim.master import signals
from tests.cli_process import (
    descendants,
    finish,
    metrics_of,
    rrd_verifies,
    run_folders,
    start,
    tiny_scenario,
    wait_for_handlers,
)

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc (Linux)")
MAX_TRIES = 120  # a hang guard: the sweep ends with the first try that finishes before its signal


def _check_try(out: Path, ended, signum: int) -> str:
    """The outcome of one try ("nothing", "incomplete", "complete"), after checking what it left."""
    assert ended.left_behind == [], f"processes left behind: {ended.left_behind}"
    assert "Traceback" not in ended.stderr, ended.stderr
    assert ended.returncode in (0, 128 + signum), ended.stderr
    folders = run_folders(out)
    assert not [p for p in folders if p.name.startswith(".")], f"a result left in a hidden folder: {folders}"
    assert len(folders) <= 1, folders
    if ended.returncode == 0:
        (folder,) = folders
        assert not folder.name.endswith(".incomplete")
        doc = metrics_of(folder)
        assert doc["run"]["complete"] is True and all(doc[m]["complete"] for m in ("adaptive", "fixed"))
        assert (folder / "series.npz").is_file() and rrd_verifies(folder / "recording.rrd")
        return "complete"
    if not folders:
        assert "Nothing had been written yet" in ended.stderr, ended.stderr
        return "nothing"
    (folder,) = folders
    assert folder.name.endswith(".incomplete"), folder
    assert metrics_of(folder)["run"]["complete"] is False and "partial metrics:" in ended.stderr
    if (folder / "recording.rrd").exists():
        assert rrd_verifies(folder / "recording.rrd")
    return "incomplete"


@pytest.mark.slow
@pytest.mark.parametrize("signum, first_s", [(signal.SIGTERM, 1.0), (signal.SIGHUP, 1.5)], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_at_any_second_of_a_run_loses_nothing_and_leaves_no_process(tmp_path, truth_fmu3, signum, first_s):
    """The acceptance sweep: one try per second of the run's life (SIGHUP half a second later than SIGTERM),
    until a try finishes before its signal comes."""
    scenario = tiny_scenario(tmp_path)
    outcomes: list[tuple[float, str]] = []
    for k in range(MAX_TRIES):
        delay = first_s + k
        out = tmp_path / f"try-{k}"
        process = start(["run", str(scenario), "--out", str(out), "--quiet"], tmp_path)
        assert wait_for_handlers(process), "the CLI ended before it handled signals"
        time.sleep(delay)
        seen = descendants(process)
        process.send_signal(signum)
        ended = finish(process, seen)
        outcomes.append((delay, _check_try(out, ended, signum)))
        assert not [p for p in (tmp_path / "tmp").iterdir()], "temporary files were left"
        if outcomes[-1][1] == "complete":
            break
        shutil.rmtree(out, ignore_errors=True)
    else:
        pytest.fail(f"no try finished within {MAX_TRIES} s: {outcomes}")
    print(f"{signal.Signals(signum).name} tries (delay s, outcome): {outcomes}")
    kinds = [kind for _, kind in outcomes]
    assert "incomplete" in kinds, f"no try stopped the run in its middle: {outcomes}"


@pytest.mark.slow
def test_sigterm_while_the_fmu_builds_ends_the_whole_build(tmp_path):
    """The FMU build (cmake, make, the compilers) in its own process group, ended whole: nothing keeps
    compiling, no archive or staging folder is left, exit 143."""
    build = tmp_path / "build"
    code = (
        "import sys; from pathlib import Path; import fmu.build as b; "
        f"b.DEFAULT_BUILD_DIR = Path({str(build)!r}); from cosim.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    scenario = tiny_scenario(tmp_path)
    process = start(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"], tmp_path, python_code=code)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and process.poll() is None and not list(build.glob("fmi3/.build-*/cmake/*")):
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before its FMU build"
    time.sleep(0.3)  # into cmake's configure or the compile
    seen = descendants(process)
    assert seen, "no build process was running"
    process.send_signal(signal.SIGTERM)
    ended = finish(process, seen)
    assert ended.returncode == 143 and ended.left_behind == [], (ended.stderr, ended.left_behind)
    assert "Traceback" not in ended.stderr and "Nothing had been written yet" in ended.stderr
    assert not list(build.glob("fmi3/*.fmu")) and not list(build.glob("fmi3/.build-*"))
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


@pytest.mark.slow
def test_sigterm_while_the_nmpc_compiles_ends_the_compiler(tmp_path, truth_fmu3):
    """A fresh compile cache: the signal comes while gcc (and its cc1) compile; they end with the run, and
    the cache keeps no half-made entry (a later run compiles again)."""
    cache = tmp_path / "cache"
    scenario = tiny_scenario(tmp_path)
    out = tmp_path / "out"
    process = start(["run", str(scenario), "--out", str(out), "--quiet"], tmp_path, ORBIT_COSIM_CACHE=str(cache))
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and process.poll() is None and not list(cache.glob("*/*-build-*/*.c")):
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before compiling"
    time.sleep(0.2)
    seen = descendants(process)
    assert any("gcc" in p.name() or "cc" in p.name() for p in seen), [p.name() for p in seen]
    process.send_signal(signal.SIGTERM)
    ended = finish(process, seen)
    assert ended.returncode == 143 and ended.left_behind == [], (ended.stderr, ended.left_behind)
    assert "Traceback" not in ended.stderr
    assert not list(cache.glob("*/*-build-*")), "a temporary build folder was left in the cache"
    folders = run_folders(out)  # the navigation compiles before the run has a folder, the NMPC after
    assert all(p.name.endswith(".incomplete") for p in folders) and len(folders) <= 1, folders
    for library in cache.glob("*/*.so"):  # what is there is whole: its stamp matches
        assert library.with_name(library.name + ".sha256").is_file()


@pytest.mark.slow
def test_the_report_processes_die_with_a_killed_run(tmp_path, truth_fmu3):
    """SIGKILL (nothing can be handled) while the report's figures are drawn: the drawing processes die with
    their parent (PR_SET_PDEATHSIG) and do not hold the caller's pipes."""
    scenario = tiny_scenario(tmp_path)
    out = tmp_path / "out"
    for _ in range(3):  # the drawing lasts about a second: catch it
        process = start(["run", str(scenario), "--out", str(out), "--quiet"], tmp_path)
        seen: list = []
        while process.poll() is None:
            if list(out.glob(".*.partial-*/series.npz")):  # saved just before the report is drawn
                seen = descendants(process)
                if seen:
                    break
            time.sleep(0.005)
        if seen:
            process.kill()
            ended = finish(process, seen)
            assert ended.left_behind == [], ended.left_behind
            return
        finish(process, [])
        shutil.rmtree(out, ignore_errors=True)
    pytest.fail("the report's processes were never seen running")


@pytest.mark.slow
def test_ctrl_c_in_a_terminal_reaches_the_mode_processes_too_and_they_leave_it_to_the_parent(tmp_path, truth_fmu3):
    """A terminal's Ctrl-C goes to the whole foreground process group: the mode processes ignore it, the
    parent stops them and keeps the partial result; no traceback from any process."""
    scenario = tiny_scenario(tmp_path, **{"scenario.duration_h": 400.0})  # still flying when the signal comes
    out = tmp_path / "out"
    process = start(["run", str(scenario), "--out", str(out)], tmp_path)
    assert process.stderr is not None
    for line in process.stderr:
        if line.split("]", 1)[-1].strip().startswith("fixed"):
            break
    seen = descendants(process)
    assert len(seen) >= 2, "the modes were not flying in processes"
    os.killpg(process.pid, signal.SIGINT)
    ended = finish(process, seen)
    assert ended.returncode == 130 and ended.left_behind == [], (ended.stderr[-2000:], ended.left_behind)
    assert "Traceback" not in ended.stderr and "KeyboardInterrupt" not in ended.stderr
    (incomplete,) = run_folders(out)
    assert incomplete.name.endswith(".incomplete") and metrics_of(incomplete)["fixed"]["complete"] is False


# --- the rules of cosim.master.signals, in this process ------------------------------------------------------------
def test_a_swallowed_signal_is_raised_again_at_the_next_check():
    with signals.handled():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler raises here
        except KeyboardInterrupt:
            pass  # swallowed, as Python does inside a ctypes callback or a finaliser
        with pytest.raises(signals.Terminated) as info:
            signals.check()
        assert info.value.signum == signal.SIGTERM and signals.pending() == signal.SIGTERM
        assert signals.consume() == signal.SIGTERM and signals.pending() is None
        signals.check()  # consumed: nothing to raise


def test_a_signal_in_a_finalizer_waits_for_the_next_check_instead_of_printing_a_traceback(monkeypatch):
    """Raised inside ``__del__`` (an FMU plant collected as a signal came: seen in CI), the exception would be
    "unraisable" (printed as "Exception ignored in ..." with a traceback, and lost); it stays pending and the
    next check raises it."""
    unraisable: list = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)

    class Collected:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)  # the handler runs here, inside the finalizer

    with signals.handled():
        Collected()  # collected at once: its __del__ runs now
        assert not unraisable, [u.exc_value for u in unraisable]
        assert signals.pending() == signal.SIGTERM
        with pytest.raises(signals.Terminated):
            signals.check()
        signals.consume()


def test_a_signal_inside_a_casadi_call_waits_for_the_next_check_instead_of_a_casadi_warning(capfd):
    """CasADi checks Python's signals during a solve (IPOPT's callback) and catches what the handler raises: it
    printed WARNING("KeyboardInterruptException") on the run's stderr when a stopped mode was in its transfer
    plan (seen in CI, 1 run in 10). Inside a CasADi call the signal stays pending; the next check raises it."""
    import casadi as ca

    class Interrupted(ca.Callback):  # a CasADi function whose evaluation receives a SIGINT
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("interrupted", {})

        def eval(self, arg):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)  # the handler runs here, inside the CasADi call
            return [arg[0]]

    callback = Interrupted()
    x = ca.MX.sym("x")
    function = ca.Function("f", [x], [callback(x) ** 2])
    with signals.handled():
        assert float(function(3.0)) == 9.0  # the call completes
        assert signals.pending() == signal.SIGINT
        with pytest.raises(KeyboardInterrupt):
            signals.check()
        signals.consume()
    err = capfd.readouterr().err
    assert "KeyboardInterrupt" not in err and "Traceback" not in err, err


def test_only_the_first_signal_raises_and_a_deferred_one_waits():
    before = {s: signal.getsignal(s) for s in signals.HANDLED_SIGNALS}
    with signals.handled():
        assert all(signal.getsignal(s) is not before[s] for s in signals.HANDLED_SIGNALS)
        with pytest.raises(signals.Terminated):
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)  # a second one while the first is handled: remembered only
        time.sleep(0.05)
        assert signals.pending() == signal.SIGHUP
        signals.consume()
        with signals.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # not raised here
            signals.check()  # nor here
        assert signals.pending() == signal.SIGINT
        with pytest.raises(KeyboardInterrupt):
            signals.check()
        signals.consume()
    assert all(signal.getsignal(s) is before[s] for s in signals.HANDLED_SIGNALS)  # restored on leaving


def test_map_forked_returns_in_order_reraises_and_stops():
    from cosim.master.workers import Stopped, map_forked

    assert map_forked(pow, [(2, 3), (3, 2), (5, 1)]) == [8, 9, 5]
    with pytest.raises(ZeroDivisionError) as info:
        map_forked(divmod, [(1, 1), (1, 0)])
    assert any("job 1's process" in note for note in info.value.__notes__)
    asked = []

    def stop() -> bool:
        asked.append(1)
        return len(asked) > 2

    with pytest.raises(Stopped):
        map_forked(time.sleep, [(30.0,), (30.0,)], stop=stop, poll_s=0.05)
    assert multiprocessing.active_children() == []  # ended, not left sleeping
