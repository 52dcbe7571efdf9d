"""The eigenwalkers of the walkers without one of them, for many walkers at once.

With Y the n walkers' vectors minus their mean, leaving walker i out gives the others' scatter
matrix S − α yᵢyᵢᵀ with α = n/(n − 1) (:mod:`analysis.validation`, :mod:`analysis.extrapolation`).
One thin SVD Y = U diag(s) Vᵀ gives S = V diag(λ) Vᵀ with λ = s², and in that basis the downdate is
diag(λ) − α z zᵀ with z = sᵢUᵢ, walker i's scores in the whole space. Its eigenvalues μ are the
roots of the secular equation α Σₗ zₗ² / (λₗ − μ) = 1, the j-th in (λⱼ₊₁, λⱼ), and its eigenvectors
are (diag(λ) − μ)⁻¹ z, normalised (Golub 1973; Bunch, Nielsen & Sorensen 1978). Only the top k
roots are solved, each from the nearer of its two poles (so that λₗ − μ keeps its relative accuracy)
by the two-pole rational model of the secular function, kept inside the root's bracket: k roots cost
O(k · min(n, 226)) per walker instead of a symmetric eigendecomposition.

Every result is checked: its eigenvectors must be orthonormal and their residuals small, to
:data:`TOLERANCE` (relative to λ₁). A walker whose check fails (near-equal eigenvalues, a walker
with no component along an eigenwalker) is marked, and the callers decompose its matrix directly.
"""

from __future__ import annotations

import numpy as np

TOLERANCE = 1e-10
"""Largest accepted deviation of WᵀW from I, and residual ‖(D − αzzᵀ)w − μw‖ / λ₁."""

MAX_ITERATIONS = 80
"""Iterations of the root finder (bisection steps included) before it stops."""

CHUNK = 64
"""Walkers whose roots are solved together (bounds the temporary arrays to CHUNK · k · 226)."""


class LeaveOneOut:
    """The whole set's SVD, from which each walker's left-out eigenwalkers are solved.

    Parameters
    ----------
    centred : ndarray, shape (n, d)
        The walkers' vectors minus their mean.

    Attributes
    ----------
    basis : ndarray, shape (d, r)
        V, the right singular vectors (r = min(n, d)).
    variances : ndarray, shape (r,)
        λ = s², descending: the whole set's scatter along each of them.
    scores : ndarray, shape (n, r)
        Z = U diag(s): each walker in that basis (Y = Z Vᵀ).
    alpha : float
        n / (n − 1).
    """

    def __init__(self, centred: np.ndarray):
        centred = np.asarray(centred, dtype=float)
        n = centred.shape[0]
        u, s, vt = np.linalg.svd(centred, full_matrices=False)
        self.basis = vt.T
        self.variances = s ** 2
        self.scores = u * s
        self.alpha = n / (n - 1)

    def solve(self, rows: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The top k eigenpairs of the scatter matrix without each walker of ``rows``.

        Parameters
        ----------
        rows : ndarray of int, shape (m,)
        k : int
            At most r − 1.

        Returns
        -------
        values : ndarray, shape (m, k)
            Eigenvalues of S − α yᵢyᵢᵀ, descending.
        vectors : ndarray, shape (m, r, k)
            Their eigenvectors in :attr:`basis` coordinates (eigenwalkers = basis @ vectors).
        ok : ndarray of bool, shape (m,)
            False where the check failed: those rows' values and vectors are not to be used.
        """
        rows = np.asarray(rows, dtype=int)
        r = self.variances.size
        if not 0 < k < r:
            raise ValueError(f"k must be within 1 … {r - 1}, got {k}")
        values = np.empty((rows.size, k))
        vectors = np.empty((rows.size, r, k))
        ok = np.zeros(rows.size, dtype=bool)
        for start in range(0, rows.size, CHUNK):
            part = slice(start, start + CHUNK)
            values[part], vectors[part], ok[part] = _top_roots(
                self.variances, self.scores[rows[part]], self.alpha, k)
        return values, vectors, ok


def _top_roots(lam: np.ndarray, z: np.ndarray, alpha: float, k: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Top k eigenpairs of diag(lam) − alpha z zᵀ for each row of z (see the module)."""
    m, r = z.shape
    z2 = (z * z)[:, None, :]  # (m, 1, r)
    upper, lower = lam[:k], lam[1:k + 1]  # the poles around root j
    half = 0.5 * (upper - lower)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # The root is nearer to the lower pole when the secular function is ≥ 0 at the middle.
        middle = np.sum(z2 / (lam - (lower + half)[:, None]), axis=2) - 1.0 / alpha  # (m, k)
        from_lower = middle >= 0
        origin = np.where(from_lower, lower, upper)  # (m, k)
        delta = lam[None, None, :] - origin[:, :, None]  # λₗ − origin, (m, k, r)
        low = np.where(from_lower, 0.0, -half)
        high = np.where(from_lower, half, 0.0)
        tau = 0.5 * (low + high)
        above = np.arange(r)[None, None, :] <= np.arange(k)[None, :, None]  # poles λₗ ≥ λⱼ
        pole_up = np.where(from_lower, 2 * half, 0.0)  # δⱼ
        pole_down = np.where(from_lower, 0.0, -2 * half)  # δⱼ₊₁
        active = np.ones((m, k), dtype=bool)
        for _ in range(MAX_ITERATIONS):
            index = np.nonzero(active)
            if index[0].size == 0:
                break
            t = tau[index]
            diff = delta[index] - t[:, None]  # λₗ − μ, (a, r)
            terms = z2[index[0], 0] / diff
            slopes = terms / diff
            up = above[0, index[1]]
            psi, dpsi = np.sum(terms * up, axis=1), np.sum(slopes * up, axis=1)
            phi, dphi = np.sum(terms * ~up, axis=1), np.sum(slopes * ~up, axis=1)
            g = psi + phi - 1.0 / alpha
            lo, hi = low[index], high[index]
            lo = np.where(g < 0, t, lo)
            hi = np.where(g > 0, t, hi)
            # Two poles: ψ ≈ a₁ + b₁/(P − t), φ ≈ a₂ + b₂/(Q − t), matching value and slope.
            p, q = pole_up[index], pole_down[index]
            b1, b2 = dpsi * (p - t) ** 2, dphi * (q - t) ** 2
            w = psi - b1 / (p - t) + phi - b2 / (q - t) - 1.0 / alpha
            # w (P − x)(Q − x) + b₁ (Q − x) + b₂ (P − x) = 0, i.e. w x² − B x + C = 0.
            big_b = w * (p + q) + b1 + b2
            big_c = w * p * q + b1 * q + b2 * p
            root = np.sqrt(np.maximum(big_b * big_b - 4 * w * big_c, 0.0))
            near = 2 * big_c / (big_b + np.copysign(root, big_b))
            far = np.where(w != 0, (big_b + np.copysign(root, big_b)) / (2 * w), np.nan)
            eps = np.finfo(float).eps
            new = np.where((near >= lo) & (near <= hi), near,
                           np.where((far >= lo) & (far <= hi), far, 0.5 * (lo + hi)))
            # Converged: the secular function is zero to its rounding error, or the step is.
            done = ((np.abs(g) <= 16 * eps * (psi - phi + 1.0 / alpha))
                    | (np.abs(new - t) <= 4 * eps * np.abs(t))
                    | (hi - lo <= 4 * eps * (np.abs(lo) + np.abs(hi))))
            new = np.where(np.abs(g) <= 16 * eps * (psi - phi + 1.0 / alpha), t, new)
            tau[index] = new
            low[index], high[index] = lo, hi
            active[index] = ~done
        converged = ~active.any(axis=1)
        values = origin + tau  # (m, k)
        vectors = z[:, None, :] / (delta - tau[:, :, None])  # (m, k, r)
        vectors /= np.linalg.norm(vectors, axis=2, keepdims=True)
        residual = ((lam[None, None, :] - values[:, :, None]) * vectors
                    - alpha * z[:, None, :] * np.sum(z[:, None, :] * vectors, axis=2,
                                                     keepdims=True))
        bad_residual = np.linalg.norm(residual, axis=2).max(axis=1) > TOLERANCE * lam[0]
        gram = vectors @ vectors.transpose(0, 2, 1)
        bad_gram = np.abs(gram - np.eye(k)).max(axis=(1, 2)) > TOLERANCE
    ok = (converged & ~bad_residual & ~bad_gram & np.isfinite(values).all(axis=1)
          & np.isfinite(vectors).all(axis=(1, 2)))
    return values, vectors.transpose(0, 2, 1), ok
