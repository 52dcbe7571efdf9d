"""How far a walker lies outside the population an eigenwalker space was fitted to.

Two numbers per walker, the classical pair of PCA monitoring (Jackson 1991; Nomikos & MacGregor 1995):

- **distance**: the Mahalanobis distance over the k scores, d = √(Σⱼ sⱼ² / λⱼ), with λⱼ the variance
  of the training walkers along eigenwalker j (ddof = 1). A typical walker has d ≈ √k. Its p-value is
  that of a *new* walker from a multivariate normal training population of n walkers (Hotelling's
  prediction T²): d² · n (n − k) / ((n + 1)(n − 1) k) ~ F(k, n − k), which tends to χ²_k for large n.
- **residual**: the length of the part of the walker vector that the k eigenwalkers do not represent,
  ‖w − v₀ − Σ sⱼ vⱼ‖ (vector units, mostly mm). Its p-value compares Q = residual² with a scaled
  χ², g·χ²_h, whose mean and variance are those of the training walkers' *leave-one-out* Q values:
  g = var / (2 mean), h = 2 mean² / var (Box 1954, as in Nomikos & MacGregor).

Why leave-one-out: the space is fitted to the training walkers, so their own residuals are too small
to stand for a walker the space has never seen (with 80 walkers in 226 dimensions, most of a new
walker's residual lies in directions no training walker spans). Each training walker is therefore
left out in turn, the space refitted to the others with the same k (exactly, as a rank-one
downdate of the scatter matrix, see :func:`_leave_one_out`), and that walker's distance and
residual measured in it; these are the reference values (at most :data:`MAX_LOO_WALKERS` walkers,
evenly spread over the set, to bound the cost for large sets). The fraction of the left-out
training walkers that the rule flags is stored as ``loo_flag_rate``: the false-alarm rate of the rule
on the population itself.

A walker is flagged as an **extrapolation** when either p-value is below ``flag_p``
(:data:`DEFAULT_FLAG_P` = 0.01).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy import stats
from scipy.linalg import eigh

from stimuli.reference import DistanceReference, PopulationReference, ResidualReference
from stimuli.space import EigenwalkerSpace

from .downdate import LeaveOneOut

logger = logging.getLogger(__name__)

MAX_LOO_WALKERS = 200
"""Largest number of training walkers refitted one at a time for the reference values."""

GRAM_BATCH = 32
"""Walkers left out at once when their Gram matrices are decomposed in a batch."""
GRAM_BATCH_SIZE = 100
"""Up to this many walkers the Gram matrices are decomposed whole and in batches; above it, one
at a time and only their top k eigenpairs."""

DEFAULT_FLAG_P = 0.01
"""A walker whose distance or residual p-value is below this is flagged as an extrapolation."""


def mahalanobis(scores: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """Mahalanobis distance √(Σ sⱼ² / λⱼ) of score vectors, shape (..., k) -> (...)."""
    return np.sqrt(np.sum(np.asarray(scores, float) ** 2 / np.asarray(variance, float), axis=-1))


def distance_p(distance: np.ndarray, n_walkers: int, n_components: int) -> np.ndarray:
    """P-value of a new walker's distance under Hotelling's prediction T² (see the module)."""
    n, k = n_walkers, n_components
    statistic = np.asarray(distance, float) ** 2 * n * (n - k) / ((n + 1) * (n - 1) * k)
    return stats.f.sf(statistic, k, n - k)


def distance_limit(n_walkers: int, n_components: int, p: float) -> float:
    """The distance whose :func:`distance_p` is ``p``."""
    n, k = n_walkers, n_components
    return float(np.sqrt(stats.f.isf(p, k, n - k) * (n + 1) * (n - 1) * k / (n * (n - k))))


def residual_limit(scale_g: float, dof_h: float, p: float) -> float:
    """The residual whose :func:`residual_p` is ``p``."""
    if not (scale_g > 0 and dof_h > 0):
        return 0.0
    return float(np.sqrt(scale_g * stats.chi2.isf(p, dof_h)))


def residual_p(residual: np.ndarray, scale_g: float, dof_h: float) -> np.ndarray:
    """P-value of a residual: Q = residual² against g·χ²_h (see the module)."""
    q = np.asarray(residual, float) ** 2
    if not (scale_g > 0 and dof_h > 0):  # the reference walkers have no residual at all
        return np.where(q <= 1e-18, 1.0, 0.0)
    return stats.chi2.sf(q / scale_g, dof_h)


def _box_moments(q: np.ndarray) -> tuple[float, float]:
    mean, var = float(np.mean(q)), float(np.var(q, ddof=1)) if q.size > 1 else 0.0
    if mean <= 0 or var <= 0:
        return 0.0, 0.0
    return var / (2 * mean), 2 * mean ** 2 / var


def _leave_one_out(vectors: np.ndarray, k: int, chosen: np.ndarray) -> np.ndarray:
    """Distance and residual (columns) of each walker in ``chosen`` in the space of the others.

    With y_j = x_j − x̄ and ρ = n/(n − 1), leaving walker i out moves the mean by −y_i/(n − 1), so
    the walker lies at c = ρ y_i from the others' mean, and the others' scatter matrix is a
    rank-one downdate of the whole set's, S − ρ y_i y_iᵀ. Its top k eigenpairs (the others'
    eigenwalkers, variances λ/(n − 2)) give the scores s = Vᵀc, the distance and the residual
    √(‖c‖² − ‖s‖²). The eigenpairs of every walker come from one SVD of the whole set
    (:class:`analysis.downdate.LeaveOneOut`); a walker whose solution fails its check is done by
    :func:`_leave_one_out_direct`.
    """
    n, d = vectors.shape
    y = vectors - vectors.mean(axis=0)
    if not k < min(n, d):
        return _leave_one_out_direct(vectors, k, chosen)
    rho = n / (n - 1)
    loo = LeaveOneOut(y)
    values, vectors_k, ok = loo.solve(chosen, k)
    scores = np.einsum("fr,frk->fk", rho * loo.scores[chosen], vectors_k)
    out = np.column_stack([mahalanobis(scores, values / (n - 2)), np.sqrt(np.maximum(
        rho ** 2 * np.sum(y[chosen] ** 2, axis=1) - np.sum(scores ** 2, axis=1), 0.0))])
    if not ok.all():
        logger.debug("Leave-one-out reference: %d of %d walkers decomposed directly",
                     np.count_nonzero(~ok), chosen.size)
        out[~ok] = _leave_one_out_direct(vectors, k, chosen[~ok])
    return out


def _leave_one_out_direct(vectors: np.ndarray, k: int, chosen: np.ndarray) -> np.ndarray:
    """:func:`_leave_one_out` by decomposing each walker's downdated matrix.

    When there are fewer walkers than dimensions the others' (n − 1) × (n − 1) Gram matrix is
    decomposed, G_jl + (G_ij + G_il)/(n − 1) + G_ii/(n − 1)² with G = YYᵀ, whose eigenvectors w
    give s = wᵀ(A c)/√μ, (A c)_j = ρ (G_ji + G_ii/(n − 1)); these small matrices are decomposed in
    batches. Of a d × d scatter matrix only the top k eigenpairs are computed (LAPACK's MRRR),
    once per walker left out.
    """
    n, d = vectors.shape
    y = vectors - vectors.mean(axis=0)
    rho = n / (n - 1)
    out = np.zeros((chosen.size, 2))
    if n - 1 > d:  # the others' scatter matrices, d × d, top k eigenpairs
        scatter = y.T @ y
        for row, i in enumerate(chosen):
            values, vectors_k = eigh(scatter - rho * np.outer(y[i], y[i]),
                                     subset_by_index=[d - k, d - 1])
            scores = vectors_k.T @ (rho * y[i])
            out[row] = (mahalanobis(scores, values / (n - 2)), math.sqrt(max(
                rho ** 2 * float(y[i] @ y[i]) - float(scores @ scores), 0.0)))
        return out
    # The others' Gram matrices, each as n × n with walker i's row and column zeroed (the
    # eigenpairs of the (n − 1) × (n − 1) matrix, and one 0): in batches while they are small.
    gram = y @ y.T
    batch = GRAM_BATCH if n <= GRAM_BATCH_SIZE else 1
    for start in range(0, chosen.size, batch):
        rows = chosen[start:start + batch]
        index = np.arange(rows.size)
        cross = gram[rows]  # (b, n): G_ij
        matrices = (gram[None] + (cross[:, :, None] + cross[:, None, :]) / (n - 1)
                    + (gram[rows, rows] / (n - 1) ** 2)[:, None, None])
        matrices[index, rows, :] = 0.0
        matrices[index, :, rows] = 0.0
        if batch > 1:
            values, vectors_k = np.linalg.eigh(matrices)
            values, vectors_k = values[:, -k:], vectors_k[:, :, -k:]
        else:
            values, vectors_k = eigh(matrices[0], subset_by_index=[n - k, n - 1])
            values, vectors_k = values[None], vectors_k[None]
        projected = rho * (cross + (gram[rows, rows] / (n - 1))[:, None])
        projected[index, rows] = 0.0
        scores = np.einsum("bnk,bn->bk", vectors_k, projected) / np.sqrt(values)
        out[start:start + rows.size, 0] = mahalanobis(scores, values / (n - 2))
        out[start:start + rows.size, 1] = np.sqrt(np.maximum(
            rho ** 2 * gram[rows, rows] - np.sum(scores ** 2, axis=1), 0.0))
    return out


def population_reference(space: EigenwalkerSpace, vectors: np.ndarray, *,
                         flag_p: float = DEFAULT_FLAG_P, max_loo: int = MAX_LOO_WALKERS
                         ) -> PopulationReference:
    """The training walkers' distances and residuals, in-sample and left out one at a time.

    Parameters
    ----------
    space : EigenwalkerSpace
        Fitted to ``vectors``.
    vectors : ndarray, shape (n, 226)
        The training walkers' vectors, in the order of ``space.walker_ids_``.
    flag_p : float
        Threshold of the extrapolation flag.
    max_loo : int
        At most this many walkers are refitted one at a time.

    Returns
    -------
    PopulationReference
        The ``population`` entry of axes.json: ``space_checksum``, ``n_walkers``,
        ``n_components``, ``flag_p``, ``distance`` and ``residual`` (each with ``training`` and
        ``loo`` values, plus the residual's Box ``scale_g`` and ``dof_h``), ``loo_walker_ids`` and
        ``loo_flag_rate``.
    """
    vectors = np.asarray(vectors, dtype=float)
    n, k = vectors.shape[0], space.n_components_
    if vectors.shape != (space.n_walkers_, space.mean_.size):
        raise ValueError(f"vectors must be the space's {space.n_walkers_} training walkers, got "
                         f"shape {vectors.shape}.")
    if n - 2 < k:
        raise ValueError(f"Leaving one of {n} walkers out leaves too few for {k} eigenwalkers "
                         f"(at most {n - 2}).")
    chosen = np.unique(np.linspace(0, n - 1, min(n, max_loo)).round().astype(int))
    loo = _leave_one_out(vectors, k, chosen)
    loo_distance, loo_residual = loo[:, 0], loo[:, 1]
    g, h = _box_moments(loo_residual ** 2)
    # The left-out walkers were measured in spaces of n - 1 walkers.
    flagged = ((distance_p(loo_distance, n - 1, k) < flag_p)
               | (residual_p(loo_residual, g, h) < flag_p))
    training_distance = mahalanobis(space.transform(vectors), space.explained_variance_)
    logger.info("Out-of-population reference: %d walkers left out in turn; %.1f%% of them would "
                "be flagged at p < %g", chosen.size, 100 * flagged.mean(), flag_p)
    return PopulationReference(
        space_checksum=space.checksum(), n_walkers=int(n), n_components=int(k),
        flag_p=float(flag_p),
        distance=DistanceReference(
            statistic="Mahalanobis distance over the k scores",
            reference="Hotelling prediction T2: d^2 n (n-k) / ((n+1)(n-1)k) ~ F(k, n-k)",
            training=tuple(training_distance.tolist()), loo=tuple(loo_distance.tolist())),
        residual=ResidualReference(
            statistic="norm of the walker vector outside the k eigenwalkers",
            reference="Q = residual^2 ~ g chi2_h, moments of the leave-one-out Q",
            training=tuple(space.residual(vectors).tolist()), loo=tuple(loo_residual.tolist()),
            scale_g=g, dof_h=h, loo_median=float(np.median(loo_residual))),
        loo_walker_ids=tuple(str(space.walker_ids_[i]) for i in chosen),
        loo_flag_rate=float(flagged.mean()))
