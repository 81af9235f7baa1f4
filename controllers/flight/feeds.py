"""Known accelerations the flight software feeds its navigation filter beside the thrust.

The filter's force model is a library model (two-body + J2, or the deployed identified model); what it is
*told* on top of that is a known acceleration, added to the thrust in its prediction:

* :func:`reference_field_residual`: what the force model misses of the gravity field along a natural
  reference. A natural reference presupposes a known field (it is propagated in it); within kilometres of the
  reference that residual changes by less than 1e-6 m/s^2, so it is known, and feeding it keeps the degree-8
  field and the Sun and Moon (vleo-sso, up to 1e-4 m/s^2) out of the filter's empirical accelerations. It is
  natural acceleration, but not one the library can represent, so identification never sees it.
* :class:`FieldEstimation`: the in-flight estimate of a small body's field beyond the deployed model
  (:mod:`controllers.identification.field_estimation`), solved at intervals over the station's own fixes and
  fed along the reference once its formal error (with the Kaula omission) is below the filter's sigma_m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from controllers.identification.field_estimation import FieldEstimator, FieldSolution
from controllers.kernel.harmonics import FieldConstants, kaula_omission_sigma
from controllers.kernel.library import SindyModel
from controllers.kernel.reference import ReferenceTrajectory, interpolate_nodes

__all__ = ["KnownAcceleration", "reference_field_residual", "FieldEstimation"]

KnownAcceleration = Callable[[float], np.ndarray]


def reference_field_residual(reference: ReferenceTrajectory, model: SindyModel) -> KnownAcceleration | None:
    """a(t) [m/s^2]: the reference's gravitational acceleration minus the gravitational part of ``model``'s
    prediction at its nodes, interpolated in time; None for a reference that carries no acceleration."""
    if reference.acceleration is None:
        return None
    lib = model.library
    non_gravitational = np.array([not t.gravitational for t in lib.terms])
    if np.any(model.active & non_gravitational):  # the reference is drag-free: subtract the field's part only
        model = model.with_coefficients(model.coefficients, active=model.active & ~non_gravitational)
    residual = reference.acceleration - model.predict_si(reference.states, reference.times)
    step = reference.step_s
    return lambda t: interpolate_nodes(residual, step, t)


@dataclass
class FieldEstimation:
    """The in-flight field estimate of one mode (``navigation.field_estimation_degree``, adaptive mode only):
    the flight-side batch (:class:`~controllers.identification.field_estimation.FieldEstimator`) and when it
    runs; its product, the field correction along the reference, goes to the filter as a known acceleration.

    Attributes:
        estimator: the batch, fed every fix of the operations and the thrust.
        frame: the expansion's GM, radius and rotation from the deployed model (the body's seam).
        interval_s, next_solve_s: the re-solve interval and the next solve's time [s].
        scenario_sigma: the filter's sigma_m before any estimate (``navigation.unmodelled_acceleration_sigma``).
        shrink_sigma: set sigma_m from the estimate's formal error and omission (``field_estimation_sigma``).
        blend: how the correction is fed (``field_estimation_blend``, see :meth:`solve`).
        product: the correction at the reference nodes (M, 3) [m/s^2]; None before the first informative solve.
    """

    estimator: FieldEstimator
    frame: Callable[[SindyModel], FieldConstants]
    interval_s: float
    next_solve_s: float
    scenario_sigma: float
    shrink_sigma: bool
    blend: Literal["gate", "wiener"] = "gate"
    product: np.ndarray | None = None

    def due(self, t: float) -> bool:
        return self.estimator.started and t >= self.next_solve_s - 1e-9

    def solve(self, model: SindyModel, reference: ReferenceTrajectory, t: float) -> tuple[FieldSolution, dict]:
        """Solve over every fix so far; the correction fed at the reference nodes, and the filter's sigma_m.

        The estimate's error at a node is e = sqrt(formal^2 + omission^2): its formal 1-sigma there and the
        Kaula omission beyond its degree (at the mean radius of the next interval). ``blend = "gate"``: the
        correction is fed once the rms of e over the reference's nodes of the next interval is below the
        scenario's sigma_m (the miss the filter is sized for without it), and sigma_m becomes that rms.
        ``blend = "wiener"``: the correction is weighted node by node by w = s^2 / (s^2 + e^2), s the
        scenario's sigma_m (the minimum-variance combination of the estimate with the prior "the model misses
        s"), and sigma_m becomes the rms over the next interval of the posterior s e / sqrt(s^2 + e^2)."""
        self.next_solve_s = t + self.interval_s
        solution = self.estimator.solve(model, self.frame(model))
        times = reference.step_s * np.arange(len(reference.states))
        correction = solution.acceleration(times, reference.states[:, :3])
        formal_nodes = solution.formal_sigma(times, reference.states[:, :3])
        ahead = (times >= t - 1e-9) & (times <= t + self.interval_s + 1e-9)
        if not ahead.any():
            ahead[-1] = True
        formal = float(np.sqrt(np.mean(formal_nodes[ahead] ** 2)))
        distance = float(np.mean(np.linalg.norm(reference.states[ahead, :3], axis=1)))
        omission = kaula_omission_sigma(
            solution.kaula_k, self.estimator.config.degree, solution.gm, solution.radius, distance
        )
        s2 = self.scenario_sigma**2
        error2 = formal_nodes**2 + omission**2
        if self.blend == "wiener":
            weight = s2 / (s2 + error2)
            self.product = correction * weight[:, None]
            used = True
            expected = float(np.sqrt(np.mean((s2 * error2 / (s2 + error2))[ahead])))
        else:
            expected = math.hypot(formal, omission)
            used = expected < self.scenario_sigma
            weight = np.full(len(times), 1.0 if used else 0.0)
            self.product = correction if used else None
        sigma = min(expected, self.scenario_sigma) if used and self.shrink_sigma else self.scenario_sigma
        values = {
            "solve_time_s": solution.solve_time_s,
            "iterations": solution.iterations,
            "converged": solution.converged,
            "n_fixes": solution.n_fixes,
            "n_edited": solution.n_edited,
            "residual_rms_m": solution.residual_rms,
            "formal_sigma_m_s2": formal,
            "omission_sigma_m_s2": omission,
            "sigma_m_s2": sigma,
            "fed": used,
            "kaula_k": solution.kaula_k,
            "constant_acceleration_m_s2": solution.constant_acceleration.tolist(),
            "delta_c": solution.delta_c.tolist(),
            "t_end_s": solution.t_end,
            "gm": solution.gm,
            "radius_m": solution.radius,
            "rotation_angle0": solution.rotation_angle0,
            "rotation_rate": solution.rotation_rate,
            "formal_along_reference_m_s2": formal_nodes,
            "weight_along_reference": weight,
        }
        return solution, values

    def known_acceleration(self, step_s: float) -> KnownAcceleration | None:
        """The correction fed to the filter, a(t) [m/s^2], or None while no solve has been informative."""
        product = self.product
        if product is None:
            return None
        return lambda t: interpolate_nodes(product, step_s, t)
