"""Size normalisation through the commands: `fit --normalise-size`, `analyse --normalise-size`,
and `predict`, which scales a new walker the same way: a walker recorded 1.25 times larger reads
the same off every axis."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from eigenwalkers.cli import main
from stimuli.axes import read_axes
from stimuli.testing import example_walker_set
from stimuli.walkerset import Walker, WalkerSet, write_walker_set

pytestmark = pytest.mark.slow

READ = {"dtype": {"walker_id": str}, "keep_default_na": False, "na_values": [""]}


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("size")
    walkers = example_walker_set(24, seed=3)
    write_walker_set(walkers, root / "walkers")
    new = example_walker_set(4, seed=8)
    write_walker_set(new, root / "new")
    larger = [Walker(w.walker_id, w.time_s, 1.25 * w.positions) for w in new]
    write_walker_set(WalkerSet(new.attributes, larger), root / "larger")
    return root


def _scores(path) -> pd.DataFrame:
    table = pd.read_csv(path, **READ).set_index("walker_id")
    return table[[c for c in table.columns if c.endswith("_score")]]


def test_fit_and_analyse_normalise_size_and_predict_applies_it(sets, capsys):
    root = sets
    assert main(["fit", str(root / "walkers"), "--out", str(root / "model"), "--components", "5",
                 "--normalise-size"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((root / "model" / "summary.json").read_text())
    reference = summary["size_normalisation"]["reference_height_mm"]
    assert f"size normalised: every walker scaled to {reference:.0f} mm" in printed
    low, high = summary["size_normalisation"]["factor_range"]
    assert low < 1 < high

    for name, flags in (("sized", ["--normalise-size"]), ("plain", [])):
        assert main(["analyse", "--walkers", str(root / "walkers"), "--out", str(root / name),
                     "--components", "5", "--permutations", "0", "--no-figures", *flags]) == 0
    capsys.readouterr()
    document = read_axes(root / "sized" / "axes.json")
    assert document.space.reference_height_ == pytest.approx(reference, rel=1e-12)
    assert read_axes(root / "plain" / "axes.json").space.reference_height_ is None
    report = (root / "sized" / "report.html").read_text(encoding="utf-8")
    assert f"scaled to the population's mean head-to-ankle height, {reference:.0f} mm" in report

    scores = {}
    for name in ("sized", "plain"):
        for walkers in ("new", "larger"):
            out = root / f"{name}-{walkers}.csv"
            assert main(["predict", "--axes", str(root / name / "axes.json"), "--walkers",
                         str(root / walkers), "--out", str(out)]) == 0
            scores[name, walkers] = _scores(out)
    capsys.readouterr()
    assert list(scores["sized", "new"].columns) == ["sex_score", "weight_kg_score",
                                                    "age_years_score"]
    # Normalised: the larger copies read exactly as the originals; not normalised, they do not.
    np.testing.assert_allclose(scores["sized", "larger"], scores["sized", "new"], atol=1e-6)
    assert np.abs(scores["plain", "larger"] - scores["plain", "new"]).to_numpy().max() > 0.1
    # Nor is the larger copy's height held against it where the space has no size.
    checks = {name: pd.read_csv(root / f"sized-{name}.csv", **READ)["feature_p"]
              for name in ("new", "larger")}
    np.testing.assert_allclose(checks["larger"], checks["new"], rtol=1e-3)  # ω refitted
    assert "head-to-ankle height" not in " ".join(
        pd.read_csv(root / "sized-larger.csv", **READ)["warning"].dropna().astype(str))
