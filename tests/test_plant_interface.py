"""The plant interface as a contract: its one definition, the document made from it, and the pre-flight check
that refuses a plant which does not fit the scenario (exit status 2, nothing written)."""

from __future__ import annotations

import re
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import EXIT_BAD_INPUT, main
from cosim.config import load_scenario, shipped_scenarios
from cosim.master.bodies import EarthBody
from cosim.world.model_description import resolve_slots
from cosim.world.plant import REQUIRED_OUTPUTS, PlantOutputs
from cosim.world.plant_interface import (
    INTERFACE,
    FmuInterfaceError,
    PlantMismatchError,
    check_plant,
    markdown_table,
    read_model_description,
)

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "plant-interface.md"
CONTRACT = {v.name: v for v in INTERFACE}
SMALL_BODY_ONLY = {"r_bf", "sun_direction", "rotation_angle", "sun_distance", "c20", "c22", "gravity_model"}


def _edited(source: Path, target: Path, edit) -> Path:
    """A copy of an FMU archive with its modelDescription.xml passed through ``edit(text) -> text``."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return target


def _without(*variables: str):
    """Remove FMI 3.0 variables (and their model-structure entries) from a model description."""

    def edit(text: str) -> str:
        for name in variables:
            match = re.search(
                rf'<(\w+) name="{name}"[^>]*?valueReference="(\d+)"[^>]*?(/>|>.*?</\1>)', text, flags=re.S
            )
            assert match, name
            text = text.replace(match.group(0), "")
            text = re.sub(rf'<(Output|InitialUnknown) valueReference="{match.group(2)}"/>', "", text)
        return text

    return edit


def _replace(old: str, new: str):
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)

    return edit


# --- the one definition and its document -------------------------------------------------------------------
def test_the_document_lists_the_contract_as_the_code_defines_it():
    text = DOC.read_text(encoding="utf-8")
    table = text.split("<!-- plant-interface:begin -->\n", 1)[1].split("\n<!-- plant-interface:end -->", 1)[0]
    assert table == markdown_table(), "docs/plant-interface.md is stale: paste `python -m cosim.world.plant_interface`"
    for var in INTERFACE:
        assert var.unit is None or var.unit in {
            "m",
            "m/s",
            "m/s2",
            "m2",
            "m2/s2",
            "m3/s2",
            "kg",
            "kg/m3",
            "s",
            "rad",
            "rad/s",
        }


def test_the_adapter_reads_the_required_outputs_in_the_layout_of_plant_outputs():
    # PlantOutputs' properties index one buffer: r 0:3, v 3:6, a_natural 6:9, a_drag 9:12, a_srp 12:15, then scalars.
    assert list(REQUIRED_OUTPUTS.items()) == [
        ("r", 3),
        ("v", 3),
        ("a_natural", 3),
        ("a_drag", 3),
        ("a_srp", 3),
        ("altitude", 1),
        ("density", 1),
        ("mass", 1),
        ("delta_v", 1),
    ]
    values = np.arange(19.0)
    out = PlantOutputs(0.0, values, {})
    assert out.a_srp.tolist() == [12.0, 13.0, 14.0] and out.delta_v == 18.0


@pytest.mark.parametrize("fmi", [3, 2])
def test_the_built_in_plants_declare_every_contract_variable_as_the_contract_says(fmi, request):
    """The C plants are the reference implementation: causality, variability, type, size and unit agree, and
    the Earth plant has every variable but the small body's."""
    for model, scenario in (("truth", "vleo-sso"), ("smallbody", "eros-terminator")):
        path = request.getfixturevalue(f"{model}_fmu{fmi}")
        slots = resolve_slots(read_model_description(path))
        for name, var in CONTRACT.items():
            slot = slots.get(name)
            if slot is None:
                assert model == "smallbody" or name in SMALL_BODY_ONLY, f"{path.name} lacks {name}"
                continue
            assert (slot.causality, slot.variability, slot.size) == (var.causality, var.variabilities[0], var.size)
            assert slot.type in {"Float64": ("Float64", "Real"), "Int32": ("Int32", "Integer")}.get(
                var.type, (var.type,)
            )
            assert slot.unit == var.unit, (path.name, name, slot.unit, var.unit)
        check_plant(path, load_scenario(scenario))


def test_every_parameter_the_assembly_writes_is_in_the_contract(smallbody_fmu3):
    from cosim.master.assembly import Mission

    parameters = set()
    for name in shipped_scenarios():
        sc = load_scenario(name)
        if sc.plant.body == "earth":
            body = EarthBody(sc)
            state = body.commissioning_state()
            parameters |= set(body.plant_parameters(state, commissioning=True))
            parameters |= set(body.plant_parameters(state, commissioning=False))
        else:
            mission = Mission.assemble(sc, smallbody_fmu3)
            parameters |= set(mission.plant_parameters(mission.reference_start(), commissioning=False))
    parameters |= {"gravity_model", "epoch_jd"}  # written by SmallBody.from_plant when the body is read
    contract = {v.name for v in INTERFACE if v.kind == "parameter"}
    assert parameters <= contract, parameters - contract
    assert contract - parameters == set(), "the contract lists parameters nobody writes"


# --- refusals before anything flies -------------------------------------------------------------------------
def test_a_plant_for_another_body_is_refused_at_once_and_leaves_nothing(tmp_path, smallbody_fmu3):
    """The issue's case: the SmallBodyTruth FMU on vleo-250km (it used to fly commissioning and fail late)."""
    out = tmp_path / "out"
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "run", "vleo-250km", "--plant", str(smallbody_fmu3), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    elapsed = time.perf_counter() - started  # printed, not asserted: wall time on a shared machine is noise
    print(f"refused in {elapsed:.2f} s")
    assert done.returncode == EXIT_BAD_INPUT, done.stderr
    err = done.stderr
    assert str(smallbody_fmu3) in err and "vleo-250km" in err
    for name in ("gravity_degree", "gravity_order", "enable_drag", "drag_coefficient", "drag_area", "density_model"):
        assert name in err
    assert "not an Earth plant" in err and "mu = 446300" in err
    assert "Traceback" not in err and "commissioning:" not in err and "NMPC" not in err
    assert not out.exists()


def test_an_earth_plant_is_refused_by_a_small_body_scenario(tmp_path, capsys, truth_fmu2):
    assert main(["run", "eros-terminator", "--plant", str(truth_fmu2), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "eros-terminator" in err and "r_bf, sun_direction, rotation_angle, sun_distance, c20, c22" in err
    assert not (tmp_path / "out").exists()


def test_the_run_api_refuses_before_it_writes(tmp_path, smallbody_fmu3):
    import cosim

    with pytest.raises(PlantMismatchError, match="does not fit scenario vleo-250km"):
        cosim.run("vleo-250km", plant=smallbody_fmu3, out_dir=tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_drag_asked_of_a_plant_without_drag_variables_is_refused(tmp_path, truth_fmu3):
    plain = _edited(truth_fmu3, tmp_path / "no-drag.fmu", _without("drag_area", "enable_drag"))
    sc = load_scenario("vleo-250km")
    with pytest.raises(PlantMismatchError) as info:
        check_plant(plain, sc)
    assert "missing enable_drag, drag_area: required when drag is on" in str(info.value)
    check_plant(plain, sc.replace({"plant.enable_drag": False, "commissioning.enable_drag": False}))


def test_space_weather_needs_the_density_scale_input(tmp_path, truth_fmu3):
    plain = _edited(truth_fmu3, tmp_path / "no-scale.fmu", _without("density_scale"))
    check_plant(plain, load_scenario("vleo-250km"))
    with pytest.raises(
        PlantMismatchError, match=r"missing density_scale: required when the scenario has \[\[space_weather"
    ):
        check_plant(plain, load_scenario("vleo-storm"))


@pytest.mark.parametrize(
    "edit, expected",
    [
        (
            _replace('description="Position, ECI" unit="m"', 'description="Position, ECI" unit="m/s"'),
            "'r' has the unit 'm/s'",
        ),
        (
            _replace(
                'name="altitude" valueReference="10" causality="output"',
                'name="altitude" valueReference="10" causality="local"',
            ),
            "'altitude' has causality 'local', expected 'output'",
        ),
        (_replace('start="398600441500000.0"', 'start="398600441500.0"'), "not an Earth plant"),
        (
            lambda t: re.sub(
                r'(name="mu" [^>]*?)variability="constant"([^>]*?) start="[^"]*"', r'\1variability="continuous"\2', t
            ),
            "'mu' has variability 'continuous', expected 'constant'",
        ),
    ],
    ids=["unit", "causality", "earth-gm", "variability"],
)
def test_present_variables_must_match_the_contract(tmp_path, truth_fmu3, edit, expected):
    bad = _edited(truth_fmu3, tmp_path / "bad.fmu", edit)
    with pytest.raises(PlantMismatchError) as info:
        check_plant(bad, load_scenario("vleo-250km"))
    assert expected in str(info.value) and str(bad) in str(info.value)


@pytest.mark.parametrize(
    "fmi, edit, expected",
    [
        (
            3,
            _replace('<Output valueReference="7"/>', '<Output valueReference="77"/>'),
            '<Output valueReference="77"> in <ModelStructure> names no variable',
        ),
        (
            3,
            _replace('name="v" valueReference="4"', 'name="v" valueReference="3"'),
            "value reference 3 is given to r, v",
        ),
        (
            3,
            _replace('<Dimension start="3"/>', '<Dimension valueReference="7"/>'),
            "'u' has <Dimension valueReference=\"7\">, which names 'a_drag', not an integer with a start",
        ),
        (2, _replace('<Unknown index="7"/>', '<Unknown index="700"/>'), '<Unknown index="700"> in <ModelStructure>'),
        (
            2,
            _replace('name="r[2]" valueReference="31"', 'name="r[2]" valueReference="30"'),
            "value reference 30 is given to r[1], r[2]",
        ),
        (
            2,
            lambda t: re.sub(r'<ScalarVariable name="r\[2\]".*?</ScalarVariable>', "", t, flags=re.S),
            "the array 'r' has the elements [1, 3]",
        ),
    ],
    ids=["fmi3-structure", "fmi3-duplicate", "fmi3-dimension", "fmi2-index", "fmi2-alias", "fmi2-array"],
)
def test_an_inconsistent_model_description_is_named_not_a_key_error(tmp_path, capsys, request, fmi, edit, expected):
    bad = _edited(request.getfixturevalue(f"truth_fmu{fmi}"), tmp_path / "bad.fmu", edit)
    out = tmp_path / "out"
    assert main(["run", "vleo-250km", "--plant", str(bad), "--out", str(out), "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"the modelDescription.xml of {bad} cannot be used" in err and expected in err, err
    assert "KeyError" not in err and "Traceback" not in err and not out.exists()
    with pytest.raises(FmuInterfaceError, match="cannot be used"):
        from cosim.world.plant import FmuPlant

        FmuPlant(bad)
