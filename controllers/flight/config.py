"""The flight software's configuration: what the mission gives each phase's software, in SI.

One frozen record per phase. The world side (``cosim.master.assembly``) translates a scenario into these; nothing
here knows the scenario file, the plant or the truth.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from controllers.guidance.guidance import GuidanceConfig
from controllers.identification.arc_supervisor import ArcSupervisorConfig
from controllers.identification.field_estimation import FieldEstimationConfig
from controllers.identification.orbit_determination import OdConfig
from controllers.identification.recursive import RlsConfig
from controllers.identification.selection import SelectionConfig
from controllers.identification.supervisor import SupervisorConfig
from controllers.kernel.harmonics import FieldConstants
from controllers.kernel.library import CandidateLibrary, SindyModel
from controllers.navigation import NavigationConfig
from controllers.navigation.measurements import GnssFix

__all__ = [
    "FrontEnd",
    "StatePrior",
    "FieldEstimationSettings",
    "IdentificationConfig",
    "CommissioningConfig",
    "FlightConfig",
    "FLIGHT_MODES",
]

#: The operations modes: "adaptive" identifies from the fixes and redeploys; "fixed" flies the commissioning
#: model; "navigation-only" flies it too, with the navigation's empirical acceleration added to the NMPC's
#: prediction (what the filter alone, without identification, gives the controller: the ablation).
FLIGHT_MODES = ("adaptive", "fixed", "navigation-only")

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
class IdentificationConfig:
    """Identification in operations (the adaptive mode).

    Attributes:
        method: ``"fixes"``: the library's coefficients from the fixes, an orbit determination per arc recursive
            across arcs (:class:`~controllers.identification.orbit_determination.RecursiveOrbitSindy`), judged
            arc by arc (:class:`~controllers.identification.arc_supervisor.ArcSupervisor`); ``"acceleration"``:
            the thesis's recursive least squares on the filter's acceleration estimate with the per-sample
            supervisor (``rls``, ``sample_supervisor``).
        prior_sigma: the estimated terms and their prior 1-sigma (canonical), centred on the commissioning model
            (zero for its inactive terms).
        od, arc_supervisor: the ``"fixes"`` method's orbit determination and replacement rule.
        rls, sample_supervisor: the ``"acceleration"`` method's estimator and replacement rule.
        reopen_terms: the terms a detected change of the force reopens (the non-gravitational ones).
    """

    method: Literal["fixes", "acceleration"]
    prior_sigma: Mapping[str, float]
    od: OdConfig | None = None
    arc_supervisor: ArcSupervisorConfig | None = None
    rls: RlsConfig | None = None
    sample_supervisor: SupervisorConfig | None = None
    reopen_terms: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.method == "fixes" and (self.od is None or self.arc_supervisor is None):
            raise ValueError('identification method "fixes" needs od and arc_supervisor')
        if self.method == "acceleration" and (self.rls is None or self.sample_supervisor is None):
            raise ValueError('identification method "acceleration" needs rls and sample_supervisor')
        if self.method not in ("fixes", "acceleration"):
            raise ValueError(f'identification method must be "fixes" or "acceleration", got {self.method!r}')


@dataclass(frozen=True)
class CommissioningConfig:
    """The commissioning phase's software: fly without thrust, estimate, and select the first model.

    Attributes:
        navigation: the filter's tuning, its sigma_m the floor of what no library term represents;
            force_model: the model it flies (no model is deployed yet).
        front_end: the fixes' front end.
        samples: estimates kept for identification; warmup_samples: fixes first discarded while the filter
            converges (the initial fix is not counted).
        smoothed: identify on the Rauch-Tung-Striebel smoothed record instead of the forward filter's.
        library, selection, theory: the candidate library, the model selection's settings, and the
            theoretical coefficients the selection's report compares with (textbook constants).
        model_uncertainty: the 1-sigma (canonical) of each library term the flown model lacks, the size at
            which it may be there: the filter's sigma_m adds what they make along the orbit
            (:func:`controllers.flight.noise.model_acceleration_sigma`).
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
    model_uncertainty: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FlightConfig:
    """One operations mode's flight software.

    Attributes:
        mode: one of :data:`FLIGHT_MODES`.
        control_step_s: the control interval [s]; fixes_per_step: sensor fixes per control step.
        horizon_steps: the NMPC's horizon [steps].
        navigation: the filter's tuning, its sigma_m the floor of what no library term represents.
        navigation_model: the model the filter flies before any deployment; None: the commissioning model.
        navigation_follows_deployed: the filter switches to every newly deployed model.
        front_end: the fixes' front end.
        feed_reference_gravity: feed the filter what its force model misses of the natural reference's field
            (a declared-known whole field, :func:`controllers.flight.feeds.reference_field_residual`).
        guidance: the transfer planner's and noise-aware effort's settings.
        max_thrust_acceleration: the thrust bound [m/s^2]; min_thrust_acceleration: the smallest non-zero
            thrust the thruster gives [m/s^2] (0: any).
        identification: identification from the fixes (adaptive mode), or None in a mode that does not identify.
        model_uncertainty: the 1-sigma (canonical) of each library term the flown model lacks (see
            :class:`CommissioningConfig`); after a deployment the filter's sigma_m follows the identification's
            covariance instead.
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
    identification: IdentificationConfig | None = None
    model_uncertainty: Mapping[str, float] = field(default_factory=dict)
    field_estimation: FieldEstimationSettings | None = None

    def __post_init__(self) -> None:
        if self.mode not in FLIGHT_MODES:
            raise ValueError(f"mode must be one of {FLIGHT_MODES}, got {self.mode!r}")
        if not (self.control_step_s > 0.0 and self.fixes_per_step >= 1 and self.horizon_steps >= 1):
            raise ValueError("control_step_s > 0, fixes_per_step >= 1 and horizon_steps >= 1 are required")
        if (self.mode == "adaptive") != (self.identification is not None):
            raise ValueError("the adaptive mode, and only it, identifies: it needs an identification configuration")
