"""The navigation filter's process noise from the flown model's uncertainty.

The filter's empirical acceleration w absorbs what its force model misses; its random walk's size sigma_m must
cover that miss, or the filter cannot follow it (a two-body model missing J2's 1e-2 m/s^2 diverged with the
shipped 5e-7), and should not be larger, or the velocity estimate wanders and the NMPC answers the noise with
thrust. The miss has two parts:

* what no library term represents (the density's deviations from one exponential, higher harmonics): the
  scenario's ``navigation.unmodelled_acceleration_sigma_m_s2``, the floor;
* the flown model's coefficient error. For a model learned from the fixes it is its covariance C; for a
  model that lacks a library term, that term at the size it may have (``model_uncertainty``).

Along the orbit, a coefficient error d xi gives the acceleration error F(x) d xi, F = d a / d xi the library's
fields (SI per canonical coefficient), so its RMS per axis is sqrt(mean_j tr(F_j C F_j^T) / 3) over the
orbit's states (:func:`model_acceleration_sigma`), and sigma_m = sqrt(floor^2 + that^2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from controllers.kernel.library import CandidateLibrary, SindyModel

__all__ = [
    "model_acceleration_sigma",
    "absent_term_covariance",
    "process_noise_sigma",
    "circle_through",
    "sized_for_model",
]


def _rows_si(library: CandidateLibrary, states_si: np.ndarray, times_si: np.ndarray | None) -> np.ndarray:
    """d a / d xi (n, 3, n_coefficients) [m/s^2 per canonical coefficient] at SI states and times."""
    units = library.units
    times = None if times_si is None else units.time_to_canonical(np.asarray(times_si, float))
    fields = library.evaluate(units.state_to_canonical(np.asarray(states_si, float)), times)  # (n, K, 3)
    n, k, _ = fields.shape
    if library.per_axis:
        blocks = np.zeros((n, 3, k, 3))
        for i in range(3):
            blocks[:, i, :, i] = fields[:, :, i]
        rows = blocks.reshape(n, 3, 3 * k)
    else:
        rows = fields.transpose(0, 2, 1)
    return rows * units.acceleration_unit


def model_acceleration_sigma(
    library: CandidateLibrary,
    indices: np.ndarray,
    covariance: np.ndarray,
    states_si: np.ndarray,
    times_si: np.ndarray | None = None,
) -> float:
    """sqrt(mean_j tr(F_j C F_j^T) / 3) [m/s^2]: the RMS per axis, over the states (n, 6) [m, m/s] at the times
    (n,) [s since the library epoch], of the acceleration error of coefficients ``indices`` with covariance C
    (canonical)."""
    idx = np.asarray(indices, dtype=int)
    if idx.size == 0:
        return 0.0
    rows = _rows_si(library, states_si, times_si)[:, :, idx]
    variance = np.einsum("nip,pq,niq->", rows, np.asarray(covariance, float), rows) / (3.0 * rows.shape[0])
    return math.sqrt(max(float(variance), 0.0))


def absent_term_covariance(
    model: SindyModel, model_uncertainty: Mapping[str, float], *, absent_only: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """(indices, covariance) of the library terms ``model`` lacks (or, with ``absent_only=False``, of every term
    named in ``model_uncertainty``), each at its ``model_uncertainty`` 1-sigma."""
    lib = model.library
    per = 3 if lib.per_axis else 1
    idx: list[int] = []
    var: list[float] = []
    for name, sigma in model_uncertainty.items():
        if name not in lib.term_names or not sigma > 0.0:
            continue
        k = lib.index(name)
        if absent_only and model.active[k]:
            continue
        idx.extend(per * k + i for i in range(per))
        var.extend([sigma * sigma] * per)
    return np.asarray(idx, dtype=int), np.diag(np.asarray(var, dtype=float))


def process_noise_sigma(floor: float, model_sigma: float) -> float:
    """sigma_m = sqrt(floor^2 + model_sigma^2) [m/s^2]."""
    return math.hypot(floor, model_sigma)


def circle_through(state: np.ndarray, n: int = 72) -> np.ndarray:
    """n states (n, 6) [m, m/s] on the circle through ``state``'s position in its orbital plane, at its
    radius and circular speed direction: where a planned orbit's RMS is taken before any fix."""
    r = np.asarray(state[:3], float)
    v = np.asarray(state[3:6], float)
    h = np.cross(r, v)
    e_r = r / np.linalg.norm(r)
    e_n = h / np.linalg.norm(h)
    e_t = np.cross(e_n, e_r)
    radius, speed = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    angle = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)[:, None]
    c, s = np.cos(angle), np.sin(angle)
    return np.hstack([radius * (c * e_r + s * e_t), speed * (-s * e_r + c * e_t)])


def sized_for_model(
    navigation,
    model: SindyModel,
    model_uncertainty: Mapping[str, float],
    states_si: np.ndarray,
    *,
    absent_only: bool = True,
):
    """A navigation config whose sigma_m adds what ``model`` may miss along ``states_si`` (its absent terms, or
    with ``absent_only=False`` every uncertain term, at their ``model_uncertainty``), and whose empirical state
    starts at least that uncertain; unchanged when nothing is uncertain."""
    from dataclasses import replace

    indices, covariance = absent_term_covariance(model, model_uncertainty, absent_only=absent_only)
    extra = model_acceleration_sigma(model.library, indices, covariance, states_si)
    if extra <= 0.0:
        return navigation
    sigma = process_noise_sigma(navigation.unmodelled_acceleration_sigma, extra)
    initial = max(navigation.initial_acceleration_sigma or navigation.unmodelled_acceleration_sigma, sigma)
    return replace(navigation, unmodelled_acceleration_sigma=sigma, initial_acceleration_sigma=initial)
