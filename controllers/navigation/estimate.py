"""What the navigation filter hands out: its estimate at a fix epoch, the events for the recorder, its
counters, and its errors and warnings."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NavigationError",
    "NavigationDivergenceWarning",
    "NavigationEvent",
    "NavigationEstimate",
    "NavigationCounters",
]


class NavigationError(RuntimeError):
    """Misuse of the navigation filter (e.g. time running backwards)."""


class NavigationDivergenceWarning(UserWarning):
    """The filter was declared diverged and will re-initialise from the next fix."""


@dataclass(frozen=True)
class NavigationEvent:
    """Something the recorder should show: time [s], kind (short identifier) and a readable message.

    Kinds: ``initialized``, ``outlier_rejected``, ``covariance_repaired``, ``divergence_reset``,
    ``force_model_changed``, ``force_change_detected``.
    """

    time_s: float
    kind: str
    message: str


@dataclass(frozen=True)
class NavigationEstimate:
    """The filter output at one fix epoch (SI units).

    Attributes:
        t: epoch [s].
        x: position and velocity (6,) [m, m/s] (NaN before initialisation).
        P: covariance of ``x`` (6, 6).
        a_natural: natural (non-thrust) acceleration a_model(x) + C (w + b) (3,) [m/s^2], ECI, for
            identification.
        P_a: covariance of ``a_natural`` (3, 3).
        nis: normalised innovation squared of this fix (NaN when no fix was processed).
        accepted: the fix was used (initialisation or update).
        events: what happened since the previous estimate.
        empirical_acceleration: the DMC acceleration C (w + b) (3,) [m/s^2], rotated to ECI (b = 0 without
            the bias states).
        P_full: covariance of the whole filter state (``NavigationConfig.n_states`` square): [r, v, w, b]
            (12) with the bias, [r, v, w] (9) without, then the periodic coefficients; w, b and the
            coefficients in the DMC frame (RTN by default).
        measured_components: number of finite fix components (0 for a missing fix); the NIS dof.
        initialized: False until the first complete fix, prior, or N consecutive position-only fixes that agree.
        periodic_coefficients: the periodic empirical acceleration's coefficients (H, 2, 3) [m/s^2], [k-1, 0]
            = c_k and [k-1, 1] = s_k per DMC axis (RTN by default), or None without harmonics
            (``NavigationConfig.periodic_harmonics``). Their part of ``empirical_acceleration`` at the phase
            phi of the state (the argument of latitude, or the body-fixed longitude) is
            sum_k c_k cos(k phi) + s_k sin(k phi) (:mod:`controllers.kernel.periodic`).
    """

    t: float
    x: np.ndarray
    P: np.ndarray
    a_natural: np.ndarray
    P_a: np.ndarray
    nis: float
    accepted: bool
    events: tuple[NavigationEvent, ...]
    empirical_acceleration: np.ndarray
    P_full: np.ndarray
    measured_components: int
    initialized: bool
    periodic_coefficients: np.ndarray | None = None

    @classmethod
    def unavailable(
        cls,
        t: float,
        nis: float,
        accepted: bool,
        events: tuple[NavigationEvent, ...],
        n_states: int,
        measured_components: int,
    ) -> NavigationEstimate:
        """The estimate of a filter that is not running (before its start, after a divergence): NaN."""
        nan3 = np.full(3, np.nan)
        return cls(
            t,
            np.full(6, np.nan),
            np.full((6, 6), np.nan),
            nan3,
            np.full((3, 3), np.nan),
            nis,
            accepted,
            events,
            nan3.copy(),
            np.full((n_states, n_states), np.nan),
            measured_components,
            False,
        )


@dataclass
class NavigationCounters:
    """Running totals for reports and tests."""

    updates: int = 0
    rejected: int = 0
    missing: int = 0
    resets: int = 0
    covariance_repairs: int = 0
    refused_initializations: int = 0
    changes_detected: int = 0
