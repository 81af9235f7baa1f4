"""The parametric optimal control problem behind the NMPC, written once in CasADi.

Formulation (canonical units inside, see :mod:`controllers.kernel.units`). The decision variables are *scaled
deviations from the reference* and a *scaled thrust*:

    x_k = x_ref,k + D dx_k,     D = diag(s_r I3, s_v I3),  k = 0..N
    u_k = u_max M_k w_k,        |w_k|_inf <= 1 (bound='box') or |w_k|^2 <= 1 (bound='norm'),  k = 0..N-1

with M_k = [R T N](x_ref,k) the local orbital frame of the reference (radial, along-track, cross-track):
w is the thrust in that frame. A drag-cancelling thrust is then nearly constant along the horizon (which
makes the shifted warm start good), a box bound is per RTN axis (thrusters fixed in an LVLH-pointed body),
and the effort can weigh the three directions differently at a constant Hessian.

with s_r the position tolerance in DU and s_v = s_r (one DU/TU of velocity per DU of position is about
one mean motion, so both blocks of the dynamics Jacobian are of order one). A 1 km offset with a 1 m
tolerance is dx = 1e3, a well-held orbit is dx ~ 1e-2; in canonical units the same numbers would be
1.6e-4 and 1.6e-9, which is what made unscaled solvers fail (see ``docs/control.md``).

Prediction model (multiple shooting, zero-order hold on u, RK4 with ``substeps`` per control step):

    r' = v,   v' = sum_k xi_k f_k(r, v) + u         (the SINDy library with runtime coefficients xi)

Constraints g(z, p):

    dx_0 - (x_0 - x_ref,0)/D = 0                              (initial state, an NLP parameter)
    (Phi(x_k, u_k; xi) - x_ref,k+1)/D - dx_k+1 = 0            (shooting defects, k = 0..N-1)
        or, with prediction='differential' (a natural reference),
    (Phi(x_k, u_k; xi) - Phi(x_ref,k, 0; xi_grav))/D - dx_k+1 = 0
    |w_k|^2 <= 1                                              (bound='norm')
    |d_j^T w_k| <= NORM_GUARD, j = 1..4 (body diagonals)       (bound='norm', effort='l2'; keeps SQP steps
                                                              near the ball)
    sqrt(|w_k|^2 + eps^2) - eps - s_k <= 0                    (effort='l1', bound='norm')
    -s_k <= w_k <= s_k  (per axis)                            (effort='l1', bound='box')

Cost (already in the tolerances' units, so its Hessian is constant in z):

    sum_{k=0}^{N} c_k (|dr_k - r*_k|^2 + (s_v/sigma_v)^2 |dv_k - v*_k|^2)
                                  +  kappa rho sum_k (w_k - w*_k)^T A (w_k - w*_k)  (effort='l2')
                                  +  kappa rho sum_k a^T s_k                        (effort='l1')

where [r*_k, v*_k] is a target deviation from the reference and w*_k the thrust that flies it (the
guidance's planned transfer, see :mod:`controllers.guidance`; zero in station keeping: following the plan
exactly then costs nothing, so the NMPC flies the plan's fuel-optimal thrust and only corrects what the
plan did not foresee), and kappa > 0 a runtime effort scale (the
noise-aware rule of :mod:`controllers.guidance.noise`; 1 by default). Both are parameters, so the
reference stays the natural orbit that ``prediction='differential'`` needs while the controller tracks an
offset from it.

with A = diag(a_R, a_T, a_N) the ``effort_axis_weights`` (the l1/norm slack bounds |w| as a whole, so
there the weights must be equal).

with c_k = 1 on the stages and, with terminal_cost='weighted', ``terminal_weight`` at k = N. With
terminal_cost='lqr' the k = N term is instead the infinite-horizon cost-to-go of the linearised relative
motion, dx_N^T T^T P T dx_N: P solves the discrete Riccati equation of the Hill-Clohessy-Wiltshire
dynamics at the library's reference radius, with the same stage and effort weights, and T maps dx_N to
the HCW coordinates of the reference's rotating RTN frame (see :func:`hcw_cost_to_go`). A horizon shorter
than the orbit then still prices what a state will cost later (an energy deficit that becomes an
along-track drift half an orbit on), which a weak thruster needs (the k = 0 term is a constant, dx_0 being
fixed, and is kept only to make the QP Hessian positive definite). The NLP parameters are
p = [x_0 (6), x_ref,0..N (6(N+1)), xi (n_coefficients), target dx_0..N (6(N+1)), target w_0..N-1 (3N),
disturbance delta_0..N-1 (3N), P (36), kappa (3N, one per stage and RTN axis: the noise-aware rule times the
fuel-priced transverse weights of NmpcConfig.transverse_effort)[, t0 (1)]], canonical (the targets and delta in
the scaled units of dx and w). delta_k is a known acceleration the model lacks (RTN, in units of the thrust
bound), added to the thrust in the prediction: the guidance's planned disturbance during a transfer, so that
the NMPC predicts with the acceleration the plan was made with (offset-free tracking); zero otherwise.

t0 is in p only for a time-dependent library (``library.time_dependent``, e.g. a rotating small body's C22;
see the time seam of :mod:`controllers.kernel.library`): the time of node 0 in SI seconds since the library's
epoch. Stage k starts at t0 + k step, and each RK4 substep evaluates the model at its own times (t, t + h/2,
t + h: :func:`~controllers.kernel.integrators.rk4_step_timed`), converted to TU inside. It is last in p so
that every other block keeps its index, and absent for a time-free (Earth) library, whose problem is then the
very same expression graph (the same compiled code) as before the seam.

Because the cost is quadratic in z and the bound constraints are convex, the Gauss-Newton Hessian of
the Lagrangian is exact except for the dynamics' curvature: H = H_cost + sum_j lam_j Hess(g_conv,j).
:func:`build_ocp` returns that Hessian and the Jacobians as CasADi functions so that they can be compiled
(see :mod:`controllers.kernel.compile_cache`) and handed to ``sqpmethod``.

In station keeping no inequality is active (the thrust holds drag at a fraction of the bound), and the QP
of an SQP iteration is then an equality-constrained linear-quadratic control problem. With effort='l2',
:func:`build_ocp` also returns that step solved by a Riccati recursion, in O(N) and in one compiled
function with the Jacobian (``riccati_step``): where the NLP re-evaluated at its point satisfies every
bound and inequality, and the defects are within sqpmethod's tolerance, it is the step (and the stopping
point) of sqpmethod, at a third of the cost; elsewhere sqpmethod solves the full problem (see
:meth:`controllers.control.nmpc.Nmpc.solve`). This is the structure that OCP-specific QP solvers (HPIPM,
the Riccati-based interior-point methods of Rao, Wright & Rawlings 1998) exploit; here only the
inactive-set case is needed, so it is written out.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from controllers.control.config import NmpcConfig
from controllers.control.ocp_layout import N_CONTROL, N_STATE, OcpLayout, OcpScaling
from controllers.control.riccati import riccati_step_function
from controllers.kernel.frames import rtn_matrix
from controllers.kernel.integrators import rk4, rk4_step_timed
from controllers.kernel.library import CandidateLibrary
from controllers.kernel.relative_motion import hcw_discrete

__all__ = [
    "N_STATE",
    "N_CONTROL",
    "OcpLayout",
    "OcpScaling",
    "OcpProblem",
    "build_ocp",
    "rk4_step_function",
    "plan_thrust_function",
]

# Quadratic weight on the L1 slacks and, in L1 mode, on w: keeps every QP strictly convex (qrqp needs a
# positive definite reduced Hessian) while being ~1e-6 of the effort weight, i.e. invisible in the fuel.
_REGULARISATION = 1e-8


@dataclass(frozen=True)
class OcpProblem:
    """The symbolic problem and its bounds. ``nlp``, ``jac_fg`` and ``hess_lag`` share one signature family.

    Attributes:
        nlp: (x, p) -> (f, g), the oracle.
        jac_fg: (x, p) -> (f, grad_f_x, g, jac_g_x), as ``sqpmethod`` expects it.
        hess_lag: (x, p, lam_f, lam_g) -> (hess_gamma_x_x), full symmetric, Gauss-Newton in the dynamics.
        shooting: (x_c (6), u_c (3), xi[, t]) -> x_c at the next control step, the prediction integrator.
        deviation_step: (dx_k, w_k, x_ref,k, x_ref,k+1, xi, delta_k[, t_k]) -> dx_k+1, the prediction in
            decision units (what the shooting constraints impose, for either ``prediction``).
            The trailing time (SI seconds since the library epoch at the start of the control step) is an input
            only for a time-dependent library.
        riccati_step: (x, p) -> (x_plus, lam_g), one SQP step with no inequality active, solved by a
            Riccati recursion (:func:`controllers.control.riccati.riccati_step_function`); None with L1
            slacks (effort='l1'), whose rows are always active.
    """

    layout: OcpLayout
    scaling: OcpScaling
    nlp: ca.Function
    jac_fg: ca.Function
    hess_lag: ca.Function
    shooting: ca.Function
    deviation_step: ca.Function
    lbz: np.ndarray
    ubz: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    riccati_step: ca.Function | None = None


def rk4_step_function(library: CandidateLibrary, step: float, substeps: int, name: str = "shooting") -> ca.Function:
    """Fixed-step RK4 over one control step (canonical units), thrust acceleration held constant.

    Args:
        library: candidate library giving the model acceleration sum_k xi_k f_k(x) (and t, if time-dependent).
        step: control step [TU].
        substeps: RK4 sub-steps per control step.
        name: CasADi function name.

    Returns:
        ``ca.Function(name, [x(6), u(3), xi], [x_next(6)])`` built in SX; a time-dependent library adds a
        fourth input ``t``, the step's start in SI seconds since the library epoch: substep i starts at
        t + i step / substeps and its stages evaluate the model at their own times (the time in TU inside).
    """
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_CONTROL)
    xi = ca.SX.sym("xi", library.n_coefficients)
    if not library.time_dependent:  # the autonomous step: the same graph as before the time seam

        def rate(state):
            return ca.vertcat(state[3:6], library.casadi_acceleration(state, xi) + u)

        state = rk4(rate, x, step, substeps)
        return ca.Function(name, [x, u, xi], [state], ["x", "u", "xi"], ["x_next"])

    t_si = ca.SX.sym("t")

    def timed_rate(state, t_c):
        return ca.vertcat(state[3:6], library.casadi_acceleration(state, xi, t_c) + u)

    h = step / substeps
    t_c = t_si * (1.0 / library.units.time_unit)
    state = x
    for i in range(substeps):
        state = rk4_step_timed(timed_rate, state, t_c + i * h, h)
    return ca.Function(name, [x, u, xi, t_si], [state], ["x", "u", "xi", "t"], ["x_next"])


def plan_thrust_function(horizon_steps: int, name: str = "plan_thrust") -> ca.Function:
    """The inertial thrust of a scaled RTN plan: (x_ref (6 x N), w (3 x N), scale (2)) -> u (3 x N).

    u_k = (M_k w_k * scale_0) * scale_1 with M_k = :func:`~controllers.kernel.frames.rtn_matrix` (x_ref,k): with
    scale = [u_max (AU), AU in m/s^2] it is the plan in m/s^2. Column k of each matrix is stage k, so the
    nonzeros are those of (N, 6), (N, 3) and (N, 3) row-major arrays. The scales are inputs, not
    constants, because CasADi folds (x c_0) c_1 into x (c_0 c_1), which rounds differently; so the
    result is bit for bit that of NumPy's ``(einsum('kij,kj->ki', rtn_matrices(x_ref), w) * c_0) * c_1``.
    Evaluated in CasADi's virtual machine (a few microseconds), it is not part of the compiled code.
    """
    ref = ca.SX.sym("x_ref", N_STATE, horizon_steps)
    w = ca.SX.sym("w", N_CONTROL, horizon_steps)
    scale = ca.SX.sym("scale", 2)
    u = [(ca.mtimes(rtn_matrix(ref[:, k]), w[:, k]) * scale[0]) * scale[1] for k in range(horizon_steps)]
    return ca.Function(name, [ref, w, scale], [ca.horzcat(*u)], ["x_ref", "w", "scale"], ["u"])


def _stage_defect_functions(
    shooting: ca.Function, scaling: OcpScaling, n_coefficients: int, prediction: str, gravitational_mask: np.ndarray
) -> tuple[ca.Function, ca.Function]:
    """One shooting interval in SX: (dx_k, w_k, x_ref,k, x_ref,k+1, xi, delta_k) -> predicted dx_k+1, and -> (it,
    jacobian in (dx_k, w_k)). delta_k, a known acceleration the model lacks (scaled RTN, like w), acts with
    the thrust. A timed ``shooting`` (a time-dependent library) adds the stage's start t_k [s since the library
    epoch] as a last input, which both trajectories of the differential prediction share.

    prediction='absolute': dx_k+1 = (Phi(x_ref,k + D dx_k, u_max M_k w_k; xi) - x_ref,k+1)/D.
    prediction='differential': dx_k+1 = (Phi(x_ref,k + D dx_k, u_max M_k w_k; xi) - Phi(x_ref,k, 0; xi_grav))/D,
    with xi_grav the gravitational coefficients only: the reference is taken to be a natural orbit of the
    gravity field, so the model's gravity error cancels between the two trajectories to first order and
    the deviation is driven by the non-gravitational terms (drag, dummy) and u. The Jacobian (6 x 9) is formed
    here in SX so that the horizon's sparse constraint Jacobian is assembled from N small dense blocks
    instead of being derived through ``map`` (which generated ~0.8 MB of C). The defect-only twin keeps
    plain evaluations (line search, feasibility checks) from paying for the Jacobian.
    """
    dx = ca.SX.sym("dx", N_STATE)
    w = ca.SX.sym("w", N_CONTROL)
    ref0 = ca.SX.sym("ref0", N_STATE)
    ref1 = ca.SX.sym("ref1", N_STATE)
    xi = ca.SX.sym("xi", n_coefficients)
    delta = ca.SX.sym("delta", N_CONTROL)
    timed = shooting.n_in() == 4
    t_k = [ca.SX.sym("t")] if timed else []
    d = ca.DM(scaling.state)
    if prediction == "differential":
        target = shooting(ref0, ca.DM.zeros(N_CONTROL), xi * ca.DM(gravitational_mask.astype(float)), *t_k)
    else:
        target = ref1
    thrust = scaling.thrust * ca.mtimes(rtn_matrix(ref0), w + delta)
    defect = (shooting(ref0 + d * dx, thrust, xi, *t_k) - target) / d
    jac = ca.densify(ca.jacobian(defect, ca.vertcat(dx, w)))
    inputs = [dx, w, ref0, ref1, xi, delta, *t_k]
    return (
        ca.Function("stage_defect", inputs, [defect]),
        ca.Function("stage_defect_jac", inputs, [defect, jac]),
    )


# With bound='norm' the QP of each SQP iteration sees |w|^2 <= 1 only through its linearisation, which is
# vacuous at w = 0 (a cold start) and loose far from the sphere: the first steps then jump to the corners
# of the variable box (|w| up to 3.5 with the box at 2) and the merit line search can stall there. Four
# linear slabs |d_j^T w| <= NORM_GUARD along the body diagonals d_j (together the octahedron
# |w|_1 <= sqrt(3) NORM_GUARD) keep every QP step within |w| <= 1.82. Their normals are never along an RTN
# axis, where thrust saturates (along track in a phasing, across track for a plane error): a face parallel
# to the linearised norm row there (a box at 1 or at 1.05) made the QPs degenerate and qrqp stalled. At a
# solution |w| <= 1 < NORM_GUARD, so the slabs are never active. Measured on 20 saturated cold starts
# (50 m to 2 km offsets, N = 5 and 20): 19 converge, against 14 with the box at 2 alone. Only with
# effort='l2': with the l1 slack row, whose linearisation is as blind at w = 0, SQP steps stalled on the
# guard (s = 0) and the GOCE-like scenario ran away to 3 km.
NORM_GUARD = 1.05
_GUARD_DIRECTIONS = np.array([[1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1]], dtype=float) / np.sqrt(3.0)


def _bound_rows(
    w: ca.SX, s: ca.SX, bound: str, effort: str, l1_smoothing: float
) -> tuple[ca.SX, np.ndarray, np.ndarray]:
    """Convex constraint rows of one stage and their (lower, upper) limits."""
    rows, lower, upper = [], [], []

    def add(row: ca.SX, lo: float, hi: float) -> None:
        rows.append(row)
        lower.extend([lo] * row.numel())
        upper.extend([hi] * row.numel())

    if bound == "norm":
        add(ca.sumsqr(w), -np.inf, 1.0)  # smooth, and its linearisation is a supporting half-space
        if effort == "l2":
            add(ca.mtimes(ca.DM(_GUARD_DIRECTIONS), w), -NORM_GUARD, NORM_GUARD)  # see NORM_GUARD
    if effort == "l1":
        if bound == "norm":
            eps = l1_smoothing
            add(ca.sqrt(ca.sumsqr(w) + eps**2) - eps - s[0], -np.inf, 0.0)  # s >= |w| (smoothed at 0)
        else:
            add(ca.vertcat(w - s, -w - s), -np.inf, 0.0)  # s_i >= |w_i|
    return (ca.vertcat(*rows) if rows else ca.SX(0, 1)), np.array(lower), np.array(upper)


def _stage_bound_function(config: NmpcConfig, slacks: int) -> ca.Function:
    """(w_k, s_k) -> (bound rows, their dense Jacobian w.r.t. [w_k, s_k])."""
    w = ca.SX.sym("w", N_CONTROL)
    s = ca.SX.sym("s", slacks)
    rows = _bound_rows(w, s, config.bound, config.effort, config.l1_smoothing)[0]
    jac = ca.densify(ca.jacobian(rows, ca.vertcat(w, s)))
    return ca.Function("stage_bounds", [w, s], [rows, jac])


def _stage_weights(library: CandidateLibrary, config: NmpcConfig, scaling: OcpScaling) -> np.ndarray:
    """Tracking weights (6,) of one node on the scaled deviation: 1 on position, (s_v/sigma_v)^2 on velocity.

    The stage cost and the LQR terminal cost must price a state alike, so both take them from here.
    """
    velocity_scale_mps = scaling.velocity * library.units.velocity_unit
    velocity_weight = (velocity_scale_mps / config.velocity_tolerance_m_s) ** 2
    return np.array([1.0] * 3 + [velocity_weight] * 3)


def _cost_hessian_diagonal(layout: OcpLayout, stage: np.ndarray, config: NmpcConfig) -> np.ndarray:
    """Diagonal of d^2 f/dz^2 for the cost f = 0.5 z^T H z + c^T z (see module docstring)."""
    n = layout.horizon_steps
    per_node = np.ones(n + 1)
    # dx_0 is fixed by the initial-state constraint, so its weight changes nothing but keeps the QP
    # Hessian positive definite (dual active-set QP solvers need that).
    per_node[-1] = config.terminal_weight if config.terminal_cost == "weighted" else 0.0
    h_dx = 2.0 * np.outer(per_node, stage).ravel()
    if config.effort == "l2":
        h_w = np.tile(2.0 * config.effort_weight * np.asarray(config.effort_axis_weights, dtype=float), n)
    else:
        h_w = np.full(layout.n_w, 2.0 * _REGULARISATION)
    h_s = np.full(layout.n_s, 2.0 * _REGULARISATION)
    return np.concatenate([h_dx, h_w, h_s])


def hcw_cost_to_go(
    library: CandidateLibrary, config: NmpcConfig, scaling: OcpScaling, mean_motion: float | None = None
) -> np.ndarray:
    """P (6 x 6): the LQR cost-to-go of the HCW relative motion in the OCP's scaled units.

    Relative state [x, y, z, x', y', z'] in the rotating RTN frame of a circular orbit of mean motion n
    (canonical; by default that of the library's reference radius; the NMPC passes its reference's own
    rate, see :meth:`controllers.control.nmpc.Nmpc.solve`), divided by the position and velocity scales;
    the thrust is the scaled RTN w. Continuous dynamics x'' = 3 n^2 x + 2 n y' + a_R, y'' = -2 n x' + a_T,
    z'' = -n^2 z + a_N, discretised exactly with a zero-order hold over the control step. Stage cost
    x^T Q x + w^T R w with Q = diag(1, 1, 1, q_v, q_v, q_v) and R = rho diag(effort_axis_weights), as
    in the OCP. A library without a reference orbit in its context (the rotating small body's) needs
    ``mean_motion``; mu = 1 canonical holds for every library, so the HCW model itself is the same.
    """
    ctx, units = library.context, library.units
    if mean_motion is None:
        if not hasattr(ctx, "reference_altitude"):
            raise ValueError(
                f"hcw_cost_to_go: the library's context ({type(ctx).__name__}) has no reference orbit radius; "
                "pass mean_motion (canonical), e.g. the reference's own |r x v| / |r|^2"
            )
        radius = ctx.equatorial_radius + ctx.reference_altitude  # DU
        n = radius**-1.5  # mu = 1 in canonical units
    else:
        n = float(mean_motion)
    h = float(units.time_to_canonical(config.step_s))
    phi, gamma = hcw_discrete(n, h, b_scale=scaling.thrust / scaling.velocity)  # w -> scaled velocity rate
    q = np.diag(_stage_weights(library, config, scaling))
    r = config.effort_weight * np.diag(np.asarray(config.effort_axis_weights, dtype=float))
    p = solve_discrete_are(phi, gamma, q, r)
    return 0.5 * (p + p.T)


def _terminal_cost_function() -> ca.Function:
    """(dx_N, x_ref,N, P) -> dx_N^T T^T P T dx_N, with T the map to the reference's rotating RTN frame.

    P is a runtime parameter (:func:`hcw_cost_to_go` at the reference's own mean motion), so a run far from
    the library's reference radius still gets the cost-to-go of its own orbit, without a rebuild.

    Position and velocity share one scale, so T acts on the scaled deviation directly:
    [dr_rtn, dv_rot] = [M^T dr, M^T dv - omega x M^T dr], omega = (0, 0, |r x v| / |r|^2).
    """
    dx = ca.SX.sym("dx", N_STATE)
    ref = ca.SX.sym("ref", N_STATE)
    frame = rtn_matrix(ref)
    r, v = ref[0:3], ref[3:6]
    rate = ca.norm_2(ca.cross(r, v)) / ca.sumsqr(r)
    dr = ca.mtimes(frame.T, dx[0:3])
    dv = ca.mtimes(frame.T, dx[3:6]) - rate * ca.vertcat(-dr[1], dr[0], 0.0)
    e = ca.vertcat(dr, dv)
    p_lqr = ca.SX.sym("P", N_STATE, N_STATE)
    return ca.Function("terminal_cost", [dx, ref, p_lqr], [ca.mtimes([e.T, p_lqr, e])])


def _terminal_hessian_function(terminal: ca.Function) -> ca.Function:
    """(dx_N, x_ref,N, P) -> the 6 x 6 Hessian of the terminal cost in dx_N (constant in dx_N: it is quadratic)."""
    dx, ref, p_lqr = ca.SX.sym("dx", N_STATE), ca.SX.sym("ref", N_STATE), ca.SX.sym("P", N_STATE, N_STATE)
    return ca.Function("terminal_hessian", [dx, ref, p_lqr], [ca.hessian(terminal(dx, ref, p_lqr), dx)[0]])


def build_ocp(library: CandidateLibrary, config: NmpcConfig) -> OcpProblem:
    """Build the scaled multiple-shooting NLP for ``library`` and an :class:`~controllers.control.config.NmpcConfig`.

    The stage (one RK4 shooting interval) is one SX function evaluated over the horizon with
    ``map(N)`` inside an MX graph: the generated code holds the stage once, which keeps compilation to a
    few seconds (an SX graph of the whole horizon is megabytes of C).
    """
    units = library.units
    n = config.horizon_steps
    slacks = 0 if config.effort == "l2" else (1 if config.bound == "norm" else 3)
    position_scale = config.position_tolerance_m / units.length_unit
    scaling = OcpScaling(
        position=position_scale,
        velocity=position_scale,
        thrust=float(units.acceleration_to_canonical(np.asarray(config.max_thrust_accel))),
    )
    shooting = rk4_step_function(library, float(units.time_to_canonical(config.step_s)), config.substeps)
    stage, stage_with_jacobian = _stage_defect_functions(
        shooting, scaling, library.n_coefficients, config.prediction, library.gravitational_mask
    )

    # Symbolic layout: z and p as MX, split into their blocks.
    n_dx, n_w = N_STATE * (n + 1), N_CONTROL * n
    bounds_fn = _stage_bound_function(config, slacks)
    rows_per_stage = bounds_fn.size1_out(0)
    layout = OcpLayout(n, library.n_coefficients, slacks, rows_per_stage, library.time_dependent)
    z = ca.MX.sym("z", layout.n_z)
    p = ca.MX.sym("p", layout.n_p)
    dx = ca.reshape(z[:n_dx], N_STATE, n + 1)
    w = ca.reshape(z[n_dx : n_dx + n_w], N_CONTROL, n)
    s = ca.reshape(z[n_dx + n_w :], slacks, n)
    x0, ref, xi, target, target_w, p_lqr, effort_scale, delta = _split_p(p, layout)

    d = ca.DM(scaling.state)
    g_initial = dx[:, 0] - (x0 - ref[:, 0]) / d
    stage_args: tuple = (dx[:, :n], w, ref[:, :n], ref[:, 1:], ca.repmat(xi, 1, n), delta)
    if layout.timed:  # stage k starts at t0 + k step (SI seconds since the library epoch)
        t0 = p[layout.n_p - 1]
        stage_args = (*stage_args, t0 + ca.DM(np.arange(n, dtype=float) * config.step_s).T)
    defects = stage.map(n)(*stage_args) - dx[:, 1:]
    defects_for_jacobian, stage_jac = stage_with_jacobian.map(n)(*stage_args)
    if rows_per_stage:
        g_bounds, bound_jac = bounds_fn.map(n)(w, s)
        g_bounds = ca.vec(g_bounds)
    else:
        g_bounds, bound_jac = ca.MX(0, 1), ca.MX(0, 1)

    g = ca.vertcat(g_initial, ca.vec(defects), g_bounds)
    g_for_jacobian = ca.vertcat(g_initial, ca.vec(defects_for_jacobian - dx[:, 1:]), g_bounds)
    jac_g = _assemble_constraint_jacobian(layout, stage_jac, bound_jac)
    h_cost = _cost_hessian_diagonal(layout, _stage_weights(library, config, scaling), config)
    linear_cost = np.zeros(layout.n_z)
    if slacks:
        # One slack per stage (norm bound, equal axis weights) or one per RTN axis (box bound).
        axis = np.asarray(config.effort_axis_weights, dtype=float)[:slacks]
        linear_cost[layout.n_dx + layout.n_w :] = config.effort_weight * np.tile(axis, n)
    # The tracking terms act on dx - target (the guidance's planned deviation from the reference, zero by
    # default), the effort terms are multiplied by the runtime effort scale: f = 0.5 e^T H e + c^T z with
    # e = z - [target | 0 | 0] and the effort rows of H and c scaled. The Hessian stays diagonal.
    h_diag = _scaled_cost_diagonal(layout, h_cost, effort_scale)
    c_lin = ca.DM(linear_cost) * _slack_scale(layout, effort_scale)
    e = z - ca.vertcat(ca.vec(target), ca.vec(target_w), ca.MX.zeros(layout.n_s))
    f = 0.5 * ca.dot(h_diag * e, e) + ca.dot(c_lin, z)
    grad_f = h_diag * e + c_lin
    terminal = None
    if config.terminal_cost == "lqr":
        terminal = _terminal_cost_function()
        terminal_term = terminal(dx[:, n] - target[:, n], ref[:, n], p_lqr)
        f = f + terminal_term
        grad_f = grad_f + ca.gradient(terminal_term, z)

    nlp = ca.Function("nmpc_nlp", [z, p], [f, g], ["x", "p"], ["f", "g"])
    jac_fg = ca.Function(
        "nmpc_jac_fg",
        [z, p],
        [f, grad_f, g_for_jacobian, jac_g],
        ["x", "p"],
        ["f", "grad_f_x", "g", "jac_g_x"],
    )
    hess_lag = _hessian_of_lagrangian(layout, h_cost, bounds_fn, terminal)
    riccati = None
    if not slacks:
        terminal_hessian = None
        if terminal is not None:
            terminal_hessian = _terminal_hessian_function(terminal)(dx[:, n] - target[:, n], ref[:, n], p_lqr)
        riccati = riccati_step_function(layout, z, p, g_for_jacobian, stage_jac, grad_f, h_diag, terminal_hessian)
    lbz, ubz = _variable_bounds(layout, config)
    lbg = np.zeros(layout.n_g)
    ubg = np.zeros(layout.n_g)
    if rows_per_stage:
        _, lower, upper = _bound_rows(
            ca.SX.sym("w", N_CONTROL), ca.SX.sym("s", slacks), config.bound, config.effort, config.l1_smoothing
        )
        lbg[N_STATE + layout.n_defects :] = np.tile(lower, n)
        ubg[N_STATE + layout.n_defects :] = np.tile(upper, n)
    return OcpProblem(layout, scaling, nlp, jac_fg, hess_lag, shooting, stage, lbz, ubz, lbg, ubg, riccati)


def _split_p(p, layout: OcpLayout):
    """The blocks of p (MX or SX): x0 (6), x_ref (6 x N+1), xi, target dx (6 x N+1), target w (3 x N),
    P (6 x 6), kappa (3 x N), disturbance delta (3 x N; last here, though before P in p, so that the older
    indices hold). A timed layout's t0, p's last entry, is not among them (see :func:`build_ocp`)."""
    n_nodes = layout.horizon_steps + 1
    i_ref = N_STATE
    i_xi = i_ref + N_STATE * n_nodes
    i_target = i_xi + layout.n_coefficients
    i_thrust = i_target + N_STATE * n_nodes
    i_delta = i_thrust + N_CONTROL * layout.horizon_steps
    i_lqr = i_delta + N_CONTROL * layout.horizon_steps
    i_scale = i_lqr + N_STATE * N_STATE
    i_end = i_scale + N_CONTROL * layout.horizon_steps
    return (
        p[:N_STATE],
        ca.reshape(p[i_ref:i_xi], N_STATE, n_nodes),
        p[i_xi:i_target],
        ca.reshape(p[i_target:i_thrust], N_STATE, n_nodes),
        ca.reshape(p[i_thrust:i_delta], N_CONTROL, layout.horizon_steps),
        ca.reshape(p[i_lqr:i_scale], N_STATE, N_STATE).T,  # P, row-major in p
        ca.reshape(p[i_scale:i_end], N_CONTROL, layout.horizon_steps),  # kappa per RTN axis (rows) and stage
        ca.reshape(p[i_delta:i_lqr], N_CONTROL, layout.horizon_steps),
    )


def _scaled_cost_diagonal(layout: OcpLayout, h_cost: np.ndarray, effort_scale):
    """The cost Hessian's diagonal with its effort rows (w, and nothing else) multiplied by ``effort_scale``
    (3 x N, one multiplier per RTN axis and stage)."""
    w_slice = slice(layout.n_dx, layout.n_dx + layout.n_w)
    fixed = h_cost.copy()
    fixed[w_slice] = 0.0
    scale = ca.vertcat(ca.DM.zeros(layout.n_dx), ca.vec(effort_scale), ca.DM.zeros(layout.n_s))
    w_rows = np.zeros(layout.n_z)
    w_rows[w_slice] = h_cost[w_slice]
    return ca.DM(fixed) + ca.DM(w_rows) * scale


def _slack_scale(layout: OcpLayout, effort_scale):
    """The effort multiplier of each L1 slack (z-shaped, zero off the slacks): the per-axis one with one slack
    per axis (box bound), the radial one with one slack per stage (equal axis weights, where the noise rule's
    multipliers are equal too)."""
    slacks = layout.slacks_per_stage
    per_slack = ca.vec(effort_scale[:slacks, :]) if slacks else ca.DM.zeros(0)
    return ca.vertcat(ca.DM.zeros(layout.n_dx + layout.n_w), per_slack)


def _hessian_of_lagrangian(
    layout: OcpLayout, h_cost: np.ndarray, bounds_fn: ca.Function, terminal: ca.Function | None = None
) -> ca.Function:
    """lam_f H_cost + sum_j lam_j Hess(bound row j): exact for cost and bounds, Gauss-Newton for dynamics.

    Built in SX over the whole z: only the O(N) bound rows enter, so the graph stays small.
    """
    n, rows, slacks = layout.horizon_steps, layout.bound_rows_per_stage, layout.slacks_per_stage
    z = ca.SX.sym("x", layout.n_z)
    p = ca.SX.sym("p", layout.n_p)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", layout.n_g)
    w = ca.reshape(z[layout.n_dx : layout.n_dx + layout.n_w], N_CONTROL, n)
    s = ca.reshape(z[layout.n_dx + layout.n_w :], slacks, n)
    lam = ca.reshape(lam_g[N_STATE + layout.n_defects :], rows, n)
    lagrangian = ca.SX(0)
    if terminal is not None:  # quadratic in dx_N, with a matrix that depends on x_ref,N (in p)
        ref_n = p[N_STATE + N_STATE * n : N_STATE + N_STATE * (n + 1)]
        lagrangian += lam_f * terminal(z[N_STATE * n : N_STATE * (n + 1)], ref_n, _split_p(p, layout)[5])
    for k in range(n if rows else 0):
        lagrangian += ca.dot(lam[:, k], bounds_fn(w[:, k], s[:, k])[0])
    effort_scale = _split_p(p, layout)[6]
    diagonal = _scaled_cost_diagonal(layout, h_cost, effort_scale)
    hess = lam_f * ca.diag(diagonal) + ca.hessian(lagrangian, z)[0]
    return ca.Function("nmpc_hess_lag", [z, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])


def _assemble_constraint_jacobian(layout: OcpLayout, stage_jac: ca.MX, bound_jac: ca.MX) -> ca.MX:
    """The sparse d g/d z from the N dense stage blocks (see the constraint list in the module docstring).

    Nonzeros are collected as (row, column, value) triplets, with values drawn from
    [1 (initial rows), vec(stage_jac), -1 (the -dx_k+1 of each defect), vec(bound_jac)], then sorted into
    CasADi's column-major order.
    """
    n, rows, slacks = layout.horizon_steps, layout.bound_rows_per_stage, layout.slacks_per_stage
    r_list, c_list = [np.arange(N_STATE)], [np.arange(N_STATE)]  # d(g_initial)/d(dx_0) = I
    offset_defects = N_STATE
    grid_i, grid_j = np.meshgrid(np.arange(N_STATE), np.arange(N_STATE + N_CONTROL), indexing="ij")
    i, j = grid_i.ravel(order="F"), grid_j.ravel(order="F")  # column-major within each 6 x 9 block, as vec() stores it
    for k in range(n):
        r_list.append(offset_defects + N_STATE * k + i)
        c_list.append(np.where(j < N_STATE, N_STATE * k + j, layout.n_dx + N_CONTROL * k + (j - N_STATE)))
    for k in range(n):  # -I on dx_k+1
        r_list.append(offset_defects + N_STATE * k + np.arange(N_STATE))
        c_list.append(N_STATE * (k + 1) + np.arange(N_STATE))
    offset_bounds = N_STATE + layout.n_defects
    if rows:
        grid_i, grid_j = np.meshgrid(np.arange(rows), np.arange(N_CONTROL + slacks), indexing="ij")
        bi, bj = grid_i.ravel(order="F"), grid_j.ravel(order="F")
        for k in range(n):
            r_list.append(offset_bounds + rows * k + bi)
            slack_columns = layout.n_dx + layout.n_w + slacks * k + (bj - N_CONTROL)
            c_list.append(np.where(bj < N_CONTROL, layout.n_dx + N_CONTROL * k + bj, slack_columns))
    values = ca.vertcat(
        ca.MX.ones(N_STATE), ca.vec(stage_jac), -ca.MX.ones(N_STATE * n), ca.vec(bound_jac) if rows else ca.MX(0, 1)
    )
    row, col = np.concatenate(r_list), np.concatenate(c_list)
    order = np.lexsort((row, col))
    sparsity = ca.Sparsity.triplet(layout.n_g, layout.n_z, row[order].tolist(), col[order].tolist())
    if sparsity.nnz() != row.size:
        raise RuntimeError("internal error: duplicate entries in the NMPC constraint Jacobian pattern")
    return ca.MX(sparsity, values[order.tolist()])


def _variable_bounds(layout: OcpLayout, config: NmpcConfig) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds on z: free states, |w_i| <= 1 (box) or 2 (norm; see below), slacks >= 0."""
    lbz = np.full(layout.n_z, -np.inf)
    ubz = np.full(layout.n_z, np.inf)
    w_slice = slice(layout.n_dx, layout.n_dx + layout.n_w)
    # With bound='norm' the box is redundant at a solution (|w| <= 1 implies |w_i| <= 1) but, set at 1, it
    # makes intermediate QPs degenerate (box and linearised norm active together), where qrqp stalled.
    # At 2 it only keeps the first, norm-blind QP step bounded (see NORM_GUARD).
    box = 1.0 if config.bound == "box" else 2.0
    lbz[w_slice] = -box
    ubz[w_slice] = box
    if layout.n_s:
        lbz[layout.n_dx + layout.n_w :] = 0.0
        ubz[layout.n_dx + layout.n_w :] = np.sqrt(3.0)
    return lbz, ubz
