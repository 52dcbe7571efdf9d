"""Axes in the eigenwalker space (``axes.json``) and walkers synthesised along them.

An axis is a linear discriminant function of the eigenwalker scores (Troje 2002, eqs. 5–6): the
coefficients ``c`` of the least-squares solution of ``c K = r`` (K the walkers' scores, r the trait:
±1 for sex, kilograms for weight, the mean rating for a rated scale), and its direction in walker space,
the unit vector ``V cᵀ / |V cᵀ|``. A walker α population-SDs along an axis is::

    w = mean + α · sd · direction

where ``sd`` is the SD of the training walkers' projections on ``direction``. Several axes add up:
``mean + Σ α_i sd_i direction_i``.

That direction is a *filter*: the weights that read the trait off a walker. What differs between
walkers with high and low r is the axis's *pattern* (Haufe et al. 2014, "On the interpretation of
weight vectors of linear models in multivariate neuroimaging"), the covariance of the walkers with
the prediction, Cov(W) V cᵀ, which in the eigenwalker space is ``p = Cov(K) c`` (for least squares
also Cov(K, r)): its direction is ``V pᵀ / |V pᵀ|``, with its own population SD. The two coincide
only when the trait lies along one eigenwalker; the filter also weighs low-variance components that
cancel what the trait does not explain. Both are stored; ``synthesize(…, direction="pattern")`` moves
along the pattern. The seed's eq. 6 is the filter, and stays the default.

The file format (``docs/formats.md``, "axes.json") carries the eigenwalker space with it, so
that a reader can synthesise walkers without the walker set::

    {"format": "eigenwalkers-axes", "version": 1, "software_version": "...", "created_at": "...",
     "space": {"n_components": k, "checksum": "...", "walker_ids": [...], "mean": [226],
               "components": [[226] x k], "explained_variance": [k], "omega_scale": 100,
               "joints": [15 names][, "size_normalisation": {"reference_height_mm", "definition",
               "factors": [n]}]},
     "axes": [{"name", "kind", "target", "unit", "coefficients", "intercept", "direction", "sd",
               "metrics", "description"[, "prediction"][, "pattern": {"coefficients",
               "direction", "sd", "cosine", "description"}][, "alpha_unit"]}, ...]
     [, "population": {"space_checksum": "...", ...}, "linearisation": {...}]}

A file whose space normalises size (``python -m stimuli fit --normalise-size``) has version 2, so
that readers that do not scale walkers before projecting them refuse it; every other file has
version 1 (its other additions, such as the patterns, can be ignored by older readers).

:func:`read_axes` checks all of it (shapes, finite numbers, unit and orthonormal vectors, the space's
checksum, each direction against its coefficients) and names the entry at fault.

An axis's optional ``alpha_unit`` says what one step of α is when it is not one population SD
(:data:`ALPHA_UNIT`): BMWalker.js's axes (``import bmwalker``) count ``"BMWalker.js units"``, the
lab's attribute values. A description written by ``analysis run`` holds ``training_range``, the
lowest and highest α of the training walkers along that direction (:meth:`Axis.training_range`).

Each axis's ``metrics`` are an :class:`stimuli.records.AxisMetrics`. Three optional entries, added
by ``analysis run`` for reading attributes off new walkers (``python -m analysis predict``), are
checked here and interpreted there: each axis's ``prediction`` (a
:class:`stimuli.records.PredictionEntry`: calibration, leave-one-out interval, training range), the
document's ``population`` (a :class:`stimuli.records.PopulationReference`: the training walkers'
distances and residuals; it must name the space's checksum, so that it cannot be combined with
another space) and ``linearisation`` (the settings the training walkers were linearised with). Files
without them are read as before; readers that do not know them ignore them, so the format version
stays 1.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from .checks import check_number, check_option
from .records import AxisMetrics, PredictionEntry, plain
from .reference import PopulationReference
from .size import HEIGHT_DEFINITION
from .skeleton import JOINTS
from .space import EigenwalkerSpace
from .vector import OMEGA_SCALE, VECTOR_LENGTH, check_vector

AXES_FORMAT = "eigenwalkers-axes"
AXES_FORMAT_VERSION = 1
SIZE_AXES_FORMAT_VERSION = 2
"""The version of an axes file whose space normalises size (older readers refuse it)."""
DIRECTIONS = ("filter", "pattern")
"""What :func:`synthesize` moves along: the discriminant (seed eq. 6) or its pattern."""
AXIS_KINDS = ("attribute", "rating")
AXIS_FIELDS = ("name", "kind", "target", "unit", "coefficients", "intercept", "direction", "sd",
               "metrics", "description")
OPTIONAL_AXIS_FIELDS = ("prediction", "pattern")
OPTIONAL_DOCUMENT_FIELDS = ("population", "linearisation")
ALPHA_UNIT = "population SD"
"""What one step of α counts on an axis that does not say otherwise (its ``alpha_unit``)."""
TOLERANCE = 1e-6
"""Allowed error of unit lengths, orthonormality and direction-versus-coefficients on reading."""


class AxesFileError(ValueError):
    """An axes file is malformed; the message names the file and the entry at fault."""


@dataclass
class AxisPattern:
    """The pattern of an axis (see the module): what differs between walkers along it.

    Attributes
    ----------
    coefficients : ndarray, shape (k,)
        p = Cov(K) c, over the walkers the axis was fitted to (ddof = 1).
    direction : ndarray, shape (226,)
        Unit vector V pᵀ / |V pᵀ| in walker space.
    sd : float
        SD of those walkers' projections on ``direction``.
    cosine : float
        Cosine between this direction and the filter's.
    description : dict
        Gait features of the walkers synthesised along the pattern.
    """

    coefficients: np.ndarray
    direction: np.ndarray
    sd: float
    cosine: float
    description: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"coefficients": [float(v) for v in self.coefficients],
                "direction": [float(v) for v in self.direction], "sd": float(self.sd),
                "cosine": float(self.cosine), "description": plain(self.description)}


@dataclass
class Axis:
    """One discriminant axis of an eigenwalker space.

    Attributes
    ----------
    name : str
        ``sex``, ``weight_kg``, ``age_years`` or the first pole of a rated scale (``happy``).
    kind : {'attribute', 'rating'}
    target : str
        What r is, in words (e.g. "+1 male, -1 female").
    unit : str
        Unit of r and of predictions.
    coefficients : ndarray, shape (k,)
        c of c K = r.
    intercept : float
        Added to ``scores @ coefficients`` to predict r (the mean of r over the training walkers when
        their scores are mean-free).
    direction : ndarray, shape (226,)
        Unit vector V cᵀ / |V cᵀ| in walker space.
    sd : float
        SD of the training walkers' projections on ``direction`` (one "population SD").
    metrics : AxisMetrics
        How well the axis predicts r (R², leave-one-out, permutation p-value, walkers used).
    description : dict
        Gait features of the walkers synthesised along the axis.
    prediction : PredictionEntry or None
        What predicting new walkers needs beyond c and the intercept (see ``analysis.predict``);
        None when the file has none.
    pattern : AxisPattern or None
        The axis's pattern; None in files written before patterns were stored.
    alpha_unit : str
        What one step of α is: :data:`ALPHA_UNIT` (``sd`` is one population SD), or e.g.
        ``"BMWalker.js units"`` for the lab's published axes, whose ``sd`` is the length of the
        lab's axis vector.
    """

    name: str
    kind: str
    target: str
    unit: str
    coefficients: np.ndarray
    intercept: float
    direction: np.ndarray
    sd: float
    metrics: AxisMetrics = field(default_factory=AxisMetrics)
    description: dict = field(default_factory=dict)
    prediction: PredictionEntry | None = None
    pattern: AxisPattern | None = None
    alpha_unit: str = ALPHA_UNIT

    @property
    def alpha_word(self) -> str:
        """α's unit after a number: ``SD`` for population SDs (``+3 SD``), else ``alpha_unit``."""
        return "SD" if self.alpha_unit == ALPHA_UNIT else self.alpha_unit

    def training_range(self, direction: str = "filter") -> tuple[float, float] | None:
        """The lowest and highest α of the walkers the axis was fitted to along ``direction``
        ('filter' or 'pattern'), as its description records them (``analysis run``); None when it
        records none (imported axes such as BMWalker.js's, older files)."""
        check_option("direction", direction, DIRECTIONS)
        if direction == "filter":
            description = self.description
        else:
            description = self.pattern.description if self.pattern is not None else {}
        span = description.get("training_range")
        if not (isinstance(span, list) and len(span) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in span)):
            return None
        return float(span[0]), float(span[1])

    def along(self, direction: str = "filter") -> tuple[np.ndarray, float]:
        """The unit direction and the population SD of ``direction`` ('filter' or 'pattern').

        Raises
        ------
        ValueError
            For another ``direction``, or 'pattern' on an axis that has none.
        """
        check_option("direction", direction, DIRECTIONS)
        if direction == "filter":
            return self.direction, self.sd
        if self.pattern is None:
            raise ValueError(f"The axis {self.name!r} has no pattern: a pattern is computed from "
                             "the walkers an axis was fitted to, and this file has none (it was "
                             "written before patterns were stored, or it holds published axes "
                             "such as BMWalker.js's, which come without their walkers); make the "
                             "axes again from the walkers with 'eigenwalkers analyse', or move "
                             "along the filter (direction='filter', --direction filter).")
        return self.pattern.direction, self.pattern.sd

    def predict(self, scores: np.ndarray) -> np.ndarray:
        """Predicted r of walkers from their eigenwalker scores, shape (..., k) -> (...)."""
        return self.intercept + np.asarray(scores, dtype=float) @ self.coefficients

    def to_dict(self) -> dict:
        out = {"name": self.name, "kind": self.kind, "target": self.target, "unit": self.unit,
               "coefficients": [float(v) for v in self.coefficients],
               "intercept": float(self.intercept),
               "direction": [float(v) for v in self.direction], "sd": float(self.sd),
               "metrics": self.metrics.to_dict(), "description": plain(self.description)}
        if self.prediction is not None:
            out["prediction"] = self.prediction.to_dict()
        if self.pattern is not None:
            out["pattern"] = self.pattern.to_dict()
        if self.alpha_unit != ALPHA_UNIT:
            out["alpha_unit"] = self.alpha_unit
        return out


@dataclass
class AxesDocument:
    """The content of an ``axes.json`` file: the eigenwalker space and its axes.

    Attributes
    ----------
    space : EigenwalkerSpace
        Rebuilt from the file (mean, components, explained variance, walker ids; no scores).
    axes : list of Axis
    software_version, created_at : str
    path : Path or None
        The file it was read from.
    population : PopulationReference or None
        The training walkers' distances and residuals (``analysis.extrapolation``); None if none.
    linearisation : dict
        Settings the training walkers were linearised with; empty if the file does not say.
    """

    space: EigenwalkerSpace
    axes: list[Axis]
    software_version: str = ""
    created_at: str = ""
    path: Path | None = None
    population: PopulationReference | None = None
    linearisation: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [a.name for a in self.axes]

    def __getitem__(self, name: str) -> Axis:
        for axis in self.axes:
            if axis.name == name:
                return axis
        raise KeyError(f"No axis {name!r}; the axes are {', '.join(map(repr, self.names))}.")

    def synthesize(self, alphas: Mapping[str, float], *, base: np.ndarray | None = None,
                   direction: str = "filter") -> np.ndarray:
        """The walker ``base + Σ α sd direction`` (see :func:`synthesize`)."""
        return synthesize(self, alphas, base=base, direction=direction)


# ----------------------------------------------------------------------------------------------
def _check_axis_against_space(axis: Axis, components: np.ndarray, where: str) -> None:
    if axis.kind not in AXIS_KINDS:
        raise AxesFileError(f"{where}: 'kind' must be 'attribute' or 'rating', got {axis.kind!r}.")
    if not (math.isfinite(axis.intercept)):
        raise AxesFileError(f"{where}: 'intercept' must be a finite number, got {axis.intercept!r}.")
    _check_direction(axis.coefficients, axis.direction, axis.sd, components, where, "c")
    if axis.pattern is not None:
        pattern = axis.pattern
        _check_direction(pattern.coefficients, pattern.direction, pattern.sd, components,
                         f"{where}: 'pattern'", "p")
        cosine = float(axis.direction @ pattern.direction)
        if not (math.isfinite(pattern.cosine) and abs(cosine - pattern.cosine) <= TOLERANCE):
            raise AxesFileError(f"{where}: 'pattern' 'cosine' is {pattern.cosine!r}, but its "
                                f"direction and the axis's have cosine {cosine:.9g}.")


def _check_direction(coefficients: np.ndarray, direction: np.ndarray, sd: float,
                     components: np.ndarray, where: str, symbol: str) -> None:
    """A unit direction that is V xᵀ/|V xᵀ| of its coefficients x, with a positive SD."""
    k = components.shape[0]
    if coefficients.shape != (k,):
        raise AxesFileError(f"{where}: 'coefficients' has {coefficients.size} entries; the "
                            f"space has {k} components.")
    if direction.shape != (VECTOR_LENGTH,):
        raise AxesFileError(f"{where}: 'direction' has {direction.size} entries, expected "
                            f"{VECTOR_LENGTH}.")
    for name, values in (("coefficients", coefficients), ("direction", direction)):
        if not np.isfinite(values).all():
            raise AxesFileError(f"{where}: {name!r} contains non-finite values.")
    if not (math.isfinite(sd) and sd > 0):
        raise AxesFileError(f"{where}: 'sd' must be a positive number, got {sd!r}.")
    norm = float(np.linalg.norm(direction))
    if abs(norm - 1.0) > TOLERANCE:
        raise AxesFileError(f"{where}: 'direction' has length {norm:.9g}; it must be a unit vector.")
    c_norm = float(np.linalg.norm(coefficients))
    if c_norm == 0:
        raise AxesFileError(f"{where}: 'coefficients' are all zero; the axis has no direction.")
    expected = components.T @ coefficients / c_norm
    error = float(np.max(np.abs(expected - direction)))
    if error > TOLERANCE:
        raise AxesFileError(f"{where}: 'direction' differs from V {symbol}ᵀ/|V {symbol}ᵀ| of its "
                            f"coefficients by up to {error:.3g}; the file has been altered or "
                            "belongs to another space.")


def _number_list(value: Any, where: str, length: int | None = None) -> np.ndarray:
    if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise AxesFileError(f"{where} must be a list of numbers.")
    array = np.array(value, dtype=float)
    if length is not None and array.shape != (length,):
        raise AxesFileError(f"{where} has {array.size} entries, expected {length}.")
    if not np.isfinite(array).all():
        raise AxesFileError(f"{where} contains non-finite values.")
    return array


def _read_space(document: dict, path: Path) -> EigenwalkerSpace:
    space_doc = document.get("space")
    if not isinstance(space_doc, dict):
        raise AxesFileError(f"{path}: 'space' must be an object with the eigenwalker space.")
    needed = ("n_components", "checksum", "walker_ids", "mean", "components", "explained_variance",
              "omega_scale", "joints")
    missing = [key for key in needed if key not in space_doc]
    if missing:
        raise AxesFileError(f"{path}: 'space' lacks {', '.join(map(repr, missing))}.")
    k = space_doc["n_components"]
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise AxesFileError(f"{path}: space 'n_components' must be a whole number ≥ 1, got {k!r}.")
    if space_doc["omega_scale"] != OMEGA_SCALE:
        raise AxesFileError(f"{path}: space 'omega_scale' is {space_doc['omega_scale']!r}; this "
                            f"software uses {OMEGA_SCALE:g}.")
    if space_doc["joints"] != list(JOINTS):
        raise AxesFileError(f"{path}: space 'joints' {space_doc['joints']!r} differ from this "
                            f"software's skeleton {list(JOINTS)}.")
    mean = _number_list(space_doc["mean"], f"{path}: space 'mean'", VECTOR_LENGTH)
    rows = space_doc["components"]
    if not isinstance(rows, list) or len(rows) != k:
        raise AxesFileError(f"{path}: space 'components' must hold {k} lists of {VECTOR_LENGTH} "
                            "numbers (n_components).")
    components = np.array([_number_list(row, f"{path}: space 'components'[{i}]", VECTOR_LENGTH)
                           for i, row in enumerate(rows)])
    variance = _number_list(space_doc["explained_variance"], f"{path}: space 'explained_variance'",
                            k)
    ids = space_doc["walker_ids"]
    if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
        raise AxesFileError(f"{path}: space 'walker_ids' must be a list of strings.")
    sized = space_doc.get("size_normalisation")
    if (sized is not None) != (document.get("version") == SIZE_AXES_FORMAT_VERSION):
        raise AxesFileError(f"{path}: a file of version {document.get('version')!r} "
                            + ("cannot" if sized is not None else "must") + " have a space "
                            "'size_normalisation' entry.")
    reference, factors = None, None
    if sized is not None:
        if not isinstance(sized, dict):
            raise AxesFileError(f"{path}: space 'size_normalisation' must be an object.")
        reference = sized.get("reference_height_mm")
        factors = _number_list(sized.get("factors"), f"{path}: space 'size_normalisation' "
                               "'factors'", len(ids))
    try:
        space = EigenwalkerSpace.from_arrays(mean, components, variance, walker_ids=ids,
                                             reference_height=reference, size_factors=factors)
    except ValueError as err:
        raise AxesFileError(f"{path}: space: {err}") from None
    if space.checksum() != space_doc["checksum"]:
        raise AxesFileError(f"{path}: the space's mean and components do not match its checksum "
                            f"{space_doc['checksum']!r}; the file has been altered.")
    return space


def _read_axis(entry: Any, i: int, path: Path, components: np.ndarray) -> Axis:
    where = f"{path}: axes[{i}]"
    if not isinstance(entry, dict):
        raise AxesFileError(f"{where} must be an object.")
    missing = [key for key in AXIS_FIELDS if key not in entry]
    if missing:
        raise AxesFileError(f"{where} lacks {', '.join(map(repr, missing))}.")
    name = entry["name"]
    if not isinstance(name, str) or not name:
        raise AxesFileError(f"{where}: 'name' must be a non-empty string, got {name!r}.")
    where = f"{path}: axes[{i}] ({name!r})"
    for key in ("kind", "target", "unit"):
        if not isinstance(entry[key], str):
            raise AxesFileError(f"{where}: {key!r} must be a string, got {entry[key]!r}.")
    for key in ("intercept", "sd"):
        if isinstance(entry[key], bool) or not isinstance(entry[key], (int, float)):
            raise AxesFileError(f"{where}: {key!r} must be a number, got {entry[key]!r}.")
    for key in ("metrics", "description", *OPTIONAL_AXIS_FIELDS):
        if not isinstance(entry.get(key, {}), dict):
            raise AxesFileError(f"{where}: {key!r} must be an object.")
    alpha_unit = entry.get("alpha_unit", ALPHA_UNIT)
    if not isinstance(alpha_unit, str) or not alpha_unit.strip():
        raise AxesFileError(f"{where}: 'alpha_unit' must be a non-empty string (what one step of "
                            f"alpha is, e.g. {ALPHA_UNIT!r}), got {alpha_unit!r}.")
    pattern = None
    if "pattern" in entry:
        data = entry["pattern"]
        for key in ("sd", "cosine"):
            if isinstance(data.get(key), bool) or not isinstance(data.get(key), (int, float)):
                raise AxesFileError(f"{where}: 'pattern' {key!r} must be a number, got "
                                    f"{data.get(key)!r}.")
        if not isinstance(data.get("description", {}), dict):
            raise AxesFileError(f"{where}: 'pattern' 'description' must be an object.")
        pattern = AxisPattern(
            _number_list(data.get("coefficients"), f"{where}: 'pattern' 'coefficients'"),
            _number_list(data.get("direction"), f"{where}: 'pattern' 'direction'"),
            float(data["sd"]), float(data["cosine"]), data.get("description", {}))
    try:
        metrics = AxisMetrics.from_dict(entry["metrics"], f"{where}: 'metrics'")
        prediction = (PredictionEntry.from_dict(entry["prediction"], f"{where}: 'prediction'")
                      if "prediction" in entry else None)
    except ValueError as err:
        raise AxesFileError(str(err)) from None
    axis = Axis(name=name, kind=entry["kind"], target=entry["target"], unit=entry["unit"],
                coefficients=_number_list(entry["coefficients"], f"{where}: 'coefficients'"),
                intercept=float(entry["intercept"]),
                direction=_number_list(entry["direction"], f"{where}: 'direction'"),
                sd=float(entry["sd"]), metrics=metrics, description=entry["description"],
                prediction=prediction, pattern=pattern, alpha_unit=alpha_unit)
    _check_axis_against_space(axis, components, where)
    return axis


def read_axes(path: Path | str) -> AxesDocument:
    """Read and check an ``axes.json`` file.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    AxesDocument

    Raises
    ------
    AxesFileError
        If the file is not valid JSON, not an axes file of this version, or any entry is malformed;
        the message names the file and the entry (e.g. ``axes[2] ('happy'): 'sd' must be …``).
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise AxesFileError(f"{path}: cannot be read as a JSON file ({err}).") from err
    if not isinstance(document, dict) or document.get("format") != AXES_FORMAT:
        raise AxesFileError(f"{path}: not an axes file (expected \"format\": \"{AXES_FORMAT}\").")
    if document.get("version") not in (AXES_FORMAT_VERSION, SIZE_AXES_FORMAT_VERSION):
        raise AxesFileError(f"{path}: axes format version {document.get('version')!r} is not "
                            f"supported (this software reads versions {AXES_FORMAT_VERSION} and "
                            f"{SIZE_AXES_FORMAT_VERSION}).")
    space = _read_space(document, path)
    entries = document.get("axes")
    if not isinstance(entries, list) or not entries:
        raise AxesFileError(f"{path}: 'axes' must be a non-empty list.")
    axes = [_read_axis(entry, i, path, space.components_) for i, entry in enumerate(entries)]
    names = [a.name for a in axes]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate is not None:
        raise AxesFileError(f"{path}: the axis name {duplicate!r} appears more than once.")
    for key in OPTIONAL_DOCUMENT_FIELDS:
        if not isinstance(document.get(key, {}), dict):
            raise AxesFileError(f"{path}: {key!r} must be an object.")
    population = None
    if document.get("population"):
        try:
            population = PopulationReference.from_dict(document["population"],
                                                       f"{path}: population")
        except ValueError as err:
            raise AxesFileError(str(err)) from None
        _check_population(population, space, str(path))
    return AxesDocument(space, axes, str(document.get("software_version", "")),
                        str(document.get("created_at", "")), path, population,
                        document.get("linearisation", {}))


def _check_population(population: PopulationReference, space: EigenwalkerSpace, where: str
                      ) -> None:
    """A population entry must belong to this very space (same checksum)."""
    if population.space_checksum != space.checksum():
        raise AxesFileError(f"{where}: 'population' belongs to the space with checksum "
                            f"{population.space_checksum!r}, not to this file's space "
                            f"{space.checksum()!r}; it cannot be used with these axes.")


def axes_document(space: EigenwalkerSpace, axes: Sequence[Axis], *, software_version: str = "",
                  created_at: str | None = None, population: PopulationReference | None = None,
                  linearisation: Mapping | None = None) -> dict:
    """The JSON document of ``axes.json`` (see the module) for a fitted space and its axes.

    ``population`` and ``linearisation`` (optional) are written as the document's entries of those
    names; ``population`` must carry this space's checksum as ``space_checksum``.
    """
    space.check_fitted()
    if not axes:
        raise ValueError("There are no axes to write.")
    names = [a.name for a in axes]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate is not None:
        raise ValueError(f"The axis name {duplicate!r} appears more than once.")
    for i, axis in enumerate(axes):
        _check_axis_against_space(axis, space.components_, f"axes[{i}] ({axis.name!r})")
    if population is not None:
        try:
            _check_population(population, space, "population")
        except AxesFileError as err:
            raise ValueError(str(err)) from None
    if created_at is None:
        created_at = datetime.now(UTC).astimezone().isoformat(timespec="seconds")
    sized = space.reference_height_ is not None
    document = {
        "format": AXES_FORMAT,
        "version": SIZE_AXES_FORMAT_VERSION if sized else AXES_FORMAT_VERSION,
        "software_version": software_version,
        "created_at": created_at,
        "space": {
            "n_components": int(space.n_components_),
            "checksum": space.checksum(),
            "walker_ids": [str(i) for i in space.walker_ids_],
            "mean": [float(v) for v in space.mean_],
            "components": [[float(v) for v in row] for row in space.components_],
            "explained_variance": [float(v) for v in space.explained_variance_],
            "omega_scale": OMEGA_SCALE,
            "joints": list(JOINTS),
        },
        "axes": [axis.to_dict() for axis in axes],
    }
    if sized:
        factors = (space.size_factors_ if space.size_factors_ is not None
                   else np.ones(space.n_walkers_))
        document["space"]["size_normalisation"] = {
            "reference_height_mm": float(space.reference_height_), "definition": HEIGHT_DEFINITION,
            "factors": [float(v) for v in factors]}
    if population is not None:
        document["population"] = population.to_dict()
    if linearisation:
        document["linearisation"] = plain(linearisation)
    return document


def write_axes(path: Path | str, space: EigenwalkerSpace, axes: Sequence[Axis], *,
               software_version: str = "", created_at: str | None = None,
               population: PopulationReference | None = None,
               linearisation: Mapping | None = None) -> Path:
    """Write ``axes.json`` (refusing to overwrite); :func:`read_axes` reads it back exactly.

    Floats are written with Python's shortest round-trip representation, so the space's checksum and
    every vector survive the trip unchanged. ``population`` and ``linearisation``: see
    :func:`axes_document`.
    """
    document = axes_document(space, axes, software_version=software_version, created_at=created_at,
                             population=population, linearisation=linearisation)
    path = Path(path)
    with open(path, "x", encoding="utf-8") as handle:
        json.dump(document, handle, indent=1, allow_nan=False)
        handle.write("\n")
    return path


# ----------------------------------------------------------------------------------------------
def synthesize(source: AxesDocument | EigenwalkerSpace | Path | str, alphas: Mapping[str, float],
               *, axes: Sequence[Axis] | None = None, base: np.ndarray | None = None,
               direction: str = "filter") -> np.ndarray:
    """A walker moved along one or more axes: ``base + Σ α_i sd_i direction_i``.

    Parameters
    ----------
    source : AxesDocument, path of an axes.json file, or EigenwalkerSpace
        Where the axes and the mean walker come from. With an EigenwalkerSpace, pass ``axes``.
    alphas : mapping of str to float
        Position along each named axis in population SDs, or in its ``alpha_unit`` (e.g.
        ``{"sex": 3, "happy": -1}``).
    axes : sequence of Axis, optional
        The axes, when ``source`` is a space.
    base : ndarray, shape (226,), optional
        Start walker; the space's mean walker by default.
    direction : {'filter', 'pattern'}
        Move along each axis's discriminant direction (the seed's eq. 6, the default) or along its
        pattern (what differs between walkers along it; see the module), each with its own SD.

    Returns
    -------
    ndarray, shape (226,)
    """
    check_option("direction", direction, DIRECTIONS)
    if isinstance(source, (str, Path)):
        source = read_axes(source)
    if isinstance(source, AxesDocument):
        space, axes = source.space, source.axes
    elif isinstance(source, EigenwalkerSpace):
        if axes is None:
            raise TypeError("synthesize() with an EigenwalkerSpace needs the 'axes' to move along.")
        space = source
    else:
        raise TypeError(f"synthesize() takes an AxesDocument, an axes.json path or an "
                        f"EigenwalkerSpace, but got {type(source).__name__}.")
    by_name = {a.name: a for a in axes}
    walker = np.array(space.mean_ if base is None else check_vector(base, "base"), dtype=float)
    for name, alpha in alphas.items():
        if name not in by_name:
            raise KeyError(f"No axis {name!r}; the axes are {', '.join(map(repr, by_name))}.")
        alpha = check_number(f"alpha of axis {name}", alpha)
        unit, sd = by_name[name].along(direction)
        walker = walker + alpha * sd * unit
    return walker


def leading_changes(description: Mapping, alpha: float, n: int = 3, *, unit: str = "SD") -> str:
    """The ``n`` described features that change most along a direction, at the end of the
    description on the side of ``alpha``, each against the mean walker and in between-walker SDs:
    ``at +3 SD: Lateral sway of the pelvis 31.6 mm (mean 25.0; +2.3 walker SD), …``; ``unit`` is
    how α's unit is written (:attr:`Axis.alpha_word`).

    Changes are ranked by the difference between the description's two ends over the feature's
    between-walker SD; phases and features without that SD are left out. '' when the description
    has none (written before descriptions measured against the walkers) or ``alpha`` is 0.
    """
    alphas = list(description.get("alphas", []))
    if not alpha or 0.0 not in alphas or len(alphas) < 3:
        return ""
    end = len(alphas) - 1 if alpha > 0 else 0
    middle = alphas.index(0.0)
    ranked = []
    for feature in description.get("features", []):
        values, sd = feature.get("values"), feature.get("walker_sd")
        if feature.get("unit") == "°" or not sd or not values or len(values) != len(alphas):
            continue
        ranked.append((abs(values[-1] - values[0]) / sd, feature, values, sd))
    ranked.sort(key=lambda item: -item[0])
    if not ranked:
        return ""

    def shown(v: float) -> str:
        return f"{v:.0f}" if abs(v) >= 100 else f"{v:.1f}" if abs(v) >= 10 else f"{v:.3g}"

    parts = [f"{f['label']} {shown(values[end])}{' ' + f['unit'] if f.get('unit') else ''} "
             f"(mean {shown(values[middle])}; "
             f"{(values[end] - values[middle]) / sd:+.1f} walker SD)"
             for _, f, values, sd in ranked[:n]]
    return f"at {alphas[end]:+g} {unit}: " + "; ".join(parts)
