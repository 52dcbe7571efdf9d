"""The eigenwalker space: principal components of walker vectors (Troje 2002, eqs. 2–4).

In the seed's matrix notation walkers are columns, W = V0 + V K. This estimator follows scikit-learn
and keeps walkers as rows: ``components_`` is Vᵀ (one eigenwalker per row), ``scores_`` is Kᵀ (one
walker per row), ``mean_`` is v0, so that ``vectors ≈ mean_ + scores_ @ components_``.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np

from .blas import one_blas_thread
from .size import body_height, scale_positions, size_factors
from .skeleton import JOINTS
from .vector import OMEGA_SCALE, VECTOR_LENGTH, check_vector

logger = logging.getLogger(__name__)

SPACE_FORMAT_VERSION = 1
SIZE_FORMAT_VERSION = 2
"""The ``.npz`` version of a size-normalised space (:meth:`EigenwalkerSpace.save`): older readers,
which would project walkers without scaling them, refuse it. A space without size normalisation is
written as version 1, as before."""
DEFAULT_COMPONENTS = 15
"""Eigenwalkers kept by default: the seed's 15 (about 80% of the variance of its 80 walkers)."""

SPACE_TOLERANCE = 1e-8
"""Largest difference for two spaces to count as the same (:meth:`EigenwalkerSpace.matches`): of the
eigenwalkers (unit vectors) absolutely, of the mean walker relative to its largest entry (at least
1). Bitwise checksums are not compared, because the same walkers fitted with another linear-algebra
library differ by about 1e-13."""

ORTHONORMAL_TOLERANCE = 1e-6
"""Allowed error of the eigenwalkers' unit lengths and orthogonality in arrays given to
:meth:`EigenwalkerSpace.from_arrays` (e.g. read back from a JSON file)."""


def _float_array(name: str, values) -> np.ndarray:
    """``values`` as a new float array, or a ValueError naming the parameter."""
    try:
        return np.array(values, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"The {name!r} parameter must be an array of numbers ({err}).") from None


class NotFittedError(ValueError, AttributeError):
    """An :class:`EigenwalkerSpace` is used before it has what the call needs (as scikit-learn's
    ``NotFittedError``, it is both a ValueError and an AttributeError)."""


def default_components(n_walkers: int) -> int:
    """The default number of eigenwalkers for a set: 15, or n_walkers − 1 if the set is smaller.

    A set of n walkers spans at most n − 1 directions around its mean; a smaller set is said so.
    """
    k = min(DEFAULT_COMPONENTS, max(n_walkers - 1, 1))
    if k < DEFAULT_COMPONENTS:
        logger.warning("Only %d walkers: keeping %d eigenwalker%s instead of the default %d.",
                       n_walkers, k, "" if k == 1 else "s", DEFAULT_COMPONENTS)
    return k


class EigenwalkerSpace:
    """PCA of walker vectors with deterministic signs.

    Parameters
    ----------
    n_components : int or float, default 15
        An int keeps that many eigenwalkers (1 … min(n_walkers − 1, 226)); a float in (0, 1) keeps
        the fewest whose cumulative explained variance reaches that fraction.
    normalise_size : bool, default False
        Scale every walker to the training walkers' mean height before the PCA
        (:mod:`stimuli.size`); :meth:`transform` then scales new walkers to that height too, and
        :meth:`inverse_transform` gives walkers of that height.

    Attributes
    ----------
    mean_ : ndarray, shape (226,)
        The mean walker v0.
    components_ : ndarray, shape (n_components_, 226)
        The eigenwalkers, unit length, orthogonal, ordered by variance. Each one's sign is fixed so
        that its entry of largest magnitude is positive.
    scores_ : ndarray, shape (n_walkers, n_components_)
        The training walkers' coordinates (K in the seed).
    explained_variance_ : ndarray, shape (n_components_,)
        Variance along each eigenwalker (ddof = 1).
    explained_variance_ratio_ : ndarray, shape (n_components_,)
        Fraction of the total variance of all walker vectors, including what is dropped.
    singular_values_ : ndarray, shape (n_components_,)
    walker_ids_ : ndarray of str, shape (n_walkers,)
    n_components_ : int
    n_walkers_ : int
    reference_height_ : float or None
        With ``normalise_size``: the mean head-to-ankle height (mm) every walker is scaled to;
        else None.
    size_factors_ : ndarray, shape (n_walkers,), or None
        With ``normalise_size``: the factor each training walker was scaled by; else None.

    A space is made by :meth:`fit`, read by :meth:`load`, or rebuilt from its arrays by
    :meth:`from_arrays` (e.g. from an ``axes.json`` file, which holds no scores); a space from arrays
    has only the attributes it was given, and a method that needs a missing one raises
    :class:`NotFittedError` naming it.
    """

    def __init__(self, n_components: int | float = 15, normalise_size: bool = False):
        self.n_components = n_components
        self.normalise_size = normalise_size

    # scikit-learn's estimator API, so that clone(), pipelines and grid searches work; scikit-learn
    # itself is not needed (it is imported only when it asks for its tags).
    def get_params(self, deep: bool = True) -> dict:
        """The parameters of ``__init__`` by name (``deep`` is accepted for scikit-learn)."""
        return {"n_components": self.n_components, "normalise_size": self.normalise_size}

    def set_params(self, **params) -> EigenwalkerSpace:
        """Set parameters of ``__init__`` by name (checked when :meth:`fit` runs); returns self."""
        for name, value in params.items():
            if name not in self.get_params():
                raise ValueError(f"Invalid parameter {name!r} for EigenwalkerSpace. The allowed "
                                 f"ones are 'n_components' and 'normalise_size'.")
            setattr(self, name, value)
        return self

    def __sklearn_tags__(self):
        """scikit-learn's tags: a transformer of dense 2-D arrays that needs no y."""
        from sklearn.utils import Tags, TargetTags, TransformerTags

        return Tags(estimator_type=None, target_tags=TargetTags(required=False),
                    transformer_tags=TransformerTags())

    def __repr__(self) -> str:
        sized = f", normalise_size={self.normalise_size!r}" if self.normalise_size else ""
        return f"EigenwalkerSpace(n_components={self.n_components!r}{sized})"

    # ------------------------------------------------------------------------------------------
    def _resolve_k(self, ratios: np.ndarray, max_k: int) -> int:
        k = self.n_components
        if isinstance(k, bool) or not isinstance(k, (int, float, np.integer, np.floating)):
            raise TypeError(f"The 'n_components' parameter must be an int or a float in (0, 1), "
                            f"but got {k!r}.")
        if isinstance(k, (float, np.floating)) and not float(k).is_integer():
            if not 0.0 < k < 1.0:
                raise ValueError(f"Invalid value for the 'n_components' parameter. A fraction of "
                                 f"variance must lie in (0, 1), but got {k!r}.")
            return int(min(np.searchsorted(np.cumsum(ratios), k - 1e-12) + 1, max_k))
        k = int(k)
        if not 1 <= k <= max_k:
            raise ValueError(f"Invalid value for the 'n_components' parameter. With these walkers "
                             f"the allowed range is [1, {max_k}], but got {k}.")
        return k

    def fit(self, vectors: np.ndarray, y=None, walker_ids=None) -> EigenwalkerSpace:
        """Fit the space to walker vectors.

        Parameters
        ----------
        vectors : ndarray, shape (n_walkers, 226)
        y : ignored
            Not used; there for scikit-learn's pipelines, which pass it.
        walker_ids : sequence of str, optional

        Returns
        -------
        self
        """
        data = check_vector(vectors, "vectors")
        if data.ndim != 2:
            raise ValueError(f"vectors must be a 2-D array (n_walkers, 226), got {data.shape}.")
        n = data.shape[0]
        if n < 2:
            raise ValueError(f"An eigenwalker space needs at least 2 walkers, got {n}.")
        if not isinstance(self.normalise_size, (bool, np.bool_)):
            raise TypeError(f"The 'normalise_size' parameter must be True or False, but got "
                            f"{self.normalise_size!r}.")
        reference, factors = None, None
        if self.normalise_size:
            reference = float(np.mean(body_height(data)))
            factors = size_factors(data, reference)
            data = scale_positions(data, factors)
        ids = np.array([str(i) for i in range(n)] if walker_ids is None else list(walker_ids),
                       dtype=str)
        if ids.shape != (n,):
            raise ValueError(f"walker_ids has {ids.shape[0]} entries for {n} walkers.")

        mean = data.mean(axis=0)
        centred = data - mean
        with one_blas_thread():  # the same bits (and checksum) whatever the caller's threads
            u, s, vt = np.linalg.svd(centred, full_matrices=False)
        variance = s**2 / (n - 1)
        total = variance.sum()
        if total <= 0:
            raise ValueError("All walker vectors are identical; there is no variance to analyse.")
        ratios = variance / total
        max_k = min(n - 1, VECTOR_LENGTH)
        k = self._resolve_k(ratios[:max_k], max_k)

        vt = vt[:k]
        u = u[:, :k]
        flip = np.sign(vt[np.arange(k), np.argmax(np.abs(vt), axis=1)])
        flip[flip == 0] = 1.0
        vt *= flip[:, None]
        u *= flip[None, :]

        self.mean_ = mean
        self.components_ = vt
        self.scores_ = u * s[:k]
        self.singular_values_ = s[:k]
        self.explained_variance_ = variance[:k]
        self.explained_variance_ratio_ = ratios[:k]
        self.walker_ids_ = ids
        self.n_components_ = k
        self.n_walkers_ = n
        self.n_features_in_ = VECTOR_LENGTH
        self.reference_height_ = reference
        self.size_factors_ = factors
        if factors is not None:
            logger.info("Size normalised: every walker scaled to %.1f mm head-to-ankle height "
                        "(factors %.3f to %.3f)", reference, factors.min(), factors.max())
        logger.info("Eigenwalker space: %d walkers, %d components, %.1f%% of the variance",
                    n, k, 100 * ratios[:k].sum())
        return self

    @classmethod
    def from_arrays(cls, mean: np.ndarray, components: np.ndarray,
                    explained_variance: np.ndarray, *, walker_ids=(),
                    scores: np.ndarray | None = None,
                    explained_variance_ratio: np.ndarray | None = None,
                    singular_values: np.ndarray | None = None,
                    reference_height: float | None = None,
                    size_factors: np.ndarray | None = None) -> EigenwalkerSpace:
        """A fitted space from its arrays, checked (shapes, finite values, orthonormal rows).

        Parameters
        ----------
        mean : ndarray, shape (226,)
            The mean walker v0.
        components : ndarray, shape (k, 226)
            The eigenwalkers, one per row, orthonormal (within :data:`ORTHONORMAL_TOLERANCE`).
        explained_variance : ndarray, shape (k,)
            Variance of the walkers along each eigenwalker (positive).
        walker_ids : sequence of str, optional
            The training walkers (``n_walkers_`` is their number; 0 when not known).
        scores : ndarray, shape (n_walkers, k), optional
            The training walkers' scores; without them ``scores_`` is missing (and :meth:`save`,
            which stores them, refuses).
        explained_variance_ratio, singular_values : ndarray, shape (k,), optional
            Set when given (the ratio needs the total variance, which the other arrays do not
            hold).
        reference_height : float, optional
            The height (mm) walkers are scaled to before projection: a size-normalised space
            (``normalise_size=True``). None for a space without size normalisation.
        size_factors : ndarray, shape (n_walkers,), optional
            The training walkers' scale factors, with ``reference_height``.

        Returns
        -------
        EigenwalkerSpace

        Raises
        ------
        ValueError
            Naming the parameter at fault and what it should be.
        """
        mean = np.array(check_vector(mean, "mean"), dtype=float)
        if mean.shape != (VECTOR_LENGTH,):
            raise ValueError(f"The 'mean' parameter must be one walker vector ({VECTOR_LENGTH},), "
                             f"but got shape {mean.shape}.")
        components = _float_array("components", components)
        if components.ndim != 2 or components.shape[1] != VECTOR_LENGTH or not components.shape[0]:
            raise ValueError(f"The 'components' parameter must have shape (k, {VECTOR_LENGTH}) "
                             f"with k ≥ 1, but got {components.shape}.")
        k = components.shape[0]
        if not np.isfinite(components).all():
            raise ValueError("The 'components' parameter contains non-finite values.")
        gram_error = float(np.max(np.abs(components @ components.T - np.eye(k))))
        if gram_error > ORTHONORMAL_TOLERANCE:
            raise ValueError(f"The 'components' parameter must hold orthonormal rows (within "
                             f"{ORTHONORMAL_TOLERANCE:g}), but their Gram matrix is off by "
                             f"{gram_error:.3g}.")

        def per_component(name: str, values) -> np.ndarray:
            array = _float_array(name, values)
            if array.shape != (k,) or not np.isfinite(array).all():
                raise ValueError(f"The {name!r} parameter must hold {k} finite numbers (one per "
                                 f"component), but got shape {array.shape}.")
            return array

        variance = per_component("explained_variance", explained_variance)
        if not (variance > 0).all():
            raise ValueError(f"The 'explained_variance' parameter must be positive, but got "
                             f"{variance.min():g}.")
        ids = np.array([str(i) for i in walker_ids], dtype=str)
        if reference_height is not None:
            reference_height = float(reference_height)
            if not (np.isfinite(reference_height) and reference_height > 0):
                raise ValueError(f"The 'reference_height' parameter must be a positive number of "
                                 f"mm, but got {reference_height!r}.")
        if size_factors is not None:
            if reference_height is None:
                raise ValueError("The 'size_factors' parameter needs 'reference_height'.")
            size_factors = _float_array("size_factors", size_factors)
            if size_factors.shape != (ids.size,) or not (size_factors > 0).all():
                raise ValueError(f"The 'size_factors' parameter must hold one positive factor "
                                 f"per walker ({ids.size}), but got shape {size_factors.shape}.")
        space = cls(n_components=k, normalise_size=reference_height is not None)
        space.reference_height_, space.size_factors_ = reference_height, size_factors
        space.mean_, space.components_, space.explained_variance_ = mean, components, variance
        if scores is not None:
            scores = _float_array("scores", scores)
            if scores.ndim != 2 or scores.shape[1] != k or not np.isfinite(scores).all():
                raise ValueError(f"The 'scores' parameter must be finite with shape (n_walkers, "
                                 f"{k}), but got {scores.shape}.")
            if ids.size != scores.shape[0]:
                raise ValueError(f"The 'walker_ids' parameter has {ids.size} entries for the "
                                 f"{scores.shape[0]} walkers of 'scores'.")
            space.scores_ = scores
        if explained_variance_ratio is not None:
            space.explained_variance_ratio_ = per_component("explained_variance_ratio",
                                                            explained_variance_ratio)
        if singular_values is not None:
            space.singular_values_ = per_component("singular_values", singular_values)
        space.walker_ids_ = ids
        space.n_components_ = k
        space.n_walkers_ = int(ids.size)
        space.n_features_in_ = VECTOR_LENGTH
        return space

    def fit_transform(self, vectors: np.ndarray, y=None, walker_ids=None) -> np.ndarray:
        """:meth:`fit`, then the training walkers' scores (a copy of ``scores_``)."""
        return self.fit(vectors, walker_ids=walker_ids).scores_.copy()

    def check_fitted(self, *attributes: str) -> None:
        """Raise :class:`NotFittedError` unless the space is fitted and has ``attributes``.

        Parameters
        ----------
        *attributes : str
            Fitted attributes the caller needs beyond ``mean_`` and ``components_`` (e.g.
            ``"scores_"``).
        """
        if not hasattr(self, "components_"):
            raise NotFittedError("This EigenwalkerSpace is not fitted yet; call fit(), load() or "
                                 "from_arrays() first.")
        missing = [name for name in attributes if not hasattr(self, name)]
        if missing:
            raise NotFittedError(f"This EigenwalkerSpace has no {', '.join(missing)}: it was made "
                                 "with from_arrays() without them (an axes.json file holds no "
                                 "scores); fit() or load() the walkers' space instead.")

    def mismatch(self, other: EigenwalkerSpace, tol: float = SPACE_TOLERANCE) -> str | None:
        """How ``other`` differs from this space beyond ``tol``, in words; None if it does not.

        The components are compared absolutely, the mean walker relative to its largest entry
        (at least 1), as in :data:`SPACE_TOLERANCE`.
        """
        self.check_fitted()
        other.check_fitted()
        if other.components_.shape != self.components_.shape:
            return f"it has {other.n_components_} eigenwalkers, not {self.n_components_}"
        if (self.reference_height_ is None) != (other.reference_height_ is None):
            sized = self if self.reference_height_ is not None else other
            return (f"{'it' if sized is other else 'the other'} normalises walkers to "
                    f"{sized.reference_height_:.1f} mm height and "
                    f"{'the other' if sized is other else 'it'} does not")
        if self.reference_height_ is not None and abs(
                other.reference_height_ - self.reference_height_) > tol * self.reference_height_:
            return (f"it normalises walkers to {other.reference_height_:.6g} mm height, not "
                    f"{self.reference_height_:.6g}")
        mean_error = float(np.max(np.abs(other.mean_ - self.mean_))) / max(
            1.0, float(np.max(np.abs(self.mean_))))
        if mean_error > tol:
            return f"its mean walker differs by up to {mean_error:.3g} (relative)"
        component_error = float(np.max(np.abs(other.components_ - self.components_)))
        if component_error > tol:
            return f"its eigenwalkers differ by up to {component_error:.3g}"
        return None

    def matches(self, other: EigenwalkerSpace, tol: float = SPACE_TOLERANCE) -> bool:
        """Whether ``other`` is numerically this space (see :meth:`mismatch`)."""
        return self.mismatch(other, tol) is None

    def normalised(self, vectors: np.ndarray) -> np.ndarray:
        """Walker vectors as the space sees them: scaled to ``reference_height_`` when the space
        normalises size (each walker by its own factor), else unchanged."""
        self.check_fitted()
        vectors = check_vector(vectors, "vectors")
        if self.reference_height_ is None:
            return vectors
        return scale_positions(vectors, size_factors(vectors, self.reference_height_))

    def transform(self, vectors: np.ndarray) -> np.ndarray:
        """Scores of walker vectors, shape (..., n_components_) (scaled to the reference height
        first when the space normalises size)."""
        return (self.normalised(vectors) - self.mean_) @ self.components_.T

    def inverse_transform(self, scores: np.ndarray) -> np.ndarray:
        """Walker vectors from scores, shape (..., 226)."""
        self.check_fitted()
        scores = np.asarray(scores, dtype=float)
        if scores.shape[-1] != self.n_components_:
            raise ValueError(f"scores must have {self.n_components_} entries on the last axis, "
                             f"got shape {scores.shape}.")
        return self.mean_ + scores @ self.components_

    def residual(self, vectors: np.ndarray) -> np.ndarray:
        """Length of each vector's part outside the space (distance to its reconstruction; of the
        size-normalised vector when the space normalises size)."""
        vectors = self.normalised(vectors)
        return np.linalg.norm(vectors - self.inverse_transform(self.transform(vectors)), axis=-1)

    def checksum(self) -> str:
        """SHA-256 of the mean and components, to tie derived files to this exact space."""
        self.check_fitted()
        digest = hashlib.sha256()
        digest.update(np.ascontiguousarray(self.mean_, dtype="<f8").tobytes())
        digest.update(np.ascontiguousarray(self.components_, dtype="<f8").tobytes())
        if self.reference_height_ is not None:  # spaces without it keep their checksums
            digest.update(np.float64(self.reference_height_).astype("<f8").tobytes())
        return digest.hexdigest()

    # ------------------------------------------------------------------------------------------
    def save(self, path: Path | str) -> Path:
        """Write the fitted space to an ``.npz`` file (refusing to overwrite)."""
        self.check_fitted("scores_", "explained_variance_ratio_", "singular_values_")
        path = Path(path)
        sized = {}
        if self.reference_height_ is not None:
            sized = {"reference_height": self.reference_height_,
                     "size_factors": (self.size_factors_ if self.size_factors_ is not None
                                      else np.ones(self.n_walkers_))}
        with open(path, "xb") as handle:
            np.savez(
                handle,
                format_version=SIZE_FORMAT_VERSION if sized else SPACE_FORMAT_VERSION,
                mean=self.mean_,
                components=self.components_,
                scores=self.scores_,
                explained_variance=self.explained_variance_,
                explained_variance_ratio=self.explained_variance_ratio_,
                singular_values=self.singular_values_,
                walker_ids=self.walker_ids_,
                omega_scale=OMEGA_SCALE,
                joints=np.array(JOINTS),
                **sized,
            )
        return path

    @classmethod
    def load(cls, path: Path | str) -> EigenwalkerSpace:
        """Read a space written by :meth:`save`, checking that it fits this software."""
        path = Path(path)
        try:
            archive = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise ValueError(f"{path}: cannot be read as an eigenwalker space; expected the .npz "
                             f"file that 'eigenwalkers fit' writes ({err}).") from err
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError(f"{path}: not an eigenwalker space file; expected the .npz file that "
                             "'eigenwalkers fit' writes.")
        with archive:
            needed = {"format_version", "mean", "components", "scores", "explained_variance",
                      "explained_variance_ratio", "singular_values", "walker_ids", "omega_scale",
                      "joints"}
            missing = sorted(needed - set(archive.files))
            if missing:
                raise ValueError(f"{path}: not an eigenwalker space file; it lacks {missing}.")
            version = int(archive["format_version"])
            if version not in (SPACE_FORMAT_VERSION, SIZE_FORMAT_VERSION):
                raise ValueError(f"{path}: format version {version} is not supported (this "
                                 f"software reads {SPACE_FORMAT_VERSION} and "
                                 f"{SIZE_FORMAT_VERSION}).")
            if version == SIZE_FORMAT_VERSION and "reference_height" not in archive.files:
                raise ValueError(f"{path}: a size-normalised space file without its "
                                 "reference_height.")
            if float(archive["omega_scale"]) != OMEGA_SCALE:
                raise ValueError(f"{path}: omega_scale {float(archive['omega_scale'])} differs "
                                 f"from this software's {OMEGA_SCALE}.")
            if tuple(archive["joints"]) != JOINTS:
                raise ValueError(f"{path}: its joints differ from this software's skeleton.")
            try:
                return cls.from_arrays(
                    archive["mean"], archive["components"], archive["explained_variance"],
                    walker_ids=archive["walker_ids"], scores=archive["scores"],
                    explained_variance_ratio=archive["explained_variance_ratio"],
                    singular_values=archive["singular_values"],
                    reference_height=(float(archive["reference_height"])
                                      if version == SIZE_FORMAT_VERSION else None),
                    size_factors=(archive["size_factors"] if version == SIZE_FORMAT_VERSION
                                  else None))
            except ValueError as err:
                raise ValueError(f"{path}: not a valid eigenwalker space ({err})") from err
