"""The flight software's scenario tables: identification, navigation, control, guidance and adaptation
(the world's tables are in :mod:`cosim.config.world_tables`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from controllers.control.config import NmpcConfig
from cosim.config.fields import MAX_DURATION_H, MIN_ALTITUDE_KM
from cosim.config.fields import key as _p

__all__ = ["IdentificationConfig", "NavigationSettings", "ControlSettings", "GuidanceSettings", "AdaptationSettings"]

_NMPC = NmpcConfig()  # the NMPC's defaults, which the [control] table shares


@dataclass(frozen=True)
class IdentificationConfig:
    """Batch SINDy on the commissioning record: the candidate library and the model selection."""

    reference_altitude_km: float | None = _p(
        None, lo=MIN_ALTITUDE_KM, doc="drag shape reference; default: the operations altitude"
    )
    scale_height_km: float | None = _p(None, lo=1.0, doc="drag shape scale height; default: Vallado band")
    per_axis: bool = _p(
        False,
        doc="one coefficient per term and axis (the layout of the thesis's Tables 1 and 2) instead of one per term "
        "shared by the three axes",
    )
    terms: tuple[str, ...] | None = _p(
        None,
        bounds="names of the body's library, each once, with gravity",
        doc="the candidate library's terms; default: the body's whole library (Earth: gravity, j2, drag, j3, "
        "dummy; small body: gravity, c20, c22, c40, c42, c44, srp, dummy)",
    )
    held_out_fraction: float = _p(
        0.25,
        unit="-",
        lo=0.0,
        lo_open=True,
        hi=0.9,
        doc="the last fraction of the commissioning samples (in time order) held out to validate each candidate "
        "model: a contiguous block tests extrapolation along the orbit",
    )
    error_tolerance: float = _p(0.05, unit="-", lo=0.0, doc="relative tolerance on held-out error vs the best")
    absolute_error_tolerance_m_s2: float = _p(0.0, lo=0.0, doc="additive error slack (noise level) [m/s^2]")
    max_condition_number: float = _p(
        1e6,
        unit="-",
        lo=1.0,
        doc="largest admissible condition number of a candidate's column-scaled regression matrix (an exactly "
        "circular equatorial orbit makes gravity and J2 collinear: that subset is then refused)",
    )


@dataclass(frozen=True)
class NavigationSettings:
    """The navigation filter. ``prior`` is what the filter's force model is given before any data
    (docs/navigation.md, "The navigation prior"); identification reports every term the prior contains as
    given by it, not learned."""

    prior: Literal["known-field", "two-body", "deployed"] = _p(
        "known-field",
        doc="the filter's force model: a gravity field declared known (known_field_degree/_order), two-body "
        "alone, or the deployed identified model",
    )
    known_field_degree: int | None = _p(
        None, unit="-", lo=2, hi=20, doc='degree of the known field (prior = "known-field"); default: the plant\'s'
    )
    known_field_order: int | None = _p(
        None, unit="-", lo=0, hi=20, doc='order of the known field (prior = "known-field"); default: the plant\'s'
    )
    unmodelled_acceleration_sigma_m_s2: float = _p(
        1e-4, lo=0.0, lo_open=True, doc="RMS of what the navigation force model misses (sets the DMC noise)"
    )
    unmodelled_correlation_time_s: float = _p(
        300.0,
        lo=0.0,
        lo_open=True,
        doc="tau_m, the 1/e correlation time of the missed acceleration: the DMC noise's PSD is "
        "q = 2 sigma_m^2 / tau_m",
    )
    commissioning_acceleration_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="sigma_m of the commissioning filter, where the a priori model misses more than the deployed one "
        "does in operations (a small body's point mass); default: unmodelled_acceleration_sigma_m_s2",
    )
    commissioning_correlation_time_s: float | None = _p(
        None, lo=0.0, lo_open=True, doc="tau_m of the commissioning filter; default: unmodelled_correlation_time_s"
    )
    initial_acceleration_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="initial 1-sigma of the empirical acceleration (the size of the missed force, where the DMC noise "
        "is sized to its change); default: unmodelled_acceleration_sigma_m_s2",
    )
    empirical_model: Literal["random-walk", "gauss-markov", "bias+gauss-markov"] = _p(
        "random-walk", doc="how the filter's empirical acceleration evolves (docs/navigation.md)"
    )
    change_detection_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="DMC sigma of a shadow filter whose likelihood, against this filter's, detects a sudden change of the "
        "missed force (a CUSUM; docs/navigation.md); none by default",
    )
    change_detection_threshold: float = _p(
        10.0, unit="nats", lo=0.0, lo_open=True, doc="the CUSUM's threshold on the log-likelihood ratio [nats]"
    )
    prior_j2_scale: float = _p(
        1.0,
        unit="-",
        lo=0.0,
        hi=10.0,
        doc="scales the J2 the prior carries, whichever prior it is (a wrong prior, for studies)",
    )
    prior_drag_scale: float = _p(
        1.0,
        unit="-",
        lo=0.0,
        hi=10.0,
        doc="scales the drag the prior carries, whichever prior it is (a wrong prior, for studies)",
    )
    a_priori_gm_relative_error: float = _p(
        0.0,
        unit="-",
        lo=-0.5,
        hi=0.5,
        doc="small body: the a priori GM the flight software is given, relative to the truth's (from the approach); "
        "the commissioning filter flies that point mass",
    )
    initial_position_sigma_m: float = _p(
        100.0, lo=0.0, lo_open=True, doc="small body: 1-sigma per axis of the approach orbit determination [m]"
    )
    initial_velocity_sigma_m_s: float = _p(
        0.05, lo=0.0, lo_open=True, doc="small body: 1-sigma per axis of the approach orbit determination [m/s]"
    )
    handover_position_sigma_m: float = _p(
        1.0,
        lo=0.0,
        lo_open=True,
        doc="small body: 1-sigma per axis of the navigation when operations begin (the commissioning filter, "
        "flown on through the transfer, hands its state over) [m]",
    )
    handover_velocity_sigma_m_s: float = _p(
        1e-3, lo=0.0, lo_open=True, doc="small body: the same for the velocity [m/s]"
    )
    periodic_harmonics: int = _p(
        0,
        unit="-",
        lo=0,
        hi=4,
        doc="once-per-revolution harmonics of the empirical acceleration: cos/sin(k u) coefficients as random-walk "
        "states, k = 1..H, u the argument of latitude (0: none; docs/navigation.md)",
    )
    periodic_change_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="RMS change of each periodic coefficient over periodic_change_time_s; default "
        "unmodelled_acceleration_sigma_m_s2",
    )
    periodic_change_time_s: float = _p(
        5400.0,
        lo=0.0,
        lo_open=True,
        doc="the time over which a periodic coefficient may change by periodic_change_sigma_m_s2 (PSD sigma^2 / time)",
    )
    periodic_initial_sigma_m_s2: float | None = _p(
        None,
        lo=0.0,
        lo_open=True,
        doc="initial 1-sigma of the periodic coefficients; default unmodelled_acceleration_sigma_m_s2",
    )
    periodic_phase: Literal["argument-of-latitude", "body-longitude"] = _p(
        "argument-of-latitude",
        doc="the angle of the periodic harmonics: the argument of latitude u, or (small body) the spacecraft's "
        "longitude in the rotating body's frame (docs/navigation.md)",
    )
    position_restart_fixes: int = _p(
        3,
        unit="-",
        lo=0,
        hi=10,
        doc="after a divergence on position-only (landmark) fixes, restart from this many consecutive ones that "
        "agree (0: never; at least 3)",
    )
    field_estimation_degree: int | None = _p(
        None,
        unit="-",
        lo=0,
        hi=12,
        doc="small body, adaptive mode: estimate corrections to a full degree-N field in flight, a batch orbit "
        "determination over the operations' landmark fixes and thrust on top of the deployed model, and feed "
        "the filter the correction along the reference as a known acceleration (docs/small_body.md); none "
        "by default, 0 switches it off in a variant of a scenario that has it (the fixed mode never estimates)",
    )
    field_estimation_interval_h: float = _p(
        2.0, lo=0.0, lo_open=True, doc="the field estimate is re-solved over every fix so far this often [h]"
    )
    field_estimation_start_h: float = _p(
        1.0, lo=0.0, doc="the first field estimate, after this many hours of operations' fixes [h]"
    )
    field_estimation_kaula_k: float | None = _p(
        None,
        unit="-",
        lo=0.0,
        lo_open=True,
        doc="K of the estimate's Kaula prior sigma(normalised C_nm) = K / n^2; default: from the deployed model's "
        "learned degree-2 and -4 coefficients",
    )
    field_estimation_blend: Literal["gate", "wiener"] = _p(
        "gate",
        doc="how the field estimate's correction is fed: whole once its expected error (formal with the Kaula "
        "omission) along the orbit ahead is below unmodelled_acceleration_sigma_m_s2 (gate), or from the first "
        "solve on, weighted node by node against that sigma (wiener: s^2 / (s^2 + e^2))",
    )
    field_estimation_sigma: Literal["formal", "keep"] = _p(
        "formal",
        doc="the filter's sigma_m once a field estimate is fed: the estimate's formal error along the reference "
        "ahead with the Kaula omission beyond its degree (root sum square), where that is below "
        "unmodelled_acceleration_sigma_m_s2; or keep sigma_m",
    )


@dataclass(frozen=True)
class ControlSettings:
    """The NMPC's settings. The defaults are :class:`~controllers.control.config.NmpcConfig`'s own (one place),
    and its invariants (the LQR terminal cost needs the l2 effort, ...) are checked there, reported here
    under the TOML key."""

    interval_s: float = _p(
        _NMPC.step_s, lo=0.0, lo_open=True, doc="the control step: thrust is held constant over it (zero-order hold)"
    )
    horizon_steps: int = _p(
        _NMPC.horizon_steps, unit="-", lo=1, hi=400, doc="control steps N in the prediction horizon"
    )
    bound: Literal["norm", "box"] = _p(
        _NMPC.bound,
        doc='the thrust bound: "norm", |u| <= u_max (one gimballed thruster), or "box", |u_i| <= u_max per RTN axis',
    )
    effort: Literal["l1", "l2"] = _p(
        _NMPC.effort,
        doc='the effort cost: "l2", rho sum |u/u_max|^2, or "l1" (fuel), rho sum |u|/u_max',
    )
    position_tolerance_m: float = _p(
        _NMPC.position_tolerance_m,
        lo=0.0,
        lo_open=True,
        doc="the position error that costs as much as one unit of effort; also the scale of the decision variables",
    )
    velocity_tolerance_m_s: float = _p(
        _NMPC.velocity_tolerance_m_s, lo=0.0, lo_open=True, doc="the same for the velocity error"
    )
    effort_weight: float = _p(
        _NMPC.effort_weight,
        unit="-",
        lo=0.0,
        lo_open=True,
        doc="cost of one step at full thrust, in units of a squared tolerance",
    )
    effort_axis_weights: tuple[float, float, float] = _p(
        _NMPC.effort_axis_weights,
        unit="-",
        lo=0.0,
        lo_open=True,
        doc="multipliers of effort_weight on the radial, along-track and cross-track thrust",
    )
    terminal_cost: Literal["weighted", "lqr"] = _p(
        _NMPC.terminal_cost, doc="end-of-horizon cost: terminal_weight x the stage weights, or the HCW LQR cost-to-go"
    )
    terminal_weight: float = _p(
        _NMPC.terminal_weight,
        unit="-",
        lo=0.0,
        lo_open=True,
        doc='terminal_cost = "weighted": the multiplier of the tracking weights at the end of the horizon',
    )
    transverse_effort: Literal["fixed", "fuel"] = _p(
        _NMPC.transverse_effort,
        doc="radial and cross-track effort weights as given, or raised where the along-track thrust is small (fuel)",
    )
    transverse_effort_max_scale: float = _p(
        _NMPC.transverse_effort_max_scale,
        unit="-",
        lo=1.0,
        doc="largest multiplier of the 'fuel' transverse effort rule",
    )
    along_track_braking: bool = _p(
        _NMPC.along_track_braking,
        doc="allow along-track thrust against the motion in station keeping (false: let the drag brake)",
    )
    substeps: int = _p(_NMPC.substeps, unit="-", lo=1, hi=50, doc="RK4 sub-steps per control step in the prediction")
    solver: Literal["sqp", "ipopt"] = _p(
        _NMPC.solver,
        doc='"sqp": sqpmethod with a Gauss-Newton Hessian and qrqp QPs (the fast default); "ipopt": exact Hessian, '
        "the reference for checking",
    )
    max_iterations: int = _p(_NMPC.iteration_limit, unit="-", lo=1, hi=1000, doc="solver iteration limit per step")
    jit: bool = _p(
        _NMPC.jit,
        doc="compile the NMPC's derivative functions to C (cached) instead of running CasADi's virtual machine",
    )


@dataclass(frozen=True)
class GuidanceSettings:
    """The guidance (:mod:`controllers.guidance`): a planned transfer to the station, and noise-aware effort."""

    plan_transfer: bool = _p(
        True,
        doc="plan a fuel-optimal transfer to the station (in orbit.approach_h) at the start and after large deviations",
    )
    plan_step_s: float = _p(300.0, lo=0.0, lo_open=True, doc="planning step (a multiple of control.interval_s) [s]")
    thrust_fraction: float = _p(
        0.8,
        unit="-",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        doc="fraction of the thrust bound the plan may use (the rest is margin); with thrust_margin_sigma_multiple "
        "> 0 the least it may use",
    )
    thrust_margin_sigma_multiple: float = _p(
        3.0,
        unit="-",
        lo=0.0,
        doc="k: each plan leaves the NMPC k sigma of what it does not know (the navigation's disturbance error and "
        "drift, its velocity error over the horizon) and may use the rest of the thrust bound; 0: the fixed "
        "thrust_fraction (docs/control.md)",
    )
    coast_relaxation: bool = _p(
        True,
        doc="on the plan's coast arcs, track to the deviation the thrust margin removes within a horizon, not to "
        "control.position_tolerance_m (docs/control.md)",
    )
    max_approach_h: float = _p(
        12.0,
        lo=0.0,
        lo_open=True,
        hi=MAX_DURATION_H,
        doc='orbit.approach_h = "auto": the time budget of the transfer to the station [h] (its fuel-optimal '
        "transfer is the reference the arrival is chosen against)",
    )
    arrival_fuel_tolerance: float = _p(
        0.02,
        unit="-",
        lo=0.0,
        hi=1.0,
        doc='orbit.approach_h = "auto": the arrival is the earliest whose transfer, plus holding station until the '
        "budget's end, costs at most this fraction more than the fuel-optimal transfer within the budget",
    )
    replan_distance_m: float = _p(200.0, lo=0.0, lo_open=True, doc="replan when the estimate is this far off the plan")
    min_replan_interval_h: float = _p(1.5, lo=0.0, doc="at least this long between two plans [h]")
    feedforward: bool = _p(
        False,
        doc="in station keeping, price the NMPC's effort relative to the thrust cancelling the model's drag",
    )
    empirical_prediction: Literal["off", "constant"] = _p(
        "off",
        doc="station keeping: the along-track acceleration the model misses (navigation) in the NMPC's prediction",
    )
    periodic_forecast: bool = _p(
        False,
        doc="station keeping: carry the navigation's periodic (once-per-rev) along-track empirical acceleration "
        "along the horizon (needs navigation.periodic_harmonics)",
    )
    noise_aware: bool = _p(True, doc="scale the NMPC's effort weight with the navigation covariance")
    noise_sigma_multiple: float = _p(
        1.0, unit="-", lo=0.0, lo_open=True, doc="k: errors within k sigma are priced as noise"
    )


@dataclass(frozen=True)
class AdaptationSettings:
    """Identification in operations (the adaptive mode) and the supervisor that replaces the model."""

    method: Literal["fixes", "acceleration"] | None = _p(
        None,
        doc='"fixes": the library\'s coefficients from the fixes, an orbit determination per arc recursive across '
        "arcs (docs/identification.md); \"acceleration\": the thesis's recursive least squares on the filter's "
        'acceleration estimate; default: "fixes" at the Earth, "acceleration" about a small body',
    )
    arc_length_s: float = _p(1800.0, lo=60.0, hi=86400.0, doc='"fixes": the length of one orbit-determination arc [s]')
    min_arc_fixes: int = _p(12, unit="-", lo=3, hi=100_000, doc='"fixes": the fewest usable fixes in an arc')
    forgetting_factor: float = _p(
        0.9999,
        unit="-",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        doc="lambda_f per fix interval: a memory of 1 / (1 - lambda_f) fixes",
    )
    activation_distance_m: float = _p(
        100.0,
        lo=0.0,
        lo_open=True,
        doc='"acceleration": identification starts within this distance of the reference [m]',
    )
    stability_window_s: float = _p(3600.0, lo=0.0, doc='"acceleration": the stability and comparison window [s]')
    stability_arcs: int = _p(1, unit="-", lo=1, hi=100, doc='"fixes": previous arcs the candidate must agree with')
    relative_gap_threshold: float = _p(
        0.005,
        unit="-",
        lo=0.0,
        lo_open=True,
        hi=1.0,
        doc='"fixes": the prediction gap that matters as a fraction of the deployed model\'s assessed acceleration '
        "(either it or gap_threshold suffices)",
    )
    rejection_threshold: float = _p(
        25.0,
        unit="-",
        lo=0.0,
        lo_open=True,
        doc='"fixes": chi-square above which the fixes reject the deployed model',
    )
    change_threshold: float = _p(
        30.0,
        unit="-",
        lo=0.0,
        lo_open=True,
        doc='"fixes": chi-square of an arc\'s move of the drag above which the force changed (a storm): the drag '
        "is reopened and the arc solved again",
    )
    patience_s: float = _p(
        1800.0,
        lo=0.0,
        doc="how long a candidate must stay stable and significantly better before it replaces the deployed model",
    )
    gap_threshold: float = _p(
        5e-7, unit="canonical (DU/TU^2)", lo=0.0, lo_open=True, doc="prediction-gap threshold [canonical]"
    )
    stability_tolerance: float = _p(
        2.5e-7,
        unit="canonical (DU/TU^2)",
        lo=0.0,
        lo_open=True,
        doc="largest RMS acceleration change over the window [canonical]",
    )
    acceleration_sigma_m_s2: float = _p(
        1e-4, lo=0.0, lo_open=True, doc="1-sigma error of the navigation acceleration per axis [m/s^2]"
    )
