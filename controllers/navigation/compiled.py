"""The navigation filter's arithmetic as four CasADi functions, generated once and compiled to C.

* predict: one RK4 step of the DMC dynamics, its exact derivative F (the STM, by CasADi's differentiation of
  the discrete step) and P = F P F^T + T Q T^T, in one call;
* update: the Joseph-form EKF update of a (partial) GNSS fix with its NIS and log det S;
* check: the covariance's symmetrised form, its asymmetry and whether it is positive definite;
* natural: a_natural = a_model(x) + C (w + b + periodic part) with its covariance J P J^T.

The force model's acceleration comes from the library's own CasADi terms, so no force model is written twice.
The functions are compiled with the project's compile cache (:mod:`controllers.kernel.compile_cache`) and kept
once per process for each model expression and state layout (:func:`filter_functions`); without a C compiler
they run uncompiled, with the same results.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import casadi as ca
import numpy as np

from controllers.kernel.compile_cache import CompilationWarning, compile_cached
from controllers.kernel.frames import rtn_matrix
from controllers.kernel.integrators import rk4_step, rk4_step_timed
from controllers.kernel.library import CandidateLibrary
from controllers.kernel.periodic import argument_of_latitude_phase, body_longitude_phase, phase_harmonics
from controllers.navigation.config import N_MEAS, N_STATES, N_STATES_GAUSS_MARKOV, STATE_SCALE
from controllers.navigation.estimate import NavigationError

__all__ = ["NavigationCompilationWarning", "FilterFunctions", "filter_functions", "clear_function_cache"]


class NavigationCompilationWarning(CompilationWarning):
    """The filter's CasADi functions could not be compiled; they run in CasADi's virtual machine (slower)."""


class FilterFunctions(NamedTuple):
    """The filter's four CasADi functions (:func:`filter_functions`), compiled where a C compiler is found."""

    predict: ca.Function
    update: ca.Function
    check: ca.Function
    natural: ca.Function


def _cholesky_sx(a: ca.SX) -> tuple[list[list[ca.SX]], list[ca.SX]]:
    """Cholesky factor L (rows of SX, lower triangle) of a symmetric SX matrix and the pivots d_j = L_jj^2.

    The matrix is positive definite iff every pivot is > 0 (a NaN pivot counts as not), as in LAPACK's
    potrf, which reads the same lower triangle.
    """
    n = a.shape[0]
    low = [[ca.SX(0.0)] * n for _ in range(n)]  # the upper triangle stays zero
    pivots = []
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d = d - low[j][k] * low[j][k]
        pivots.append(d)
        low[j][j] = ca.sqrt(d)
        for i in range(j + 1, n):
            e = a[i, j]
            for k in range(j):
                e = e - low[i][k] * low[j][k]
            low[i][j] = e / low[j][j]
    return low, pivots


def _cholesky_solve_sx(low: list[list[ca.SX]], b: ca.SX) -> ca.SX:
    """X with L L^T X = B, by forward and back substitution."""
    n = len(low)
    w = [ca.SX(0.0)] * n
    for i in range(n):
        e = b[i, :]
        for k in range(i):
            e = e - low[i][k] * w[k]
        w[i] = e / low[i][i]
    x = [ca.SX(0.0)] * n
    for i in reversed(range(n)):
        e = w[i]
        for k in range(i + 1, n):
            e = e - low[k][i] * x[k]
        x[i] = e / low[i][i]
    return ca.vertcat(*x)


def _all_positive(values: Sequence[ca.SX]) -> ca.SX:
    """1 if every value is > 0, else 0 (NaN -> 0)."""
    flag = ca.SX(1.0)
    for v in values:
        flag = flag * (v > 0.0)
    return flag


_FUNCTION_CACHE: dict[tuple, FilterFunctions] = {}


def clear_function_cache() -> None:
    """Forget the functions built so far in this process; the next filter builds (and compiles) its own. For
    tests that change how they are built (no C compiler), and to free them."""
    _FUNCTION_CACHE.clear()


def filter_functions(
    library: CandidateLibrary,
    active: tuple[bool, ...],
    frame: str,
    bias: bool = True,
    harmonics: int = 0,
    body_rotation: tuple[float, float] | None = None,
) -> FilterFunctions:
    """:func:`_build_functions`, once per process for each model expression, active set, DMC frame and
    empirical model (with or without the bias states).

    The key is the library's serialised CasADi acceleration (and its units), not the library object, so that
    libraries built alike (every :func:`~controllers.navigation.dmc.two_body_j2_model` call builds a new one)
    share the functions, and whether the library is time-dependent (the functions then take the epoch as one
    more input), the number of periodic harmonics and their phase's body rotation.
    """
    key = (
        library.casadi_function().serialize(),
        library.units,
        active,
        frame,
        bias,
        library.time_dependent,
        harmonics,
        body_rotation,
    )
    functions = _FUNCTION_CACHE.get(key)
    if functions is None:
        if len(_FUNCTION_CACHE) >= 16:
            _FUNCTION_CACHE.clear()
        functions = _FUNCTION_CACHE[key] = _build_functions(library, active, frame, bias, harmonics, body_rotation)
    return functions


def _frame_process_noise(q: ca.SX, x_si: ca.SX, frame: str, n: int) -> ca.SX:
    """The discrete process noise with the empirical acceleration in its own frame: T Q T^T.

    Q (:func:`controllers.navigation.dmc.discrete_process_noise`) places the per-axis DMC block on the triples
    (r_i, v_i, w_i), which is exact when w is inertial. With w in RTN, the noise that drives w along the
    radial axis enters r and v along the radial direction, not along inertial x: in the coordinates
    (M^T r, M^T v, w) the per-axis blocks are exact, and T = diag(M, M, I) maps them back, M = [R T N] the
    frame at the start of the step (it turns 0.6 deg in 10 s at 250 km; held constant, as the Van Loan
    block already neglects the gravity gradient). The r-r and v-v blocks are isotropic and do not change;
    the r-w and v-w cross-covariances do. Without this the filter's constant along-track acceleration was
    biased by 2e-5 m/s^2 (40 % of the drag) with a two-body prior (docs/navigation.md).
    """
    if frame != "rtn":
        return q
    frame_matrix = rtn_matrix(x_si[0:6])  # the per-block scales are isotropic, so T acts on scaled states too
    t = ca.SX.eye(n)
    t[0:3, 0:3] = frame_matrix
    t[3:6, 3:6] = frame_matrix
    return ca.mtimes(ca.mtimes(t, q), t.T)


def _build_functions(
    library: CandidateLibrary,
    active: tuple[bool, ...],
    frame: str,
    bias: bool = True,
    harmonics: int = 0,
    body_rotation: tuple[float, float] | None = None,
) -> FilterFunctions:
    """The filter's four CasADi functions on the scaled state s = [r, v, w, b] (or [r, v, w] without the
    bias; then, with ``harmonics`` H >= 1, the periodic coefficients [c_1, s_1, ..., c_H, s_H], 3 each, whose
    empirical acceleration is sum_k c_k cos(k phi) + s_k sin(k phi) at the state's phase phi and whose rate is
    zero), compiled (:func:`_compiled`). phi is the argument of latitude, or with ``body_rotation`` the
    body-fixed longitude at the epoch (:mod:`controllers.kernel.periodic`).

    * predict(s, P^T, u_si, xi, h, tau, Q^T) -> (s_next, F^T, (F P F^T + T Q T^T)^T): one RK4 step, its exact
      derivative F (the STM) and the covariance propagation (T: :func:`_frame_process_noise`), in one call.
      A time-dependent library (``library.time_dependent``, e.g. a rotating body's C22) adds an input t0, the
      step's start in SI seconds since the library epoch: the RK4 stages evaluate the model at t0, t0 + h/2
      and t0 + h (:func:`~controllers.kernel.integrators.rk4_step_timed`), the time converted to TU inside.
    * update(s, P^T, z_si, r, mask) -> (nis, S positive definite, s_post, P_post^T, log det S): the Joseph-form EKF
      update for H = the rows of the identity selected by ``mask`` (1 = measured; z must be finite there
      and is ignored elsewhere), R = diag(r): S = H P H^T + R, K = P H^T S^-1 (by Cholesky), y = z - H x,
      nis = y^T S^-1 y, s_post = s + K y, P_post = (I - K H) P (I - K H)^T + K R K^T. Unmeasured
      components enter as a unit block of S and zero columns of K, which is exactly the smaller update.
    * check(P^T) -> ((P + P^T)^T / 2, max|P - P^T| / max|diag P|, (P + P^T)/2 positive definite).
    * natural(s, P^T, xi[, t]) -> (a_natural_si, empirical acceleration in ECI, P_a^T), P_a = J P J^T
      symmetrised, J = d a_natural / d s; t (SI, since the library epoch) only for a time-dependent library.

    Matrices are passed transposed because the buffers are C-ordered (:class:`controllers.navigation.ekf.Buffered`).
    Inactive terms get a constant zero coefficient, so CasADi drops them from the graph; ``xi`` keeps its full
    length.
    """
    n_base = N_STATES if bias else N_STATES_GAUSS_MARKOV
    n = n_base + 6 * harmonics
    units = library.units
    scale = ca.DM(STATE_SCALE[:n])
    s = ca.SX.sym("s", n)
    p = ca.SX.sym("p_t", n, n).T
    q = ca.SX.sym("q_t", n, n).T
    u = ca.SX.sym("u", 3)
    xi_full = ca.SX.sym("xi", library.n_coefficients)
    per_term = library.n_coefficients // library.n_terms
    mask = ca.DM(np.repeat(np.asarray(active, dtype=float), per_term))
    xi_used = xi_full * mask
    h = ca.SX.sym("h")
    tau = ca.SX.sym("tau")
    timed = library.time_dependent
    t0 = ca.SX.sym("t0")  # SI seconds since the library epoch (used only by a time-dependent library)
    tag = "_".join([frame + ("_bias" if bias else ""), "".join("1" if a else "0" for a in active)])
    tag += "_t" if timed else ""
    tag += f"_h{harmonics}" if harmonics else ""
    if body_rotation is not None:  # the periodic harmonics' phase is the body-fixed longitude (needs the epoch)
        if not timed:
            raise NavigationError(
                'periodic_phase = "body-longitude" needs a time-dependent force-model library (a rotating body\'s)'
            )
        tag += "_lon"

    def model_acceleration(x_si, t_si=None):
        x_c = ca.vertcat(x_si[0:3] / units.length_unit, x_si[3:6] / units.velocity_unit)
        t_c = None if t_si is None else t_si / units.time_unit
        return library.casadi_acceleration(x_c, xi_used, t_c) * units.acceleration_unit

    def empirical_eci(x_si, t_si=None):
        w = x_si[6:9] + x_si[9:12] if bias else x_si[6:9]  # Gauss-Markov part + random-walk bias
        phase = (
            argument_of_latitude_phase(x_si[0:3], x_si[3:6])
            if body_rotation is None
            else body_longitude_phase(x_si[0:3], t_si, body_rotation)
        )
        for k, (cos_ku, sin_ku) in enumerate(phase_harmonics(*phase, harmonics)):
            start = n_base + 6 * k
            w = w + x_si[start : start + 3] * cos_ku + x_si[start + 3 : start + 6] * sin_ku
        return rtn_matrix(x_si) @ w if frame == "rtn" else w

    def rate(s_, t_si=None):
        x_si = s_ * scale
        a = model_acceleration(x_si, t_si) + empirical_eci(x_si, t_si) + u
        parts = [x_si[3:6], a, -x_si[6:9] / tau] + ([ca.SX.zeros(3)] if bias else [])
        parts += [ca.SX.zeros(6 * harmonics)] if harmonics else []
        return ca.vertcat(*parts) / scale

    # A time-free model keeps the autonomous step (and so the very same expression graph as before the seam).
    s_next = rk4_step_timed(rate, s, t0, h) if timed else rk4_step(rate, s, h)
    stm = ca.densify(ca.jacobian(s_next, s))  # exact derivative of the discrete RK4 map
    p_next = ca.mtimes(ca.mtimes(stm, p), stm.T) + _frame_process_noise(q, s * scale, frame, n)
    predict_in, predict_names = [s, p.T, u, xi_full, h, tau, q.T], ["s", "p_t", "u", "xi", "h", "tau", "q_t"]
    if timed:
        predict_in, predict_names = [*predict_in, t0], [*predict_names, "t0"]
    predict = ca.Function(
        f"nav_predict_{tag}",
        predict_in,
        [s_next, stm.T, p_next.T],
        predict_names,
        ["s_next", "f_t", "p_next_t"],
        {"cse": True},
    )

    m = N_MEAS
    z = ca.SX.sym("z", m)
    r = ca.SX.sym("r", m)
    sel = ca.SX.sym("mask", m)
    unmeasured = ca.diag(1.0 - sel)
    s_mat = ca.diag(sel) @ (p[:m, :m] + ca.diag(r)) @ ca.diag(sel) + unmeasured  # H P H^T + R, padded
    low, pivots = _cholesky_sx(s_mat)
    y = sel * (z / scale[:m] - s[:m])
    pht = p[:, :m] @ ca.diag(sel)
    solved = _cholesky_solve_sx(low, ca.horzcat(pht.T, y))  # S^-1 [H P, y]
    gain = solved[:, :n].T
    nis = ca.dot(y, solved[:, n])
    i_kh = ca.SX.eye(n) - ca.horzcat(gain, ca.SX.zeros(n, n - m))
    p_post = ca.mtimes(ca.mtimes(i_kh, p), i_kh.T) + ca.mtimes(gain @ ca.diag(r), gain.T)
    update = ca.Function(
        f"nav_update_{tag}",
        [s, p.T, z, r, sel],
        [nis, _all_positive(pivots), s + gain @ y, p_post.T, sum(ca.log(d) for d in pivots)],
        ["s", "p_t", "z", "r", "mask"],
        ["nis", "gain_valid", "s_post", "p_post_t", "log_det_s"],
        {"cse": True},
    )

    p_sym = 0.5 * (p + p.T)
    asymmetry = ca.mmax(ca.fabs(p - p.T)) / ca.fmax(ca.mmax(ca.fabs(ca.diag(p))), 1e-300)
    check = ca.Function(
        f"nav_check_{tag}",
        [p.T],
        [p_sym.T, asymmetry, _all_positive(_cholesky_sx(p_sym)[1])],
        ["p_t"],
        ["p_sym_t", "asymmetry", "positive_definite"],
        {"cse": True},
    )

    x_si = s * scale
    w_eci = empirical_eci(x_si, t0 if timed else None)
    a_nat = model_acceleration(x_si, t0 if timed else None) + w_eci
    jac = ca.densify(ca.jacobian(a_nat, s))
    p_a = ca.mtimes(ca.mtimes(jac, p), jac.T)
    p_a = 0.5 * (p_a + p_a.T)
    natural_in, natural_names = [s, p.T, xi_full], ["s", "p_t", "xi"]
    if timed:
        natural_in, natural_names = [*natural_in, t0], [*natural_names, "t"]
    natural = ca.Function(
        f"nav_natural_{tag}",
        natural_in,
        [a_nat, w_eci, p_a.T],
        natural_names,
        ["a_natural", "w_eci", "p_a_t"],
        {"cse": True},
    )
    return _compiled(predict, update, check, natural)


def _compiled(*functions: ca.Function) -> FilterFunctions:
    """The functions compiled to C with the project's compile cache, or as they are without a compiler (the
    cache then warns with a :class:`NavigationCompilationWarning`)."""
    compiled = compile_cached(
        functions, prefix="navigation", what="the navigation filter", warning=NavigationCompilationWarning
    )
    if compiled is None:
        return FilterFunctions(*functions)
    return FilterFunctions(*(compiled.functions[f.name()] for f in functions))
