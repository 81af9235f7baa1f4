"""The exceptions that mean "bad input or environment": the CLI reports them without a traceback.

This module stays light: it must not load Rerun or CasADi, so that ``orbit-cosim scenarios`` and a bad
scenario file are answered at once. The recording's own errors are therefore defined here.
"""

from __future__ import annotations

from controllers.kernel.compile_cache import CompileCacheError
from cosim.config import ScenarioError
from cosim.master.feasibility import InfeasibleRunError
from cosim.outputs.output import OutputError
from cosim.outputs.render import RenderError
from cosim.world.plant import FmuInterfaceError, PlantParameterError, PlantStepError
from fmu.build import FmuBuildError

__all__ = ["USER_ERRORS", "RecordingError", "RecorderClosedError", "CommissioningError"]


class RecordingError(RuntimeError):
    """A recording could not be written as asked."""


class RecorderClosedError(RecordingError):
    """The recorder was used after :meth:`cosim.outputs.recording.Recorder.close`."""


class CommissioningError(RuntimeError):
    """Commissioning could not produce a data set to identify from (what went wrong, and the keys to look at)."""


USER_ERRORS: tuple[type[BaseException], ...] = (
    ScenarioError,
    InfeasibleRunError,
    FmuInterfaceError,
    PlantParameterError,
    PlantStepError,
    FmuBuildError,
    RecordingError,
    RenderError,
    OutputError,
    CommissioningError,
    CompileCacheError,
    FileNotFoundError,
)
