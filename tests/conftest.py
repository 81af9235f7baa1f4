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
