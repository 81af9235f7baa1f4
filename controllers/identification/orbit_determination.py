"""Identification from the fixes: the library's coefficients as solve-for parameters of an orbit determination
over arcs of fixes, recursive across arcs.

Why not the filter's acceleration. Regressing the navigation filter's natural-acceleration estimate
a_nat = a_model(x) + w on the library returns what the filter's force model carries wherever the filter's
empirical random walk w cannot follow the model's error: a prior that lacked J2, or had it 10 % wrong, came
back as the answer (docs/identification.md, "Learned from the fixes"). The fixes carry the dynamics
themselves: over an arc, positions and velocities determine the acceleration through its double integral,
and a wrong model shows as residuals that grow along the arc, whatever the filter was told. Orbit
determination with solve-for parameters is how geodesy and precise orbit determination estimate drag
coefficients and gravity fields (Tapley, Schutz & Born, *Statistical Orbit Determination*, 2004, ch. 4 and
sec. 4.8-4.9 for the batch-sequential form; Montenbruck & Gill, *Satellite Orbits*, 2000, ch. 8).

One arc [t_0, t_N] of fixes z_j = [r_j, v_j] + e_j (missing components NaN: position-only fixes have no
velocity), at the sensor's cadence::

    r'' = Theta(r, v, t) xi + a_k(t),     xi = xi_fixed + E (sigma_0 * theta),

Theta the library's fields, a_k the known acceleration over each fix interval (the thrust and any feed, held
constant over the interval as the navigation filter is told it), theta the estimated coefficients in units of
their prior 1-sigma sigma_0 (every library term by default). The parameters are p = [x_0 (6), theta].
Gauss-Newton: the nominal trajectory and the sensitivities S_j = dx_j/dp come from the exact derivative of the
discrete RK4 map (CasADi), S_{j+1} = A_j S_j + [0 | B_j], A = dx'/dx, B = dx'/dtheta; the normal equations with
the fixes' weights and the prior information on theta are solved by a Jacobi-scaled Cholesky factorisation.
Fixes farther than ``editing_sigma`` from the fit are edited once the fit is close (a GNSS outlier).

Across arcs (recursive least squares in information form, with stabilised forgetting: Kulhavy & Zarrop,
Int. J. Control 58, 1993; Milek & Kraus, 1995), the prior of arc k is

    Lambda_k^- = lambda Lambda_{k-1} + (1 - lambda) Lambda_0,
    Lambda_k^- m_k = lambda Lambda_{k-1} theta_{k-1} + (1 - lambda) Lambda_0 theta_0,

lambda = lambda_f^n with n the arc's fix intervals, so lambda_f keeps recursive SINDy's meaning (a memory of
1 / (1 - lambda_f) samples). Without excitation Lambda relaxes to the prior's Lambda_0 and never below it: the
covariance stays bounded by the prior's, with no cap (the per-sample RLS needed one). Where the data inform
a coefficient, the prior's pull, (1 - lambda) Lambda_0 against Lambda_data / (1 - lambda), is negligible.
A change of the force (a density storm) is met by :meth:`RecursiveOrbitSindy.reopen`: the named terms get
their prior variance back (a Kalman jump), so the next arc determines them afresh.

Units: the library's canonical units inside; SI at the interface. Numbers only: no world, no truth.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from controllers.control.ocp_cache import NmpcCompilationWarning, compile_cached, default_cache_dir
from controllers.kernel.library import CandidateLibrary, SindyModel

__all__ = [
    "OdConfig",
    "ArcSolution",
    "ArcOrbitDetermination",
    "RecursiveOrbitSindy",
    "OrbitDeterminationError",
]


class OrbitDeterminationError(RuntimeError):
    """An arc could not be solved (too few fixes, a singular information, no convergence)."""


@dataclass(frozen=True)
class OdConfig:
    """Tuning of the arc orbit determination and its recursion.

    Attributes:
        arc_length_s: an arc ends at the first fix at least this long after its start [s].
        min_fixes: an arc needs at least this many usable fixes (else it is extended).
        max_integration_step_s: the longest RK4 step [s]; a fix interval is split into equal steps.
        forgetting_factor: lambda_f per fix interval (a memory of 1 / (1 - lambda_f) fixes).
        max_iterations: Gauss-Newton iterations per arc.
        tolerance: converged when no parameter moves by more than this many of its formal sigmas.
        relinearise_sigma: the sensitivities are evaluated again after a step larger than this many sigmas.
        editing_sigma: a fix with a component beyond this many sigmas of the fit is edited out.
        significance: a term enters the deployed candidate when its Wald statistic (its coefficients'
            chi-square against zero under the posterior covariance) exceeds this.
        change_terms: the terms whose force may change (drag: the density), tested at every arc.
        change_threshold: when an arc moves them by more than this chi-square (their move against its own
            covariance under an unchanged force), the force changed: they are reopened and the arc re-solved.
    """

    arc_length_s: float = 1800.0
    min_fixes: int = 12
    max_integration_step_s: float = 10.0
    forgetting_factor: float = 0.9999
    max_iterations: int = 8
    tolerance: float = 0.01
    relinearise_sigma: float = 3.0
    editing_sigma: float = 5.0
    significance: float = 25.0
    change_terms: tuple[str, ...] = ()
    change_threshold: float = 30.0

    def __post_init__(self) -> None:
        for name in (
            "arc_length_s",
            "max_integration_step_s",
            "tolerance",
            "editing_sigma",
            "significance",
            "change_threshold",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"OdConfig.{name} must be positive and finite, got {value!r}")
        if not 0.0 < self.forgetting_factor <= 1.0:
            raise ValueError(f"OdConfig.forgetting_factor must be in (0, 1], got {self.forgetting_factor!r}")
        if self.min_fixes < 2 or self.max_iterations < 1:
            raise ValueError("OdConfig: min_fixes >= 2 and max_iterations >= 1 are required")


@dataclass(frozen=True)
class ArcSolution:
    """One arc's solution (SI unless noted).

    Attributes:
        t_start, t_end: the arc's first and last node [s].
        x0, x_end: the fitted state at the arc's start and end [m, m/s].
        coefficients: the full coefficient vector after the arc (canonical).
        covariance: the posterior covariance of the estimated coefficients (canonical), data and prior.
        data_information: the arc's own information on the estimated coefficients (canonical^-2), the state
            marginalised (the Schur complement): what the fixes alone say.
        n_fixes, n_edited: fixes used and edited out; iterations, converged: Gauss-Newton's.
        residual_rms: RMS of the used fixes' residuals, position [m] and velocity [m/s] (NaN without any).
        chi_square: the weighted residual sum of squares of the used fixes; dof its degrees of freedom.
        solve_time_s: wall time of the solve.
        times, states: the arc's nodes [s] and the fitted trajectory there (N + 1, 6) [m, m/s].
        change_statistic, change_detected: the recursion's change test on this arc (see ``OdConfig``).
    """

    t_start: float
    t_end: float
    x0: np.ndarray
    x_end: np.ndarray
    coefficients: np.ndarray
    covariance: np.ndarray
    data_information: np.ndarray
    n_fixes: int
    n_edited: int
    iterations: int
    converged: bool
    residual_rms: tuple[float, float]
    chi_square: float
    dof: int
    solve_time_s: float
    times: np.ndarray
    states: np.ndarray
    change_statistic: float = 0.0
    change_detected: bool = False


@dataclass
class _Arc:
    t: list[float] = field(default_factory=list)
    z: list[np.ndarray] = field(default_factory=list)
    sigma: list[np.ndarray] = field(default_factory=list)
    known: list[np.ndarray] = field(default_factory=list)  # over the interval ending at node j (j >= 1)
    x_guess: np.ndarray | None = None


class ArcOrbitDetermination:
    """The batch of one arc: propagation with sensitivities and Gauss-Newton (see the module docstring).

    Args:
        library: the candidate library (its canonical units and fields).
        estimated: indices of the estimated coefficients in the library's coefficient vector.
        prior_sigma: their prior 1-sigma (canonical), the normalisation of theta.
        fix_interval_s: the sensor's cadence [s] (the arc's node spacing).
        config: the tuning.
    """

    def __init__(
        self,
        library: CandidateLibrary,
        estimated: Sequence[int],
        prior_sigma: np.ndarray,
        fix_interval_s: float,
        config: OdConfig,
    ) -> None:
        if not (math.isfinite(fix_interval_s) and fix_interval_s > 0.0):
            raise ValueError(f"fix_interval_s must be positive, got {fix_interval_s!r}")
        self.library = library
        self.estimated = np.asarray(estimated, dtype=int)
        self.prior_sigma = np.asarray(prior_sigma, dtype=float).reshape(-1)
        if self.prior_sigma.size != self.estimated.size or not np.all(self.prior_sigma > 0.0):
            raise ValueError("prior_sigma needs one positive sigma per estimated coefficient")
        self.config = config
        self.fix_interval_s = float(fix_interval_s)
        self.substeps = max(1, math.ceil(self.fix_interval_s / config.max_integration_step_s - 1e-9))
        self._nominal_step, self._sensitivity_step = self._build_steps()
        self._rollouts: dict[tuple[int, bool], ca.Function] = {}
        # E sigma_0: the full coefficient vector's change per unit of normalised theta.
        self._embed = np.zeros((library.n_coefficients, self.estimated.size))
        self._embed[self.estimated, np.arange(self.estimated.size)] = self.prior_sigma

    @property
    def n_parameters(self) -> int:
        return 6 + self.estimated.size

    def _build_steps(self) -> tuple[ca.Function, ca.Function]:
        """One fix interval of ``substeps`` RK4 steps, SI states, t0 the interval's start [s since the library
        epoch]: nominal (x, xi, a_k, t0) -> x', and with the sensitivities (x, S, xi, embed, a_k, t0) -> (x', S'),
        S = dx/dp (6 x n_p) carried by the exact derivative of the discrete map."""
        lib, units = self.library, self.library.units
        n_coef, n_theta = lib.n_coefficients, self.estimated.size
        x = ca.SX.sym("x", 6)
        s = ca.SX.sym("s", 6, 6 + n_theta)
        xi = ca.SX.sym("xi", n_coef)
        embed = ca.SX.sym("embed", n_coef, n_theta)
        a_k = ca.SX.sym("a_k", 3)
        t0 = ca.SX.sym("t0")
        to_c = ca.vertcat(*([1.0 / units.length_unit] * 3 + [1.0 / units.velocity_unit] * 3))
        timed = lib.time_dependent

        def rate(state, t):
            t_c = t / units.time_unit if timed else None
            a = lib.casadi_acceleration(state * to_c, xi, t_c) * units.acceleration_unit + a_k
            return ca.vertcat(state[3:], a)

        h = self.fix_interval_s / self.substeps
        x_next, t = x, t0
        for _ in range(self.substeps):
            k1 = rate(x_next, t)
            k2 = rate(x_next + 0.5 * h * k1, t + 0.5 * h)
            k3 = rate(x_next + 0.5 * h * k2, t + 0.5 * h)
            k4 = rate(x_next + h * k3, t + h)
            x_next = x_next + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            t = t + h
        a_mat = ca.jacobian(x_next, x)
        b_mat = ca.jacobian(x_next, xi) @ embed
        s_next = a_mat @ s + ca.horzcat(ca.SX.zeros(6, 6), b_mat)
        tag = f"{'t' if timed else 'x'}{n_theta}_{self.substeps}"
        nominal = ca.Function(f"od_nominal_{tag}", [x, xi, a_k, t0], [x_next], {"cse": True})
        sensitivity = ca.Function(f"od_step_{tag}", [x, s, xi, embed, a_k, t0], [x_next, s_next], {"cse": True})
        compiled = _compiled(nominal, sensitivity)
        return compiled[0], compiled[1]

    def _rollout(self, n: int, sensitivities: bool) -> ca.Function:
        key = (n, sensitivities)
        fn = self._rollouts.get(key)
        if fn is None:
            if len(self._rollouts) > 8:
                self._rollouts.clear()
            if sensitivities:
                fn = self._sensitivity_step.mapaccum("od_rollout_s", n, 2)
            else:
                fn = self._nominal_step.mapaccum("od_rollout", n, 1)
            self._rollouts[key] = fn
        return fn

    def propagate(self, x0: np.ndarray, xi: np.ndarray, times: np.ndarray, known: np.ndarray) -> np.ndarray:
        """States (N + 1, 6) at the nodes ``times`` (N + 1,) from x0, with the known accelerations (N, 3)
        over the intervals."""
        n = len(times) - 1
        xs = self._rollout(n, False)(x0, np.tile(xi[:, None], (1, n)), known.T, times[:-1][None, :])
        return np.vstack([np.asarray(x0, float)[None, :], np.asarray(xs).T])

    def propagate_with_sensitivities(
        self, x0: np.ndarray, xi: np.ndarray, times: np.ndarray, known: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (N + 1, 6) and sensitivities dx_j/dp (N + 1, 6, n_p), p = [x0, theta]."""
        n = len(times) - 1
        n_p = self.n_parameters
        s0 = np.hstack([np.eye(6), np.zeros((6, n_p - 6))])
        xs, ss = self._rollout(n, True)(
            x0,
            s0,
            np.tile(xi[:, None], (1, n)),
            np.tile(self._embed, (1, n)),
            known.T,
            times[:-1][None, :],
        )
        ss = np.asarray(ss).reshape(6, n, n_p).transpose(1, 0, 2)  # horzcat of the S_j: (n, 6, n_p)
        states = np.vstack([np.asarray(x0, float)[None, :], np.asarray(xs).T])
        return states, np.concatenate([s0[None], ss], axis=0)

    def solve(
        self,
        times: np.ndarray,
        z: np.ndarray,
        sigma: np.ndarray,
        known: np.ndarray,
        x_guess: np.ndarray,
        xi_fixed: np.ndarray,
        theta_prior: np.ndarray,
        information_prior: np.ndarray,
        theta_guess: np.ndarray | None = None,
    ) -> tuple[ArcSolution, np.ndarray, np.ndarray]:
        """Solve one arc.

        Args:
            times: node times (N + 1,) [s since the library epoch]; z: fixes (N + 1, 6) [m, m/s], NaN where a
                component is missing (node 0's fix is not used: the arc's state is free there); sigma: their
                1-sigma (N + 1, 6); known: the known acceleration over each interval (N, 3) [m/s^2].
            x_guess: the state at node 0 to start from [m, m/s] (the navigation's estimate).
            xi_fixed: the full coefficient vector with zeros at the estimated entries (canonical).
            theta_prior, information_prior: the prior mean (n,) and information (n, n) of theta (normalised).
            theta_guess: where Gauss-Newton starts theta (default the prior mean).

        Returns:
            (the solution, theta (normalised), its posterior information (normalised)).
        """
        started = time.perf_counter()
        cfg = self.config
        n_theta = self.estimated.size
        weight = np.where(np.isfinite(z) & np.isfinite(sigma) & (sigma > 0.0), 1.0 / np.square(sigma), 0.0)
        weight[0] = 0.0
        z = np.where(weight > 0.0, z, 0.0)
        usable: np.ndarray = np.asarray((weight > 0.0).any(axis=1))
        if int(usable.sum()) < cfg.min_fixes:
            raise OrbitDeterminationError(f"{int(usable.sum())} usable fixes in the arc, fewer than {cfg.min_fixes}")
        theta = (theta_prior if theta_guess is None else theta_guess).astype(float).copy()
        x0 = np.asarray(x_guess, float).reshape(6).copy()
        used = usable.copy()
        converged, n_edited, iterations = False, 0, 0
        # Gauss-Newton, the sensitivities relinearised only after a large step (a chord method: the nominal
        # trajectory is a tenth of the sensitivities' cost, and from a warm start they barely change).
        xi = xi_fixed + self._embed @ theta
        states, sens = self.propagate_with_sensitivities(x0, xi, times, known)
        stale = False
        for _ in range(cfg.max_iterations):
            iterations += 1
            if stale:
                states, sens = self.propagate_with_sensitivities(x0, xi, times, known)
                stale = False
            w = np.where(used[:, None], weight, 0.0)
            residual = np.where(w > 0.0, z - states, 0.0)
            info = np.einsum("kip,ki,kiq->pq", sens, w, sens)
            grad = np.einsum("kip,ki,ki->p", sens, w, residual)
            info[6:, 6:] += information_prior
            grad[6:] -= information_prior @ (theta - theta_prior)
            step, covariance = _solve_spd(info, grad)
            x0 = x0 + step[:6]
            theta = theta + step[6:]
            moved = float(np.max(np.abs(step) / np.sqrt(np.maximum(np.diag(covariance), 1e-300))))
            xi = xi_fixed + self._embed @ theta
            stale = moved > cfg.relinearise_sigma
            states = self.propagate(x0, xi, times, known)
            # Edit outliers once the fit is close (far from it every fix would look like one).
            edited_changed = False
            if moved < 10.0:
                normalised = np.abs(np.where(weight > 0.0, z - states, 0.0)) * np.sqrt(weight)
                keep = usable & (normalised.max(axis=1) <= cfg.editing_sigma)
                n_edited = int(usable.sum() - keep.sum())
                edited_changed = bool(np.any(keep != used))
                used = keep
            if moved < cfg.tolerance and not edited_changed:
                converged = True
                break
        if stale:
            states, sens = self.propagate_with_sensitivities(x0, xi, times, known)
        w = np.where(used[:, None], weight, 0.0)
        residual = np.where(w > 0.0, z - states, 0.0)
        data_info = np.einsum("kip,ki,kiq->pq", sens, w, sens)
        # The arc's own information on theta, its state marginalised: the Schur complement.
        xx, xt, tt = data_info[:6, :6], data_info[:6, 6:], data_info[6:, 6:]
        schur = tt - xt.T @ np.linalg.solve(xx, xt)
        schur = 0.5 * (schur + schur.T)
        posterior_info = schur + information_prior
        chi_square = float(np.sum(w * residual**2))
        pos = residual[:, :3][w[:, :3] > 0.0]
        vel = residual[:, 3:][w[:, 3:] > 0.0]
        scale = self.prior_sigma
        theta_cov = np.linalg.inv(posterior_info)
        solution = ArcSolution(
            t_start=float(times[0]),
            t_end=float(times[-1]),
            x0=x0.copy(),
            x_end=states[-1].copy(),
            coefficients=xi.copy(),
            covariance=theta_cov * np.outer(scale, scale),
            data_information=schur / np.outer(scale, scale),
            n_fixes=int(used.sum()),
            n_edited=n_edited,
            iterations=iterations,
            converged=converged,
            residual_rms=(
                float(np.sqrt(np.mean(pos**2))) if pos.size else math.nan,
                float(np.sqrt(np.mean(vel**2))) if vel.size else math.nan,
            ),
            chi_square=chi_square,
            dof=int((w > 0.0).sum()) - 6 - n_theta,
            solve_time_s=time.perf_counter() - started,
            times=np.asarray(times, float).copy(),
            states=states,
        )
        return solution, theta, posterior_info


def _compiled(*functions: ca.Function) -> tuple[ca.Function, ...]:
    """The steps compiled to C with the project's compile cache (CasADi's virtual machine is several times
    slower here), or as they are, with a warning, without a C compiler."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NmpcCompilationWarning)  # its text is about the NMPC; ours follows
        compiled = compile_cached(functions, cache_dir=default_cache_dir().parent / "identification", prefix="od")
    if compiled is None:
        warnings.warn(
            "could not compile the orbit determination's CasADi steps (no C compiler, or it failed); running "
            "them uncompiled: the same results, slower",
            RuntimeWarning,
            stacklevel=4,
        )
        return functions
    return tuple(compiled.functions[f.name()] for f in functions)


def _solve_spd(info: np.ndarray, grad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The step info^-1 grad and info^-1, by a Cholesky factorisation of the Jacobi-scaled matrix (the state
    and the normalised coefficients differ by orders of magnitude in their information)."""
    d = np.sqrt(np.maximum(np.diag(info), 1e-300))
    scaled = info / np.outer(d, d)
    try:
        chol = np.linalg.cholesky(scaled)
    except np.linalg.LinAlgError as exc:
        raise OrbitDeterminationError("the arc's information matrix is not positive definite") from exc
    inv_chol = np.linalg.inv(chol)
    inv_scaled = inv_chol.T @ inv_chol
    covariance = inv_scaled / np.outer(d, d)
    return covariance @ grad, covariance


class RecursiveOrbitSindy:
    """Recursive SINDy from the fixes: arc orbit determinations of the library's coefficients, combined across
    arcs with stabilised forgetting (see the module docstring).

    Typical use (one fix per sensor interval, in order)::

        od = RecursiveOrbitSindy(model0, prior_sigma, fix_interval_s=10.0)
        for each fix:
            od.record(t, z, sigma, known_acceleration_over_the_interval, x_estimate)
            if od.arc_complete:
                solution = od.solve()          # the running estimate moves
                candidate = od.candidate()     # the significant terms, the others held at zero

    Args:
        model0: the model deployed first: its coefficients are the prior mean (inactive terms at zero), its
            library the regressors.
        prior_sigma: prior 1-sigma per term name (canonical); the estimated terms are those named here.
        fix_interval_s: the sensor's cadence [s].
        config: the tuning.
    """

    def __init__(
        self,
        model0: SindyModel,
        prior_sigma: Mapping[str, float],
        fix_interval_s: float,
        config: OdConfig = OdConfig(),
    ) -> None:
        library = model0.library
        if not prior_sigma:
            raise ValueError("prior_sigma must name at least one term to estimate")
        per = 3 if library.per_axis else 1
        self.library = library
        self.terms = tuple(prior_sigma)
        term_idx = [library.index(t) for t in self.terms]
        self._term_of = np.repeat(np.arange(len(term_idx)), per)
        estimated = [per * k + i for k in term_idx for i in range(per)]
        sigma = []
        for name in self.terms:
            value = float(prior_sigma[name])
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"prior_sigma[{name!r}] must be positive and finite, got {value!r}")
            sigma.extend([value] * per)
        self.config = config
        self.arc = ArcOrbitDetermination(library, estimated, np.asarray(sigma), fix_interval_s, config)
        self._estimated = np.asarray(estimated, dtype=int)
        self._scale = np.asarray(sigma)
        fixed = np.asarray(model0.coefficients, float).copy()
        self._theta0 = fixed[self._estimated] / self._scale
        fixed[self._estimated] = 0.0
        self._xi_fixed = fixed
        self._model0 = model0
        n = self._estimated.size
        self._info0 = np.eye(n)
        self._theta = self._theta0.copy()
        self._info = self._info0.copy()
        self._buffer = _Arc()
        self._changeable = np.isin(np.asarray(self.terms)[self._term_of], list(config.change_terms))
        self.solutions: list[ArcSolution] = []
        self.failures = 0

    # --- data ------------------------------------------------------------------------------------
    def record(
        self,
        t: float,
        z: np.ndarray,
        sigma: np.ndarray,
        known_acceleration: np.ndarray,
        x_estimate: np.ndarray | None = None,
    ) -> None:
        """One sensor output at t [s since the library epoch]: the fix z (6,) [m, m/s] (NaN where missing)
        with its 1-sigma (6,), the known acceleration over the interval ending at t (3,) [m/s^2] (ignored at
        an arc's first node), and the navigation's estimate [r, v] there (the start of Gauss-Newton; only
        read at an arc's first node)."""
        arc = self._buffer
        z6 = np.full(6, np.nan) if z is None else np.asarray(z, float).reshape(-1)[:6]
        s6 = np.asarray(sigma, float).reshape(-1)[:6]
        if z6.size < 6:
            z6 = np.concatenate([z6, np.full(6 - z6.size, np.nan)])
            s6 = np.concatenate([s6, np.full(6 - s6.size, np.inf)])
        if not arc.t:
            if x_estimate is None or not np.all(np.isfinite(x_estimate)):
                return  # an arc starts where the navigation has an estimate
            arc.x_guess = np.asarray(x_estimate, float).reshape(6).copy()
        else:
            arc.known.append(np.asarray(known_acceleration, float).reshape(3).copy())
        arc.t.append(float(t))
        arc.z.append(z6.copy())
        arc.sigma.append(s6.copy())

    @property
    def arc_complete(self) -> bool:
        """The buffered arc is long enough and has enough fixes to solve."""
        arc = self._buffer
        if len(arc.t) < 2 or arc.t[-1] - arc.t[0] < self.config.arc_length_s - 1e-9:
            return False
        usable = sum(1 for z in arc.z[1:] if np.isfinite(z).any())
        return usable >= self.config.min_fixes

    @property
    def arc_start_s(self) -> float | None:
        return self._buffer.t[0] if self._buffer.t else None

    # --- estimation -----------------------------------------------------------------------------
    def solve(self) -> ArcSolution:
        """Solve the buffered arc with the forgotten prior; the running estimate becomes its posterior, and the
        next arc starts at this arc's last node.

        Raises:
            OrbitDeterminationError: the arc could not be solved (the estimate is kept; the arc is dropped).
        """
        arc = self._buffer
        times = np.asarray(arc.t)
        n_intervals = len(times) - 1
        lam = self.config.forgetting_factor**n_intervals
        info_prior = lam * self._info + (1.0 - lam) * self._info0
        info_prior = 0.5 * (info_prior + info_prior.T)
        pulled = lam * self._info @ self._theta + (1.0 - lam) * self._info0 @ self._theta0
        mean_prior = np.linalg.solve(info_prior, pulled)
        x_guess = arc.x_guess
        assert x_guess is not None
        last = (times[-1], arc.z[-1], arc.sigma[-1])
        data = (times, np.asarray(arc.z), np.asarray(arc.sigma), np.asarray(arc.known), x_guess, self._xi_fixed)
        try:
            solution, theta, info = self.arc.solve(*data, mean_prior, info_prior, theta_guess=self._theta)
            shift = self._change_statistic(theta, info, mean_prior, info_prior)
            if shift > self.config.change_threshold:
                # The arc moved the changeable terms farther than their prior allows: the force changed (a
                # storm). They are reopened and the arc solved again, so that its own fixes say what they are.
                info_prior = self._reopened(info_prior)
                solution, theta, info = self.arc.solve(*data, mean_prior, info_prior, theta_guess=theta)
        except (OrbitDeterminationError, np.linalg.LinAlgError):
            self.failures += 1
            self._restart_at(*last, None)
            raise
        solution = replace(solution, change_statistic=shift, change_detected=shift > self.config.change_threshold)
        self._theta, self._info = theta, 0.5 * (info + info.T)
        self.solutions.append(solution)
        self._restart_at(*last, solution.x_end)
        return solution

    def _change_statistic(
        self, theta: np.ndarray, info: np.ndarray, mean_prior: np.ndarray, info_prior: np.ndarray
    ) -> float:
        """chi-square of the arc's move of the changeable terms: (theta - m)^T (P^- - P^+)^-1 (theta - m) over them,
        the update's own covariance of that move under an unchanged force (linear-Gaussian); 0 without such
        terms."""
        sel = self._changeable
        if not sel.any():
            return 0.0
        move = (theta - mean_prior)[sel]
        cov = (np.linalg.inv(info_prior) - np.linalg.inv(info))[np.ix_(sel, sel)]
        cov = 0.5 * (cov + cov.T)
        try:
            return float(move @ np.linalg.solve(cov, move))
        except np.linalg.LinAlgError:
            return 0.0

    def _reopened(self, info: np.ndarray) -> np.ndarray:
        """``info`` with the changeable terms' prior variance added (a Kalman jump)."""
        covariance = np.linalg.inv(info)
        covariance[self._changeable, self._changeable] += 1.0  # normalised: the prior variance is 1
        reopened = np.linalg.inv(covariance)
        return 0.5 * (reopened + reopened.T)

    def _restart_at(self, t: float, z: np.ndarray, sigma: np.ndarray, x_start: np.ndarray | None) -> None:
        """The next arc begins at the last node: its state from this arc's fit (or, after a failure, the next
        navigation estimate)."""
        self._buffer = _Arc()
        if x_start is not None:
            self._buffer.x_guess = np.asarray(x_start, float).copy()
            self._buffer.t.append(float(t))
            self._buffer.z.append(np.asarray(z, float).copy())
            self._buffer.sigma.append(np.asarray(sigma, float).copy())

    def reopen(self, terms: Sequence[str]) -> None:
        """The force behind ``terms`` may have changed (a change detected elsewhere): their coefficients get
        their prior variance added to the running covariance (a Kalman jump), so the next arcs determine them
        afresh."""
        mask = np.isin(np.asarray(self.terms)[self._term_of], list(terms))
        if not mask.any():
            return
        covariance = np.linalg.inv(self._info)
        covariance[mask, mask] += 1.0  # normalised: the prior variance is 1
        self._info = np.linalg.inv(covariance)
        self._info = 0.5 * (self._info + self._info.T)

    # --- products -------------------------------------------------------------------------------
    @property
    def coefficients(self) -> np.ndarray:
        """The running estimate, full length (canonical)."""
        c = self._xi_fixed.copy()
        c[self._estimated] = self._theta * self._scale
        return c

    @property
    def covariance(self) -> np.ndarray:
        """The running estimate's covariance over the estimated coefficients (canonical)."""
        return np.linalg.inv(self._info) * np.outer(self._scale, self._scale)

    @property
    def normalized_covariance(self) -> np.ndarray:
        """The covariance of the prior-normalised coefficients (the prior's is the identity)."""
        return np.linalg.inv(self._info)

    @property
    def normalized_covariance_trace(self) -> float:
        """trace of the covariance of the prior-normalised coefficients: at most the prior's (the number of
        estimated coefficients), by the stabilised forgetting."""
        return float(np.trace(np.linalg.inv(self._info)))

    @property
    def covariance_trace(self) -> float:
        """trace of the covariance (canonical units; dominated by the largest coefficients)."""
        return float(np.trace(self.covariance))

    @property
    def estimated_indices(self) -> np.ndarray:
        return self._estimated.copy()

    def information_share(self) -> dict[str, float]:
        """Per term, how much of what is known comes from the data: 1 - sigma_post^2 / sigma_prior^2 of its
        coefficient(s) (the largest over the axes of a per-axis term); 0 where the fixes said nothing."""
        variances = np.diag(np.linalg.inv(self._info))  # normalised: the prior's variance is 1
        return {name: float(np.max(1.0 - variances[self._term_of == i])) for i, name in enumerate(self.terms)}

    def wald_statistics(self) -> dict[str, float]:
        """Per term, the chi-square of its coefficient(s) against zero under the running covariance."""
        cov = np.linalg.inv(self._info)
        out = {}
        for i, name in enumerate(self.terms):
            sel = self._term_of == i
            c = self._theta[sel]
            out[name] = float(c @ np.linalg.solve(cov[np.ix_(sel, sel)], c))
        return out

    def candidate(self, label: str = "OD-SINDy", keep: Sequence[str] = ()) -> SindyModel:
        """The deployable model: the terms whose Wald statistic exceeds ``config.significance`` (and those in
        ``keep``) at their estimate conditioned on the others being zero, the others inactive (the sparse
        selection: a term enters only when the fixes say it is there)."""
        wald = self.wald_statistics()
        active_terms = {t for t, w in wald.items() if w > self.config.significance} | set(keep)
        sel = np.isin(np.asarray(self.terms)[self._term_of], sorted(active_terms))
        theta = self._theta.copy()
        if (~sel).any() and sel.any():
            # E[theta_S | theta_rest = 0] = theta_S - P_S,rest P_rest,rest^-1 theta_rest (conditional Gaussian)
            cov = np.linalg.inv(self._info)
            rest = ~sel
            theta[sel] = theta[sel] - cov[np.ix_(sel, rest)] @ np.linalg.solve(cov[np.ix_(rest, rest)], theta[rest])
        theta[~sel] = 0.0
        c = self._xi_fixed.copy()
        c[self._estimated] = theta * self._scale
        lib = self.library
        active = np.array(self._model0.active, dtype=bool).copy()
        for name in self.terms:
            active[lib.index(name)] = name in active_terms
        c.reshape(lib.n_terms, -1)[~active] = 0.0
        return SindyModel(lib, c, active=active, label=label)
