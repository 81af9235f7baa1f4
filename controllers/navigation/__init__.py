"""On-board navigation: GNSS (or landmark-derived position) fixes in, state and acceleration estimates with
covariances out.

The filter is an extended Kalman filter with dynamic model compensation (DMC; Tapley, Schutz & Born,
*Statistical Orbit Determination*, sec. 4.9). Its state (9 to 36 components, :class:`NavigationConfig`) is the
position r [m], the velocity v [m/s] and an empirical acceleration w [m/s^2] per axis of the RTN frame (or
ECI); with the ``"bias+gauss-markov"`` model a random-walk bias b (3 more); with H periodic harmonics the
coefficients c_k, s_k, k = 1..H, of an empirical acceleration that swings with the orbit's phase phi, the
argument of latitude or the longitude in a rotating body's frame (6 H more):

    dr/dt = v
    dv/dt = a_model(r, v, t) + C(r, v) (w + b + sum_k c_k cos(k phi) + s_k sin(k phi)) + u
    dw/dt = -w / tau + eta,  db/dt = eta_b,  dc_k/dt = eta_c,  ds_k/dt = eta_s

u is the commanded thrust acceleration (known, piecewise constant) and C: RTN -> ECI (or the identity). eta is
white noise of PSD q = 2 sigma_m^2 / tau_m from the size sigma_m and the correlation time tau_m of the
acceleration the force model misses, not tuned to the sensor. By default w is a random walk (tau = inf):
nothing pulls it toward zero, so a constant or orbit-mean force (drag) is not shrunk, as it was by the
Gauss-Markov decay (``empirical_model = "gauss-markov"``, tau one orbit: -6.7 % on the default study's drag
coefficient); docs/navigation.md has the measured trade.

``a_model`` is a :class:`controllers.kernel.library.SindyModel`: by default two-body + J2 with the theoretical
coefficients (:func:`two_body_j2_model`), or the deployed identified model
(:meth:`NavigationFilter.set_force_model`). Its CasADi expression comes from the library's term definitions,
and CasADi differentiates one RK4 step to give the state transition matrix, so no force model is written
twice. A time-dependent library (a rotating small body's C22, :mod:`controllers.kernel.small_body_library`) is
evaluated at the epochs of each RK4 stage. The natural acceleration handed to identification is
``a_natural = a_model(x) + C (w + b + periodic part)`` (no thrust), with its covariance through its Jacobian.

Modules:

* :mod:`~controllers.navigation.config`: the tuning (:class:`NavigationConfig`) and the state's layout;
* :mod:`~controllers.navigation.estimate`: what the filter hands out (:class:`NavigationEstimate`, events,
  counters) and its errors;
* :mod:`~controllers.navigation.dmc`: the discrete process noise (Van Loan) and the default force model;
* :mod:`~controllers.navigation.compiled`: the four CasADi functions, generated and compiled once;
* :mod:`~controllers.navigation.ekf`: filterpy's EKF driven by them through buffers, and the fixes' noise;
* :mod:`~controllers.navigation.restart`: starting without a prior, and restarting after a divergence;
* :mod:`~controllers.navigation.history` and :mod:`~controllers.navigation.smoother`: the record and the
  Rauch-Tung-Striebel smoother over it;
* :mod:`~controllers.navigation.filter`: the EKF core, :class:`NavigationFilter`;
* :mod:`~controllers.navigation.change_detection`: a shadow filter and a CUSUM above it;
* :mod:`~controllers.navigation.measurements`: the fixes and the landmark front end.

The periodic harmonics themselves are the kernel's (:mod:`controllers.kernel.periodic`), shared with guidance.
"""

from controllers.navigation.change_detection import ChangeDetectingFilter
from controllers.navigation.compiled import NavigationCompilationWarning
from controllers.navigation.config import EMPIRICAL_MODELS, PERIODIC_PHASES, NavigationConfig
from controllers.navigation.dmc import dmc_bias_process_noise, dmc_process_noise, two_body_j2_model
from controllers.navigation.estimate import (
    NavigationCounters,
    NavigationDivergenceWarning,
    NavigationError,
    NavigationEstimate,
    NavigationEvent,
)
from controllers.navigation.filter import NavigationFilter
from controllers.navigation.history import FilterHistory
from controllers.navigation.measurements import GnssFix

__all__ = [
    "NavigationFilter",
    "ChangeDetectingFilter",
    "NavigationConfig",
    "NavigationEstimate",
    "NavigationEvent",
    "NavigationCounters",
    "NavigationError",
    "NavigationDivergenceWarning",
    "NavigationCompilationWarning",
    "FilterHistory",
    "GnssFix",
    "two_body_j2_model",
    "dmc_process_noise",
    "dmc_bias_process_noise",
    "EMPIRICAL_MODELS",
    "PERIODIC_PHASES",
]
