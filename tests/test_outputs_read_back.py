"""Every CSV the commands write reads back as written with pandas and the documented options
(README, "Reading the tables with pandas"), and so does every TSV of ``export-bids`` with its own
(README, "9. Share the data as BIDS"): ids stay strings ("01" is not 1, "007" not 7, a walker with
the initials "NA" is not a missing value), empty cells are missing values, numbers are numbers."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from eigenwalkers.cli import main
from stimuli.testing import example_walker_set
from stimuli.walkerset import Walker, WalkerSet, write_walker_set

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
READ_OPTIONS = {"dtype": {"walker_id": str, "observer": str, "subject": str},
                "keep_default_na": False, "na_values": [""]}
"""The documented way to read the project's CSV files (and, with sep="\\t" and na_values="n/a",
its BIDS TSV files)."""
README_LINE = ('pd.read_csv(path, dtype={"walker_id": str, "observer": str, "subject": str}, '
               'keep_default_na=False, na_values=[""])')


def _numeric_looking_set(folder: Path, ids: list[str]) -> Path:
    """Walkers whose ids look like numbers, with a latent trait for the simulated observer."""
    example = example_walker_set(len(ids), seed=4)
    walkers = [Walker(new, example[old].time_s, example[old].positions)
               for new, old in zip(ids, example.ids)]
    attributes = example.attributes.assign(walker_id=ids)
    write_walker_set(WalkerSet(attributes, walkers), folder)
    rng = np.random.default_rng(5)
    pd.DataFrame({"walker_id": ids, "happy": rng.normal(size=len(ids)).round(6)}).to_csv(
        folder / "latent_traits.csv", index=False)
    return folder


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """A small study run through the commands: import, merge, attributes, fit, schedule, run,
    analyse, predict, export-bids. Its ids: walkers 001 … 011, NA and 02_01, observers 01 and
    02."""
    root = tmp_path_factory.mktemp("study")
    walkers = _numeric_looking_set(root / "walkers", [*(f"{i:03d}" for i in range(1, 12)), "NA"])
    pd.DataFrame({"walker_id": ["001", "NA", "02_01"], "subject": ["", "", "02"],
                  "hand": ["left", "", "right"]}).to_csv(root / "more.csv", index=False)
    commands = [
        ["import", "bvh", str(ROOT / "tests" / "data" / "cmu" / "02_01.bvh"), "--out",
         str(root / "imported")],
        ["merge", str(walkers), str(root / "imported"), "--out", str(root / "merged")],
        ["attributes", str(root / "merged"), "--from", str(root / "more.csv")],
        ["fit", str(walkers), "--out", str(root / "model"), "--components", "5"],
        ["schedule", "--observers", "2", "--scales", "happy:sad", "--seed", "2",
         "--counterbalance-labels", "--out", str(root / "schedule.csv")],
        *[["run", "--schedule", str(root / "schedule.csv"), "--observer", observer, "--walkers",
           str(walkers), "--data-dir", str(root / "ratings"), "--simulate", "--no-window"]
          for observer in ("01", "02")],
        ["analyse", "--ratings", str(root / "ratings"), "--walkers", str(walkers), "--out",
         str(root / "analysis"), "--include-simulated", "--permutations", "20", "--no-figures",
         "--components", "5"],
        ["predict", "--axes", str(root / "analysis" / "axes.json"), "--walkers",
         str(root / "merged"), "--out", str(root / "predictions.csv")],
        ["export-bids", str(root / "ratings"), "--out", str(root / "bids")],
    ]
    for argv in commands:
        assert main(argv) == 0, argv
    (root / "more.csv").rename(root / "input-more.csv")
    for folder in ("walkers", "imported"):  # written by the test and by the import
        (root / folder).rename(root / f"input-{folder}")
    return root


BIDS_OPTIONS = {"sep": "\t", "dtype": {"walker_id": str, "observer": str},
                "keep_default_na": False, "na_values": ["n/a"]}
"""The README's way to read the BIDS TSV files of ``export-bids``."""
BIDS_README_LINE = ('pd.read_csv(path, sep="\\t", na_values="n/a", keep_default_na=False, '
                    'dtype={"walker_id": str, "observer": str})')


def _written_tables(study: Path, pattern: str = "*.csv") -> list[Path]:
    """Every CSV (or ``pattern``) a command wrote (the trajectories of the merged set stand for
    all such files)."""
    tables = sorted(p for p in study.rglob(pattern) if "input-" not in str(p.relative_to(study)))
    return [p for p in tables if p.parent.name != "merged" or p.name in (
        "walkers.csv", "latent_traits.csv", "02_01.csv")]


def test_the_study_wrote_the_expected_tables(study):
    names = {p.name for p in _written_tables(study)}
    assert {"walkers.csv", "02_01.csv", "linear_walkers.csv", "schedule.csv", "ratings_long.csv",
            "sessions.csv", "mean_ratings.csv", "reliability.csv", "axis_metrics.csv",
            "k_sensitivity.csv", "predictions.csv"} <= names
    assert sum(name.endswith("_beh.csv") for name in names) == 6
    # attributes kept the earlier walkers.csv in the history: a table of its own
    assert len(list((study / "merged" / "walkers-history").glob("*.csv"))) == 1
    bids = {p.name for p in _written_tables(study, "*.tsv")}
    assert "participants.tsv" in bids and sum(n.endswith("_beh.tsv") for n in bids) == 6


def test_the_readme_documents_these_options():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert README_LINE in readme and BIDS_README_LINE in readme


def _cells(path: Path, missing: str = "") -> dict[str, list[str]]:
    """The cells of a table as text, each column by name (``missing``: the empty cell's text)."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle, delimiter="\t" if path.suffix == ".tsv" else ","))
    return {name: ["" if row[i] == missing else row[i] for row in rows[1:]]
            for i, name in enumerate(rows[0])}


@pytest.mark.parametrize("pattern, options, missing", [("*.csv", READ_OPTIONS, ""),
                                                       ("*.tsv", BIDS_OPTIONS, "n/a")],
                         ids=["csv", "bids-tsv"])
def test_every_table_reads_back_as_written(study, pattern, options, missing):
    for path in _written_tables(study, pattern):
        where = str(path.relative_to(study))
        table = pd.read_csv(path, **options)
        for name, cells in _cells(path, missing).items():
            column = table[name]
            if pd.api.types.is_bool_dtype(column):
                assert [str(v).lower() for v in column] == [c.lower() for c in cells], (where,
                                                                                         name)
            elif pd.api.types.is_numeric_dtype(column):
                ids = [c for c in cells if re.fullmatch(r"-?0\d+", c)]
                assert not ids, f"{where}: {name} holds ids read as numbers: {ids[:3]}"
                numbers = [float(c) if c else math.nan for c in cells]
                np.testing.assert_allclose(column.to_numpy(float), numbers, rtol=1e-12,
                                           err_msg=f"{where}: {name}")
            else:
                assert [v if isinstance(v, str) else "" for v in column] == cells, (where, name)


def test_ids_and_labels_stay_strings(study):
    sessions = pd.read_csv(study / "analysis" / "sessions.csv", **READ_OPTIONS)
    assert sorted(sessions["observer"].unique()) == ["01", "02"]
    means = pd.read_csv(study / "analysis" / "mean_ratings.csv", **READ_OPTIONS)
    assert sorted(means["walker_id"]) == [*(f"{i:03d}" for i in range(1, 12)), "NA"]
    merged = pd.read_csv(study / "merged" / "walkers.csv", **READ_OPTIONS)
    assert "02_01" in set(merged["walker_id"])
    (session, *_) = sorted((study / "ratings").rglob("*_beh.csv"))
    trials = pd.read_csv(session, **READ_OPTIONS)
    assert trials["observer"].unique().tolist() == ["01"] and "NA" in set(trials["walker_id"])
    (exported, *_) = sorted((study / "bids").rglob("*_beh.tsv"))
    exported_trials = pd.read_csv(exported, **BIDS_OPTIONS)
    assert exported_trials["observer"].unique().tolist() == ["01"]
    assert "NA" in set(exported_trials["walker_id"])
    assert exported_trials["rt_s"].dtype == float
    # what the options prevent: pandas' defaults make these ids numbers and missing values
    assert pd.read_csv(study / "analysis" / "sessions.csv")["observer"].tolist()[0] == 1
    assert pd.read_csv(session)["walker_id"].isna().sum() == 1
