"""The scenario: its schema, its loading and its validation (the facade is :mod:`cosim.scenario`).

- :mod:`cosim.config.fields`: the declaration of one key (default, unit, bounds, description);
- :mod:`cosim.config.world_tables`, :mod:`cosim.config.flight_tables`: the tables' keys;
- :mod:`cosim.config.document`: the tables of a scenario and its TOML form;
- :mod:`cosim.config.values`, :mod:`cosim.config.checks`: each key's type and bounds, the cross-field checks;
- :mod:`cosim.config.scenario`: :class:`~cosim.config.scenario.Scenario`, the validated scenario, and
  :func:`~cosim.config.scenario.parse_scenario`;
- :mod:`cosim.config.loading`: shipped names, paths and ``extends``;
- :mod:`cosim.config.keys`: the keys listed (``orbit-cosim keys``) and docs/scenario-keys.md.
"""
