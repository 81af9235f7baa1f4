"""The identification table's truth projection: a number only where the flown trajectory determines it."""

from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.kernel.library import default_library, default_terms
from controllers.kernel.orbits import circular_state
from controllers.kernel.units import EARTH
from cosim.outputs.identification_report import (
    PROJECTION_CONDITION_BOUND,
    format_identification,
    format_identification_markdown,
    identification_report,
)
from cosim.outputs.metrics import ModeMetrics, write_metrics_json

ALTITUDE_M = 250e3
# canonical gravity, J2 and drag of a 250 km orbit (the values need only be of the right size)
COEFFICIENTS = np.array([-1.0, 1.6e-3, -5e-6])


def _library():
    terms = tuple(t for t in default_terms() if t.name in ("gravity", "j2", "drag"))
    return default_library(EARTH.equatorial_radius + ALTITUDE_M, 45e3, terms=terms)


class _Series(SimpleNamespace):
    def __len__(self) -> int:
        return len(self.records)


def _series(library, inclination_deg: float, eccentric: bool) -> _Series:
    """A noise-free 'flight' (three revolutions; with ``eccentric`` a radius varying by 2 %) whose a_natural is
    the library's own field with COEFFICIENTS, so a determined projection must return them."""
    x0 = circular_state(ALTITUDE_M, inclination_deg)
    n = 300
    t = np.linspace(0.0, 3 * 5400.0, n)
    h = np.cross(x0[:3], x0[3:])
    h /= np.linalg.norm(h)
    e1 = x0[:3] / np.linalg.norm(x0[:3])
    e2 = np.cross(h, e1)
    u = 2 * math.pi * t / 5400.0
    radius = np.linalg.norm(x0[:3]) * (1.0 + (0.02 * np.sin(u / 3) if eccentric else np.zeros_like(u)))
    r = radius[:, None] * (np.cos(u)[:, None] * e1 + np.sin(u)[:, None] * e2)
    v = np.linalg.norm(x0[3:]) * (-np.sin(u)[:, None] * e1 + np.cos(u)[:, None] * e2)
    states = np.hstack([r, v])
    units = library.units
    theta = library.regression_matrix(units.state_to_canonical(states), units.time_to_canonical(t))
    a = units.acceleration_to_si((theta @ COEFFICIENTS).reshape(n, 3))
    records = [
        SimpleNamespace(time_s=t[k], r_true=r[k], v_true=v[k], a_natural_true=a[k], coefficients=COEFFICIENTS)
        for k in range(n)
    ]
    return _Series(records=records, information_share=None)


def _report(inclination_deg: float, eccentric: bool) -> dict:
    library = _library()
    return identification_report(
        _series(library, inclination_deg, eccentric), library, COEFFICIENTS, frozenset(), approach_s=0.0
    )


def test_a_collinear_split_is_not_determined():
    """On an equatorial circle the gravity and J2 fields are parallel with a constant ratio: their split is not
    determined (null, with the reason and the condition numbers), while drag (along track) keeps its number."""
    report = _report(0.0, eccentric=False)
    assert report["projection_condition_number"] > PROJECTION_CONDITION_BOUND
    terms = report["terms"]
    for name in ("gravity", "j2"):
        assert terms[name]["truth_projection"] is None
        assert terms[name]["truth_projection_condition_number"] > PROJECTION_CONDITION_BOUND
        note = terms[name]["truth_projection_note"]
        assert note.startswith("not determined") and "gravity, j2" in note and "1e+08" in note
    drag = terms["drag"]
    assert drag["truth_projection_condition_number"] < 10.0
    assert drag["truth_projection"] == pytest.approx(COEFFICIENTS[2], rel=1e-9)
    assert "truth_projection_note" not in drag


def test_a_determined_projection_is_the_truth():
    """Inclined and eccentric, every term is determined and the projection is the coefficients themselves."""
    report = _report(51.6, eccentric=True)
    assert report["projection_condition_number"] < PROJECTION_CONDITION_BOUND
    for k, (name, t) in enumerate(report["terms"].items()):
        assert t["truth_projection"] == pytest.approx(COEFFICIENTS[k], rel=1e-7), name
        assert "truth_projection_note" not in t


def test_the_tables_and_the_json_say_not_determined(tmp_path):
    report = _report(0.0, eccentric=False)
    console = format_identification({"adaptive": report}, ["adaptive"])
    rows = {line.split()[0]: line for line in console.splitlines()[2:]}
    assert "not determined" in rows["gravity"] and "not determined" in rows["j2"]
    assert "not determined" not in rows["drag"]
    assert "gravity, j2: not determined (the projection's condition number" in console and "above 1e+08" in console
    markdown = format_identification_markdown({"adaptive": report}, ["adaptive"])
    assert "| gravity | -1 | -1 | not determined |" in markdown and "| drag |" in markdown
    assert "gravity, j2: not determined (the projection's condition number" in markdown
    # metrics.json: null plus the reason and the condition numbers
    numbers = {f.name: math.nan for f in dataclasses.fields(ModeMetrics) if f.type in ("float", "int")}
    metrics = ModeMetrics(**numbers, mode="adaptive", complete=True, final_coefficients={}, identification=report)
    doc = json.loads(write_metrics_json(tmp_path / "metrics.json", {"adaptive": metrics}).read_text())
    gravity = doc["adaptive"]["identification"]["terms"]["gravity"]
    assert gravity["truth_projection"] is None and gravity["truth_projection_note"].startswith("not determined")
    assert gravity["truth_projection_condition_number"] > PROJECTION_CONDITION_BOUND
    assert doc["adaptive"]["identification"]["projection_condition_number"] > PROJECTION_CONDITION_BOUND
