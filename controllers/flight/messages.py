"""What the flight software tells the world: events and, at every control node, its telemetry.

Both are plain data (SI, inertial). The master copies the telemetry into its step record beside the truth,
for the series, the recorder and the metrics; nothing flows back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FlightEvent", "FlightTelemetry"]


@dataclass(frozen=True)
class FlightEvent:
    """Something the flight software did or saw.

    Attributes:
        step: the control node k the event belongs to (events between nodes k and k + 1 carry k).
        time_s: when [s]; kind: a short identifier (``navigation_*``, ``supervisor_*``, ``guidance_*``,
            ``nmpc_fallback``, ``no_estimate``, ``model_update``, ``field_estimate``, ...); message: a sentence.
        values: the numbers behind it (plain data), or None.
        coefficients: a deployed model's coefficients (canonical), for ``model_update``; else None.
    """

    step: int
    time_s: float
    kind: str
    message: str
    values: dict | None = None
    coefficients: np.ndarray | None = None


@dataclass(frozen=True)
class FlightTelemetry:
    """The flight software's state at control node k, after its decision there.

    Attributes:
        step: k; x_estimate: the navigation estimate [r, v] (6,) [m, m/s] (NaN before it starts).
        thrust: the thrust acceleration commanded over [t_k, t_k+1] (3,) [m/s^2], as the thruster gives it.
        coefficients: the deployed model's coefficients (canonical).
        nmpc_solve_time_s: the NMPC solve's wall time [s] (NaN without a solve); nmpc_fallback: the solve fell
            back to the previous plan.
        nmpc_plan: the NMPC's predicted positions (N + 1, 3) [m], or None.
        candidate_coefficients: the recursive estimate (canonical), or None while there is none.
        rls_covariance_trace: trace of the recursive estimator's covariance (canonical; NaN without one).
        prediction_gap, prediction_gap_threshold: the supervisor's candidate-versus-deployed gap and its
            threshold (canonical; NaN without a supervisor or before a comparison).
        guidance_target: the guidance's planned deviation from the reference at the node [m], inertial, or None
            in station keeping.
        effort_scale: the noise-aware multiplier of the NMPC's effort weight (1 = as tuned).
    """

    step: int
    x_estimate: np.ndarray
    thrust: np.ndarray
    coefficients: np.ndarray
    nmpc_solve_time_s: float = math.nan
    nmpc_fallback: bool = False
    nmpc_plan: np.ndarray | None = None
    candidate_coefficients: np.ndarray | None = None
    rls_covariance_trace: float = math.nan
    prediction_gap: float = math.nan
    prediction_gap_threshold: float = math.nan
    guidance_target: np.ndarray | None = None
    effort_scale: float = 1.0
