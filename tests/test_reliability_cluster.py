"""Campaigns under faults (issue 29, items 5 and 6): a cluster that stays on loopback, a redone run that says
why, and a shared commissioning entry that is damaged or made by two workers at once.
"""

from __future__ import annotations

import ipaddress
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import psutil
import pytest

from cosim.campaign import results as res
from cosim.campaign.execute import (
    CommissioningTask,
    RunTask,
    execute_commissioning,
    execute_run,
    seal_commissioning,
    unseal_commissioning,
)
from cosim.campaign.results import VOLATILE_COLUMNS
from cosim.cli import EXIT_BAD_INPUT, main
from cosim.outputs.output import RunFolder
from tests.cli_process import SHORT, finish, start, tiny_scenario

CAMPAIGN = """[campaign]
name = "faults"
base = "{base}"
seeds = 2
modes = ["fixed"]

[base]
"commissioning.samples" = 300
"scenario.duration_h" = 2.0
"orbit.approach_h" = 0.5
"""


def _listening(root: psutil.Process) -> list[tuple[int, str, int]]:
    """(pid, address, port) of every listening TCP/UDP socket of ``root`` and its descendants."""
    found = []
    for p in [root, *root.children(recursive=True)]:
        try:
            found += [(p.pid, c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="inet") if c.status == "LISTEN"]
        except psutil.Error:
            continue
    return found


@pytest.mark.slow
def test_the_embedded_cluster_listens_on_loopback_only_and_a_redone_run_says_why(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text(CAMPAIGN.format(base=SHORT), encoding="utf-8")
    out = tmp_path / "out"
    process = start(["campaign", str(path), "--out", str(out), "--workers", "2"], tmp_path)
    deadline = time.monotonic() + 600
    partial = []
    while time.monotonic() < deadline and process.poll() is None and not partial:
        partial = list((out / "faults" / "runs").glob("*/.*.partial-*"))  # a run in flight: <pid> is its worker
        time.sleep(0.01)
    assert partial, "no run was seen in flight"
    sockets = _listening(psutil.Process(process.pid))
    # The scheduler's comm and HTTP servers, a nanny and a worker (comm server) per worker process at least.
    assert len(sockets) >= 4, sockets
    assert all(ipaddress.ip_address(ip).is_loopback for _, ip, _ in sockets), sockets
    run_id = partial[0].parent.name
    os.kill(int(partial[0].name.rsplit("-", 2)[-2]), signal.SIGKILL)
    ended = finish(process, [])
    assert ended.returncode == 0, ended.stderr[-3000:]
    rows = [r for r in res.read_results(out / "faults" / "results").to_pylist() if r["run_id"] == run_id]
    assert [r["status"] for r in rows] == ["ok"], rows
    note = rows[0]["attempt_note"]
    assert note.startswith("redone: worker tcp://127.0.0.1:") and " died" in note, note
    assert not list((out / "faults" / "runs" / run_id / ".attempts").glob("*")), "attempt markers were left"


def test_a_tls_scheduler_without_certificates_is_exit_2_naming_what_to_set(tmp_path, capsys):
    path = tmp_path / "faults.toml"
    path.write_text(CAMPAIGN.format(base=SHORT), encoding="utf-8")
    assert main(["campaign", str(path), "--out", str(tmp_path), "--scheduler", "tls://127.0.0.1:9"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "--scheduler tls://127.0.0.1:9: cannot connect" in err and "DASK_DISTRIBUTED__COMM__TLS__CA_FILE" in err
    assert "Traceback" not in err


# --- the shared commissioning (share_commissioning) ----------------------------------------------------
def _tasks(tmp_path: Path, run_id: str, seed: int = 2) -> tuple[CommissioningTask, RunTask]:
    scenario = tiny_scenario(tmp_path, **{"scenario.seed": seed})
    text = scenario.read_text()
    commissioning = CommissioningTask(group="g", scenario_toml=text, scenario_path=str(scenario), runs=2)
    run = RunTask(
        run_id=run_id,
        scenario_toml=text,
        scenario_path=str(scenario),
        mode="fixed",
        out_dir=str(tmp_path / "runs" / run_id),
        record=False,
        record_failures=False,
    )
    return commissioning, run


def _stable(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in VOLATILE_COLUMNS}


@pytest.mark.slow
def test_a_damaged_shared_commissioning_entry_is_not_used_and_the_run_loses_nothing(tmp_path, truth_fmu3):
    """A shared entry with a flipped byte, one that holds something else, and one made from other inputs: each
    run commissions alone, says why in its note, and gives the same metrics as without sharing."""
    commissioning_task, task = _tasks(tmp_path, "alone")
    alone = execute_run(task)
    assert alone["error"] == "" and alone["metrics"]["fixed"]["complete"]
    good = execute_commissioning(commissioning_task)
    assert good["error"] == "" and unseal_commissioning(good)[1] == ""
    entry = bytearray(good["entry"])
    entry[len(entry) // 2] ^= 0xFF
    (tmp_path / "other").mkdir()
    other_inputs = execute_commissioning(_tasks(tmp_path / "other", "x", seed=7)[0])
    cases = {
        "shared": (good, "commissioning shared"),
        "flipped": ({**good, "entry": bytes(entry)}, "damaged (its SHA-256 does not match)"),
        "not-a-commissioning": ({**good, **seal_commissioning({"model": None})}, "holds a dict, not a commissioning"),
        "other-inputs": (other_inputs, "not shared: commissioning: made from other inputs"),
    }
    for name, (shared, reason) in cases.items():
        run = RunTask(**{**task.__dict__, "run_id": name, "out_dir": str(tmp_path / "runs" / name)})
        outcome = execute_run(run, shared)
        assert outcome["error"] == "" and reason in outcome["note"], (name, outcome["note"])
        assert _stable(outcome["metrics"]["fixed"]) == _stable(alone["metrics"]["fixed"]), name


def _run_at_once(args) -> dict:
    """One worker's share of the two-at-once test: the group's commissioning, then the run, then its row."""
    tmp_path, columns = args
    commissioning_task, task = _tasks(Path(tmp_path), "same")
    shared = execute_commissioning(commissioning_task)
    outcome = execute_run(task, shared)
    from cosim.campaign.execute import result_rows
    from cosim.campaign.spec import RunSpec

    spec = RunSpec(
        run_id="same", index=0, grid_point=0, grid_label="base", seed=2, modes=("fixed",), params={}, scenario_toml=""
    )
    res.write_part(Path(tmp_path) / "results", "same", result_rows(spec, outcome), columns)
    commissioning, problem = unseal_commissioning(shared)
    return {"outcome": outcome, "coefficients": list(commissioning.model.coefficients), "problem": problem}


@pytest.mark.slow
def test_one_shared_commissioning_and_its_run_made_by_two_workers_at_once(tmp_path, truth_fmu3):
    """Two workers make the same group's commissioning and fly the same run into the same folders at the same
    time (a campaign started twice on one cluster): both succeed with the same numbers, and the folders hold
    one complete run folder and one part file, with nothing half-made or hidden left."""
    context = multiprocessing.get_context("fork")
    with context.Pool(2) as pool:
        a, b = pool.map(_run_at_once, [(str(tmp_path), {}), (str(tmp_path), {})])
    for one in (a, b):
        assert one["problem"] == "" and one["outcome"]["error"] == "", one
    assert a["coefficients"] == b["coefficients"]
    assert _stable(a["outcome"]["metrics"]["fixed"]) == _stable(b["outcome"]["metrics"]["fixed"])
    run_dir = tmp_path / "runs" / "same"
    entries = sorted(p.name for p in run_dir.iterdir())
    assert len(entries) == 1 and not entries[0].startswith("."), entries  # .attempts removed, no partial
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["same.parquet"]
    (row,) = res.read_results(tmp_path / "results").to_pylist()
    assert row["status"] == "ok"


def test_one_run_folder_committed_by_many_writers_at_once_keeps_one_whole_result(tmp_path):
    """RunFolder.commit of the same name from 8 writers at once, 20 times: every commit succeeds and one whole
    folder stays (before, the second rename failed with ENOTEMPTY once the first had put its folder in place)."""
    for round_ in range(20):
        folders = [RunFolder(tmp_path, f"run-{round_}") for _ in range(8)]
        for i, folder in enumerate(folders):
            (folder.path / "metrics.json").write_text(str(i))
        errors: list[BaseException] = []
        barrier = threading.Barrier(len(folders))

        def commit(folder: RunFolder, barrier=barrier, errors=errors) -> None:
            barrier.wait()
            try:
                folder.commit()
            except BaseException as exc:
                errors.append(exc)

        threads = [threading.Thread(target=commit, args=(f,)) for f in folders]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == []
        final = tmp_path / f"run-{round_}"
        assert [p.name for p in final.iterdir()] == ["metrics.json"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
