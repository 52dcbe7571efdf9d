"""The crossed random-intercepts REML against statsmodels MixedLM, and on planted structure."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from analysis.crossedreml import DegenerateData, fit_crossed
from analysis.viewpoint import fit_viewpoint_model, fixed_design, viewpoint_text

RTOL = 1e-4


def _ratings(n_observers: int, n_walkers: int, *, views=(0, 30, 90), drop: float = 0.0,
             seed: int = 0, sd_observer: float = 0.5, sd_walker: float = 1.0,
             sd_noise: float = 0.7, shift=None) -> pd.DataFrame:
    """Trials as RatingData.trials holds them: every observer rates every walker from every view
    (then a fraction dropped at random, for an unbalanced design)."""
    rng = np.random.default_rng(seed)
    u_observer = rng.normal(0, sd_observer, n_observers)
    u_walker = rng.normal(0, sd_walker, n_walkers)
    shift = shift or {0: 0.0, 30: 0.1, 90: 0.5}
    rows = [(f"{o + 1:02d}", f"w{w:03d}", v, 3.5 + u_observer[o] + u_walker[w] + shift[v]
             + rng.normal(0, sd_noise)) for o in range(n_observers) for v in views
            for w in range(n_walkers)]
    trials = pd.DataFrame(rows, columns=["observer", "walker_id", "viewpoint_deg", "score"])
    if drop:
        trials = trials.sample(frac=1 - drop, random_state=seed).reset_index(drop=True)
    trials["scale"], trials["included"] = "happy:sad", True
    trials.attrs.update(observer=u_observer, walker=u_walker)
    return trials


def _statsmodels(trials: pd.DataFrame):
    """The reference: statsmodels MixedLM, crossed intercepts as variance components of one group,
    its optimiser run to convergence."""
    import statsmodels.formula.api as smf

    data = trials.rename(columns={"viewpoint_deg": "viewpoint"}).assign(group=0)
    components = {"walker": "0 + C(walker_id)"}
    if data["observer"].nunique() > 1:
        components = {"observer": "0 + C(observer)", **components}
    model = smf.mixedlm("score ~ C(viewpoint)", data, groups="group", re_formula="0",
                        vc_formula=components)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = model.fit(reml=True, method="bfgs", gtol=1e-10)
    variances = dict(zip(model.exog_vc.names, result.vcomp))
    variances["residual"] = result.scale
    return result, variances


@pytest.mark.parametrize("design", [
    dict(n_observers=6, n_walkers=40),                                 # balanced, the seed's size
    dict(n_observers=4, n_walkers=25, drop=0.3, seed=1),                # unbalanced
    dict(n_observers=3, n_walkers=12, views=(0, 90), drop=0.1, seed=2),  # small, two views
    dict(n_observers=8, n_walkers=10, drop=0.2, seed=3, sd_observer=1.5),  # more observers than
])                                                                       # walkers matter
def test_the_fit_is_statsmodels_fit(design):
    trials = _ratings(**design)
    model = fit_viewpoint_model(trials, "happy:sad")
    result, variances = _statsmodels(trials)
    for name, value in variances.items():
        assert model.variances[name] == pytest.approx(value, rel=RTOL), name
    fixed = model.fixed.set_index("term")
    np.testing.assert_allclose(fixed["estimate"], result.fe_params.to_numpy(), rtol=RTOL)
    np.testing.assert_allclose(fixed["se"], result.bse_fe.to_numpy(), rtol=RTOL)
    names = [n for n in result.fe_params.index if n.startswith("C(viewpoint)")]
    assert list(fixed.index) == list(result.fe_params.index)
    estimate = result.fe_params[names].to_numpy()
    chi2 = estimate @ np.linalg.solve(result.cov_params().loc[names, names].to_numpy(), estimate)
    assert model.wald_chi2 == pytest.approx(chi2, rel=RTOL)
    assert model.log_likelihood == pytest.approx(result.llf, rel=1e-9)
    assert model.converged and model.problem is None


def test_one_observer_has_no_observer_component():
    trials = _ratings(1, 30, seed=4)
    model = fit_viewpoint_model(trials, "happy:sad")
    _, variances = _statsmodels(trials)
    assert np.isnan(model.variances["observer"])
    for name in ("walker", "residual"):
        assert model.variances[name] == pytest.approx(variances[name], rel=RTOL)


def test_planted_variances_and_shift_are_recovered():
    trials = _ratings(40, 200, seed=5, sd_observer=0.6, sd_walker=1.2, sd_noise=0.5,
                      shift={0: 0.0, 30: -0.2, 90: 0.4})
    model = fit_viewpoint_model(trials, "happy:sad")
    # against the variances of the effects actually drawn
    planted = {name: np.var(trials.attrs[name], ddof=1) for name in ("observer", "walker")}
    assert model.variances["observer"] == pytest.approx(planted["observer"], rel=0.05)
    assert model.variances["walker"] == pytest.approx(planted["walker"], rel=0.05)
    assert model.variances["residual"] == pytest.approx(0.25, rel=0.02)
    fixed = model.fixed.set_index("term")["estimate"]
    assert fixed["C(viewpoint)[T.30]"] == pytest.approx(-0.2, abs=0.02)
    assert fixed["C(viewpoint)[T.90]"] == pytest.approx(0.4, abs=0.02)
    assert model.wald_p < 1e-10


def test_no_observer_differences_is_a_boundary_estimate():
    trials = _ratings(5, 30, seed=6, sd_observer=0.0)
    model = fit_viewpoint_model(trials, "happy:sad")
    assert model.converged
    if model.variances["observer"] == 0:
        assert np.isnan(model.variance_se["observer"])
        assert any("observer variance is estimated as 0" in note for note in model.notes)
    else:
        assert model.variances["observer"] < 0.01


def test_constant_scores_are_not_fitted_and_said_so():
    trials = _ratings(3, 10, seed=7)
    trials["score"] = 4.0
    model = fit_viewpoint_model(trials, "happy:sad")
    assert model.problem == ("every one of its 90 included scores is 4; with no variation there "
                             "is nothing for a model to explain")
    text = viewpoint_text([model])
    assert "Not fitted: every one of its 90 included scores is 4" in text
    assert "Wald test of viewpoint" not in text


def test_scores_explained_by_the_fixed_effects_are_not_fitted():
    trials = _ratings(3, 10, seed=8)
    trials["score"] = trials["viewpoint_deg"].map({0: 2.0, 30: 3.0, 90: 5.0})
    model = fit_viewpoint_model(trials, "happy:sad")
    assert "the fixed effects explain every score exactly" in model.problem


def test_more_fixed_terms_and_confounded_ones():
    trials = _ratings(6, 20, seed=9)
    trials["platform"] = np.where(trials["observer"] <= "03", "lab", "online")
    model = fit_viewpoint_model(trials, "happy:sad", terms=("viewpoint", "platform"))
    assert list(model.fixed["term"]) == ["Intercept", "C(viewpoint)[T.30]", "C(viewpoint)[T.90]",
                                         "C(platform)[T.online]"]
    assert model.wald_df == 2
    data = trials.rename(columns={"viewpoint_deg": "viewpoint"})
    data["copy"] = data["viewpoint"]
    with pytest.raises(ValueError, match=r"The fixed effects C\(viewpoint\), C\(copy\) are confounded"):
        fixed_design(data, ("viewpoint", "copy"))


def test_degenerate_inputs_of_the_core_are_refused():
    x = np.ones((3, 3))
    with pytest.raises(DegenerateData, match="3 ratings cannot estimate 3 fixed effects"):
        fit_crossed(np.arange(3.0), x, {"a": np.array([0, 1, 2])})
    with pytest.raises(ValueError, match="one or two factors with more than one level, got 0"):
        fit_crossed(np.arange(5.0), np.ones((5, 1)), {"a": np.zeros(5)})


def test_scores_explained_by_the_observers_are_not_fitted():
    """Every rating the same, with the label sides counterbalanced: each observer's score is
    constant, the observer levels explain everything and no residual variance is left."""
    trials = _ratings(4, 10, seed=10)
    trials["score"] = np.where(trials["observer"] <= "02", 3.0, 4.0)
    model = fit_viewpoint_model(trials, "happy:sad")
    assert model.problem.startswith("the fixed effects and the observer and walker levels explain "
                                    "every score exactly")
    assert "Not fitted: the fixed effects and the observer" in viewpoint_text([model])


def test_a_between_observer_platform_with_few_observers_is_warned_about():
    """Platform constant within each observer and one observer online: the platform effect is
    that observer's intercept; the model says so with the observers per level, the table's
    columns hold the long term name, and a platform that varies within observers is not warned."""
    trials = _ratings(6, 20, seed=12)
    trials["platform"] = np.where(trials["observer"] == "06", "online", "lab")
    model = fit_viewpoint_model(trials, "happy:sad")
    assert model.formula == "score ~ C(viewpoint) + C(platform, Treatment('lab'))"
    assert model.warnings == [
        "platform is constant within every observer (lab: 5 observers, online: 1 observer): its "
        "effect is not separable from those observers' own intercepts (it is estimated against "
        "the observer variance, and a level with fewer than 5 observers says more about its "
        "observers than about the platform); read its estimate with care, or have observers "
        "rate at every level"]
    text = viewpoint_text([model])
    assert f"WARNING: {model.warnings[0]}" in text
    lines = text.splitlines()
    header = next(line for line in lines if "Coef." in line)
    rows = [line for line in lines if line.startswith(("Intercept", "C(viewpoint)", "C(platform"))]
    assert len(rows) == 4
    for row in rows:  # every number sits under its column's heading
        term, *numbers = row.rsplit(maxsplit=6)
        assert len(numbers) == 6 and term.startswith(("Intercept", "C(")), row
        assert len(row) == len(header), (row, header)
    assert len(next(line for line in lines if line.startswith("---"))) == len(header)

    within = trials.copy()  # observer 06 rated the 90° views in the lab
    within.loc[(within["observer"] == "06") & (within["viewpoint_deg"] == 90), "platform"] = "lab"
    assert fit_viewpoint_model(within, "happy:sad").warnings == []
    many = trials.assign(platform=np.where(trials["observer"] <= "03", "online", "lab"))
    assert "online: 3 observers" in fit_viewpoint_model(many, "happy:sad").warnings[0]
    assert "lab: 3 observers" in fit_viewpoint_model(many, "happy:sad").warnings[0]
    ten = _ratings(10, 10, seed=13)
    ten["platform"] = np.where(ten["observer"] <= "05", "online", "lab")
    assert fit_viewpoint_model(ten, "happy:sad").warnings == []
