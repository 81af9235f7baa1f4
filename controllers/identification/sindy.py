"""Batch SINDy, and the shared QR reduction that model selection (:mod:`controllers.identification.selection`)
fits every library subset with.

The natural acceleration is regressed on the candidate library (see :mod:`controllers.kernel.library`):
``a = Theta(x) xi``, with the states and accelerations converted from SI to canonical units at the
boundary, so that coefficients are of order one and comparable with their theoretical values.

Two tools live here:

* :class:`BatchSindy`, a PySINDy-like estimator doing sequentially thresholded least squares (STLSQ)
  with optional ridge. The threshold is physical: a term (or a term-axis coefficient, in the per-axis
  library) is dropped when its RMS contribution ``|xi_k| * rms(|f_k|)`` to the acceleration over the
  fitted data is below ``threshold`` [m/s^2].
* :func:`~controllers.identification.selection.select_model` (its own module) fits every non-empty subset
  of the library terms (31 for five terms) and picks the *simplest* candidate whose held-out prediction
  error is within a tolerance of the best and whose column-scaled regression matrix is well conditioned.

Both reduce the tall regression problem once: a Householder QR of the column-scaled ``[Theta | y]``
(``3N x (K+1)``) gives an upper-triangular ``R`` with ``||Theta_S xi - y|| = ||R[:, S] xi - R[:, y]||``
for *any* column subset ``S`` (Q is orthonormal). Each subset fit is then a ``(K+1) x |S|`` problem, so
all 31 subsets of 24,000 samples cost one QR plus microseconds each, with the backward stability of QR
(the normal equations would square the condition number, which reaches 1e7 in the cases of interest).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import cast

import numpy as np

from controllers.kernel.library import CandidateLibrary, SindyModel

__all__ = [
    "IdentificationError",
    "NotFittedError",
    "ConvergenceWarning",
    "BatchSindy",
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
    times_si: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate SI arrays and return (term fields (N, n_terms, 3), accelerations (N, 3)), canonical units.

    ``known_accelerations_si`` (e.g. the commanded thrust acceleration) is subtracted from the measured
    acceleration, so only the natural acceleration is regressed. ``times_si`` (N,) [s since the library
    epoch] are required by a time-dependent library (see :mod:`controllers.kernel.library`).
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
    times = None
    if times_si is not None:
        t_si = np.asarray(times_si, dtype=float)
        if t_si.shape != (states.shape[0],):
            raise ValueError(f"times_si must have shape ({states.shape[0]},) [s], got {t_si.shape}")
        times = t_si / units.time_unit
    return library.evaluate(units.state_to_canonical(states), times), units.acceleration_to_canonical(accel)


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
        groups: the independent blocks of the problem, ``(columns, R factor)`` each: one for the shared
            library (all columns), one per axis for the per-axis library (its columns 3k + i); the R factor
            of a block has the block's y as last column. Residual sums of squares split over the blocks,
            which the significance tests of :func:`select_model` weigh by each block's own noise.
    """

    r: np.ndarray
    column_norms: np.ndarray
    excited: np.ndarray
    n_rows: int
    groups: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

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
            groups = ((np.arange(k), r),)
            return cls(r=r, column_norms=norms, excited=excited, n_rows=3 * n, groups=groups)
        norms, excited = cls._column_scale(np.linalg.norm(fields, axis=0).reshape(-1))  # index 3k + i
        stacked = np.zeros((3 * (k + 1), 3 * k + 1))
        blocks = []
        for i in range(3):
            cols = np.arange(i, 3 * k, 3)
            block = np.column_stack([fields[:, :, i] / norms[cols], accelerations[:, i]])
            r_i = _r_factor(block)
            rows = slice(i * (k + 1), i * (k + 1) + r_i.shape[0])
            stacked[rows, cols] = r_i[:, :-1]
            stacked[rows, -1] = r_i[:, -1]
            blocks.append((cols, r_i))
        return cls(r=_r_factor(stacked), column_norms=norms, excited=excited, n_rows=3 * n, groups=tuple(blocks))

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

    def group_residual_sums(self, columns: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
        """The residual sum of squares of each block (see ``groups``); they add up to the total."""
        full = np.zeros(self.r.shape[1] - 1)
        full[columns] = coefficients * self.column_norms[columns]
        out = np.empty(len(self.groups))
        for g, (cols, r) in enumerate(self.groups):
            residual = r[:, :-1] @ full[cols] - r[:, -1]
            out[g] = residual @ residual
        return out

    def without(self, columns: np.ndarray) -> _ReducedProblem:
        """The same problem with ``columns`` treated as not excited (kept at zero)."""
        excited = self.excited.copy()
        excited[columns] = False
        return replace(self, excited=excited)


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
        times_si: np.ndarray | None = None,
    ) -> BatchSindy:
        """Identify the model from SI samples.

        Args:
            states_si: (N, 6) positions [m] and velocities [m/s].
            accelerations_si: (N, 3) measured accelerations [m/s^2].
            known_accelerations_si: (N, 3) known accelerations (thrust) to subtract first [m/s^2].
            theory: optional theoretical coefficients, attached to the model for printouts.
            times_si: (N,) sample times [s since the library epoch]; required by a time-dependent library.

        Returns:
            self
        """
        fields, accelerations = _canonical_data(
            self.library, states_si, accelerations_si, known_accelerations_si, times_si
        )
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

    def predict(self, states_si: np.ndarray, times_si: np.ndarray | None = None) -> np.ndarray:
        """Model acceleration [m/s^2] (N, 3) at SI states (N, 6) (and times [s], for a time-dependent library)."""
        if not hasattr(self, "model_"):
            raise NotFittedError("BatchSindy.predict called before fit()")
        return self.model_.predict_si(np.atleast_2d(states_si), times_si)


# --------------------------------------------------------------------------------------------------
# Multi-criteria model selection
# --------------------------------------------------------------------------------------------------
#: Physical priority of the library terms, stated once: central gravity first, then the lowest degree of
#: the perturbation (J2, drag, J3), and the dummy (no physics) last. It only breaks ties between candidates
#: that the data cannot tell apart (see :func:`select_model`). Terms not listed rank after these, by name.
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
        times_si: np.ndarray | None = None,
    ) -> TermProjection:
        """Project ``accelerations_si`` (N, 3) [m/s^2] onto ``term``'s field at ``states_si`` (N, 6).

        Args:
            library: the library holding the term (shared-coefficient layout is used).
            term: the term name, e.g. ``"drag"``.
            states_si: (N, 6) states [m, m/s].
            accelerations_si: (N, 3) the acceleration to project, e.g. the truth's drag [m/s^2].
            weights: optional (N,) non-negative sample weights.
            times_si: (N,) sample times [s since the library epoch]; required by a time-dependent library.
        """
        units = library.units
        times = None if times_si is None else units.time_to_canonical(np.asarray(times_si, dtype=float))
        fields = library.evaluate(units.state_to_canonical(np.asarray(states_si, dtype=float)), times)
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
