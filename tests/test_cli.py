"""The orbit-cosim command: thin over the API, clear errors with exit status 2, no tracebacks."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.cli import main


def test_scenarios_lists_the_shipped_ones(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("commissioning-900km", "vleo-250km", "vleo-sso", "vleo-storm"):
        assert name in out


def test_bad_scenario_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "broken.toml"
    bad.write_text("[spacecraft]\nmass_kg = -1.0\n")
    assert main(["run", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "broken.toml" in err and "spacecraft.mass_kg" in err
    assert "Traceback" not in err


def test_missing_plant_is_a_clear_error(tmp_path, capsys):
    assert main(["run", "vleo-250km", "--plant", str(tmp_path / "nope.fmu"), "--quiet"]) == 2
    assert "nope.fmu" in capsys.readouterr().err


def test_bad_duration_is_a_clear_error(capsys):
    assert main(["run", "vleo-250km", "--duration", "-2", "--quiet"]) == 2
    assert "--duration" in capsys.readouterr().err


def test_unknown_mode_is_refused_by_the_parser():
    with pytest.raises(SystemExit) as info:
        main(["run", "--mode", "sometimes"])
    assert info.value.code == 2


def test_set_overrides_are_validated_like_the_file(capsys):
    args = ["run", "vleo-250km", "--set", "sensor.sigma_position_m=-3", "--set", "orbit.nothing=1", "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "sensor.sigma_position_m: -3 is below the minimum 0" in err and "orbit.nothing: unknown key" in err
    # the command line's typo is the command line's: each problem names its --set argument, and the shipped
    # file is only the context, never the culprit
    assert "orbit-cosim: error: --set does not fit the scenario" in err
    assert "--set sensor.sigma_position_m=-3: sensor.sigma_position_m:" in err and "--set orbit.nothing=1:" in err
    assert "vleo-250km.toml: sensor" not in err and "vleo-250km.toml: orbit" not in err
    assert main(["run", "vleo-250km", "--set", "broken", "--quiet"]) == 2
    assert "expected TABLE.KEY=VALUE" in capsys.readouterr().err


def test_set_overrides_reach_the_run_and_its_stored_scenario(tmp_path, truth_fmu3):
    from cosim.cli import parse_overrides
    from cosim.config import load_scenario

    assert parse_overrides(["reference.kind=circular", "orbit.initial_offset_rtn_m=[0, 10, 0]", "jit=true"]) == {
        "reference.kind": "circular",
        "orbit.initial_offset_rtn_m": [0, 10, 0],
        "jit": True,
    }
    short = Path(__file__).parent / "data" / "short-250km.toml"
    assert (
        main(
            [
                "run",
                str(short),
                "--mode",
                "fixed",
                "--duration",
                "0.6",
                "--plant",
                str(truth_fmu3),
                "--set",
                "sensor.sigma_position_m=2.5",
                "--out",
                str(tmp_path),
                "--quiet",
            ]
        )
        == 0
    )
    (folder,) = tmp_path.iterdir()
    assert load_scenario(folder / "scenario.toml").sensor.sigma_position_m == 2.5


def test_the_first_seconds_of_a_run_say_what_they_do(monkeypatch, capsys):
    """Before the heavy imports and the FMU build the console says what is happening (they took 7.6 s silent)."""
    import cosim.runner
    from cosim.outputs.output import OutputError

    def stub(*args, **kwargs):
        raise OutputError("stub: the run itself is not under test")

    monkeypatch.setattr(cosim.runner, "run", stub)
    assert main(["run", "vleo-250km", "--duration", "1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("orbit-cosim: loading the flight software and the solvers")
    assert err[1].startswith("orbit-cosim: loaded in ") and "building the truth FMU" in err[1]
    assert "stub" in err[2]
