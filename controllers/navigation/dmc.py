"""Dynamic model compensation (DMC): the discrete process noise of the empirical acceleration, and the fixed
navigation force model.

Per axis, r' = v, v' = w (+ b), w' = -w / tau + eta (tau = inf: a random walk), b' = eta_b, with white noises
of PSD q and q_b (Tapley, Schutz & Born, *Statistical Orbit Determination*, sec. 4.9). Van Loan's method
(1978) gives the discrete noise of that linear system over a step exactly; the gravity gradient's share over
a fix interval is neglected, as usual for DMC.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg

from controllers.kernel.library import CandidateLibrary, SindyModel, default_library
from controllers.kernel.units import EARTH, PlanetConstants
from controllers.navigation.config import NavigationConfig, n_states

__all__ = [
    "two_body_j2_model",
    "dmc_process_noise",
    "dmc_bias_process_noise",
    "discrete_process_noise",
    "ScaledProcessNoise",
]


def two_body_j2_model(
    library: CandidateLibrary | None = None, body: PlanetConstants = EARTH, include_j2: bool = True
) -> SindyModel:
    """The fixed navigation force model: central gravity and J2 with their theoretical coefficients.

    Args:
        library: the library to express it in (default: the default library with a 250 km drag reference,
            which does not matter here because drag is inactive).
        body: planet constants for the theoretical coefficients.
        include_j2: False gives the two-body model, for a plant whose field is a point mass.
    """
    lib = library or default_library(reference_radius=body.equatorial_radius + 250e3, scale_height=45.546e3, body=body)
    theory = lib.theoretical_coefficients(body)
    names = ("gravity", "j2") if include_j2 else ("gravity",)
    values = {name: float(theory.reshape(lib.n_terms, -1)[lib.index(name)][0]) for name in names}
    return SindyModel.from_terms(lib, values, theory=theory, label="two-body + J2" if include_j2 else "two-body")


@lru_cache(maxsize=64)
def _dmc_process_noise_cached(dt: float, time_constant: float, psd: float) -> np.ndarray:
    beta = 1.0 / time_constant
    a = np.zeros((3, 3))
    a[0, 1] = a[1, 2] = 1.0
    a[2, 2] = -beta
    g = np.array([[0.0], [0.0], [1.0]])
    # Van Loan (1978): expm([[-A, G q G^T], [0, A^T]] dt) = [[., Phi^-1 Q], [0, Phi^T]].
    m = np.zeros((6, 6))
    m[:3, :3] = -a
    m[:3, 3:] = psd * (g @ g.T)
    m[3:, 3:] = a.T
    e = scipy.linalg.expm(m * dt)
    phi = e[3:, 3:].T
    q = phi @ e[:3, 3:]
    q = 0.5 * (q + q.T)
    q.setflags(write=False)
    return q


def dmc_process_noise(dt: float, time_constant: float, psd: float) -> np.ndarray:
    """Discrete process noise of one axis' [r, v, w] over ``dt`` from the continuous DMC model (3, 3), SI.

    Exact for r' = v, v' = w, w' = -w/tau + eta with E[eta eta] = psd * delta (Van Loan's method); the
    gravity gradient's contribution over a fix interval is neglected, as usual for DMC.

    Args:
        dt: interval [s].
        time_constant: Gauss-Markov decay time tau [s].
        psd: q [m^2/s^5].
    """
    return _dmc_process_noise_cached(float(dt), float(time_constant), float(psd))


@lru_cache(maxsize=64)
def _dmc_bias_process_noise_cached(dt: float, time_constant: float, psd: float, bias_psd: float) -> np.ndarray:
    beta = 1.0 / time_constant
    a = np.zeros((4, 4))  # [r, v, w, b]: r' = v, v' = w + b, w' = -beta w + eta, b' = eta_b
    a[0, 1] = a[1, 2] = a[1, 3] = 1.0
    a[2, 2] = -beta
    noise = np.diag([0.0, 0.0, psd, bias_psd])
    m = np.zeros((8, 8))
    m[:4, :4] = -a
    m[:4, 4:] = noise
    m[4:, 4:] = a.T
    e = scipy.linalg.expm(m * dt)
    q = e[4:, 4:].T @ e[:4, 4:]
    q = 0.5 * (q + q.T)
    q.setflags(write=False)
    return q


def dmc_bias_process_noise(dt: float, time_constant: float, psd: float, bias_psd: float) -> np.ndarray:
    """Discrete process noise of one axis' [r, v, w, b] over ``dt`` (4, 4), SI: the DMC model of
    :func:`dmc_process_noise` with a random-walk bias added to the acceleration, v' = w + b, b' = eta_b,
    E[eta_b eta_b] = bias_psd * delta, independent of eta (Van Loan's method).

    Args:
        dt: interval [s].
        time_constant: Gauss-Markov decay time tau [s].
        psd: q of the Gauss-Markov part [m^2/s^5].
        bias_psd: q_b of the bias [m^2/s^5].
    """
    return _dmc_bias_process_noise_cached(float(dt), float(time_constant), float(psd), float(bias_psd))


def discrete_process_noise(config: NavigationConfig, h: float) -> np.ndarray:
    """Q of the whole filter state over one RK4 step of ``h`` [s] (n, n), SI: the per-axis DMC block placed on
    the x, y, z triples of [r, v, w(, b)] (the filter's prediction turns it into the empirical acceleration's
    frame), and the periodic coefficients' random walks."""
    tau, psd = config.gauss_markov_time_constant, config.process_noise_psd
    if config.has_bias:
        q_axis = dmc_bias_process_noise(h, tau, psd, config.bias_process_noise_psd)
    else:
        q_axis = dmc_process_noise(h, tau, psd)
    q = np.zeros((config.n_states, config.n_states))
    n_base = n_states(config.empirical_model)
    for axis in range(3):
        idx = list(range(axis, n_base, 3))  # [r, v, w(, b)] of this axis
        q[np.ix_(idx, idx)] = q_axis
    # The periodic coefficients' random walks: q_p h on their diagonal. Their share of r and v over a step
    # (the cross terms, of order q_p h^2) is left out: q_p is the coefficients' drift, far below the DMC's q.
    periodic = config.periodic_slice
    q[periodic, periodic] = np.eye(periodic.stop - periodic.start) * config.periodic_process_noise_psd * h
    return q


class ScaledProcessNoise:
    """:func:`discrete_process_noise` in the filter's scaled units (Q / (scale scale^T)), cached per step
    length, read-only (a filter steps with a handful of lengths).

    Args:
        config: the tuning it follows (:meth:`retune` when sigma_m changes).
        scale: the SI value of one internal unit of each state component.
    """

    def __init__(self, config: NavigationConfig, scale: np.ndarray) -> None:
        self.config = config
        self._q_scale = np.outer(1.0 / scale, 1.0 / scale)
        self._cache: dict[float, np.ndarray] = {}

    def retune(self, config: NavigationConfig) -> None:
        """Follow ``config`` from the next step on."""
        self.config = config
        self._cache.clear()

    def __call__(self, h: float) -> np.ndarray:
        q = self._cache.get(h)
        if q is None:
            if len(self._cache) > 64:
                self._cache.clear()
            q = self._cache[h] = discrete_process_noise(self.config, h) * self._q_scale
            q.setflags(write=False)
        return q
