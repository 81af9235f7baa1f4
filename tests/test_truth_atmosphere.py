"""The real sky: the recorded space weather, NRLMSIS along the truth, and its faults (docs/truth_model.md)."""

from __future__ import annotations

import io
import math
from contextlib import redirect_stderr
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from cosim.config import ScenarioError, load_scenario
from cosim.world.space_weather import RECORD_ENV, IndexHistory, SpaceWeatherError, read_record, record_path
from cosim.world.truth_atmosphere import NrlmsisAtmosphere, atmosphere_phases_h, storm_windows_h, truth_atmosphere

GANNON = "vleo-gannon-2024"


def _utc(text: str) -> datetime:
    return datetime.fromisoformat(text).replace(tzinfo=timezone.utc)


# --- the record and the indices NRLMSIS takes ---------------------------------------------------------
def test_the_record_holds_the_gannon_storm_as_celestrak_wrote_it():
    record = read_record()
    day = record.day_index(_utc("2024-05-11T00:00:00"))
    assert record.daily_ap[day] == 271 and record.ap[day].max() == 400
    assert record.f107_obs[day - 1] == pytest.approx(223.4) and record.f107_81ctr_obs[day] == pytest.approx(177.1)
    assert record.last_day >= _utc("2025-07-01T00:00:00")


def test_the_ap_history_is_nrlmsis_s_seven_elements_at_a_storm_time():
    """2024-05-11 03:00-06:00 UT, against the record's lines (10 May: 12 12 9 7 22 179 300 300, Ap 105;
    11 May: 400 236 236 400 300 236 179 179, Ap 271; observed F10.7 223.4 on the 10th, 177.1 centred on the
    11th): the day's Ap, ap now, 3, 6 and 9 h before, and the means of the 8 values 12-33 h and 36-57 h before."""
    epoch = _utc("2024-05-11T00:00:00")
    record = read_record()
    history = IndexHistory.from_record(record, epoch, 86400.0)
    f107, f107a, aps = history.at(4.5 * 3600.0)
    day = record.day_index(epoch)
    slots = record.ap[day - 3 : day + 1].reshape(-1)  # 8 May 00 UT ... 11 May 21 UT, 3-hourly
    k = 3 * 8 + 1  # 11 May 03-06 UT
    assert f107[0] == pytest.approx(223.4) and f107a[0] == pytest.approx(177.1)
    assert aps[0, :5].tolist() == [271, 236, 400, 300, 300]
    assert aps[0, 5] == pytest.approx(np.mean(slots[k - 11 : k - 3]))  # 9 May 18 UT ... 10 May 15 UT
    assert aps[0, 6] == pytest.approx(np.mean(slots[k - 19 : k - 11]))
    assert slots[k - 4] == 179 and slots[k - 11 : k - 3].size == 8


def test_a_scenario_table_of_indices_holds_each_row_until_the_next():
    epoch = _utc("2024-05-10T00:00:00")
    history = IndexHistory.from_table(epoch, 86400.0, [(0.0, 150.0, 140.0, 4.0), (12.0, 150.0, 140.0, 300.0)])
    _, _, before = history.at(11.9 * 3600.0)
    f107, _, after = history.at(12.1 * 3600.0)
    assert before[0, 1] == 4.0 and after[0, 1] == 300.0 and after[0, 2] == 4.0 and f107[0] == 150.0
    _, _, later = history.at(23.0 * 3600.0)  # 21-24 h: 9 h before is 12-15 h, 12-33 h before all ap 4
    assert later[0, 0] == pytest.approx((4 * 4.0 + 4 * 300.0) / 8)
    assert later[0, 4] == 300.0 and later[0, 5] == 4.0


# --- the truth stays the truth -------------------------------------------------------------------------
def _fly(sc, plant_path, hours: float, sub: int = 5, applied: bool = True):
    from cosim.master.assembly import Mission
    from cosim.world.plant import FmuPlant

    mission = Mission.assemble(sc, plant_path)
    atmosphere = truth_atmosphere(sc)
    n = round(hours * 360.0)
    times, positions, density = np.empty(n * sub), np.empty((n * sub, 3)), np.empty(n * sub)
    with FmuPlant(plant_path, mission.plant_parameters(mission.reference_start(), commissioning=False)) as plant:
        truth = plant.outputs()
        for k in range(n):
            scale = atmosphere.density_scale(10.0 * k, 10.0, truth) if applied else 1.0
            for j in range(sub):
                truth = plant.step(10.0 / sub, np.zeros(3), density_scale=scale)
                times[k * sub + j], positions[k * sub + j], density[k * sub + j] = truth.time, truth.r, truth.density
    return atmosphere, times, positions, density


@pytest.mark.slow
def test_the_plant_applies_nrlmsis_along_the_flown_arc_at_the_gannon_peak(truth_fmu3):
    """Inside every 10 s step (5 points), the density the FMU integrates is pymsis's at the same point and
    time (the limit from the left: NRLMSIS jumps every 3 h with its ap), within the acceptance's 1 % RMS and
    3 % max; the arc spans the 3-hourly edge at 03 UT on 11 May. Without the multiplier it is 40-80 % off."""
    sc = load_scenario(GANNON).replace({"scenario.epoch": "2024-05-11T02:30:00Z", "scenario.duration_h": 1.0})
    atmosphere, t, r, density = _fly(sc, truth_fmu3, 1.0)
    assert isinstance(atmosphere, NrlmsisAtmosphere)
    reference = atmosphere.density(t - 1e-6, r)
    error = density / reference - 1.0
    assert np.sqrt(np.mean(error**2)) <= 0.01 and np.max(np.abs(error)) <= 0.03
    _, t0, r0, table = _fly(sc, truth_fmu3, 0.1, applied=False)
    assert np.max(np.abs(table / atmosphere.density(t0 - 1e-6, r0) - 1.0)) > 0.2  # the check can fail


def test_the_point_nrlmsis_is_evaluated_at_is_the_fmu_s():
    """Longitude from the FMU's Earth rotation angle: at the epoch 2024-05-10 00 UT the ERA is 228.3 deg (IAU
    2000: 2 pi (0.7790572732640 + 1.00273781191135448 Du)), so the inertial x axis is at longitude -228.3 deg;
    latitude and altitude are geodetic (WGS84): on the pole axis the altitude is r - b."""
    from cosim.world.truth_atmosphere import earth_rotation_angle, geodetic

    jd = 2460440.5
    du = jd - 2451545.0
    era = math.degrees(2 * math.pi * ((0.7790572732640 + 1.00273781191135448 * du) % 1.0))
    theta = earth_rotation_angle(jd, 0.0)
    lon, lat, alt = geodetic(np.array([[7.0e6, 0.0, 0.0], [0.0, 0.0, 7.0e6]]), np.array([theta, theta]))
    assert math.degrees(float(theta)) == pytest.approx(era, abs=1e-6)
    assert lon[0] == pytest.approx(((-era + 180.0) % 360.0) - 180.0, abs=1e-6)
    assert lat[0] == pytest.approx(0.0, abs=1e-9) and alt[0] == pytest.approx(7.0e6 - 6378137.0, abs=1e-3)
    assert lat[1] == pytest.approx(90.0) and alt[1] == pytest.approx(7.0e6 - 6356752.314245, abs=1e-3)


# --- scenario keys and their faults (exit 2, naming the key or the file) --------------------------------
def test_scenario_epoch_sets_the_plant_epoch_and_survives_a_round_trip(tmp_path):
    sc = load_scenario(GANNON)
    assert sc.plant.epoch_jd == pytest.approx(2460438.5) and sc.scenario.epoch == "2024-05-08T00:00:00Z"
    path = tmp_path / "again.toml"
    path.write_text(sc.to_toml())
    assert load_scenario(path) == sc.replace({}) or load_scenario(path).plant == sc.plant
    later = sc.replace({"scenario.epoch": "2024-10-11T00:00:00Z"})
    assert later.plant.epoch_jd == pytest.approx(2460594.5)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"scenario.epoch": "2030-01-01T00:00:00Z"}, "scenario.epoch: the run from 2030-01-01"),
        ({"scenario.epoch": "1957-10-02T00:00:00Z"}, "outside the observed space-weather record"),
        ({"scenario.epoch": "2024-05-10T00:00:00"}, "scenario.epoch: '2024-05-10T00:00:00' must be UTC"),
        ({"scenario.epoch": "10 May 2024"}, "scenario.epoch: '10 May 2024' is not an ISO 8601 time"),
        ({"plant.epoch_jd": 2460000.5}, "plant.epoch_jd: 2460000.5 is not scenario.epoch"),
        ({"plant.density_model": "harris-priester"}, "plant.density_model: 'harris-priester' with plant.atmosphere"),
        ({"plant.atmosphere": "msis"}, "plant.atmosphere: 'msis' is not one of"),
        ({"space_weather": [{"start_h": 1.0, "end_h": 2.0, "density_scale": 2.0}]}, "space_weather: multipliers"),
        (
            {
                "space_weather_indices": [
                    {"time_h": 5.0, "f107": 150, "f107a": 150, "ap": 4},
                    {"time_h": 1.0, "f107": 150, "f107a": 150, "ap": 4},
                ]
            },
            "space_weather_indices: the rows' time_h must increase",
        ),
        ({"space_weather_indices": [{"time_h": 0.0, "f107": 150, "f107a": 150, "ap": 500}]}, "ap: 500 is above"),
    ],
)
def test_bad_atmosphere_keys_are_refused_naming_the_key(changes, message):
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(").replace("[", r"\[")):
        load_scenario(GANNON).replace(changes)


def test_indices_without_nrlmsis_are_refused():
    with pytest.raises(ScenarioError, match=r"space_weather_indices: only for an NRLMSIS truth"):
        load_scenario("vleo-250km").replace(
            {"space_weather_indices": [{"time_h": 0.0, "f107": 150.0, "f107a": 150.0, "ap": 4.0}]}
        )


def test_a_missing_record_names_the_file(tmp_path, monkeypatch):
    missing = tmp_path / "nowhere" / "SW-All.txt"
    monkeypatch.setenv(RECORD_ENV, str(missing))
    with pytest.raises(ScenarioError, match=f"plant.atmosphere: space-weather record {missing}: cannot read it"):
        load_scenario(GANNON)


def _copy_record(tmp_path: Path, edit) -> Path:
    lines = record_path().read_text().splitlines()
    path = tmp_path / "SW-broken.txt"
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


def test_a_truncated_record_names_the_file(tmp_path, monkeypatch):
    path = _copy_record(tmp_path, lambda lines: lines[: lines.index("END OBSERVED") - 500])
    monkeypatch.setenv(RECORD_ENV, str(path))
    with pytest.raises(ScenarioError, match=f"space-weather record {path}: truncated \\(no 'END OBSERVED'"):
        load_scenario(GANNON)
    with pytest.raises(SpaceWeatherError, match="truncated"):
        read_record()


def test_a_record_line_cut_short_names_the_file_and_the_line(tmp_path, monkeypatch):
    def cut(lines):
        i = next(i for i, line in enumerate(lines) if line.startswith("2024 05 09"))
        lines[i] = lines[i][:60]
        return lines

    path = _copy_record(tmp_path, cut)
    monkeypatch.setenv(RECORD_ENV, str(path))
    with pytest.raises(ScenarioError, match=rf"space-weather record {path}, line \d+: \d+ fields, a full observed day"):
        load_scenario(GANNON)


def test_a_record_that_ends_before_the_run_names_the_file_and_its_end(tmp_path, monkeypatch):
    def end_early(lines):
        i = next(i for i, line in enumerate(lines) if line.startswith("2024 05 12"))
        j = lines.index("END OBSERVED")
        return lines[:i] + lines[j:]

    path = _copy_record(tmp_path, end_early)
    monkeypatch.setenv(RECORD_ENV, str(path))
    with pytest.raises(ScenarioError, match=rf"scenario.epoch: .* outside the observed space-weather record {path} "):
        load_scenario(GANNON)


def test_the_cli_exits_2_for_an_epoch_outside_the_record(capsys):
    from cosim.cli import main

    status = main(["run", GANNON, "--set", "scenario.epoch=2031-01-01T00:00:00Z", "--quiet", "--no-report"])
    assert status == 2
    assert "scenario.epoch: the run from 2031-01-01" in capsys.readouterr().err


# --- phases and storms -----------------------------------------------------------------------------------
def test_nrlmsis_phases_are_utc_days_and_storms_the_ap_of_kp_5_or_more():
    sc = load_scenario(GANNON)
    assert atmosphere_phases_h(sc) == [(24.0 * d, 24.0 * (d + 1)) for d in range(6)]
    storms = storm_windows_h(sc)
    # 10 May 15 UT (ap 179 from 15 UT; 39 at 12 UT? no: 22) to 12 May ~06 UT: the Gannon storm
    assert storms[0][0] == pytest.approx(63.0) and 96.0 < storms[0][1] < 110.0
    later = sc.replace({"scenario.epoch": "2024-05-10T09:00:00Z", "scenario.duration_h": 30.0})
    assert atmosphere_phases_h(later) == [(0.0, 15.0), (15.0, 30.0)]


def test_table_atmosphere_phases_are_the_constant_stretches_of_its_multipliers():
    assert atmosphere_phases_h(load_scenario("vleo-storm")) == [(0.0, 12.0), (12.0, 18.0), (18.0, 24.0), (24.0, 36.0)]
    assert atmosphere_phases_h(load_scenario("vleo-250km")) == [(0.0, 51.0)]


def _scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    from rerun.chunk import RrdReader

    steps: list[int] = []
    values: list[float] = []
    stream = RrdReader(path).stream().filter(content=entity, is_static=False, components="Scalars:scalars")
    for chunk in stream.to_chunks():
        batch = chunk.to_record_batch()
        steps.extend(batch.column("step").to_pylist())
        values.extend(np.concatenate([np.atleast_1d(v) for v in batch.column("Scalars:scalars").to_pylist()]))
    order = np.argsort(steps)
    return np.asarray(steps)[order], np.array(values, dtype=np.float64)[order]


# --- the run -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gannon_short(tmp_path_factory, truth_fmu3):
    import cosim

    out = tmp_path_factory.mktemp("gannon")
    overrides = {
        "scenario.epoch": "2024-05-10T20:00:00Z",
        "commissioning.samples": 2000,
        "orbit.approach_h": 0.5,
        "orbit.initial_offset_rtn_m": [0.0, -60.0, 0.0],
    }
    with redirect_stderr(io.StringIO()):
        return cosim.run(GANNON, mode="both", plant=truth_fmu3, duration_h=3.0, overrides=overrides, out_dir=out)


@pytest.mark.slow
def test_a_storm_run_has_the_hourly_drag_truth_in_its_series_metrics_and_recording(gannon_short):
    import json

    from cosim.outputs.series_io import load_series

    folder = gannon_short.metrics_path.parent
    run = load_series(folder / "series.npz")
    hours = run.signals["adaptive"]["drag_truth_time_s"]
    truth = run.signals["adaptive"]["drag_truth"][:, 0]
    assert hours.tolist() == [0.0, 3600.0, 7200.0, 10800.0]
    theory = run.theory[list(run.coefficient_names).index("drag")]
    # NRLMSIS in the storm (10 May 20-23 UT) is denser than Vallado's table at 250 km: a larger coefficient
    # (both negative); the deployed model starts from the table's
    assert np.all(truth / theory > 1.3)
    assert run.storm_windows_h == [(0.0, 3.0)]
    doc = json.loads((folder / "metrics.json").read_text())
    (phase,) = doc["adaptive"]["identification"]["phases"]  # one UTC day: the run ends before midnight
    assert (phase["start_h"], phase["end_h"]) == (0.0, 3.0)
    assert phase["truth_projection_drag"] / theory > 1.3
    assert phase["deployed_drag_at_end"] == doc["adaptive"]["final_coefficients"]["drag"]
    assert "Drag tracking, adaptive" in gannon_short.table()
    steps, values = _scalars(gannon_short.recording_path, "/model/coefficients/drag/truth/adaptive")
    np.testing.assert_allclose(values, truth, rtol=1e-12)
    assert steps.tolist() == [0, 60, 120, 180]


# --- the drag's tracking, on records made up here ---------------------------------------------------------
def _records(hours: float, drag_scale, thrust_rtn=None):
    """Control nodes 60 s apart on a 250 km equatorial circle, the truth's drag = drag_scale(t) x the library's
    drag field at its theoretical coefficient (so the truth projection is known), the deployed drag given."""
    from controllers.kernel.library import SpacecraftProperties, default_library
    from controllers.kernel.units import EARTH
    from cosim.master.step import StepRecord

    library = default_library(EARTH.equatorial_radius + 250e3, 45.546e3)
    theory = library.theoretical_coefficients(EARTH, SpacecraftProperties(0.022, 7.248e-11))
    k = library.index("drag")
    a = EARTH.equatorial_radius + 250e3
    n = math.sqrt(EARTH.mu / a**3)
    records = []
    for i in range(round(hours * 60) + 1):
        t = 60.0 * i
        r = a * np.array([math.cos(n * t), math.sin(n * t), 0.0])
        v = a * n * np.array([-math.sin(n * t), math.cos(n * t), 0.0])
        field = library.evaluate(library.units.state_to_canonical(np.concatenate([r, v])[None, :]))[0, k]
        a_drag = library.units.acceleration_to_si(drag_scale(t) * theory[k] * field)
        coefficients = theory.copy()
        records.append(
            StepRecord(
                step=i, time_s=t, r_true=r, v_true=v, r_estimate=r, v_estimate=v, r_reference=r, v_reference=v,
                position_error_rtn=np.zeros(3), navigation_position_error=0.0, navigation_velocity_error=0.0,
                thrust_rtn=np.zeros(3), delta_v=0.0, delta_v_lower_bound=0.0, coefficients=coefficients,
                a_natural_true=a_drag, a_nongravitational_true=a_drag,
            )
        )  # fmt: skip
    return library, theory, records


def test_the_hourly_truth_and_the_phases_recover_a_known_drag_step():
    """The truth's drag is 1x its field until 4 h, then 2x: the hourly (orbit-centred) projection is 1 and 2
    times the coefficient away from the step, the phases' projections are 1 and 2 exactly, and the deployed
    drag (the theory throughout) is within 10 % of the first phase at once and never of the second."""
    from cosim.outputs import drag_tracking

    library, theory, records = _records(8.0, lambda t: 1.0 if t < 4 * 3600.0 else 2.0)
    t = np.array([r.time_s for r in records])
    r, v = np.array([x.r_true for x in records]), np.array([x.v_true for x in records])
    a = np.array([x.a_nongravitational_true for x in records])
    num, den = drag_tracking.projection_terms(library, r, v, a, t)
    period = drag_tracking.orbital_period(r[0], v[0], library.units.mu)
    hourly = drag_tracking.hourly_truth(t, num, den, period)
    c = theory[library.index("drag")]
    assert hourly[0].tolist() == [3600.0 * h for h in range(9)]
    np.testing.assert_allclose(hourly[1][[0, 1, 2, 6, 7, 8], 0] / c, [1, 1, 1, 2, 2, 2], rtol=1e-9)
    assert 1.2 < hourly[1][4, 0] / c < 1.8  # the window straddles the step
    deployed = np.full((t.size, 1), c)
    phases = drag_tracking.phase_report(t, num, den, deployed, [(0.0, 4.0), (4.0, 8.0)], hourly)
    assert [p["truth_projection_drag"] / c for p in phases] == pytest.approx([1.0, 2.0], rel=1e-9)
    assert phases[0]["hours_to_within_10_percent"] == 0.0 and phases[1]["hours_to_within_10_percent"] is None
    assert phases[1]["hours_within_10_percent_of_hourly_truth"] == 0
    summary = drag_tracking.tracking_summary(t, deployed, hourly, approach_s=3600.0)
    assert summary["hours_after_approach"] == 8 and summary["hours_within_10_percent"] == 3  # 1, 2, 3 h
    # the recorder's streaming version gives the same numbers
    stream = drag_tracking.HourlyDragTruth(library)
    marks = [m for x in records for m in stream.add(x.step, x.time_s, x.r_true, x.v_true, x.a_nongravitational_true)]
    marks += stream.finish()
    assert [m[1] for m in marks] == hourly[0].tolist()
    np.testing.assert_allclose([m[2][0] for m in marks], hourly[1][:, 0], rtol=1e-12)


def test_thrust_below_drag_is_reported_and_left_out_of_the_verdict():
    """Drag 3x the field from 2 h to 3 h, above a thrust bound of 2x the quiet drag (orbit-mean): the window
    is reported, the station-keeping verdict leaves it (and the approach time after it) out, and says so."""
    from controllers.kernel.units import EARTH
    from cosim.master.step import ModeSeries
    from cosim.outputs.judging import RunContext, thrust_below_drag
    from cosim.outputs.metrics import compute_metrics

    library, theory, records = _records(6.0, lambda t: 3.0 if 2 * 3600.0 <= t < 3 * 3600.0 else 1.0)
    quiet = float(np.linalg.norm(records[0].a_nongravitational_true))
    series = ModeSeries("adaptive", records)
    windows = thrust_below_drag(series, 2.0 * quiet, EARTH.mu)
    assert len(windows) == 1
    (start, end) = windows[0]
    # The orbit-mean (1 + 2 f, f the part of the centred 1.49 h orbit inside the 1 h stretch) is above 2x quiet
    # where f > 1/2: the orbit overlaps the stretch by more than 0.746 h, from 2.0 h to 3.0 h.
    assert start == pytest.approx(2.0, abs=0.05) and end == pytest.approx(3.0, abs=0.05)
    context = RunContext(
        1800.0, library.coefficient_names, library=library, theory=theory, max_thrust_accel=2.0 * quiet
    )
    m = compute_metrics(series, context, complete=True, wall_time_s=1.0)
    assert m.thrust_below_drag_hours == pytest.approx(end - start)
    assert "thrust below drag from" in m.station_kept_reason and m.station_kept
    assert not thrust_below_drag(series, 4.0 * quiet, EARTH.mu)


def test_an_epoch_is_dispersed_over_a_range_to_whole_hours(tmp_path):
    from cosim.campaign.spec import expand, load_campaign

    path = tmp_path / "epochs.toml"
    path.write_text(
        '[campaign]\nname = "epochs"\nbase = "vleo-gannon-2024"\nseeds = 3\n[base]\n"scenario.duration_h" = 6.0\n'
        '[[dispersion]]\nkey = "scenario.epoch"\ndistribution = "uniform"\n'
        'min = "2024-05-01T00:00:00Z"\nmax = "2024-05-31T00:00:00Z"\n'
    )
    runs = expand(load_campaign(path))
    epochs = [r.params["scenario.epoch"] for r in runs]
    assert len(set(epochs)) == 3 and all(e.startswith("2024-05-") and e.endswith(":00:00Z") for e in epochs)
    assert all(f'epoch = "{e}"' in r.scenario_toml for e, r in zip(epochs, runs, strict=True))
    assert expand(load_campaign("storms-2024"))[0].grid_label == "epoch=2024-05-11T00:00:00Z"
    path.write_text(path.read_text().replace('min = "2024-05-01T00:00:00Z"', 'min = "May 2024"'))
    with pytest.raises(ScenarioError, match=r"dispersion\[0\].min: 'May 2024' is not an ISO 8601 time"):
        load_campaign(path)
