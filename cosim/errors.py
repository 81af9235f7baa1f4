"""The exceptions that mean "bad input or environment": the CLI reports them without a traceback.

This module stays light: it must not load Rerun or CasADi, so that ``orbit-cosim scenarios`` and a bad
scenario file are answered at once: each room defines its errors in a light module (the recording's in
:mod:`cosim.outputs.output`, commissioning's in :mod:`cosim.master.feasibility`).
"""

from __future__ import annotations

from controllers.kernel.compile_cache import CompileCacheError
from cosim.config import ScenarioError
from cosim.master.feasibility import CommissioningError, InfeasibleRunError
from cosim.outputs.output import OutputError, RecordingError
from cosim.outputs.render import RenderError
from cosim.world.plant import FmuInterfaceError, PlantParameterError, PlantStepError
from fmu.build import FmuBuildError

__all__ = ["USER_ERRORS"]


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
