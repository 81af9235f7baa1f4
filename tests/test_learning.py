"""Learning through the pipeline as it ships: short versions of the learning goals, run by ``cosim.run``.

The truth is the FMU; the checks hold the deployed model against the theory (J2) and against the truth's own
drag projected onto the library's drag field along the flown trajectory (never the filter's estimate).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cosim
from controllers.identification.sindy import TermProjection
from cosim.master.assembly import Mission

SHORT = Path(__file__).parent / "data" / "short-250km.toml"
INCLINED = {"orbit.inclination_deg": 51.6, "commissioning.inclination_deg": 51.6}


def _run(tmp_path, truth_fmu3, duration_h: float, **overrides):
    return cosim.run(
        SHORT,
        mode="adaptive",
        plant=truth_fmu3,
        out_dir=tmp_path,
        duration_h=duration_h,
        overrides=overrides,
        progress=False,
        record=False,
        report=False,
    )


def _drag_projection(result, t0_s: float, t1_s: float) -> float:
    """The truth's drag projected onto the library's drag field over the records in [t0, t1]."""
    library = Mission.assemble(result.scenario, Path("unused.fmu")).library
    records = [r for r in result.series["adaptive"].records if t0_s <= r.time_s <= t1_s]
    states = np.array([np.concatenate([r.r_true, r.v_true]) for r in records])
    drag = np.array([r.a_nongravitational_true for r in records])
    return TermProjection.of(library, "drag", states, drag).coefficient


@pytest.mark.slow
@pytest.mark.parametrize(
    "prior", [{"navigation.prior": "two-body"}, {"navigation.prior": "deployed", "navigation.prior_j2_scale": 0.9}]
)
def test_j2_and_drag_come_from_the_fixes_whatever_the_prior(tmp_path, truth_fmu3, prior):
    """A two-body prior (no J2 in the commissioning filter) and a deployed prior whose J2 is 10 % low: after
    3 h the deployed J2 is within 0.5 % of theory and drag within 5 % of the truth's projection, both learned
    from the fixes, and the navigation never diverged (a 10 % J2 error is 1.4e-3 m/s^2 at 250 km, which the
    floor sigma_m could not follow)."""
    result = _run(tmp_path, truth_fmu3, 3.0, **INCLINED, **prior)
    metrics, series = result.metrics["adaptive"], result.series["adaptive"]
    terms = metrics.identification["terms"]
    assert metrics.accepted_model_updates >= 1
    assert terms["j2"]["identified"] == pytest.approx(terms["j2"]["theory"], rel=5e-3)
    assert terms["drag"]["identified"] == pytest.approx(_drag_projection(result, 0.0, 3.0 * 3600.0), rel=0.05)
    assert terms["j2"]["learned_from_data"] and terms["drag"]["learned_from_data"]
    assert terms["j2"]["source"] == "learned from the fixes"
    assert series.event_counts["navigation_divergence_reset"] == 0
    # the recursion's covariance stays within the prior's: the trace of the normalised one at most the
    # number of estimated coefficients (five), without a cap
    trace = series.column("covariance_trace")
    assert np.nanmax(trace) <= 5.0 + 1e-9


@pytest.mark.slow
def test_a_storm_is_followed_within_three_hours(tmp_path, truth_fmu3):
    """The density doubles at 2 h: the change is detected (by the navigation's shadow filter, or by the arc's
    move of the drag beyond what an unchanged force allows), the drag is reopened, and the deployed drag is
    within 10 % of the truth's storm-time projection before 5 h (the quiet deployment at 1.5 h is half of it)."""
    storm = {"space_weather": [{"start_h": 2.0, "end_h": 10.0, "density_scale": 2.0}]}
    result = _run(tmp_path, truth_fmu3, 5.0, **storm)
    series = result.series["adaptive"]
    counts = series.event_counts
    assert counts["identification_change_detected"] + counts["identification_reopened"] >= 1
    storm_drag = _drag_projection(result, 2.0 * 3600.0, 5.0 * 3600.0)
    updates = [(t, c[2]) for t, c in series.model_updates]  # (time, drag coefficient)
    within = [t for t, drag in updates if t >= 2.0 * 3600.0 and abs(drag / storm_drag - 1.0) <= 0.10]
    assert within and within[0] <= 5.0 * 3600.0, updates
    assert np.nanmax(series.column("covariance_trace")) <= 5.0 + 1e-9
