"""The orbit-cosim command: thin over the API, clear errors with exit status 2, no tracebacks."""

from __future__ import annotations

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
