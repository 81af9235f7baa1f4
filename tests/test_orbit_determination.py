"""Identification from the fixes: the arc orbit determination, its recursion, and its supervisor.

The truth is the FMU (an independent integrator, the thesis's J2 + exponential drag), observed by GNSS-like
fixes with white noise; the checks hold the estimates against the theory (J2) and against the truth's own
drag projected onto the library's drag field over the same samples.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from controllers.identification.arc_supervisor import ArcSupervisor, ArcSupervisorConfig
from controllers.identification.orbit_determination import OdConfig, RecursiveOrbitSindy
from controllers.identification.sindy import TermProjection
from controllers.kernel.library import SindyModel, default_library
from controllers.kernel.units import EARTH
from tests.truth_data import propagate

R_250 = EARTH.equatorial_radius + 250e3
H_250 = 45.546e3
STEP = 10.0
SIGMA_R, SIGMA_V = 1.0, 0.01  # m, m/s: the default receiver
PRIOR_SIGMA = {"gravity": 1e-2, "j2": 1e-2, "drag": 1e-4, "j3": 1e-4, "dummy": 5e-6}
N_FIXES = 720  # 2 h, four 30-minute arcs


@pytest.fixture(scope="module")
def library():
    return default_library(R_250, H_250)


def _truth(fmu, inclination_deg: float, n: int = N_FIXES + 1, **overrides) -> dict:
    v = math.sqrt(EARTH.mu / R_250)
    inc = math.radians(inclination_deg)
    return propagate(fmu, [R_250, 0.0, 0.0], [0.0, v * math.cos(inc), v * math.sin(inc)], n, STEP, **overrides)


@pytest.fixture(scope="module")
def inclined(truth_fmu3):
    return _truth(truth_fmu3, 51.6)


def _fixes(truth: dict, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.hstack([truth["r"], truth["v"]])
    sigma = np.array([SIGMA_R] * 3 + [SIGMA_V] * 3)
    return x + sigma * rng.standard_normal(x.shape), np.broadcast_to(sigma, x.shape)


def _fly(od: RecursiveOrbitSindy, truth: dict, seed: int = 3, supervisor=None, deployed=None):
    """Feed every fix (the first with the true state as the arc's starting guess); solve each complete arc."""
    z, sigma = _fixes(truth, seed)
    x_true = np.hstack([truth["r"], truth["v"]])
    decisions = []
    for k in range(len(z)):
        od.record(k * STEP, z[k], sigma[k], np.zeros(3), x_true[k] + np.array([5.0] * 3 + [0.05] * 3))
        if od.arc_complete:
            solution = od.solve()
            if supervisor is not None:
                decision = supervisor.step(solution, deployed)
                decisions.append(decision)
                if decision.new_model is not None:
                    deployed = decision.new_model
    return decisions, deployed


def _drag_projection(library, truth: dict) -> float:
    states = np.hstack([truth["r"], truth["v"]])
    return TermProjection.of(library, "drag", states, truth["a_drag"]).coefficient


@pytest.mark.parametrize("prior", ["two-body", "J2 x 0.9"])
def test_the_coefficients_come_from_the_fixes_whatever_the_prior(library, inclined, prior):
    """From a two-body prior (no J2, no drag) or one whose J2 is 10 % low, two hours of fixes give J2 and drag:
    what the prior said does not come back. J2 to 0.05 % of theory (a 10 % error shows as ~100 m along the
    arc); drag within 5 % of the truth's projection (its formal error after four arcs is ~1 %)."""
    theory = library.theoretical_coefficients()
    j2 = theory[library.index("j2")]
    values = {"gravity": -1.0} if prior == "two-body" else {"gravity": -1.0, "j2": 0.9 * j2}
    od = RecursiveOrbitSindy(SindyModel.from_terms(library, values), PRIOR_SIGMA, STEP)
    _fly(od, inclined)
    c = od.coefficients
    assert len(od.solutions) == 4 and all(s.converged for s in od.solutions)
    assert c[library.index("j2")] == pytest.approx(j2, rel=5e-4)
    assert c[library.index("drag")] == pytest.approx(_drag_projection(library, inclined), rel=0.05)
    # the residuals are the receiver's noise: the model explains the motion
    position_rms, velocity_rms = od.solutions[-1].residual_rms
    assert 0.8 * SIGMA_R < position_rms < 1.2 * SIGMA_R and 0.8 * SIGMA_V < velocity_rms < 1.2 * SIGMA_V
    # the sparse candidate: the terms the fixes say are there, and not J3 or the constant field
    active = {t.name for t, on in zip(library.terms, od.candidate(keep=("gravity",)).active, strict=True) if on}
    assert active == {"gravity", "j2", "drag"}
    assert od.information_share()["j2"] > 0.99 and od.information_share()["drag"] > 0.99


def test_stabilised_forgetting_never_winds_up(library, truth_fmu3):
    """With a memory of three arcs, the per-sample RLS inflated its covariance without bound wherever the data
    stopped informing it (it needed a cap). Here the covariance relaxes to the prior's and never beyond: the
    normalised trace never exceeds the number of coefficients, through informative arcs and then through
    arcs whose fixes say nothing (a receiver reporting sigmas of 1e9 m)."""
    truth = _truth(truth_fmu3, 0.0, n=36 * 180 + 1)
    model0 = SindyModel.from_terms(library, {"gravity": -1.0})
    od = RecursiveOrbitSindy(model0, PRIOR_SIGMA, STEP, OdConfig(forgetting_factor=1.0 - 1.0 / 540.0))
    traces, largest = [], []
    z, sigma = _fixes(truth, 5)
    x_true = np.hstack([truth["r"], truth["v"]])
    for k in range(len(z)):
        blind = k > 6 * 180  # after six informative arcs the fixes carry no information
        od.record(k * STEP, z[k], sigma[k] * (1e9 if blind else 1.0), np.zeros(3), x_true[k])
        if od.arc_complete:
            od.solve()
            traces.append(od.normalized_covariance_trace)
            largest.append(float(np.linalg.eigvalsh(od.normalized_covariance).max()))
    n = len(PRIOR_SIGMA)
    assert len(traces) == 36 and max(traces) <= n + 1e-9 and max(largest) <= 1.0 + 1e-9
    assert traces[5] < 1e-3  # informed: the six arcs determined every coefficient well below the prior
    # blind, the covariance relaxes toward the prior's (information decays as lambda^k), never beyond it
    blind = traces[6:]
    assert all(b >= a for a, b in itertools.pairwise(blind)) and blind[-1] > 100 * traces[5]


def test_a_change_of_the_drag_is_detected_and_followed_within_one_arc(library, truth_fmu3):
    """The density doubles between the second and third arcs (a storm): the third arc's move of the drag
    coefficient is far beyond what an unchanged force allows, the drag is reopened, and the third arc's own
    fixes give the doubled value; the quiet arcs before raise no alarm."""
    quiet = _truth(truth_fmu3, 51.6, n=361)
    x_mid = [*quiet["r"][-1], *quiet["v"][-1]]
    storm = propagate(truth_fmu3, x_mid[:3], x_mid[3:], 361, STEP, drag_area=20.0)  # Cd A / m doubled
    truth = {key: np.vstack([quiet[key], storm[key][1:]]) for key in ("r", "v", "a_natural", "a_drag")}
    model0 = SindyModel.from_terms(library, {"gravity": -1.0, "j2": library.theoretical_coefficients()[1]})
    od = RecursiveOrbitSindy(model0, PRIOR_SIGMA, STEP, OdConfig(change_terms=("drag",)))
    _fly(od, truth)
    detected = [s.change_detected for s in od.solutions]
    assert detected == [False, False, True, False]
    storm_only = {key: storm[key][1:] for key in ("r", "v", "a_drag")}
    assert od.coefficients[library.index("drag")] == pytest.approx(_drag_projection(library, storm_only), rel=0.05)


def test_the_supervisor_replaces_a_wrong_model_after_its_patience_and_keeps_a_right_one(library, inclined):
    theory = library.theoretical_coefficients()
    drag = _drag_projection(library, inclined)
    right = SindyModel.from_terms(library, {"gravity": -1.0, "j2": theory[1], "drag": drag})
    config = ArcSupervisorConfig(patience=1800.0, assessed_terms=("drag", "dummy"))
    od = RecursiveOrbitSindy(right, PRIOR_SIGMA, STEP)
    decisions, _ = _fly(od, inclined, supervisor=ArcSupervisor(config, od), deployed=right)
    assert not any(d.new_model is not None for d in decisions)  # the fixes do not reject it
    no_drag = SindyModel.from_terms(library, {"gravity": -1.0, "j2": theory[1]})
    od = RecursiveOrbitSindy(no_drag, PRIOR_SIGMA, STEP)
    decisions, deployed = _fly(od, inclined, supervisor=ArcSupervisor(config, od), deployed=no_drag)
    accepted = [d.time_s for d in decisions if d.new_model is not None]
    pending = [d.time_s for d in decisions if any(e.kind == "replacement_pending" for e in d.events)]
    # pending once the candidate is stable, accepted one arc (the patience, 30 min) later, then never again
    assert len(accepted) == 1 and pending[0] >= 3600.0 and accepted[0] == pending[0] + 1800.0
    assert deployed.coefficient("drag") == pytest.approx(drag, rel=0.05)
    # A deployed model without drag has no size to take a share of: the message says so, not "3.6e294 %".
    (event,) = [e for d in decisions for e in d.events if e.kind == "replacement_pending"]
    assert "the deployed model has none of the assessed terms" in event.message and "%" not in event.message
    assert event.data["relative_gap"] is None and event.data["prediction_gap"] > 0.0
