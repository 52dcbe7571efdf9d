"""How an axis's cross-validated figure depends on the number of eigenwalkers k.

k is a choice (the seed kept 15, about 80% of the variance), and with 80 walkers the leave-one-out
figures move with it: sex accuracy from 71% to 84% over k = 3 … 40 on the first default population.
:func:`k_sensitivity` refits every axis for k = 3 … min(40, n − 2) in the same space (the first k
components of one PCA of the walkers) and cross-validates it the way the axis itself was
(leave-one-out, or leave-one-group-out with groups; in the fixed space), so the chosen k can be seen
against its neighbours. Leave-one-out comes from the hat matrix, r̂₋ᵢ = rᵢ − eᵢ / (1 − hᵢᵢ), of every
k from one QR of the scores (the hat matrix of k + 1 components adds one column to k's); a k
whose fit leaves a walker (or, by group, a group) without enough others to fit is left out.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .validation import ValidationPlan, held_out_predictions

LOWEST_K = 3
HIGHEST_K = 40


def k_range(n_walkers: int) -> range:
    """k = 3 … min(40, n − 2)."""
    return range(LOWEST_K, min(HIGHEST_K, n_walkers - 2) + 1)


def _leave_one_out(scores: np.ndarray, target: np.ndarray) -> np.ndarray:
    centred = scores - scores.mean(axis=0)
    u, s, _ = np.linalg.svd(centred, full_matrices=False)
    u = u[:, s > s[0] * 1e-10 * max(centred.shape)]
    centred_r = target - target.mean()
    residual = centred_r - u @ (u.T @ centred_r)
    leverage = 1.0 / len(target) + np.sum(u * u, axis=1)
    if np.any(leverage > 1 - 1e-9):
        return np.full(len(target), np.nan)
    return target - residual / (1.0 - leverage)


def _leave_one_out_nested(scores: np.ndarray, target: np.ndarray, ks: list[int]
                          ) -> dict[int, np.ndarray]:
    """:func:`_leave_one_out` of ``scores[:, :k]`` for every k of ``ks``, from one QR.

    The first k columns of Q span the first k centred score columns, so each k's hat matrix adds
    k's column to the previous one's. A k whose columns are not of full rank by
    :func:`_leave_one_out`'s rule is computed by it.
    """
    centred = scores[:, :max(ks)] - scores[:, :max(ks)].mean(axis=0)
    q, r = np.linalg.qr(centred)
    centred_r = target - target.mean()
    fitted = np.cumsum(q * (q.T @ centred_r), axis=1)
    leverage = 1.0 / len(target) + np.cumsum(q * q, axis=1)
    out = {}
    for k in ks:
        s = np.linalg.svd(r[:k, :k], compute_uv=False)
        if not s[-1] > s[0] * 1e-10 * max(len(target), k):
            out[k] = _leave_one_out(scores[:, :k], target)
        elif np.any(leverage[:, k - 1] > 1 - 1e-9):
            out[k] = np.full(len(target), np.nan)
        else:
            out[k] = target - (centred_r - fitted[:, k - 1]) / (1.0 - leverage[:, k - 1])
    return out


def k_sensitivity(vectors: np.ndarray, axes: list, plan: ValidationPlan, chosen_k: int
                  ) -> pd.DataFrame:
    """The headline cross-validated figure of every axis over k.

    Parameters
    ----------
    vectors : ndarray, shape (n, 226)
        The walkers as the space sees them (size-normalised if it normalises).
    axes : list of (name, rows, target, binary)
        Each axis's walkers (rows among the space's), r, and whether r is ±1.
    plan : ValidationPlan
        By group if it has groups, else by walker.
    chosen_k : int
        The analysis's k, marked in the table.

    Returns
    -------
    DataFrame
        ``axis, k, validation, figure, value, chosen``: ``figure`` is ``accuracy`` for a ±1
        target, else ``r``; ``validation`` is ``leave-one-out`` or ``leave-one-<group>-out``.
    """
    centred = np.asarray(vectors, float) - np.mean(vectors, axis=0)
    u, s, _ = np.linalg.svd(centred, full_matrices=False)
    all_scores = u * s
    folds = plan.group if plan.group is not None else plan.walker
    fold = folds.fold_of(len(centred))
    rows_out = []
    for name, rows, target, binary in axes:
        ks = [k for k in k_range(len(centred))
              if k <= all_scores.shape[1] and len(rows) >= k + 3 - (plan.group is None)]
        nested = (_leave_one_out_nested(all_scores[rows], target, ks)
                  if plan.group is None and ks else {})
        for k in ks:
            scores = all_scores[rows, :k]
            if plan.group is None:
                predicted = nested[k]
            else:
                try:
                    predicted = held_out_predictions(scores, target, rows, fold[rows])
                except ValueError:
                    continue
            if not np.isfinite(predicted).all():
                continue
            if binary:
                value = float(np.mean(np.sign(predicted) == np.sign(target)))
            else:
                value = (float(np.corrcoef(predicted, target)[0, 1]) if np.ptp(predicted) > 0
                         else np.nan)
            rows_out.append({"axis": name, "k": k, "validation": folds.name,
                             "figure": "accuracy" if binary else "r", "value": value,
                             "chosen": k == chosen_k})
    return pd.DataFrame(rows_out, columns=["axis", "k", "validation", "figure", "value", "chosen"])
