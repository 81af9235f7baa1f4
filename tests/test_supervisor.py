"""Update supervisor: activation, stability, significance, patience, and no spurious replacements."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.identification.recursive import RecursiveSindy, RlsConfig
from controllers.identification.sindy import TermProjection
from controllers.identification.supervisor import SupervisorConfig, UpdateSupervisor
from controllers.kernel.library import SindyModel, default_library
from controllers.kernel.units import EARTH
from tests.truth_data import propagate

R = EARTH.equatorial_radius
R_250 = R + 250e3
H_250 = 45.546e3
STEP = 10.0
NOISE_SIGMA = 1e-7  # m/s^2 per axis, white: navigation-filter level
# What RSINDy must expect per axis: the noise and, far larger, what the library cannot represent (one
# exponential against the truth's piecewise density bands). With the library's first, spherical-altitude
# drag shape the residual at 51.6 deg was ~3e-6 m/s^2 per axis; the oblate-Earth shape leaves less, so this
# sigma is conservative.
RESIDUAL_SIGMA = 3e-6  # m/s^2
N_SAMPLES = 6000  # 16.7 h, about 11 orbits
PRIOR_SIGMA = {"gravity": 1e-2, "j2": 1e-2, "drag": 1e-4}


@pytest.fixture(scope="module")
def orbit_250km(truth_fmu3):
    v = math.sqrt(EARTH.mu / R_250)
    inc = math.radians(51.6)
    d = propagate(truth_fmu3, [R_250, 0.0, 0.0], [0.0, v * math.cos(inc), v * math.sin(inc)], N_SAMPLES, STEP)
    states = np.hstack([d["r"], d["v"]])
    noisy = d["a_natural"] + NOISE_SIGMA * np.random.default_rng(21).standard_normal(d["a_natural"].shape)
    return states, noisy, d["a_drag"]


@pytest.fixture(scope="module")
def library():
    return default_library(R_250, H_250)


def right_model(library, states, drag):
    """Theory gravity and J2, and the projection of the truth's drag over the whole run."""
    j2 = library.theoretical_coefficients()[library.index("j2")]
    drag_coefficient = TermProjection.of(library, "drag", states, drag).coefficient
    return SindyModel.from_terms(library, {"gravity": -1.0, "j2": j2, "drag": drag_coefficient})


def run(library, states, accel, deployed, config=None, distances=None):
    """Feed every sample to a fresh supervisor; deploy each accepted model. Returns (supervisor, models)."""
    config = SupervisorConfig() if config is None else config
    rls = RecursiveSindy.from_prior_sigma(deployed, PRIOR_SIGMA, RlsConfig(measurement_sigma=RESIDUAL_SIGMA))
    supervisor = UpdateSupervisor(config, rls)
    accepted = []
    for i, (x, a) in enumerate(zip(states, accel, strict=True)):
        distance = 0.0 if distances is None else distances[i]
        decision = supervisor.step(i * STEP, x, a, distance, deployed)
        if decision.new_model is not None:
            deployed = decision.new_model
            accepted.append((i * STEP, deployed))
    return supervisor, accepted


def test_one_replacement_from_gravity_only_then_none(orbit_250km, library):
    states, accel, drag = orbit_250km
    gravity_only = SindyModel.from_terms(library, {"gravity": -1.00125})
    supervisor, accepted = run(library, states, accel, gravity_only)
    # Exactly one replacement over ~11 orbits: after it, the estimate never again differs significantly.
    assert len(accepted) == 1, [e.message for e in supervisor.events]
    t_accept, model = accepted[0]
    cfg = supervisor.config
    # Not before the stability window has filled and the patience has elapsed.
    assert t_accept >= (cfg.stability_window + cfg.patience / STEP) * STEP - STEP * cfg.check_interval
    j2_theory = library.theoretical_coefficients()[library.index("j2")]
    assert model.coefficient("j2") == pytest.approx(j2_theory, rel=0.005)
    k = int(t_accept / STEP) + 1
    weights = RlsConfig().forgetting_factor ** np.arange(k)[::-1]
    reference = TermProjection.of(library, "drag", states[:k], drag[:k], weights=weights).coefficient
    assert model.coefficient("drag") == pytest.approx(reference, rel=0.05)
    kinds = [e.kind for e in supervisor.events]
    assert kinds[0] == "activated"
    assert kinds.index("candidate_stable") < kinds.index("replacement_pending") < kinds.index("replacement_accepted")
    # After acceptance the gap is only the drift of the drag coefficient as the uncontrolled orbit decays
    # (~1e-7 canonical by the end, ~20 % of the threshold).
    assert supervisor.prediction_gap < 0.5 * supervisor.prediction_gap_threshold


def test_no_replacement_when_the_deployed_model_is_already_right(orbit_250km, library):
    states, accel, drag = orbit_250km
    right = right_model(library, states, drag)
    supervisor, accepted = run(library, states, accel, right)
    assert accepted == []
    assert not any(e.kind in ("replacement_pending", "replacement_accepted") for e in supervisor.events)
    assert supervisor.prediction_gap < supervisor.prediction_gap_threshold


def test_assessed_terms_judge_only_the_drag_for_a_differential_controller(orbit_250km, library):
    # The deployed model has the right drag but the 900 km commissioning gravity (J2 absorbed into an
    # equatorial gravity coefficient): 2.3 mm/s^2 off at 51.6 deg. For a controller that predicts the
    # deviation from a natural reference that error cancels, so judged on the drag alone it is no reason
    # to replace; judged on everything it is.
    states, accel, drag = orbit_250km
    right = right_model(library, states, drag)
    commissioned = SindyModel.from_terms(library, {"gravity": -1.00125, "drag": right.coefficient("drag")})
    _, accepted_all = run(library, states, accel, commissioned)
    assert len(accepted_all) == 1
    drag_only, accepted_drag = run(
        library, states, accel, commissioned, SupervisorConfig(assessed_terms=("drag", "dummy"))
    )
    assert accepted_drag == [], [e.message for e in drag_only.events]
    assert drag_only.prediction_gap < drag_only.prediction_gap_threshold
    # And a drag-less deployed model is still replaced when only the drag is judged.
    gravity_only = SindyModel.from_terms(library, {"gravity": -1.00125})
    _, accepted = run(library, states, accel, gravity_only, SupervisorConfig(assessed_terms=("drag", "dummy")))
    assert len(accepted) == 1
    assert accepted[0][1].coefficient("drag") == pytest.approx(right.coefficient("drag"), rel=0.1)


def test_assessed_terms_must_be_library_terms(library):
    deployed = SindyModel.from_terms(library, {"gravity": -1.0})
    rls = RecursiveSindy.from_prior_sigma(deployed, PRIOR_SIGMA, RlsConfig(measurement_sigma=RESIDUAL_SIGMA))
    with pytest.raises(ValueError, match="solar"):
        UpdateSupervisor(SupervisorConfig(assessed_terms=("drag", "solar")), rls)


def test_no_replacement_on_pure_noise_about_the_right_model(orbit_250km, library):
    """Accelerations = the deployed model itself + white noise: nothing to learn, nothing may change."""
    states, _, drag = orbit_250km
    right = right_model(library, states, drag)
    accel = right.predict_si(states) + NOISE_SIGMA * np.random.default_rng(22).standard_normal((states.shape[0], 3))
    rls = RecursiveSindy.from_prior_sigma(right, PRIOR_SIGMA, RlsConfig(measurement_sigma=NOISE_SIGMA))
    supervisor = UpdateSupervisor(SupervisorConfig(), rls)
    for i, (x, a) in enumerate(zip(states, accel, strict=True)):
        assert supervisor.step(i * STEP, x, a, 0.0, right).new_model is None
    assert not any(e.kind.startswith("replacement") for e in supervisor.events)
    # The estimate wanders by noise only: a gap orders of magnitude below the threshold.
    assert supervisor.prediction_gap < 1e-2 * supervisor.prediction_gap_threshold
    # With the right sigma the chi-square gate rejects about as often as its false-alarm rate says (1e-6).
    assert rls.n_rejected <= 2


def test_not_active_until_within_activation_distance(orbit_250km, library):
    states, accel, _ = orbit_250km
    n = 400
    distances = np.where(np.arange(n) < 300, 50e3, 5e3)  # 50 km away, then 5 km (bound 10 km)
    gravity_only = SindyModel.from_terms(library, {"gravity": -1.00125})
    supervisor, _ = run(library, states[:n], accel[:n], gravity_only, distances=distances)
    assert supervisor.rsindy.n_accepted + supervisor.rsindy.n_rejected == n - 300
    activated = [e for e in supervisor.events if e.kind == "activated"]
    assert len(activated) == 1 and activated[0].time_s == 300 * STEP
    assert activated[0].data["distance_m"] == 5e3


def test_a_lapse_during_patience_is_rejected_with_its_reason(orbit_250km, library):
    """The deployed model is corrected externally while a replacement is pending: the gap vanishes."""
    states, accel, drag = orbit_250km
    right = right_model(library, states, drag)
    deployed = SindyModel.from_terms(library, {"gravity": -1.00125})
    config = SupervisorConfig(patience=1e9)
    supervisor = UpdateSupervisor(
        config, RecursiveSindy.from_prior_sigma(deployed, PRIOR_SIGMA, RlsConfig(measurement_sigma=RESIDUAL_SIGMA))
    )
    switched_at = None
    for i, (x, a) in enumerate(zip(states[:2000], accel[:2000], strict=True)):
        decision = supervisor.step(i * STEP, x, a, 0.0, deployed)
        assert decision.new_model is None
        if switched_at is None and any(e.kind == "replacement_pending" for e in decision.events):
            deployed, switched_at = right, i * STEP
    assert switched_at is not None
    rejected = [e for e in supervisor.events if e.kind == "replacement_rejected"]
    assert len(rejected) == 1
    assert "prediction gap" in rejected[0].message and rejected[0].time_s > switched_at
    assert rejected[0].data["prediction_gap"] <= config.prediction_gap_threshold


def test_decision_exposes_gap_and_threshold_for_the_recorder(orbit_250km, library):
    states, accel, _ = orbit_250km
    gravity_only = SindyModel.from_terms(library, {"gravity": -1.00125})
    rls = RecursiveSindy.from_prior_sigma(gravity_only, PRIOR_SIGMA, RlsConfig(measurement_sigma=RESIDUAL_SIGMA))
    supervisor = UpdateSupervisor(SupervisorConfig(), rls)
    decisions = [supervisor.step(i * STEP, states[i], accel[i], 0.0, gravity_only) for i in range(800)]
    last = decisions[-1]
    assert last.prediction_gap_threshold == 5e-7
    # Gravity-only misses J2 (~1.5e-2 m/s^2 ~ 1.5e-3 canonical) entirely: the gap is ~3000x the threshold.
    assert last.prediction_gap > 1e3 * last.prediction_gap_threshold
    assert last.deployed_error > 1e-3 and last.candidate_error < 1e-5


def test_deployed_model_on_another_library_is_refused(library):
    other = default_library(R + 900e3, 181.05e3)  # the commissioning library: another drag reference
    rls = RecursiveSindy.from_prior_sigma(SindyModel.from_terms(library, {"gravity": -1.0}), PRIOR_SIGMA)
    supervisor = UpdateSupervisor(SupervisorConfig(), rls)
    with pytest.raises(ValueError, match="share one library"):
        supervisor.step(0.0, np.ones(6), np.zeros(3), 0.0, SindyModel.from_terms(other, {"gravity": -1.0}))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"activation_distance": 0.0}, "activation_distance"),
        ({"stability_window": 1}, "stability_window"),
        ({"comparison_window": 2.5}, "comparison_window"),
        ({"prediction_gap_threshold": -1.0}, "prediction_gap_threshold"),
        ({"improvement_ratio": 1.5}, "improvement_ratio"),
        ({"patience": float("inf")}, "patience"),
        ({"check_interval": 0}, "check_interval"),
    ],
)
def test_supervisor_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SupervisorConfig(**kwargs)
