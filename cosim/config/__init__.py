"""Typed scenarios, loaded from TOML and validated (this package's facade).

A scenario file has one table per part of the loop (``[scenario]``, ``[spacecraft]``, ``[plant]``,
``[commissioning]``, ``[identification]``, ``[orbit]``, ``[reference]``, ``[sensor]``, ``[navigation]``,
``[control]``, ``[guidance]``, ``[adaptation]``), an optional array of ``[[space_weather]]`` events (multipliers of
the table atmosphere) and an optional array of ``[[space_weather_indices]]`` (the F10.7 and ap an NRLMSIS truth
takes instead of the record's; docs/truth_model.md). Every key carries its unit in its name (``altitude_km``,
``max_thrust_n``, ``interval_s``); a key with a wrong unit is an unknown key. Every key's type, unit, bounds and
description are in docs/scenario-keys.md (``orbit-cosim keys``), generated from the schema.

A file may start with ``extends = "vleo-250km"`` and state only what differs (:mod:`cosim.config.loading`).

Validation collects *all* problems of a file and raises one :class:`ScenarioError` that names the file and
each key path, e.g. ``vleo.toml: orbit.altitude_km: 80.0 is below the minimum 100``.

Shipped scenarios live in ``cosim/scenarios/*.toml``; :func:`load_scenario` accepts a shipped name or a path.

The modules behind this facade:

- :mod:`cosim.config.fields`: the declaration of one key (default, unit, bounds, description);
- :mod:`cosim.config.world_tables`, :mod:`cosim.config.flight_tables`: the tables' keys;
- :mod:`cosim.config.document`: the tables of a scenario and its TOML form;
- :mod:`cosim.config.values`, :mod:`cosim.config.checks`: each key's type and bounds, the cross-field checks;
- :mod:`cosim.config.scenario`: :class:`~cosim.config.scenario.Scenario`, the validated scenario, and
  :func:`~cosim.config.scenario.parse_scenario`;
- :mod:`cosim.config.loading`: shipped names, paths and ``extends``; :mod:`cosim.config.tomlfile`: reading a TOML file
  that may be hostile;
- :mod:`cosim.config.keys`: the keys listed (``orbit-cosim keys``) and docs/scenario-keys.md.
"""

from __future__ import annotations

from cosim.config.document import dumps_toml
from cosim.config.fields import ScenarioError
from cosim.config.flight_tables import (
    AdaptationSettings,
    ControlSettings,
    GuidanceSettings,
    IdentificationConfig,
    NavigationSettings,
)
from cosim.config.loading import SCENARIO_DIR, load_scenario, shipped_scenarios
from cosim.config.scenario import Scenario, parse_scenario
from cosim.config.tomlfile import tomllib as tomllib  # re-exported: the CLI and the campaigns import it from here
from cosim.config.world_tables import (
    CommissioningConfig,
    OrbitConfig,
    PlantConfig,
    ReferenceConfig,
    ScenarioInfo,
    SensorSettings,
    SpacecraftConfig,
    SpaceWeatherEvent,
    SpaceWeatherIndex,
)

__all__ = [
    "ScenarioError",
    "Scenario",
    "ScenarioInfo",
    "SpacecraftConfig",
    "PlantConfig",
    "CommissioningConfig",
    "IdentificationConfig",
    "OrbitConfig",
    "ReferenceConfig",
    "SensorSettings",
    "NavigationSettings",
    "ControlSettings",
    "GuidanceSettings",
    "AdaptationSettings",
    "SpaceWeatherEvent",
    "SpaceWeatherIndex",
    "load_scenario",
    "parse_scenario",
    "dumps_toml",
    "shipped_scenarios",
    "SCENARIO_DIR",
]
