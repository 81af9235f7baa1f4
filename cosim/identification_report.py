"""What identification learned, held against an independent reference and against what it was given.

For each coefficient of the deployed model at the end of a mode (canonical units, the library's):

* ``identified``: the deployed value;
* ``theory``: the value the constants give (the drag at the library's reference density);
* ``truth_projection``: the orbit-mean least-squares projection of the truth's own natural acceleration
  (the plant's ``a_natural``: the full gravity field, drag, SRP, third bodies) along the flown trajectory after
  the approach, onto the deployed model's terms together: the coefficients an ideal identification of that
  model on that trajectory would give. It is the independent reference, read from the plant, never from the
  filter;
* ``source`` and ``learned_from_data``: where identification ran on the fixes (the adaptive mode's default),
  the flight software says, at its last model update, what share of each estimated coefficient's certainty
  came from the fixes (1 - posterior/prior variance): at least :data:`LEARNED_SHARE` is "learned from the
  fixes", less is "not determined by the fixes" (the fixes did not tell it from the others: J2 against
  gravity on an equatorial circle), and a term not estimated is "given by the navigation prior" (a field
  declared known). Otherwise (a fixed model, or identification on the filter's acceleration estimate) a term
  the navigation prior contains is "given by the navigation prior": the filter's acceleration estimate, which
  identification regressed on, carries the prior's value. A term given by the prior is never presented as
  discovered.

The projection's condition number is reported with it: on an equatorial circle gravity and J2 are collinear
(their fields differ by a constant factor), and the split between them is then not something the data can
tell, for identification or for the projection.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.step import ModeSeries

__all__ = [
    "identification_report",
    "format_identification",
    "format_identification_markdown",
    "truth_projection",
    "active_columns",
    "term_source",
    "worth_a_panel",
    "LEARNED_SHARE",
]

#: The share of a coefficient's certainty the fixes must have given for it to count as learned.
LEARNED_SHARE = 0.9
LEARNED, NOT_DETERMINED, GIVEN = (
    "learned from the fixes",
    "not determined by the fixes",
    "given by the navigation prior",
)
LEARNED_FROM_DATA = "learned from the data"  # identification on the filter's estimates (the commissioning's)


def identification_report(
    series: ModeSeries, library: CandidateLibrary, theory: np.ndarray, prior_terms: Collection[str], approach_s: float
) -> dict:
    """The ``identification`` object of a mode's metrics (see the module docstring); {} without samples."""
    if not len(series) or series.records[-1].a_natural_true is None:
        return {}
    records = [r for r in series.records if r.time_s >= approach_s and r.a_natural_true is not None]
    final = np.asarray(series.records[-1].coefficients, dtype=float)
    columns = active_columns(library, final)
    projection, condition = np.full(library.n_coefficients, math.nan), math.nan
    if records and columns:
        projection, condition = truth_projection(
            library,
            np.array([np.concatenate([r.r_true, r.v_true]) for r in records]),
            np.array([r.a_natural_true for r in records]),
            np.array([r.time_s for r in records]),
            columns,
        )
    width = library.n_coefficients // library.n_terms
    names = library.coefficient_names
    terms = {}
    for j, name in enumerate(names):
        term = library.terms[j // width].name
        if j not in columns:
            continue
        share = None if series.information_share is None else series.information_share.get(term)
        source = term_source(term, series.information_share, prior_terms)
        terms[name] = {
            "identified": float(final[j]),
            "theory": float(theory[j]),
            "truth_projection": float(projection[j]),
            "learned_from_data": source in (LEARNED, LEARNED_FROM_DATA),
            "source": source,
            "information_share": share,
        }
    return {"terms": terms, "projection_condition_number": condition, "prior_terms": sorted(prior_terms)}


def active_columns(library: CandidateLibrary, coefficients: np.ndarray) -> list[int]:
    """The coefficient columns of the terms that ``coefficients`` switch on (any axis non-zero)."""
    per_term = np.asarray(coefficients, dtype=float).reshape(library.n_terms, -1)
    width = per_term.shape[1]
    return [k * width + i for k in range(library.n_terms) if np.any(per_term[k] != 0.0) for i in range(width)]


def truth_projection(
    library: CandidateLibrary,
    states_si: np.ndarray,
    accelerations_si: np.ndarray,
    times_s: np.ndarray,
    columns: Sequence[int],
) -> tuple[np.ndarray, float]:
    """The least-squares projection of the truth's accelerations (n, 3) [m/s^2] at the states (n, 6) [m, m/s]
    onto the library's ``columns`` together (canonical units; NaN elsewhere), and the column-scaled
    regression matrix's condition number."""
    units = library.units
    states = units.state_to_canonical(np.asarray(states_si, dtype=float))
    accel = units.acceleration_to_canonical(np.asarray(accelerations_si, dtype=float)).reshape(-1)
    times = units.time_to_canonical(np.asarray(times_s, dtype=float))  # the plant's t = 0 is the epoch
    theta = library.regression_matrix(states, times)[:, list(columns)]
    scale = np.linalg.norm(theta, axis=0)
    scale[scale == 0.0] = 1.0
    solution, *_ = np.linalg.lstsq(theta / scale, accel, rcond=None)
    projection = np.full(library.n_coefficients, math.nan)
    projection[list(columns)] = solution / scale
    return projection, float(np.linalg.cond(theta / scale))


def term_source(term: str, information_share: Mapping[str, float] | None, prior_terms: Collection[str]) -> str:
    """Where a deployed term's value comes from (the module docstring): the fixes' statement where there is
    one, else whether the navigation prior contains it."""
    if information_share is None:
        return GIVEN if term in prior_terms else LEARNED_FROM_DATA
    share = information_share.get(term)
    if share is None:
        return GIVEN
    return LEARNED if share >= LEARNED_SHARE else NOT_DETERMINED


def worth_a_panel(deployed: bool, estimated: bool, theory: float) -> bool:
    """Whether a figure or a view shows a coefficient: a mode deployed it, or estimated a term that the
    physics puts there (a non-zero theory). A term never estimated or deployed (J3 under a known-field
    prior), or only estimated about a zero theory and never deployed (the constant field), gets none."""
    return bool(deployed or (estimated and math.isfinite(theory) and theory != 0.0))


def format_identification(reports: dict[str, dict], modes: Sequence[str]) -> str:
    """The identification comparison of every mode as a small table (canonical units)."""
    lines = []
    for mode in modes:
        report = reports.get(mode) or {}
        if not report.get("terms"):
            continue
        lines.append(
            f"Identification, {mode} (canonical units; truth projection along the flown trajectory, "
            f"condition number {report['projection_condition_number']:.3g})"
        )
        lines.append(f"  {'term':10s} {'identified':>14s} {'theory':>14s} {'truth proj.':>14s}  source")
        for name, t in report["terms"].items():
            source = t.get("source") or (LEARNED_FROM_DATA if t["learned_from_data"] else GIVEN)
            lines.append(
                f"  {name:10s} {t['identified']:14.7g} {t['theory']:14.7g} {t['truth_projection']:14.7g}  {source}"
            )
    return "\n".join(lines)


def format_identification_markdown(reports: Mapping[str, dict], modes: Sequence[str]) -> str:
    """The same comparison as :func:`format_identification`, as Markdown tables (the report's)."""
    lines: list[str] = []
    for mode in modes:
        report = reports.get(mode) or {}
        if not report.get("terms"):
            continue
        lines += [
            f"Identification, {mode} (canonical units; truth projection along the flown trajectory after the "
            f"approach, condition number {report['projection_condition_number']:.3g}):",
            "",
            "| term | identified | theory | truth projection | source |",
            "| --- | ---: | ---: | ---: | --- |",
        ]
        for name, t in report["terms"].items():
            source = t.get("source") or (LEARNED_FROM_DATA if t["learned_from_data"] else GIVEN)
            lines.append(
                f"| {name} | {t['identified']:.7g} | {t['theory']:.7g} | {t['truth_projection']:.7g} | {source} |"
            )
        lines.append("")
    return "\n".join(lines).rstrip("\n")
