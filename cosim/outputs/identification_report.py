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
tell, for identification or for the projection. Where the projection is ill-conditioned (above
:data:`PROJECTION_CONDITION_BOUND`) a coefficient whose own condition number (below) is above the bound is
"not determined": its projection is null, with the reason and the condition numbers, never a number. The own
condition number of coefficient j of the column-scaled least squares A = U S V^T is
kappa_j = s_max sqrt(sum_k V_jk^2 / s_k^2): how much the least squares amplifies a relative error of the data
into that coefficient (1 for orthogonal columns, at most the matrix's condition number s_max / s_min, which it
reaches for a coefficient along the weakest direction). A coefficient whose field stays apart from the
collinear ones keeps its number.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.master.step import ModeSeries

__all__ = [
    "PROJECTION_CONDITION_BOUND",
    "LEARNED_SHARE",
    "identification_report",
    "truth_projection",
    "trajectory_projection",
    "active_columns",
    "term_source",
    "worth_a_panel",
    "format_identification",
    "format_identification_markdown",
]

#: The share of a coefficient's certainty the fixes must have given for it to count as learned.
LEARNED_SHARE = 0.9
LEARNED, NOT_DETERMINED, GIVEN = (
    "learned from the fixes",
    "not determined by the fixes",
    "given by the navigation prior",
)
LEARNED_FROM_DATA = "learned from the data"  # identification on the filter's estimates (the commissioning's)

#: Beyond this condition number of the column-scaled projection the weakest directions are set by the data's
#: rounding and the field's unmodelled part, not by the trajectory: 1e8 leaves 1e-8 of double precision's
#: 16 digits to the regression matrix's own accuracy.
PROJECTION_CONDITION_BOUND = 1e8


def truth_projection(theta: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-squares coefficients of ``accel`` (n,) on the columns of ``theta`` (n, p), each coefficient's
    own condition number kappa_j (see the module docstring) and the matrix's, all of the column-scaled problem."""
    scale = np.linalg.norm(theta, axis=0)
    scale[scale == 0.0] = 1.0
    a = theta / scale
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    if s[-1] <= 0.0:
        own = np.where(np.any(vt[s <= 0.0] != 0.0, axis=0), math.inf, 1.0)  # a null direction: unbounded
        return np.full(theta.shape[1], math.nan), own, math.inf
    solution = vt.T @ ((u.T @ accel) / s)
    own = s[0] * np.sqrt(np.sum((vt / s[:, None]) ** 2, axis=0))
    return solution / scale, own, float(s[0] / s[-1])


def identification_report(
    series: ModeSeries, library: CandidateLibrary, theory: np.ndarray, prior_terms: Collection[str], approach_s: float
) -> dict:
    """The ``identification`` object of a mode's metrics (see the module docstring); {} without samples."""
    if not len(series) or series.records[-1].a_natural_true is None:
        return {}
    records = [r for r in series.records if r.time_s >= approach_s and r.a_natural_true is not None]
    final = np.asarray(series.records[-1].coefficients, dtype=float)
    columns = active_columns(library, final)
    width = library.n_coefficients // library.n_terms
    projection = np.full(library.n_coefficients, math.nan)
    own = np.full(library.n_coefficients, math.nan)
    condition = math.nan
    if records and columns:
        projection, own, condition = trajectory_projection(
            library,
            np.array([np.concatenate([r.r_true, r.v_true]) for r in records]),
            np.array([r.a_natural_true for r in records]),
            np.array([r.time_s for r in records]),
            columns,
        )
    names = library.coefficient_names
    ill = condition > PROJECTION_CONDITION_BOUND
    weak = [names[j] for j in columns if ill and not own[j] <= PROJECTION_CONDITION_BOUND]
    terms = {}
    for j, name in enumerate(names):
        term = library.terms[j // width].name
        if j not in columns:
            continue
        share = None if series.information_share is None else series.information_share.get(term)
        source = term_source(term, series.information_share, prior_terms)
        entry: dict[str, float | bool | str | None] = {
            "identified": float(final[j]),
            "theory": float(theory[j]),
            "truth_projection": float(projection[j]),
            "truth_projection_condition_number": float(own[j]),
            "learned_from_data": source in (LEARNED, LEARNED_FROM_DATA),
            "source": source,
            "information_share": share,
        }
        if name in weak:
            entry["truth_projection"] = None
            entry["truth_projection_note"] = (
                f"not determined: the truth projection's condition number {condition:.2g} is above "
                f"{PROJECTION_CONDITION_BOUND:.0e}, and {name}'s own {own[j]:.2g}: along the flown trajectory the "
                f"fields of {', '.join(weak)} are nearly collinear, so the trajectory does not determine the split"
            )
        terms[name] = entry
    return {
        "terms": terms,
        "projection_condition_number": condition,
        "projection_condition_bound": PROJECTION_CONDITION_BOUND,
        "prior_terms": sorted(prior_terms),
    }


def active_columns(library: CandidateLibrary, coefficients: np.ndarray) -> list[int]:
    """The coefficient columns of the terms that ``coefficients`` switch on (any axis non-zero)."""
    per_term = np.asarray(coefficients, dtype=float).reshape(library.n_terms, -1)
    width = per_term.shape[1]
    return [k * width + i for k in range(library.n_terms) if np.any(per_term[k] != 0.0) for i in range(width)]


def trajectory_projection(
    library: CandidateLibrary,
    states_si: np.ndarray,
    accelerations_si: np.ndarray,
    times_s: np.ndarray,
    columns: Sequence[int],
) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-squares projection of the truth's accelerations (n, 3) [m/s^2] at the states (n, 6) [m, m/s]
    onto the library's ``columns`` together (canonical units; NaN elsewhere), each coefficient's own condition
    number and the column-scaled regression matrix's (:func:`truth_projection`)."""
    units = library.units
    states = units.state_to_canonical(np.asarray(states_si, dtype=float))
    accel = units.acceleration_to_canonical(np.asarray(accelerations_si, dtype=float)).reshape(-1)
    times = units.time_to_canonical(np.asarray(times_s, dtype=float))  # the plant's t = 0 is the epoch
    theta = library.regression_matrix(states, times)[:, list(columns)]
    projection = np.full(library.n_coefficients, math.nan)
    own = np.full(library.n_coefficients, math.nan)
    projection[list(columns)], own[list(columns)], condition = truth_projection(theta, accel)
    return projection, own, condition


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


def _source(t: dict) -> str:
    return t.get("source") or (LEARNED_FROM_DATA if t["learned_from_data"] else GIVEN)


def _projection_cell(t: dict) -> str:
    value = t.get("truth_projection")
    return "not determined" if value is None or not math.isfinite(value) else f"{value:.7g}"


def _notes(report: dict) -> list[str]:
    """One line for the undetermined coefficients, with the reason they share."""
    weak = {name: t for name, t in report["terms"].items() if t.get("truth_projection_note")}
    if not weak:
        return []
    own = ", ".join(f"{t['truth_projection_condition_number']:.2g}" for t in weak.values())
    return [
        f"{', '.join(weak)}: not determined (the projection's condition number "
        f"{report['projection_condition_number']:.2g} is above {PROJECTION_CONDITION_BOUND:.0e}; their own {own}): "
        "along the flown trajectory their fields are nearly collinear, so it does not determine their split"
    ]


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
            source = _source(t)
            lines.append(
                f"  {name:10s} {t['identified']:14.7g} {t['theory']:14.7g} {_projection_cell(t):>14s}  {source}"
            )
        lines += [f"  {note}" for note in _notes(report)]
    return "\n".join(lines)


def format_identification_markdown(reports: dict[str, dict], modes: Sequence[str]) -> str:
    """The same comparison as :func:`format_identification`, as Markdown (the report's)."""
    lines: list[str] = []
    for mode in modes:
        report = reports.get(mode) or {}
        if not report.get("terms"):
            continue
        lines += [
            f"Identification, {mode} (canonical units; truth projection along the flown trajectory after the "
            f"arrival, condition number {report['projection_condition_number']:.3g}):",
            "",
            "| term | identified | theory | truth projection | source |",
            "| --- | ---: | ---: | ---: | --- |",
        ]
        for name, t in report["terms"].items():
            source = _source(t)
            lines.append(f"| {name} | {t['identified']:.7g} | {t['theory']:.7g} | {_projection_cell(t)} | {source} |")
        lines += ["", *(f"{note}." for note in _notes(report)), ""]
    return "\n".join(lines).rstrip() + "\n" if lines else ""
