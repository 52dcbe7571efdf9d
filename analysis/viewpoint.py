"""Viewpoint effects: a linear mixed model of the score per scale, fitted by REML.

Model, per scale::

    score ~ C(viewpoint)  +  observer (random intercept)  +  walker (random intercept)

Observers and walkers are *crossed*: every observer rates every walker, and a walker's effect is
shared by all observers (observers as groups with walkers nested in them would instead estimate
walker × observer variation). The fit is :func:`analysis.crossedreml.fit_crossed`: exact REML
through the mixed-model equations, whose cost depends on the numbers of observers and walkers, not
of ratings; it gives what statsmodels MixedLM gives for the same model (crossed intercepts as
variance components of one group holding all the data), which the tests check. With a single
observer the observer component is dropped.

The fixed effects are an intercept and treatment contrasts of each term against its smallest level
(``C(viewpoint)[T.30]``: 30° minus the smallest viewpoint) or a named one, named as statsmodels and
patsy name them; more categorical terms can be given with ``terms``. When a scale's sessions ran
both in the lab and online (``platform`` in the session sidecars), the model gets the platform as a
fixed effect, ``score ~ C(viewpoint) + C(platform, Treatment('lab'))`` (online against lab), so that
a shift between the two does not enter the viewpoint contrasts. The viewpoint test is a Wald χ² test
that all viewpoint contrasts are zero. Only included trials count (complete sessions, with a
response). A scale whose scores the fixed effects explain exactly (every score the same, say) has
no variance to estimate: it is reported as not fitted, with the reason.

A term that is constant within every observer (the platform, when each observer sat in the lab or
online but not both) is a between-observer effect: it is estimated against the observer variance,
so with few observers at one of its levels it cannot be told apart from those observers' own
intercepts. The model then carries a warning naming the observers per level
(:func:`between_observer_warnings`; fewer than :data:`FEW_OBSERVERS` at a level).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from .crossedreml import DegenerateData, fit_crossed
from .ratings import RatingData

logger = logging.getLogger(__name__)

VIEWPOINT_TERM = "viewpoint"
PLATFORM_TERM = ("platform", "lab")
"""The platform term, online against lab, added when a scale has sessions of both."""
FEW_OBSERVERS = 5
"""A between-observer term with fewer observers than this at one level is warned about."""


@dataclass
class ViewpointModel:
    """The fitted mixed model of one scale.

    Attributes
    ----------
    scale : str
    n_ratings, n_observers, n_walkers : int
    fixed : DataFrame
        One row a fixed effect: ``term, estimate, se, z, p, ci_low, ci_high``.
    variances : dict
        Variance of the ``observer`` and ``walker`` intercepts and of the ``residual``.
    wald_chi2, wald_df, wald_p : float
        Test that all viewpoint contrasts are zero.
    converged : bool
    summary : str
        The fit as a table (the model, the fixed effects, the variances).
    notes : list of str
        What the fit noticed (a variance estimated as 0, no convergence), for the report.
    variance_se : dict
        Standard errors of ``variances`` (NaN for one estimated as 0).
    log_likelihood : float
        The REML log-likelihood.
    problem : str or None
        Why the model could not be fitted (then the estimates are empty or NaN).
    formula : str
        The fixed effects, as a statsmodels formula.
    warnings : list of str
        What a reader must know before reading an estimate (a between-observer term with few
        observers at a level); the CLI prints them and ``viewpoint_effects.txt`` holds them.
    """

    scale: str
    n_ratings: int
    n_observers: int
    n_walkers: int
    fixed: pd.DataFrame
    variances: dict
    wald_chi2: float
    wald_df: int
    wald_p: float
    converged: bool
    summary: str
    notes: list[str] = field(default_factory=list)
    variance_se: dict = field(default_factory=dict)
    log_likelihood: float = float("nan")
    problem: str | None = None
    formula: str = "score ~ C(viewpoint)"
    warnings: list[str] = field(default_factory=list)


def _term_label(term: str | tuple[str, str]) -> str:
    if isinstance(term, tuple):
        return f"C({term[0]}, Treatment({term[1]!r}))"
    return f"C({term})"


def fixed_design(data: pd.DataFrame, terms: tuple = (VIEWPOINT_TERM,)
                 ) -> tuple[np.ndarray, list[str]]:
    """The fixed-effect design: an intercept and, per term, 0/1 columns of its levels but the
    reference (treatment contrasts), named ``Intercept`` and ``C(term)[T.level]``.

    A term is a column name (its smallest level is the reference) or ``(name, reference)``
    (named ``C(name, Treatment('reference'))[T.level]``).

    Raises
    ------
    ValueError
        If the columns are not linearly independent (e.g. two terms that vary together).
    """
    columns, names = [np.ones(len(data))], ["Intercept"]
    for term in terms:
        name, reference = term if isinstance(term, tuple) else (term, None)
        values = data[name].to_numpy()
        levels = sorted(pd.unique(values))
        reference = levels[0] if reference is None else reference
        for level in levels:
            if level != reference:
                columns.append((values == level).astype(float))
                names.append(f"{_term_label(term)}[T.{level}]")
    x = np.column_stack(columns)
    if np.linalg.matrix_rank(x) < x.shape[1]:
        raise ValueError(f"The fixed effects {', '.join(_term_label(t) for t in terms)} are "
                         "confounded in these ratings (their columns are linearly dependent); "
                         "drop one of the terms.")
    return x, names


def between_observer_warnings(data: pd.DataFrame, terms: tuple) -> list[str]:
    """Warnings for the terms that are constant within every observer and have fewer than
    :data:`FEW_OBSERVERS` observers at one of their levels.

    Such a term's contrast is a difference between groups of observers: it is estimated against
    the observer variance, and with one or a few observers at a level it is not separable from
    those observers' own intercepts.

    Parameters
    ----------
    data : DataFrame
        One row a rating, with ``observer`` and each term's column.
    terms : tuple
        The fixed terms (see :func:`fixed_design`).
    """
    warnings = []
    for term in terms:
        name = term[0] if isinstance(term, tuple) else term
        if data[name].nunique() < 2 or data.groupby("observer")[name].nunique().max() > 1:
            continue
        per_level = data.groupby(name)["observer"].nunique().sort_index()
        if per_level.min() >= FEW_OBSERVERS:
            continue
        shown = "viewpoint_deg" if name == VIEWPOINT_TERM else name
        counts = ", ".join(f"{level}: {n} observer{'s' if n != 1 else ''}"
                           for level, n in per_level.items())
        warnings.append(
            f"{shown} is constant within every observer ({counts}): its effect is not separable "
            f"from those observers' own intercepts (it is estimated against the observer "
            f"variance, and a level with fewer than {FEW_OBSERVERS} observers says more about "
            "its observers than about the " + shown + "); read its estimate with care, or have "
            "observers rate at every level")
    return warnings


def _summary(model: ViewpointModel, residual: float) -> str:
    width = max(24, 2 + max((len(t) for t in model.fixed["term"]), default=0))
    rule = "-" * (width + 54)
    lines = [
        f"Linear mixed model, REML: {model.n_ratings} ratings, {model.n_observers} observers, "
        f"{model.n_walkers} walkers",
        f"Residual variance: {residual:.4f}   REML log-likelihood: {model.log_likelihood:.4f}   "
        f"Converged: {'yes' if model.converged else 'NO'}",
        rule,
        f"{'':<{width}}{'Coef.':>9}{'Std.Err.':>10}{'z':>9}{'P>|z|':>8}{'[0.025':>9}{'0.975]':>9}",
        rule,
    ]
    for r in model.fixed.itertuples():
        lines.append(f"{r.term:<{width}}{r.estimate:9.3f}{r.se:10.3f}{r.z:9.3f}{r.p:8.3f}"
                     f"{r.ci_low:9.3f}{r.ci_high:9.3f}")
    for name in ("observer", "walker"):
        if name in model.variance_se:
            se = model.variance_se[name]
            lines.append(f"{name + ' Var':<{width}}{model.variances[name]:9.3f}"
                         f"{'' if not np.isfinite(se) else f'{se:10.3f}'}")
    lines += [rule, "Std.Err. of a variance: from the observed information of the REML "
              "log-likelihood in the variances (none for a variance estimated as 0)."]
    return "\n".join(lines)


def _not_fitted(scale: str, data: pd.DataFrame, formula: str, problem: str) -> ViewpointModel:
    nan = float("nan")
    return ViewpointModel(scale, len(data), int(data["observer"].nunique()),
                          int(data["walker_id"].nunique()),
                          pd.DataFrame(columns=["term", "estimate", "se", "z", "p", "ci_low",
                                                "ci_high"]),
                          {"observer": nan, "walker": nan, "residual": nan}, nan, 0, nan, False,
                          f"Not fitted: {problem}", problem=problem, formula=formula)


def fit_viewpoint_model(trials: pd.DataFrame, scale: str, terms: tuple | None = None
                        ) -> ViewpointModel | None:
    """Fit the mixed model of one scale; None if it has fewer than two viewpoints.

    Parameters
    ----------
    trials : DataFrame
        The ratings (``RatingData.trials``): ``included``, ``scale``, ``score``,
        ``viewpoint_deg``, ``observer``, ``walker_id``, optionally ``platform``, and the columns
        of further ``terms``.
    scale : str
    terms : tuple, optional
        Categorical fixed effects (see :func:`fixed_design`); ``"viewpoint"`` is
        ``viewpoint_deg``. By default the viewpoint, and the platform (online against lab) when
        the scale has sessions of both.

    Returns
    -------
    ViewpointModel or None
        A model whose ``problem`` says why, if it cannot be fitted.
    """
    used = trials[trials["included"] & (trials["scale"] == scale)]
    data = pd.DataFrame({"score": used["score"].to_numpy(float),
                         VIEWPOINT_TERM: used["viewpoint_deg"].to_numpy(int),
                         "observer": used["observer"].astype(str).to_numpy(),
                         "walker_id": used["walker_id"].astype(str).to_numpy(),
                         "platform": (used["platform"].astype(str).to_numpy()
                                      if "platform" in used else np.full(len(used), "lab"))})
    if terms is None:
        terms = (VIEWPOINT_TERM, *([PLATFORM_TERM] if data["platform"].nunique() > 1 else []))
    for term in terms:
        name = term[0] if isinstance(term, tuple) else term
        if name not in data:
            data[name] = used[name].astype(str).to_numpy()
    formula = "score ~ " + " + ".join(_term_label(t) for t in terms)
    if data[VIEWPOINT_TERM].nunique() < 2:
        logger.info("%s: one viewpoint only; no viewpoint model.", scale)
        return None
    if np.ptp(data["score"]) == 0:
        return _not_fitted(scale, data, formula, (
            f"every one of its {len(data)} included scores is {data['score'].iloc[0]:g}; with no "
            "variation there is nothing for a model to explain"))
    x, names = fixed_design(data, terms)
    factors = {"walker": data["walker_id"].to_numpy()}
    if data["observer"].nunique() > 1:
        factors = {"observer": data["observer"].to_numpy(), **factors}
    try:
        fit = fit_crossed(data["score"].to_numpy(), x, factors)
    except DegenerateData as err:
        return _not_fitted(scale, data, formula, str(err))

    se = np.sqrt(np.diag(fit.cov_beta))
    z = fit.beta / se
    half = stats.norm.ppf(0.975) * se
    fixed = pd.DataFrame({"term": names, "estimate": fit.beta, "se": se, "z": z,
                          "p": 2 * stats.norm.sf(np.abs(z)), "ci_low": fit.beta - half,
                          "ci_high": fit.beta + half})
    contrasts = [i for i, n in enumerate(names) if n.startswith(f"C({VIEWPOINT_TERM})")]
    estimate = fit.beta[contrasts]
    chi2 = float(estimate @ np.linalg.solve(fit.cov_beta[np.ix_(contrasts, contrasts)], estimate))
    variances = {"observer": float("nan"), **fit.variances}
    notes = [f"The {name} variance is estimated as 0 (on the boundary of the parameter space): "
             f"the {name}s' mean scores differ no more than the ratings' noise implies."
             for name in fit.boundary]
    if not fit.converged:
        notes.append("The REML fit did not converge; its estimates are unreliable.")
    model = ViewpointModel(scale, len(data), int(data["observer"].nunique()),
                           int(data["walker_id"].nunique()), fixed, variances, chi2,
                           len(contrasts), float(stats.chi2.sf(chi2, len(contrasts))),
                           fit.converged, "", notes, fit.variance_se, fit.log_likelihood,
                           formula=formula, warnings=between_observer_warnings(data, terms))
    model.summary = _summary(model, fit.variances["residual"])
    return model


def viewpoint_effects(data: RatingData) -> list[ViewpointModel]:
    """The mixed model of every scale that was rated from more than one viewpoint."""
    models = []
    for scale in data.scales:
        logger.info("Fitting the viewpoint model of %s", scale)
        model = fit_viewpoint_model(data.trials, scale)
        if model is not None:
            if model.problem:
                logger.info("Viewpoint model of %s not fitted: %s.", scale, model.problem)
            models.append(model)
    return models


def viewpoint_text(models: list[ViewpointModel]) -> str:
    """The text of ``viewpoint_effects.txt``: the model, then each scale's fit and test."""
    lines = [
        "Viewpoint effects: linear mixed model per scale (REML)",
        "",
        "  score ~ C(viewpoint) + (1 | observer) + (1 | walker), observers and walkers crossed",
        "",
        "score is the oriented score (high = more of the scale's first pole). The fit is exact REML",
        "through the mixed-model equations (the same model as statsmodels MixedLM with crossed",
        "intercepts as variance components of one group). The viewpoint contrasts are against the",
        "smallest viewpoint; the Wald chi-square tests that all are zero. Only trials of complete",
        "sessions with a response are used.",
        "",
    ]
    if not models:
        lines.append("No scale was rated from more than one viewpoint; no model was fitted.")
    for m in models:
        lines += ["=" * 78, f"Scale {m.scale}: {m.n_ratings} ratings, {m.n_observers} observers, "
                  f"{m.n_walkers} walkers", "=" * 78]
        if m.formula != "score ~ C(viewpoint)":
            lines.append(f"Lab and online sessions: {m.formula} (platform online against lab)")
        lines += [f"WARNING: {warning}" for warning in m.warnings]
        lines += [m.summary.rstrip(), ""]
        if m.problem:
            lines.append("")
            continue
        lines.append(f"Wald test of viewpoint: chi2({m.wald_df}) = {m.wald_chi2:.3f}, "
                     f"p = {m.wald_p:.4g}")
        finite = {k: v for k, v in m.variances.items() if np.isfinite(v)}
        total = sum(finite.values())
        parts = ", ".join(f"{k} {v:.4g}" + (f" ({100 * v / total:.1f}%)" if total > 0 else "")
                          for k, v in finite.items())
        lines.append(f"Variance components: {parts}")
        lines.append(f"Converged: {'yes' if m.converged else 'NO'}")
        for note in m.notes:
            lines.append(f"Note: {note}")
        lines.append("")
    return "\n".join(lines) + "\n"
