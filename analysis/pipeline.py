"""The whole analysis in memory: ratings and walkers in, tables, models and axes out.

:func:`run_analysis` reads and checks everything first (a bad file stops it before anything is
computed), then fits the eigenwalker space, averages the ratings, computes reliability and viewpoint
effects, and fits one axis per rated scale and per known attribute (sex as ±1, weight, age).
Without ratings only the attribute axes are fitted. With axes it also measures the training walkers'
distances and residuals for reading new walkers (:mod:`analysis.extrapolation`), and predicts the
walkers of a second set if asked (:mod:`analysis.predict`).
:func:`analysis.output.write_outputs` writes the result.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli.axes import AxesDocument, Axis
from stimuli.checks import check_number
from stimuli.linear import fit_walkers
from stimuli.reference import PopulationReference
from stimuli.space import EigenwalkerSpace, default_components
from stimuli.walkerset import WalkerSet, read_walker_set

from .caveats import more_components_notes, overfitting_warning
from .ceiling import noise_ceiling
from .confounds import Confound, confounds, height_shares
from .describe import describe_axis, feature_spread
from .design import read_schedule_rows
from .discriminant import AxisDataError, DiscriminantFit, make_axis
from .extrapolation import population_reference
from .featurecheck import feature_reference
from .groups import shared_groups_warning, walker_groups
from .predict import LINEARISATION, PredictionModel, predict_walkers, prediction_model
from .ratings import RatingData, axis_name, mean_ratings, read_ratings
from .reliability import reliability
from .sensitivity import k_sensitivity
from .validation import ValidationPlan, plan_validation
from .viewpoint import ViewpointModel, viewpoint_effects

logger = logging.getLogger(__name__)

ATTRIBUTES = {
    "sex": ("+1 male, -1 female", "sex code ±1"),
    "weight_kg": ("body weight", "kg"),
    "age_years": ("age", "years"),
}
"""Attribute axes fitted when ``walkers.csv`` has values: name → (target, unit)."""


@dataclass
class AxisResult:
    """One fitted axis with what the report shows of it."""

    axis: Axis
    fit: DiscriminantFit
    walker_ids: list[str]
    target: np.ndarray
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    """The rows of ``walker_ids`` among the space's walkers."""


@dataclass
class Analysis:
    """Everything :func:`run_analysis` computed; see :mod:`analysis.output` for the files.

    ``ratings`` is None for an analysis of attributes only (then ``means`` and ``reliability`` are
    empty). ``population`` is the training walkers' distance and residual reference (None without
    axes); ``predictions`` the predicted walkers of ``predicted_set``, if any. ``sensitivity`` is
    :func:`analysis.sensitivity.k_sensitivity`; ``height_shares`` the share of body height in each
    leading eigenwalker and ``confounds`` the categorical columns that explain a feature or an
    eigenwalker (:mod:`analysis.confounds`); ``warnings`` what the CLI and the top of the report
    say before anything else (shared subjects without groups, too many eigenwalkers for the walkers
    or groups, confounds); ``overfitting`` the second of them
    (:func:`analysis.caveats.overfitting_warning`), None when k passes the rule.
    """

    ratings: RatingData | None
    walker_set: WalkerSet
    space: EigenwalkerSpace
    means: pd.DataFrame
    reliability: pd.DataFrame
    viewpoint_models: list[ViewpointModel]
    axes: list[AxisResult]
    skipped_axes: list[tuple[str, str]]
    options: dict
    timings: dict = field(default_factory=dict)
    created_at: str = ""
    population: PopulationReference | None = None
    predictions: pd.DataFrame | None = None
    predicted_set: WalkerSet | None = None
    sensitivity: pd.DataFrame | None = None
    height_shares: list[float] = field(default_factory=list)
    confounds: list[Confound] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    overfitting: str | None = None

    def axes_document(self) -> AxesDocument:
        """The axes, the space and the prediction data, as axes.json holds them."""
        return AxesDocument(self.space, [r.axis for r in self.axes], created_at=self.created_at,
                            population=self.population, linearisation=dict(LINEARISATION))

    def prediction_model(self) -> PredictionModel:
        """The model ``python -m analysis predict`` reads from this analysis's axes.json."""
        return prediction_model(self.axes_document())


def _targets(walker_set: WalkerSet, means: pd.DataFrame, n_buttons: int
             ) -> list[tuple[str, str, str, str, pd.Series, bool]]:
    """(name, kind, target text, unit, r indexed by walker id, binary) for every candidate axis."""
    out = []
    for scale in sorted(means["scale"].unique()) if len(means) else []:
        rows = means[means["scale"] == scale].set_index("walker_id")["mean_score"]
        first = axis_name(scale)
        out.append((first, "rating", f"mean oriented score on {scale} (1 to {n_buttons}, high = "
                                     f"{first})", "score points", rows, False))
    attributes = walker_set.attributes.set_index("walker_id")
    for name, (text, unit) in ATTRIBUTES.items():
        if name not in attributes.columns:
            continue
        if name == "sex":
            values = attributes["sex"].map({"male": 1.0, "female": -1.0}).astype(float)
        else:
            values = pd.to_numeric(attributes[name], errors="coerce").astype(float)
        out.append((name, "attribute", text, unit, values, name == "sex"))
    names = [t[0] for t in out]
    clash = next((n for n in names if names.count(n) > 1), None)
    if clash is not None:
        raise ValueError(f"Two axes would be named {clash!r} (a scale's first pole is also an "
                         "attribute or another scale's first pole); rename one of the scales.")
    return out


def fit_axes(space: EigenwalkerSpace, walker_set: WalkerSet, means: pd.DataFrame, *,
             n_buttons: int, n_permutations: int, seed: int,
             plan: ValidationPlan | None = None, spread: dict[str, float] | None = None
             ) -> tuple[list[AxisResult], list[tuple[str, str]]]:
    """Fit every axis that the data allow; list the others with the reason.

    With ``plan`` every axis is cross-validated by it (:mod:`analysis.validation`); ``spread``
    (:func:`analysis.describe.feature_spread` of the training walkers) measures the changes its
    descriptions name against the walkers' own differences.

    An axis is skipped (with the reason) when no walker has a value, all walkers with a value have
    the same sex, or :class:`analysis.discriminant.AxisDataError` says so (too few walkers with a
    value, or a target that does not vary); any other error propagates.
    """
    ids = list(space.walker_ids_)
    scores = pd.DataFrame(space.scores_, index=ids)
    results, skipped = [], []
    for name, kind, text, unit, values, binary in _targets(walker_set, means, n_buttons):
        r = values.reindex(ids)
        have = r.notna().to_numpy()
        used, excluded = [w for w, h in zip(ids, have) if h], [w for w, h in zip(ids, have) if not h]
        if not have.any():
            skipped.append((name, "no walker has a value" if kind == "attribute" else
                            "no walker has an included rating"))
            continue
        if binary and r[have].nunique() < 2:
            skipped.append((name, f"all {have.sum()} walkers with a value have the same sex"))
            continue
        try:
            axis, fit = make_axis(space, scores.loc[used].to_numpy(), r[have].to_numpy(),
                                  name=name, kind=kind, target_text=text, unit=unit, binary=binary,
                                  n_permutations=n_permutations, seed=seed, excluded=excluded,
                                  value_range=(1, n_buttons) if kind == "rating" else None,
                                  plan=plan, rows=np.flatnonzero(have))
        except AxisDataError as err:
            skipped.append((name, str(err)))
            continue
        if excluded:
            logger.info("Axis %s: %d walkers without a value are left out: %s", name,
                        len(excluded), ", ".join(excluded))
        used_scores = scores.loc[used].to_numpy()
        axis.description = describe_axis(space, axis, training_scores=used_scores, spread=spread)
        axis.pattern.description = describe_axis(space, axis, direction="pattern",
                                                 training_scores=used_scores, spread=spread)
        results.append(AxisResult(axis, fit, used, r[have].to_numpy(), np.flatnonzero(have)))
    return results, skipped


def _no_ratings_reason(data: RatingData, name: str) -> str | None:
    """Why a rated scale has no axis when none of its sessions is complete (else None)."""
    sessions = data.sessions[data.sessions["scale"].map(axis_name) == name]
    if sessions.empty or sessions["complete"].any():
        return None
    n = len(sessions)
    return (f"no session of {sessions['scale'].iloc[0]} is complete yet ({n} incomplete "
            f"session{'' if n == 1 else 's'}, kept out of the averages; an axis needs the ratings "
            "of complete sessions)")


def run_analysis(ratings_dir: Path | str | None, walkers_dir: Path | str, *,
                 n_components: int | float | None = None, n_permutations: int = 1000,
                 include_simulated: bool = False, seed: int = 0,
                 n_buttons: int | None = None, progress: bool | None = None,
                 predict_dir: Path | str | None = None,
                 schedule: Path | str | None = None, groups: str | None = None,
                 normalise_size: bool = False) -> Analysis:
    """Run the whole analysis in memory (see the module).

    Parameters
    ----------
    ratings_dir : path-like or None
        Folder with the session files (searched recursively); None for the attribute axes only.
    walkers_dir : path-like
        The walker set that was rated.
    n_components : int or float, optional
        Eigenwalkers kept (or a fraction of variance), as for :class:`EigenwalkerSpace`; by default
        15, or one fewer than the walkers of a smaller set.
    n_permutations : int
        Permutations per axis for the p-value (0 skips the test).
    include_simulated : bool
        Accept rows of simulated observers.
    seed : int
        Seed of the permutations (≥ 0).
    n_buttons : int, optional
        Rating buttons (ratings are 1 … n_buttons): must agree with the session sidecars, which
        give it; used for sessions without one (default 6).
    progress : bool, optional
        Progress bar while linearising (default: when stderr is a terminal).
    predict_dir : path-like, optional
        A walker set to predict with the axes (:func:`analysis.predict.predict_walkers`).
    schedule : path-like, optional
        The study's schedule CSV: planned sessions without a file are listed, and a file the
        schedule does not plan is refused (:mod:`analysis.design`).
    groups : str, optional
        A ``walkers.csv`` column (e.g. ``subject``) whose walkers belong together: every
        cross-validated figure is also computed leaving one group out (the headline then), the
        permutations go across groups, and the prediction intervals come from the groups left out.
    normalise_size : bool
        Scale every walker to the population's mean height before the PCA (:mod:`stimuli.size`).

    Returns
    -------
    Analysis

    Raises
    ------
    RatingsError, WalkerSetError, ValueError
        On bad input; nothing has been written.
    """
    check_number("n_permutations", n_permutations, low=0, integer=True)
    check_number("seed", seed, low=0, integer=True)
    if n_buttons is not None:
        check_number("n_buttons", n_buttons, low=2, integer=True)
    if schedule is not None and ratings_dir is None:
        raise ValueError("--schedule needs --ratings: it describes the planned session files.")
    if progress is None:
        progress = sys.stderr.isatty()
    timings = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    walker_set = read_walker_set(walkers_dir)
    new_set = read_walker_set(predict_dir) if predict_dir is not None else None
    lap("read walkers")
    data = None
    if ratings_dir is not None:
        planned = read_schedule_rows(schedule) if schedule is not None else None
        data = read_ratings(ratings_dir, walker_set.ids, n_buttons=n_buttons,
                            include_simulated=include_simulated, walker_set_dir=walkers_dir,
                            schedule=planned, walker_set=walker_set)
    lap("read ratings")
    linear = fit_walkers(walker_set, progress=progress)
    vectors = np.array([w.vector for w in linear])
    if n_components is None:
        n_components = default_components(len(walker_set))
    group_labels = walker_groups(walker_set, groups) if groups is not None else None
    space = EigenwalkerSpace(n_components, normalise_size=normalise_size).fit(
        vectors, walker_ids=walker_set.ids)
    raw_vectors, vectors = vectors, space.normalised(vectors)
    lap("eigenwalker space")
    plan = plan_validation(vectors, space.n_components_, walker_set.ids, groups=group_labels,
                           column=groups)
    lap("refitted spaces")
    if data is not None:
        means = mean_ratings(data, walker_set.ids)
        lap("mean ratings")
        table = reliability(data)
        lap("reliability")
        models = viewpoint_effects(data)
        lap("viewpoint models")
    else:
        means = pd.DataFrame(columns=["scale", "axis", "walker_id", "mean_score", "n", "sd"])
        table, models = pd.DataFrame(), []
    buttons = data.n_buttons if data is not None else n_buttons
    axes, skipped = fit_axes(space, walker_set, means, n_buttons=buttons,
                             n_permutations=n_permutations, seed=seed, plan=plan,
                             spread=feature_spread(vectors) if len(vectors) > 1 else None)
    for result in axes:
        if result.axis.kind == "rating":
            scale = next(s for s in data.scales if axis_name(s) == result.axis.name)
            ceiling, source = noise_ceiling(table, scale)
            result.axis.metrics = replace(result.axis.metrics, noise_ceiling=ceiling,
                                          ceiling_source=source)
    if data is not None:
        skipped = [(name, _no_ratings_reason(data, name) or reason) for name, reason in skipped]
    lap("axes")
    reasons = "; ".join(f"{name}: {reason}" for name, reason in skipped) or "no attribute columns"
    if data is None and not axes:
        raise ValueError(f"Without --ratings only the attribute axes of walkers.csv are fitted, and "
                         f"none could be ({reasons}); there is nothing to analyse.")
    options = {"ratings": "none (attribute axes only)" if ratings_dir is None else str(ratings_dir),
               "walkers": str(walkers_dir), "n_components": n_components,
               "n_permutations": n_permutations, "include_simulated": include_simulated,
               "seed": seed,
               "n_buttons": "–" if data is None else f"{data.n_buttons} ({data.n_buttons_source})",
               "groups": groups or "none (every walker its own group)",
               "normalise_size": normalise_size}
    if schedule is not None:
        options["schedule"] = str(schedule)
    if predict_dir is not None:
        options["predict"] = str(predict_dir)
    created = datetime.now(UTC).astimezone().isoformat(timespec="seconds")
    analysis = Analysis(data, walker_set, space, means, table, models, axes, skipped, options,
                        timings, created)
    analysis.sensitivity = k_sensitivity(
        vectors, [(r.axis.name, r.rows, r.target, r.axis.metrics.classifies) for r in axes], plan,
        space.n_components_)
    lap("k sensitivity")
    attributes = walker_set.attributes.set_index("walker_id").reindex(walker_set.ids).reset_index()
    analysis.height_shares = height_shares(space, raw_vectors)
    analysis.confounds = confounds(attributes, space, vectors, groups=groups)
    shared = shared_groups_warning(walker_set, groups)
    n_groups = None if group_labels is None else len(set(group_labels))
    analysis.overfitting = overfitting_warning(space.n_components_, space.n_walkers_, n_groups,
                                               groups)
    # An axis fitted to fewer walkers (an attribute known for some) is checked against its own.
    per_axis = []
    for result in axes:
        n_axis = len(result.rows)
        g_axis = None if group_labels is None else len({group_labels[i] for i in result.rows})
        if (n_axis, g_axis) != (space.n_walkers_, n_groups):
            warning = overfitting_warning(space.n_components_, n_axis, g_axis, groups)
            if warning:
                per_axis.append(f"Axis {result.axis.name}, fitted to {n_axis} walkers: {warning}")
    more_k = more_components_notes(  # each axis against its own walkers and groups
        analysis.sensitivity, space.n_components_,
        {r.axis.name: len(r.rows) for r in axes},
        None if group_labels is None else
        {r.axis.name: len({group_labels[i] for i in r.rows}) for r in axes})
    analysis.warnings = ([shared] if shared else []) + (
        [analysis.overfitting] if analysis.overfitting else []) + per_axis + more_k + [
        f"Possible confound: {c.text()}." for c in analysis.confounds]
    for warning in analysis.warnings:  # the CLI prints them, the report shows them at the top
        logger.info("%s", warning)
    lap("confounds")
    if axes:
        population = population_reference(space, vectors)
        analysis.population = replace(population, features=feature_reference(
            raw_vectors, flag_p=population.flag_p, height=not normalise_size))
        lap("population reference")
    if new_set is not None:
        if not axes:
            raise ValueError(f"--predict needs axes, but none could be fitted ({reasons}).")
        analysis.predictions = predict_walkers(analysis.prediction_model(), new_set)
        analysis.predicted_set = new_set
        lap("predictions")
    return analysis
