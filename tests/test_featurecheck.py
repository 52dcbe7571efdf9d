"""The per-feature range check of new walkers: calibrated on fresh walkers, and it flags the CMU
BVH walkers for their shoulders (analysis.featurecheck)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.featurecheck import _loo_family_p, _p_values, check_features, feature_reference
from stimuli.importers import import_walker_set
from stimuli.linear import fit_walkers
from stimuli.size import scale_positions
from stimuli.skeleton import JOINT_INDEX

sys.path.insert(0, str(Path(__file__).parent))
from test_analysis_predict import population  # noqa: E402

CMU = Path(__file__).parent / "data" / "cmu"


@pytest.fixture(scope="module")
def training():
    return np.array([lw.vector for lw in fit_walkers(population(80, seed=11))])


def test_false_alarm_rate_on_fresh_walkers_is_the_stated_one(training):
    """Walkers of the training population are flagged at most at the stated family-wise rate
    (plus 2%), measured on 400 fresh ones; the rate left out on the training walkers is stored."""
    reference = feature_reference(training, flag_p=0.01)
    fresh = np.array([lw.vector for lw in fit_walkers(population(400, seed=98, first=301))])
    flagged, feature_p, words = check_features(reference, fresh)
    assert flagged.mean() <= reference.flag_p + 0.02
    assert reference.loo_flag_rate <= reference.flag_p + 0.02
    assert (feature_p >= 0).all() and (feature_p <= 1).all()
    assert [bool(w) for w in words] == list(flagged)
    assert reference.names[0] == "height_mm" and len(reference.names) == 10
    assert reference.transform == "box-cox" and len(reference.lambdas) == 10


def test_a_narrow_skeleton_is_flagged_for_its_shoulders(training):
    reference = feature_reference(training, flag_p=0.01)
    narrow = training[:5].copy()
    for side, sign in (("r_shoulder", 1), ("l_shoulder", -1)):
        narrow[:, 3 * JOINT_INDEX[side]] -= sign * 60  # 120 mm narrower shoulders (p0, x)
    flagged, feature_p, words = check_features(reference, narrow)
    assert flagged.all() and (feature_p < 1e-4).all()
    assert all(w.startswith("shoulder width") for w in words)
    # Size alone is not a shape: the same walkers 20% smaller are flagged for their height only.
    small = scale_positions(training[:5], 0.8)
    flagged, _, words = check_features(reference, small)
    assert flagged.all() and all(w.startswith("head-to-ankle height") and ";" not in w
                                 for w in words)
    # Without the height (a size-normalised analysis) they are typical.
    shape_only = feature_reference(training, flag_p=0.01, height=False)
    assert "height_mm" not in shape_only.names
    assert not check_features(shape_only, small)[0].any()


@pytest.mark.slow
def test_cmu_bvh_walkers_are_flagged_for_their_shoulders(default_set):
    """The CMU BVH conversion gives every subject one narrow-shouldered skeleton; read against the
    default population, the per-feature check flags them for it (the global distance and
    residual do not)."""
    vectors = np.array([lw.vector for lw in fit_walkers(default_set)])
    reference = feature_reference(vectors, flag_p=0.01)
    assert reference.loo_flag_rate <= 0.03
    walkers, _ = import_walker_set("bvh", [CMU / "02_01.bvh", CMU / "08_02.bvh"])
    new = np.array([lw.vector for lw in fit_walkers(walkers)])
    flagged, feature_p, words = check_features(reference, new)
    assert flagged.all(), words
    assert all("shoulder width" in w for w in words)
    # The ASF/AMC walker has its own skeleton, with shoulders like the population's.
    amc, _ = import_walker_set("amc", [CMU / "35_01.amc"])
    flagged, _, words = check_features(reference, np.array([lw.vector for lw in fit_walkers(amc)]))
    assert "shoulder width" not in words[0]


def test_the_left_out_p_values_equal_refitting_without_each_walker(rng):
    """The others' mean and SD from the whole set's, against recomputing them from the others'
    values; a walker whose p sits at the threshold is computed from the others' values."""
    transformed = rng.normal(0, 1, (60, 10)) * rng.uniform(0.5, 3, 10) + rng.normal(0, 5, 10)
    transformed[7, 2] = 4.5  # an outlier, so that some p values are small

    def direct(i):
        others = np.delete(transformed, i, axis=0)
        return _p_values(transformed[i], others.mean(axis=0), others.std(axis=0, ddof=1), 59)[1]

    expected = np.array([direct(i) for i in range(60)])
    np.testing.assert_allclose(_loo_family_p(transformed, 0.01), expected, rtol=1e-10)
    at_threshold = _loo_family_p(transformed, float(expected[7]))
    assert at_threshold[7] == expected[7]
