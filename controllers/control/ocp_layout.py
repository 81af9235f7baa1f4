"""Where each block sits in the NMPC's NLP (:class:`OcpLayout`) and how its variables are scaled
(:class:`OcpScaling`): the data both the problem's construction (:mod:`controllers.control.ocp`) and the
controller that fills its parameter vector (:mod:`controllers.control.nmpc`) read. The vectors' layout is
the one described in :mod:`controllers.control.ocp`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["N_STATE", "N_CONTROL", "OcpLayout", "OcpScaling"]

N_STATE = 6
N_CONTROL = 3


@dataclass(frozen=True)
class OcpLayout:
    """Where each block sits in the decision vector z, the constraint vector g and the parameter p."""

    horizon_steps: int
    n_coefficients: int
    slacks_per_stage: int  # 0 (effort='l2'), 1 (l1 with norm bound), 3 (l1 with box bound)
    bound_rows_per_stage: int  # convex constraint rows per stage
    timed: bool = False  # a time-dependent library: p ends with t0 [s since the library epoch]

    # --- z = [dx_0..dx_N | w_0..w_N-1 | s_0..s_N-1] -------------------------------------------
    @property
    def n_dx(self) -> int:
        return N_STATE * (self.horizon_steps + 1)

    @property
    def n_w(self) -> int:
        return N_CONTROL * self.horizon_steps

    @property
    def n_s(self) -> int:
        return self.slacks_per_stage * self.horizon_steps

    @property
    def n_z(self) -> int:
        return self.n_dx + self.n_w + self.n_s

    def dx(self, z: np.ndarray) -> np.ndarray:
        """Scaled state deviations (N+1, 6) from a decision vector."""
        return np.asarray(z[: self.n_dx]).reshape(self.horizon_steps + 1, N_STATE)

    def w(self, z: np.ndarray) -> np.ndarray:
        """Scaled thrust (N, 3) from a decision vector."""
        return np.asarray(z[self.n_dx : self.n_dx + self.n_w]).reshape(self.horizon_steps, N_CONTROL)

    def s(self, z: np.ndarray) -> np.ndarray:
        """L1 slacks (N, slacks_per_stage)."""
        return np.asarray(z[self.n_dx + self.n_w :]).reshape(self.horizon_steps, self.slacks_per_stage)

    def pack_z(self, dx: np.ndarray, w: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.concatenate([np.ravel(dx), np.ravel(w), np.ravel(s)])

    # --- g = [initial (6) | defects (6N) | bound rows (N * bound_rows_per_stage)] ---------------
    @property
    def n_defects(self) -> int:
        return N_STATE * self.horizon_steps

    @property
    def n_bound_rows(self) -> int:
        return self.bound_rows_per_stage * self.horizon_steps

    @property
    def n_g(self) -> int:
        return N_STATE + self.n_defects + self.n_bound_rows

    # --- p = [x0 (6) | x_ref (6(N+1)) | xi | target dx (6(N+1)) | target w (3N) | disturbance (3N) | P (36)
    #        | effort scale (3N) | t0 (1, time-dependent library only)] ---
    @property
    def n_p(self) -> int:
        n = self.horizon_steps
        fixed = N_STATE + 2 * N_STATE * (n + 1) + self.n_coefficients + 3 * N_CONTROL * n + N_STATE * N_STATE
        return fixed + (1 if self.timed else 0)

    def pack_p(
        self,
        x0_c: np.ndarray,
        reference_c: np.ndarray,
        coefficients: np.ndarray,
        target_dx: np.ndarray | None = None,
        target_w: np.ndarray | None = None,
        effort_scale: float | np.ndarray = 1.0,
        cost_to_go: np.ndarray | None = None,
        disturbance_w: np.ndarray | None = None,
        t0_s: float | None = None,
    ) -> np.ndarray:
        """The parameter vector; ``target_dx`` (N+1, 6) is the scaled deviation to track, ``target_w`` (N, 3)
        the scaled RTN thrust it needs (zeros by default), ``effort_scale`` the multiplier of the effort
        weight, one number or one per stage and RTN axis (N, 3), ``cost_to_go`` the LQR terminal matrix
        P (6, 6) (zeros: no terminal LQR term) and ``disturbance_w`` (N, 3) the scaled RTN acceleration the
        model lacks (zeros by default); ``t0_s`` the time of node 0 [s since the library epoch], required
        with a time-dependent library (``timed``) and refused without one."""
        n_nodes = self.horizon_steps + 1
        target = np.zeros(N_STATE * n_nodes) if target_dx is None else np.ravel(target_dx)
        thrust = np.zeros(N_CONTROL * self.horizon_steps) if target_w is None else np.ravel(target_w)
        dist = np.zeros(N_CONTROL * self.horizon_steps) if disturbance_w is None else np.ravel(disturbance_w)
        p_lqr = np.zeros(N_STATE * N_STATE) if cost_to_go is None else np.ravel(cost_to_go)
        parts = [np.ravel(x0_c), np.ravel(reference_c), np.ravel(coefficients), target, thrust, dist, p_lqr]
        scale = np.broadcast_to(np.asarray(effort_scale, dtype=float), (self.horizon_steps, N_CONTROL))
        if self.timed != (t0_s is not None):
            raise ValueError("t0_s is required with a time-dependent library and refused without one")
        tail = [np.array([float(t0_s)])] if t0_s is not None else []
        return np.concatenate([*parts, np.ravel(scale), *tail])


@dataclass(frozen=True)
class OcpScaling:
    """Scales between canonical quantities and the NLP's decision variables."""

    position: float  # DU per unit of dx (position rows)
    velocity: float  # VU per unit of dx (velocity rows)
    thrust: float  # AU per unit of w (the thrust bound)

    @property
    def state(self) -> np.ndarray:
        """The diagonal of D, shape (6,)."""
        return np.array([self.position] * 3 + [self.velocity] * 3)
