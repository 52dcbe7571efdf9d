"""The discriminant solver: least-squares c K = r in the eigenwalker space (Troje 2002, eq. 5).

K holds the walkers' scores in the first k eigenwalkers (here one walker per row, ``scores``), r the
trait (±1 for sex, the value for weight and age, the mean rating for a rated scale). c is the
least-squares solution with an intercept: over all walkers of the space the scores are mean-free, so c
is exactly the seed's c and the intercept is mean(r); over a subset (walkers with a missing attribute
left out) the intercept keeps the predictions unbiased.

How well an axis predicts r:

- **R²** of the fit (with k = 15 and 80 walkers R² is about k / (n − 1) ≈ 0.19 for pure noise, which
  is why the permutation test matters);
- **leave-one-out**: each walker predicted by the fit to the others, computed exactly from the hat
  matrix, r̂₋ᵢ = rᵢ − eᵢ / (1 − hᵢᵢ); reported as the correlation of r̂₋ᵢ with r (and q² =
  1 − PRESS / SS_tot), and for sex as the classification accuracy of sign(r̂₋ᵢ). The eigenwalker space
  itself is fitted to all walkers' motion, never to r, so no label leaks into the held-out prediction;
- **permutation p-value**: r is permuted across walkers, c refitted and R² recomputed, a chunk of
  permutations at a time (R² of a permuted r is |Uᵀ r_π|² / SS_tot with U an orthonormal basis of
  the centred scores; the chunks draw from one generator in turn, so the result does not depend on
  the chunk size); p = (1 + #{R²_π ≥ R²}) / (1 + n_permutations).

What predicting new walkers needs (stored in each axis's ``prediction`` entry of axes.json, used by
:mod:`analysis.predict`):

- **interval** (continuous r): a jackknife prediction interval. The leave-one-out residuals
  eᵢ = rᵢ − r̂₋ᵢ are sorted and the interval of a new walker is [r̂ + e₍ₗ₎, r̂ + e₍ᵤ₎] with the order
  statistics l = ⌊(n+1)·0.025⌋ and u = ⌈(n+1)·0.975⌉ (clipped to 1 … n). A new residual exchangeable
  with the n leave-one-out ones falls inside with probability (u − l)/(n + 1), recorded as
  ``coverage`` (0.951 for n = 80); this is the jackknife interval of Barber, Candès, Ramdas &
  Tibshirani (2021), near its nominal coverage for a stable fit such as least squares with k ≪ n;
- **calibration** (sex): a Platt (1999) logistic calibration P(male) = 1 / (1 + exp(−(a + b f)))
  of the leave-one-out discriminant values f = r̂₋ᵢ, fitted by maximum likelihood to Platt's
  smoothed targets (N₊ + 1)/(N₊ + 2) for men and 1/(N₋ + 2) for women (which keeps a and b finite
  when the leave-one-out values separate the sexes perfectly). Fitting it to leave-one-out values,
  not to the in-sample fit, is what makes it honest for walkers the axis has not seen;
- **score_range**: the lowest and highest position of the training walkers along the axis, in
  population SDs, beyond which a prediction extrapolates the linear fit;
- **value_range** (rated scales only): [1, n_buttons], the range a mean rating can take.
  Predictions and interval ends are clipped to it (:mod:`analysis.predict`): the linear fit knows
  no bounds, but r does, so clipping only moves a prediction towards the true value and never
  lowers the interval's coverage. Attribute axes have none (``null``): a weight or an age has no
  bound that the data define.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from stimuli.axes import Axis, AxisPattern
from stimuli.records import AxisMetrics, Calibration, PredictionEntry, PredictionInterval
from stimuli.space import EigenwalkerSpace

from .validation import ValidationPlan, validate_axis


@dataclass
class DiscriminantFit:
    """Least-squares fit of r on the eigenwalker scores, with its leave-one-out predictions.

    Attributes
    ----------
    coefficients : ndarray, shape (k,)
    intercept : float
    fitted, loo_predictions : ndarray, shape (n,)
    r2, loo_r, loo_q2 : float
    loo_accuracy : float or None
        Fraction of walkers whose sign(r̂₋ᵢ) equals r, for a ±1 target; else None.
    held_out : ndarray, shape (n,), or None
        The headline held-out predictions when they are not ``loo_predictions`` (leave-one-group-out,
        set by :func:`make_axis`); None otherwise.
    """

    coefficients: np.ndarray
    intercept: float
    fitted: np.ndarray
    loo_predictions: np.ndarray
    r2: float
    loo_r: float
    loo_q2: float
    loo_accuracy: float | None
    held_out: np.ndarray | None = None

    @property
    def predictions(self) -> np.ndarray:
        """The headline held-out predictions (leave-one-group-out with groups, else leave-one-out)."""
        return self.loo_predictions if self.held_out is None else self.held_out


class AxisDataError(ValueError):
    """The data cannot give an axis: too few walkers with a value, or a target that does not vary.

    :func:`analysis.pipeline.fit_axes` reports such an axis as skipped; any other error propagates.
    """


def _centred_basis(scores: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal basis U of the centred scores' column space, with their SVD parts."""
    centred = scores - scores.mean(axis=0)
    u, s, vt = np.linalg.svd(centred, full_matrices=False)
    keep = s > s[0] * 1e-10 * max(centred.shape) if s.size and s[0] > 0 else np.zeros(0, bool)
    return u[:, keep], s[keep], vt[keep]


def _check(scores: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    scores = np.asarray(scores, dtype=float)
    target = np.asarray(target, dtype=float)
    if scores.ndim != 2 or target.shape != (scores.shape[0],):
        raise ValueError(f"scores must be (n, k) and target (n,); got {scores.shape} and "
                         f"{target.shape}.")
    if not (np.isfinite(scores).all() and np.isfinite(target).all()):
        raise ValueError("scores and target must be finite; leave walkers without a value out.")
    n, k = scores.shape
    if n < k + 3:
        raise AxisDataError(f"A discriminant over {k} components needs at least {k + 3} walkers "
                            f"(k + 3, for the leave-one-out predictions), but got {n}.")
    if np.ptp(target) == 0:
        raise AxisDataError("The target does not vary across the walkers; there is nothing to "
                            "fit.")
    return scores, target


def fit_discriminant(scores: np.ndarray, target: np.ndarray, *, binary: bool = False
                     ) -> DiscriminantFit:
    """Solve c K = r by least squares (with an intercept) and predict every walker left out.

    Parameters
    ----------
    scores : ndarray, shape (n, k)
        The walkers' eigenwalker scores (K transposed).
    target : ndarray, shape (n,)
        r.
    binary : bool
        r is ±1 (sex): also report the leave-one-out classification accuracy.

    Returns
    -------
    DiscriminantFit
    """
    scores, target = _check(scores, target)
    n = scores.shape[0]
    u, s, vt = _centred_basis(scores)
    mean_r = float(target.mean())
    centred_r = target - mean_r
    projection = u.T @ centred_r
    coefficients = vt.T @ (projection / s)
    intercept = mean_r - float(scores.mean(axis=0) @ coefficients)
    fitted = intercept + scores @ coefficients
    residual = target - fitted
    ss_total = float(centred_r @ centred_r)
    r2 = float(projection @ projection) / ss_total
    leverage = 1.0 / n + np.sum(u * u, axis=1)
    loo = target - residual / (1.0 - leverage)
    loo_r = float(np.corrcoef(loo, target)[0, 1]) if np.ptp(loo) > 0 else float("nan")
    loo_q2 = 1.0 - float(np.sum((target - loo) ** 2)) / ss_total
    accuracy = float(np.mean(np.sign(loo) == np.sign(target))) if binary else None
    return DiscriminantFit(coefficients, intercept, fitted, loo, r2, loo_r, loo_q2, accuracy)


PERMUTATION_CHUNK_VALUES = 2_000_000
"""Permuted target values held in memory at once (16 MB): the chunk is this / n_walkers rows."""


def permutation_test(scores: np.ndarray, target: np.ndarray, n_permutations: int,
                     rng: np.random.Generator, *, chunk_size: int | None = None,
                     groups: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """Permutation p-value of the fit's R² (r permuted across walkers, c refitted each time).

    With ``groups`` (walks of one person share a group), r is permuted *across groups*: r is split
    into each group's mean and the deviations from it, the group means are permuted among the
    groups and the deviations within each group. Walkers of one group keep sharing their value,
    as they do in the data; permuting single walkers would break that and make the null
    distribution of R² too narrow (p-values too small) whenever the groups differ in motion.

    Parameters
    ----------
    scores : ndarray, shape (n, k)
    target : ndarray, shape (n,)
    n_permutations : int
    rng : numpy.random.Generator
    chunk_size : int, optional
        Permutations drawn at a time (default: :data:`PERMUTATION_CHUNK_VALUES` / n). The result
        is the same for any chunk size; only the memory used changes.
    groups : ndarray, shape (n,), optional
        The group of each walker: permute across groups (see above).

    Returns
    -------
    p_value : float
        (1 + #{R²_π ≥ R²}) / (1 + n_permutations).
    null_r2 : ndarray, shape (n_permutations,)
        R² of every permutation.
    """
    scores, target = _check(scores, target)
    if n_permutations < 1:
        raise ValueError(f"n_permutations must be at least 1, got {n_permutations}.")
    u, _, _ = _centred_basis(scores)
    centred = target - target.mean()
    ss_total = float(centred @ centred)
    observed = float(np.sum((u.T @ centred) ** 2)) / ss_total
    if chunk_size is None:
        chunk_size = max(1, PERMUTATION_CHUNK_VALUES // centred.size)
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, got {chunk_size}.")
    null = np.empty(n_permutations)
    shuffle = None if groups is None else _group_shuffle(centred, groups)
    for start in range(0, n_permutations, chunk_size):
        rows = min(chunk_size, n_permutations - start)
        if shuffle is None:
            # Generator.permuted shuffles row after row, so chunks continue one stream exactly.
            permuted = rng.permuted(np.broadcast_to(centred, (rows, centred.size)), axis=1)
        else:
            permuted = np.array([shuffle(rng) for _ in range(rows)])
        null[start:start + rows] = np.sum((permuted @ u) ** 2, axis=1) / ss_total
    p_value = (1.0 + np.count_nonzero(null >= observed * (1 - 1e-12))) / (1.0 + n_permutations)
    return float(p_value), null


def _group_shuffle(values: np.ndarray, groups: np.ndarray):
    """A function of a generator that returns ``values`` permuted across groups: group means
    permuted among the groups, deviations from them within each group."""
    labels, index = np.unique(np.asarray(groups, dtype=str), return_inverse=True)
    if labels.size < 2:
        raise AxisDataError("A permutation across groups needs at least 2 groups, but all walkers "
                            "are in one.")
    means = np.bincount(index, weights=values) / np.bincount(index)
    deviations = values - means[index]
    slots = np.argsort(index, kind="stable")  # the positions of each group, group after group

    def shuffle(rng: np.random.Generator) -> np.ndarray:
        order = rng.permutation(labels.size)
        within = np.lexsort((rng.random(values.size), index))  # shuffled within each group
        out = means[order][index]
        out[slots] += deviations[within]
        return out

    return shuffle


INTERVAL_LEVEL = 0.95
"""Nominal coverage of the prediction intervals."""


def jackknife_interval(target: np.ndarray, loo_predictions: np.ndarray,
                       level: float = INTERVAL_LEVEL) -> PredictionInterval:
    """Offsets of the jackknife prediction interval from the leave-one-out residuals.

    Parameters
    ----------
    target, loo_predictions : ndarray, shape (n,)
        r and r̂₋ᵢ.
    level : float
        Nominal coverage, in (0, 1).

    Returns
    -------
    PredictionInterval
        ``low`` and ``high`` (to add to a prediction), the order statistics ``ranks`` (1-based),
        ``coverage`` = (u − l)/(n + 1) for an exchangeable new walker, ``level``, ``n``, and the
        leave-one-out ``rmse``.
    """
    residuals = np.sort(np.asarray(target, float) - np.asarray(loo_predictions, float))
    n = residuals.size
    low_rank = min(max(1, math.floor((n + 1) * (1 - level) / 2)), n)
    high_rank = max(min(n, math.ceil((n + 1) * (1 + level) / 2)), 1)
    return PredictionInterval(
        method="jackknife (leave-one-out residual order statistics)", level=level,
        low=float(residuals[low_rank - 1]), high=float(residuals[high_rank - 1]),
        ranks=(low_rank, high_rank), n=int(n), coverage=(high_rank - low_rank) / (n + 1),
        rmse=float(np.sqrt(np.mean(residuals ** 2))))


def platt_calibration(values: np.ndarray, male: np.ndarray) -> Calibration:
    """Platt's logistic calibration of discriminant values into a probability of "male".

    Parameters
    ----------
    values : ndarray, shape (n,)
        Discriminant values f (the leave-one-out r̂₋ᵢ of the sex axis, on its ±1 scale).
    male : ndarray of bool, shape (n,)

    Returns
    -------
    Calibration
        ``a``, ``b`` of P(male) = 1 / (1 + exp(−(a + b f))), the smoothed ``targets``, the counts,
        and on the training walkers' leave-one-out values the ``brier`` score, the ``log_loss`` and
        the ``accuracy`` of P > 0.5.

    Raises
    ------
    ValueError
        If there are not both men and women.
    """
    f = np.asarray(values, dtype=float)
    y = np.asarray(male, dtype=bool)
    n_male, n_female = int(y.sum()), int((~y).sum())
    if not (n_male and n_female):
        raise ValueError(f"A calibration needs men and women; got {n_male} men and {n_female} "
                         "women.")
    t_male, t_female = (n_male + 1) / (n_male + 2), 1 / (n_female + 2)
    t = np.where(y, t_male, t_female)
    design = np.column_stack([np.ones_like(f), f])

    a, b = (float(v) for v in _newton_logistic(design, t))
    p = expit(a + b * f)
    eps = 1e-15
    return Calibration(
        method="platt", input="leave-one-out discriminant value",
        formula="P(male) = 1 / (1 + exp(-(a + b * value)))", a=a, b=b, target_male=t_male,
        target_female=t_female, n_male=n_male, n_female=n_female,
        brier=float(np.mean((p - y) ** 2)),
        log_loss=float(-np.mean(np.where(y, np.log(p + eps), np.log(1 - p + eps)))),
        accuracy=float(np.mean((p > 0.5) == y)))


def _newton_logistic(design: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The θ minimising Σ log(1 + exp(zᵢ)) − tᵢ zᵢ, z = Xθ, by Newton's method with step halving.

    The loss is convex, so Newton's steps converge quadratically, to the last bits: the result is
    the same on every machine (a quasi-Newton solver stops at a gradient tolerance, where the
    parameters still differ by about 1e-9 between linear-algebra libraries).
    """

    def loss(theta: np.ndarray) -> float:
        z = design @ theta
        return float(np.sum(np.logaddexp(0.0, z) - target * z))

    theta = np.zeros(design.shape[1])
    current = loss(theta)
    for _ in range(100):
        p = expit(design @ theta)
        gradient = design.T @ (p - target)
        hessian = (design * (p * (1 - p))[:, None]).T @ design
        step = np.linalg.lstsq(hessian, gradient, rcond=None)[0]  # singular: constant values
        size = 1.0
        while loss(theta - size * step) > current and size > 1e-10:
            size /= 2
        theta = theta - size * step
        current = loss(theta)
        if np.max(np.abs(size * step)) <= 1e-14 * max(1.0, float(np.max(np.abs(theta)))):
            break
    return theta


def calibrated_probability(calibration: Calibration, values: np.ndarray) -> np.ndarray:
    """P(male) of discriminant values through a :func:`platt_calibration`."""
    return expit(calibration.a + calibration.b * np.asarray(values, dtype=float))


def prediction_entry(fit: DiscriminantFit, target: np.ndarray, scores: np.ndarray, sd: float,
                     *, binary: bool, value_range: tuple[float, float] | None = None,
                     held_out: np.ndarray | None = None) -> PredictionEntry:
    """The ``prediction`` entry of an axis: interval or calibration, the training range, and the
    range of r that predictions are clipped to (``value_range``, None for none).

    The interval and the calibration come from the held-out predictions: leave-one-out by default,
    or those of ``held_out`` (leave-one-group-out, for walkers of people the axis has not seen).
    """
    held_out = fit.loo_predictions if held_out is None else held_out
    projections = scores @ fit.coefficients / np.linalg.norm(fit.coefficients) / sd
    return PredictionEntry(
        value=("discriminant value intercept + scores · c, on the ±1 scale of r" if binary
               else "intercept + scores · c, in the axis's unit"
               + (", clipped to value_range" if value_range is not None else "")),
        score_range=(float(projections.min()), float(projections.max())),
        value_range=None if value_range is None else tuple(float(v) for v in value_range),
        interval=None if binary else jackknife_interval(target, held_out),
        calibration=platt_calibration(held_out, target > 0) if binary else None)


def axis_rng(seed: int, name: str) -> np.random.Generator:
    """The permutation generator of one axis: depends on the seed and the axis name only."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode("utf-8"))])


def make_axis(space: EigenwalkerSpace, scores: np.ndarray, target: np.ndarray, *, name: str,
              kind: str, target_text: str, unit: str, binary: bool = False,
              n_permutations: int = 1000, seed: int = 0, walker_ids=None,
              excluded: list[str] | None = None,
              value_range: tuple[float, float] | None = None,
              plan: ValidationPlan | None = None, rows: np.ndarray | None = None
              ) -> tuple[Axis, DiscriminantFit]:
    """Fit one axis: discriminant, direction V cᵀ/|V cᵀ|, population SD along it, metrics.

    Parameters
    ----------
    space : EigenwalkerSpace
    scores : ndarray, shape (n, k)
        Scores of the walkers used (a subset of the space's walkers when some lack r).
    target : ndarray, shape (n,)
    name, kind, target_text, unit : str
        As in :class:`stimuli.axes.Axis`.
    binary : bool
        r is ±1.
    n_permutations, seed : int
        Permutation test (0 permutations skips it).
    walker_ids : sequence of str, optional
        Ids of the walkers used, recorded in the metrics.
    excluded : list of str, optional
        Ids of the walkers left out (no value), recorded in the metrics.
    value_range : (float, float), optional
        The range r can take (a rated scale's [1, n_buttons]): predictions of new walkers are
        clipped to it. None (attributes): no bounds.
    plan : ValidationPlan, optional
        Cross-validate by walker and (if it has groups) by group, in the fixed and the refitted
        space (:mod:`analysis.validation`); with groups, the permutations go across groups and the
        intervals and calibration come from the leave-one-group-out predictions.
    rows : ndarray of int, optional
        With ``plan``: the rows of the walkers used among the space's walkers (default: all).

    Returns
    -------
    axis : Axis
    fit : DiscriminantFit
    """
    fit = fit_discriminant(scores, target, binary=binary)
    direction, sd = _direction_and_sd(space, scores, fit.coefficients)
    pattern = axis_pattern(space, scores, fit.coefficients)
    pattern.cosine = float(direction @ pattern.direction)
    validation, held_out, groups = (), fit.loo_predictions, None
    if plan is not None:
        rows = np.arange(scores.shape[0]) if rows is None else np.asarray(rows)
        try:
            validation, held_out = validate_axis(plan, scores, target, rows, binary=binary,
                                                 loo_predictions=fit.loo_predictions)
        except ValueError as err:
            raise AxisDataError(f"cross-validation is not possible: {err}") from None
        groups = None if plan.groups is None else plan.groups[rows]
        if plan.group is not None:
            fit.held_out = held_out
    p_value = None
    if n_permutations:
        p_value, _ = permutation_test(scores, target, n_permutations, axis_rng(seed, name),
                                      groups=groups)
    metrics = AxisMetrics(
        n_walkers=int(scores.shape[0]), n_components=int(scores.shape[1]), r2=fit.r2,
        loo_r=fit.loo_r, loo_q2=fit.loo_q2, loo_accuracy=fit.loo_accuracy,
        permutation_p=p_value, permutation_statistic="R2", n_permutations=int(n_permutations),
        seed=int(seed), target_mean=float(np.mean(target)),
        target_sd=float(np.std(target, ddof=1)),
        target_change_per_sd=sd * float(np.linalg.norm(fit.coefficients)),
        excluded_walkers=tuple(str(w) for w in excluded or ()),
        walker_ids=None if walker_ids is None else tuple(str(w) for w in walker_ids),
        validation=validation,
        groups=None if plan is None or plan.group is None else plan.group.column)
    axis = Axis(name=name, kind=kind, target=target_text, unit=unit,
                coefficients=fit.coefficients, intercept=fit.intercept, direction=direction,
                sd=sd, metrics=metrics,
                prediction=prediction_entry(fit, target, scores, sd, binary=binary,
                                            value_range=value_range, held_out=held_out),
                pattern=pattern)
    return axis, fit


def _direction_and_sd(space: EigenwalkerSpace, scores: np.ndarray, coefficients: np.ndarray
                      ) -> tuple[np.ndarray, float]:
    """The unit direction V xᵀ/|V xᵀ| of score-space coefficients x, and the SD of the walkers'
    projections on it."""
    norm = float(np.linalg.norm(coefficients))
    direction = space.components_.T @ coefficients / norm
    direction /= np.linalg.norm(direction)
    return direction, float(np.std(scores @ coefficients / norm, ddof=1))


def axis_pattern(space: EigenwalkerSpace, scores: np.ndarray, coefficients: np.ndarray
                 ) -> AxisPattern:
    """The pattern of a discriminant (Haufe et al. 2014): p = Cov(K) c over the walkers used.

    In walker space this is Cov(W) V cᵀ = V Λ cᵀ for the walkers the space was fitted to (their
    scores are uncorrelated, with variances Λ); for least squares it is also Cov(K, r), the
    covariance of each eigenwalker score with the trait. cᵀ Cov(K) c > 0, so the pattern points to
    the same end of the axis as the filter. ``cosine`` is left for the caller to set.
    """
    covariance = np.atleast_2d(np.cov(scores, rowvar=False, ddof=1))
    p = covariance @ coefficients
    direction, sd = _direction_and_sd(space, scores, p)
    return AxisPattern(coefficients=p, direction=direction, sd=sd, cosine=float("nan"))
