"""Batch SINDy and multi-criteria model selection over library subsets.

The natural acceleration is regressed on the candidate library (see :mod:`controllers.kernel.library`):
``a = Theta(x) xi``, with the states and accelerations converted from SI to canonical units at the
boundary, so that coefficients are of order one and comparable with their theoretical values.

Two tools live here:

* :class:`BatchSindy`, a PySINDy-like estimator doing sequentially thresholded least squares (STLSQ)
  with optional ridge. The threshold is physical: a term (or a term-axis coefficient, in the per-axis
  library) is dropped when its RMS contribution ``|xi_k| * rms(|f_k|)`` to the acceleration over the
  fitted data is below ``threshold`` [m/s^2].
* :func:`select_model`, which fits every non-empty subset of the library terms (31 for five terms) and
  picks the *simplest* candidate whose held-out prediction error is within a tolerance of the best and
  whose column-scaled regression matrix is well conditioned. The full table is returned as data.

Both reduce the tall regression problem once: a Householder QR of the column-scaled ``[Theta | y]``
(``3N x (K+1)``) gives an upper-triangular ``R`` with ``||Theta_S xi - y|| = ||R[:, S] xi - R[:, y]||``
for *any* column subset ``S`` (Q is orthonormal). Each subset fit is then a ``(K+1) x |S|`` problem, so
all 31 subsets of 24,000 samples cost one QR plus microseconds each, with the backward stability of QR
(the normal equations would square the condition number, which reaches 1e7 in the cases of interest).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from controllers.kernel.library import CandidateLibrary, SindyModel

__all__ = [
    "IdentificationError",
    "NotFittedError",
    "ConvergenceWarning",
    "BatchSindy",
    "SelectionConfig",
    "CandidateResult",
    "SelectionResult",
    "select_model",
    "TermProjection",
    "transfer_model",
]


class IdentificationError(Exception):
    """Base class for model-identification failures (bad data, unusable regression)."""


class NotFittedError(IdentificationError):
    """An estimator was used before :meth:`BatchSindy.fit`."""


class ConvergenceWarning(UserWarning):
    """STLSQ reached its iteration cap before the active set stopped changing."""


# --------------------------------------------------------------------------------------------------
# Data preparation
# --------------------------------------------------------------------------------------------------
def _canonical_data(
    library: CandidateLibrary,
    states_si: np.ndarray,
    accelerations_si: np.ndarray,
    known_accelerations_si: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate SI arrays and return (term fields (N, n_terms, 3), accelerations (N, 3)), canonical units.

    ``known_accelerations_si`` (e.g. the commanded thrust acceleration) is subtracted from the measured
    acceleration, so only the natural acceleration is regressed.
    """
    states = np.asarray(states_si, dtype=float)
    accel = np.asarray(accelerations_si, dtype=float)
    if states.ndim != 2 or states.shape[1] != 6:
        raise ValueError(f"states_si must have shape (N, 6) [m, m/s], got {states.shape}")
    if accel.shape != (states.shape[0], 3):
        raise ValueError(f"accelerations_si must have shape ({states.shape[0]}, 3) [m/s^2], got {accel.shape}")
    if known_accelerations_si is not None:
        known = np.asarray(known_accelerations_si, dtype=float)
        if known.shape != accel.shape:
            raise ValueError(f"known_accelerations_si must have shape {accel.shape}, got {known.shape}")
        accel = accel - known
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(accel))):
        raise ValueError("states_si and accelerations_si must be finite")
    units = library.units
    return library.evaluate(units.state_to_canonical(states)), units.acceleration_to_canonical(accel)


def _r_factor(a: np.ndarray) -> np.ndarray:
    """The upper-triangular factor of the reduced QR of ``a`` (``np.linalg.qr(a, mode="r")``)."""
    # numpy's stubs type every mode as QRResult; mode="r" returns the R array alone.
    return cast(np.ndarray, np.linalg.qr(a, mode="r"))


@dataclass(frozen=True)
class _ReducedProblem:
    """The tall problem ``min ||Theta xi - y||`` reduced by one QR of the column-scaled ``[Theta | y]``.

    Attributes:
        r: upper-triangular factor (n_coef+1, n_coef+1) of ``[Theta D^-1 | y]``; last column is y.
        column_norms: D, the Euclidean norms of the Theta columns (canonical units).
        excited: False for columns that vanish on the data (e.g. every z-axis column of the per-axis
            library on an equatorial orbit); their coefficients are unidentifiable and kept at zero.
        n_rows: number of stacked scalar equations (3N).
    """

    r: np.ndarray
    column_norms: np.ndarray
    excited: np.ndarray
    n_rows: int

    @classmethod
    def from_fields(cls, fields: np.ndarray, accelerations: np.ndarray, per_axis: bool) -> _ReducedProblem:
        """Reduce the regression of ``accelerations`` (N, 3) on the term ``fields`` (N, K, 3).

        The column layout is that of :meth:`CandidateLibrary.regression_matrix`. The per-axis matrix is
        block diagonal (axis i only sees columns 3k + i), so each axis block is reduced by its own
        N x (K+1) QR and the three small factors are merged by one more QR: the same R, 3x cheaper.
        """
        n, k, _ = fields.shape
        if not per_axis:
            theta = fields.transpose(0, 2, 1).reshape(3 * n, k)
            norms, excited = cls._column_scale(np.linalg.norm(theta, axis=0))
            r = _r_factor(np.column_stack([theta / norms, accelerations.reshape(-1)]))
            return cls(r=r, column_norms=norms, excited=excited, n_rows=3 * n)
        norms, excited = cls._column_scale(np.linalg.norm(fields, axis=0).reshape(-1))  # index 3k + i
        stacked = np.zeros((3 * (k + 1), 3 * k + 1))
        for i in range(3):
            cols = np.arange(i, 3 * k, 3)
            block = np.column_stack([fields[:, :, i] / norms[cols], accelerations[:, i]])
            r_i = _r_factor(block)
            rows = slice(i * (k + 1), i * (k + 1) + r_i.shape[0])
            stacked[rows, cols] = r_i[:, :-1]
            stacked[rows, -1] = r_i[:, -1]
        return cls(r=_r_factor(stacked), column_norms=norms, excited=excited, n_rows=3 * n)

    @staticmethod
    def _column_scale(norms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        excited = norms > _UNEXCITED_RELATIVE_NORM * norms.max()
        return np.where(excited, norms, 1.0), excited

    def solve(self, columns: np.ndarray, ridge: float = 0.0) -> tuple[np.ndarray, float, float]:
        """Least squares on a column subset.

        Args:
            columns: indices of the coefficient columns to use.
            ridge: Tikhonov weight on the *scaled* coefficients (columns have unit norm).

        Returns:
            (coefficients on ``columns`` in canonical units, zero where not excited; residual sum of squares;
            condition number of the column-scaled sub-matrix of the excited columns).
        """
        columns = np.asarray(columns, dtype=int)
        coefficients = np.zeros(columns.size)
        used = self.excited[columns]
        if not used.any():
            b = self.r[:, -1]
            return coefficients, float(b @ b), math.inf
        columns = columns[used]
        a = self.r[:, columns]
        b = self.r[:, -1]
        singular = np.linalg.svd(a, compute_uv=False)
        condition = float(singular[0] / singular[-1]) if singular[-1] > 0.0 else math.inf
        if ridge > 0.0:
            a_solve = np.vstack([a, math.sqrt(ridge) * np.eye(len(columns))])
            b_solve = np.concatenate([b, np.zeros(len(columns))])
        else:
            a_solve, b_solve = a, b
        scaled, *_ = np.linalg.lstsq(a_solve, b_solve, rcond=None)
        residual = a @ scaled - b
        coefficients[used] = scaled / self.column_norms[columns]
        return coefficients, float(residual @ residual), condition

    def residual_sum_of_squares(self, columns: np.ndarray, coefficients: np.ndarray) -> float:
        """``||Theta_S xi - y||^2`` for given canonical coefficients on ``columns``."""
        residual = self.r[:, columns] @ (coefficients * self.column_norms[columns]) - self.r[:, -1]
        return float(residual @ residual)


# A column whose norm is below this fraction of the largest column's carries no information (round-off).
_UNEXCITED_RELATIVE_NORM = 1e-12


def _term_columns(library: CandidateLibrary, term_indices: Sequence[int]) -> np.ndarray:
    """Coefficient columns of the given terms (one per term, or three in the per-axis library)."""
    if not library.per_axis:
        return np.asarray(term_indices, dtype=int)
    return np.asarray([3 * k + i for k in term_indices for i in range(3)], dtype=int)


def _rms_error_si(library: CandidateLibrary, residual_sum_of_squares: float, n_rows: int) -> float:
    """RMS of the acceleration-error norm |a - a_model| in m/s^2 (n_rows = 3 * samples)."""
    return math.sqrt(max(residual_sum_of_squares, 0.0) / (n_rows / 3)) * library.units.acceleration_unit


# --------------------------------------------------------------------------------------------------
# Batch SINDy (STLSQ)
# --------------------------------------------------------------------------------------------------
class BatchSindy:
    """Sequentially thresholded least squares on a candidate library, PySINDy-style.

    Args:
        library: the candidate library (shared or per-axis coefficients).
        threshold: drop a coefficient whose RMS contribution ``|xi| * rms(|f|)`` to the acceleration over
            the fitted data is below this value [m/s^2]. 0 keeps every term (plain least squares).
        ridge: Tikhonov weight on the column-scaled coefficients (columns scaled to unit norm, so this is
            dimensionless; 1e-12..1e-8 tames rank deficiency without biasing well-determined terms).
        max_iterations: STLSQ cap; a :class:`ConvergenceWarning` is issued when it is reached.
        terms: restrict the fit to these term names (default: every library term).

    Attributes (after :meth:`fit`):
        model_: the identified :class:`SindyModel`.
        condition_number_: condition number of the column-scaled regression matrix of the final active set.
        rms_error_: RMS acceleration-error norm on the fitted data [m/s^2].
        n_iterations_: STLSQ iterations used.
    """

    def __init__(
        self,
        library: CandidateLibrary,
        threshold: float = 1e-9,
        ridge: float = 0.0,
        max_iterations: int = 10,
        terms: Sequence[str] | None = None,
    ) -> None:
        if not (threshold >= 0.0 and math.isfinite(threshold)):
            raise ValueError(f"threshold must be a finite acceleration >= 0 [m/s^2], got {threshold!r}")
        if not (ridge >= 0.0 and math.isfinite(ridge)):
            raise ValueError(f"ridge must be finite and >= 0, got {ridge!r}")
        if int(max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        self.library = library
        self.threshold = float(threshold)
        self.ridge = float(ridge)
        self.max_iterations = int(max_iterations)
        self.terms = tuple(library.term_names if terms is None else terms)
        for name in self.terms:
            library.index(name)  # raises KeyError naming the unknown term

    def fit(
        self,
        states_si: np.ndarray,
        accelerations_si: np.ndarray,
        known_accelerations_si: np.ndarray | None = None,
        theory: np.ndarray | None = None,
    ) -> BatchSindy:
        """Identify the model from SI samples.

        Args:
            states_si: (N, 6) positions [m] and velocities [m/s].
            accelerations_si: (N, 3) measured accelerations [m/s^2].
            known_accelerations_si: (N, 3) known accelerations (thrust) to subtract first [m/s^2].
            theory: optional theoretical coefficients, attached to the model for printouts.

        Returns:
            self
        """
        fields, accelerations = _canonical_data(self.library, states_si, accelerations_si, known_accelerations_si)
        problem = _ReducedProblem.from_fields(fields, accelerations, self.library.per_axis)
        n_samples = fields.shape[0]
        # RMS field magnitude of each column, in canonical units: contribution = |xi| * this * AU.
        column_rms = problem.column_norms / math.sqrt(n_samples)
        threshold_c = self.threshold / self.library.units.acceleration_unit

        columns = _term_columns(self.library, [self.library.index(n) for n in self.terms])
        coefficients = np.zeros(self.library.n_coefficients)
        for iteration in range(1, self.max_iterations + 1):  # noqa: B007 - read after the loop (n_iterations_)
            solution, _, condition = problem.solve(columns, self.ridge)
            coefficients[:] = 0.0
            coefficients[columns] = solution
            keep = np.abs(solution) * column_rms[columns] >= threshold_c
            if not keep.any():
                warnings.warn(
                    f"every term contributes less than threshold={self.threshold:g} m/s^2; the model is empty",
                    ConvergenceWarning,
                    stacklevel=2,
                )
                coefficients[:] = 0.0
                columns = columns[:0]
                break
            if keep.all():
                break
            columns = columns[keep]
        else:
            warnings.warn(
                f"STLSQ did not settle within {self.max_iterations} iterations (active columns: {columns.tolist()})",
                ConvergenceWarning,
                stacklevel=2,
            )
        rss = problem.residual_sum_of_squares(columns, coefficients[columns])
        self.n_iterations_ = iteration
        self.condition_number_ = condition
        self.rms_error_ = _rms_error_si(self.library, rss, problem.n_rows)
        self.model_ = SindyModel(self.library, coefficients, theory=theory, label="batch SINDy")
        return self

    def predict(self, states_si: np.ndarray) -> np.ndarray:
        """Model acceleration [m/s^2] (N, 3) at SI states (N, 6)."""
        if not hasattr(self, "model_"):
            raise NotFittedError("BatchSindy.predict called before fit()")
        return self.model_.predict_si(np.atleast_2d(states_si))


# --------------------------------------------------------------------------------------------------
# Multi-criteria model selection
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SelectionConfig:
    """Criteria for :func:`select_model`.

    Attributes:
        error_tolerance: a candidate is as good as the best when its held-out RMS error is at most
            ``best * (1 + error_tolerance) + absolute_error_tolerance`` (relative, dimensionless).
        absolute_error_tolerance: additive error slack [m/s^2], e.g. the acceleration noise level.
        condition_bound: largest admissible condition number of the column-scaled regression matrix.
        holdout_fraction: the final fraction of the samples (in time order) held out for validation;
            a contiguous block tests extrapolation along the orbit, which random rows would not.
        max_terms: only consider subsets with at most this many terms (None: all).
    """

    error_tolerance: float = 0.05
    absolute_error_tolerance: float = 0.0
    condition_bound: float = 1e4
    holdout_fraction: float = 0.25
    max_terms: int | None = None

    def __post_init__(self) -> None:
        if not (self.error_tolerance >= 0.0 and math.isfinite(self.error_tolerance)):
            raise ValueError(f"error_tolerance must be finite and >= 0, got {self.error_tolerance!r}")
        if not (self.absolute_error_tolerance >= 0.0 and math.isfinite(self.absolute_error_tolerance)):
            raise ValueError(f"absolute_error_tolerance must be finite and >= 0, got {self.absolute_error_tolerance!r}")
        if not self.condition_bound >= 1.0:
            raise ValueError(f"condition_bound must be >= 1, got {self.condition_bound!r}")
        if not 0.0 < self.holdout_fraction < 1.0:
            raise ValueError(f"holdout_fraction must be in (0, 1), got {self.holdout_fraction!r}")
        if self.max_terms is not None and self.max_terms < 1:
            raise ValueError(f"max_terms must be >= 1 or None, got {self.max_terms!r}")


@dataclass(frozen=True)
class CandidateResult:
    """One library subset, fitted on the training block and scored on the held-out block.

    Attributes:
        terms: names of the terms in the subset.
        model: the fitted model (full-length coefficients, zeros outside the subset).
        heldout_error: RMS acceleration-error norm on the held-out block [m/s^2].
        training_error: the same on the training block [m/s^2].
        condition_number: of the column-scaled training regression matrix of the subset.
        selected: True for the one chosen candidate.
        rejection: why it was not chosen ('' for the selected one).
    """

    terms: tuple[str, ...]
    model: SindyModel
    heldout_error: float
    training_error: float
    condition_number: float
    selected: bool
    rejection: str

    @property
    def n_terms(self) -> int:
        return len(self.terms)


@dataclass(frozen=True)
class SelectionResult:
    """The outcome of :func:`select_model`: every candidate, and the chosen one.

    Attributes:
        candidates: all fitted subsets, ordered by number of terms, then held-out error.
        config: the criteria used.
        best_heldout_error: smallest held-out error of the well-conditioned candidates [m/s^2] (of all
            candidates if none is well conditioned); the error tolerance is relative to it.
    """

    candidates: tuple[CandidateResult, ...]
    config: SelectionConfig
    best_heldout_error: float

    @property
    def selected(self) -> CandidateResult:
        for candidate in self.candidates:
            if candidate.selected:
                return candidate
        raise IdentificationError("no candidate met the selection criteria (see .table())")

    @property
    def model(self) -> SindyModel:
        """The selected model."""
        return self.selected.model

    def candidate(self, *terms: str) -> CandidateResult:
        """The candidate with exactly these terms (any order)."""
        wanted = set(terms)
        for candidate in self.candidates:
            if set(candidate.terms) == wanted:
                return candidate
        raise KeyError(f"no candidate with terms {sorted(wanted)}")

    def table(self, precision: int = 6) -> str:
        """A readable table: terms, coefficients, errors, condition number, verdict."""
        names = self.candidates[0].model.library.coefficient_names
        head = f"{'terms':<28} {'held-out [m/s^2]':>16} {'cond':>9}  " + " ".join(f"{n:>13}" for n in names)
        lines = [head, "-" * len(head)]
        for c in self.candidates:
            coefs = " ".join(f"{v:>13.{precision}g}" if v != 0.0 else f"{'.':>13}" for v in c.model.coefficients)
            verdict = "SELECTED" if c.selected else c.rejection
            lines.append(
                f"{'+'.join(c.terms):<28} {c.heldout_error:>16.4e} {c.condition_number:>9.2e}  {coefs}  {verdict}"
            )
        return "\n".join(lines)


def select_model(
    library: CandidateLibrary,
    states_si: np.ndarray,
    accelerations_si: np.ndarray,
    config: SelectionConfig = SelectionConfig(),
    known_accelerations_si: np.ndarray | None = None,
    theory: np.ndarray | None = None,
) -> SelectionResult:
    """Fit every subset of the library terms and select the simplest adequate, well-conditioned one.

    Criteria, in order: (1) the condition number of the column-scaled training regression matrix must not
    exceed ``config.condition_bound`` (otherwise the split between collinear terms is arbitrary and the
    coefficients are physically meaningless); (2) the held-out RMS error must be within the tolerance of
    the best well-conditioned candidate's; (3) among the remaining, fewest terms wins, ties broken by held-out error.

    Args:
        library: the candidate library (shared or per-axis).
        states_si: (N, 6) time-ordered states [m, m/s].
        accelerations_si: (N, 3) measured accelerations [m/s^2].
        config: selection criteria.
        known_accelerations_si: (N, 3) known (thrust) accelerations to subtract [m/s^2].
        theory: theoretical coefficients to attach to every candidate model (for printouts).

    Returns:
        The table of all candidates with the chosen one flagged.
    """
    fields, accelerations = _canonical_data(library, states_si, accelerations_si, known_accelerations_si)
    n_samples = fields.shape[0]
    n_train = round(n_samples * (1.0 - config.holdout_fraction))
    if n_train < library.n_coefficients or n_samples - n_train < 1:
        raise IdentificationError(
            f"{n_samples} samples are too few for {library.n_coefficients} coefficients with "
            f"holdout_fraction={config.holdout_fraction}"
        )
    train = _ReducedProblem.from_fields(fields[:n_train], accelerations[:n_train], library.per_axis)
    heldout = _ReducedProblem.from_fields(fields[n_train:], accelerations[n_train:], library.per_axis)

    max_terms = library.n_terms if config.max_terms is None else min(config.max_terms, library.n_terms)
    fits = []
    for size in range(1, max_terms + 1):
        for subset in itertools.combinations(range(library.n_terms), size):
            columns = _term_columns(library, subset)
            solution, rss, condition = train.solve(columns)
            coefficients = np.zeros(library.n_coefficients)
            coefficients[columns] = solution
            fits.append(
                (
                    tuple(library.term_names[k] for k in subset),
                    coefficients,
                    _rms_error_si(library, heldout.residual_sum_of_squares(columns, solution), heldout.n_rows),
                    _rms_error_si(library, rss, train.n_rows),
                    condition,
                )
            )
    # The reference error is the best *well-conditioned* fit: an ill-conditioned subset can reach a lower
    # error by splitting nearly collinear terms arbitrarily, which no physical model could match.
    admissible = [f[2] for f in fits if f[4] <= config.condition_bound]
    best = min(admissible) if admissible else min(f[2] for f in fits)
    limit = best * (1.0 + config.error_tolerance) + config.absolute_error_tolerance
    fits.sort(key=lambda f: (len(f[0]), f[2]))
    chosen = next(
        (i for i, f in enumerate(fits) if f[4] <= config.condition_bound and f[2] <= limit),
        None,
    )
    candidates = []
    for i, (terms, coefficients, err, train_err, condition) in enumerate(fits):
        if i == chosen:
            reason = ""
        elif condition > config.condition_bound:
            reason = f"ill-conditioned ({condition:.2g} > {config.condition_bound:.2g})"
        elif err > limit:
            reason = f"error {err / best:.3g}x best (limit {limit / best:.3g}x)"
        else:
            reason = "a simpler or better adequate candidate exists"
        model = SindyModel(library, coefficients, theory=theory, label="+".join(terms))
        candidates.append(CandidateResult(terms, model, err, train_err, condition, i == chosen, reason))
    return SelectionResult(tuple(candidates), config, best)


# --------------------------------------------------------------------------------------------------
# Reference values for identified coefficients
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TermProjection:
    """Least-squares projection of a known acceleration onto one library term's field.

    ``coefficient = sum_i w_i <f_i, a_i> / sum_i w_i <f_i, f_i>`` over samples i (canonical units): the
    value an ideal identification of that term alone would give. Use it as the reference for a drag
    coefficient, since the single-exponential drag shape cannot match the truth's density pointwise. With
    weights ``w_i = lambda_f^(n-i)`` it is the target of recursive least squares with forgetting.
    """

    term: str
    coefficient: float
    relative_residual: float

    @classmethod
    def of(
        cls,
        library: CandidateLibrary,
        term: str,
        states_si: np.ndarray,
        accelerations_si: np.ndarray,
        weights: np.ndarray | None = None,
    ) -> TermProjection:
        """Project ``accelerations_si`` (N, 3) [m/s^2] onto ``term``'s field at ``states_si`` (N, 6).

        Args:
            library: the library holding the term (shared-coefficient layout is used).
            term: the term name, e.g. ``"drag"``.
            states_si: (N, 6) states [m, m/s].
            accelerations_si: (N, 3) the acceleration to project, e.g. the truth's drag [m/s^2].
            weights: optional (N,) non-negative sample weights.
        """
        units = library.units
        fields = library.evaluate(units.state_to_canonical(np.asarray(states_si, dtype=float)))
        f = fields[:, library.index(term), :]
        a = units.acceleration_to_canonical(np.asarray(accelerations_si, dtype=float))
        w = np.ones(f.shape[0]) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (f.shape[0],) or np.any(w < 0.0):
            raise ValueError(f"weights must be {f.shape[0]} non-negative numbers")
        ff = float(w @ np.sum(f * f, axis=1))
        if ff == 0.0:
            raise IdentificationError(f"term {term!r} vanishes on the data; its projection is undefined")
        coefficient = float(w @ np.sum(f * a, axis=1)) / ff
        residual = a - coefficient * f
        norm_a = math.sqrt(float(w @ np.sum(a * a, axis=1)))
        relative = math.sqrt(float(w @ np.sum(residual * residual, axis=1))) / max(norm_a, 1e-300)
        return cls(term, coefficient, relative)


def transfer_model(model: SindyModel, library: CandidateLibrary, reset_terms: Sequence[str] = ("drag",)) -> SindyModel:
    """Move a model onto another library with the same terms and units (e.g. 900 km -> 250 km).

    Gravity-field coefficients mean the same in both libraries, so they carry over. A drag coefficient
    does not: it multiplies a density shape that depends on the library's reference radius and scale
    height. Such terms are reset to zero (inactive), for RSINDy to re-identify.

    Args:
        model: the identified model (e.g. from commissioning).
        library: the target library (same term names, coefficient layout and canonical units).
        reset_terms: terms whose coefficients do not carry over.

    Returns:
        The model on ``library``.
    """
    source = model.library
    if source.term_names != library.term_names or source.per_axis != library.per_axis:
        raise ValueError("transfer_model needs the same terms and coefficient layout in both libraries")
    if source.units != library.units:
        raise ValueError("transfer_model needs the same canonical units in both libraries")
    coefficients = model.coefficients.reshape(library.n_terms, -1).copy()
    active = model.active.copy()
    for name in reset_terms:
        k = library.index(name)
        coefficients[k] = 0.0
        active[k] = False
    return SindyModel(library, coefficients.reshape(-1), active=active, label=f"{model.label} (transferred)")
