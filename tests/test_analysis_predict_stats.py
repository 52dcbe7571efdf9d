"""The numbers behind prediction: Platt calibration, jackknife intervals, the out-of-population
reference, and the backward-compatible additions to axes.json."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from analysis.discriminant import (
    calibrated_probability,
    fit_discriminant,
    jackknife_interval,
    make_axis,
    platt_calibration,
)
from analysis.extrapolation import (
    distance_limit,
    distance_p,
    mahalanobis,
    population_reference,
    residual_limit,
    residual_p,
)
from analysis.predict import predict_vectors, prediction_model
from stimuli.axes import AxesDocument, AxesFileError, read_axes, write_axes
from stimuli.space import EigenwalkerSpace


@pytest.fixture(scope="module")
def gaussian():
    """80 Gaussian walker-like vectors with a decaying spectrum in 226 dimensions, and their space."""
    rng = np.random.default_rng(3)
    vectors = 500 + rng.normal(size=(80, 226)) * np.geomspace(60, 1, 226)
    return vectors, EigenwalkerSpace(10).fit(vectors, walker_ids=[f"w{i:02d}" for i in range(80)])


def test_platt_calibration_recovers_a_known_logistic_model():
    rng = np.random.default_rng(0)
    f = rng.normal(0, 1.5, 20000)
    male = rng.random(f.size) < 1 / (1 + np.exp(-(0.3 + 2.0 * f)))
    calibration = platt_calibration(f, male)
    assert calibration.a == pytest.approx(0.3, abs=0.06)
    assert calibration.b == pytest.approx(2.0, abs=0.1)
    p = calibrated_probability(calibration, f)
    assert calibration.brier == pytest.approx(np.mean((p - male) ** 2), rel=1e-12)


def test_platt_calibration_stays_finite_when_the_sexes_separate():
    f = np.r_[np.linspace(-1.5, -0.2, 40), np.linspace(0.2, 1.5, 40)]
    male = f > 0
    calibration = platt_calibration(f, male)
    assert np.isfinite([calibration.a, calibration.b]).all()
    assert (calibration.target_male, calibration.target_female) == (41 / 42, 1 / 42)
    assert calibration.accuracy == 1.0
    p = calibrated_probability(calibration, np.array([-5.0, 0.0, 5.0]))
    # Without Platt's smoothed targets the slope would grow without bound; with them the walkers
    # nearest the gap keep an uncertain probability and none is saturated.
    inner = calibrated_probability(calibration, np.array([-0.2, 0.2]))
    assert 0.05 < inner[0] < 0.5 < inner[1] < 0.95
    assert calibrated_probability(calibration, f).max() < 1 - 1e-4
    assert p[0] < 0.01 < 0.4 < p[1] < 0.6 < 0.99 < p[2]
    with pytest.raises(ValueError, match="needs men and women; got 0 men and 3 women"):
        platt_calibration(np.zeros(3), np.zeros(3, bool))


@pytest.mark.parametrize("n, ranks", [(80, [2, 79]), (77, [1, 77]), (10, [1, 10]), (200, [5, 196])])
def test_jackknife_interval_order_statistics(n, ranks):
    rng = np.random.default_rng(n)
    target, loo = rng.normal(size=n), rng.normal(size=n)
    interval = jackknife_interval(target, loo)
    residuals = np.sort(target - loo)
    assert interval.ranks == tuple(ranks)
    assert interval.low == residuals[ranks[0] - 1] and interval.high == residuals[ranks[1] - 1]
    assert interval.coverage == pytest.approx((ranks[1] - ranks[0]) / (n + 1))
    assert interval.coverage >= 0.95 or n < 39


def test_make_axis_stores_what_prediction_needs(gaussian):
    _, space = gaussian
    rng = np.random.default_rng(1)
    r = space.scores_ @ rng.normal(size=10) + rng.normal(0, 20, 80)
    axis, fit = make_axis(space, space.scores_, r, name="weight_kg", kind="attribute",
                          target_text="w", unit="kg", n_permutations=0)
    entry = axis.prediction
    assert entry.calibration is None and entry.interval.n == 80
    projections = space.scores_ @ axis.coefficients / np.linalg.norm(axis.coefficients) / axis.sd
    assert entry.score_range == (projections.min(), projections.max())
    sex = np.where(r > np.median(r), 1.0, -1.0)
    axis, fit = make_axis(space, space.scores_, sex, name="sex", kind="attribute", target_text="s",
                          unit="", binary=True, n_permutations=0)
    assert axis.prediction.interval is None
    expected = platt_calibration(fit_discriminant(space.scores_, sex).loo_predictions, sex > 0)
    assert axis.prediction.calibration == expected


def test_leave_one_out_reference_equals_refitting_the_space(gaussian):
    vectors, space = gaussian
    reference = population_reference(space, vectors)
    assert reference.space_checksum == space.checksum() and reference.n_walkers == 80
    for i in (0, 17, 79):
        others = EigenwalkerSpace(10).fit(np.delete(vectors, i, axis=0))
        d = mahalanobis(others.transform(vectors[i]), others.explained_variance_)
        assert reference.distance.loo[i] == pytest.approx(d, rel=1e-9)
        assert reference.residual.loo[i] == pytest.approx(others.residual(vectors[i]),
                                                                rel=1e-9)
    np.testing.assert_allclose(reference.residual.training, space.residual(vectors))
    # In-sample residuals are smaller than those of walkers the space has not seen.
    assert np.median(reference.residual.loo) > 1.1 * np.median(
        reference.residual.training)
    # Σ d² over the training walkers is (n − 1) k exactly.
    assert np.sum(np.square(reference.distance.training)) == pytest.approx(79 * 10, rel=1e-9)
    # On a Gaussian population the rule's false-alarm rate is small.
    assert reference.loo_flag_rate <= 0.05
    small = population_reference(space, vectors, max_loo=20)
    assert len(small.distance.loo) == 20 and small.loo_walker_ids[:2] == ("w00", "w04")


def test_reference_refusals(gaussian):
    vectors, space = gaussian
    with pytest.raises(ValueError, match=r"must be the space's 80 training walkers, got shape"):
        population_reference(space, vectors[:10])
    tight = EigenwalkerSpace(9).fit(vectors[:10])
    with pytest.raises(ValueError, match="Leaving one of 10 walkers out leaves too few for 9"):
        population_reference(tight, vectors[:10])


def test_p_values_and_limits():
    n, k = 80, 15
    for p in (0.05, 0.01, 1e-4):
        assert distance_p(distance_limit(n, k, p), n, k) == pytest.approx(p, rel=1e-9)
        assert residual_p(residual_limit(3.0, 40.0, p), 3.0, 40.0) == pytest.approx(p, rel=1e-9)
    # For many walkers the distance's reference tends to chi-square with k degrees of freedom.
    assert distance_p(5.0, 10**7, k) == pytest.approx(stats.chi2.sf(25.0, k), rel=1e-4)
    # Reference walkers without any residual: only a zero residual is inside.
    np.testing.assert_array_equal(residual_p(np.array([0.0, 1e-3]), 0.0, 0.0), [1.0, 0.0])
    assert residual_limit(0.0, 0.0, 0.01) == 0.0


# ----------------------------------------------------------------------------------------------
def _axes(space):
    rng = np.random.default_rng(4)
    r = space.scores_ @ rng.normal(size=space.n_components_)
    axis, _ = make_axis(space, space.scores_, r, name="happy", kind="rating", target_text="t",
                        unit="score points", n_permutations=0)
    return [axis]


def test_axes_file_with_and_without_the_prediction_entries(gaussian, tmp_path):
    vectors, space = gaussian
    axes = _axes(space)
    reference = population_reference(space, vectors)
    write_axes(tmp_path / "new.json", space, axes, population=reference,
               linearisation={"band_hz": [0.4, 3.0]})
    document = read_axes(tmp_path / "new.json")
    assert document.population == reference
    assert document.linearisation == {"band_hz": [0.4, 3.0]}
    assert document["happy"].prediction == axes[0].prediction
    raw = json.loads((tmp_path / "new.json").read_text())
    assert raw["version"] == 1
    # Every entry of the version-1 layout is still there, unchanged: older readers see a file they know.
    old_keys = {"format", "version", "software_version", "created_at", "space", "axes"}
    assert set(raw) == old_keys | {"population", "linearisation"}
    # A file without them (as written before) reads with empty entries.
    axes[0].prediction = None
    write_axes(tmp_path / "old.json", space, axes)
    raw = json.loads((tmp_path / "old.json").read_text())
    assert set(raw) == old_keys and "prediction" not in raw["axes"][0]
    old = read_axes(tmp_path / "old.json")
    assert old.population is None and old.linearisation == {} and old["happy"].prediction is None


def test_population_entry_must_belong_to_the_space(gaussian, tmp_path):
    vectors, space = gaussian
    other = EigenwalkerSpace(10).fit(vectors[::-1] * 1.01)
    reference = population_reference(other, vectors[::-1] * 1.01)
    with pytest.raises(ValueError, match="'population' belongs to the space with checksum"):
        write_axes(tmp_path / "x.json", space, _axes(space), population=reference)
    write_axes(tmp_path / "y.json", space, _axes(space),
               population=population_reference(space, vectors))
    for change, message in (
            (lambda d: d["population"].__setitem__("space_checksum", other.checksum()),
             "'population' belongs to the space with checksum"),
            (lambda d: d.__setitem__("population", [1, 2]), "'population' must be an object"),
            (lambda d: d.__setitem__("linearisation", "fast"), "'linearisation' must be an object"),
            (lambda d: d["axes"][0].__setitem__("prediction", 3),
             r"axes\[0\] \('happy'\): 'prediction' must be an object")):
        document = json.loads((tmp_path / "y.json").read_text())
        change(document)
        (tmp_path / "z.json").write_text(json.dumps(document))
        with pytest.raises(AxesFileError, match=message):
            read_axes(tmp_path / "z.json")


def test_rating_predictions_are_clipped_to_the_scale_and_attributes_are_not(gaussian):
    """Walkers far along the axes: a rated scale's prediction and interval stay in [1, 6]; the same
    fit as an attribute (no value range) runs past them, and inside the scale nothing changes."""
    vectors, space = gaussian
    rng = np.random.default_rng(5)
    trait = space.scores_ @ rng.normal(size=10)
    r = 3.5 + 1.2 * trait / trait.std() + rng.normal(0, 0.3, 80)
    axes = [make_axis(space, space.scores_, r, name=name, kind=kind, target_text="t",
                      unit="score points", n_permutations=0, value_range=value_range)[0]
            for name, kind, value_range in (("happy", "rating", (1, 6)),
                                            ("free", "attribute", None))]
    assert axes[0].prediction.value_range == (1.0, 6.0)
    assert axes[1].prediction.value_range is None
    model = prediction_model(AxesDocument(space, axes,
                                          population=population_reference(space, vectors)))
    alphas = np.array([-8.0, -0.3, 0.0, 0.4, 8.0])
    far = space.mean_ + np.outer(alphas * axes[0].sd, axes[0].direction)
    frame = predict_vectors(model, far, [f"a{a:+g}" for a in alphas])
    for column in ("pred", "low", "high"):
        clipped, free = frame[f"happy_{column}"], frame[f"free_{column}"]
        assert clipped.between(1.0, 6.0).all(), clipped.tolist()
        np.testing.assert_allclose(clipped, free.clip(1.0, 6.0), rtol=0, atol=1e-12)
    # The unclipped fit does leave the scale at ±8 SD, so the clipping was exercised at both ends.
    assert frame["free_pred"].iloc[0] < 1 and frame["free_pred"].iloc[-1] > 6
    assert frame["free_low"].iloc[0] < 1 and frame["free_high"].iloc[-1] > 6
    assert frame["happy_pred"].iloc[0] == 1.0 and frame["happy_pred"].iloc[-1] == 6.0
    # Near the mean walker the prediction and its interval lie inside the scale: untouched.
    inside = slice(1, 4)
    for column in ("pred", "low", "high"):
        np.testing.assert_array_equal(frame[f"happy_{column}"][inside],
                                      frame[f"free_{column}"][inside])


@pytest.mark.parametrize("n", [150, 240])
def test_leave_one_out_of_larger_sets_equals_refitting(n):
    """150 walkers: the Gram matrices one at a time; 240 (more walkers than dimensions): the
    scatter-matrix downdate (80 walkers, Gram matrices in batches, are tested above)."""
    rng = np.random.default_rng(21)
    vectors = rng.normal(size=(n, 226)) * np.linspace(5, 1, 226) + 100
    space = EigenwalkerSpace(10).fit(vectors, walker_ids=[f"w{i:03d}" for i in range(n)])
    reference = population_reference(space, vectors, max_loo=n)
    for i in (0, 131, n - 1):
        others = EigenwalkerSpace(10).fit(np.delete(vectors, i, axis=0))
        d = mahalanobis(others.transform(vectors[i]), others.explained_variance_)
        assert reference.distance.loo[i] == pytest.approx(d, rel=1e-9)
        assert reference.residual.loo[i] == pytest.approx(others.residual(vectors[i]), rel=1e-9)


def test_platt_calibration_of_constant_values_is_the_smoothed_base_rate():
    """Every held-out value the same (a degenerate axis): the Hessian is singular, the fit still
    ends, and P(male) is the smoothed share of men for every walker."""
    from scipy.special import expit

    from analysis.discriminant import platt_calibration

    calibration = platt_calibration(np.full(4, 0.5), np.array([True, False, True, False]))
    p = expit(calibration.a + calibration.b * 0.5)
    assert np.isfinite([calibration.a, calibration.b]).all()
    assert p == pytest.approx(0.5, abs=1e-9)
    calibration = platt_calibration(np.full(5, 0.5), np.array([True, True, True, False, False]))
    t = np.array([4 / 5] * 3 + [1 / 4] * 2)  # Platt's smoothed targets
    assert expit(calibration.a + calibration.b * 0.5) == pytest.approx(t.mean(), abs=1e-9)
