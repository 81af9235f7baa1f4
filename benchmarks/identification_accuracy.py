"""Identification accuracy against the truth FMU, per navigation prior: is c_J2 learned or given?

Identification regresses on the filter's estimate of the natural acceleration, a_natural = a_prior(x) + C w
(force model + empirical part). Whatever the prior contains comes back out of the regression, so a J2 that
the prior carries is not a measurement of J2. This benchmark measures what identification recovers of c_J2
and c_drag from GNSS fixes alone, for each prior (``navigation.prior``):

* ``two-body``: the filter flies central gravity only; its empirical accelerations absorb J2 (1.4e-2 m/s^2
  at 250 km) and drag, so both are learned from the data (DMC sigma 3e-3 m/s^2, tau 1,300 s);
* ``known-field``: two-body + J2 with the theoretical coefficients (the field declared known); J2 comes
  back from the prior, drag is learned (DMC sigma 2.5e-5 m/s^2, tau 2,700 s, vleo-250km's tuning);
* ``deployed``: the model the ``two-body`` pass identified is deployed as the prior for a second pass over
  the same fixes (DMC as for ``known-field``); J2 is the first pass's (learned), drag the second's.

Truth: the OrbitTruth FMU, gravity + J2 + exponential drag (the thesis's plant), the default study's
spacecraft (Cd A/m = 0.022 m^2/kg), a J2-balanced circular 250 km orbit at 51.6 deg and at 0 deg, 12 h of
fixes every 10 s at sigma_r = 0.1, 1 and 10 m (sigma_v = sigma_r / 100 s); the first 30 min are left out.
Identification is :func:`controllers.identification.selection.select_model` (default selection) on the
library of the default study. Each coefficient is compared with theory and with the orbit-mean least-squares
projection of the truth's own a_natural onto the selected terms, along the true trajectory.

On the equatorial orbit gravity and J2 fields are parallel (r/|r|^3 against (R/r)^2 r/|r|^3 with z = 0): the
data cannot split them. The table then shows c_J2 as ``n/s`` with the condition number of the gravity + J2
columns and the selection's ``indistinguishable`` subsets, and gravity's coefficient absorbs J2
(c_g = -(1 + 1.5 J2 (R/r)^2) for a circle); no split is invented.

Run: ``python -m benchmarks.identification_accuracy [--hours 12]``.

``--pipeline`` instead runs the pipeline as it ships (``cosim.run`` on vleo-250km, adaptive, 24 h by
default, only the keys named per case changed) and prints what its deployed model learned from the fixes:
J2 against theory, drag against the truth's projection along the flown trajectory after the approach, the
report's source column, the navigation's re-initialisations, and the station keeping after the approach.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # thin regressions (see benchmarks.discovery)

import argparse
import math
from dataclasses import dataclass

import numpy as np

from controllers.identification.selection import SelectionResult, select_model
from controllers.kernel.library import CandidateLibrary, SindyModel, SpacecraftProperties, default_library
from controllers.kernel.orbits import circular_state
from controllers.kernel.units import EARTH
from controllers.navigation import NavigationConfig, NavigationFilter, two_body_j2_model
from controllers.navigation.smoother import rts_smooth
from cosim.world.atmosphere import exponential_density, scale_height
from cosim.world.sensor import GnssSensor, SensorConfig

ALTITUDE_KM = 250.0
BALLISTIC_COEFFICIENT = 0.022  # Cd A/m [m^2/kg]: 2.2 x 1 m^2 / 100 kg, the default study's spacecraft
FIX_INTERVAL_S = 10.0
SETTLING_S = 1800.0
NOISE_LEVELS_M = (0.1, 1.0, 10.0)
INCLINATIONS_DEG = (51.6, 0.0)
PRIORS = ("two-body", "known-field", "deployed")
ESTIMATES = ("filtered", "smoothed")  # what identification regresses on (controllers.navigation.smoother)
# DMC tuning per prior (docs/navigation.md's rule: sigma_m the RMS of what the force model misses).
TWO_BODY_DMC = NavigationConfig(unmodelled_acceleration_sigma=3e-3, unmodelled_correlation_time=1300.0)
KNOWN_FIELD_DMC = NavigationConfig(unmodelled_acceleration_sigma=2.5e-5, unmodelled_correlation_time=2700.0)
# Above this condition number of the gravity + J2 columns the split between them is not the data's.
SEPARABLE_CONDITION = 1e3


@dataclass(frozen=True)
class Truth:
    """Truth at the fix epochs: t (N,), x (N, 6), a_natural (N, 3), SI, ECI."""

    t: np.ndarray
    x: np.ndarray
    a_natural: np.ndarray


def library() -> CandidateLibrary:
    """The default study's library (250 km drag reference, Vallado scale height)."""
    return default_library(EARTH.equatorial_radius + ALTITUDE_KM * 1e3, scale_height(ALTITUDE_KM))


def theory(lib: CandidateLibrary) -> dict[str, float]:
    craft = SpacecraftProperties(BALLISTIC_COEFFICIENT, exponential_density(ALTITUDE_KM))
    values = lib.theoretical_coefficients(EARTH, craft)
    return dict(zip(lib.coefficient_names, (float(v) for v in values), strict=True))


def fmu_truth(fmu_path, inclination_deg: float, hours: float = 12.0) -> Truth:
    """Coast the truth FMU (gravity + J2 + drag) from a J2-balanced circular 250 km orbit."""
    from cosim.world.plant import FmuPlant

    x0 = circular_state(ALTITUDE_KM * 1e3, inclination_deg, j2_corrected=True)
    parameters: dict[str, float | list[float] | bool | int] = dict(
        r0=list(x0[:3]), v0=list(x0[3:]), mass0=100.0, drag_coefficient=2.2, drag_area=1.0, gravity_degree=2,
        gravity_order=0, enable_drag=True, enable_srp=False, enable_third_body=False, density_model=1,
    )  # fmt: skip
    with FmuPlant(fmu_path, parameters=parameters) as plant:
        out = plant.propagate(round(hours * 3600.0 / FIX_INTERVAL_S), FIX_INTERVAL_S)
    return Truth(np.asarray(out["time"]), np.hstack([out["r"], out["v"]]), np.asarray(out["a_natural"]))


def prior_model(lib: CandidateLibrary, prior: str, j2_scale: float = 1.0) -> SindyModel:
    """The filter's force model: two-body, or two-body + J2 (the J2 coefficient scaled by ``j2_scale``)."""
    if prior == "two-body":
        return two_body_j2_model(lib, include_j2=False)
    c = theory(lib)
    return SindyModel.from_terms(lib, {"gravity": c["gravity"], "j2": j2_scale * c["j2"]}, label="two-body + J2")


def navigate(
    truth: Truth,
    position_sigma: float,
    model: SindyModel,
    config: NavigationConfig,
    seed: int = 1,
    estimates: str = "filtered",
) -> tuple[np.ndarray, np.ndarray]:
    """Run a fresh filter over GNSS fixes of the truth: settled estimated states (K, 6) and a_natural (K, 3),
    the forward filter's (``estimates="filtered"``) or the RTS-smoothed record's (``"smoothed"``)."""
    sensor = GnssSensor(SensorConfig(position_sigma=position_sigma, velocity_sigma=position_sigma / 100.0), seed=seed)
    nav = NavigationFilter(config, force_model=model)
    if estimates == "smoothed":
        nav.record_history()
    steps = [nav.step(sensor.measure(t, x[:3], x[3:])) for t, x in zip(truth.t, truth.x, strict=True)]
    keep = truth.t >= SETTLING_S
    if estimates == "smoothed":
        smoothed = rts_smooth(nav)
        return smoothed.x[keep], smoothed.a_natural[keep]
    return np.array([e.x for e in steps])[keep], np.array([e.a_natural for e in steps])[keep]


def truth_projection(lib: CandidateLibrary, truth: Truth, terms: tuple[str, ...]) -> dict[str, float]:
    """Least-squares projection of the truth's a_natural onto ``terms`` along the true trajectory (settled)."""
    keep = truth.t >= SETTLING_S
    columns = [lib.index(t) for t in terms]  # shared coefficients: one column per term
    units = lib.units
    theta = lib.regression_matrix(units.state_to_canonical(truth.x[keep]))[:, columns]
    y = units.acceleration_to_canonical(truth.a_natural[keep]).reshape(-1)
    scale = np.linalg.norm(theta, axis=0)
    solution, *_ = np.linalg.lstsq(theta / scale, y, rcond=None)
    return dict(zip(terms, (float(v) for v in solution / scale), strict=True))


def gravity_j2_condition(lib: CandidateLibrary, states: np.ndarray) -> float:
    """Condition number of the column-scaled gravity and J2 columns (1e3+ on an equatorial circle)."""
    theta = lib.regression_matrix(lib.units.state_to_canonical(states))[:, [lib.index("gravity"), lib.index("j2")]]
    return float(np.linalg.cond(theta / np.linalg.norm(theta, axis=0)))


@dataclass(frozen=True)
class Row:
    inclination_deg: float
    sigma_m: float
    prior: str
    estimates: str  # "filtered" or "smoothed"
    selected: tuple[str, ...]
    coefficients: dict[str, float]
    projection: dict[str, float]
    j2_source: str  # "data", "prior" or "n/s"
    drag_source: str
    condition: float  # of gravity + J2 along the estimated trajectory
    indistinguishable: tuple[tuple[str, ...], ...]
    indistinguishable_condition: float


def identify(lib: CandidateLibrary, states: np.ndarray, accel: np.ndarray) -> SelectionResult:
    return select_model(lib, states, accel)


def run_case(
    fmu_path, inclination_deg: float, sigma_m: float, hours: float = 12.0, seed: int = 1, estimates: str = "filtered"
) -> list[Row]:
    """The three priors on one truth trajectory and one noise level."""
    lib = library()
    truth = fmu_truth(fmu_path, inclination_deg, hours)
    rows = []
    first: SelectionResult | None = None
    for prior in PRIORS:
        if prior == "deployed":
            assert first is not None
            model, config = first.model, KNOWN_FIELD_DMC
        else:
            model = prior_model(lib, prior)
            config = TWO_BODY_DMC if prior == "two-body" else KNOWN_FIELD_DMC
        states, accel = navigate(truth, sigma_m, model, config, seed, estimates)
        result = identify(lib, states, accel)
        if prior == "two-body":
            first = result
        selected = result.selected.terms
        coefficients = {t: float(np.ravel(result.model.coefficient(t))[0]) for t in selected}
        condition = gravity_j2_condition(lib, states)
        separable = condition <= SEPARABLE_CONDITION
        if prior == "deployed":  # J2 as the first pass learned it; drag from this pass
            assert first is not None
            if "j2" in first.selected.terms:
                coefficients["j2"] = float(np.ravel(first.model.coefficient("j2"))[0])
        j2_source = "n/s" if not separable else ("prior" if prior == "known-field" else "data")
        rows.append(
            Row(
                inclination_deg, sigma_m, prior, estimates, selected, coefficients,
                truth_projection(lib, truth, selected),
                j2_source, "data", condition, result.indistinguishable, result.indistinguishable_condition_number,
            )
        )  # fmt: skip
    return rows


def _relative(value: float | None, reference: float) -> str:
    if value is None or not math.isfinite(reference) or reference == 0.0:
        return "-"
    return f"{100.0 * (value / reference - 1.0):+.3f} %"


def format_rows(rows: list[Row], lib: CandidateLibrary) -> str:
    c = theory(lib)
    radius = EARTH.equatorial_radius + ALTITUDE_KM * 1e3
    absorbed = -(1.0 + 1.5 * EARTH.j2 * (EARTH.equatorial_radius / radius) ** 2)
    head = (
        f"{'incl.':>5} {'sigma_r':>7} {'prior':<11} {'estimates':<9} {'c_J2 vs th.':>12} {'vs proj.':>10} "
        f"{'J2 from':>8} "
        f"{'c_drag vs th.':>13} {'vs proj.':>10} {'cond(g,J2)':>10}  selected"
    )
    lines = [head, "-" * len(head)]
    notes = []
    for r in rows:
        j2 = r.coefficients.get("j2")
        drag = r.coefficients.get("drag")
        if r.j2_source == "n/s":
            j2_th = j2_pr = "n/s"
        else:
            j2_th = _relative(j2, c["j2"])
            j2_pr = _relative(j2, r.projection.get("j2", math.nan)) if r.prior != "deployed" else "-"
        if r.prior == "deployed" and r.j2_source != "n/s":
            j2_pr = "(pass 1)"
        lines.append(
            f"{r.inclination_deg:5.1f} {r.sigma_m:6.1f}m {r.prior:<11} {r.estimates:<9} {j2_th:>12} {j2_pr:>10} "
            f"{r.j2_source:>8} "
            f"{_relative(drag, c['drag']):>13} {_relative(drag, r.projection.get('drag', math.nan)):>10} "
            f"{r.condition:10.3g}  {'+'.join(r.selected)}"
        )
        if r.j2_source == "n/s" and "gravity" in r.coefficients:
            ties = " | ".join("+".join(t) for t in r.indistinguishable)
            notes.append(
                f"  {r.inclination_deg:.1f} deg, {r.sigma_m:g} m, {r.prior}, {r.estimates}: "
                "gravity and J2 not separable "
                f"(cond {r.condition:.3g}; selection's indistinguishable: {ties}, "
                f"cond {r.indistinguishable_condition:.3g}); "
                f"c_g = {r.coefficients['gravity']:.7f} (absorbed J2 theory {absorbed:.7f})"
                + (
                    f"; its J2 {r.coefficients['j2']:.4g} is a split the data cannot tell, not reported"
                    if "j2" in r.coefficients
                    else ""
                )
            )
    return "\n".join(lines + (["", *notes] if notes else []))


#: The pipeline's cases: (label, --set overrides), on vleo-250km, adaptive.
PIPELINE_CASES: tuple[tuple[str, dict], ...] = (
    ("two-body, 51.6 deg, 1 m", {"navigation.prior": "two-body", "orbit.inclination_deg": 51.6,
                                 "commissioning.inclination_deg": 51.6}),
    ("two-body, 97 deg, 2 m", {"navigation.prior": "two-body", "orbit.inclination_deg": 97.0,
                               "commissioning.inclination_deg": 97.0, "sensor.sigma_position_m": 2.0,
                               "sensor.sigma_velocity_m_s": 0.02}),
    ("two-body, 51.6 deg, equatorial commissioning", {"navigation.prior": "two-body", "orbit.inclination_deg": 51.6}),
    ("deployed, J2 x 0.9, 51.6 deg", {"navigation.prior": "deployed", "navigation.prior_j2_scale": 0.9,
                                      "orbit.inclination_deg": 51.6, "commissioning.inclination_deg": 51.6}),
    ("deployed, J2 x 1.1, 51.6 deg", {"navigation.prior": "deployed", "navigation.prior_j2_scale": 1.1,
                                      "orbit.inclination_deg": 51.6, "commissioning.inclination_deg": 51.6}),
    ("deployed, J2 x 0.5, 51.6 deg", {"navigation.prior": "deployed", "navigation.prior_j2_scale": 0.5,
                                      "orbit.inclination_deg": 51.6, "commissioning.inclination_deg": 51.6}),
    ("known-field (shipped), 0 deg", {}),
)  # fmt: skip


def run_pipeline(hours: float, out_dir: str) -> list[str]:
    """Each case through ``cosim.run``; one table line per case."""
    import cosim

    lines = [
        f"{'case':48s} {'J2 vs th.':>10s} {'drag vs proj.':>13s}  {'J2 source':24s} {'resets':>6s} "
        f"{'error':>7s} {'dv/bound':>8s}"
    ]
    print(lines[0], flush=True)
    for label, overrides in PIPELINE_CASES:
        result = cosim.run("vleo-250km", mode="adaptive", duration_h=hours, overrides=overrides, out_dir=out_dir,
                           progress=False, record=False, report=False)  # fmt: skip
        m = result.metrics["adaptive"]
        terms = m.identification["terms"]

        def rel(name: str, reference: str, terms: dict = terms) -> str:
            t = terms.get(name)
            return "-" if t is None else f"{100.0 * (t['identified'] / t[reference] - 1.0):+.4f} %"

        j2_source = terms["j2"].get("source", "?") if "j2" in terms else "not selected"
        resets = result.series["adaptive"].event_counts["navigation_divergence_reset"]
        lines.append(
            f"{label:48s} {rel('j2', 'theory'):>10s} {rel('drag', 'truth_projection'):>13s}  {j2_source:24s} "
            f"{resets:6d} {m.mean_position_error_after_approach_m:6.2f}m {m.delta_v_ratio_after_approach:8.4f}"
        )
        print(lines[-1], flush=True)
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=12.0, help="length of the fix record [h]")
    parser.add_argument(
        "--pipeline",
        action="store_true",
        help="run the shipped pipeline (cosim.run, vleo-250km, adaptive; --hours default 24) per case instead",
    )
    parser.add_argument("--out", default="benchmarks/results/identification", help="run folders (--pipeline)")
    parser.add_argument(
        "--estimates",
        nargs="+",
        choices=ESTIMATES,
        default=list(ESTIMATES),
        help="regress on the forward filter's estimates, the RTS-smoothed ones, or both",
    )
    args = parser.parse_args(argv)
    if args.pipeline:
        hours = 24.0 if "--hours" not in (argv or __import__("sys").argv) else args.hours
        print(f"The pipeline as shipped: vleo-250km, adaptive, {hours:g} h; J2 vs theory, drag vs the truth's "
              "projection after the approach; error and delta-v / bound after the approach")  # fmt: skip
        run_pipeline(hours, args.out)
        return
    from fmu.build import build_fmu

    path = build_fmu(fmi_version=3)
    rows = []
    for inclination in INCLINATIONS_DEG:
        for seed, sigma in enumerate(NOISE_LEVELS_M, start=1):
            for estimates in args.estimates:
                rows += run_case(path, inclination, sigma, args.hours, seed, estimates)
    print(
        f"Identification accuracy, {args.hours:g} h of GNSS fixes every {FIX_INTERVAL_S:g} s at {ALTITUDE_KM:g} km "
        "(truth: gravity + J2 + drag; c vs theory and vs the truth projection; n/s: not separable)"
    )
    print(format_rows(rows, library()))


if __name__ == "__main__":
    main()
