"""Shared, deterministic session fixtures."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def truth_fmu3():
    """Path to the FMI 3.0 truth FMU, built (once, cached by source hash) with fmpy's tooling."""
    from fmu.build import build_fmu

    return build_fmu(fmi_version=3)


@pytest.fixture(scope="session")
def truth_fmu2():
    """Path to the FMI 2.0 build of the same truth model."""
    from fmu.build import build_fmu

    return build_fmu(fmi_version=2)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def smallbody_fmu3():
    """Path to the FMI 3.0 small-body (433 Eros-like) truth FMU, built once (cached by source hash)."""
    from fmu.build import build_fmu

    return build_fmu(fmi_version=3, model="smallbody")


@pytest.fixture(scope="session")
def smallbody_fmu2():
    """Path to the FMI 2.0 build of the small-body truth FMU."""
    from fmu.build import build_fmu

    return build_fmu(fmi_version=2, model="smallbody")


# --- the delta-v lower bound holds in every run the tests make ----------------------------------------------
# cosim.master.bound's bound is physics (the energy identity), so no run may go under it, at any node counted from the
# start or from the arrival (ModeMetrics.delta_v_bound_margin_m_s). Every in-process run passes through
# compute_metrics; each test's runs are checked after it. The bound needs no quadrature (the thrust's work over a
# control step is u . dr, exact), so the tolerance is rounding's (docs/control.md).
BOUND_TOLERANCE_M_S = 1e-9
_RUNS_OF_THIS_TEST: list = []


@pytest.fixture(autouse=True)
def delta_v_never_below_its_bound(monkeypatch):
    import cosim.outputs.metrics
    import cosim.runner

    original = cosim.outputs.metrics.compute_metrics

    def recording(*args, **kwargs):
        metrics = original(*args, **kwargs)
        _RUNS_OF_THIS_TEST.append(metrics)
        return metrics

    monkeypatch.setattr(cosim.outputs.metrics, "compute_metrics", recording)
    monkeypatch.setattr(cosim.runner, "compute_metrics", recording)
    _RUNS_OF_THIS_TEST.clear()
    yield
    below = [
        (m.mode, m.delta_v_bound_margin_m_s)
        for m in _RUNS_OF_THIS_TEST
        if m.delta_v_bound_margin_m_s == m.delta_v_bound_margin_m_s  # NaN: no bound (a synthetic series)
        and m.delta_v_bound_margin_m_s < -BOUND_TOLERANCE_M_S
    ]
    _RUNS_OF_THIS_TEST.clear()
    assert not below, f"delta-v went below its lower bound (mode, smallest margin [m/s]): {below}"
