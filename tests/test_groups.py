"""Grouped validation at the command line: --groups, its refusals, and the warning when walkers
share a subject without it (analysis.groups, analysis.cli)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from analysis.cli import main
from analysis.groups import shared_groups_warning, walker_groups
from analysis.pipeline import run_analysis
from stimuli.testing import make_recording, random_coefficients
from stimuli.walkerset import WalkerSet, read_walker_set, write_walker_set


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    """8 people with 4 walks each: the walks of one person differ only a little."""
    rng = np.random.default_rng(21)
    walkers, rows = [], []
    for person in range(8):
        own = random_coefficients(rng)
        sex = ("female", "male")[person % 2]
        for walk in range(4):
            wid = f"{person + 1:02d}_{walk + 1:02d}"
            c = own + rng.normal(0, 2.0, own.shape)
            walkers.append(make_recording(c, 0.9 + 0.02 * person, 4, noise_mm=1.0, rng=rng,
                                          start_phase=rng.uniform(0, 2 * math.pi),
                                          walker_id=wid))
            rows.append({"walker_id": wid, "sex": sex, "age_years": 20.0 + 3 * person,
                         "weight_kg": 60.0 + 2 * person, "height_cm": 170.0, "source": "lab",
                         "subject": f"{person + 1:02d}"})
    folder = tmp_path_factory.mktemp("walks") / "walkers"
    write_walker_set(WalkerSet(pd.DataFrame(rows), walkers), folder)
    return folder


def test_groups_come_from_a_column(walks):
    walker_set = read_walker_set(walks)
    assert walker_groups(walker_set, "subject")[:5] == ["01", "01", "01", "01", "02"]
    with pytest.raises(ValueError, match="has no column 'person'; its columns are 'sex', "):
        walker_groups(walker_set, "person")
    walker_set.attributes.loc[3, "subject"] = ""
    with pytest.raises(ValueError, match=r"the column 'subject' of walkers.csv is empty for 1 "
                                         r"walker \(01_04\); give every walker a group"):
        walker_groups(walker_set, "subject")


def test_shared_subjects_without_groups_are_warned_about(walks, tmp_path, capsys):
    walker_set = read_walker_set(walks)
    warning = shared_groups_warning(walker_set, None)
    assert warning.startswith("32 of the 32 walkers are walks of the same subject as another "
                              "walker (8 subjects with several walks, e.g. '01' with 4)")
    assert warning.endswith("Run with --groups subject.")
    assert shared_groups_warning(walker_set, "subject") is None
    assert main(["run", "--walkers", str(walks), "--out", str(tmp_path / "plain"),
                 "--components", "5", "--permutations", "0", "--no-figures"]) == 0
    assert f"WARNING: {warning}" in capsys.readouterr().out
    report = (tmp_path / "plain" / "report.html").read_text()
    assert report.index("Run with --groups subject.") < report.index("1. Axes")


def test_grouped_run(walks, tmp_path, capsys):
    assert main(["run", "--walkers", str(walks), "--out", str(tmp_path / "grouped"),
                 "--components", "5", "--permutations", "100", "--groups", "subject",
                 "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "Run with --groups" not in printed
    header = next(line for line in printed.splitlines() if line.startswith("axis "))
    assert header.split()[3:] == ["leave-one-subject-out", "space", "refitted", "leave-one-out",
                                  "ceiling", "permutation", "p"]
    metrics = pd.read_csv(tmp_path / "grouped" / "axis_metrics.csv").set_index("axis")
    assert (metrics["groups"] == "subject").all()
    # A trait of the person, with 4 walks each: leave-one-out is optimistic against leaving
    # each person out.
    assert metrics.loc["weight_kg", "loo_r"] > metrics.loc["weight_kg", "group_r"] + 0.1
    document = json.loads((tmp_path / "grouped" / "axes.json").read_text())
    validation = document["axes"][0]["metrics"]["validation"]
    assert [(v["by"], v["space"]) for v in validation] == [
        ("walker", "fixed"), ("walker", "refitted"), ("group", "fixed"), ("group", "refitted")]
    assert validation[2]["n_folds"] == 8 and validation[2]["column"] == "subject"
    sensitivity = pd.read_csv(tmp_path / "grouped" / "k_sensitivity.csv")
    assert set(sensitivity["validation"]) == {"leave-one-subject-out"}
    report = (tmp_path / "grouped" / "report.html").read_text()
    assert "Walkers of one subject are held out together" in report


def test_grouped_run_refusals(walks, tmp_path, capsys):
    assert main(["run", "--walkers", str(walks), "--out", str(tmp_path / "x"), "--components",
                 "5", "--groups", "person", "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "error: Invalid value for --groups: walkers.csv of" in err
    assert "has no column 'person'" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_grouped_prediction_intervals_come_from_the_groups_left_out(walks):
    plain = run_analysis(None, walks, n_components=5, n_permutations=0, progress=False)
    grouped = run_analysis(None, walks, n_components=5, n_permutations=0, progress=False,
                           groups="subject")
    for name in ("weight_kg", "age_years"):
        a = next(r.axis for r in plain.axes if r.axis.name == name).prediction.interval
        b = next(r.axis for r in grouped.axes if r.axis.name == name).prediction.interval
        assert b.rmse > a.rmse  # a new person is harder to predict than a new walk of a known one
