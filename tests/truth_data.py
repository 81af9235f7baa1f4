"""Truth-FMU samples for the identification tests (one definition for the SINDy, RSINDy and supervisor tests)."""

from __future__ import annotations

import numpy as np

# J2-only gravity and exponential drag: the thesis's force model, on a 1,000 kg, 10 m^2, Cd 2.2 spacecraft.
BASE_PARAMETERS = dict(
    mass0=1000.0, drag_coefficient=2.2, drag_area=10.0,
    gravity_degree=2, gravity_order=0, enable_drag=True, enable_srp=False, enable_third_body=False,
    density_model=1,
)  # fmt: skip


def propagate(fmu_path, r0, v0, n_samples, step, **overrides):
    """Truth samples (t-ordered) from the FMU: dict of (N, 3) arrays r, v, a_natural, a_drag."""
    from cosim.world.plant import FmuPlant

    parameters = dict(BASE_PARAMETERS, r0=list(r0), v0=list(v0))
    parameters.update(overrides)
    with FmuPlant(fmu_path, parameters=parameters) as plant:
        out = plant.propagate(n_samples - 1, step)  # the initial point is the first sample
    return {key: np.asarray(out[key], dtype=float) for key in ("r", "v", "a_natural", "a_drag")}
