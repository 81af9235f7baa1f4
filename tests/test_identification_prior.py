"""Acceptance tests of issue 11: identification learns J2 from the measurements, not from the filter's prior.

The truth is the FMU (gravity + J2 + drag, 250 km, 51.6 deg, 12 h); the filter sees only GNSS fixes at
sigma_r = 1 m, and identification regresses on its a_natural (prior + empirical part).
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.identification_accuracy import (
    TWO_BODY_DMC,
    fmu_truth,
    identify,
    library,
    navigate,
    prior_model,
    theory,
)
from cosim.config import ScenarioError, load_scenario
from cosim.master.assembly import Mission
from cosim.outputs.identification_report import identification_report


@pytest.fixture(scope="module")
def inclined_truth(truth_fmu3):
    return fmu_truth(truth_fmu3, 51.6, hours=12.0)


def _identified_j2(truth, model) -> float:
    lib = library()
    states, accel = navigate(truth, 1.0, model, TWO_BODY_DMC, seed=2)
    result = identify(lib, states, accel)
    assert "j2" in result.selected.terms, result.table()
    return float(np.ravel(result.model.coefficient("j2"))[0])


def test_two_body_prior_learns_j2_from_the_fixes(inclined_truth):
    lib = library()
    model = prior_model(lib, "two-body")
    assert "j2" not in {t.name for t, on in zip(lib.terms, model.active, strict=True) if on}
    j2 = _identified_j2(inclined_truth, model)
    assert abs(j2 / theory(lib)["j2"] - 1.0) < 5e-3


def test_a_prior_with_a_wrong_j2_is_corrected_by_the_data(inclined_truth):
    # The circularity of issue 11: a prior at 0.9 x J2 came back 10 % low. The empirical part must carry
    # the missing tenth into a_natural.
    lib = library()
    j2 = _identified_j2(inclined_truth, prior_model(lib, "known-field", j2_scale=0.9))
    assert abs(j2 / theory(lib)["j2"] - 1.0) < 5e-3


def test_prior_key_is_validated():
    sc = load_scenario("vleo-250km")
    with pytest.raises(ScenarioError) as bad:
        sc.replace({"navigation.prior": "fixed"})
    assert any(p.startswith("navigation.prior:") for p in bad.value.problems)
    for old in ("navigation.force_model", "navigation.reference_gravity"):
        with pytest.raises(ScenarioError) as renamed:
            sc.replace({old: "fixed" if old.endswith("model") else False})
        assert any(p.startswith(old) and "navigation.prior" in p for p in renamed.value.problems)
    with pytest.raises(ScenarioError) as degree:
        sc.replace({"navigation.prior": "two-body", "navigation.known_field_degree": 2})
    assert any(p.startswith("navigation.known_field_degree") for p in degree.value.problems)


class _Record:
    def __init__(self, t, x, a, coefficients):
        self.time_s, self.r_true, self.v_true, self.a_natural_true = t, x[:3], x[3:], a
        self.coefficients = coefficients


class _Series:
    """What the report reads of a mode's series: its records, and the flight software's statement of what the
    fixes determined (None: identification did not run on the fixes, as for a fixed model)."""

    def __init__(self, records, information_share=None):
        self.records = records
        self.information_share = information_share

    def __len__(self):
        return len(self.records)


def test_prior_key_changes_what_the_report_marks_as_given(tmp_path):
    sc = load_scenario("vleo-250km")
    lib = Mission.assemble(sc, tmp_path / "none.fmu").library
    coefficients = np.zeros(lib.n_coefficients)
    for name, value in (("gravity", -1.0), ("j2", 1.6e-3), ("drag", -5e-6)):
        coefficients[lib.index(name)] = value
    x = np.array([6.628e6, 0.0, 0.0, 0.0, 7.7e3, 0.1])
    series = _Series([_Record(60.0 * k, x, np.array([-9.1, 0.0, -1e-5]), coefficients) for k in range(3)])
    learned = {}
    for prior in ("known-field", "two-body"):
        mission = Mission.assemble(sc.replace({"navigation.prior": prior}), tmp_path / "none.fmu")
        report = identification_report(series, lib, mission.theory, mission.prior_terms(None), 0.0)
        learned[prior] = {k: t["learned_from_data"] for k, t in report["terms"].items()}
    assert learned["known-field"] == {"gravity": False, "j2": False, "drag": True}
    assert learned["two-body"] == {"gravity": False, "j2": True, "drag": True}


def test_learning_from_the_fixes_reports_what_the_fixes_determined(tmp_path):
    """With identification on the fixes, the report takes the flight software's own statement: a coefficient
    whose certainty came at least 90 % from the fixes is learned, one the fixes hardly informed (J2 against
    gravity on an equatorial circle) is not determined, and a term not estimated at all is the prior's."""
    sc = load_scenario("vleo-250km")
    lib = Mission.assemble(sc, tmp_path / "none.fmu").library
    coefficients = np.zeros(lib.n_coefficients)
    for name, value in (("gravity", -1.0), ("j2", 1.6e-3), ("drag", -5e-6)):
        coefficients[lib.index(name)] = value
    x = np.array([6.628e6, 0.0, 0.0, 0.0, 7.7e3, 0.1])
    records = [_Record(60.0 * k, x, np.array([-9.1, 0.0, -1e-5]), coefficients) for k in range(3)]
    series = _Series(records, information_share={"j2": 0.5, "drag": 0.995})  # gravity not estimated
    report = identification_report(series, lib, Mission.assemble(sc, tmp_path / "none.fmu").theory, set(), 0.0)
    sources = {k: t["source"] for k, t in report["terms"].items()}
    assert sources == {
        "gravity": "given by the navigation prior",
        "j2": "not determined by the fixes",
        "drag": "learned from the fixes",
    }
    assert [t["learned_from_data"] for t in report["terms"].values()] == [False, False, True]
