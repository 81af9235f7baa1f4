"""``orbit-cosim run SCENARIO --duration H`` works for every shipped scenario.

Each shipped scenario runs through the CLI for a few control steps (``--duration``), both modes, with a
shortened commissioning (``commissioning.samples``: the full one is the studies' and the loop tests'), to
the end: exit status 0, a complete ``metrics.json`` and the table. The runs end within the approach, so
they are "not judged", which is not a lost station (exit 0, not 3).
"""

from __future__ import annotations

import json

import pytest

from cosim.cli import main
from cosim.config import load_scenario, shipped_scenarios
from cosim.outputs.judging import NOT_JUDGED

DURATION_H = 0.05  # three 60 s control steps
# enough fixes for commissioning's batch SINDy to select a model (Earth: 10 s, small body: 60 s fixes)
COMMISSIONING_SAMPLES = {"earth": 400, "small-body": 480}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_runs_with_a_short_duration(name, tmp_path, capsys):
    sc = load_scenario(name)
    samples = COMMISSIONING_SAMPLES[sc.plant.body]
    args = ["run", name, "--duration", str(DURATION_H), "--set", f"commissioning.samples={samples}"]
    code = main([*args, "--out", str(tmp_path), "--no-report", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0, out
    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    doc = json.loads((folder / "metrics.json").read_text())
    assert doc["run"]["complete"] is True
    for mode in ("adaptive", "fixed"):
        assert doc[mode]["simulated_time_h"] == pytest.approx(DURATION_H)
        assert doc[mode]["station_kept"] is None
        assert doc[mode]["station_kept_reason"].startswith(NOT_JUDGED)
        assert f"NOT JUDGED ({mode})" in out
    assert "STATION LOST" not in out
