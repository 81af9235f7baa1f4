"""Batch SINDy and model selection: the thesis's Table 1 / Table 2 on truth-FMU data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.identification.selection import TERM_PRIORITY, SelectionConfig, select_model
from controllers.identification.sindy import (
    BatchSindy,
    ConvergenceWarning,
    IdentificationError,
    NotFittedError,
    TermProjection,
    transfer_model,
)
from controllers.kernel.library import SindyModel, default_library, default_terms
from controllers.kernel.units import EARTH
from tests.truth_data import propagate

R = EARTH.equatorial_radius
R_900 = R + 900e3
H_900 = 181.05e3  # Vallado Table 8-4 scale height of the 900 km band [m]
N_SAMPLES = 24_000
STEP = 10.0  # s
NOISE_SIGMA = 1e-7  # m/s^2, white, per axis: the acceleration accuracy of a navigation filter


def absorbed_gravity_coefficient(radius):
    """Central-gravity coefficient that absorbs the equatorial J2 effect on a circle of this radius."""
    return -(1.0 + 1.5 * EARTH.j2 * (R / radius) ** 2)


@pytest.fixture(scope="module")
def circular_900km(truth_fmu3):
    """Tables 1-2 situation: 900 km, equatorial, started at the J2-corrected circular speed (exact circle)."""
    v = math.sqrt(-absorbed_gravity_coefficient(R_900) * EARTH.mu / R_900)
    d = propagate(truth_fmu3, [R_900, 0.0, 0.0], [0.0, v, 0.0], N_SAMPLES, STEP)
    return np.hstack([d["r"], d["v"]]), d["a_natural"]


@pytest.fixture(scope="module")
def eccentric_900km(truth_fmu3):
    """Contrast: started at the two-body circular speed, the radius varies by ~18 km and J2 separates."""
    v = math.sqrt(EARTH.mu / R_900)
    d = propagate(truth_fmu3, [R_900, 0.0, 0.0], [0.0, v, 0.0], N_SAMPLES, STEP)
    return np.hstack([d["r"], d["v"]]), d["a_natural"]


def noisy(accelerations, sigma, seed):
    return accelerations + sigma * np.random.default_rng(seed).standard_normal(accelerations.shape)


def test_table1_selection_picks_gravity_only_with_absorbed_j2(circular_900km):
    states, accel = circular_900km
    library = default_library(R_900, H_900)
    result = select_model(library, states, noisy(accel, NOISE_SIGMA, seed=1))
    chosen = result.selected
    assert chosen.terms == ("gravity",), result.table()
    # Noise moves the coefficient by ~1e-10; the circle's radius error by far less than 1 m.
    radius = float(np.mean(np.linalg.norm(states[:, :3], axis=1)))
    assert chosen.model.coefficient("gravity") == pytest.approx(absorbed_gravity_coefficient(radius), abs=2e-7)
    assert chosen.model.coefficient("gravity") == pytest.approx(-1.001247, abs=1e-6)
    # At the noise floor: the held-out error is the noise, sqrt(3) sigma for the norm of a 3-vector.
    assert chosen.heldout_error == pytest.approx(math.sqrt(3) * NOISE_SIGMA, rel=0.05)
    assert len(result.candidates) == 31
    assert "SELECTED" in result.table()


def test_table2_full_library_is_ill_conditioned_and_its_split_meaningless(circular_900km):
    states, accel = circular_900km
    library = default_library(R_900, H_900)
    j2_theory = library.theoretical_coefficients()[library.index("j2")]
    full, gravity_only = [], []
    for seed in (1, 2, 3):
        result = select_model(library, states, noisy(accel, NOISE_SIGMA, seed))
        full.append(result.candidate(*library.term_names))
        gravity_only.append(result.candidate("gravity"))
    assert all(c.condition_number > 1e6 for c in full)
    assert all("ill-conditioned" in c.rejection for c in full)
    # The gravity/J2 split changes with the noise realisation by a sizeable fraction of J2 itself...
    j2_values = np.array([c.model.coefficient("j2") for c in full])
    assert np.ptp(j2_values) > 0.02 * j2_theory, j2_values
    # ...while the well-posed gravity-only coefficient does not move in the 9th digit.
    g_values = np.array([c.model.coefficient("gravity") for c in gravity_only])
    assert np.ptp(g_values) < 1e-9


def test_two_body_start_separates_gravity_and_j2(eccentric_900km):
    states, accel = eccentric_900km
    library = default_library(R_900, H_900)
    theory = library.theoretical_coefficients()
    result = select_model(library, states, accel)
    chosen = result.selected
    assert {"gravity", "j2"} <= set(chosen.terms), result.table()
    assert chosen.condition_number < 1e4
    assert chosen.model.coefficient("gravity") == pytest.approx(-1.0, abs=1e-7)
    assert chosen.model.coefficient("j2") == pytest.approx(theory[library.index("j2")], rel=1e-4)


def test_per_axis_library_selects_gravity_only_and_leaves_z_unexcited(circular_900km):
    states, accel = circular_900km
    library = default_library(R_900, H_900, per_axis=True)
    result = select_model(library, states, noisy(accel, NOISE_SIGMA, seed=1))
    chosen = result.selected
    assert chosen.terms == ("gravity",), result.table()
    gx, gy, gz = chosen.model.coefficient("gravity")
    assert gx == pytest.approx(-1.001247, abs=1e-6)
    assert gy == pytest.approx(-1.001247, abs=1e-6)
    assert gz == 0.0  # z never moves on an equatorial orbit: unidentifiable, kept at zero


def _library(per_axis, reversed_terms, radius=R_900, scale_height=H_900):
    terms = default_terms()
    return default_library(radius, scale_height, per_axis=per_axis, terms=terms[::-1] if reversed_terms else terms)


@pytest.fixture(scope="module")
def navigation_900km(truth_fmu3):
    """Thesis Table 1 data: the commissioning of the default study, navigation estimates (EKF over GNSS fixes)."""
    from dataclasses import replace

    from controllers.flight import Commissioning
    from cosim.config import load_scenario
    from cosim.master.assembly import Mission, open_plant

    mission = Mission.assemble(load_scenario("vleo-250km"), truth_fmu3)
    c, world = mission.scenario.commissioning, mission.commissioning_world()
    software = Commissioning(replace(mission.commissioning_config(), smoothed=False))  # the forward filter's
    with open_plant(mission.plant_path, world.plant_parameters, "commissioning", lambda _: None) as plant:
        software.receive(world.sensor.observe(plant.outputs()))
        for _ in range(software.total_fixes):
            software.receive(world.sensor.observe(plant.step(c.sample_interval_s, np.zeros(3))))
    states, accelerations, _ = software.dataset()
    return mission, states, accelerations


@pytest.mark.parametrize("reversed_terms", [False, True], ids=["library-order", "reversed-order"])
def test_table1_per_axis_from_navigation_is_gravity_only_and_z_not_excited(navigation_900km, reversed_terms):
    """Table 1 from navigation estimates: gravity only on x and y, z not excited, whatever the term order.

    The z estimates are noise (not zero), so only a statistical excitation test can leave z out; and gravity
    and J2 fit the equatorial circle nearly equally well, so where the data cannot split them the choice is
    physical priority's.
    """
    mission, states, accelerations = navigation_900km
    library = _library(True, reversed_terms, *_reference(mission))
    result = select_model(library, states, accelerations, mission.selection_config())
    chosen = result.selected
    assert chosen.terms == ("gravity",), result.table()
    gx, gy, gz = chosen.model.coefficient("gravity")
    assert gx == pytest.approx(absorbed_gravity_coefficient(R_900), abs=1e-7)
    assert gy == pytest.approx(absorbed_gravity_coefficient(R_900), abs=1e-7)
    assert gz == 0.0
    assert result.unexcited_axes == ("z",)
    # Where the estimates cannot tell gravity from J2 on the circle, priority breaks the tie; with the shipped
    # DMC noise they can, and J2 alone is rejected outright (p ~ 1e-77). Either way gravity is chosen.
    if result.tie_broken_by_priority:
        assert result.indistinguishable[:2] == (("gravity",), ("j2",))
        assert result.indistinguishable_condition_number > 1e6
        assert "indistinguishable from gravity" in result.candidate("j2").rejection
    else:
        assert result.indistinguishable == (("gravity",),)
        assert "lacks gravity" in result.candidate("j2").rejection


def _reference(mission):
    context, units = mission.library.context, mission.library.units
    radius = (context.reference_altitude + context.equatorial_radius) * units.length_unit
    return radius, context.scale_height * units.length_unit


@pytest.mark.parametrize("reversed_terms", [False, True], ids=["library-order", "reversed-order"])
@pytest.mark.parametrize("per_axis", [False, True], ids=["shared", "per-axis"])
def test_equal_fits_are_reported_indistinguishable_and_priority_breaks_the_tie(per_axis, reversed_terms):
    """On an exact circle the gravity and J2 fields are proportional: the data cannot choose, priority does."""
    library = _library(per_axis, reversed_terms)
    n, w = 3000, math.sqrt(EARTH.mu / R_900**3)
    t = np.arange(n) * STEP
    c, s = np.cos(w * t), np.sin(w * t)
    states = np.column_stack([R_900 * c, R_900 * s, 0 * t, -R_900 * w * s, R_900 * w * c, 0 * t])
    truth = SindyModel.from_terms(library, {"gravity": -1.0, "j2": 1.6e-3})
    result = select_model(library, states, noisy(truth.predict_si(states), NOISE_SIGMA, seed=3))
    assert result.selected.terms == ("gravity",), result.table()
    assert result.indistinguishable[:2] == (("gravity",), ("j2",))
    assert result.indistinguishable_condition_number > 1e8  # the two columns are collinear to round-off
    assert result.candidate("j2").rejection == "indistinguishable from gravity; lower physical priority"
    assert "indistinguishable within the noise: gravity | j2" in result.summary()
    assert TERM_PRIORITY[:2] == ("gravity", "j2")


@pytest.fixture(scope="module")
def equatorial_250km(truth_fmu3):
    """11 orbits at 250 km, equatorial, two-body start (radius span ~20 km, so J2 separates from gravity)."""
    r0 = R + 250e3
    d = propagate(truth_fmu3, [r0, 0.0, 0.0], [0.0, math.sqrt(EARTH.mu / r0), 0.0], 6000, STEP)
    return np.hstack([d["r"], d["v"]]), d["a_natural"]


def test_dummy_is_not_selected_on_truth_data_at_250km(equatorial_250km):
    """The drag-shape error is systematic: the dummy absorbs some of it, but not significantly (replicated on the
    held-out block, correlation time of the residual accounted for), and without it J2 comes out at theory."""
    states, accel = equatorial_250km
    library = default_library(R + 250e3, 45.546e3)
    result = select_model(library, states, accel)
    assert result.selected.terms == ("gravity", "j2", "drag"), result.table()
    j2 = library.theoretical_coefficients()[library.index("j2")]
    assert result.model.coefficient("j2") == pytest.approx(j2, rel=1e-3)
    assert result.noise is not None and result.noise.correlation_time[0] > 10.0  # systematic, not white
    # The first rule (5 % held-out tolerance) took the dummy, and J2 moved 1.3 % off theory.
    tolerance = select_model(library, states, accel, SelectionConfig(rule="tolerance"))
    assert "dummy" in tolerance.selected.terms
    assert abs(tolerance.model.coefficient("j2") / j2 - 1.0) > 0.01


def test_batch_sindy_threshold_drops_terms_below_their_contribution(circular_900km):
    states, accel = circular_900km
    library = default_library(R_900, H_900)
    # Drag at 900 km is ~3e-9 m/s^2; with a 1e-8 m/s^2 threshold STLSQ must drop it (and J3, dummy).
    est = BatchSindy(library, threshold=1e-8, terms=("gravity", "drag", "j3", "dummy")).fit(
        states, noisy(accel, NOISE_SIGMA, seed=4)
    )
    assert list(est.model_.active) == [True, False, False, False, False]
    assert est.model_.coefficient("gravity") == pytest.approx(-1.001247, abs=1e-6)
    predicted = est.predict(states[:100])
    assert predicted.shape == (100, 3)
    np.testing.assert_allclose(predicted, accel[:100], rtol=0, atol=1e-6)


def test_batch_sindy_recovers_drag_coefficient_when_it_matters(truth_fmu3):
    """At 250 km drag (~5e-5 m/s^2) is kept; its coefficient matches the projection of the true drag."""
    r0 = R + 250e3
    v = math.sqrt(EARTH.mu / r0)
    inc = math.radians(51.6)
    d = propagate(truth_fmu3, [r0, 0.0, 0.0], [0.0, v * math.cos(inc), v * math.sin(inc)], 1200, STEP)
    states = np.hstack([d["r"], d["v"]])
    library = default_library(r0, 45.546e3)
    est = BatchSindy(library, threshold=1e-8, terms=("gravity", "j2", "drag")).fit(
        states, noisy(d["a_natural"], NOISE_SIGMA, seed=5)
    )
    reference = TermProjection.of(library, "drag", states, d["a_drag"]).coefficient
    assert est.model_.coefficient("drag") == pytest.approx(reference, rel=0.02)
    j2 = library.theoretical_coefficients()[library.index("j2")]
    assert est.model_.coefficient("j2") == pytest.approx(j2, rel=1e-3)


def test_known_thrust_is_subtracted():
    library = default_library(R_900, H_900)
    rng = np.random.default_rng(7)
    r = R_900 * (1.0 + 0.01 * rng.standard_normal((500, 3)))
    v = 7400.0 * rng.standard_normal((500, 3)) / math.sqrt(3)
    states = np.hstack([r, v])
    model = SindyModel.from_terms(library, {"gravity": -1.0, "j2": 1.6e-3})
    thrust = 1e-4 * rng.standard_normal((500, 3))
    est = BatchSindy(library, threshold=0.0, terms=("gravity", "j2")).fit(
        states, model.predict_si(states) + thrust, known_accelerations_si=thrust
    )
    np.testing.assert_allclose(est.model_.coefficients[:2], [-1.0, 1.6e-3], rtol=1e-9)


def test_predict_before_fit_raises():
    with pytest.raises(NotFittedError, match="before fit"):
        BatchSindy(default_library(R_900, H_900)).predict(np.zeros((1, 6)))


def test_everything_below_threshold_warns_and_gives_empty_model():
    library = default_library(R_900, H_900)
    rng = np.random.default_rng(8)
    states = np.hstack([R_900 * (1 + 0.01 * rng.standard_normal((50, 3))), 7e3 * rng.standard_normal((50, 3))])
    with pytest.warns(ConvergenceWarning, match="less than threshold"):
        est = BatchSindy(library, threshold=1.0).fit(states, 1e-9 * rng.standard_normal((50, 3)))
    assert not est.model_.active.any()


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"error_tolerance": -0.1}, "error_tolerance"),
        ({"absolute_error_tolerance": float("nan")}, "absolute_error_tolerance"),
        ({"condition_bound": 0.5}, "condition_bound"),
        ({"holdout_fraction": 1.0}, "holdout_fraction"),
        ({"max_terms": 0}, "max_terms"),
        ({"rule": "aic"}, "rule"),
        ({"significance": 0.0}, "significance"),
    ],
)
def test_selection_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SelectionConfig(**kwargs)


@pytest.mark.parametrize("kwargs, field", [({"threshold": -1.0}, "threshold"), ({"ridge": -1.0}, "ridge")])
def test_batch_sindy_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        BatchSindy(default_library(R_900, H_900), **kwargs)


def test_bad_shapes_and_too_few_samples():
    library = default_library(R_900, H_900)
    with pytest.raises(ValueError, match="states_si"):
        select_model(library, np.zeros((10, 5)), np.zeros((10, 3)))
    with pytest.raises(IdentificationError, match="too few"):
        select_model(library, np.full((4, 6), 7e6), np.zeros((4, 3)))


def test_transfer_model_keeps_gravity_field_and_resets_drag():
    commissioning = default_library(R_900, H_900)
    station_keeping = default_library(R + 250e3, 45.546e3)
    model = SindyModel.from_terms(commissioning, {"gravity": -1.00125, "j2": 1.6e-3, "drag": -3.7e-10})
    moved = transfer_model(model, station_keeping)
    assert moved.library is station_keeping
    assert moved.coefficient("gravity") == -1.00125 and moved.coefficient("j2") == 1.6e-3
    assert moved.coefficient("drag") == 0.0 and not moved.active[station_keeping.index("drag")]
    with pytest.raises(ValueError, match="layout"):
        transfer_model(model, station_keeping.with_per_axis())
