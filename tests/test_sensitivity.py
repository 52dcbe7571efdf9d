"""The k-sensitivity of the axes, the description's extrapolation flags, and p at the floor."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.describe import describe_axis
from analysis.discriminant import make_axis
from analysis.sensitivity import (
    _leave_one_out,
    _leave_one_out_nested,
    k_range,
    k_sensitivity,
)
from analysis.validation import plan_validation
from stimuli.records import AxisMetrics, permutation_p_text
from stimuli.space import EigenwalkerSpace
from stimuli.testing import example_coefficients
from stimuli.vector import make_vector


@pytest.fixture(scope="module")
def walkers():
    rng = np.random.default_rng(8)
    base = example_coefficients()
    vectors = np.array([make_vector(base + rng.normal(0, 6, base.shape), rng.uniform(0.85, 1.05))
                        for _ in range(30)])
    return vectors


def test_k_range():
    assert list(k_range(80)) == list(range(3, 41))
    assert list(k_range(20)) == list(range(3, 19))  # min(40, n - 2)


def test_sensitivity_at_the_chosen_k_is_the_axes_own_figure(walkers, rng):
    k = 6
    space = EigenwalkerSpace(k).fit(walkers)
    target = space.scores_[:, :2] @ [1.0, -0.5] + rng.normal(0, 3, 30)
    sex = np.where(space.scores_[:, 0] > 0, 1.0, -1.0)
    ids = [str(i) for i in range(30)]
    plan = plan_validation(walkers, k, ids)
    rows = np.arange(30)
    table = k_sensitivity(walkers, [("t", rows, target, False), ("sex", rows, sex, True)], plan,
                          k)
    assert list(table.loc[table["axis"] == "t", "k"]) == list(range(3, 29))
    chosen = table[table["chosen"]].set_index("axis")
    axis, _ = make_axis(space, space.scores_, target, name="t", kind="attribute",
                        target_text="t", unit="u", n_permutations=0)
    assert chosen.loc["t", "value"] == pytest.approx(axis.metrics.loo_r, rel=1e-9)
    sexed, _ = make_axis(space, space.scores_, sex, name="sex", kind="attribute", target_text="s",
                         unit="", binary=True, n_permutations=0)
    assert chosen.loc["sex", "value"] == pytest.approx(sexed.metrics.loo_accuracy)
    assert set(table["figure"]) == {"r", "accuracy"}
    # By group, the headline figure is leave-one-group-out.
    groups = [f"g{i // 3}" for i in range(30)]
    plan = plan_validation(walkers, k, ids, groups=groups, column="subject")
    table = k_sensitivity(walkers, [("t", rows, target, False)], plan, k)
    axis, _ = make_axis(space, space.scores_, target, name="t", kind="attribute",
                        target_text="t", unit="u", n_permutations=0, plan=plan)
    assert table.loc[table["chosen"], "value"].iloc[0] == pytest.approx(
        axis.metrics.cross_validation("group", "fixed").r, rel=1e-9)
    assert set(table["validation"]) == {"leave-one-subject-out"}


def test_every_k_from_one_qr_equals_its_own_fit(walkers, rng):
    """The nested hat matrices give each k's leave-one-out predictions; a k whose columns are
    not of full rank (a repeated column here) falls back to the k's own SVD, and a k that leaves a
    walker with leverage 1 gives NaN, as before."""
    scores = EigenwalkerSpace(20).fit(walkers).scores_
    target = scores[:, :3] @ [1.0, -0.5, 0.2] + rng.normal(0, 3, 30)
    ks = list(range(3, 21))
    nested = _leave_one_out_nested(scores, target, ks)
    for k in ks:
        np.testing.assert_allclose(nested[k], _leave_one_out(scores[:, :k], target), rtol=1e-10,
                                   atol=1e-12)
    repeated = np.column_stack([scores[:, :4], scores[:, 3], scores[:, 4:8]])
    nested = _leave_one_out_nested(repeated, target, [4, 5, 6, 9])
    for k in (4, 5, 6, 9):
        np.testing.assert_allclose(nested[k], _leave_one_out(repeated[:, :k], target),
                                   rtol=1e-10, atol=1e-12)
    spike = scores[:, :4].copy()
    spike[:, 3] = 0.0
    spike[5, 3] = 1.0
    nested = _leave_one_out_nested(spike, target, [3, 4])
    assert np.isfinite(nested[3]).all() and np.isnan(nested[4]).all()
    assert np.isnan(_leave_one_out(spike, target)).all()


def test_description_flags_alphas_beyond_the_training_walkers(walkers, rng):
    space = EigenwalkerSpace(5).fit(walkers)
    target = space.scores_[:, 0] + rng.normal(0, 1, 30)
    axis, _ = make_axis(space, space.scores_, target, name="t", kind="attribute",
                        target_text="t", unit="u", n_permutations=0)
    description = describe_axis(space, axis, training_scores=space.scores_)
    low, high = description["training_range"]
    assert (low, high) == pytest.approx(axis.prediction.score_range)
    assert description["beyond_training"] == [-3 < low, False, 3 > high]
    assert any(description["beyond_training"])  # with 30 walkers, ±3 SD is beyond them
    pattern = describe_axis(space, axis, direction="pattern", training_scores=space.scores_)
    positions = space.scores_ @ axis.pattern.coefficients / np.linalg.norm(
        axis.pattern.coefficients) / axis.pattern.sd
    assert pattern["training_range"] == pytest.approx([positions.min(), positions.max()])
    assert "training_range" not in describe_axis(space, axis)


@pytest.mark.parametrize("p, n, text", [
    (1 / 1001, 1000, "p < 0.001"), (1 / 21, 20, "p < 0.048"), (1 / 101, 100, "p < 0.01"),
    (2 / 1001, 1000, "p = 0.002"), (0.3107, 1000, "p = 0.311"), (0.05, 1000, "p = 0.05"),
    (None, 0, "–"),
])
def test_p_at_the_floor_is_a_bound(p, n, text):
    assert permutation_p_text(p, n) == text
    assert AxisMetrics(permutation_p=p, n_permutations=n).p_text() == text
