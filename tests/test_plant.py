"""The Python plant adapter: interface checks, parameters, outputs, instances, lifecycle."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract

from cosim.world.plant import (
    REQUIRED_OUTPUTS,
    FmuInterfaceError,
    FmuPlant,
    PlantError,
    PlantParameterError,
)

NO_PERTURBATIONS = dict(enable_srp=False, enable_third_body=False, gravity_degree=2, gravity_order=0)

_MINIMAL_FMI3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Broken" instantiationToken="{{0}}">
  <CoSimulation modelIdentifier="Broken"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="r" valueReference="1" causality="output" variability="continuous"><Dimension start="3"/></Float64>
    <Float64 name="v" valueReference="2" causality="output" variability="continuous"/>
    <Float64 name="u" valueReference="3" causality="parameter" variability="fixed"
             start="0 0 0"><Dimension start="3"/></Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>
"""


def test_missing_and_wrong_variables_are_all_listed(tmp_path):
    (tmp_path / "modelDescription.xml").write_text(_MINIMAL_FMI3)
    with pytest.raises(FmuInterfaceError) as info:
        FmuPlant(tmp_path)
    message = str(info.value)
    assert "'u' has causality 'parameter', expected 'input'" in message
    assert "'v' is Float64[1], expected Float64[3]" in message
    for name in set(REQUIRED_OUTPUTS) - {"r", "v"}:
        assert f"missing output '{name}'" in message
    assert "'r'" not in message


def test_parameter_and_input_names_are_listed(truth_fmu3, truth_fmu2):
    for path in (truth_fmu3, truth_fmu2):
        with FmuPlant(path) as plant:
            assert {"r0", "v0", "mass0", "epoch_jd", "gravity_degree", "enable_drag"} <= set(plant.parameter_names)
            assert set(plant.input_names) == {"u", "density_scale"}
            assert "altitude" not in plant.parameter_names


def test_unknown_parameter_names_are_rejected_with_the_known_ones(truth_fmu3):
    with pytest.raises(PlantParameterError, match=r"unknown parameter\(s\) \['drag_coef'\].*drag_coefficient"):
        FmuPlant(truth_fmu3, {"drag_coef": 2.2})


@pytest.mark.parametrize(
    "parameters, match",
    [
        ({"r0": [1.0, 2.0]}, "'r0' needs 3 value"),
        ({"gravity_degree": 2.5}, "integer parameter"),
        ({"altitude": 1.0}, "causality 'output'"),
    ],
)
def test_badly_shaped_parameters_are_rejected(truth_fmu3, parameters, match):
    with pytest.raises(PlantParameterError, match=match):
        FmuPlant(truth_fmu3, parameters)


def test_invalid_parameter_values_fail_at_initialization(truth_fmu3):
    from cosim.world.plant import PlantStepError

    with pytest.raises(PlantStepError, match=r"gravity_order must be in 0 \.\.\. gravity_degree"):
        FmuPlant(truth_fmu3, {"gravity_degree": 2, "gravity_order": 3})


def test_outputs_right_after_initialization_hold_the_initial_state(truth_fmu3):
    r0, v0 = [7.0e6, 1.0e3, -2.0e3], [10.0, 7.4e3, 1.2e3]
    with FmuPlant(truth_fmu3, {"r0": r0, "v0": v0, "mass0": 321.0}) as plant:
        out = plant.outputs()
        assert plant.time == 0.0 and out.time == 0.0
        np.testing.assert_array_equal(out.r, r0)
        np.testing.assert_array_equal(out.v, v0)
        assert out.mass == 321.0 and out.delta_v == 0.0
        # the natural acceleration is the sum of its parts
        np.testing.assert_allclose(
            out.a_natural, out.a_gravity + out.a_drag + out.a_srp + out.a_third_body, rtol=1e-15, atol=1e-18
        )
        assert np.linalg.norm(out.a_gravity) == pytest.approx(3.986e14 / 7.0e6**2, rel=3e-3)


def test_outputs_are_copies_safe_to_keep(truth_fmu3):
    with FmuPlant(truth_fmu3, NO_PERTURBATIONS) as plant:
        first = plant.step(60.0, [0.0, 0.0, 0.0])
        kept = first.r.copy()
        second = plant.step(60.0, [0.0, 0.0, 0.0])
        np.testing.assert_array_equal(first.r, kept)
        assert np.linalg.norm(second.r - first.r) > 1e5  # 60 s at 7.7 km/s
        assert first.time == 60.0 and second.time == 120.0 == plant.time


def test_propagate_returns_arrays_with_the_initial_row(truth_fmu3):
    with FmuPlant(truth_fmu3, NO_PERTURBATIONS) as plant:
        start = plant.outputs()
        history = plant.propagate(5, 30.0)
    np.testing.assert_array_equal(history["time"], [0.0, 30.0, 60.0, 90.0, 120.0, 150.0])
    assert history["r"].shape == (6, 3) and history["altitude"].shape == (6,)
    np.testing.assert_array_equal(history["r"][0], start.r)
    assert set(REQUIRED_OUTPUTS) <= set(history)


def test_propagate_accepts_a_control_per_step(truth_fmu3):
    controls = np.zeros((4, 3))
    controls[2] = [1e-3, 0.0, 0.0]
    with FmuPlant(truth_fmu3, NO_PERTURBATIONS) as plant:
        history = plant.propagate(4, 10.0, controls)
    np.testing.assert_allclose(np.diff(history["delta_v"]), [0.0, 0.0, 1e-2, 0.0], atol=1e-15)


def test_independent_instances_do_not_interfere(truth_fmu3, truth_fmu2):
    low = dict(NO_PERTURBATIONS, r0=[6378137.0 + 300e3, 0.0, 0.0], v0=[0.0, 7725.8, 0.0])
    with FmuPlant(truth_fmu3, NO_PERTURBATIONS) as alone:
        reference = alone.propagate(10, 60.0)
    with FmuPlant(truth_fmu3, NO_PERTURBATIONS) as a, FmuPlant(truth_fmu3, low) as b, FmuPlant(truth_fmu2, low) as c:
        for _ in range(10):
            a.step(60.0, [0.0, 0.0, 0.0])
            b.step(60.0, [1e-4, 0.0, 0.0])
            c.step(60.0, [1e-4, 0.0, 0.0])
        np.testing.assert_array_equal(a.outputs().r, reference["r"][-1])
        np.testing.assert_array_equal(b.outputs().r, c.outputs().r)
        assert b.outputs().delta_v == pytest.approx(0.06, rel=1e-12)


def test_reset_applies_merged_parameters(truth_fmu3):
    with FmuPlant(truth_fmu3, dict(NO_PERTURBATIONS, mass0=500.0)) as plant:
        plant.step(60.0, [0.0, 0.0, 0.0])
        out = plant.reset({"drag_area": 20.0})
        assert plant.time == 0.0 and out.mass == 500.0
        assert plant.parameters["drag_area"] == 20.0 and plant.parameters["mass0"] == 500.0
        with pytest.raises(PlantParameterError):
            plant.reset({"not_a_parameter": 1.0})


def test_density_scale_none_keeps_the_last_value(truth_fmu3):
    with FmuPlant(truth_fmu3, NO_PERTURBATIONS) as plant:
        base = plant.step(1.0, [0.0, 0.0, 0.0]).density
        doubled = plant.step(1.0, [0.0, 0.0, 0.0], density_scale=2.0).density
        kept = plant.step(1.0, [0.0, 0.0, 0.0]).density
    assert doubled / base == pytest.approx(2.0, rel=1e-3) and kept / doubled == pytest.approx(1.0, rel=1e-3)


def test_read_constants_are_the_eigen_6s_values(truth_fmu3, truth_fmu2):
    for path in (truth_fmu3, truth_fmu2):
        with FmuPlant(path) as plant:
            c = plant.read_constants()
        assert c.mu == 3.986004415e14 and c.equatorial_radius == 6378136.46
        assert c.j2 == pytest.approx(math.sqrt(5.0) * 4.84165299820e-4, rel=1e-15)
        assert c.j3 == pytest.approx(-math.sqrt(7.0) * 9.57211326674e-7, rel=1e-15)
        assert c.rotation_rate == 7.292115e-5


def test_unpacked_directory_works_and_close_is_idempotent(truth_fmu3, tmp_path):
    unpacked = Path(extract(truth_fmu3, unzipdir=tmp_path / "unpacked"))
    plant = FmuPlant(unpacked, NO_PERTURBATIONS)
    plant.step(60.0, [0.0, 0.0, 0.0])
    plant.close()
    plant.close()
    with pytest.raises(PlantError, match="closed"):
        plant.reset()


def test_archive_copy_is_removed_on_close(truth_fmu3, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the archive is unpacked
    plant = FmuPlant(truth_fmu3)
    (temp_dir,) = tmp_path.glob("fmuplant-*")
    assert temp_dir.is_dir() and any(temp_dir.iterdir())
    plant.close()
    assert not temp_dir.exists()


def test_missing_path_is_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        FmuPlant(tmp_path / "nothing.fmu")
