"""Starting and restarting the navigation filter without a prior: whether a fix is an orbit to start from, the
agreement of two consecutive complete fixes after a divergence, and the start from N position-only fixes.

* A complete fix (GNSS) starts the filter if [r, v] is plausibly an orbit (:func:`implausible_start`). After a
  divergence declared on gated-out fixes the fix that was refused may be the outlier, so a restart needs two
  consecutive complete fixes that agree under a two-body prediction (:func:`fixes_agree`).
* Position-only fixes (landmark-derived positions: velocity NaN) start it from the last N of them
  (:class:`PositionRestart`): a weighted least-squares fit of [r, v] at the last fix under the force model's
  acceleration and the known thrust, refused when the chi-square of its 3 (N - 2) residual degrees of freedom
  fails the gate (docs/navigation.md, "Restart from position-only fixes").
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from scipy.stats import chi2

from controllers.kernel.units import CanonicalUnits
from controllers.navigation.config import NavigationConfig
from controllers.navigation.estimate import NavigationError
from controllers.navigation.measurements import GnssFix

__all__ = [
    "position_only",
    "implausible_start",
    "fixes_agree",
    "fix_start_sigmas",
    "checked_prior",
    "prior_start_covariance",
    "PositionStart",
    "PositionRestart",
    "Restarts",
    "DivergenceWatch",
]

_MAX_RADIUS_M = 1.0e8  # a fix farther than this from the body's centre is not a starting point for an orbit


def position_only(fix: GnssFix) -> bool:
    """A fix with a finite position and no (complete) velocity: a landmark-derived position."""
    z = np.asarray(fix.z, float)
    return bool(np.all(np.isfinite(z[:3])) and not np.all(np.isfinite(z[3:6])))


def implausible_start(r: np.ndarray, v: np.ndarray, units: CanonicalUnits, what: str) -> str | None:
    """Why [r, v] is no orbit to (re)start from, or None if it is one: |r| must be above 0.1 length unit (and
    below 1e8 m) and |v| below 1.2 times the escape speed of the model's GM (``units.mu``)."""
    radius, speed = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    mu = units.mu
    plausible = 0.1 * units.length_unit < radius < _MAX_RADIUS_M and speed < 1.2 * math.sqrt(2.0 * mu / radius)
    if plausible:
        return None
    return f"{what} refused as a starting point: |r| = {radius:.4g} m, |v| = {speed:.4g} m/s is not an orbit"


def fixes_agree(previous: GnssFix, fix: GnssFix, mu: float) -> bool:
    """Whether the position of ``fix`` is within 6 sigma + 10 m of the two-body prediction of the complete fix
    before it (sigma from both fixes' position sigmas and the previous velocity sigma over the interval)."""
    r = np.asarray(fix.z[:3], float)
    # Two-body prediction of the previous fix over the interval (the jerk term is below a metre in 10 s).
    dt = float(fix.t - previous.t)
    r0, v0 = np.asarray(previous.z[:3], float), np.asarray(previous.z[3:6], float)
    predicted = r0 + v0 * dt - 0.5 * mu * r0 / float(np.linalg.norm(r0)) ** 3 * dt * dt
    sigma = math.sqrt(
        float(np.sum(np.square(fix.sigma[:3]) + np.square(previous.sigma[:3])))
        + float(np.sum(np.square(previous.sigma[3:6]))) * dt * dt
    )
    return float(np.linalg.norm(r - predicted)) < 6.0 * sigma + 10.0


def fix_start_sigmas(config: NavigationConfig, fix_sigma: np.ndarray) -> np.ndarray:
    """The 1-sigmas (n,) SI of a start from a complete fix: the fix's own (6,), then the DMC prior's for w, b and
    the periodic coefficients (``initial_*_sigma``, default sigma_m); the states start uncorrelated."""
    sigma_w = config.initial_acceleration_sigma or config.unmodelled_acceleration_sigma
    sigmas = [fix_sigma, np.full(3, sigma_w)]
    if config.has_bias:
        sigmas.append(np.full(3, config.initial_bias_sigma or config.unmodelled_acceleration_sigma))
    if config.periodic_harmonics:
        sigma_p = config.periodic_initial_sigma or config.unmodelled_acceleration_sigma
        sigmas.append(np.full(6 * config.periodic_harmonics, sigma_p))
    return np.concatenate(sigmas)


def checked_prior(
    t: float, state: Sequence[float] | np.ndarray, covariance: np.ndarray, empirical_sigma: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """An a priori [r, v] (6,) and its covariance (6, 6) as float arrays, or a :class:`NavigationError` for a
    state or covariance that is not finite, of the wrong shape, or not symmetric positive definite (or an
    ``empirical_sigma`` that is not positive)."""
    x = np.asarray(state, float)
    p6 = np.asarray(covariance, float)
    if x.shape != (6,) or p6.shape != (6, 6):
        raise NavigationError(
            f"initialize_from_prior needs a state (6,) [r, v] and a covariance (6, 6), got {x.shape} and {p6.shape}"
        )
    if not (math.isfinite(t) and np.all(np.isfinite(x)) and np.all(np.isfinite(p6))):
        raise NavigationError("initialize_from_prior: the epoch, state and covariance must be finite")
    asymmetry = float(np.max(np.abs(p6 - p6.T))) / max(float(np.max(np.abs(np.diag(p6)))), 1e-300)
    if asymmetry > 1e-9 or float(np.linalg.eigvalsh(0.5 * (p6 + p6.T)).min()) <= 0.0:
        raise NavigationError("initialize_from_prior: the covariance must be symmetric positive definite")
    if empirical_sigma is not None and not (math.isfinite(empirical_sigma) and empirical_sigma > 0.0):
        raise NavigationError(f"empirical_sigma must be positive and finite, got {empirical_sigma!r}")
    return x, p6


def prior_start_covariance(config: NavigationConfig, p6: np.ndarray, empirical_sigma: float | None) -> np.ndarray:
    """The covariance (n, n) SI of a start from [r, v] with covariance ``p6`` (symmetrised): the empirical
    states uncorrelated with it, at ``empirical_sigma`` or the DMC prior's sigmas."""
    n = config.n_states
    sigma_w = empirical_sigma or config.initial_acceleration_sigma or config.unmodelled_acceleration_sigma
    sigma_b = empirical_sigma or config.initial_bias_sigma or config.unmodelled_acceleration_sigma
    p = np.zeros((n, n))
    p[:6, :6] = 0.5 * (p6 + p6.T)
    p[6:9, 6:9] = np.eye(3) * sigma_w**2
    if config.has_bias:
        p[9:12, 9:12] = np.eye(3) * sigma_b**2
    if config.periodic_harmonics:
        periodic = config.periodic_slice
        sigma_p = empirical_sigma or config.periodic_initial_sigma or config.unmodelled_acceleration_sigma
        p[periodic, periodic] = np.eye(6 * config.periodic_harmonics) * sigma_p**2
    return p


@dataclass(frozen=True)
class PositionStart:
    """The fit of N position-only fixes (:meth:`PositionRestart.start`): [r, v] (6,) at the last fix and its
    covariance (6, 6), SI, the fit's chi-square for ``dof`` residual degrees of freedom, and why the fixes do
    not agree (None if they do)."""

    x: np.ndarray
    p6: np.ndarray
    chi_square: float
    dof: int
    refusal: str | None


class PositionRestart:
    """The last N position-only fixes and the known thrust since the oldest, (t0, t1, u) per step, from which
    the filter (re)starts; collected before the first start and after a divergence on position-only fixes.

    Args:
        n_fixes: N (``NavigationConfig.position_restart_fixes``; 0: never).
    """

    def __init__(self, n_fixes: int) -> None:
        self.n_fixes = n_fixes
        self.awaiting = n_fixes > 0
        self.fixes: deque[GnssFix] = deque(maxlen=max(n_fixes, 1))
        self.thrust: list[tuple[float, float, np.ndarray]] = []

    def stop(self) -> None:
        """The filter has started: nothing to collect until the next divergence."""
        self.awaiting = False
        self.fixes.clear()
        self.thrust.clear()

    def begin(self, fix: GnssFix) -> None:
        """Collect again after a divergence on the position-only ``fix``, which is the first of the N (the
        consistency test of the N refuses it if it is off)."""
        self.awaiting = True
        self.fixes.clear()
        self.thrust.clear()
        self.fixes.append(fix)

    def add(self, fix: GnssFix, t_prev: float | None, thrust_acceleration) -> bool:
        """Add one step: its interval's known thrust (since ``t_prev``, the filter's time) and the fix if it is
        position-only (a missing fix only lets time pass). True once N position-only fixes are in."""
        if self.fixes and t_prev is not None and float(fix.t) > t_prev:
            u = np.zeros(3) if thrust_acceleration is None else np.asarray(thrust_acceleration, float).reshape(3)
            self.thrust.append((t_prev, float(fix.t), u.copy()))
        if not position_only(fix):
            return False
        fixes = self.fixes
        fixes.append(fix)
        self.thrust = [seg for seg in self.thrust if seg[1] > float(fixes[0].t)]
        return len(fixes) >= self.n_fixes

    def start(
        self,
        position_sigma: Callable[[GnssFix], np.ndarray],
        acceleration: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
        sigma_w: float,
        gate_probability: float,
    ) -> PositionStart | None:
        """The start from the N collected fixes (:meth:`fit`), refused when the chi-square of the fit is above
        its ``gate_probability`` quantile (one outlier among them refuses it); None if their times do not
        increase."""
        fitted = self.fit(position_sigma, acceleration, sigma_w)
        if fitted is None:
            return None
        x, p6, chi_square = fitted
        n = self.n_fixes
        dof = 3 * (n - 2)
        bound = float(chi2.ppf(gate_probability, dof))
        refusal = None
        if not chi_square <= bound:
            refusal = (
                f"{n} position-only fixes disagree (chi-square {chi_square:.3g} > {bound:.3g}, dof {dof}): "
                "waiting for the next"
            )
        return PositionStart(x, p6, chi_square, dof, refusal)

    def fit(
        self,
        position_sigma: Callable[[GnssFix], np.ndarray],
        acceleration: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
        sigma_w: float,
    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """[r, v] at the last of the collected fixes, its covariance (6, 6) and the fit's chi-square, SI.

        Per inertial axis, r(tau) = r_N + v_N tau + D(tau), tau = t - t_N <= 0, where D'' = a, D(0) = D'(0) = 0,
        a the force model's acceleration at the fixes (linear in time between them; the empirical acceleration
        reset to zero) plus the known thrust of each step. Weighted least squares of (r_N, v_N) on the fixes,
        covariance (A^T W A)^-1 plus sigma_w^2 b b^T, b the fit's response to a constant unit acceleration
        (what the model misses, of the DMC prior's size sigma_w). Two passes: the second evaluates a velocity-
        dependent model (drag) at the first pass's velocities. None if the fixes' times do not increase.

        Args:
            position_sigma: the 1-sigma (3,) [m] the filter uses for a fix's position.
            acceleration: the force model's acceleration (3,) [m/s^2] at (r, v, t), t the filter time [s].
            sigma_w: the DMC prior's sigma [m/s^2].
        """
        fixes = list(self.fixes)
        t_end = float(fixes[-1].t)
        tau = np.array([float(f.t) - t_end for f in fixes])
        if np.any(np.diff(tau) <= 0.0):
            return None
        z = np.array([np.asarray(f.z[:3], float) for f in fixes])
        weight = 1.0 / np.square(np.array([position_sigma(f) for f in fixes]))
        design = np.stack([np.ones_like(tau), tau], axis=1)
        velocities = np.gradient(z, tau, axis=0)
        x, p6, chi_square = np.zeros(6), np.zeros((6, 6)), 0.0
        for _ in range(2):
            a = np.array(
                [acceleration(z_i, v_i, t_end + tau_i) for z_i, v_i, tau_i in zip(z, velocities, tau, strict=True)]
            )
            d, d_dot = self._double_integral(t_end, tau, a)
            chi_square = 0.0
            for j in range(3):
                normal = design.T @ (design * weight[:, j, None])
                c = np.linalg.inv(normal)
                coef = c @ (design.T @ (weight[:, j] * (z[:, j] - d[:, j])))
                residual = z[:, j] - d[:, j] - design @ coef
                chi_square += float(np.sum(weight[:, j] * residual**2))
                b = c @ (design.T @ (weight[:, j] * 0.5 * tau**2))
                c = c + sigma_w**2 * np.outer(b, b)
                x[j], x[3 + j] = coef
                p6[j, j], p6[3 + j, 3 + j] = c[0, 0], c[1, 1]
                p6[j, 3 + j] = p6[3 + j, j] = c[0, 1]
            velocities = x[3:] + d_dot
        return x, p6, chi_square

    def _double_integral(self, t_end: float, tau: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """D(tau_i) and D'(tau_i) (n, 3) of D'' = a(s) + u(s), D(0) = D'(0) = 0, integrated back from tau = 0:
        a linear between the fix epochs ``tau`` (ascending, the last 0), u the thrust of each recorded step,
        constant over it (the knots are the fixes' and the steps' epochs: exact for that a and u)."""
        segments = [(t0 - t_end, t1 - t_end, u) for t0, t1, u in self.thrust]
        knots = sorted({*tau.tolist(), *(s for seg in segments for s in seg[:2] if tau[0] <= s <= 0.0)}, reverse=True)

        def model(s: float) -> np.ndarray:
            return np.array([np.interp(s, tau, a[:, j]) for j in range(3)])

        def thrust(mid: float) -> np.ndarray:
            for s0, s1, u in segments:
                if s0 < mid <= s1:
                    return u
            return np.zeros(3)

        value, rate = np.zeros(3), np.zeros(3)
        at = {0.0: (value, rate)}
        for s_a, s_b in pairwise(knots):
            h = s_b - s_a  # < 0
            u = thrust(0.5 * (s_a + s_b))
            a_a, a_b = model(s_a) + u, model(s_b) + u
            value = value + rate * h + a_a * h * h / 2.0 + (a_b - a_a) * h * h / 6.0
            rate = rate + a_a * h + (a_b - a_a) * h / 2.0
            at[s_b] = (value, rate)
        return np.array([at[s][0] for s in tau]), np.array([at[s][1] for s in tau])


class DivergenceWatch:
    """When the filter has diverged: ``max_consecutive_rejections`` fixes gated out in a row, or a mean NIS per
    degree of freedom above ``divergence_nis_ratio`` over the last ``divergence_window`` accepted fixes (the
    fixes were accepted: the filter, not the fixes, is off)."""

    def __init__(self, config: NavigationConfig) -> None:
        self._max_rejections = config.max_consecutive_rejections
        self._nis_ratio = config.divergence_nis_ratio
        self.consecutive_rejections = 0
        self._nis_window: deque[float] = deque(maxlen=config.divergence_window)

    def reset(self) -> None:
        """A (re)start: nothing watched yet."""
        self.consecutive_rejections = 0
        self._nis_window.clear()

    def rejected(self) -> str | None:
        """A fix was gated out; the reason to declare divergence, or None."""
        self.consecutive_rejections += 1
        if self.consecutive_rejections >= self._max_rejections:
            return f"{self.consecutive_rejections} consecutive fixes gated out"
        return None

    def accepted(self, nis_per_dof: float) -> str | None:
        """A fix was accepted with this NIS / dof; the reason to declare divergence, or None."""
        self.consecutive_rejections = 0
        self._nis_window.append(nis_per_dof)
        if len(self._nis_window) == self._nis_window.maxlen:
            mean = sum(self._nis_window) / len(self._nis_window)
            if mean > self._nis_ratio:
                return f"mean NIS/dof {mean:.3g} over {len(self._nis_window)} fixes"
        return None


class Restarts:
    """What a filter that is not running may (re)start from, and the state this needs between fixes.

    Refusals are reported through ``refuse(t, message)`` (the filter counts them and records an
    ``initialization_refused`` event).

    Args:
        position_fixes: N for :class:`PositionRestart` (0: never from position-only fixes).
        refuse: called with the time and the reason of each refused start.
    """

    def __init__(self, position_fixes: int, refuse: Callable[[float, str], None]) -> None:
        # After a divergence declared on gated-out fixes, a restart needs two consecutive complete fixes that
        # agree with each other: the fix that was just refused may be the outlier, so it is never used alone.
        self.candidate: GnssFix | None = None
        # Before the first start and after a divergence on position-only fixes: the last N of them. A complete
        # fix or a prior starts the filter first when there is one (GNSS: the first complete fix).
        self.positions = PositionRestart(position_fixes)
        self._refuse = refuse

    def after_divergence(self, fix: GnssFix, fix_was_rejected: bool) -> tuple[bool, str]:
        """Prepare the restart after a divergence declared at ``fix``: (whether to restart from this fix now,
        what the restart will come from). After a NIS drift (the fixes were accepted: the filter, not the
        fixes, is off) it is this fix if it is complete; after fixes were gated out the fix may be the outlier,
        so two consecutive complete fixes that agree; with position-only fixes, N of them that agree."""
        self.candidate = fix if fix_was_rejected and fix.available else None
        restart_now = fix.available and not fix_was_rejected
        source = (
            "this fix"
            if restart_now
            else "two consecutive fixes that agree"
            if fix_was_rejected
            else "the next complete fix"
        )
        n_positions = self.positions.n_fixes
        if position_only(fix) and n_positions:
            # Landmark fixes: restart from N consecutive ones that agree; this one (an outlier, perhaps) is the
            # first of them, and the consistency test of the N refuses it if it is off.
            source = f"{n_positions} consecutive position-only fixes that agree"
            self.positions.begin(fix)
        return restart_now, source

    def plausible(self, t: float, r: np.ndarray, v: np.ndarray, units: CanonicalUnits, what: str) -> bool:
        """:func:`implausible_start` of [r, v], refused (``refuse``) if it is no orbit."""
        refusal = implausible_start(r, v, units, what)
        if refusal is not None:
            self._refuse(t, refusal)
        return refusal is None

    def admits(self, fix: GnssFix, units: CanonicalUnits) -> bool:
        """Whether a complete fix may (re)start the filter: it must be physically plausible, and after a
        divergence on gated-out fixes it must agree with the complete fix before it (:func:`fixes_agree`)."""
        if not self.plausible(fix.t, np.asarray(fix.z[:3], float), np.asarray(fix.z[3:6], float), units, "fix"):
            return False
        if self.candidate is None or not self.candidate.available:
            ok = self.candidate is None
            self.candidate = None if ok else fix
            return ok
        previous, self.candidate = self.candidate, fix
        agree = fixes_agree(previous, fix, units.mu)
        if agree:
            self.candidate = None
        else:
            self._refuse(fix.t, "two consecutive fixes disagree: waiting for a third")
        return agree

    def from_positions(
        self,
        fix: GnssFix,
        t_prev: float | None,
        thrust_acceleration,
        position_sigma: Callable[[GnssFix], np.ndarray],
        acceleration: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
        sigma_w: float,
        gate_probability: float,
        units: CanonicalUnits,
    ) -> PositionStart | None:
        """Add one step to the position-only fixes (:meth:`PositionRestart.add`); the start from the last N
        when their fit agrees (:meth:`PositionRestart.start`) and is plausible, else None."""
        if not self.positions.add(fix, t_prev, thrust_acceleration):
            return None
        start = self.positions.start(position_sigma, acceleration, sigma_w, gate_probability)
        if start is None:
            return None
        if start.refusal is not None:
            self._refuse(fix.t, start.refusal)
            return None
        what = f"the fit of {self.positions.n_fixes} position-only fixes"
        return start if self.plausible(fix.t, start.x[:3], start.x[3:], units, what) else None
