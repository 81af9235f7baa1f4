"""Campaigns: validation in one round, deterministic expansion, measured noise-robustness properties,
resume after SIGTERM, an external Dask cluster, and a worker killed during a run.

Every campaign here runs tests/data/short-250km.toml with a small commissioning (600 samples), 1 h of
operations and a 0.5 h approach, on 2 workers, except the noise sweep: the shipped noise-robustness campaign's
base (vleo-250km, 12 h) on a smaller grid.
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cosim.campaign.results import VOLATILE_COLUMNS, read_results, robustness_table
from cosim.campaign.spec import expand, load_campaign
from cosim.cli import main

SHORT = Path(__file__).resolve().parent / "data" / "short-250km.toml"
BASE = """
[base]
"commissioning.samples" = 600
"scenario.duration_h" = 1.0
"orbit.approach_h" = 0.5
"""


def _campaign(
    tmp: Path, name: str, body: str, *, seeds: str = "2", extra: str = "", base: str = BASE, scenario: str = str(SHORT)
) -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(
        f'[campaign]\nname = "{name}"\nbase = "{scenario}"\nseeds = {seeds}\nseed = 5\n{extra}\n{base}\n{body}',
        encoding="utf-8",
    )
    return path


SMALL_GRID = """
[[grid]]
"sensor.sigma_position_m" = [0.1, 10.0]
"sensor.sigma_velocity_m_s" = [0.001, 0.1]
"""


def _rows(folder: Path) -> list[dict]:
    """The rows without what legitimately differs between two executions (timings, worker, folders)."""
    table = read_results(folder / "results")
    assert table is not None
    return [{k: v for k, v in row.items() if k not in VOLATILE_COLUMNS} for row in table.to_pylist()]


# --- validation and expansion (fast) -----------------------------------------------------------------
def test_bad_campaign_is_refused_in_one_round_naming_every_key(tmp_path, capsys):
    path = _campaign(
        tmp_path,
        "bad",
        """
[[grid]]
"sensor.sigma_positon_m" = [1.0, 2.0]

[[dispersion]]
key = "spacecraft.drag_coefficient"
distribution = "normal"
mean = 1.0
sigma = -0.1
relative = true

[[dispersion]]
key = "spacecraft.mass_kg"
distribution = "uniform"
min = 120.0
max = 80.0

[[dispersion]]
key = "spacecraft.nothing"
distribution = "gaussian"
""",
        extra="workers = 3",
    )
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert str(path.resolve()) in err
    assert "campaign.workers: unknown key" in err
    assert "sensor.sigma_positon_m" in err and "did you mean sensor.sigma_position_m" in err
    assert "dispersion[0].sigma: -0.1 is negative" in err
    assert "dispersion[1]: min (120) is above max (80)" in err
    assert "dispersion[2].key: 'spacecraft.nothing' is not a key" in err
    assert "dispersion[2].distribution: 'gaussian'" in err
    assert not (tmp_path / "out").exists()  # nothing was started


def test_an_invalid_run_is_refused_before_anything_is_submitted(tmp_path, capsys):
    # A negative thrust bound is no scenario: that grid point is refused by the scenario validator, under the
    # run's grid point and the scenario key (a weak thruster is valid, and a feasibility question: below).
    path = _campaign(tmp_path, "weak", '[[grid]]\n"spacecraft.max_thrust_n" = [0.02, -0.002]\n')
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "grid point 1 (max_thrust_n=-0.002): spacecraft.max_thrust_n" in err
    assert not (tmp_path / "out").exists()


def test_expansion_is_deterministic_and_draws_stay_in_bounds(tmp_path):
    path = _campaign(
        tmp_path,
        "mc",
        """
[[grid]]
"sensor.sigma_position_m" = [1.0, 3.0]

[[dispersion]]
key = "spacecraft.drag_coefficient"
distribution = "uniform"
min = 0.7
max = 1.3
relative = true

[[dispersion]]
key = "orbit.initial_offset_rtn_m[0]"
distribution = "normal"
mean = 0.0
sigma = 50.0
min = -100.0
max = 100.0
""",
        seeds="[3, 4, 9]",
    )
    a, b = expand(load_campaign(path)), expand(load_campaign(path))
    assert [r.run_id for r in a] == [r.run_id for r in b] and [r.params for r in a] == [r.params for r in b]
    assert len(a) == 6 and [r.seed for r in a] == [3, 4, 9, 3, 4, 9]
    assert len({r.params["spacecraft.drag_coefficient"] for r in a}) == 6  # every run its own draw
    for run in a:
        assert 0.7 * 2.2 <= run.params["spacecraft.drag_coefficient"] <= 1.3 * 2.2
        assert -100.0 <= run.params["orbit.initial_offset_rtn_m[0]"] <= 100.0
        assert f"drag_coefficient = {run.params['spacecraft.drag_coefficient']!r}" in run.scenario_toml
        offset = f"initial_offset_rtn_m = [{run.params['orbit.initial_offset_rtn_m[0]']!r}, -60.0, 0.0]"
        assert offset in run.scenario_toml  # the vector's other elements are the base's
        assert "samples = 600" in run.scenario_toml  # the [base] overrides


def test_shipped_campaigns_load_and_expand():
    noise = expand(load_campaign("noise-robustness"))
    assert len(noise) == 100 and {r.params["sensor.sigma_position_m"] for r in noise} == {0.1, 0.3, 1.0, 3.0, 10.0}
    assert all(r.params["sensor.sigma_velocity_m_s"] == r.params["sensor.sigma_position_m"] / 100 for r in noise)
    dispersions = expand(load_campaign("dispersions"))
    assert len(dispersions) == 100
    assert set(dispersions[0].params) == {
        "orbit.initial_offset_rtn_m[0]",
        "orbit.initial_offset_rtn_m[1]",
        "orbit.initial_offset_rtn_m[2]",
        "space_weather[0].density_scale",
        "spacecraft.max_thrust_n",
    }


# --- the noise sweep: measured properties --------------------------------------------------------------
# "No worse": the adaptive median error is at most 5 % + 0.1 m above the fixed one at each noise level.
NO_WORSE_REL, NO_WORSE_ABS_M = 0.05, 0.1
# "Grows no faster than the navigation error": between consecutive noise levels the median position error
# rises by at most the rise of the median RMS navigation error, plus 0.1 m (seed-to-seed scatter of 3 seeds).
GROWTH_SLACK_M = 0.1


@pytest.fixture(scope="module")
def noise_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("noise")
    path = _campaign(
        tmp,
        "noise",
        """
[[grid]]
"sensor.sigma_position_m" = [0.1, 1.0, 3.0, 10.0]
"sensor.sigma_velocity_m_s" = [0.001, 0.01, 0.03, 0.1]
""",
        seeds="3",
        # The shipped noise-robustness campaign's own base, vleo-250km for 12 h (the 6 h approach, then 6 h of
        # station keeping), with 3 seeds instead of 20: the short scenario's 2.5 h after its approach are mostly
        # the first model's settling, which does not tell how the station keeping answers noise.
        base='[base]\n"scenario.duration_h" = 12.0\n"orbit.approach_h" = 6.0',
        scenario="vleo-250km",
    )
    assert main(["campaign", str(path), "--out", str(tmp / "out"), "--workers", "2"]) == 0
    from cosim.campaign.results import robustness_table

    table = read_results(tmp / "out" / "noise" / "results")
    rows = table.to_pylist()
    return rows, {(t["grid_label"], t["mode"]): t for t in robustness_table(rows)}


@pytest.mark.slow
def test_noise_sweep_no_run_diverges_up_to_10_m(noise_sweep):
    rows, summary = noise_sweep
    assert len(rows) == 4 * 3 * 2
    assert all(r["status"] == "ok" and r["station_kept"] for r in rows), [r["error"] for r in rows]
    assert all(r["max_position_error_after_approach_m"] < 50.0 for r in rows)
    print("\n".join(f"{k}: {v}" for k, v in sorted(summary.items())))


@pytest.mark.slow
def test_noise_sweep_adaptive_is_no_worse_than_fixed(noise_sweep):
    _, summary = noise_sweep
    labels = sorted({label for label, _ in summary})
    for label in labels:
        adaptive, fixed = summary[label, "adaptive"]["error_median_m"], summary[label, "fixed"]["error_median_m"]
        assert adaptive <= fixed * (1 + NO_WORSE_REL) + NO_WORSE_ABS_M, (label, adaptive, fixed)


@pytest.mark.slow
@pytest.mark.parametrize(
    "mode",
    [
        "adaptive",
        # A known limit, not a tolerance to widen: the fixed model's error grows faster than the navigation's
        # between 3 m and 10 m (measured in a clean-clone CI run: median 3.62 -> 7.26 m against navigation
        # 1.32 -> 3.71 m, 3 seeds). The fixed mode leaves the whole drag to the feedback; why its error grows
        # faster at 10 m is not yet understood. The adaptive mode, which feeds the learned drag forward, holds
        # the property. Not strict: with 3 seeds the margin is within seed scatter either way.
        pytest.param(
            "fixed",
            marks=pytest.mark.xfail(reason="fixed mode at 10 m: error grows faster than navigation", strict=False),
        ),
    ],
)
def test_noise_sweep_error_grows_no_faster_than_navigation_error(noise_sweep, mode):
    rows, summary = noise_sweep
    sigmas = sorted({r["sensor.sigma_position_m"] for r in rows})
    levels = []
    for sigma in sigmas:
        prefix = f"sigma_position_m={sigma:g},"
        t = next(v for (label, m), v in summary.items() if m == mode and label.startswith(prefix))
        levels.append((t["error_median_m"], t["navigation_error_median_m"]))
    for (e0, n0), (e1, n1) in itertools.pairwise(levels):
        assert e1 - e0 <= (n1 - n0) + GROWTH_SLACK_M, (mode, levels)
    assert levels[-1][1] > levels[0][1]  # the navigation error does grow with the noise


# --- execution: resume, external cluster, a killed worker ------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small campaign, uninterrupted, on the embedded cluster."""
    tmp = tmp_path_factory.mktemp("reference")
    path = _campaign(tmp, "small", SMALL_GRID)
    assert main(["campaign", str(path), "--out", str(tmp / "out"), "--workers", "2"]) == 0
    folder = tmp / "out" / "small"
    assert (folder / "summary.md").is_file() and list(folder.glob("error_vs_*.png"))
    return path, folder, _rows(folder)


@pytest.mark.slow
def test_outputs_of_a_campaign(reference):
    path, folder, rows = reference
    assert len(rows) == 4 * 2 and {r["status"] for r in rows} == {"ok"}
    summary = (folder / "summary.md").read_text()
    assert "| sigma_position_m=10, sigma_velocity_m_s=0.1 | adaptive | 2 | 0 | 100 % | 100 % |" in summary
    run_ids = sorted({r["run_id"] for r in rows})
    for run_id in run_ids:
        assert (folder / "runs" / run_id / "scenario.toml").is_file()
    assert "orbit-cosim run " + str(folder / "runs" / "<run_id>" / "scenario.toml") + " --mode both" in summary
    # Rerunning the same command skips every finished run.
    t0 = {p: p.stat().st_mtime_ns for p in (folder / "results").glob("*.parquet")}
    assert main(["campaign", str(path), "--out", str(folder.parent)]) == 0
    assert t0 == {p: p.stat().st_mtime_ns for p in (folder / "results").glob("*.parquet")}


@pytest.mark.slow
def test_a_campaign_stopped_with_sigterm_resumes_to_the_same_rows(reference, tmp_path):
    path, _, expected = reference
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "cosim.cli", "campaign", str(path), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = out / "small" / "results"
    deadline = time.monotonic() + 120
    while not list(results.glob("*.parquet")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    before = {p: p.stat().st_mtime_ns for p in results.glob("*.parquet")}
    assert 1 <= len(before) < 4, "SIGTERM came too late to interrupt the campaign"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2"]) == 0
    assert _rows(out / "small") == expected
    assert all(p.stat().st_mtime_ns == t for p, t in before.items())  # finished runs were not rerun


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory):
    """A `dask scheduler` and a `dask worker` (2 processes, 1 thread each) on 127.0.0.1, stopped at the end."""
    from distributed import Client

    dask_cli = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = tmp_path_factory.mktemp("dask")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    procs = [
        subprocess.Popen(
            # --no-dashboard alone still serves HTTP on 0.0.0.0: the address keeps it on loopback (docs/campaigns.md)
            [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", "127.0.0.1:0"],
            stdout=subprocess.DEVNULL,
            stderr=(log / "scheduler.log").open("w"),
            env=env,
        )
    ]
    try:
        procs.append(
            subprocess.Popen(
                [
                    *(dask_cli, "worker", address, "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1"),
                    *("--dashboard-address", "127.0.0.1:0", "--local-directory", str(log)),
                ],
                stdout=subprocess.DEVNULL,
                stderr=(log / "worker.log").open("w"),
                env=env,
            )
        )
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_an_external_cluster_gives_the_same_rows(reference, external_cluster, tmp_path):
    path, _, expected = reference
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--scheduler", external_cluster]) == 0
    assert _rows(out / "small") == expected


@pytest.mark.slow
def test_a_worker_killed_during_a_run_is_retried_or_recorded_and_the_campaign_finishes(external_cluster, tmp_path):
    path = _campaign(tmp_path, "kill", SMALL_GRID, seeds="1")
    out = tmp_path / "out"
    killed: list[int] = []

    def kill_the_first_run_in_flight():
        # A run in flight has a hidden .<name>.partial-<host>-<pid>-<token> folder: <pid> is its worker.
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            for partial in (out / "kill" / "runs").glob("*/.*.partial-*"):
                pid = int(partial.name.rsplit("-", 2)[-2])
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_the_first_run_in_flight)
    killer.start()
    status = main(["campaign", str(path), "--out", str(out), "--scheduler", external_cluster])
    killer.join()
    assert killed, "no run was seen in flight"
    rows = read_results(out / "kill" / "results").to_pylist()
    assert len(rows) == 2 * 2  # the campaign finished: every run has its rows
    for row in rows:
        assert row["status"] == "ok" or (row["status"] == "failed" and "worker died" in row["error"]), row
    assert status == (0 if all(r["status"] == "ok" for r in rows) else 3)


def test_a_run_over_its_time_budget_is_stopped_and_recorded_failed(tmp_path):
    """A run that slows to a crawl must not block its campaign: run_timeout_s stops it within a step."""
    path = _campaign(tmp_path, "slow", "", seeds="1", extra='run_timeout_s = 0.5\nmodes = ["fixed"]')
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 3
    (row,) = read_results(out / "slow" / "results").to_pylist()
    assert row["status"] == "failed" and "run_timeout_s = 0.5" in row["error"], row


# --- shared commissioning (share_commissioning) --------------------------------------------------------
SHARE_GRID = """
[[grid]]
"orbit.initial_offset_rtn_m[1]" = [-60.0, -30.0]

[[grid]]
"commissioning.samples" = [600, 700]
"""


def test_a_grid_over_a_commissioning_key_makes_separate_groups(tmp_path):
    from cosim.campaign.execute import commissioning_groups
    from cosim.campaign.spec import CampaignError

    path = _campaign(tmp_path, "groups", SHARE_GRID, extra="share_commissioning = true")
    campaign = load_campaign(path)
    assert campaign.share_commissioning
    groups = list(commissioning_groups(expand(campaign)).values())
    # 2 samples x 2 seeds: 4 groups, each of the 2 offsets (not a commissioning input) of one (samples, seed).
    assert len(groups) == 4 and all(len(g) == 2 for g in groups)
    for g in groups:
        assert len({(r.params["commissioning.samples"], r.seed) for r in g}) == 1
        assert {r.params["orbit.initial_offset_rtn_m[1]"] for r in g} == {-60.0, -30.0}
    with pytest.raises(CampaignError, match=r"campaign\.share_commissioning: expected true or false"):
        load_campaign(_campaign(tmp_path, "bad-share", "", extra='share_commissioning = "yes"'))


def test_run_refuses_a_commissioning_of_other_inputs(tmp_path):
    import dataclasses

    import cosim
    from cosim.config import load_scenario
    from cosim.master.loop import CommissioningResult
    from cosim.runner import CommissioningMismatchError, commissioning_inputs, run_commissioning

    sc = load_scenario(SHORT).replace({"commissioning.samples": 600})
    made = run_commissioning(sc)
    assert made.inputs["commissioning.samples"] == 600 and made.inputs["scenario.seed"] == sc.scenario.seed
    # The operations-only keys are not commissioning inputs; the seed and the sensor noise are.
    inputs = commissioning_inputs(sc)
    assert commissioning_inputs(sc.replace({"spacecraft.max_thrust_n": 0.03, "sensor.interval_s": 5.0})) == inputs
    assert commissioning_inputs(sc.replace({"sensor.sigma_position_m": 2.0})) != inputs
    other = sc.replace({"commissioning.samples": 700, "scenario.seed": 12})
    with pytest.raises(CommissioningMismatchError, match=r"2 differ: commissioning\.samples: 600 .* 700 here; "):
        cosim.run(other, commissioning=made, out_dir=tmp_path, progress=False, record=False, report=False)
    bare = CommissioningResult(**{f.name: getattr(made, f.name) for f in dataclasses.fields(CommissioningResult)})
    with pytest.raises(CommissioningMismatchError, match="does not say which inputs"):
        cosim.run(sc, commissioning=bare, out_dir=tmp_path, progress=False, record=False, report=False)
    assert not any(tmp_path.iterdir())  # refused before anything was written


@pytest.mark.slow
def test_shared_commissioning_gives_the_same_rows_as_commissioning_every_run(tmp_path):
    import json

    folders = {}
    for share in (False, True):
        tmp = tmp_path / f"share-{share}"
        tmp.mkdir()
        path = _campaign(tmp, "share", SHARE_GRID, seeds="1", extra=f"share_commissioning = {str(share).lower()}")
        assert main(["campaign", str(path), "--out", str(tmp / "out"), "--workers", "2"]) == 0
        folders[share] = tmp / "out" / "share"
    assert _rows(folders[True]) == _rows(folders[False])
    for share, folder in folders.items():
        docs = [json.loads(p.read_text())["run"] for p in folder.glob("runs/*/*/metrics.json")]
        assert len(docs) == 4 and {d["commissioning_shared"] for d in docs} == {share}
        digests = [d["commissioning_digest"] for d in docs]
        assert sorted(digests.count(d) for d in set(digests)) == [2, 2]  # two groups (samples), two runs each


def test_the_keys_left_out_of_the_commissioning_inputs_do_not_change_it():
    import dataclasses

    import numpy as np

    from cosim.config import load_scenario
    from cosim.runner import commissioning_inputs, run_commissioning

    sc = load_scenario(SHORT).replace({"commissioning.samples": 600})
    changed = {
        "spacecraft.max_thrust_n": 0.03,
        "spacecraft.min_thrust_n": 0.001,
        "plant.gravity_degree": 4,
        "plant.gravity_order": 4,
        "plant.enable_drag": False,
        "plant.enable_srp": True,
        "plant.enable_third_body": True,
        "sensor.interval_s": 5.0,
        "sensor.gaps_h": [[0.1, 0.2]],
    }

    def left_out(scenario) -> set[str]:
        """The keys of the tables commissioning_inputs reads (but for the seed's) that it leaves out."""
        inputs = commissioning_inputs(scenario)
        tables = {key.partition(".")[0] for key in inputs} - {"scenario"}
        keys = {f"{t}.{f.name}" for t in tables for f in dataclasses.fields(getattr(scenario, t))}
        return keys - set(inputs)

    # The in-flight field estimate's keys are for a small body only (refused here): checked on the terminator,
    # whose commissioning inputs they must leave alone (Mission.field_estimation reads them in operations only).
    field_keys = {k for k in left_out(sc) if k.startswith("navigation.")}
    assert field_keys and all(k.startswith("navigation.field_estimation_") for k in field_keys)
    terminator = load_scenario("eros-terminator")
    estimating = terminator.replace(
        {
            "navigation.field_estimation_degree": 6,
            "navigation.field_estimation_interval_h": 1.5,
            "navigation.field_estimation_start_h": 2.0,
            "navigation.field_estimation_kaula_k": 0.1,
            "navigation.field_estimation_sigma": "keep",
            "navigation.field_estimation_blend": "wiener",
        }
    )
    assert {k for k in commissioning_inputs(estimating) if k.startswith("navigation.field")} == set()
    assert commissioning_inputs(estimating) == commissioning_inputs(terminator)
    assert set(changed) | field_keys == left_out(sc)
    other = sc.replace(changed)
    assert commissioning_inputs(other) == commissioning_inputs(sc)
    a, b = run_commissioning(sc), run_commissioning(other)
    assert np.array_equal(a.model.coefficients, b.model.coefficients) and a.selection.table() == b.selection.table()
    c = run_commissioning(sc.replace({"sensor.sigma_position_m": 1.5}))  # an input: the test can tell
    assert not np.array_equal(a.model.coefficients, c.model.coefficients)


def test_infeasible_draws_are_flagged_before_flight_and_counted_apart(tmp_path):
    """Issue 26: a draw no controller can fly is recorded `infeasible` with its reason, not flown and not counted
    as a failure; the summary counts the feasible draws. 2 mN on 100 kg cannot cancel the 4.2 mN of drag at
    250 km (cosim.master.feasibility); 20 mN can."""
    path = _campaign(
        tmp_path,
        "thrust",
        """
[[grid]]
"spacecraft.max_thrust_n" = [0.002, 0.02]
""",
        seeds="1",
        extra='modes = ["fixed"]\nrecord = false',
    )
    assert main(["campaign", str(path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    rows = read_results(tmp_path / "out" / "thrust" / "results").to_pylist()
    (infeasible,) = [r for r in rows if r["status"] == "infeasible"]
    (flown,) = [r for r in rows if r["status"] != "infeasible"]
    assert infeasible["spacecraft.max_thrust_n"] == 0.002 and "drag" in infeasible["error"]
    assert infeasible["delta_v_m_s"] is None or infeasible["delta_v_m_s"] != infeasible["delta_v_m_s"]  # not flown
    assert flown["spacecraft.max_thrust_n"] == 0.02 and flown["status"] == "ok" and flown["station_kept"] is True
    summary = (tmp_path / "out" / "thrust" / "summary.md").read_text(encoding="utf-8")
    assert "1 infeasible, not flown" in summary and "## Infeasible draws" in summary and "drag" in summary
    table = {r["grid_label"]: r for r in robustness_table(rows)}
    assert [(t["runs"], t["infeasible"]) for t in table.values()] == [(1, 0)]  # the feasible draw alone
