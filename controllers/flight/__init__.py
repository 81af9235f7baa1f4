"""The flight software's executive: the one interface the co-simulation master talks to.

* :class:`Commissioning` (commissioning phase): fixes in, the first identified model out.
* :class:`FlightSoftware` (operations, one per mode): fixes in at the sensor rate, thrust out at the control
  rate; it owns navigation, identification, supervision, guidance and control, their schedule, and every
  flow between them (model deployment, the known-acceleration feeds, the filter's process noise).

Both are built from one flight-side configuration (:mod:`controllers.flight.config`) and report through
plain data (:mod:`controllers.flight.messages`).
"""

from controllers.flight.commissioning import Commissioning, CommissioningFailed, CommissioningResult
from controllers.flight.config import (
    FLIGHT_MODES,
    CommissioningConfig,
    FieldEstimationSettings,
    FlightConfig,
    FrontEnd,
    IdentificationConfig,
    StatePrior,
)
from controllers.flight.messages import FlightEvent, FlightTelemetry
from controllers.flight.operations import FlightSoftware, Thruster

__all__ = [
    "Commissioning",
    "CommissioningConfig",
    "CommissioningFailed",
    "CommissioningResult",
    "FlightSoftware",
    "FlightConfig",
    "FieldEstimationSettings",
    "IdentificationConfig",
    "FlightEvent",
    "FlightTelemetry",
    "FrontEnd",
    "StatePrior",
    "Thruster",
    "FLIGHT_MODES",
]
