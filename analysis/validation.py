"""Cross-validation of the axes: by walker or by group, in the fixed space or with the space refitted.

Two choices decide how honest a cross-validated figure is:

- **What is held out.** Leave-one-out holds out one walker at a time. When several walkers are walks
  of one person (an imported CMU set holds 11 walks of subject 07), the others of that person stay
  in the training set and make the held-out walk look predictable; *leave-one-group-out* holds out
  all walkers of a group (``analysis run --groups subject``) together.
- **Whether the held-out walkers shape the space.** The eigenwalker space is fitted to every walker's
  motion (never to r), so a held-out walker still shapes the components its own prediction uses.
  The *refitted* (nested) figure fits the space again without the held-out walker or group, projects
  them into it, and fits the discriminant there: nothing of the held-out walkers enters.

The refitted spaces come from one scatter matrix: with Y the walkers' vectors minus their mean and a
fold G of m walkers held out, the others' mean is ȳ = −Σ_G y / (n − m) and their scatter
Σ_{j∉G} (y_j − ȳ)(y_j − ȳ)ᵀ is a rank-(m + 1) downdate of YᵀY; its leading eigenvectors are the
fold's eigenwalkers. Leave-one-out (m = 1) is a rank-one downdate, solved for every walker from one
SVD of Y (:mod:`analysis.downdate`). For groups, or a walker whose solution fails its check, each
fold's matrix is decomposed: when fewer walkers than the 226 entries remain, the (n − m)² Gram
matrix of the others (the same eigenvectors, cheaper), else the 226 × 226 scatter matrix.

Predictions of held-out walkers: in the fixed space by refitting c K = r without the fold (for
leave-one-out exactly from the hat matrix, :func:`analysis.discriminant.fit_discriminant`); in a
refitted space by fitting c K = r on the others' scores in that space (for leave-one-out, every
walker's fit at once from the normal equations, which these centred orthogonal scores keep as
accurate as least squares).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from stimuli.records import CrossValidation

from .downdate import LeaveOneOut

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Folds:
    """The walkers each fold holds out.

    Attributes
    ----------
    by : str
        ``"walker"`` (leave-one-out) or ``"group"`` (leave-one-group-out).
    column : str or None
        The ``walkers.csv`` column that defines the groups.
    indices : tuple of ndarray
        Row indices (into the walkers of the space) of each fold.
    labels : tuple of str
        The walker id or group of each fold.
    """

    by: str
    column: str | None
    indices: tuple[np.ndarray, ...]
    labels: tuple[str, ...]

    @property
    def name(self) -> str:
        """``leave-one-out`` or ``leave-one-subject-out``-style words for reports."""
        return "leave-one-out" if self.by == "walker" else f"leave-one-{self.column}-out"

    def fold_of(self, n: int) -> np.ndarray:
        """The fold index of each of the ``n`` walkers."""
        out = np.full(n, -1)
        for f, rows in enumerate(self.indices):
            out[rows] = f
        return out


def walker_folds(walker_ids: Sequence[str]) -> Folds:
    """Leave-one-out: one fold per walker."""
    return Folds("walker", None, tuple(np.array([i]) for i in range(len(walker_ids))),
                 tuple(str(w) for w in walker_ids))


def group_folds(groups: Sequence[str], column: str) -> Folds:
    """Leave-one-group-out: one fold per distinct value of ``groups`` (in order of appearance)."""
    groups = [str(g) for g in groups]
    labels = list(dict.fromkeys(groups))
    return Folds("group", column, tuple(np.flatnonzero(np.array(groups) == g) for g in labels),
                 tuple(labels))


def refitted_scores(vectors: np.ndarray, k: int, folds: Folds) -> np.ndarray:
    """Every walker's scores in the space fitted without each fold (see the module).

    Parameters
    ----------
    vectors : ndarray, shape (n, 226)
        The walkers the space is fitted to (size-normalised already, if the space normalises).
    k : int
        Eigenwalkers of each refitted space.
    folds : Folds

    Returns
    -------
    ndarray, shape (n_folds, n, k)
        ``[f, j]``: walker j's scores in the space fitted to the walkers outside fold f. Signs of
        the components are arbitrary (a discriminant does not depend on them).

    Raises
    ------
    ValueError
        If a fold leaves fewer than k + 1 walkers.
    """
    y = np.asarray(vectors, dtype=float)
    y = y - y.mean(axis=0)
    n, d = y.shape
    out = np.empty((len(folds.indices), n, k))
    for f, held in enumerate(folds.indices):
        if n - held.size < k + 1:
            raise ValueError(f"Holding out {folds.by} {folds.labels[f]!r} leaves {n - held.size} "
                             f"walkers, too few for {k} eigenwalkers.")
    todo = np.arange(len(folds.indices))
    single = np.array([held.size == 1 for held in folds.indices])
    if single.all() and k < min(n, d):  # one walker per fold: rank-one downdates, all at once
        held = np.array([rows[0] for rows in folds.indices])
        loo = LeaveOneOut(y)
        _, vectors_k, ok = loo.solve(held, k)
        # The others' mean lies at −yᵢ/(n − 1): walker j's scores are (zⱼ + zᵢ/(n − 1)) W.
        for f in np.array_split(np.flatnonzero(ok), max(1, n // 64)):  # bounded temporaries
            shift = np.einsum("fr,frk->fk", loo.scores[held[f]] / (n - 1), vectors_k[f])
            out[f] = np.matmul(loo.scores, vectors_k[f]) + shift[:, None, :]
        todo = np.flatnonzero(~ok)
        if todo.size:
            logger.debug("Refitted spaces: %d of %d folds decomposed directly", todo.size, n)
    scatter = gram = None
    for f in todo:
        held = folds.indices[f]
        keep = np.setdiff1d(np.arange(n), held)
        p = keep.size
        centre = -y[held].sum(axis=0) / p  # the others' mean, in Y's coordinates
        if p < d:
            gram = y @ y.T if gram is None else gram
            rest = np.ix_(keep, keep)
            inner = y[keep] @ centre
            g = gram[rest] - inner[:, None] - inner[None, :] + centre @ centre
            values, u = np.linalg.eigh(g)
            top = np.argsort(values)[::-1][:k]
            components = (y[keep] - centre).T @ (u[:, top] / np.sqrt(values[top]))
        else:
            scatter = y.T @ y if scatter is None else scatter
            held_y = y[held]
            s = scatter - held_y.T @ held_y - p * np.outer(centre, centre)
            values, vecs = np.linalg.eigh(s)
            components = vecs[:, np.argsort(values)[::-1][:k]]
        out[f] = (y - centre) @ components
    return out


def _fit_predict(train_scores: np.ndarray, train_target: np.ndarray, test_scores: np.ndarray
                 ) -> np.ndarray:
    """Least squares r = b0 + K c on the training rows, evaluated on the test rows."""
    design = np.column_stack([np.ones(len(train_scores)), train_scores])
    solution, *_ = np.linalg.lstsq(design, train_target, rcond=None)
    return solution[0] + test_scores @ solution[1:]


def held_out_predictions(scores: np.ndarray, target: np.ndarray, rows: np.ndarray,
                         fold: np.ndarray, fold_scores: np.ndarray | None = None, *,
                         cache: dict | None = None) -> np.ndarray:
    """Each walker of an axis predicted with its fold held out.

    Parameters
    ----------
    scores : ndarray, shape (n_used, k)
        The axis's walkers' scores in the fixed space.
    target : ndarray, shape (n_used,)
    rows : ndarray of int, shape (n_used,)
        Their rows among the space's walkers.
    fold : ndarray of int, shape (n_used,)
        Their folds (:meth:`Folds.fold_of`).
    fold_scores : ndarray, shape (n_folds, n, k), optional
        :func:`refitted_scores`: predict in the space refitted without each fold instead.
    cache : dict, optional
        Keeps the leave-one-out normal equations of ``fold_scores`` for the next axis with the
        same walkers (:attr:`ValidationPlan.cache`); only for the ``fold_scores`` it was filled
        with.

    Returns
    -------
    ndarray, shape (n_used,)

    Raises
    ------
    ValueError
        If a fold leaves too few walkers of the axis to fit c (k + 2).
    """
    k = scores.shape[1]
    out = np.empty(len(rows))
    labels, counts = np.unique(fold, return_counts=True)
    too_few = len(rows) - counts < k + 2
    if too_few.any():
        f = labels[np.argmax(too_few)]
        raise ValueError(f"holding out fold {f} leaves {len(rows) - counts[np.argmax(too_few)]} "
                         f"walkers, too few to fit {k} coefficients")
    if fold_scores is not None and (counts == 1).all():  # leave-one-out: every fold at once
        key = (np.asarray(rows).tobytes(), np.asarray(fold).tobytes())
        design = cache.get(key) if cache is not None else None
        if design is None:
            design = _LooDesign(fold_scores, rows, fold)
            if cache is not None:
                cache[key] = design
        return design.predict(fold_scores, target)
    for f in labels:
        test = fold == f
        if fold_scores is None:
            train_x, test_x = scores[~test], scores[test]
        else:
            train_x, test_x = fold_scores[f][rows[~test]], fold_scores[f][rows[test]]
        out[test] = _fit_predict(train_x, target[~test], test_x)
    return out


HELD_OUT_CHUNK = 64
"""Folds whose normal equations :class:`_LooDesign` forms together."""

MAX_CONDITION = 1e4
"""Largest condition number of a fold's scaled normal equations solved as such (their error is
about that times the machine epsilon); a fold above it is solved by least squares instead."""


class _LooDesign:
    """The normal equations of walkers ``rows``, each left out of its own fold's space.

    Each fit is r = b₀ + K c over the others of ``rows``, from the normal equations of the centred
    scores with columns scaled to unit length: the refitted spaces' scores of the training walkers
    are centred and orthogonal, so these equations are as well conditioned as the least squares.
    They depend on the walkers only, so the axes with the same walkers share them; each axis adds
    its right-hand sides, Σ_others x (r − r̄).
    """

    def __init__(self, fold_scores: np.ndarray, rows: np.ndarray, fold: np.ndarray):
        rows, fold = np.asarray(rows), np.asarray(fold)
        m, k = len(rows), fold_scores.shape[2]
        self.rows, self.fold = rows, fold
        self.test_x = np.empty((m, k))
        self.mean = np.empty((m, k))
        self.sums = np.empty((m, k))
        self.scale = np.empty((m, k))
        self.normal = np.empty((m, k, k))
        finite = np.empty(m, dtype=bool)
        for start in range(0, m, HELD_OUT_CHUNK):
            part = slice(start, start + HELD_OUT_CHUNK)
            t = np.arange(start, min(start + HELD_OUT_CHUNK, m))
            c = np.arange(t.size)
            x = fold_scores[fold[t][:, None], rows[None, :]]  # (c, m, k)
            self.test_x[part] = test_x = x[c, t]
            self.sums[part] = sums = x.sum(axis=1)
            self.mean[part] = mean = (sums - test_x) / (m - 1)
            x -= mean[:, None, :]
            x[c, t] = 0.0
            normal = np.matmul(x.transpose(0, 2, 1), x)
            with np.errstate(divide="ignore"):
                scale = 1.0 / np.sqrt(np.einsum("ckk->ck", normal))
            finite[part] = ok = np.isfinite(scale).all(axis=1)  # else a score is constant
            scale[~ok] = 1.0
            normal *= scale[:, :, None] * scale[:, None, :]
            normal[~ok] = np.eye(k)
            self.scale[part], self.normal[part] = scale, normal
        values = np.linalg.eigvalsh(self.normal)
        self.good = finite & (values[:, 0] * MAX_CONDITION >= values[:, -1])

    def predict(self, fold_scores: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The held-out prediction of every walker of ``rows``, for the target values ``target``."""
        rows, fold, good = self.rows, self.fold, self.good
        m = len(rows)
        mean_r = (target.sum() - target) / (m - 1)
        full = np.zeros(fold_scores.shape[1])
        full[rows] = target
        products = (full @ fold_scores)[fold]  # Σ_rows x r in each walker's fold
        right = (products - mean_r[:, None] * self.sums
                 - self.test_x * (target - mean_r)[:, None])
        coefficients = np.zeros_like(right)
        if good.any():
            coefficients[good] = np.linalg.solve(
                self.normal[good], (right * self.scale)[good][:, :, None])[:, :, 0] * self.scale[good]
        out = mean_r + np.sum((self.test_x - self.mean) * coefficients, axis=1)
        for i in np.flatnonzero(~good):
            train = np.delete(np.arange(m), i)
            out[i] = _fit_predict(fold_scores[fold[i]][rows[train]], target[train],
                                  fold_scores[fold[i]][rows[i]][None])[0]
        return out


def summarise(predictions: np.ndarray, target: np.ndarray, fold: np.ndarray, *, folds: Folds,
              space: str, binary: bool) -> CrossValidation:
    """The figures of held-out predictions: r, q² = 1 − PRESS / SS_tot and (±1 target) accuracy."""
    centred = target - target.mean()
    r = float(np.corrcoef(predictions, target)[0, 1]) if np.ptp(predictions) > 0 else math.nan
    q2 = 1.0 - float(np.sum((target - predictions) ** 2)) / float(centred @ centred)
    accuracy = float(np.mean(np.sign(predictions) == np.sign(target))) if binary else None
    return CrossValidation(by=folds.by, column=folds.column, space=space,
                           n_folds=len(np.unique(fold)), r=r, q2=q2, accuracy=accuracy)


@dataclass
class ValidationPlan:
    """The folds an analysis validates every axis with, and their refitted spaces.

    Attributes
    ----------
    walker : Folds
        Leave-one-out.
    walker_scores : ndarray, shape (n, n, k)
        :func:`refitted_scores` of the leave-one-out folds.
    group : Folds or None
        Leave-one-group-out, with ``--groups``.
    group_scores : ndarray, shape (n_groups, n, k), or None
    groups : ndarray of str, shape (n,), or None
        Each walker's group (for permutations across groups).
    cache : dict
        The leave-one-out normal equations in ``walker_scores`` of the axes validated so far, by
        their walkers (:func:`held_out_predictions`).
    """

    walker: Folds
    walker_scores: np.ndarray
    group: Folds | None = None
    group_scores: np.ndarray | None = None
    groups: np.ndarray | None = None
    cache: dict = field(default_factory=dict, repr=False)


def plan_validation(vectors: np.ndarray, k: int, walker_ids: Sequence[str], *,
                    groups: Sequence[str] | None = None, column: str | None = None
                    ) -> ValidationPlan:
    """Folds by walker (and by group, with ``groups``) and the spaces refitted without each fold.

    Raises
    ------
    ValueError
        If the groups hold fewer than 3 groups, or a group leaves too few walkers.
    """
    walker = walker_folds(walker_ids)
    plan = ValidationPlan(walker, refitted_scores(vectors, k, walker))
    if groups is not None:
        group = group_folds(groups, column or "group")
        if len(group.indices) < 3:
            raise ValueError(f"Grouped validation needs at least 3 groups; the column {column!r} "
                             f"has {len(group.indices)}.")
        plan.group, plan.groups = group, np.array([str(g) for g in groups])
        plan.group_scores = refitted_scores(vectors, k, group)
    return plan


def validate_axis(plan: ValidationPlan, scores: np.ndarray, target: np.ndarray, rows: np.ndarray,
                  *, binary: bool, loo_predictions: np.ndarray
                  ) -> tuple[tuple[CrossValidation, ...], np.ndarray]:
    """The cross-validated figures of one axis, and its headline held-out predictions.

    Parameters
    ----------
    plan : ValidationPlan
    scores, target : ndarray
        The axis's walkers' fixed-space scores (n_used, k) and r.
    rows : ndarray of int
        Their rows among the space's walkers.
    binary : bool
        r is ±1.
    loo_predictions : ndarray
        The exact leave-one-out predictions in the fixed space (from the hat matrix).

    Returns
    -------
    figures : tuple of CrossValidation
        By walker in the fixed and the refitted space, then (with groups) by group in both.
    held_out : ndarray, shape (n_used,)
        The fixed-space predictions of the headline scheme (by group if there are groups): the
        ones prediction intervals and calibrations are made from.
    """
    n = plan.walker_scores.shape[1]
    fold = plan.walker.fold_of(n)[rows]
    refitted = held_out_predictions(scores, target, rows, fold, plan.walker_scores,
                                    cache=plan.cache)
    figures = [summarise(loo_predictions, target, fold, folds=plan.walker, space="fixed",
                         binary=binary),
               summarise(refitted, target, fold, folds=plan.walker, space="refitted",
                         binary=binary)]
    held_out = loo_predictions
    if plan.group is not None:
        fold = plan.group.fold_of(n)[rows]
        held_out = held_out_predictions(scores, target, rows, fold)
        refitted = held_out_predictions(scores, target, rows, fold, plan.group_scores)
        figures += [summarise(held_out, target, fold, folds=plan.group, space="fixed",
                              binary=binary),
                    summarise(refitted, target, fold, folds=plan.group, space="refitted",
                              binary=binary)]
    return tuple(figures), held_out
