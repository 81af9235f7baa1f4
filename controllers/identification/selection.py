"""Multi-criteria model selection over library subsets (:func:`select_model`).

Every non-empty subset of the library terms (31 for five terms) is fitted with the shared QR reduction of
:mod:`controllers.identification.sindy` (one Householder QR of the column-scaled ``[Theta | y]``, then a
``(K+1) x |S|`` problem per subset), and the *simplest* candidate is picked whose held-out prediction error
is within a tolerance of the best (``rule = "tolerance"``) or that nested F tests cannot reduce further
(``rule = "significance"``), among those whose column-scaled regression matrix is well conditioned. The full
table is returned as data (:class:`SelectionResult`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import f as f_distribution

from controllers.identification.sindy import (
    IdentificationError,
    _canonical_data,
    _ReducedProblem,
    _rms_error_si,
    _term_columns,
)
from controllers.kernel.library import CandidateLibrary, SindyModel

__all__ = [
    "SelectionConfig",
    "NoiseEstimate",
    "TERM_PRIORITY",
    "SELECTION_RULES",
    "CandidateResult",
    "SelectionResult",
    "select_model",
]

TERM_PRIORITY: tuple[str, ...] = ("gravity", "j2", "drag", "j3", "dummy")

#: ``significance``: nested-model F-tests against the noise estimated from the data (the default);
#: ``tolerance``: the first rule, a relative tolerance on the held-out error (kept for comparison).
SELECTION_RULES: tuple[str, ...] = ("significance", "tolerance")


@dataclass(frozen=True)
class SelectionConfig:
    """Criteria for :func:`select_model`.

    Attributes:
        error_tolerance: ``rule="tolerance"`` only: a candidate is as good as the best when its held-out RMS
            error is at most ``best * (1 + error_tolerance) + absolute_error_tolerance`` (dimensionless).
        absolute_error_tolerance: ``rule="tolerance"`` only: additive error slack [m/s^2].
        condition_bound: largest admissible condition number of the column-scaled regression matrix.
        holdout_fraction: the final fraction of the samples (in time order) held out for validation;
            a contiguous block tests extrapolation along the orbit, which random rows would not. The
            significance tests use the training block only, so the held-out error stays an independent check.
        max_terms: only consider subsets with at most this many terms (None: all).
        rule: one of :data:`SELECTION_RULES`.
        significance: ``rule="significance"``: the level alpha of every F-test (a term enters, an axis is
            excited, a candidate is rejected as missing a term only when the test's p-value is below it).
        term_priority: the tie-break order (default :data:`TERM_PRIORITY`).
    """

    error_tolerance: float = 0.05
    absolute_error_tolerance: float = 0.0
    condition_bound: float = 1e4
    holdout_fraction: float = 0.25
    max_terms: int | None = None
    rule: str = "significance"
    significance: float = 1e-3
    term_priority: tuple[str, ...] = TERM_PRIORITY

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
        if self.rule not in SELECTION_RULES:
            raise ValueError(f"rule must be one of {', '.join(SELECTION_RULES)}, got {self.rule!r}")
        if not 0.0 < self.significance < 1.0:
            raise ValueError(f"significance must be in (0, 1), got {self.significance!r}")
        object.__setattr__(self, "term_priority", tuple(self.term_priority))

    def priority_key(self, terms: Sequence[str]) -> tuple[tuple[int, str], ...]:
        """Sort key of a subset: its terms' ranks in ``term_priority``, best first, compared in turn."""
        order = {name: i for i, name in enumerate(self.term_priority)}
        return tuple(sorted((order.get(t, len(order)), t) for t in terms))


@dataclass(frozen=True)
class NoiseEstimate:
    """The noise the significance tests weigh residual differences by, estimated from the training data.

    One entry per independent block of the regression: one for the shared library, x/y/z for the per-axis
    library. The reference is the largest model (every excited column): its residual is the smallest, so
    its variance is the least biased by missing terms (as for Mallows' C_p).

    Attributes:
        sigma: residual standard deviation per scalar equation of the reference model [m/s^2].
        correlation_time: integrated autocorrelation time of those residuals [samples], at least 1
            (Geyer's initial monotone sequence). Navigation estimates and systematic model error are correlated in
            time; N correlated samples carry the information of N / correlation_time independent ones.
        effective_rows: the block's equations divided by its correlation time.
        denominator_dof: degrees of freedom of the F-tests' denominator (effective rows - reference size).
    """

    sigma: tuple[float, ...]
    correlation_time: tuple[float, ...]
    effective_rows: tuple[float, ...]
    denominator_dof: float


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
        p_value: ``rule="significance"``: the smallest p-value of the F-tests of this candidate against the
            larger candidates containing it (small: the data need a term it lacks); nan without a larger one.
    """

    terms: tuple[str, ...]
    model: SindyModel
    heldout_error: float
    training_error: float
    condition_number: float
    selected: bool
    rejection: str
    p_value: float = math.nan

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
            candidates if none is well conditioned).
        noise: ``rule="significance"``: the estimated noise the tests used (None for ``tolerance``).
        unexcited_axes: axes whose data the regressors do not explain significantly ("x", "y", "z"; per-axis
            library only); their coefficients are unidentifiable and kept at zero.
        indistinguishable: the candidates of the selected size that the data could not tell apart from the
            selected one, itself included, best physical priority first; more than one means the choice
            among them was made by :data:`TERM_PRIORITY`, not by the data.
        indistinguishable_condition_number: condition number of the union of their columns (why the data
            cannot separate them: 2.6e7 for gravity against J2 on an equatorial circle); that of the selected
            candidate alone when it is unique.
    """

    candidates: tuple[CandidateResult, ...]
    config: SelectionConfig
    best_heldout_error: float
    noise: NoiseEstimate | None = None
    unexcited_axes: tuple[str, ...] = ()
    indistinguishable: tuple[tuple[str, ...], ...] = ()
    indistinguishable_condition_number: float = math.nan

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

    @property
    def tie_broken_by_priority(self) -> bool:
        """True when several candidates fitted equally well and physical priority chose among them."""
        return len(self.indistinguishable) > 1

    def candidate(self, *terms: str) -> CandidateResult:
        """The candidate with exactly these terms (any order)."""
        wanted = set(terms)
        for candidate in self.candidates:
            if set(candidate.terms) == wanted:
                return candidate
        raise KeyError(f"no candidate with terms {sorted(wanted)}")

    def summary(self) -> str:
        """One paragraph: the rule, the noise it judged by, unexcited axes and the tie, if any."""
        c = self.config
        if self.noise is None:
            return (
                f"rule: tolerance (held-out error within {c.error_tolerance:g} of the best), "
                f"cond <= {c.condition_bound:g}"
            )
        sigma = ", ".join(f"{s:.3g}" for s in self.noise.sigma)
        tau = ", ".join(f"{t:.3g}" for t in self.noise.correlation_time)
        lines = [
            f"rule: significance (F-tests at alpha = {c.significance:g}), cond <= {c.condition_bound:g}; "
            f"noise sigma [{sigma}] m/s^2, correlation time [{tau}] samples, "
            f"{self.noise.denominator_dof:.4g} effective degrees of freedom"
        ]
        if self.unexcited_axes:
            lines.append(f"not excited (no significant signal): {', '.join(self.unexcited_axes)} axis")
        if self.tie_broken_by_priority:
            names = " | ".join("+".join(t) for t in self.indistinguishable)
            lines.append(
                f"indistinguishable within the noise: {names} (cond of their union "
                f"{self.indistinguishable_condition_number:.3g}); chosen by physical priority"
            )
        return "\n".join(lines)

    def table(self, precision: int = 6) -> str:
        """A readable table: terms, coefficients, errors, condition number, p-value, verdict."""
        names = self.candidates[0].model.library.coefficient_names
        head = f"{'terms':<28} {'held-out [m/s^2]':>16} {'cond':>9} {'p':>8}  " + " ".join(f"{n:>13}" for n in names)
        lines = [head, "-" * len(head)]
        for c in self.candidates:
            coefs = " ".join(f"{v:>13.{precision}g}" if v != 0.0 else f"{'.':>13}" for v in c.model.coefficients)
            verdict = "SELECTED" if c.selected else c.rejection
            lines.append(
                f"{'+'.join(c.terms):<28} {c.heldout_error:>16.4e} {c.condition_number:>9.2e} {c.p_value:>8.2g}  "
                f"{coefs}  {verdict}"
            )
        lines.append(self.summary())
        return "\n".join(lines)


def _integrated_time(residuals: np.ndarray) -> float:
    """Integrated autocorrelation time [samples] of residual series (N, m), autocovariances pooled over m.

    tau = 1 + 2 sum_k rho_k, with Geyer's initial monotone sequence estimator (C. J. Geyer, "Practical Markov
    chain Monte Carlo", Statistical Science 7, 1992): the sums of adjacent pairs rho_2j + rho_2j+1 are
    added while they stay positive, made non-increasing. White noise gives 1. Unlike a fixed or Sokal window,
    it keeps the whole positive lobe of an oscillating autocorrelation: a systematic model error that repeats
    every orbit is correlated over about a quarter orbit, not over the few samples its first zero suggests.
    """
    e = residuals - residuals.mean(axis=0)
    n = e.shape[0]
    spectrum = np.fft.rfft(e, 2 * n, axis=0)
    acov = np.fft.irfft(spectrum * np.conj(spectrum), axis=0)[:n].sum(axis=1)
    if not acov[0] > 0.0:
        return 1.0
    rho = acov / acov[0]
    pairs = rho[: 2 * (n // 2)].reshape(-1, 2).sum(axis=1)
    negative = np.flatnonzero(pairs <= 0.0)
    pairs = pairs[: negative[0] if negative.size else pairs.size]
    tau = 2.0 * float(np.minimum.accumulate(pairs).sum()) - 1.0
    return min(max(tau, 1.0), float(n))


class _SignificanceTests:
    """Nested-model F-tests on the training block, weighed by the noise estimated from its residuals.

    For candidates S inside T (T has dp more excited columns), the statistic is

        F = sum_g (RSS_g(S) - RSS_g(T)) / (sigma_g^2 tau_g) / dp  ~  F(dp, nu)

    over the blocks g (one, or one per axis), with the residual variance sigma_g^2 and correlation time tau_g
    of the reference (largest) model and nu its effective residual degrees of freedom. For white noise
    (tau = 1) this is the classical extra-sum-of-squares F-test; tau deflates the statistic of correlated
    data to the information it carries (N / tau independent samples).
    """

    def __init__(self, problem: _ReducedProblem, fields: np.ndarray, accelerations: np.ndarray, per_axis: bool):
        self.problem = problem
        self.reference_columns = np.flatnonzero(problem.excited)
        solution, _, _ = problem.solve(self.reference_columns)
        self.reference_solution = solution
        self.reference_rss = problem.group_residual_sums(self.reference_columns, solution)
        coefficients = np.zeros(problem.r.shape[1] - 1)
        coefficients[self.reference_columns] = solution
        n, k, _ = fields.shape
        matrix = coefficients.reshape(k, 3) if per_axis else np.repeat(coefficients[:, None], 3, axis=1)
        residuals = accelerations - np.einsum("nkj,kj->nj", fields, matrix)
        series = [residuals[:, [i]] for i in range(3)] if per_axis else [residuals]
        self.columns_per_group = [np.intersect1d(cols, self.reference_columns) for cols, _ in problem.groups]
        rows = [n * s.shape[1] for s in series]
        # Round-off floor: QR residuals of data with no noise at all are ~eps |y|, not 0.
        floor = (64.0 * np.finfo(float).eps) ** 2 * max(float(accelerations.var()), 1e-300)
        self.variance = np.array(
            [
                max(rss / max(m - c.size, 1), floor)
                for rss, m, c in zip(self.reference_rss, rows, self.columns_per_group, strict=True)
            ]
        )
        self.tau = np.array([_integrated_time(s) for s in series])
        self.rows = np.array(rows, dtype=float)
        targets = [accelerations[:, [i]] for i in range(3)] if per_axis else [accelerations]
        self.target_tau = np.array([_integrated_time(t) for t in targets])
        self.effective_rows = np.array(rows) / self.tau
        self.denominator_dof = max(float(self.effective_rows.sum()) - self.reference_columns.size, 1.0)

    def axis_p_values(self) -> np.ndarray:
        """Per-axis library: p-value of 'axis i carries no more signal than the noise of the other axes'.

        The statistic is the variance ratio ``(|y_i|^2 / N) / sigma_other^2`` of the axis's targets to the
        pooled residual variance of the other axes, ~ F(N / tau_i, nu_other) under that null (tau_i: the
        correlation time of the targets). It judges the targets, not a regression on the axis: on an
        equatorial orbit the z regressors of navigation estimates (z / r^3 of a z estimate that is only
        noise) are correlated with the z acceleration estimate through the filter itself, so a regression
        would find a "signal" that the physics does not have.
        """
        n_groups = len(self.problem.groups)
        out = np.ones(n_groups)
        if n_groups < 2:
            return out
        for g, (_, r) in enumerate(self.problem.groups):
            if self.columns_per_group[g].size == 0:
                continue
            others = [h for h in range(n_groups) if h != g]
            dof_other = sum(max(self.effective_rows[h] - self.columns_per_group[h].size, 1.0) for h in others)
            noise = sum(self.reference_rss[h] for h in others) / sum(
                max(self.rows[h] - self.columns_per_group[h].size, 1) for h in others
            )
            target = r[:, -1]
            ratio = float(target @ target) / self.rows[g] / max(noise, self.variance[g] * 1e-300)
            out[g] = float(f_distribution.sf(ratio, self.rows[g] / self.target_tau[g], dof_other))
        return out

    def p_value(
        self, rss_small: np.ndarray, rss_big: np.ndarray, extra_columns: int, rows: np.ndarray | None = None
    ) -> float:
        """p-value of 'the extra columns of the bigger model explain nothing beyond the noise'.

        ``rows``: equations per block of the data the sums come from (default: the training block's).
        """
        if extra_columns <= 0:
            return 1.0
        effective = self.effective_rows if rows is None else rows / self.tau
        dof = max(float(effective.sum()) - self.reference_columns.size, 1.0)
        statistic = float(np.sum(np.maximum(rss_small - rss_big, 0.0) / (self.variance * self.tau))) / extra_columns
        return float(f_distribution.sf(statistic, extra_columns, dof))

    def noise(self, library: CandidateLibrary) -> NoiseEstimate:
        unit = library.units.acceleration_unit
        return NoiseEstimate(
            sigma=tuple(float(math.sqrt(v) * unit) for v in self.variance),
            correlation_time=tuple(float(t) for t in self.tau),
            effective_rows=tuple(float(m) for m in self.effective_rows),
            denominator_dof=self.denominator_dof,
        )


@dataclass
class _Fit:
    subset: tuple[int, ...]
    terms: tuple[str, ...]
    columns: np.ndarray
    coefficients: np.ndarray
    heldout_error: float
    training_error: float
    condition: float
    group_rss: np.ndarray = field(default_factory=lambda: np.zeros(0))
    heldout_group_rss: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_excited: int = 0
    p_value: float = math.nan
    worst_extension: tuple[str, ...] = ()


def select_model(
    library: CandidateLibrary,
    states_si: np.ndarray,
    accelerations_si: np.ndarray,
    config: SelectionConfig = SelectionConfig(),
    known_accelerations_si: np.ndarray | None = None,
    theory: np.ndarray | None = None,
    times_si: np.ndarray | None = None,
) -> SelectionResult:
    """Fit every subset of the library terms and select the simplest one the data support.

    Every non-empty subset (up to ``config.max_terms`` terms) is fitted on the training block (the first
    ``1 - holdout_fraction`` of the samples) and scored on the held-out block. With ``rule="significance"``
    (the default), in order:

    1. **Noise.** The largest model (every excited column) is fitted; its residual variance and integrated
       autocorrelation time, per block (per axis in the per-axis library), are the noise the tests judge by.
    2. **Excitation** (per-axis library). An axis whose regressors explain no significant part of its data
       (F-test of all its coefficients against zero at level ``significance``) is not excited: its
       coefficients are unidentifiable and kept at zero (the z axis of an equatorial orbit, also when
       navigation noise makes its data nonzero).
    3. **Adequacy.** A candidate is adequate when no larger candidate containing it (nor the largest model)
       fits significantly better: F-test of the extra terms at level ``significance``. So a term enters only
       when the data make it significant.
    4. **Conditioning.** The condition number of the column-scaled training matrix must not exceed
       ``condition_bound`` (otherwise the split between collinear terms is arbitrary).
    5. **Parsimony, then physical priority.** The fewest terms wins. The adequate candidates of that size
       all fit as well as the data can tell (none is beaten by their union), so the data cannot choose
       among them: :data:`TERM_PRIORITY` does, and the result reports them as ``indistinguishable``
       together with the condition number of their union.

    ``rule="tolerance"`` applies the first rule instead: the fewest terms whose held-out error is within
    ``error_tolerance`` (relative) plus ``absolute_error_tolerance`` of the best well-conditioned one.

    Args:
        library: the candidate library (shared or per-axis).
        states_si: (N, 6) time-ordered states [m, m/s].
        accelerations_si: (N, 3) measured accelerations [m/s^2].
        config: selection criteria.
        known_accelerations_si: (N, 3) known (thrust) accelerations to subtract [m/s^2].
        theory: theoretical coefficients to attach to every candidate model (for printouts).
        times_si: (N,) sample times [s since the library epoch]; required by a time-dependent library.

    Returns:
        The table of all candidates with the chosen one flagged.
    """
    fields, accelerations = _canonical_data(library, states_si, accelerations_si, known_accelerations_si, times_si)
    n_samples = fields.shape[0]
    n_train = round(n_samples * (1.0 - config.holdout_fraction))
    if n_train < library.n_coefficients or n_samples - n_train < 1:
        raise IdentificationError(
            f"{n_samples} samples are too few for {library.n_coefficients} coefficients with "
            f"holdout_fraction={config.holdout_fraction}"
        )
    train = _ReducedProblem.from_fields(fields[:n_train], accelerations[:n_train], library.per_axis)
    heldout = _ReducedProblem.from_fields(fields[n_train:], accelerations[n_train:], library.per_axis)

    tests: _SignificanceTests | None = None
    unexcited_axes: tuple[str, ...] = ()
    if config.rule == "significance":
        tests = _SignificanceTests(train, fields[:n_train], accelerations[:n_train], library.per_axis)
        if library.per_axis:
            quiet = [g for g, p in enumerate(tests.axis_p_values()) if p >= config.significance]
            quiet = [g for g in quiet if tests.columns_per_group[g].size > 0]
            if quiet:
                unexcited_axes = tuple("xyz"[g] for g in quiet)
                train = train.without(np.concatenate([train.groups[g][0] for g in quiet]))
                tests = _SignificanceTests(train, fields[:n_train], accelerations[:n_train], library.per_axis)

    max_terms = library.n_terms if config.max_terms is None else min(config.max_terms, library.n_terms)
    fits: list[_Fit] = []
    for size in range(1, max_terms + 1):
        for subset in itertools.combinations(range(library.n_terms), size):
            columns = _term_columns(library, subset)
            solution, rss, condition = train.solve(columns)
            coefficients = np.zeros(library.n_coefficients)
            coefficients[columns] = solution
            fits.append(
                _Fit(
                    subset=subset,
                    terms=tuple(library.term_names[k] for k in subset),
                    columns=columns,
                    coefficients=coefficients,
                    heldout_error=_rms_error_si(
                        library, heldout.residual_sum_of_squares(columns, solution), heldout.n_rows
                    ),
                    training_error=_rms_error_si(library, rss, train.n_rows),
                    condition=condition,
                    group_rss=train.group_residual_sums(columns, solution),
                    heldout_group_rss=heldout.group_residual_sums(columns, solution),
                    n_excited=int(train.excited[columns].sum()),
                )
            )
    # The reference error is the best *well-conditioned* fit: an ill-conditioned subset can reach a lower
    # error by splitting nearly collinear terms arbitrarily, which no physical model could match.
    admissible = [f.heldout_error for f in fits if f.condition <= config.condition_bound]
    best = min(admissible) if admissible else min(f.heldout_error for f in fits)
    if tests is None:
        chosen, ties, reasons = _choose_by_tolerance(fits, config, best)
    else:
        heldout_reference = heldout.group_residual_sums(tests.reference_columns, tests.reference_solution)
        heldout_rows = np.full(len(heldout.groups), heldout.n_rows / len(heldout.groups))
        chosen, ties, reasons = _choose_by_significance(
            fits, config, tests, library.term_names, heldout_reference, heldout_rows
        )
    tie_condition = math.nan
    if chosen is not None:
        union = _term_columns(library, sorted({k for f in ties for k in f.subset}))
        tie_condition = train.solve(union)[2]
    fits.sort(key=lambda f: (len(f.terms), f.heldout_error))
    candidates = []
    for f in fits:
        model = SindyModel(library, f.coefficients, theory=theory, label="+".join(f.terms))
        candidates.append(
            CandidateResult(
                f.terms,
                model,
                f.heldout_error,
                f.training_error,
                f.condition,
                f is chosen,
                reasons.get(id(f), ""),
                f.p_value,
            )
        )
    return SelectionResult(
        tuple(candidates),
        config,
        best,
        noise=None if tests is None else tests.noise(library),
        unexcited_axes=unexcited_axes,
        indistinguishable=tuple(f.terms for f in ties),
        indistinguishable_condition_number=tie_condition,
    )


def _choose_by_tolerance(
    fits: list[_Fit], config: SelectionConfig, best: float
) -> tuple[_Fit | None, list[_Fit], dict[int, str]]:
    """The first rule: fewest terms, then lowest held-out error, within the error tolerance of the best."""
    limit = best * (1.0 + config.error_tolerance) + config.absolute_error_tolerance
    ordered = sorted(fits, key=lambda f: (len(f.terms), f.heldout_error))
    chosen = next((f for f in ordered if f.condition <= config.condition_bound and f.heldout_error <= limit), None)
    reasons = {}
    for f in fits:
        if f is chosen:
            continue
        if f.condition > config.condition_bound:
            reasons[id(f)] = f"ill-conditioned ({f.condition:.2g} > {config.condition_bound:.2g})"
        elif f.heldout_error > limit:
            reasons[id(f)] = f"error {f.heldout_error / best:.3g}x best (limit {limit / best:.3g}x)"
        else:
            reasons[id(f)] = "a simpler or better adequate candidate exists"
    return chosen, [] if chosen is None else [chosen], reasons


def _choose_by_significance(
    fits: list[_Fit],
    config: SelectionConfig,
    tests: _SignificanceTests,
    term_names: Sequence[str],
    heldout_reference: np.ndarray,
    heldout_rows: np.ndarray,
) -> tuple[_Fit | None, list[_Fit], dict[int, str]]:
    """Adequacy by nested F-tests, then conditioning, parsimony and physical priority (see select_model)."""
    reference_terms = tuple(term_names)
    for f in fits:
        supersets = [g for g in fits if len(g.subset) > len(f.subset) and set(f.subset) < set(g.subset)]
        tested = [(g.group_rss, g.heldout_group_rss, g.n_excited, g.terms) for g in supersets]
        tested.append((tests.reference_rss, heldout_reference, tests.reference_columns.size, reference_terms))
        n_tests = sum(1 for *_, n_excited, _ in tested if n_excited > f.n_excited)
        for rss, heldout_rss, n_excited, terms in tested:
            # Replicated significance: the extra terms must explain significantly more than the noise both on
            # the data they were fitted to and on the held-out block they never saw (Cox's data splitting).
            p = max(
                tests.p_value(f.group_rss, rss, n_excited - f.n_excited),
                tests.p_value(f.heldout_group_rss, heldout_rss, n_excited - f.n_excited, heldout_rows),
            )
            # Bonferroni: the smallest of n_tests p-values, times n_tests, is a valid p-value of the family.
            p = min(1.0, p * n_tests)
            if n_excited > f.n_excited and not (p >= f.p_value):  # also replaces the initial nan
                f.p_value = p
                f.worst_extension = tuple(t for t in terms if t not in f.terms)
    eligible = [
        f
        for f in fits
        if f.condition <= config.condition_bound and not (f.p_value < config.significance)  # nan: nothing larger
    ]
    if not eligible:
        # Every well-conditioned candidate lacks a significant term (noise-free data, where round-off is the
        # "noise"; or a library that cannot represent the data): take the one the tests reject least.
        conditioned = [f for f in fits if f.condition <= config.condition_bound]
        chosen = min(
            conditioned,
            key=lambda f: (-f.p_value, len(f.terms), config.priority_key(f.terms)),
            default=None,
        )
        ties = [] if chosen is None else [chosen]
    else:
        size = min(len(f.terms) for f in eligible)
        ties = sorted((f for f in eligible if len(f.terms) == size), key=lambda f: config.priority_key(f.terms))
        chosen = ties[0]
    reasons = {}
    for f in fits:
        if f is chosen:
            continue
        if f.condition > config.condition_bound:
            reasons[id(f)] = f"ill-conditioned ({f.condition:.2g} > {config.condition_bound:.2g})"
        elif f.p_value < config.significance and not eligible:
            reasons[id(f)] = f"lacks {'+'.join(f.worst_extension)} (p = {f.p_value:.2g}); no candidate is adequate"
        elif f.p_value < config.significance:
            reasons[id(f)] = f"lacks {'+'.join(f.worst_extension)} (p = {f.p_value:.2g} < {config.significance:g})"
        elif chosen is not None and f in ties:
            reasons[id(f)] = f"indistinguishable from {'+'.join(chosen.terms)}; lower physical priority"
        else:
            reasons[id(f)] = "a simpler adequate candidate exists"
    return chosen, ties, reasons


# --------------------------------------------------------------------------------------------------
# Reference values for identified coefficients
# --------------------------------------------------------------------------------------------------
