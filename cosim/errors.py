"""The exceptions that mean "bad input or environment": the CLI reports them without a traceback."""

from __future__ import annotations

from cosim.world.plant import FmuInterfaceError, PlantParameterError, PlantStepError
from cosim.recording import RecordingError
from cosim.render import RenderError
from cosim.scenario import ScenarioError
from fmu.build import FmuBuildError

__all__ = ["USER_ERRORS"]

USER_ERRORS: tuple[type[BaseException], ...] = (
    ScenarioError,
    FmuInterfaceError,
    PlantParameterError,
    PlantStepError,
    FmuBuildError,
    RecordingError,
    RenderError,
    FileNotFoundError,
)
