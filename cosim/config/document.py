"""The scenario document: the tables of a scenario, one per part of the loop, and its TOML form."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from cosim.config.flight_tables import (
    AdaptationSettings,
    ControlSettings,
    GuidanceSettings,
    IdentificationConfig,
    NavigationSettings,
)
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

__all__ = ["ScenarioTables", "dumps_toml", "toml_value", "SECTIONS", "ARRAY_TABLES"]

ARRAY_TABLES = {"space_weather": SpaceWeatherEvent, "space_weather_indices": SpaceWeatherIndex}


@dataclass(frozen=True)
class ScenarioTables:
    scenario: ScenarioInfo = field(default_factory=ScenarioInfo)
    spacecraft: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    commissioning: CommissioningConfig = field(default_factory=CommissioningConfig)
    identification: IdentificationConfig = field(default_factory=IdentificationConfig)
    orbit: OrbitConfig = field(default_factory=OrbitConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    sensor: SensorSettings = field(default_factory=SensorSettings)
    navigation: NavigationSettings = field(default_factory=NavigationSettings)
    control: ControlSettings = field(default_factory=ControlSettings)
    guidance: GuidanceSettings = field(default_factory=GuidanceSettings)
    adaptation: AdaptationSettings = field(default_factory=AdaptationSettings)
    space_weather: tuple[SpaceWeatherEvent, ...] = ()
    space_weather_indices: tuple[SpaceWeatherIndex, ...] = ()
    source: str = "<defaults>"

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def max_thrust_acceleration(self) -> float:
        """Thrust bound as an acceleration [m/s^2] at the initial mass."""
        return self.spacecraft.max_thrust_n / self.spacecraft.mass_kg

    @property
    def approach_deadline_s(self) -> float | None:
        """``orbit.approach_h`` as a deadline [s], or None when the guidance chooses the arrival ("auto")."""
        value = self.orbit.approach_h
        return None if isinstance(value, str) else float(value) * 3600.0

    @property
    def approach_budget_s(self) -> float:
        """The time the transfer may take [s]: the deadline, or ``guidance.max_approach_h`` with "auto"."""
        deadline = self.approach_deadline_s
        return self.guidance.max_approach_h * 3600.0 if deadline is None else deadline

    def density_scale_at(self, t_s: float) -> float:
        """The space-weather density multiplier at operations time t [s] (1 outside every event)."""
        scale = 1.0
        for ev in self.space_weather:
            if ev.start_h * 3600.0 <= t_s < ev.end_h * 3600.0:
                scale *= ev.density_scale
        return scale

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the TOML document that describes it (tables of plain values; no ``source``)."""

        def plain(value: Any) -> Any:
            if isinstance(value, tuple):
                return [plain(v) for v in value]
            return value

        doc: dict[str, Any] = {}
        for name in SECTIONS:
            value = getattr(self, name)
            if name in ARRAY_TABLES:
                doc[name] = [{k: plain(v) for k, v in dataclasses.asdict(ev).items()} for ev in value]
            else:
                doc[name] = {k: plain(v) for k, v in dataclasses.asdict(value).items() if v is not None}
        if self.scenario.epoch is not None:
            del doc["plant"]["epoch_jd"]  # it follows scenario.epoch
        return doc

    def to_toml(self) -> str:
        """The scenario as a TOML file that :func:`load_scenario` reads back to an equal scenario."""
        return dumps_toml(self.to_dict())


def dumps_toml(doc: Mapping[str, Any]) -> str:
    """A scenario document (tables of plain values, the space weather arrays of tables) as TOML text."""
    lines: list[str] = []
    for table, values in doc.items():
        if table in ARRAY_TABLES:
            for event in values:
                lines += ["", f"[[{table}]]", *(f"{k} = {toml_value(v)}" for k, v in event.items())]
        else:
            lines += ["", f"[{table}]", *(f"{k} = {toml_value(v)}" for k, v in values.items())]
    return "\n".join(lines).lstrip() + "\n"


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


SECTIONS = {f.name: f for f in dataclasses.fields(ScenarioTables) if f.name not in ("source",)}
