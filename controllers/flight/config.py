"""The flight software's configuration: what the mission gives each phase's software, in SI.

One frozen record per phase. The world side (``cosim.assembly``) translates a scenario into these; nothing
here knows the scenario file, the plant or the truth.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from controllers.guidance.guidance import GuidanceConfig
from controllers.identification.field_estimation import FieldEstimationConfig
from controllers.identification.recursive import RlsConfig
from controllers.identification.sindy import SelectionConfig
from controllers.identification.supervisor import SupervisorConfig
from controllers.kernel.harmonics import FieldConstants
from controllers.kernel.library import CandidateLibrary, SindyModel
from controllers.navigation.filter import NavigationConfig
from controllers.navigation.measurements import GnssFix

__all__ = [
    "FrontEnd",
    "StatePrior",
    "FieldEstimationSettings",
    "CommissioningConfig",
    "FlightConfig",
    "FLIGHT_MODES",
]

#: The operations modes: "adaptive" identifies and redeploys; "fixed" flies the commissioning model.
FLIGHT_MODES = ("adaptive", "fixed")

#: The sensor's output in, the filter's inertial fix out (GNSS: the identity; landmarks: the body frame's
#: position rotated to inertial, :class:`controllers.navigation.measurements.LandmarkFrontEnd`).
FrontEnd = Callable[..., GnssFix]


@dataclass(frozen=True)
class StatePrior:
    """An a priori state handed to the flight software from outside (an approach's orbit determination, the
    commissioning filter's hand-over): epoch [s], [r, v] (6,) [m, m/s] inertial, covariance (6, 6)."""

    t: float
    state: np.ndarray
    covariance: np.ndarray


@dataclass(frozen=True)
class FieldEstimationSettings:
    """The in-flight field estimate's schedule and use (:class:`controllers.flight.feeds.FieldEstimation`).

    Attributes:
        estimator: the batch's tuning.
        interval_s: re-solve interval [s]; start_s: the first solve [s].
        shrink_sigma: set the filter's sigma_m from the estimate's formal error and omission.
        blend: ``"gate"`` or ``"wiener"`` (see FieldEstimation.solve).
        frame: the expansion's GM, radius and rotation from a deployed model.
    """

    estimator: FieldEstimationConfig
    interval_s: float
    start_s: float
    shrink_sigma: bool
    blend: Literal["gate", "wiener"]
    frame: Callable[[SindyModel], FieldConstants]


@dataclass(frozen=True)
class CommissioningConfig:
    """The commissioning phase's software: fly without thrust, estimate, and select the first model.

    Attributes:
        navigation: the filter's tuning; force_model: the model it flies (no model is deployed yet).
        front_end: the fixes' front end.
        samples: estimates kept for identification; warmup_samples: fixes first discarded while the filter
            converges (the initial fix is not counted).
        smoothed: identify on the Rauch-Tung-Striebel smoothed record instead of the forward filter's.
        library, selection, theory: the candidate library, the model selection's settings, and the
            theoretical coefficients the selection's report compares with (textbook constants).
    """

    navigation: NavigationConfig
    force_model: SindyModel
    front_end: FrontEnd
    samples: int
    warmup_samples: int
    smoothed: bool
    library: CandidateLibrary
    selection: SelectionConfig
    theory: np.ndarray | None = None


@dataclass(frozen=True)
class FlightConfig:
    """One operations mode's flight software.

    Attributes:
        mode: ``"adaptive"`` (identification and model replacement) or ``"fixed"``.
        control_step_s: the control interval [s]; fixes_per_step: sensor fixes per control step.
        horizon_steps: the NMPC's horizon [steps].
        navigation: the filter's tuning.
        navigation_model: the model the filter flies before any deployment; None: the commissioning model.
        navigation_follows_deployed: the filter switches to every newly deployed model (prior "deployed").
        front_end: the fixes' front end.
        feed_reference_gravity: feed the filter what its force model misses of the natural reference's field
            (a declared-known whole field, :func:`controllers.flight.feeds.reference_field_residual`).
        guidance: the transfer planner's and noise-aware effort's settings.
        max_thrust_acceleration: the thrust bound [m/s^2]; min_thrust_acceleration: the smallest non-zero
            thrust the thruster gives [m/s^2] (0: any).
        supervisor, rls, rsindy_prior_sigma: identification (adaptive mode): the update supervisor, the
            recursive estimator and its prior 1-sigma per term (canonical units); None in a mode that does not
            identify.
        field_estimation: the in-flight field estimate (adaptive mode about a small body), or None.
    """

    mode: str
    control_step_s: float
    fixes_per_step: int
    horizon_steps: int
    navigation: NavigationConfig
    navigation_model: SindyModel | None
    navigation_follows_deployed: bool
    front_end: FrontEnd
    feed_reference_gravity: bool
    guidance: GuidanceConfig
    max_thrust_acceleration: float
    min_thrust_acceleration: float = 0.0
    supervisor: SupervisorConfig | None = None
    rls: RlsConfig = field(default_factory=RlsConfig)
    rsindy_prior_sigma: Mapping[str, float] = field(default_factory=dict)
    field_estimation: FieldEstimationSettings | None = None

    def __post_init__(self) -> None:
        if self.mode not in FLIGHT_MODES:
            raise ValueError(f"mode must be one of {FLIGHT_MODES}, got {self.mode!r}")
        if not (self.control_step_s > 0.0 and self.fixes_per_step >= 1 and self.horizon_steps >= 1):
            raise ValueError("control_step_s > 0, fixes_per_step >= 1 and horizon_steps >= 1 are required")
        if self.mode == "adaptive" and self.supervisor is None:
            raise ValueError("the adaptive mode identifies: it needs a supervisor configuration")
