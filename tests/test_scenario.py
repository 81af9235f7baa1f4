"""Scenario files: every shipped one loads; malformed ones are refused with the key and the file named."""

from __future__ import annotations

import pytest

from cosim.config import ScenarioError, load_scenario, shipped_scenarios

REQUIRED = {"commissioning-900km", "vleo-250km", "vleo-sso", "vleo-storm"}


def test_required_scenarios_are_shipped_and_valid():
    assert REQUIRED <= set(shipped_scenarios())
    for name in shipped_scenarios():
        sc = load_scenario(name)
        assert sc.name == name
        assert sc.sensor.interval_s <= sc.control.interval_s


def test_thesis_scenario_values():
    sc = load_scenario("vleo-250km")
    assert sc.scenario.duration_h == 51.0
    assert sc.commissioning.altitude_km == 900.0 and sc.commissioning.samples == 24000
    assert sc.orbit.altitude_km == 250.0 and sc.orbit.inclination_deg == 0.0
    # The thrust bound must cancel the 250 km drag (about 4.2e-5 m/s^2 for Cd A/m = 0.022) with margin.
    assert sc.max_thrust_acceleration > 3 * 4.2e-5


def test_sso_scenario_is_goce_like():
    sc = load_scenario("vleo-sso")
    assert 250.0 <= sc.orbit.altitude_km <= 260.0
    assert 96.0 < sc.orbit.inclination_deg < 97.5
    assert sc.spacecraft.min_thrust_n == pytest.approx(1e-3) and sc.spacecraft.max_thrust_n == pytest.approx(20e-3)


def test_space_weather_scales_density_in_time():
    sc = load_scenario("vleo-storm")
    assert sc.density_scale_at(0.0) == 1.0
    assert sc.density_scale_at(13 * 3600.0) == 2.0
    assert sc.density_scale_at(20 * 3600.0) == 1.5


def _write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("[orbit]\naltitude_km = 80.0\n", "orbit.altitude_km: 80.0 is below the minimum 100"),
        ("[orbit]\naltitude_m = 250000.0\n", "orbit.altitude_m: unknown key (did you mean altitude_km?)"),
        ("[spacecraft]\nmass_kg = -5.0\n", "spacecraft.mass_kg: -5.0 is not above the minimum 0"),
        ('[spacecraft]\nmass_kg = "heavy"\n', "spacecraft.mass_kg: expected a number"),
        ("[control]\nhorizon_steps = 2.5\n", "control.horizon_steps: expected an integer"),
        ('[reference]\nkind = "spiral"\n', "reference.kind: 'spiral' is not one of"),
        ("[orbitt]\naltitude_km = 300.0\n", "orbitt: unknown table"),
        ("[orbit]\ninitial_offset_rtn_m = [1.0, 2.0]\n", "orbit.initial_offset_rtn_m: expected 3 elements"),
        ("[[space_weather]]\nstart_h = 5.0\nend_h = 2.0\ndensity_scale = 2.0\n", "end_h (2.0) must be after"),
        ("[[space_weather]]\nstart_h = 5.0\ndensity_scale = 2.0\n", "space_weather[0].end_h: required key"),
        ("[spacecraft]\nmax_thrust_n = 0.001\nmin_thrust_n = 0.002\n", "spacecraft.min_thrust_n"),
        ("[sensor]\ninterval_s = 7.0\n", "sensor.interval_s: must divide control.interval_s"),
        ("[orbit\naltitude_km = 300.0\n", "not valid TOML"),
        ("[control]\neffort_axis_weights = [10.0, 0.0, 10.0]\n", "control.effort_axis_weights[1]: 0.0 is not above"),
        (
            '[control]\neffort = "l1"\neffort_axis_weights = [10.0, 1.0, 10.0]\n',
            "control.effort_axis_weights: must be equal with effort",
        ),
        ('[control]\neffort = "l1"\nterminal_cost = "lqr"\n', 'control.terminal_cost: "lqr" needs effort'),
        ('[control]\nterminal_cost = "riccati"\n', "control.terminal_cost: 'riccati' is not one of"),
        # J2 at 250 km is 1.36e-2 m/s^2 on the equator, 68 times the 2e-4 m/s^2 bound.
        ('[reference]\nkind = "circular"\n', "holding it against J2 at 250 km takes at least 0.0136 m/s^2"),
    ],
)
def test_bad_scenarios_name_key_and_file(tmp_path, text, fragment):
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text))
    message = str(info.value)
    assert "bad.toml" in message
    assert fragment in message


def test_all_problems_are_reported_at_once(tmp_path):
    text = "[orbit]\naltitude_km = 50.0\ninclination_deg = 200.0\n[spacecraft]\nmass_kg = 0.0\n"
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text))
    assert len(info.value.problems) == 3


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match="vleo-250km"):
        load_scenario("no-such-scenario")


def test_overrides_are_validated():
    sc = load_scenario("vleo-250km")
    assert sc.with_overrides(duration_h=2.0, seed=7).scenario.duration_h == 2.0
    with pytest.raises(ScenarioError, match="--duration"):
        sc.with_overrides(duration_h=-1.0)
    with pytest.raises(ScenarioError, match="--seed"):
        sc.with_overrides(seed=-3)
