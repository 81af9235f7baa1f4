"""Feasibility before flight: a run that no controller within the thrust bound can fly is refused.

Two physical necessary conditions, checked with the scenario's own numbers before anything flies (a run is
refused with exit 2, a campaign draw recorded as ``infeasible``; neither is flown):

* **thrust against drag**: the thrust bound must exceed the largest drag along the reference (the exponential
  density at each node's altitude, the space weather's peak scale, the air co-rotating with the Earth);
* **the transfer against its time budget**: in Hill's frame the drift's centre x_c = 4x + 2y'/n changes only by
  along-track forces, dx_c/dt = 2 (u_T + d_T) / n, and the cross-track amplitude A_z = sqrt(z^2 + (z'/n)^2) at
  most by |u_N| / n. Arriving within T (x_c = A_z = 0) takes int u_T = D_T - n x_c / 2, with D_T the drag
  impulse over T (the drag lowers an orbit that is too high for free), and int |u_N| >= n A_z; so

      sqrt((D_T - n x_c / 2)^2 + (n A_z)^2) <= int |u| <= u_max T,

  with T the approach's time budget (``orbit.approach_h``, or ``guidance.max_approach_h`` for "auto"). Without
  drag this is the impulsive minimum of :func:`cosim.master.bound.impulsive_minimum`.

Both are necessary, not sufficient: a run that passes may still need longer than its budget at the thrust
margin its guidance keeps (the guidance then says so and stretches its transfer).

A run whose commissioning cannot produce a data set to identify from is refused as well, during that phase
(:class:`CommissioningError`, raised by :func:`cosim.master.loop.commission`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.config import Scenario

__all__ = ["InfeasibleRunError", "Feasibility", "check_feasibility", "assess", "CommissioningError"]


class InfeasibleRunError(ValueError):
    """A run that no controller within the thrust bound can fly; ``reason`` says why, with the numbers."""

    def __init__(self, source: str, reason: str, numbers: dict[str, float]):
        self.source, self.reason, self.numbers = source, reason, dict(numbers)
        super().__init__(f"infeasible run {source}: {reason}")


class CommissioningError(RuntimeError):
    """Commissioning could not produce a data set to identify from (what went wrong, and the keys to look at)."""


@dataclass(frozen=True)
class Feasibility:
    """The checks' numbers (SI) and the first failed check's reason ("" when feasible)."""

    reason: str
    numbers: dict[str, float]

    @property
    def feasible(self) -> bool:
        return not self.reason


def assess(sc: Scenario, reference_states: np.ndarray) -> Feasibility:
    """The two checks of the module docstring for ``sc`` along its reference (nodes (n, 6) [m, m/s], inertial)."""
    if sc.plant.body != "earth" or sc.reference.kind != "natural":
        return Feasibility("", {})
    from controllers.kernel.frames import rtn_basis
    from controllers.kernel.relative_motion import orbital_rate
    from controllers.kernel.units import EARTH
    from cosim.world.atmosphere import exponential_density

    u_max = sc.max_thrust_acceleration
    states = np.asarray(reference_states, dtype=float)
    numbers: dict[str, float] = {"max_thrust_acceleration_m_s2": u_max}
    drag = np.zeros(len(states))
    if sc.plant.enable_drag:
        r, v = states[:, :3], states[:, 3:]
        altitude_km = (np.linalg.norm(r, axis=1) - EARTH.equatorial_radius) / 1e3
        air = v - np.cross(np.array([0.0, 0.0, EARTH.rotation_rate]), r)
        rho = np.array([exponential_density(float(h)) for h in np.clip(altitude_km, 0.0, None)])
        step = sc.control.interval_s
        scale = np.array([sc.density_scale_at(k * step) for k in range(len(states))])
        drag = 0.5 * rho * scale * sc.spacecraft.ballistic_coefficient * np.linalg.norm(air, axis=1) ** 2
        k_max = int(np.argmax(drag))
        numbers.update(max_drag_m_s2=float(drag[k_max]), max_drag_time_h=k_max * step / 3600.0)
        if u_max <= drag[k_max]:
            return Feasibility(
                f"the thrust bound {u_max:.3g} m/s^2 (spacecraft.max_thrust_n = {sc.spacecraft.max_thrust_n:g} N on "
                f"{sc.spacecraft.mass_kg:g} kg) cannot cancel the largest drag along the reference, "
                f"{drag[k_max]:.3g} m/s^2 at {k_max * step / 3600.0:.2f} h (Vallado's exponential density, the "
                "space weather's scale, the co-rotating air)",
                numbers,
            )
    if not sc.guidance.plan_transfer:
        return Feasibility("", numbers)
    budget = sc.approach_budget_s
    n = float(orbital_rate(states[:1])[0])
    x, _, z = sc.orbit.initial_offset_rtn_m
    _, vy, vz = sc.orbit.initial_velocity_offset_rtn_m_s
    count = min(len(states), max(1, round(budget / sc.control.interval_s)))
    # The drag's along-track impulse over the budget (it acts against the velocity: d_T < 0).
    along = np.einsum("ki,ki->k", rtn_basis(states[:count, :3], states[:count, 3:])[:, 1, :], states[:count, 3:])
    speed = np.linalg.norm(states[:count, 3:], axis=1)
    impulse = float(np.sum(drag[:count] * along / speed)) * budget / count
    centre = 4.0 * x + 2.0 * vy / n
    in_plane = impulse - n * centre / 2.0
    cross = n * math.hypot(z, vz / n)
    needed = math.hypot(in_plane, cross)
    available = u_max * budget
    numbers.update(
        transfer_minimum_delta_v_m_s=needed,
        thrust_times_budget_m_s=available,
        approach_budget_h=budget / 3600.0,
        drag_impulse_over_budget_m_s=impulse,
    )
    if needed > available:
        key = "guidance.max_approach_h" if sc.approach_deadline_s is None else "orbit.approach_h"
        return Feasibility(
            f"the transfer from the offset {list(sc.orbit.initial_offset_rtn_m)} m needs at least {needed:.3g} m/s "
            f"(in-plane {abs(in_plane):.3g} m/s with the drag's {impulse:.3g} m/s over the budget, cross-track "
            f"{cross:.3g} m/s), more than the thrust bound gives in the {budget / 3600.0:g} h budget ({key}): "
            f"{u_max:.3g} m/s^2 x {budget:.0f} s = {available:.3g} m/s",
            numbers,
        )
    return Feasibility("", numbers)


def check_feasibility(sc: Scenario, reference_states: np.ndarray) -> Feasibility:
    """:func:`assess`, raising :class:`InfeasibleRunError` for an infeasible run."""
    result = assess(sc, reference_states)
    if not result.feasible:
        raise InfeasibleRunError(sc.source, result.reason, result.numbers)
    return result
