"""Fixed-interval smoothing of the navigation filter's record: the Rauch-Tung-Striebel smoother.

A forward filter estimates each epoch from the fixes up to it. Its empirical acceleration follows what the
force model misses with a lag, and with a two-body prior (where the empirical state must carry J2, 1.4e-2
m/s^2 at 250 km, varying twice an orbit) what it hands identification has errors of 4e-4 m/s^2 RMS along
track. A batch identification, such as commissioning, has every fix of its window at once, so it can use
the estimate of each epoch given *all* of them. For the linearised model of the filter (its STMs Phi_k and
the covariances it computed) that is (Rauch, Tung & Striebel, AIAA J. 3, 1965; Simon, *Optimal State
Estimation*, 2006, sec. 9.4.2):

    C_k   = P_k|k Phi_k+1^T P_k+1|k^-1
    x_k|n = x_k|k + C_k (x_k+1|n - x_k+1|k)
    P_k|n = P_k|k + C_k (P_k+1|n - P_k+1|k) C_k^T

backwards from the last epoch of each linked stretch of the record (:class:`FilterHistory`). The smoothed
natural acceleration is the filter's own a_natural = a_model(x, t_k) + C(x) w at x_k|n and the epoch t_k
(a rotating body's model depends on it), with its covariance through the same Jacobian.

Measured (``python -m benchmarks.identification_accuracy``, 12 h at 250 km, 51.6 deg, sigma_r = 1 m, two-body
prior): the mean along-track error of the acceleration estimates falls from 5.8e-6 to 2.2e-7 m/s^2 and
its RMS from 3.8e-4 to 1.4e-4 m/s^2; identification then finds drag, within 0.3 % of theory, where the
filtered estimates lost it (docs/navigation.md).

Only batch identification can use this: online (RSINDy, the supervisor) an estimate must not wait for
later fixes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.navigation.filter import NavigationFilter
from controllers.navigation.history import FilterHistory

__all__ = ["SmoothedEstimates", "rts_smooth"]


@dataclass(frozen=True)
class SmoothedEstimates:
    """The smoothed estimate of every recorded epoch (SI, ECI; NaN where the filter had no estimate).

    Attributes:
        t: epochs (m,) [s].
        x: [r, v] (m, 6) [m, m/s].
        covariance: of x (m, 6, 6).
        a_natural: natural acceleration a_model(x) + C w (m, 3) [m/s^2].
        p_a: its covariance (m, 3, 3) [m^2/s^4].
        state: the whole filter state (m, n) (empirical acceleration in the DMC frame).
        segments: number of linked stretches smoothed independently.
    """

    t: np.ndarray
    x: np.ndarray
    covariance: np.ndarray
    a_natural: np.ndarray
    p_a: np.ndarray
    state: np.ndarray
    segments: int


def rts_smooth(
    navigation: NavigationFilter, history: FilterHistory | None = None, *, covariance: bool = True
) -> SmoothedEstimates:
    """Smooth the record of ``navigation`` (started with :meth:`NavigationFilter.record_history`).

    ``covariance=False`` skips the covariance recursion when only the smoothed states and accelerations are
    needed, as in batch identification; ``covariance`` and ``p_a`` are then NaN.

    Raises:
        ValueError: nothing was recorded.
    """
    history = navigation.history if history is None else history
    if history is None or len(history) == 0:
        raise ValueError("no filter history to smooth: call NavigationFilter.record_history() before the steps")
    m, n = len(history), history.n_states
    x_f, p_f = np.array(history.x), np.array(history.p)
    x_p, p_p, phi = np.array(history.x_prior), np.array(history.p_prior), np.array(history.transition)
    linked, valid = np.array(history.linked), np.array(history.valid)

    # Gains of every linked pair at once: C_k^T = P_k+1|k^-1 (Phi_k+1 P_k|k), P symmetric.
    pairs = np.flatnonzero(linked[1:]) + 1  # epochs k+1 that follow from k
    gains = np.full((m, n, n), np.nan)
    if pairs.size:
        gains[pairs - 1] = np.swapaxes(np.linalg.solve(p_p[pairs], phi[pairs] @ p_f[pairs - 1]), 1, 2)

    x_s = x_f.copy()
    p_s = p_f.copy() if covariance else np.zeros_like(p_f)
    for k in range(m - 2, -1, -1):
        if linked[k + 1]:
            c = gains[k]
            x_s[k] = x_f[k] + c @ (x_s[k + 1] - x_p[k + 1])
            if covariance:
                p_s[k] = p_f[k] + c @ (p_s[k + 1] - p_p[k + 1]) @ c.T
    if covariance:
        p_s = 0.5 * (p_s + np.swapaxes(p_s, 1, 2))

    a_natural, p_a = np.full((m, 3), np.nan), np.full((m, 3, 3), np.nan)
    for j in np.flatnonzero(valid).tolist():
        model = history.models[history.model_index[j]]
        a_natural[j], _, p_a[j] = navigation.natural_at(x_s[j], p_s[j], model, history.t[j])
    scale = navigation.state_scale
    state = x_s * scale
    if covariance:
        full_covariance = p_s * np.outer(scale, scale)
    else:
        full_covariance = np.full_like(p_s, np.nan)
        p_a.fill(np.nan)
    segments = int(np.sum(valid & ~linked))
    return SmoothedEstimates(
        np.array(history.t), state[:, :6], full_covariance[:, :6, :6], a_natural, p_a, state, segments
    )
