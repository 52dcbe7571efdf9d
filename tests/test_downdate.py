"""The eigenwalkers of the walkers without one of them, solved from one SVD (analysis.downdate),
and the leave-one-out fits in the refitted spaces solved all at once (analysis.validation)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import validation
from analysis.downdate import LeaveOneOut
from analysis.extrapolation import _leave_one_out, _leave_one_out_direct
from analysis.validation import held_out_predictions, refitted_scores, walker_folds


def _walkers(rng, n, d=226):
    """Walker-like vectors: a decaying spectrum, so that the top eigenvalues are distinct."""
    return rng.normal(300, 1, d) + rng.normal(0, 1, (n, d)) * np.geomspace(80, 0.5, d)


@pytest.mark.parametrize("n", [30, 240])
def test_every_left_out_space_equals_its_own_eigendecomposition(rng, n):
    y = _walkers(rng, n)
    y -= y.mean(axis=0)
    k = 12
    loo = LeaveOneOut(y)
    values, vectors, ok = loo.solve(np.arange(n), k)
    assert ok.all()
    for i in range(n):
        others = np.delete(y, i, axis=0)
        others = others - others.mean(axis=0)
        expected, eigenvectors = np.linalg.eigh(others.T @ others)
        expected, eigenvectors = expected[::-1][:k], eigenvectors[:, ::-1][:, :k]
        np.testing.assert_allclose(values[i], expected, rtol=1e-11, atol=1e-12 * expected[0])
        components = loo.basis @ vectors[i]
        np.testing.assert_allclose(components.T @ components, np.eye(k), atol=1e-12)
        cosines = np.abs(np.sum(components * eigenvectors, axis=0))
        np.testing.assert_allclose(cosines, 1.0, atol=1e-10)


def test_tied_eigenvalues_are_flagged_and_done_directly():
    """Walkers ±c·e_j: the scatter matrix is 2c²·I on six directions, so the roots between equal
    eigenvalues do not exist; those walkers are marked and decomposed directly."""
    d, c = 226, 40.0
    y = np.zeros((12, d))
    for j in range(6):
        y[2 * j, j], y[2 * j + 1, j] = c, -c
    y += 300.0
    loo = LeaveOneOut(y - y.mean(axis=0))
    _, _, ok = loo.solve(np.arange(12), 5)
    assert not ok.any()
    # The top five eigenwalkers without walker i are still unique: the fallback finds them.
    chosen = np.arange(12)
    np.testing.assert_allclose(_leave_one_out(y, 5, chosen), _leave_one_out_direct(y, 5, chosen),
                               rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("n", [30, 240])
def test_the_reference_distances_equal_the_direct_decompositions(rng, n):
    vectors = _walkers(rng, n)
    chosen = np.arange(0, n, 3)
    np.testing.assert_allclose(_leave_one_out(vectors, 10, chosen),
                               _leave_one_out_direct(vectors, 10, chosen), rtol=1e-10)


def test_k_must_leave_a_smaller_eigenvalue(rng):
    loo = LeaveOneOut(_walkers(rng, 8))
    with pytest.raises(ValueError, match="k must be within 1 … 7, got 8"):
        loo.solve(np.arange(8), 8)


def _loop(fold_scores, target, rows, fold):
    """The held-out predictions one least-squares fit at a time (the reference)."""
    out = np.empty(len(rows))
    for f in np.unique(fold):
        test = fold == f
        out[test] = validation._fit_predict(fold_scores[f][rows[~test]], target[~test],
                                            fold_scores[f][rows[test]])
    return out


@pytest.mark.parametrize("subset", [False, True])
def test_leave_one_out_fits_at_once_equal_one_least_squares_fit_each(rng, subset):
    n, k = 150, 8
    vectors = _walkers(rng, n)
    folds = walker_folds([str(i) for i in range(n)])
    fold_scores = refitted_scores(vectors, k, folds)
    rows = np.sort(rng.choice(n, 90, replace=False)) if subset else np.arange(n)
    target = fold_scores[0][rows] @ rng.normal(size=k) + rng.normal(0, 5, rows.size)
    fold = folds.fold_of(n)[rows]
    cache = {}
    new = held_out_predictions(fold_scores[0][rows], target, rows, fold, fold_scores,
                               cache=cache)
    np.testing.assert_allclose(new, _loop(fold_scores, target, rows, fold), rtol=1e-11,
                               atol=1e-12 * np.abs(target).max())
    # A second axis of the same walkers reuses the normal equations: the same as without them.
    other = 3.5 + rng.normal(0, 1, rows.size)
    again = held_out_predictions(fold_scores[0][rows], other, rows, fold, fold_scores,
                                 cache=cache)
    assert len(cache) == 1
    np.testing.assert_array_equal(again, held_out_predictions(fold_scores[0][rows], other, rows,
                                                              fold, fold_scores))
    np.testing.assert_allclose(again, _loop(fold_scores, other, rows, fold), rtol=1e-11,
                               atol=1e-12 * np.abs(other).max())


def test_an_ill_conditioned_fold_is_solved_by_least_squares(rng):
    n, k = 40, 4
    fold_scores = rng.normal(0, 1, (n, n, k))
    fold_scores[7, :, 1] = fold_scores[7, :, 0] * (1 + 1e-7) + rng.normal(0, 1e-7, n)
    fold_scores[9, :, 2] = 5.0  # constant over the others
    target = rng.normal(size=n)
    rows = np.arange(n)
    new = held_out_predictions(fold_scores[0], target, rows, rows, fold_scores)
    np.testing.assert_allclose(new, _loop(fold_scores, target, rows, rows), rtol=1e-9)


def test_too_few_walkers_for_the_fit_is_refused(rng):
    fold_scores = rng.normal(0, 1, (6, 6, 4))
    with pytest.raises(ValueError, match="holding out fold 0 leaves 5 walkers, too few to fit 4 "
                                         "coefficients"):
        held_out_predictions(fold_scores[0], rng.normal(size=6), np.arange(6), np.arange(6),
                             fold_scores)
