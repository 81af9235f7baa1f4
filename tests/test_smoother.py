"""The Rauch-Tung-Striebel smoother over the navigation filter's record, and what it gives identification.

Truth: the FMU (gravity + J2 + drag, 250 km, 51.6 deg, 12 h, fixes every 10 s at sigma_r = 1 m); the
filter flies a two-body prior, so J2 and drag are both in its empirical acceleration.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.identification_accuracy import (
    SETTLING_S,
    TWO_BODY_DMC,
    fmu_truth,
    identify,
    library,
    prior_model,
    theory,
)
from controllers.kernel.frames import rtn_basis
from controllers.navigation import NavigationFilter, two_body_j2_model
from controllers.navigation.smoother import rts_smooth
from cosim.config import ScenarioError, load_scenario
from cosim.world.sensor import GnssSensor, SensorConfig


@pytest.fixture(scope="module")
def truth(truth_fmu3):
    return fmu_truth(truth_fmu3, 51.6, hours=12.0)


@pytest.fixture(scope="module")
def two_body_run(truth):
    """The filter (two-body prior) over the fixes, recording; its estimates and the smoothed record."""
    nav = NavigationFilter(TWO_BODY_DMC, force_model=prior_model(library(), "two-body"))
    nav.record_history()
    sensor = GnssSensor(SensorConfig(position_sigma=1.0, velocity_sigma=0.01), seed=2)
    estimates = [nav.step(sensor.measure(t, x[:3], x[3:])) for t, x in zip(truth.t, truth.x, strict=True)]
    return nav, estimates, rts_smooth(nav)


def _along_track_bias(truth, a_natural) -> float:
    keep = truth.t >= SETTLING_S
    along = rtn_basis(truth.x[keep, :3], truth.x[keep, 3:])[:, 1, :]
    return float(np.mean(np.einsum("nj,nj->n", along, a_natural[keep] - truth.a_natural[keep])))


def test_smoothed_estimates_let_identification_learn_j2_and_drag_from_a_two_body_prior(truth, two_body_run):
    """Issue 11's goal at sigma_r = 1 m on the inclined orbit with a two-body prior: c_J2 within 0.1 % and
    c_drag within 1 % of theory. Drag is 5.1e-5 m/s^2 along track; the smoothed estimates' mean
    along-track error must be a small fraction of it (2 %: 1e-6 m/s^2)."""
    _, _, smoothed = two_body_run
    assert abs(_along_track_bias(truth, smoothed.a_natural)) < 1e-6
    keep = truth.t >= SETTLING_S
    lib = library()
    result = identify(lib, smoothed.x[keep], smoothed.a_natural[keep])
    assert {"gravity", "j2", "drag"} <= set(result.selected.terms), result.table()
    c = theory(lib)
    for term, tolerance in (("j2", 1e-3), ("drag", 1e-2)):
        value = float(np.ravel(result.model.coefficient(term))[0])
        assert abs(value / c[term] - 1.0) < tolerance, (term, value, c[term])


def test_smoothing_narrows_the_covariance_and_ends_on_the_filter(truth, two_body_run):
    """P_k|n <= P_k|k (it conditions on more fixes), with equality and the same state at the last epoch; and the
    smoothed positions are closer to the truth than the filtered ones."""
    _, estimates, smoothed = two_body_run
    filtered_x = np.array([e.x for e in estimates])
    filtered_p = np.array([e.P for e in estimates])
    np.testing.assert_allclose(smoothed.x[-1], filtered_x[-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(smoothed.covariance[-1], filtered_p[-1], rtol=1e-12, atol=0)
    difference = filtered_p[1:-1] - smoothed.covariance[1:-1]
    assert np.linalg.eigvalsh(0.5 * (difference + np.swapaxes(difference, 1, 2))).min() > -1e-9
    keep = truth.t >= SETTLING_S
    rms = {
        name: float(np.sqrt(np.mean(np.sum((x[keep, :3] - truth.x[keep, :3]) ** 2, axis=1))))
        for name, x in (("filtered", filtered_x), ("smoothed", smoothed.x))
    }
    assert rms["smoothed"] < 0.8 * rms["filtered"], rms


def test_smoothed_position_covariance_is_not_optimistic(truth, two_body_run):
    """The smoothed position NEES (3 dof) averaged over the settled record is at most 3 (the tuning is
    conservative: sigma_m is the RMS of everything the two-body model misses)."""
    _, _, smoothed = two_body_run
    keep = truth.t >= SETTLING_S
    err = smoothed.x[keep, :3] - truth.x[keep, :3]
    nees = np.einsum("ki,ki->k", err, np.linalg.solve(smoothed.covariance[keep, :3, :3], err[..., None])[..., 0])
    assert 0.3 < float(np.mean(nees)) < 3.0


def test_a_model_change_and_a_gap_split_the_record_into_stretches(truth):
    """The smoother never runs across a force-model change (the empirical state jumps there) or an epoch
    without an estimate: each stretch ends on the filter's own estimate."""
    nav = NavigationFilter(TWO_BODY_DMC, force_model=prior_model(library(), "two-body"))
    nav.record_history()
    sensor = GnssSensor(SensorConfig(position_sigma=1.0, velocity_sigma=0.01), seed=3)
    estimates = []
    for k, (t, x) in enumerate(zip(truth.t[:600], truth.x[:600], strict=True)):
        if k == 300:
            nav.set_force_model(two_body_j2_model(library(), include_j2=True), t=t)
        estimates.append(nav.step(sensor.measure(t, x[:3], x[3:])))
    smoothed = rts_smooth(nav)
    assert smoothed.segments == 2
    np.testing.assert_allclose(smoothed.x[299], estimates[299].x, rtol=0, atol=1e-9)  # the end of stretch one
    assert not np.allclose(smoothed.x[298], estimates[298].x, rtol=0, atol=1e-6)  # smoothed inside it


def test_smoothing_without_a_record_is_an_error():
    with pytest.raises(ValueError, match="record_history"):
        rts_smooth(NavigationFilter())


def test_commissioning_estimates_key_is_validated():
    sc = load_scenario("vleo-250km")
    assert sc.commissioning.estimates == "smoothed"
    assert sc.replace({"commissioning.estimates": "filtered"}).commissioning.estimates == "filtered"
    with pytest.raises(ScenarioError) as bad:
        sc.replace({"commissioning.estimates": "averaged"})
    assert any(p.startswith("commissioning.estimates:") for p in bad.value.problems)


def test_the_transition_covers_predictions_between_fixes(truth):
    """A caller may predict between fixes (a thrust change mid-interval): the recorded Phi of the next epoch
    must span the whole interval, i.e. equal the one-call prediction's to the RK4 split's accuracy."""
    records = []
    for split in (False, True):
        nav = NavigationFilter(TWO_BODY_DMC, force_model=prior_model(library(), "two-body"))
        nav.record_history()
        sensor = GnssSensor(SensorConfig(position_sigma=1.0, velocity_sigma=0.01), seed=4)
        for k, (t, x) in enumerate(zip(truth.t[:40], truth.x[:40], strict=True)):
            if split and k == 30:
                nav.predict(t - 5.0)  # half way from the previous fix
            nav.step(sensor.measure(t, x[:3], x[3:]))
        records.append(nav.history)
    whole, split = (np.asarray(h.transition[30]) for h in records)
    # 10 s of dynamics (scaled units: 1 mm/s moves 1 cm in 10 s), not an identity or only the last 5 s
    assert np.abs(whole - np.eye(whole.shape[0])).max() > 1e-2
    np.testing.assert_allclose(split, whole, rtol=0, atol=1e-6 * np.abs(whole).max())
