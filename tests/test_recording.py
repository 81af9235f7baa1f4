"""The Rerun recorder: entity tree, one row per step, values round-trip, safe close, validation, cost."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from rerun.chunk import RrdReader

from benchmarks.recording_cost import COEFFICIENT_NAMES, THEORETICAL_COEFFICIENTS, synthetic_signals
from cosim.master.step import RunEvent
from cosim.outputs.recording import (
    EVENT_LEVELS,
    RTN_COMPONENTS,
    Recorder,
    RecorderClosedError,
    default_blueprint,
    theory_path,
)

MODES = ("adaptive", "fixed")
N_STEPS = 200
STEP_S = 60.0


# --- helpers -------------------------------------------------------------------------------------


def _signals(n_steps: int = N_STEPS, seed: int = 2024) -> dict[str, list]:
    rng = np.random.default_rng(seed)
    return {
        mode: [synthetic_signals(rng, i, k, adaptive=(mode == "adaptive")) for k in range(n_steps)]
        for i, mode in enumerate(MODES)
    }


def _recorder(path, **kwargs) -> Recorder:
    return Recorder(
        path,
        modes=MODES,
        coefficient_names=COEFFICIENT_NAMES,
        theoretical_coefficients=THEORETICAL_COEFFICIENTS,
        **kwargs,
    )


def _series(path, entity: str, component: str = "Scalars:scalars"):
    """(steps, sim_times [s], values) of one temporal entity, sorted by step; values as a list of rows."""
    steps, times, values = [], [], []
    stream = RrdReader(path).stream().filter(content=entity, is_static=False, components=component)
    for chunk in stream.to_chunks():
        batch = chunk.to_record_batch()
        steps.extend(batch.column("step").to_pylist())
        times.extend(batch.column("sim_time").cast("int64").to_pylist())
        values.extend(batch.column(component).to_pylist())
    order = np.argsort(steps, kind="stable")
    return np.asarray(steps)[order], np.asarray(times)[order] * 1e-9, [values[i] for i in order]


def _scalars(path, entity: str):
    steps, times, rows = _series(path, entity)
    return steps, times, np.array([row[0] for row in rows]) if rows else np.empty(0)


def _entities(path) -> set[str]:
    return {chunk.entity_path for chunk in RrdReader(path).stream().to_chunks()}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 200-step, two-mode synthetic recording, flushed in blocks of 64 (so three full and one partial)."""
    path = tmp_path_factory.mktemp("recording") / "run.rrd"
    signals = _signals()
    with _recorder(path, flush_every=64, plan_every=5, max_plan_points=8) as recorder:
        recorder.log_scenario("# Synthetic run\nTwo modes, 200 steps.")
        for k in range(N_STEPS):
            for mode in MODES:
                recorder.log_step(mode, signals[mode][k])
        recorder.log_event("adaptive", 120, 120 * STEP_S, "model_update", "deployed the candidate", level="info")
        recorder.log_event("fixed", 150, 150 * STEP_S, "solver_fallback", "kept the previous plan", level="WARN")
    return path, signals


# --- round trip ----------------------------------------------------------------------------------


def test_expected_entities_exist(recorded):
    path, _ = recorded
    entities = _entities(path)
    for mode in MODES:
        expected = {
            f"/world/{mode}/truth",
            f"/world/{mode}/reference",
            f"/world/{mode}/estimate",
            f"/world/{mode}/plan",
            f"/state/truth/{mode}",
            f"/metrics/navigation_error/position/{mode}",
            f"/metrics/navigation_error/velocity/{mode}",
            f"/control/delta_v/actual/{mode}",
            f"/control/delta_v/lower_bound/{mode}",
            f"/nmpc/solve_time/{mode}",
            f"/nmpc/status/{mode}",
            f"/events/{mode}",
        }
        expected |= {f"/metrics/position_error/{c}/{mode}" for c in (*RTN_COMPONENTS, "norm")}
        expected |= {f"/control/thrust/{c}/{mode}" for c in (*RTN_COMPONENTS, "norm")}
        expected |= {f"/model/coefficients/{n}/deployed/{mode}" for n in COEFFICIENT_NAMES}
        assert expected <= entities, sorted(expected - entities)
    assert {"/world/earth", "/scenario"} | {theory_path(n) for n in COEFFICIENT_NAMES} <= entities
    # the provisional layout written when the file opens, then the one fitted to the run (shared ranges, the
    # learned terms) sent at close as the default: exactly these two
    assert len(RrdReader(path).blueprints()) == 2


@pytest.mark.parametrize("mode", MODES)
def test_one_row_per_step_with_both_timelines(recorded, mode):
    path, _ = recorded
    for entity in (
        f"/metrics/position_error/norm/{mode}",
        f"/control/delta_v/actual/{mode}",
        f"/nmpc/solve_time/{mode}",
        f"/model/coefficients/drag/deployed/{mode}",
    ):
        steps, times, values = _scalars(path, entity)
        np.testing.assert_array_equal(steps, np.arange(N_STEPS), err_msg=entity)
        np.testing.assert_allclose(times, steps * STEP_S, rtol=0, atol=1e-9, err_msg=entity)
        assert values.size == N_STEPS
    steps, _, positions = _series(path, f"/world/{mode}/truth", "Points3D:positions")
    np.testing.assert_array_equal(steps, np.arange(N_STEPS))
    assert all(len(row) == 1 for row in positions)  # one point per step, the trail comes from the view


def test_every_chunk_is_sorted_in_time(recorded):
    """Regression: reusing a flushed buffer rewrote chunks Rerun had not encoded yet (and crashed the viewer)."""
    path, _ = recorded
    n_chunks = 0
    for chunk in RrdReader(path).stream().filter(is_static=False, has_timeline="step").to_chunks():
        steps = chunk.to_record_batch().column("step").to_numpy()
        assert np.all(np.diff(steps) >= 0), f"{chunk.entity_path}: steps {steps[:3]}...{steps[-3:]}"
        n_chunks += 1
    assert n_chunks > 100


@pytest.mark.parametrize("mode", MODES)
def test_values_round_trip(recorded, mode):
    path, signals = recorded
    rows = signals[mode]
    _, _, nav = _scalars(path, f"/metrics/navigation_error/position/{mode}")
    np.testing.assert_array_equal(nav, [s.navigation_position_error for s in rows])  # float64, exact
    _, _, norm = _scalars(path, f"/metrics/position_error/norm/{mode}")
    np.testing.assert_allclose(norm, [np.linalg.norm(s.position_error_rtn) for s in rows], rtol=1e-12)
    _, _, radial = _scalars(path, f"/metrics/position_error/radial/{mode}")
    np.testing.assert_array_equal(radial, [s.position_error_rtn[0] for s in rows])
    _, _, transverse_thrust = _scalars(path, f"/control/thrust/transverse/{mode}")
    np.testing.assert_array_equal(transverse_thrust, [s.thrust_rtn[1] for s in rows])
    _, _, gravity = _scalars(path, f"/model/coefficients/gravity/deployed/{mode}")
    np.testing.assert_array_equal(gravity, [s.coefficients[0] for s in rows])
    # 3D points are float32: 6.6e6 m is stored to within half a metre.
    _, _, points = _series(path, f"/world/{mode}/truth", "Points3D:positions")
    np.testing.assert_allclose(np.array([p[0] for p in points]), [s.r_true for s in rows], rtol=0, atol=1.0)
    # /state keeps the float64 state [r, v], exactly.
    _, _, states = _series(path, f"/state/truth/{mode}")
    np.testing.assert_array_equal(np.array(states), [np.concatenate([s.r_true, s.v_true]) for s in rows])


def test_optional_series_only_where_they_exist(recorded):
    path, signals = recorded
    steps, _, candidate = _scalars(path, "/model/coefficients/j2/candidate/adaptive")
    np.testing.assert_array_equal(steps, np.arange(N_STEPS))
    np.testing.assert_array_equal(candidate, [s.candidate_coefficients[1] for s in signals["adaptive"]])
    for entity in (
        "/model/coefficients/j2/candidate/fixed",
        "/model/covariance_trace/fixed",
        "/model/prediction_gap/gap/fixed",
    ):
        steps, _, _ = _scalars(path, entity)
        assert steps.size == 0, f"{entity} should have no rows: the fixed mode has no candidate"
    _, _, threshold = _scalars(path, "/model/prediction_gap/threshold/adaptive")
    assert threshold.size == N_STEPS and np.all(threshold == signals["adaptive"][0].prediction_gap_threshold)


def test_theory_lines_span_the_run(recorded):
    path, _ = recorded
    steps, _, values = _scalars(path, theory_path("j2"))
    assert steps.min() == 0 and steps.max() == N_STEPS - 1
    np.testing.assert_array_equal(values, THEORETICAL_COEFFICIENTS[1])


def test_plans_are_decimated(recorded):
    path, signals = recorded
    steps, _, strips = _series(path, "/world/adaptive/plan", "LineStrips3D:strips")
    np.testing.assert_array_equal(steps, np.arange(0, N_STEPS, 5))
    first = np.array(strips[0][0])
    assert first.shape == (8, 3)  # 21 nodes thinned to max_plan_points, ends kept
    plan = signals["adaptive"][0].nmpc_plan
    np.testing.assert_allclose(first[[0, -1]], plan[[0, -1]], rtol=0, atol=1.0)


def test_events_and_scenario(recorded):
    path, _ = recorded
    texts, levels = [], []
    for chunk in RrdReader(path).stream().filter(content="/events/**", is_static=False).to_chunks():
        batch = chunk.to_record_batch()
        texts += [row[0] for row in batch.column("TextLog:text").to_pylist()]
        levels += [row[0] for row in batch.column("TextLog:level").to_pylist()]
    assert sorted(zip(levels, texts, strict=True)) == [
        ("INFO", "adaptive  t =   2.00 h  [model_update] deployed the candidate"),
        ("WARN", "fixed  t =   2.50 h  [solver_fallback] kept the previous plan"),
    ]
    chunk = RrdReader(path).stream().filter(content="/scenario").to_chunks()[0]
    assert chunk.is_static
    assert chunk.to_record_batch().column("TextDocument:text").to_pylist()[0][0].startswith("# Synthetic run")


# --- safe close ----------------------------------------------------------------------------------


def test_exception_midway_leaves_a_readable_recording(tmp_path):
    path = tmp_path / "aborted.rrd"
    signals = _signals(150)

    class Diverged(RuntimeError):
        pass

    with pytest.raises(Diverged, match="orbit decayed"):
        with _recorder(path, flush_every=100) as recorder:
            for k in range(150):
                for mode in MODES:
                    recorder.log_step(mode, signals[mode][k])
            raise Diverged("orbit decayed")
    assert recorder.closed
    for mode in MODES:  # 100 flushed periodically, the last 50 on close
        steps, _, _ = _scalars(path, f"/metrics/position_error/norm/{mode}")
        np.testing.assert_array_equal(steps, np.arange(150))
    chunk = RrdReader(path).stream().filter(content="/recorder/log").to_chunks()[0]
    batch = chunk.to_record_batch()
    assert batch.column("TextLog:level").to_pylist()[0][0] == "ERROR"
    assert "Diverged: orbit decayed" in batch.column("TextLog:text").to_pylist()[0][0]
    assert batch.column("step").to_pylist() == [149]


def test_explicit_close_with_an_error_logs_it(tmp_path):
    signals = _signals(2)
    recorder = _recorder(tmp_path / "explicit.rrd")
    recorder.log_step("fixed", signals["fixed"][0])
    recorder.log_step("fixed", signals["fixed"][1])
    recorder.close(error=KeyboardInterrupt())
    chunks = RrdReader(tmp_path / "explicit.rrd").stream().filter(content="/recorder/log").to_chunks()
    batch = chunks[0].to_record_batch()
    assert batch.column("TextLog:text").to_pylist()[0][0] == "run aborted: KeyboardInterrupt: "
    assert batch.column("sim_time").cast("int64").to_pylist() == [int(STEP_S * 1e9)]


def test_close_is_idempotent_and_use_after_close_raises(tmp_path):
    signals = _signals(3)
    recorder = _recorder(tmp_path / "closed.rrd")
    recorder.log_step("adaptive", signals["adaptive"][0])
    recorder.close()
    recorder.close()
    with pytest.raises(RecorderClosedError, match="closed"):
        recorder.log_step("adaptive", signals["adaptive"][1])
    with pytest.raises(RecorderClosedError):
        recorder.log_event("adaptive", 1, STEP_S, "x", "y")
    steps, _, _ = _scalars(tmp_path / "closed.rrd", "/metrics/position_error/norm/adaptive")
    np.testing.assert_array_equal(steps, [0])


# --- validation ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"modes": []}, "modes must not be empty"),
        ({"modes": "adaptive"}, "modes must be a sequence"),
        ({"modes": ["a", "a"]}, "modes must be unique"),
        ({"modes": ["has space"]}, "modes: 'has space' is not a valid name"),
        ({"coefficient_names": ("gravity",)}, "theoretical_coefficients has 5 values for 1"),
        ({"flush_every": 0}, "flush_every must be a positive integer"),
        ({"plan_every": 1.5}, "plan_every must be a positive integer"),
        ({"max_plan_points": 1}, "max_plan_points must be an integer >= 2"),
        ({"trail_duration_s": -1.0}, "trail_duration_s must be positive"),
    ],
)
def test_bad_configuration_is_rejected(tmp_path, kwargs, match):
    args = dict(modes=MODES, coefficient_names=COEFFICIENT_NAMES, theoretical_coefficients=THEORETICAL_COEFFICIENTS)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Recorder(tmp_path / "bad.rrd", **args)


def test_bad_steps_are_rejected_with_the_field_name(tmp_path):
    good = _signals(1)["adaptive"][0]
    with _recorder(tmp_path / "bad_step.rrd") as recorder:
        with pytest.raises(ValueError, match=r"StepRecord.thrust_rtn must be \(3,\)"):
            recorder.log_step("adaptive", replace(good, thrust_rtn=np.zeros(4)))
        with pytest.raises(ValueError, match=r"StepRecord.coefficients must be \(5,\)"):
            recorder.log_step("adaptive", replace(good, coefficients=np.zeros(3)))
        with pytest.raises(ValueError, match=r"nmpc_plan must have shape \(N\+1, 3\)"):
            recorder.log_step("adaptive", replace(good, nmpc_plan=np.zeros((4, 2))))
        with pytest.raises(ValueError, match="unknown mode 'cruise'"):
            recorder.log_step("cruise", good)
        with pytest.raises(ValueError, match="level must be one of " + ", ".join(EVENT_LEVELS)):
            recorder.log_event("adaptive", 0, 0.0, "model_update", "x", level="LOUD")


def _views(container) -> list:
    """Every view under a blueprint container, depth first."""
    out = []
    for item in container.contents:
        out += _views(item) if hasattr(item, "contents") and not hasattr(item, "origin") else [item]
    return out


def test_blueprint_answers_the_questions_with_the_modes_side_by_side():
    blueprint = default_blueprint(MODES, COEFFICIENT_NAMES, approach_s=1800.0)
    tabs = blueprint.root_container.contents[0]
    assert [tab.name for tab in tabs.contents] == [
        "Tracking: how far from the reference?",
        "Cost: what does it spend against the bound?",
        "Learning: when and how did the model change?",
        "Trajectory: relative to the reference (RTN)",
    ]
    for tab in tabs.contents:
        views = _views(tab)
        assert views, tab.name
        # A per-mode view starts with its mode (the modes have as many); a view that compares the modes on one
        # axis names every mode's colour; the learning views (one per term, every mode in it) name the term.
        counts = {mode: sum(str(v.name).startswith(f"{mode}:") for v in views) for mode in MODES}
        assert counts["adaptive"] == counts["fixed"], (tab.name, counts)
        for v in views:
            name = str(v.name)
            compared = all(f"{m} " in name for m in MODES) or "[canonical]" in name or "gap" in name
            assert (
                any(name.startswith(f"{m}:") for m in MODES)
                or compared
                or "events" in name.lower()
                or ("How to read" in name)
            ), (tab.name, name)
    titles = [str(v.name) for v in _views(tabs)]
    assert any("after the approach to 0.50 h" in t for t in titles)
    assert any(t.startswith("adaptive: RTN") and "truth (dark) and estimate (light)" in t for t in titles)
    with pytest.raises(ValueError, match="approach_s"):
        default_blueprint(MODES, COEFFICIENT_NAMES, approach_s=-1.0)


def test_derived_signals_markers_and_the_relative_trajectory(tmp_path):
    path = tmp_path / "derived.rrd"
    signals = _signals(100)
    with _recorder(path, flush_every=64, approach_s=1800.0, max_thrust_acceleration=2e-4) as recorder:
        for k in range(100):
            for mode in MODES:
                recorder.log_step(mode, signals[mode][k])
        recorder.on_event(
            RunEvent("adaptive", 40, 2400.0, "model_update", "update", coefficients=THEORETICAL_COEFFICIENTS * 2)
        )
    rows = signals["adaptive"]
    _, _, log10 = _scalars(path, "/metrics/position_error/log10/adaptive")
    np.testing.assert_allclose(log10, [np.log10(np.linalg.norm(s.position_error_rtn)) for s in rows])
    _, _, excess = _scalars(path, "/control/delta_v/excess/adaptive")
    np.testing.assert_allclose(excess, [s.delta_v - s.delta_v_lower_bound for s in rows])
    steps, _, _ = _scalars(path, "/control/delta_v/ratio/adaptive")
    np.testing.assert_array_equal(steps, np.arange(1, 100))  # the bound is zero at step 0: no ratio there
    steps, _, upper = _scalars(path, "/control/thrust_bound/upper")
    assert steps.min() == 0 and steps.max() == 99 and np.all(upper == 2e-4)
    steps, times, drag = _scalars(path, "/model/coefficients/drag/update/adaptive")
    assert steps.tolist() == [40] and times.tolist() == [2400.0] and drag[0] == 2 * THEORETICAL_COEFFICIENTS[2]
    _, _, points = _series(path, "/relative/adaptive/truth", "Points3D:positions")
    np.testing.assert_allclose(np.array([p[0] for p in points]), [s.position_error_rtn for s in rows], atol=1e-4)
    texts = []
    for chunk in RrdReader(path).stream().filter(content="/events/fixed", is_static=False).to_chunks():
        texts += [row[0] for row in chunk.to_record_batch().column("TextLog:text").to_pylist()]
    assert len(texts) == 1 and texts[0].startswith("fixed  t =   0.50 h  [approach] the approach ends")


# --- cost ----------------------------------------------------------------------------------------


def test_recording_a_full_run_keeps_every_step(tmp_path):
    """3,060 steps x 2 modes (51 h at 60 s), flushed in blocks; its cost is measured by
    ``python -m benchmarks.recording_cost``, not asserted here."""
    n_steps = 3060
    rng = np.random.default_rng(5)
    template = {mode: [synthetic_signals(rng, i, k) for k in range(20)] for i, mode in enumerate(MODES)}
    with _recorder(tmp_path / "cost.rrd") as recorder:
        for k in range(n_steps):
            for mode in MODES:
                recorder.log_step(mode, replace(template[mode][k % 20], step=k, time_s=k * STEP_S))
    steps, _, _ = _scalars(tmp_path / "cost.rrd", "/control/delta_v/actual/fixed")
    np.testing.assert_array_equal(steps, np.arange(n_steps))


def test_auto_arrival_moves_the_fitted_layout_to_the_flights_arrival(tmp_path):
    """With orbit.approach_h = "auto" the recorder opens without an approach; the layout sent at the end starts
    its after-the-approach views, ranges and truth projection at the last mode's guidance_arrived event."""
    signals = _signals(100)
    recorder = _recorder(tmp_path / "auto.rrd", flush_every=32)
    arrival_s = float(signals["adaptive"][40].time_s)
    for k in range(100):
        for mode in MODES:
            recorder.log_step(mode, signals[mode][k])
            if k == 40:
                recorder.on_event(RunEvent(mode, k, arrival_s, "guidance_arrived", "on station"))
    before = {m: s.rtn_after for m, s in recorder.summaries.items()}
    recorder.close()
    assert recorder.approach_s == arrival_s
    for mode in MODES:
        after = max(float(np.max(np.abs(r.position_error_rtn))) for r in signals[mode] if r.time_s >= arrival_s)
        assert recorder.summaries[mode].rtn_after == pytest.approx(after)
        assert recorder.summaries[mode].rtn_after <= before[mode]


def test_term_views_fit_the_values_on_station_not_a_mode_without_the_term():
    """The learning views' y ranges hold the deployed values from the arrival on, the theory and the truth; a
    mode whose model lacks the term (zero) and the commissioning value before the arrival do not stretch them."""
    from cosim.outputs.recording_summary import ModeSummary, fitted_range, layout_facts

    n, names, theory = 40, ("gravity", "drag"), np.array([-1.0, -5.0e-6])
    times = np.arange(n) * 60.0
    summaries = {}
    for mode, drag in (("adaptive", -5.1e-6), ("fixed", 0.0)):
        coefficients = np.tile([-1.00125, 0.0], (n, 1))
        coefficients[10:] = [-1.0, drag] if mode == "adaptive" else [-1.00125, 0.0]
        s = ModeSummary(2, 0.0)
        for block in (slice(0, 25), slice(25, n)):  # a change inside the first block, none at the boundary
            z = np.zeros((len(times[block]), 3))
            s.add_block(times[block], z, z, z, coefficients[block], np.full_like(coefficients[block], np.nan),
                        np.zeros((len(times[block]), 6)), np.full_like(z, np.nan))  # fmt: skip
        s.approach_s = 900.0  # the arrival, known at the end
        summaries[mode] = s
    np.testing.assert_array_equal(summaries["adaptive"].on_station(1), [-5.1e-6])
    facts = layout_facts(summaries, names, theory, None, ())
    lo, hi = facts.term_ranges["drag"]
    assert lo < -5.1e-6 and hi > -5.0e-6 and hi < 0.0, (lo, hi)  # the fixed mode's zero is outside
    assert fitted_range([1.623939e-3, 1.6239392e-3]) == pytest.approx(
        (1.623939e-3 - 0.6 * 1.6239392e-5, 1.623939e-3 + 0.6 * 1.6239392e-5), rel=1e-3
    )  # at least 1 % of the value wide
