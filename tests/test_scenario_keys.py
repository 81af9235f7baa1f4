"""The scenario surface: every key documented in one schema, `orbit-cosim keys`, the generated
docs/scenario-keys.md, and ``extends`` (a file that states only what differs from another)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.config import ScenarioError, load_scenario, parse_scenario, shipped_scenarios, tomllib
from cosim.config.keys import DOC_PATH, UnknownTableError, format_keys, key_rows, markdown, table_doc, table_names

DATA = Path(__file__).resolve().parent / "data"


# --- the schema ----------------------------------------------------------------------------------------
def test_every_key_has_a_description_a_unit_and_bounds():
    rows = key_rows()
    assert len(rows) > 140  # every table's keys, not a few
    missing = [f"{r.table}.{r.name}" for r in rows if not r.description.strip()]
    assert not missing, f"keys without a description: {missing}"
    no_unit = [f"{r.table}.{r.name}" for r in rows if r.unit in ("", "?")]
    assert not no_unit, f"numeric keys with no unit in their name nor declared (unit='-' if dimensionless): {no_unit}"
    assert all(r.bounds for r in rows)
    assert all(table_doc(t) and not table_doc(t).startswith(("Scenario", "Settings")) for t in table_names())


@pytest.mark.parametrize(
    "key, unit, bounds",
    [
        ("orbit.altitude_km", "km", "[100, 100000]"),
        ("spacecraft.mass_kg", "kg", "(0, inf)"),
        ("navigation.unmodelled_acceleration_sigma_m_s2", "m/s^2", "(0, inf)"),
        ("sensor.sigma_velocity_m_s", "m/s", "[0, inf)"),
        ("spacecraft.drag_coefficient", "-", "(0, 10]"),
        ("reference.kind", "-", '"natural" | "circular" | "hovering"'),
        ("commissioning.enable_drag", "-", "true | false"),
        ("scenario.seed", "-", "[0, 4294967294]"),
    ],
)
def test_the_unit_and_bounds_are_the_validated_ones(key, unit, bounds):
    table, _, name = key.partition(".")
    (row,) = [r for r in key_rows(table) if r.name == name]
    assert (row.unit, row.bounds) == (unit, bounds)


def test_the_documented_bounds_are_the_checked_ones(tmp_path):
    """The interval the docs print is the one validation applies, at both ends."""
    path = tmp_path / "edge.toml"
    path.write_text("[spacecraft]\ndrag_coefficient = 10.0\n")
    assert load_scenario(path).spacecraft.drag_coefficient == 10.0  # "]": 10 is in
    path.write_text("[spacecraft]\ndrag_coefficient = 0.0\n")
    with pytest.raises(ScenarioError, match=r"drag_coefficient: 0\.0 is not above the minimum 0"):  # "(": 0 is out
        load_scenario(path)


# --- orbit-cosim keys ----------------------------------------------------------------------------------
def test_keys_lists_every_table_or_one(capsys):
    assert main(["keys"]) == 0
    out = capsys.readouterr().out
    for table in table_names():
        assert f"[{table}]" in out or f"[[{table}]]" in out
    assert main(["keys", "sensor"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("[sensor]") and "[orbit]" not in out
    assert "sigma_position_m (number [m]) = 1.0; [0, inf)" in out


def test_keys_of_an_unknown_table_is_exit_2_naming_it_and_the_tables(capsys):
    assert main(["keys", "sensors"]) == 2
    err = capsys.readouterr().err
    assert "'sensors'" in err and "sensor, navigation" in err and "Traceback" not in err
    with pytest.raises(UnknownTableError):
        format_keys("nope")


def test_the_committed_docs_page_is_the_schema_s():
    """docs/scenario-keys.md is generated; a schema change without `python -m cosim.config.keys --write` fails."""
    assert DOC_PATH.read_text(encoding="utf-8") == markdown(), (
        "docs/scenario-keys.md differs from the schema: run python -m cosim.config.keys --write"
    )
    assert "| `unmodelled_correlation_time_s` | number | `300.0` | s | (0, inf) |" in DOC_PATH.read_text()


# --- extends -------------------------------------------------------------------------------------------
def test_shipped_scenarios_resolve_to_their_pinned_values():
    """The files state only what is not a default or their base's; what they load to is pinned (the values
    the full files had before ``extends``, tests/data/shipped_scenarios_resolved.json)."""
    pinned = json.loads((DATA / "shipped_scenarios_resolved.json").read_text())
    assert {"vleo-250km", "vleo-storm"} <= set(pinned)
    for name, doc in pinned.items():
        assert json.loads(json.dumps(load_scenario(name).to_dict())) == doc, name


def test_variants_extend_their_base():
    text = shipped_scenarios()["vleo-storm"].read_text()
    assert 'extends = "vleo-250km"' in text and "[control]" not in text
    storm, base = load_scenario("vleo-storm"), load_scenario("vleo-250km")
    assert storm.control == base.control and storm.navigation == base.navigation
    assert (storm.scenario.duration_h, len(storm.space_weather)) == (36.0, 2)
    quiet = load_scenario("vleo-quiet-2019")  # extends vleo-gannon-2024, which extends vleo-250km
    assert quiet.spacecraft.max_thrust_n == 0.010 and quiet.control == base.control
    assert quiet.scenario.epoch == "2019-12-01T00:00:00Z"


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_a_file_states_only_what_differs_tables_merge_arrays_replace(tmp_path):
    _write(
        tmp_path,
        "base.toml",
        '[scenario]\nname = "base"\nduration_h = 10.0\n[orbit]\ninitial_offset_rtn_m = [0.0, -500.0, 0.0]\n'
        "inclination_deg = 5.0\n[sensor]\ngaps_h = [[1.0, 2.0], [3.0, 4.0]]\n"
        "[[space_weather]]\nstart_h = 1.0\nend_h = 2.0\ndensity_scale = 2.0\n",
    )
    child = _write(
        tmp_path,
        "child.toml",
        'extends = "base.toml"\n[scenario]\nname = "child"\n[orbit]\ninclination_deg = 7.0\n'
        "[sensor]\ngaps_h = [[5.0, 6.0]]\n[[space_weather]]\nstart_h = 3.0\nend_h = 4.0\ndensity_scale = 1.5\n",
    )
    sc = load_scenario(child)
    assert sc.name == "child" and sc.scenario.duration_h == 10.0  # a table merges key by key
    assert sc.orbit.inclination_deg == 7.0 and sc.orbit.initial_offset_rtn_m == (0.0, -500.0, 0.0)
    assert sc.sensor.gaps_h == ((5.0, 6.0),)  # an array replaces the base's
    assert [(e.start_h, e.density_scale) for e in sc.space_weather] == [(3.0, 1.5)]  # so do its rows
    assert sc.source == str(child.resolve())
    # The loaded scenario is resolved: its TOML is complete and reads back to the same scenario without the base.
    text = sc.to_toml()
    assert "extends" not in text and "initial_offset_rtn_m = [0.0, -500.0, 0.0]" in text
    assert parse_scenario(tomllib.loads(text)).to_dict() == sc.to_dict()


def test_a_shipped_base_by_name_from_anywhere(tmp_path):
    path = _write(tmp_path, "mine.toml", 'extends = "vleo-250km"\n[scenario]\nname = "mine"\nseed = 9\n')
    sc, base = load_scenario(path), load_scenario("vleo-250km")
    assert sc.scenario.seed == 9 and sc.control == base.control and sc.plant == base.plant


@pytest.mark.parametrize(
    "files, fragment",
    [
        ({"a.toml": 'extends = "b.toml"\n[scenario]\nname = "a"\n', "b.toml": 'extends = "a.toml"\n'}, "a cycle"),
        ({"a.toml": 'extends = "a.toml"\n[scenario]\nname = "a"\n'}, "a cycle (a.toml -> a.toml)"),
        ({"a.toml": 'extends = "vleo-999km"\n'}, "extends: 'vleo-999km' is not a shipped scenario (commissioning"),
        ({"a.toml": 'extends = "missing.toml"\n'}, "extends: 'missing.toml': no such scenario file"),
        ({"a.toml": "extends = 3\n"}, "extends: 3 must be a shipped scenario's name"),
        ({"a.toml": 'extends = "b.toml"\n', "b.toml": "[orbit\n"}, "not valid TOML"),
        ({"a.toml": 'extends = "b.toml"\n[orbit]\naltitude_km = 50.0\n', "b.toml": "[sensor]\n"}, "altitude_km: 50.0"),
    ],
)
def test_bad_extends_are_clear_errors_naming_the_file(tmp_path, files, fragment):
    for name, text in files.items():
        _write(tmp_path, name, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "a.toml")
    message = str(info.value)
    assert fragment in message and str(tmp_path) in message


def test_an_error_in_a_variant_says_where_its_other_keys_come_from(tmp_path, capsys):
    _write(tmp_path, "base.toml", "[orbit]\naltitude_km = 50.0\n")
    child = _write(tmp_path, "child.toml", 'extends = "base.toml"\n[scenario]\nseed = 2\n')
    assert main(["run", str(child), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "child.toml: orbit.altitude_km: 50.0 is below the minimum 100" in err
    assert f"child.toml extends {tmp_path / 'base.toml'}: a key the file does not give comes from there" in err


def test_the_docs_check_command_tells_a_stale_page(tmp_path, monkeypatch, capsys):
    import cosim.config.keys as keys

    assert keys.main(["--check"]) == 0
    stale = tmp_path / "scenario-keys.md"
    stale.write_text("# Scenario keys\n")
    monkeypatch.setattr(keys, "DOC_PATH", stale)
    assert keys.main(["--check"]) == 1 and "differs from the schema" in capsys.readouterr().out
    assert keys.main(["--write"]) == 0 and stale.read_text() == markdown()


def test_extends_is_for_files_not_documents():
    with pytest.raises(ScenarioError, match="extends: resolved when a scenario file is loaded"):
        parse_scenario({"extends": "vleo-250km"})


def test_the_scenario_modules_stay_small():
    """The scenario is split by job (cosim/config/) so that no module grows past the house's 700 lines."""
    root = Path(__file__).resolve().parents[1] / "cosim"
    files = sorted((root / "config").glob("*.py"))  # the facade is the package's __init__
    lengths = {p.name: len(p.read_text(encoding="utf-8").splitlines()) for p in files}
    assert len(lengths) >= 8 and max(lengths.values()) <= 700, lengths
