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
from collections.abc import Collection, Sequence

import numpy as np

from controllers.kernel.library import CandidateLibrary
from cosim.step import ModeSeries

__all__ = ["identification_report", "format_identification", "LEARNED_SHARE"]

#: The share of a coefficient's certainty the fixes must have given for it to count as learned.
LEARNED_SHARE = 0.9
LEARNED, NOT_DETERMINED, GIVEN = (
    "learned from the fixes",
    "not determined by the fixes",
    "given by the navigation prior",
)


def identification_report(
    series: ModeSeries, library: CandidateLibrary, theory: np.ndarray, prior_terms: Collection[str], approach_s: float
) -> dict:
    """The ``identification`` object of a mode's metrics (see the module docstring); {} without samples."""
    if not len(series) or series.records[-1].a_natural_true is None:
        return {}
    records = [r for r in series.records if r.time_s >= approach_s and r.a_natural_true is not None]
    final = np.asarray(series.records[-1].coefficients, dtype=float)
    per_term = final.reshape(library.n_terms, -1)
    active_terms = [k for k in range(library.n_terms) if np.any(per_term[k] != 0.0)]
    width = per_term.shape[1]
    columns = [k * width + i for k in active_terms for i in range(width)]
    projection = np.full(library.n_coefficients, math.nan)
    condition = math.nan
    if records and columns:
        units = library.units
        states = units.state_to_canonical(np.array([np.concatenate([r.r_true, r.v_true]) for r in records]))
        accel = units.acceleration_to_canonical(np.array([r.a_natural_true for r in records])).reshape(-1)
        times = units.time_to_canonical(np.array([r.time_s for r in records]))  # the plant's t = 0 is the epoch
        theta = library.regression_matrix(states, times)[:, columns]
        scale = np.linalg.norm(theta, axis=0)
        scale[scale == 0.0] = 1.0
        solution, *_ = np.linalg.lstsq(theta / scale, accel, rcond=None)
        projection[columns] = solution / scale
        condition = float(np.linalg.cond(theta / scale))
    names = library.coefficient_names
    terms = {}
    for j, name in enumerate(names):
        term = library.terms[j // width].name
        if j not in columns:
            continue
        share = None if series.information_share is None else series.information_share.get(term)
        if series.information_share is None:
            source = GIVEN if term in prior_terms else "learned from the data"
        elif share is None:
            source = GIVEN
        else:
            source = LEARNED if share >= LEARNED_SHARE else NOT_DETERMINED
        terms[name] = {
            "identified": float(final[j]),
            "theory": float(theory[j]),
            "truth_projection": float(projection[j]),
            "learned_from_data": source in (LEARNED, "learned from the data"),
            "source": source,
            "information_share": share,
        }
    return {"terms": terms, "projection_condition_number": condition, "prior_terms": sorted(prior_terms)}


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
            source = t.get("source") or ("learned from the data" if t["learned_from_data"] else GIVEN)
            lines.append(
                f"  {name:10s} {t['identified']:14.7g} {t['theory']:14.7g} {t['truth_projection']:14.7g}  {source}"
            )
    return "\n".join(lines)
