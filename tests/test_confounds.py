"""Confound warnings: a categorical column that explains a feature or an eigenwalker is named, and
body height's share of each leading eigenwalker is stated (analysis.confounds)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis.cli import main
from analysis.confounds import candidate_columns, confounds, height_shares
from analysis.pipeline import run_analysis
from stimuli.skeleton import JOINT_INDEX
from stimuli.space import EigenwalkerSpace
from stimuli.testing import make_recording, random_coefficients
from stimuli.walkerset import WalkerSet, write_walker_set


def _lab(n, seed, *, shoulders, source, first):
    """Walkers of one lab: its skeleton puts the shoulder joints ``shoulders`` mm apart."""
    rng = np.random.default_rng(seed)
    walkers, rows = [], []
    for i in range(n):
        c = random_coefficients(rng)
        c[0, JOINT_INDEX["r_shoulder"], 0] = shoulders / 2 + rng.normal(0, 4)
        c[0, JOINT_INDEX["l_shoulder"], 0] = -shoulders / 2 + rng.normal(0, 4)
        wid = f"w{first + i:03d}"
        walkers.append(make_recording(c, rng.uniform(0.85, 1.05), 4, noise_mm=1.0, rng=rng,
                                      start_phase=rng.uniform(0, 2 * math.pi), walker_id=wid))
        rows.append({"walker_id": wid, "sex": ("female", "male")[i % 2],
                     "age_years": float(rng.integers(20, 60)),
                     "weight_kg": round(float(rng.uniform(50, 90)), 1), "height_cm": 170.0,
                     "source": source})
    return walkers, rows


@pytest.fixture(scope="module")
def merged(tmp_path_factory):
    """A merged set of two skeletons: 24 walkers with 360 mm shoulders, 6 with 240 mm."""
    a_walkers, a_rows = _lab(24, 1, shoulders=360, source="lab-a", first=1)
    b_walkers, b_rows = _lab(6, 2, shoulders=240, source="lab-b", first=101)
    folder = tmp_path_factory.mktemp("merged") / "walkers"
    write_walker_set(WalkerSet(pd.DataFrame(a_rows + b_rows), a_walkers + b_walkers), folder)
    return folder


def test_the_source_of_a_merged_set_is_named(merged):
    analysis = run_analysis(None, merged, n_components=6, n_permutations=0, progress=False)
    found = {(c.column, c.what) for c in analysis.confounds}
    assert ("source", "shoulder width (between the shoulder joints)") in found
    assert ("source", "shoulder-to-hip width ratio") in found
    shoulder = next(c for c in analysis.confounds if c.what.startswith("shoulder width"))
    assert shoulder.share > 0.9 and shoulder.levels == {"lab-a": 24, "lab-b": 6}
    assert any(w.startswith("Possible confound: source explains") for w in analysis.warnings)


def test_the_cli_and_the_report_name_it(merged, tmp_path, capsys):
    assert main(["run", "--walkers", str(merged), "--out", str(tmp_path / "out"),
                 "--components", "6", "--permutations", "0", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "WARNING: Possible confound: source explains" in out and "shoulder width" in out
    report = (tmp_path / "out" / "report.html").read_text()
    assert report.index("Possible confound: source explains") < report.index("1. Axes")
    space_section = report[report.index("4. The eigenwalker space"):report.index("5. The data")]
    assert "Possible confounds" in space_section and "lab-b (6)" in space_section


def test_no_confound_without_structure():
    rng = np.random.default_rng(0)
    table = pd.DataFrame({"walker_id": [f"w{i}" for i in range(30)],
                          "source": ["a", "b", "c"] * 10, "sex": ["male", "female"] * 15,
                          "subject": [f"s{i // 3}" for i in range(30)],
                          "note": [f"n{i}" for i in range(30)]})
    names = [name for name, _ in candidate_columns(table)]
    assert names == ["source"]  # not walker_id, sex, subject, nor a column unique per walker
    assert candidate_columns(table, groups="source") == []
    from stimuli.testing import example_coefficients
    from stimuli.vector import make_vector

    vectors = np.array([make_vector(example_coefficients() + rng.normal(0, 5, (5, 15, 3)), 1.0)
                        for _ in range(30)])
    assert confounds(table, EigenwalkerSpace(4).fit(vectors), vectors) == []


def test_kind_of_a_kind_detail_column_is_tested():
    table = pd.DataFrame({"walker_id": list("abcdefgh"),
                          "source": [f"bvh:{i}.bvh" for i in range(6)] + ["amc:x.amc", "amc:y"]})
    (name, labels), = candidate_columns(table)
    assert name == "source (amc, bvh)" and list(labels) == ["bvh"] * 6 + ["amc"] * 2


def test_height_shares_of_the_leading_eigenwalkers():
    from stimuli.size import scale_positions
    from stimuli.testing import example_coefficients
    from stimuli.vector import make_vector

    rng = np.random.default_rng(1)
    vectors = np.array([scale_positions(make_vector(example_coefficients()
                                                    + rng.normal(0, 3, (5, 15, 3)), 1.0),
                                        rng.uniform(0.85, 1.15)) for _ in range(40)])
    shares = height_shares(EigenwalkerSpace(5).fit(vectors), vectors)
    assert len(shares) == 5 and shares[0] > 0.95 and max(shares[1:]) < 0.1
    sized = EigenwalkerSpace(5, normalise_size=True).fit(vectors)
    assert max(height_shares(sized, vectors)) < 0.2
