"""In-flight estimation of a small body's gravity field: a batch orbit determination over the landmark fixes.

The deployed identified model (SINDy on the rotating-body library, degree 4 from commissioning) misses what
lies beyond its terms and what it mislearned: ~1e-6 m/s^2 at the 30 km station of ``eros-terminator``, which
the navigation filter's empirical random walk must then absorb. This module estimates it from the station's
own fixes, the standard way of small-body radio science (Miller et al. 2002, Icarus 155): a weighted batch
least squares over every fix since operations began, with the known thrust, for the parameters

    p = [r0, v0 (the arc's initial state, 6), a_c (a constant acceleration in N, 3: the SRP the model
         misses), dC (corrections to the unnormalised C_nm, S_nm of degrees 2..N, C21, S21, S22 excluded)]

on top of the deployed model: the dynamics are r'' = a_model(r, v, t) + R_z(theta) B(r_B) dC + a_c + u(t),
B the degree-N basis of :mod:`controllers.kernel.harmonics` (GM the model's, R the library's reference
radius, theta(t) the body's known rotation). Gauss-Newton with the variational equations: the nominal by
RK4 at the fix interval (a CasADi ``mapaccum``), the sensitivities by RK4 of
d/dt [S_r; S_v] = [S_v; G S_r + F] with the point-mass gradient G (the harmonics change it by ~18 % at 30 km,
which moves the formal errors by < 0.1 %: ``benchmarks/small_body_field_information.py``; Gauss-Newton then
converges linearly instead of quadratically, a few iterations) and F = d a/d p = [0, I, R_z B].
The coefficients have a Kaula prior sigma(C̄_nm) = K / n^2 (normalised) centred on the model (dC = 0); the
state and the constant acceleration have none.

Its products (:class:`FieldSolution`): the field correction R_z B dC at any (t, r), and its formal 1-sigma per
axis from the covariance of dC, to which a caller adds the omission of the degrees beyond N
(:func:`controllers.kernel.harmonics.kaula_omission_sigma`).

Numbers only: fixes in (t, r_N, sigma), thrust per fix interval, the deployed model and the expansion's
frame (:class:`~controllers.kernel.harmonics.FieldConstants`); nothing of the world, and no body: the caller's
seam reads the frame from the model (a small body's: ``small_body_library.harmonic_field_constants``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from controllers.kernel.harmonics import (
    Coefficient,
    FieldConstants,
    coefficient_list,
    field_acceleration_body,
    field_basis,
    kaula_constant,
    kaula_sigma,
    rotate_z,
)
from controllers.kernel.library import SindyModel

__all__ = ["FieldEstimationConfig", "FieldEstimator", "FieldSolution", "FieldEstimationError"]


class FieldEstimationError(RuntimeError):
    """The batch could not be solved (too few fixes, a singular information)."""


@dataclass(frozen=True)
class FieldEstimationConfig:
    """Tuning of the batch.

    Attributes:
        degree: N, the field's degree (2..N estimated, without C21, S21, S22).
        kaula_k: K of the prior sigma(C̄_nm) = K / n^2; None: from the deployed model's learned coefficients
            (``FieldConstants.known``, :func:`controllers.kernel.harmonics.kaula_constant`).
        max_iterations: Gauss-Newton iterations per solve.
        tolerance: stop when no parameter moves by more than this many of its formal sigmas.
        editing_sigma: once the fit is within 10 sigma rms, fixes with a residual beyond this many sigmas (any
            axis) are left out of the next iteration.
        min_fixes: fewer fixes than this: no solve.
    """

    degree: int = 8
    kaula_k: float | None = None
    max_iterations: int = 6
    tolerance: float = 0.02
    editing_sigma: float = 6.0
    min_fixes: int = 100

    def __post_init__(self) -> None:
        if not 2 <= self.degree <= 20:
            raise ValueError(f"FieldEstimationConfig.degree must be 2..20, got {self.degree}")
        if self.kaula_k is not None and not (math.isfinite(self.kaula_k) and self.kaula_k > 0.0):
            raise ValueError(f"FieldEstimationConfig.kaula_k must be positive, got {self.kaula_k!r}")
        if self.max_iterations < 1 or not self.tolerance > 0.0 or not self.editing_sigma > 0.0:
            raise ValueError("FieldEstimationConfig: max_iterations >= 1, tolerance > 0, editing_sigma > 0")


@dataclass(frozen=True)
class FieldSolution:
    """One solve: the estimate, its covariance, and what it cost.

    ``covariance`` is over p = [r0, v0, a_c, dC] in SI (m, m/s, m/s^2, unnormalised coefficients)."""

    t_start: float
    t_end: float
    coefficients: tuple[Coefficient, ...]
    x0: np.ndarray
    constant_acceleration: np.ndarray
    delta_c: np.ndarray
    covariance: np.ndarray
    gm: float
    radius: float
    rotation_angle0: float
    rotation_rate: float  # [rad/s]
    kaula_k: float
    n_fixes: int
    n_edited: int
    iterations: int
    residual_rms: float  # per axis, of the fixes used [m]
    solve_time_s: float
    converged: bool

    def _basis_n(self, times: np.ndarray, positions: np.ndarray) -> np.ndarray:
        theta = self.rotation_angle0 + self.rotation_rate * np.asarray(times, float).reshape(-1)
        r_body = rotate_z(-theta, np.asarray(positions, float).reshape(-1, 3)[:, :, None])[:, :, 0]
        return rotate_z(theta, field_basis(r_body, self.coefficients, self.gm, self.radius))

    def acceleration(self, times: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """The field correction R_z B dC (K, 3) [m/s^2] in N at (t, r_N)."""
        return np.einsum("kip,p->ki", self._basis_n(times, positions), self.delta_c)

    def formal_sigma(self, times: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """The formal 1-sigma per axis (K,) [m/s^2] of the field correction at (t, r_N): sqrt(tr(B C B^T)/3)."""
        b = self._basis_n(times, positions)
        c = self.covariance[9:, 9:]
        return np.sqrt(np.einsum("kip,pq,kiq->k", b, c, b) / 3.0)


@dataclass
class _Arc:
    """The fixes on the regular grid t0 + k h: positions (NaN where none), sigmas, and the thrust over
    [t_k, t_k+1]."""

    t0: float
    x0: np.ndarray
    step: float
    positions: list[np.ndarray] = field(default_factory=list)
    sigmas: list[np.ndarray] = field(default_factory=list)
    thrust: list[np.ndarray] = field(default_factory=list)


class FieldEstimator:
    """Collects the fixes and the thrust of one arc, and solves the batch on request.

    Typical use (the fixes at a regular interval ``step_s``)::

        est = FieldEstimator(FieldEstimationConfig(degree=8), step_s=10.0)
        est.start(t0, x_estimate)              # the navigation's state at the arc's first fix
        for each later fix: est.record(fix.t, r_or_nan, sigma, u_since_last_fix)
        solution = est.solve(deployed_model, frame)   # warm-started from the last solution

    ``frame`` (:class:`~controllers.kernel.harmonics.FieldConstants`) gives the expansion's GM, radius and
    rotation; times are seconds since the model library's epoch.
    """

    def __init__(self, config: FieldEstimationConfig, step_s: float) -> None:
        if not (math.isfinite(step_s) and step_s > 0.0):
            raise ValueError(f"step_s must be positive, got {step_s!r}")
        self.config = config
        self.step = float(step_s)
        self.coefficients = tuple(coefficient_list(config.degree))
        self._arc: _Arc | None = None
        self._last: FieldSolution | None = None
        self._functions: dict[int, ca.Function] = {}
        self._base_key: tuple | None = None
        self.solve_times: list[float] = []

    @property
    def started(self) -> bool:
        return self._arc is not None

    @property
    def n_nodes(self) -> int:
        return 0 if self._arc is None else len(self._arc.positions) + 1

    @property
    def last_solution(self) -> FieldSolution | None:
        return self._last

    def start(self, t: float, x: np.ndarray) -> None:
        """Begin the arc at t [s] with the a priori state x (6,) (the navigation's estimate): the first node."""
        self._arc = _Arc(float(t), np.asarray(x, float).reshape(6).copy(), self.step)
        self._last = None

    def record(self, t: float, position: np.ndarray | None, sigma: np.ndarray, thrust: np.ndarray) -> None:
        """The next node at t = t_last + step: a position fix in N [m] (None or NaN: none) with its 1-sigma per
        axis [m], and the thrust acceleration applied since the last node [m/s^2]."""
        arc = self._arc
        if arc is None:
            raise FieldEstimationError("record() before start()")
        expected = arc.t0 + (len(arc.positions) + 1) * self.step
        if abs(float(t) - expected) > 1e-6 * self.step:
            raise FieldEstimationError(f"fixes must come every {self.step:g} s: expected t = {expected}, got {t}")
        r = np.full(3, np.nan) if position is None else np.asarray(position, float).reshape(3)
        arc.positions.append(r.copy())
        arc.sigmas.append(np.asarray(sigma, float).reshape(-1)[:3].copy())
        arc.thrust.append(np.asarray(thrust, float).reshape(3).copy())

    # --- the dynamics ---------------------------------------------------------------------------------
    def _propagator(self, model: SindyModel, frame: FieldConstants, n_steps: int) -> ca.Function:
        """x0 (6), times (1, n), thrust (3, n), xi (n_coef, n), p (3 + n_dc, n) -> states (6, n) after each step."""
        lib = model.library
        base_key = (id(lib), frame.gm, frame.radius, frame.rotation_angle0, frame.rotation_rate)
        if self._base_key != base_key:
            self._functions = {0: self._rk4_step(model, frame)}
            self._base_key = base_key
        if n_steps not in self._functions:
            self._functions[n_steps] = self._functions[0].mapaccum("field_od_nominal", n_steps)
        return self._functions[n_steps]

    def _rk4_step(self, model: SindyModel, frame: FieldConstants) -> ca.Function:
        lib = model.library
        units = lib.units
        gm, radius, omega, theta0 = frame.gm, frame.radius, frame.rotation_rate, frame.rotation_angle0
        n_dc = len(self.coefficients)
        x = ca.SX.sym("x", 6)
        t = ca.SX.sym("t")
        u = ca.SX.sym("u", 3)
        xi = ca.SX.sym("xi", lib.n_coefficients)
        p = ca.SX.sym("p", 3 + n_dc)
        h = self.step
        scale = ca.vertcat(*([1.0 / units.length_unit] * 3 + [1.0 / units.velocity_unit] * 3))

        def accel(s, tt):
            a_model = lib.casadi_acceleration(s * scale, xi, tt / units.time_unit) * units.acceleration_unit
            theta = theta0 + omega * tt
            c, sn = ca.cos(theta), ca.sin(theta)
            xb, yb = c * s[0] + sn * s[1], -sn * s[0] + c * s[1]
            bx, by, bz = field_acceleration_body(xb, yb, s[2], p[3:], self.coefficients, gm, radius)
            a_field = ca.vertcat(c * bx - sn * by, sn * bx + c * by, bz)
            return ca.vertcat(s[3:], a_model + a_field + p[:3] + u)

        k1 = accel(x, t)
        k2 = accel(x + 0.5 * h * k1, t + 0.5 * h)
        k3 = accel(x + 0.5 * h * k2, t + 0.5 * h)
        k4 = accel(x + h * k3, t + h)
        x_next = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("field_od_step", [x, t, u, xi, p], [x_next])

    # --- the batch ------------------------------------------------------------------------------------
    def solve(self, model: SindyModel, frame: FieldConstants) -> FieldSolution:
        """Gauss-Newton over every node recorded so far, warm-started from the last solution, on top of
        ``model`` (the field's GM, radius and rotation in ``frame``, e.g.
        :func:`controllers.kernel.small_body_library.harmonic_field_constants` of it)."""
        started = time.perf_counter()
        arc = self._arc
        if arc is None or len(arc.positions) < 1:
            raise FieldEstimationError("no arc: start() and record() first")
        cfg = self.config
        gm, radius, omega = frame.gm, frame.radius, frame.rotation_rate
        if cfg.kaula_k is not None:
            kaula_k = cfg.kaula_k
        elif frame.known:
            kaula_k = kaula_constant(dict(frame.known))
        else:
            raise FieldEstimationError("no Kaula constant: give kaula_k or a model with learned harmonics")
        n_steps = len(arc.positions)
        times = arc.t0 + self.step * np.arange(n_steps + 1)
        z = np.vstack([np.full(3, np.nan), *arc.positions])  # node 0: the start, no fix used
        sig = np.vstack([np.full(3, np.inf), *arc.sigmas])
        usable = np.isfinite(z).all(axis=1) & np.isfinite(sig).all(axis=1)
        if int(usable.sum()) < cfg.min_fixes:
            raise FieldEstimationError(f"{int(usable.sum())} fixes, fewer than {cfg.min_fixes}")
        thrust = np.array(arc.thrust).T  # (3, n)
        n_dc = len(self.coefficients)
        n_par = 9 + n_dc
        prior_sigma = kaula_sigma(self.coefficients, kaula_k)
        # parameter units for a well-scaled information: 1 m, 1 mm/s, 1e-8 m/s^2, the prior sigmas
        scale = np.concatenate([np.ones(3), np.full(3, 1e-3), np.full(3, 1e-8), prior_sigma])
        prior_info = np.concatenate([np.zeros(9), np.ones(n_dc)])  # in scaled units

        last = self._last
        if last is not None and last.t_start == arc.t0 and last.coefficients == self.coefficients:
            p = np.concatenate([last.x0, last.constant_acceleration, last.delta_c])
        else:
            p = np.concatenate([arc.x0, np.zeros(3), np.zeros(n_dc)])
        propagate = self._propagator(model, frame, n_steps)
        xi = np.tile(np.asarray(model.coefficients, float)[:, None], (1, n_steps))
        t_in = times[:-1][None, :]

        def nominal(p: np.ndarray) -> np.ndarray:
            dyn = np.tile(p[6:][:, None], (1, n_steps))
            states = np.array(propagate(p[:6], t_in, thrust, xi, dyn))
            return np.vstack([p[:6], states.T])  # (n + 1, 6)

        states = nominal(p)
        partials = self._partials(states, times, gm, radius, frame.rotation_angle0, omega)  # (n+1, 3, n_par)
        hs = partials * scale  # d r / d (p / scale)
        w_all = 1.0 / np.where(usable[:, None], sig, np.inf) ** 2
        used = usable.copy()
        converged, n_edited, iterations = False, 0, 0
        cov_scaled = np.eye(n_par)
        residual_rms = math.nan
        for _ in range(cfg.max_iterations):
            iterations += 1
            res = np.where(used[:, None], z - states[:, :3], 0.0)
            w = np.where(used[:, None], w_all, 0.0)
            info = np.einsum("kip,ki,kiq->pq", hs, w, hs) + np.diag(prior_info)
            grad = np.einsum("kip,ki,ki->p", hs, w, res) - prior_info * (p / scale)
            try:
                chol = np.linalg.cholesky(info)
            except np.linalg.LinAlgError as exc:
                raise FieldEstimationError("the information matrix is not positive definite") from exc
            step = np.linalg.solve(chol.T, np.linalg.solve(chol, grad))
            inv_chol = np.linalg.inv(chol)
            cov_scaled = inv_chol.T @ inv_chol
            p = p + step * scale
            states = nominal(p)
            moved = float(np.max(np.abs(step) / np.sqrt(np.diag(cov_scaled))))
            residual_rms = float(np.sqrt(np.mean(np.square((z - states[:, :3])[used]))))
            # Edit outliers once the fit is close (far from it, every fix would look like one).
            edited_changed = False
            if residual_rms < 10.0 * float(np.median(sig[usable])):
                normalised = np.nan_to_num(np.abs(z - states[:, :3]) / sig, nan=np.inf)
                keep = usable & (normalised.max(axis=1) <= cfg.editing_sigma)
                n_edited = int(usable.sum() - keep.sum())
                edited_changed = bool(np.any(keep != used))
                used = keep
            if moved < cfg.tolerance and not edited_changed:
                converged = True
                break
        covariance = cov_scaled * np.outer(scale, scale)
        elapsed = time.perf_counter() - started
        self.solve_times.append(elapsed)
        solution = FieldSolution(
            t_start=arc.t0,
            t_end=float(times[-1]),
            coefficients=self.coefficients,
            x0=p[:6].copy(),
            constant_acceleration=p[6:9].copy(),
            delta_c=p[9:].copy(),
            covariance=covariance,
            gm=gm,
            radius=radius,
            rotation_angle0=float(frame.rotation_angle0),
            rotation_rate=float(omega),
            kaula_k=float(kaula_k),
            n_fixes=int(used.sum()),
            n_edited=n_edited,
            iterations=iterations,
            residual_rms=residual_rms,
            solve_time_s=elapsed,
            converged=converged,
        )
        self._last = solution
        return solution

    def _partials(
        self, states: np.ndarray, times: np.ndarray, gm: float, radius: float, theta0: float, omega: float
    ) -> np.ndarray:
        """d r(t_k) / d p (K, 3, 9 + n_dc): RK4 of the variational equations with the point-mass gradient at
        the nodes and the Hermite midpoints, the forcing [0, I, R_z B] there."""
        h = self.step
        r, v = states[:, :3], states[:, 3:]
        r_mid = 0.5 * (r[:-1] + r[1:]) + h / 8.0 * (v[:-1] - v[1:])
        t_mid = times[:-1] + 0.5 * h

        def forcing(t: np.ndarray, pos: np.ndarray) -> np.ndarray:
            theta = theta0 + omega * t
            r_body = rotate_z(-theta, pos[:, :, None])[:, :, 0]
            b = rotate_z(theta, field_basis(r_body, self.coefficients, gm, radius))
            k = len(pos)
            return np.concatenate([np.broadcast_to(np.eye(3), (k, 3, 3)), b], axis=2)  # (K, 3, 3 + n_dc)

        def gradient(pos: np.ndarray) -> np.ndarray:
            d = np.linalg.norm(pos, axis=1)[:, None, None]
            return gm * (3.0 * np.einsum("ki,kj->kij", pos, pos) / d**5 - np.eye(3) / d**3)

        f_nodes, f_mid = forcing(times, r), forcing(t_mid, r_mid)
        g_nodes, g_mid = gradient(r), gradient(r_mid)
        n_dyn = f_nodes.shape[2]
        n_par = 6 + n_dyn
        # S = [S_r; S_v] (6, n_par); the forcing acts on the dynamic columns only
        s = np.zeros((6, n_par))
        s[:, :6] = np.eye(6)
        out = np.empty((len(times), 3, n_par))
        out[0] = s[:3]
        half = 0.5 * h
        for k in range(len(times) - 1):
            g0, gm_, g1 = g_nodes[k], g_mid[k], g_nodes[k + 1]
            f0, fm, f1 = f_nodes[k], f_mid[k], f_nodes[k + 1]
            sr, sv = s[:3], s[3:]
            # k1
            a1 = g0 @ sr
            a1[:, 6:] += f0
            # k2
            sr2, sv2 = sr + half * sv, sv + half * a1
            a2 = gm_ @ sr2
            a2[:, 6:] += fm
            # k3
            sr3, sv3 = sr + half * sv2, sv + half * a2
            a3 = gm_ @ sr3
            a3[:, 6:] += fm
            # k4
            sr4, sv4 = sr + h * sv3, sv + h * a3
            a4 = g1 @ sr4
            a4[:, 6:] += f1
            new_r = sr + h / 6.0 * (sv + 2 * sv2 + 2 * sv3 + sv4)
            new_v = sv + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            s = np.vstack([new_r, new_v])
            out[k + 1] = new_r
        return out
