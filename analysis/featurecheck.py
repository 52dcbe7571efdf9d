"""A per-feature range check: bodies and gaits unlike every training walker's.

The distance and the residual of :mod:`analysis.extrapolation` are global: a walker far out on one
feature but average otherwise is not flagged by them. The CMU BVH walkers are such walkers: their
shared skeleton has 229 mm between the shoulder joints, against 307–440 mm in the default
population, and everything else is average. This check looks at each gait feature of
:func:`analysis.describe.gait_features` on its own (the phases left out, being circular): height,
shoulder and hip width, their ratio, sways, elbow distance, bounce, gait frequency and pelvic
obliquity. Every feature but height is measured on the walker scaled to the training walkers' mean
height (:mod:`stimuli.size`): its proportions and its size-free motion, so that a short walker's
shoulders are compared with those of walkers of its height, and height is checked on its own (not
at all when the space normalises size, which makes height irrelevant to the axes).

For each feature, the training walkers' values are made near-normal by a Box-Cox transform of the
value over the training walkers' median s, y = ((x/s)^λ − 1)/λ (log(x/s) for λ = 0), with λ
fitted to them by maximum likelihood and kept within [−3, 3]. The features are positive; amplitudes
near zero, such as a small pelvic obliquity, are skewed, and a log would stretch their small end;
dividing by s keeps the transform well conditioned for a narrow feature such as height, and the
bound keeps a few walkers from choosing an extreme λ.

A walker's transformed value y is compared with the n training walkers' mean m and SD σ by the t
statistic of a prediction interval, t = (y − m) / (σ √(1 + 1/n)), with two-sided p_f from
Student's t with n − 1 degrees of freedom. The family-wise p-value over the M features is
Bonferroni's, ``feature_p`` = min(1, M · min_f p_f), and the walker is flagged when it is below
``flag_p`` (0.01, as for the distance and the residual): for walkers of the training population the
family-wise false-alarm rate is then at most ``flag_p`` if the transformed features are normal. How
well that holds is measured on the training walkers themselves, each left out of m and σ in turn
(with the λ of all of them), and stored as ``loo_flag_rate``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np
from scipy import optimize, special, stats

from stimuli.reference import FeatureReference
from stimuli.size import body_height, scale_positions, size_factors

from .describe import FEATURES, PHASE_FEATURES, gait_features

logger = logging.getLogger(__name__)

CHECKED = tuple(key for key, _, _ in FEATURES if key not in PHASE_FEATURES)
"""The features checked."""

LABELS = {key: (label, unit) for key, label, unit in FEATURES}


def feature_table(vectors: np.ndarray, reference_height: float,
                  names: Sequence[str] = CHECKED) -> np.ndarray:
    """The features ``names`` of each walker vector, shape (n, len(names)): the height as
    recorded, every other feature of the walker scaled to ``reference_height``."""
    vectors = np.atleast_2d(vectors)
    heights = body_height(vectors)
    scaled = scale_positions(vectors, size_factors(vectors, reference_height))
    rows = [gait_features(v) for v in scaled]
    for row, height in zip(rows, heights):
        row["height_mm"] = float(height)
    return np.array([[row[name] for name in names] for row in rows])


LAMBDA_BOUND = 3.0
"""Box-Cox λ are kept within [−3, 3]."""


def _boxcox_slope(lam: float, logs: np.ndarray) -> float:
    """The derivative in λ of Box-Cox's profile log-likelihood of the values exp(``logs``),
    n/2 · log σ²(λ) subtracted from (λ − 1) Σ log x, σ² the variance of the transformed values.

    With u = λ log x, y = expm1(u)/λ and ∂y/∂λ = (log x)² g(u), g(u) = (u eᵘ − expm1(u))/u², summed
    as its series 1/2 + u/3 + u²/8 + … where |u| < 0.1 (the closed form cancels there).
    """
    u = lam * logs
    small = np.abs(u) < 0.1
    safe = np.where(small, 1.0, u)
    g = np.where(small, _slope_series(u), (safe * np.exp(safe) - np.expm1(safe)) / (safe * safe))
    y = logs * np.where(small, 1.0 + u * _expm1_series(u), np.expm1(safe) / safe)
    dy = logs * logs * g
    y = y - y.mean()
    return float(logs.sum() - logs.size * np.dot(y, dy - dy.mean()) / np.dot(y, y))


def _slope_series(u: np.ndarray) -> np.ndarray:
    """(u eᵘ − expm1(u))/u² = Σ (j − 1)/j! u^(j−2) = 1/2 + u/3 + u²/8 + …, for |u| < 0.1."""
    out = np.zeros_like(u)
    for j in range(13, 1, -1):  # by Horner's rule
        out = out * u + (j - 1) / math.factorial(j)
    return out


def _expm1_series(u: np.ndarray) -> np.ndarray:
    """(expm1(u)/u − 1)/u = 1/2 + u/6 + u²/24 + …, for |u| < 0.1."""
    out = np.zeros_like(u)
    for j in range(14, 1, -1):
        out = out * u + 1.0 / math.factorial(j)
    return out


def _boxcox_lambda(column: np.ndarray) -> float:
    """Box-Cox's maximum-likelihood λ of positive values, kept within ±:data:`LAMBDA_BOUND`.

    Brent's minimisation of the negative log-likelihood (:func:`scipy.stats.boxcox_normmax`,
    started from the bracket (−2, 2)) picks the maximum, but only to about √eps, where its last
    iterations depend on the last bits of the values; λ is then the root of the likelihood's
    derivative (:func:`_boxcox_slope`) next to it, to 1e-14, which moves by less than 1e-11 when
    the values move by 1e-15 (relative). λ outside the bound is clipped to it.
    """
    guess = float(stats.boxcox_normmax(column, method="mle", optimizer=_tight_brent))
    if abs(guess) > LAMBDA_BOUND + 1e-3:
        return float(np.clip(guess, -LAMBDA_BOUND, LAMBDA_BOUND))
    logs = np.log(column)
    for width in (1e-4, 1e-3, 1e-2):
        low, high = guess - width, guess + width
        if _boxcox_slope(low, logs) > 0 > _boxcox_slope(high, logs):
            root = optimize.brentq(_boxcox_slope, low, high, args=(logs,), xtol=1e-14,
                                   rtol=4 * np.finfo(float).eps)
            return float(np.clip(root, -LAMBDA_BOUND, LAMBDA_BOUND))
    logger.debug("No root of the Box-Cox likelihood's slope within 0.01 of λ = %g; kept it.", guess)
    return float(np.clip(guess, -LAMBDA_BOUND, LAMBDA_BOUND))


def _tight_brent(fun):
    """Brent's minimisation of Box-Cox's negative log-likelihood in λ, to 1e-12."""
    return optimize.minimize_scalar(fun, bracket=(-2.0, 2.0), method="brent", tol=1e-12)


def _transform(values: np.ndarray, scales: np.ndarray, lambdas: np.ndarray) -> np.ndarray:
    """Box-Cox of each column over its scale; a value that is not positive becomes NaN (out of
    every range)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        positive = np.where(values > 0, values, np.nan)
        return special.boxcox(positive / scales, lambdas)


def _p_values(transformed: np.ndarray, mean: np.ndarray, sd: np.ndarray, n: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature two-sided p-values (…, M) and the Bonferroni family-wise p (…); a NaN
    (a feature that is not positive) counts as p = 0."""
    t = (transformed - mean) / (sd * np.sqrt(1.0 + 1.0 / n))
    p = np.nan_to_num(2.0 * stats.t.sf(np.abs(t), n - 1), nan=0.0)
    return p, np.minimum(1.0, p.shape[-1] * p.min(axis=-1))


def _loo_family_p(transformed: np.ndarray, flag_p: float) -> np.ndarray:
    """Each training walker's family-wise p against the mean and SD of the others.

    The others' mean and sum of squares are the whole set's minus the walker's share; a walker
    whose p lies within 1e-9 (relative) of ``flag_p``, where rounding could decide, is computed
    from the others' values themselves.
    """
    n = len(transformed)
    mean = transformed.mean(axis=0)
    deviation = transformed - mean
    squares = np.sum(deviation ** 2, axis=0)
    others_mean = mean - deviation / (n - 1)
    others_sd = np.sqrt(np.maximum(squares - deviation ** 2 * n / (n - 1), 0.0) / (n - 2))
    _, family = _p_values(transformed, others_mean, others_sd, n - 1)
    for i in np.flatnonzero(np.abs(family - flag_p) <= 1e-9 * flag_p):
        others = np.delete(transformed, i, axis=0)
        _, family[i] = _p_values(transformed[i], others.mean(axis=0),
                                 others.std(axis=0, ddof=1), n - 1)
    return family


def feature_reference(vectors: np.ndarray, *, flag_p: float, height: bool = True
                      ) -> FeatureReference:
    """The training walkers' features and the check's false-alarm rate, each left out in turn.

    Parameters
    ----------
    vectors : ndarray, shape (n, 226)
        The training walkers as recorded (not size-normalised).
    flag_p : float
        The family-wise threshold.
    height : bool
        Check the height too (not when the space normalises size).

    Returns
    -------
    FeatureReference
        Features that do not vary over the training walkers are left out.

    Raises
    ------
    ValueError
        If a feature of a training walker is not positive (no Box-Cox transform exists).
    """
    reference_height = float(np.mean(body_height(vectors)))
    values = feature_table(vectors, reference_height)
    if not (values > 0).all():
        raise ValueError("Some gait features of the training walkers are not positive; the "
                         "per-feature check cannot transform them.")
    keep = (values.std(axis=0) > 1e-9 * np.abs(values).mean(axis=0)) & (
        height | (np.array(CHECKED) != "height_mm"))
    names = tuple(name for name, k in zip(CHECKED, keep) if k)
    values = values[:, keep]
    scales = np.median(values, axis=0)
    lambdas = np.array([_boxcox_lambda(column) for column in (values / scales).T])
    transformed = _transform(values, scales, lambdas)
    n = len(values)
    rate = np.count_nonzero(_loo_family_p(transformed, flag_p) < flag_p) / n
    logger.info("Per-feature range check: %d features; %.1f%% of the training walkers, each left "
                "out, are flagged at family-wise p < %g", len(names), 100 * rate, flag_p)
    return FeatureReference(names=names, transform="box-cox", scales=tuple(scales.tolist()),
                            lambdas=tuple(lambdas.tolist()),
                            reference_height_mm=reference_height,
                            mean=tuple(transformed.mean(axis=0).tolist()),
                            sd=tuple(transformed.std(axis=0, ddof=1).tolist()),
                            low=tuple(values.min(axis=0).tolist()),
                            high=tuple(values.max(axis=0).tolist()), n_walkers=n,
                            flag_p=float(flag_p), loo_flag_rate=float(rate))


def check_features(reference: FeatureReference, vectors: np.ndarray, *,
                   flag_p: float | None = None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Which walkers lie outside the training walkers' features, and why.

    Parameters
    ----------
    reference : FeatureReference
    vectors : ndarray, shape (m, 226)
        The walkers as recorded.
    flag_p : float, optional
        Another family-wise threshold than the reference's.

    Returns
    -------
    flagged : ndarray of bool, shape (m,)
    feature_p : ndarray, shape (m,)
        The family-wise p-value.
    outside : list of str
        For each flagged walker, the features that make it flagged (p_f · M < ``flag_p``) in
        words, e.g. ``"shoulder width 239 mm (training walkers 288 to 408 mm, scaled to 1438 mm
        height like them)"``; empty for the others.
    """
    flag_p = reference.flag_p if flag_p is None else flag_p
    values = feature_table(vectors, reference.reference_height_mm, reference.names)
    per, family = _p_values(_transform(values, np.array(reference.scales),
                                       np.array(reference.lambdas)),
                            np.array(reference.mean), np.array(reference.sd), reference.n_walkers)
    flagged = family < flag_p
    words = []
    for row, p_row, flag in zip(values, per, flagged):
        parts = []
        for j in np.flatnonzero(p_row * len(reference.names) < flag_p) if flag else []:
            label, unit = LABELS[reference.names[j]]
            unit = f" {unit}" if unit else ""
            scaled = ("" if reference.names[j] == "height_mm" else
                      f", scaled to {reference.reference_height_mm:.0f} mm height like them")
            parts.append(f"{label[0].lower() + label[1:]} {row[j]:.3g}{unit} (training walkers "
                         f"{reference.low[j]:.3g} to {reference.high[j]:.3g}{unit}{scaled})")
        words.append("; ".join(parts))
    return flagged, family, words
