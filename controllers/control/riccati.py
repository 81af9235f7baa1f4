"""The NMPC's exact step when no inequality is active: the LQ Riccati recursion over the SQP iteration's QP.

:func:`riccati_step_function` builds the CasADi function the controller tries before ``sqpmethod``
(:mod:`controllers.control.nmpc`); the caller checks the step on the NLP itself and falls back when a bound
or an inequality row would be violated.
"""

from __future__ import annotations

import casadi as ca

from controllers.control.ocp_layout import N_CONTROL, N_STATE, OcpLayout

__all__ = ["riccati_backward_function", "riccati_step_function"]


def riccati_backward_function() -> ca.Function:
    """One backward step of the LQ Riccati recursion (SX): the value function V_k(x) = x^T P_k x / 2 + p_k^T x.

    Stage k of the step's QP: min x^T Q x / 2 + q^T x + u^T R u / 2 + r^T u + V_k+1(A x + B u + c), with Q and R
    diagonal (the cost Hessian; node k's tracking weights and the effort). Setting the gradient in u to zero
    (with h = P_k+1 c + p_k+1 and G = R + B^T P_k+1 B, positive definite because R is):

        u = K x + k,   K = -G^-1 B^T P_k+1 A,   k = -G^-1 (r + B^T h)
        P_k = Q + A^T P_k+1 (A + B K),   p_k = q + A^T (h + P_k+1 B k)

    (Rawlings, Mayne & Diehl, *Model Predictive Control*, 2nd ed., section 1.3; Rao, Wright & Rawlings,
    J. Optim. Theory Appl. 99, 1998). P_k is symmetrised, so rounding cannot make it drift from symmetry.
    """
    p_next = ca.SX.sym("P", N_STATE, N_STATE)
    p_lin = ca.SX.sym("p", N_STATE)
    ab = ca.SX.sym("AB", N_STATE, N_STATE + N_CONTROL)
    c = ca.SX.sym("c", N_STATE)
    q_diag, r_diag = ca.SX.sym("Q", N_STATE), ca.SX.sym("R", N_CONTROL)
    q, r = ca.SX.sym("q", N_STATE), ca.SX.sym("r", N_CONTROL)
    a, b = ab[:, :N_STATE], ab[:, N_STATE:]
    pb = ca.mtimes(p_next, b)
    h = ca.mtimes(p_next, c) + p_lin
    gain_matrix = ca.diag(r_diag) + ca.mtimes(b.T, pb)
    rhs = ca.horzcat(ca.mtimes(pb.T, a), r + ca.mtimes(b.T, h))
    solved = -ca.solve(gain_matrix, rhs)  # 3 x 3, symbolic: exact Gaussian elimination
    gain, feedforward = solved[:, :N_STATE], solved[:, N_STATE]
    p_k = ca.diag(q_diag) + ca.mtimes(a.T, ca.mtimes(p_next, a) + ca.mtimes(pb, gain))
    p_lin_k = q + ca.mtimes(a.T, h + ca.mtimes(pb, feedforward))
    return ca.Function(
        "riccati_backward",
        [p_next, p_lin, ab, c, q_diag, r_diag, q, r],
        [0.5 * (p_k + p_k.T), p_lin_k, gain, feedforward],
    )


def riccati_step_function(
    layout: OcpLayout,
    z: ca.MX,
    p: ca.MX,
    g: ca.MX,
    stage_jac: ca.MX,
    grad_f: ca.MX,
    h_diag: ca.MX,
    terminal_hessian: ca.MX | None,
) -> ca.Function:
    """(z, p) -> (z + dz, lam_g): the step of one SQP iteration whose QP has no active inequality.

    The QP of an SQP iteration at z (the Gauss-Newton Hessian H of the module docstring with zero bound
    multipliers, the constraint Jacobian J) restricted to its equality rows is

        min dz^T H dz / 2 + grad_f^T dz   s.t.   dx_0 = -g_init,   dx_k+1 = A_k dx_k + B_k w_k + c_k

    with [A_k B_k] the stage Jacobian and c_k the defect at z: a linear-quadratic control problem, solved
    exactly in O(N) by the Riccati recursion (:func:`riccati_backward_function`) and a forward rollout of
    u = K x + k. If its solution satisfies every inequality row and variable bound (the caller checks, on
    the NLP itself at z + dz), it is also the solution of the full QP that ``sqpmethod`` would solve (the
    equality-constrained QP is a relaxation of it, and its minimiser is feasible), with zero multipliers
    on the inequalities.

    The defect multipliers are the costates lam_k = P_k+1 dx_k+1 + p_k+1 (the gradient of the value
    function: stationarity of the Lagrangian f + lam^T g in dx_k+1), and the initial-state row's is
    -(P_0 dx_0 + p_0); the bound rows' are zero. They are what ``sqpmethod`` would return.
    """
    n = layout.horizon_steps
    n_dx = layout.n_dx
    backward = riccati_backward_function()
    g_init, defects = g[:N_STATE], ca.reshape(g[N_STATE : N_STATE + layout.n_defects], N_STATE, n)
    q_nodes = ca.reshape(grad_f[:n_dx], N_STATE, n + 1)
    r_stages = ca.reshape(grad_f[n_dx : n_dx + layout.n_w], N_CONTROL, n)
    qd_nodes = ca.reshape(h_diag[:n_dx], N_STATE, n + 1)
    rd_stages = ca.reshape(h_diag[n_dx : n_dx + layout.n_w], N_CONTROL, n)
    jac = [stage_jac[:, (N_STATE + N_CONTROL) * k : (N_STATE + N_CONTROL) * (k + 1)] for k in range(n)]

    p_value = ca.diag(qd_nodes[:, n])
    if terminal_hessian is not None:
        p_value = p_value + terminal_hessian
    p_lin = q_nodes[:, n]
    values: list[tuple[ca.MX, ca.MX]] = [(p_value, p_lin)]  # V_N, then V_N-1 .. V_0
    policies: list[tuple[ca.MX, ca.MX]] = []
    for k in reversed(range(n)):
        p_value, p_lin, gain, feedforward = backward(
            p_value, p_lin, jac[k], defects[:, k], qd_nodes[:, k], rd_stages[:, k], q_nodes[:, k], r_stages[:, k]
        )
        values.append((p_value, p_lin))
        policies.append((gain, feedforward))
    values.reverse()  # values[k] = (P_k, p_k)
    policies.reverse()

    dx = -g_init
    dx_list, w_list, costates = [dx], [], []
    for k in range(n):
        gain, feedforward = policies[k]
        w = ca.mtimes(gain, dx) + feedforward
        dx = ca.mtimes(jac[k], ca.vertcat(dx, w)) + defects[:, k]
        w_list.append(w)
        dx_list.append(dx)
        costates.append(ca.mtimes(values[k + 1][0], dx) + values[k + 1][1])
    lam_initial = -(ca.mtimes(values[0][0], dx_list[0]) + values[0][1])
    dz = ca.vertcat(*dx_list, *w_list)
    lam_g = ca.vertcat(lam_initial, *costates, ca.MX.zeros(layout.n_bound_rows))
    return ca.Function("nmpc_riccati_step", [z, p], [z + dz, lam_g], ["x", "p"], ["x_plus", "lam_g"])
