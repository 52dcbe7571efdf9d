"""Attaching a lab's attribute table: ``stimuli attributes``, ``merge --attributes``, and the
library underneath (matching, conflicts, the atomic update with its history)."""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pandas as pd
import pytest

from stimuli.attributes import (
    AttributeConflictError,
    attach_attributes,
    read_attribute_table,
    update_set_attributes,
)
from stimuli.cli import main
from stimuli.testing import example_walker_set
from stimuli.walkerset import (
    Walker,
    WalkerSet,
    WalkerSetError,
    read_walker_set,
    write_walker_set,
)


def _hashes(folder):
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def set_dir(tmp_path, small_set):
    return write_walker_set(small_set, tmp_path / "set")


def _table(tmp_path, text, name="lab.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_attributes_adds_a_column_and_keeps_the_previous_table(tmp_path, set_dir, capsys):
    before = _hashes(set_dir)
    old_table = (set_dir / "walkers.csv").read_text()
    lab = _table(tmp_path, "walker_id,shoe_size,note\nw001,42,tall\nw003,38.5,\nx999,40,other\n")
    assert main(["attributes", str(set_dir), "--from", str(lab)]) == 0
    printed = capsys.readouterr().out
    assert (f"{lab}: 2 of 3 rows matched walkers of the set (1 for other walkers: x999); 6 "
            "walkers without a row: w002, w004, w005, w006, w007, … (1 more).") in printed
    assert "add columns shoe_size, note" in printed and "fill 3 empty cells" in printed
    backups = list((set_dir / "walkers-history").iterdir())
    assert len(backups) == 1 and backups[0].read_text() == old_table
    assert f"(the previous version is kept as {backups[0]}); the trajectories are unchanged" \
        in printed
    after = _hashes(set_dir)
    changed = {name for name in before if before[name] != after[name]}
    assert changed == {"walkers.csv"}  # every trajectory byte is the same
    table = read_walker_set(set_dir).attributes.set_index("walker_id")
    assert table.loc["w001", "shoe_size"] == 42 and table.loc["w003", "shoe_size"] == 38.5
    assert np.isnan(table.loc["w002", "shoe_size"]) and table.loc["w001", "note"] == "tall"
    assert list(table.columns[-2:]) == ["shoe_size", "note"]


def test_attributes_refuses_to_change_a_filled_value_unless_told(tmp_path, set_dir, capsys,
                                                                small_set):
    old = small_set.attributes.set_index("walker_id").loc["w002", "weight_kg"]
    lab = _table(tmp_path, f"walker_id,weight_kg\nw002,{old + 5:g}\nw004,\n")
    before = _hashes(tmp_path)
    assert main(["attributes", str(set_dir), "--from", str(lab)]) == 1
    err = capsys.readouterr().err
    assert (f"error: {lab} would change 1 value already filled in: w002 weight_kg: {old:g} → "
            f"{old + 5:g}. Nothing was changed (to replace them: --replace).") in err
    assert _hashes(tmp_path) == before
    # --dry-run shows the change, says what the real run needs, and exits 0
    assert main(["attributes", str(set_dir), "--from", str(lab), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert f"would change w002 weight_kg: {old:g} → {old + 5:g}" in printed
    assert ("this change replaces a value already filled in: without --dry-run, give --replace "
            "too (otherwise the command refuses and changes nothing)") in printed
    assert "nothing was written (--dry-run)" in printed
    assert _hashes(tmp_path) == before
    assert main(["attributes", str(set_dir), "--from", str(lab), "--replace"]) == 0
    assert f"change w002 weight_kg: {old:g} → {old + 5:g}" in capsys.readouterr().out
    assert read_walker_set(set_dir).attributes.set_index("walker_id").loc["w002", "weight_kg"] \
        == old + 5


def test_attributes_equal_values_and_empty_cells_change_nothing(tmp_path, set_dir, small_set,
                                                               capsys):
    old = small_set.attributes.set_index("walker_id").loc["w002", "weight_kg"]
    lab = _table(tmp_path, f"walker_id,weight_kg,sex\nw002,{old:.10f},\n")
    before = _hashes(tmp_path)
    assert main(["attributes", str(set_dir), "--from", str(lab)]) == 0
    assert "changes nothing in" in capsys.readouterr().out
    assert _hashes(tmp_path) == before


def test_attributes_dry_run_writes_nothing(tmp_path, set_dir, capsys):
    lab = _table(tmp_path, "walker_id,group\nw001,a\nw002,b\n")
    before = _hashes(tmp_path)
    assert main(["attributes", str(set_dir), "--from", str(lab), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "would add column group" in printed and "would fill 2 empty cells" in printed
    assert "nothing was written (--dry-run)" in printed
    assert _hashes(tmp_path) == before


@pytest.mark.parametrize("text, message", [
    ("walker_id,sex\nw001,m\n", "lab.csv, line 2, column 'sex': unknown value 'm'"),
    ("walker_id,age_years\nw001,200\n", "lab.csv, line 2, column 'age_years': 200 is outside"),
    ("walker_id,a,a\nw001,1,2\n", "lab.csv, line 1, column 'a': column name appears twice"),
    ("walker_id,,a\nw001,1,2\n", "lab.csv, line 1: column 2 has no name"),
    ("id,sex\nw001,male\n", "lab.csv, line 1, column 'walker_id': the header must name a "
                            "walker_id column"),
    ("walker_id,sex\nzz1,male\nzz2,female\n", "0 of 2 rows matched walkers of the set (2 for "
                                              "other walkers: zz1, zz2); 8 walkers without a row"),
])
def test_attributes_refusals(tmp_path, set_dir, capsys, text, message):
    lab = _table(tmp_path, text)
    before = _hashes(tmp_path)
    assert main(["attributes", str(set_dir), "--from", str(lab)]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert _hashes(tmp_path) == before


def test_attributes_needs_a_sound_set(tmp_path, set_dir, capsys):
    lab = _table(tmp_path, "walker_id,group\nw001,a\n")
    (set_dir / "w005.csv").write_text("time_s\n")
    before = _hashes(tmp_path)
    assert main(["attributes", str(set_dir), "--from", str(lab)]) == 1
    assert "w005.csv, line 1, column 'head_x': missing column" in capsys.readouterr().err
    assert _hashes(tmp_path) == before
    assert main(["attributes", str(tmp_path / "nowhere"), "--from", str(lab)]) == 1
    assert "nowhere: is not a folder" in capsys.readouterr().err


def test_a_compressed_walkers_csv_is_refused(tmp_path, set_dir):
    import gzip

    data = (set_dir / "walkers.csv").read_bytes()
    (set_dir / "walkers.csv").unlink()
    (set_dir / "walkers.csv.gz").write_bytes(gzip.compress(data))
    given = read_attribute_table(_table(tmp_path, "walker_id,group\nw001,a\n"))
    with pytest.raises(WalkerSetError, match="walkers.csv.gz: a compressed walkers.csv cannot be "
                                             r"updated; decompress it \(gunzip\) first"):
        update_set_attributes(set_dir, given)


def test_an_update_in_progress_refuses_a_second(tmp_path, set_dir):
    fcntl = pytest.importorskip("fcntl")
    given = read_attribute_table(_table(tmp_path, "walker_id,group\nw001,a\n"))
    handle = os.open(set_dir, os.O_RDONLY)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        with pytest.raises(WalkerSetError, match="another command is changing this walker set's "
                                                 "attributes right now"):
            update_set_attributes(set_dir, given)
    finally:
        os.close(handle)
    update_set_attributes(set_dir, given)  # the lock is gone with its holder
    assert read_walker_set(set_dir).attributes["group"].iloc[0] == "a"


def test_a_failed_update_keeps_the_table(tmp_path, set_dir, monkeypatch):
    import stimuli.attributes as attributes

    before = _hashes(set_dir)
    given = read_attribute_table(_table(tmp_path, "walker_id,group\nw001,a\n"))

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(attributes.shutil, "copy2", fail)
    with pytest.raises(OSError, match="No space left"):
        update_set_attributes(set_dir, given)
    assert _hashes(set_dir) == before and not list(set_dir.glob(".walkers.csv.partial*"))


def test_attach_keeps_types_and_reports(small_set):
    table = small_set.attributes
    frame = pd.DataFrame({"walker_id": ["w001", "w009"], "sex": ["", "male"],
                          "score": ["1.5", "2"]})
    match = attach_attributes(table, frame, origin="t")
    assert match.matched == ["w001"] and match.other_rows == ["w009"]
    assert match.added_columns == ["score"] and match.filled == [("w001", "score", "1.5")]
    assert match.table["score"].dtype == float and match.table["weight_kg"].dtype == float
    assert list(match.table["sex"]) == list(table["sex"])
    with pytest.raises(AttributeConflictError, match=r"t would change 1 value .*Nothing was "
                                                     r"changed \(to replace them: the 'replace' "
                                                     r"parameter\)\."):
        attach_attributes(table, frame.assign(sex=["male" if table["sex"][0] == "female"
                                                   else "female", ""]), origin="t")


def test_merge_with_attributes(tmp_path, capsys):
    a = write_walker_set(example_walker_set(3, seed=1), tmp_path / "a")
    other = example_walker_set(2, seed=2)
    renamed = WalkerSet(other.attributes.assign(walker_id=["v001", "v002"]),
                        [Walker(f"v00{i + 1}", w.time_s, w.positions) for i, w in enumerate(other)])
    b = write_walker_set(renamed, tmp_path / "b")
    lab = _table(tmp_path, "walker_id,group,weight_kg\nw002,x,\nv001,y,\nq1,z,\n")
    out = tmp_path / "merged"
    assert main(["merge", str(a), str(b), "--out", str(out), "--attributes", str(lab)]) == 0
    printed = capsys.readouterr().out
    assert f"{lab}: 2 of 3 rows matched walkers of the set (1 for other walkers: q1)" in printed
    table = read_walker_set(out).attributes.set_index("walker_id")
    assert table.loc["w002", "group"] == "x" and table.loc["v001", "group"] == "y"
    conflicting = _table(tmp_path, "walker_id,weight_kg\nw001,399\n", "conflict.csv")
    assert main(["merge", str(a), str(b), "--out", str(tmp_path / "m2"), "--attributes",
                 str(conflicting)]) == 1
    assert "would change 1 value already filled in: w001 weight_kg" in capsys.readouterr().err
    assert not (tmp_path / "m2").exists()
    assert main(["merge", str(a), str(b), "--out", str(tmp_path / "m3"), "--attributes",
                 str(conflicting), "--replace"]) == 0
    assert read_walker_set(tmp_path / "m3").attributes["weight_kg"].iloc[0] == 399


def test_an_attribute_added_after_the_study_keeps_every_session_valid(tmp_path, monkeypatch,
                                                                     capsys):
    """Sessions recorded, then `stimuli attributes` adds a column and fills in weights: the
    sessions resume and analyse as before. Changing a walker's motion is still refused."""
    from analysis.cli import main as analysis_main
    from experiment.cli import main as experiment_main

    monkeypatch.chdir(tmp_path)
    write_walker_set(example_walker_set(10, seed=4), tmp_path / "set")
    (tmp_path / "pilot.toml").write_text('[simulated_observer]\ntrait = "weight_kg"\n')
    run = ["run", "--schedule", "schedule.csv", "--walkers", "set", "--data-dir", "data",
           "--simulate", "--no-window", "--settings", "pilot.toml", "--observer"]
    analyse = ["run", "--ratings", "data", "--walkers", "set", "--include-simulated",
               "--no-figures", "--permutations", "5", "--components", "4", "--out"]
    assert experiment_main(["schedule", "--observers", "2", "--scales", "happy:sad", "--seed",
                            "3", "--out", "schedule.csv"]) == 0
    assert experiment_main([*run, "01"]) == 0
    assert experiment_main([*run, "02", "--session", "1"]) == 0
    sessions = _hashes(tmp_path / "data")

    lab = _table(tmp_path, "walker_id,weight_kg,group\nw001,61,b\nw002,,a\n")
    assert main(["attributes", "set", "--from", str(lab), "--replace"]) == 0
    assert experiment_main([*run, "02"]) == 0  # the resume accepts the changed walkers.csv
    assert analysis_main([*analyse, "out"]) == 0
    printed = capsys.readouterr().out
    assert "6 sessions (6 complete) from 2 observers" in printed
    after = _hashes(tmp_path / "data")
    assert all(after[name] == digest for name, digest in sessions.items())  # raw data untouched

    moved = tmp_path / "set" / "w003.csv"
    lines = moved.read_text().splitlines()
    cells = lines[5].split(",")
    cells[1] = f"{float(cells[1]) + 10:.3f}"
    lines[5] = ",".join(cells)
    moved.write_text("\n".join(lines) + "\n")
    assert analysis_main([*analyse, "out2"]) == 1
    assert "walker set" in capsys.readouterr().err
