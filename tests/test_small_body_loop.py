"""The same loop, assembly and CLI run the small body: commissioning learns its field, operations hold station.

A short version of the shipped study (``benchmarks/small_body_station_keeping.py``): the eros-terminator
scenario through ``orbit-cosim run``, its two days of commissioning and then 3 h of station keeping (instead
of 24 h, from the station itself: no approach offset), both modes. What is checked is learned from the
landmark fixes (the flight software was given GM 1 % off and no harmonics), against the mesh's exact
coefficients, an independent reference.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from controllers.kernel.small_body_library import gravity_field
from cosim.cli import main

SHORT = [
    "--duration",
    "3",
    "--set",
    "orbit.initial_offset_rtn_m=[0.0, 0.0, 0.0]",
    "--set",
    "orbit.approach_h=1.0",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, smallbody_fmu3):
    out = tmp_path_factory.mktemp("small-body-run")
    code = main(["run", "eros-terminator", "--plant", str(smallbody_fmu3), "--out", str(out), "--quiet", *SHORT])
    assert code in (0, None)
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    return folder


def test_the_cli_runs_the_small_body_scenario_to_the_end(run_dir):
    info = json.loads((run_dir / "metrics.json").read_text())
    assert info["run"]["complete"] is True
    assert {"adaptive", "fixed"} <= set(info)
    assert (run_dir / "recording.rrd").stat().st_size > 0


def test_both_modes_hold_the_terminator_orbit(run_dir):
    """Station kept within metres: the landmark navigation's error (~0.7 m rms) plus what the NMPC lets go.
    The fuel is not judged here (three hours; the floor is the SRP's 0.6 mm/s): the study reports it."""
    info = json.loads((run_dir / "metrics.json").read_text())
    for mode, m in ((k, info[k]) for k in ("adaptive", "fixed")):
        assert m["station_kept"], mode
        assert m["mean_position_error_after_approach_m"] < 5.0, (mode, m["mean_position_error_after_approach_m"])
        assert m["rms_navigation_position_error_m"] < 2.0, mode
        assert m["nmpc_failures"] == 0, mode


def test_commissioning_learns_the_field_from_landmark_fixes(smallbody_fmu3):
    """GM to 0.1 % from a prior 1 % off, C20 and C22 to 2 % of the polyhedron's own coefficients."""
    from cosim.runner import run_commissioning
    from cosim.world.small_body import mesh_constants

    result = run_commissioning("eros-terminator", plant=smallbody_fmu3)
    learned = gravity_field(result.model)
    truth = mesh_constants()
    assert abs(learned["mu"] / truth.mu - 1.0) < 1e-3
    assert abs(learned["C20"] / truth.c20 - 1.0) < 0.02
    assert abs(learned["C22"] / truth.c22 - 1.0) < 0.02
    # and the prior really was 1 % off: the learned GM is not the given one
    given = -result.model.library.units.mu
    assert abs(learned["mu"] / -given - 1.0) > 5e-3
    assert np.isfinite(result.selection.model.coefficients).all()


@pytest.fixture(scope="module")
def hovering_commissioning(smallbody_fmu3):
    from cosim.runner import run_commissioning

    return run_commissioning("eros-hovering", plant=smallbody_fmu3)


def _hover(smallbody_fmu3, commissioning, tmp_path, **overrides):
    from cosim.runner import run

    result = run(
        "eros-hovering",
        mode="adaptive",
        plant=smallbody_fmu3,
        duration_h=2.0,
        overrides=overrides,
        commissioning=commissioning,
        out_dir=tmp_path,
        progress=False,
        record=False,
    )
    return result.metrics["adaptive"]


def test_hovering_holds_the_body_fixed_point_at_its_floor(smallbody_fmu3, hovering_commissioning, tmp_path):
    """Thrust holds the point against gravity minus the centrifugal acceleration (9.4e-4 m/s^2 there): the
    delta-v is its floor within 2 % and the point is held to about the navigation error (0.6 m rms)."""
    m = _hover(smallbody_fmu3, hovering_commissioning, tmp_path)
    assert m.station_kept and m.nmpc_failures == 0
    assert m.mean_position_error_after_approach_m < 1.5
    assert 1.0 <= m.delta_v_floor_ratio_after_approach < 1.02
    assert m.delta_v_floor_after_approach_m_s > 3.0  # ~9.4e-4 m/s^2 over an hour: a real floor
    # One point of the field: the terms' fields there are nearly collinear (condition ~1e13), so the truth
    # projection is "not determined" for every gravitational term, never a number
    report = m.identification
    assert report["projection_condition_number"] > 1e8
    for name in ("gravity", "c20", "c22", "c40", "c42", "c44"):
        assert report["terms"][name]["truth_projection"] is None, name
        assert report["terms"][name]["truth_projection_note"].startswith("not determined"), name


def test_without_the_offset_free_hold_the_nmpc_sags_toward_the_body(smallbody_fmu3, hovering_commissioning, tmp_path):
    """Priced on the whole thrust, with no known disturbance, the NMPC trades position for thrust: metres."""
    held = _hover(smallbody_fmu3, hovering_commissioning, tmp_path)
    sagged = _hover(
        smallbody_fmu3,
        hovering_commissioning,
        tmp_path,
        **{"guidance.feedforward": False, "guidance.empirical_prediction": "off"},
    )
    assert sagged.mean_position_error_after_approach_m > held.mean_position_error_after_approach_m + 1.0


@pytest.fixture(scope="module")
def terminator_commissioning(smallbody_fmu3):
    from cosim.runner import run_commissioning

    return run_commissioning("eros-terminator", plant=smallbody_fmu3)


def test_the_in_flight_field_estimate_runs_in_the_adaptive_mode_only(
    smallbody_fmu3, terminator_commissioning, tmp_path
):
    """navigation.field_estimation_degree: the adaptive mode solves the batch every interval over every fix
    so far (they fit to the 1 m noise), and the fixed mode never does; sigma_m stays the scenario's while the
    estimate is not yet fed (its formal error ahead above sigma_m: hours before the orbit's geometry repeats)."""
    from cosim.runner import run

    result = run(
        "eros-terminator",
        mode="both",
        plant=smallbody_fmu3,
        duration_h=2.5,
        overrides={
            "navigation.field_estimation_degree": 4,
            "navigation.field_estimation_start_h": 1.0,
            "navigation.field_estimation_interval_h": 0.75,
        },
        commissioning=terminator_commissioning,
        out_dir=tmp_path,
        progress=False,
        record=False,
        parallel=False,
    )
    solves = [e for e in result.series["adaptive"].events if e.kind == "field_estimate"]
    assert [round(e.time_s) for e in solves] == [3600, 6300]
    assert not [e for e in result.series["fixed"].events if e.kind.startswith("field_estimate")]
    sigma_m = result.scenario.navigation.unmodelled_acceleration_sigma_m_s2
    for e in solves:
        v = e.values
        assert 0.8 < v["residual_rms_m"] < 1.2 and v["n_fixes"] > 300
        assert np.isfinite(v["delta_c"]).all() and v["formal_sigma_m_s2"] > 0.0
        assert v["fed"] or v["sigma_m_s2"] == sigma_m
        assert v["sigma_m_s2"] <= sigma_m
    assert solves[1].values["n_fixes"] > solves[0].values["n_fixes"]
    assert result.metrics["adaptive"].complete and result.metrics["adaptive"].nmpc_failures == 0
