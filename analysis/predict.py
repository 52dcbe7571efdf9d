"""Reading attributes off walkers the axes have never seen (``python -m analysis predict``).

A new walker is linearised exactly as the training walkers were (:func:`stimuli.linear.fit_walker`:
the same frequency estimation, centring, phase alignment and ω scaling, with the frequency band that
axes.json records) and projected into the training eigenwalker space, whose mean and eigenwalkers
come from the same axes.json as the axes (never from a second file). One row a walker, with
``<axis>`` standing for each axis's name:

``walker_id, frequency_hz, fit_residual_power``
    the linearisation (gait frequency; fraction of the recording's power the Fourier fit leaves out);
``distance, distance_p, residual, residual_ratio, residual_p, extrapolation, warning``
    how far the walker lies outside the training population (:mod:`analysis.extrapolation`):
    Mahalanobis distance over the k scores and its p-value, the norm of the vector's part outside
    the k eigenwalkers, that residual over the median of the training walkers' leave-one-out
    residuals, and its p-value; ``extrapolation`` is true when either p-value is below the flag
    threshold (0.01), and ``warning`` says why (also logged);
``<axis>_score``
    the walker's position along the axis in population SDs, ((w − v₀) · direction) / sd, the α of
    :func:`stimuli.axes.synthesize` (a walker synthesised at α reads back as α);
``<axis>_pred``
    the predicted r, intercept + scores · c, in the axis's unit (kg, years, the 1 … 6 score of a
    rated scale; for ``sex`` the discriminant value on its ±1 scale). For a rated scale it is clipped
    to the rating scale, [1, n_buttons] as in the analysis (the axis's ``value_range`` in
    axes.json): a mean rating cannot lie outside it. Attribute axes are not clipped;
``sex_p_male``
    for the sex axis, the calibrated probability of "male" (Platt calibration of the leave-one-out
    discriminant values, :mod:`analysis.discriminant`);
``<axis>_low, <axis>_high``
    the jackknife prediction interval from the leave-one-out residuals (nominal 95%; its coverage
    for a walker from the training population is stored in axes.json), its ends clipped to the
    rating scale like ``<axis>_pred`` (which cannot lower the coverage, since the true mean rating
    lies inside the scale); empty for sex, whose uncertainty is the probability itself;
``<axis>_outside``
    true when the score lies beyond every training walker's on that axis (the linear fit is
    extrapolated);
``<axis>_known``
    the value in the new set's walkers.csv, for attribute axes, when the set has any.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli.axes import AxesDocument, AxesFileError, Axis, read_axes
from stimuli.files import write_new
from stimuli.linear import DEFAULT_BAND_HZ, LinearisationError, fit_walkers
from stimuli.outputs import check_output_file
from stimuli.records import numbers
from stimuli.reference import PopulationReference
from stimuli.space import SPACE_TOLERANCE, EigenwalkerSpace
from stimuli.walkerset import WalkerSet

from .discriminant import calibrated_probability
from .extrapolation import distance_p, mahalanobis, residual_p
from .featurecheck import check_features

logger = logging.getLogger(__name__)

LINEARISATION = {"function": "stimuli.linear.fit_walker", "band_hz": list(DEFAULT_BAND_HZ),
                 "centring": "mean pelvis at x = y = 0",
                 "phase_reference": "fundamental of r_ankle_y - l_ankle_y a positive cosine",
                 "omega_scale": 100}
"""The ``linearisation`` entry that ``analysis run`` writes into axes.json."""


@dataclass
class PredictionModel:
    """What an axes.json file holds for prediction, checked.

    Attributes
    ----------
    space : EigenwalkerSpace
    axes : list of Axis
        The axes with a ``prediction`` entry (others are left out with a warning).
    population : PopulationReference
        The training walkers' distances and residuals (:mod:`analysis.extrapolation`).
    band_hz : (float, float)
        Frequency band of the linearisation.
    source : str
        Where the model came from (the axes file), for messages.
    """

    space: EigenwalkerSpace
    axes: list[Axis]
    population: PopulationReference
    band_hz: tuple[float, float]
    source: str = "axes"


def prediction_model(document: AxesDocument) -> PredictionModel:
    """Check that an axes document carries what prediction needs, and gather it.

    :func:`stimuli.axes.read_axes` has checked each entry; this checks that the entries prediction
    needs are there.

    Raises
    ------
    AxesFileError
        If the file has no ``population`` entry or no axis has a ``prediction`` entry (it was written
        before ``analysis run`` stored them, or by another program), or they do not fit the space;
        the message names the file and the entry.
    """
    where = str(document.path or "axes")
    space = document.space
    population = document.population
    if population is None:
        raise AxesFileError(f"{where}: has no 'population' entry (the training walkers' distances "
                            "and residuals), so new walkers cannot be compared with them; make the "
                            "axes again with this version's 'eigenwalkers analyse'.")
    if population.n_components != space.n_components_:
        raise AxesFileError(f"{where}: population 'n_components' is {population.n_components}, "
                            f"the space has {space.n_components_}.")
    axes = []
    for i, axis in enumerate(document.axes):
        if axis.prediction is None:
            logger.warning("%s: axes[%d] (%r) has no 'prediction' entry; it is left out of the "
                           "predictions.", where, i, axis.name)
            continue
        axes.append(axis)
    if not axes:
        raise AxesFileError(f"{where}: no axis has a 'prediction' entry; make the axes again with "
                            "this version's 'eigenwalkers analyse'.")
    try:
        band = numbers(document.linearisation.get("band_hz", list(DEFAULT_BAND_HZ)),
                       f"{where}: linearisation 'band_hz'")
    except ValueError as err:
        raise AxesFileError(str(err)) from None
    if len(band) != 2 or not 0 < band[0] < band[1]:
        raise AxesFileError(f"{where}: linearisation 'band_hz' must be [low, high] in Hz, got "
                            f"{list(band)}.")
    return PredictionModel(space, axes, population, band, where)


def read_model(path: Path | str) -> PredictionModel:
    """Read an axes.json file (:func:`stimuli.axes.read_axes`) and check it for prediction."""
    path = Path(path)
    if not path.is_file():
        raise AxesFileError(f"{path}: no such axes file; 'eigenwalkers analyse' writes one "
                            "(OUT_DIR/axes.json).")
    return prediction_model(read_axes(path))


def check_same_space(model: PredictionModel, space: EigenwalkerSpace, where: str = "--space"
                     ) -> None:
    """Refuse an eigenwalker space that differs numerically from the model's (see
    :data:`SPACE_TOLERANCE`).

    Raises
    ------
    ValueError
        Naming the first difference found and its size.
    """
    problem = model.space.mismatch(space)
    if problem:
        raise ValueError(f"{where}: this eigenwalker space is not the one the axes in "
                         f"{model.source} were fitted in: {problem} (tolerance "
                         f"{SPACE_TOLERANCE:g}). Predictions would mix two models; use the axes "
                         "made from this space, or this space's axes.")
    logger.info("%s matches the axes' space (within %g)", where, SPACE_TOLERANCE)


# ----------------------------------------------------------------------------------------------
def _p_text(p: float) -> str:
    """``p = 0.0031``, or ``p < 1e-6`` for the smallest."""
    return f"p = {p:.2g}" if p >= 1e-6 else "p < 1e-6"


def predict_vectors(model: PredictionModel, vectors: np.ndarray, walker_ids: Sequence[str], *,
                    flag_p: float | None = None) -> pd.DataFrame:
    """Predictions for walker vectors (already linearised); see the module for the columns.

    Parameters
    ----------
    model : PredictionModel
    vectors : ndarray, shape (m, 226)
    walker_ids : sequence of str
    flag_p : float, optional
        Threshold of the extrapolation flag (default: the one stored with the axes).

    Returns
    -------
    DataFrame
        One row a walker (without the linearisation and ``_known`` columns, which
        :func:`predict_walkers` adds).
    """
    vectors = np.atleast_2d(np.asarray(vectors, dtype=float))
    ids = [str(w) for w in walker_ids]
    if vectors.shape[0] != len(ids) or not ids:
        raise ValueError(f"Give one id per walker vector: {len(ids)} ids for {vectors.shape[0]} "
                         "vectors.")
    population = model.population
    flag_p = float(population.flag_p if flag_p is None else flag_p)
    space = model.space
    scores = space.transform(vectors)
    n, k = population.n_walkers, space.n_components_
    residual_ref = population.residual
    frame = pd.DataFrame({"walker_id": ids})
    frame["distance"] = mahalanobis(scores, space.explained_variance_)
    frame["distance_p"] = distance_p(frame["distance"].to_numpy(), n, k)
    frame["residual"] = space.residual(vectors)
    frame["residual_ratio"] = frame["residual"] / residual_ref.loo_median
    frame["residual_p"] = residual_p(frame["residual"].to_numpy(), residual_ref.scale_g,
                                     residual_ref.dof_h)
    frame["extrapolation"] = (frame["distance_p"] < flag_p) | (frame["residual_p"] < flag_p)
    features = population.features
    outside = [""] * len(ids)
    if features is not None:
        unusual, frame["feature_p"], outside = check_features(features, vectors, flag_p=flag_p)
        frame["extrapolation"] |= unusual
    warnings: list[list[str]] = [[] for _ in ids]
    for i, row in enumerate(frame.itertuples(index=False)):
        if row.distance_p < flag_p:
            warnings[i].append(f"distance {row.distance:.1f} from the training population "
                               f"({_p_text(row.distance_p)}; typical about {math.sqrt(k):.1f})")
        if row.residual_p < flag_p:
            warnings[i].append(f"residual outside the eigenwalkers {row.residual_ratio:.1f} times "
                               f"a training walker's ({_p_text(row.residual_p)})")
        if outside[i]:
            warnings[i].append(f"unlike every training walker in {outside[i]} (per-feature "
                               f"check, {_p_text(row.feature_p)})")

    for axis in model.axes:
        name, entry = axis.name, axis.prediction
        unit = np.linalg.norm(axis.coefficients)
        score = scores @ axis.coefficients / unit / axis.sd
        predicted = axis.predict(scores)
        frame[f"{name}_score"] = score
        frame[f"{name}_pred"] = predicted
        if entry.calibration is not None:
            frame[f"{name}_p_male"] = calibrated_probability(entry.calibration, predicted)
            frame[f"{name}_low"] = frame[f"{name}_high"] = np.nan
        else:
            bounds = entry.value_range or (-np.inf, np.inf)
            frame[f"{name}_pred"] = np.clip(predicted, *bounds)
            frame[f"{name}_low"] = np.clip(predicted + entry.interval.low, *bounds)
            frame[f"{name}_high"] = np.clip(predicted + entry.interval.high, *bounds)
        low, high = entry.score_range
        outside = (score < low) | (score > high)
        frame[f"{name}_outside"] = outside
        for i in np.flatnonzero(outside):
            warnings[i].append(f"{name} at {score[i]:+.1f} SD, beyond the training walkers' "
                               f"{low:+.1f} to {high:+.1f}")
    frame["warning"] = ["; ".join(w) for w in warnings]
    for row in frame.itertuples(index=False):
        if row.extrapolation:
            logger.warning("Walker %s lies outside the training population (%s): its predictions "
                           "are extrapolations.", row.walker_id, row.warning)
        elif row.warning:
            logger.warning("Walker %s: %s; that prediction is an extrapolation.", row.walker_id,
                           row.warning)
    first = ["walker_id", "distance", "distance_p", "residual", "residual_ratio", "residual_p",
             *(["feature_p"] if features is not None else []), "extrapolation", "warning"]
    return frame[first + [c for c in frame.columns if c not in first]]


def predict_walkers(model: PredictionModel, walker_set: WalkerSet, *,
                    flag_p: float | None = None) -> pd.DataFrame:
    """Linearise every walker of a set and predict it (:func:`predict_vectors`).

    Returns
    -------
    DataFrame
        The columns of the module docstring, one row a walker in walkers.csv order.

    Raises
    ------
    ValueError
        If the set is empty or a walker cannot be linearised (the message names the walker).
    """
    if len(walker_set) == 0:
        raise ValueError(f"The walker set {walker_set.path} has no walkers to predict.")
    try:
        linear = fit_walkers(walker_set, band_hz=model.band_hz)
    except LinearisationError as err:
        raise ValueError(f"Walker {err.walker_id!r} of {walker_set.path} cannot be "
                         f"linearised: {err.problem}") from err
    frame = predict_vectors(model, np.array([lw.vector for lw in linear]), walker_set.ids,
                            flag_p=flag_p)
    frame.insert(1, "frequency_hz", [lw.frequency_hz for lw in linear])
    frame.insert(2, "fit_residual_power", [lw.residual_power for lw in linear])
    attributes = walker_set.attributes.set_index("walker_id")
    for axis in model.axes:
        if axis.kind == "attribute" and axis.name in attributes.columns:
            known = attributes[axis.name].reindex(walker_set.ids)
            if known.notna().any():
                frame.insert(frame.columns.get_loc(f"{axis.name}_outside") + 1,
                             f"{axis.name}_known", known.to_numpy())
    return frame


def prediction_table(frame: pd.DataFrame) -> pd.DataFrame:
    """The predictions as written to CSV: true/false for flags, empty cells for missing values."""
    out = frame.copy()
    for column in out.columns:
        if out[column].dtype == bool:
            out[column] = np.where(out[column], "true", "false")
    return out


def check_out_file(path: Path | str, protected: Sequence[Path | str] = ()) -> Path:
    """Refuse an existing output file, a folder, an input, or a file inside an input folder
    (:func:`stimuli.outputs.check_output_file`).

    Raises
    ------
    FileExistsError, ValueError
    """
    return check_output_file(path, inputs=protected, kind="a predictions file")


def write_predictions(frame: pd.DataFrame, path: Path | str,
                      protected: Sequence[Path | str] = ()) -> Path:
    """Write predictions as CSV into a new file (whole or not at all, never overwriting)."""
    out = check_out_file(path, protected)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_new(out, lambda partial: prediction_table(frame).to_csv(
        partial, index=False, float_format="%.10g", lineterminator="\n"))
    logger.info("Wrote predictions of %d walkers to %s", len(frame), out)
    return out
