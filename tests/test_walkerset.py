"""Walker sets on disk: round trips, never overwriting, and every reader error's message."""

from __future__ import annotations

import gzip
import re
import shutil

import numpy as np
import pandas as pd
import pytest

from stimuli.skeleton import BONES, JOINTS, TRAJECTORY_COLUMNS
from stimuli.walkerset import (
    ATTRIBUTE_COLUMNS,
    Walker,
    WalkerSet,
    WalkerSetError,
    read_trajectory,
    read_walker_set,
    write_walker_set,
)


def test_skeleton_is_defined_once_and_consistent():
    assert len(JOINTS) == 15 and JOINTS[0] == "head" and JOINTS[-1] == "l_ankle"
    assert TRAJECTORY_COLUMNS[:4] == ("time_s", "head_x", "head_y", "head_z")
    assert len(TRAJECTORY_COLUMNS) == 46
    assert len(BONES) == 14 and all(a in JOINTS and b in JOINTS for a, b in BONES)
    # The bones form a tree over all joints (connected, no cycles).
    assert {j for bone in BONES for j in bone} == set(JOINTS)


@pytest.mark.parametrize("compress", [False, True])
def test_round_trip(tmp_path, small_set, compress):
    folder = write_walker_set(small_set, tmp_path / "set", compress=compress)
    suffix = ".csv.gz" if compress else ".csv"
    assert (folder / f"w001{suffix}").exists() and (folder / "walkers.csv").exists()
    back = read_walker_set(folder)
    assert back.ids == small_set.ids
    for original, read in zip(small_set, back):
        np.testing.assert_allclose(read.positions, original.positions, atol=5e-4)
        np.testing.assert_allclose(read.time_s, original.time_s, atol=5e-4)
    pd.testing.assert_frame_equal(back.attributes, small_set.attributes, check_dtype=False)


@pytest.mark.parametrize("compress", [False, True])
def test_a_trajectory_without_a_row_is_warned_about(tmp_path, small_set, caplog, compress):
    """A row deleted from walkers.csv by hand: its walker's file is named, not silently dropped;
    other CSV files of the folder (notes, traits) are not trajectories and pass in silence."""
    folder = write_walker_set(small_set, tmp_path / "set", compress=compress)
    (folder / "latent_traits.csv").write_text("walker_id,happy\nw001,0.5\n")
    table = folder / "walkers.csv"
    lines = table.read_text().splitlines(keepends=True)
    dropped = small_set.ids[1]
    table.write_text("".join(line for line in lines if not line.startswith(dropped + ",")))
    with caplog.at_level("WARNING"):
        back = read_walker_set(folder)
    assert dropped not in back.ids and len(back) == len(small_set) - 1
    suffix = ".csv.gz" if compress else ".csv"
    assert (f"set: 1 trajectory file(s) have no row in walkers.csv and are not part of the set: "
            f"{dropped}{suffix}. Add their rows to walkers.csv, or move the files out of the "
            "folder.") in caplog.text
    assert "latent_traits" not in caplog.text
    caplog.clear()
    table.write_text("".join(lines))
    with caplog.at_level("WARNING"):
        read_walker_set(folder, lazy=True)
    assert caplog.text == ""


def test_compressed_files_are_reproducible(tmp_path, small_set):
    a = write_walker_set(small_set, tmp_path / "a", compress=True)
    b = write_walker_set(small_set, tmp_path / "b", compress=True)
    assert (a / "w003.csv.gz").read_bytes() == (b / "w003.csv.gz").read_bytes()


def test_writer_is_all_or_nothing(tmp_path, small_set, monkeypatch):
    """A write that fails half-way leaves neither the set nor a partial folder."""
    import stimuli.walkerset as walkerset

    real_savetxt, calls = np.savetxt, []

    def failing_savetxt(*args, **kwargs):
        calls.append(1)
        if len(calls) == 5:
            raise OSError(28, "No space left on device")
        return real_savetxt(*args, **kwargs)

    monkeypatch.setattr(walkerset.np, "savetxt", failing_savetxt)
    with pytest.raises(OSError, match="No space left"):
        write_walker_set(small_set, tmp_path / "set")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    (tmp_path / "empty").mkdir()
    monkeypatch.setattr(walkerset.np, "savetxt", real_savetxt)
    write_walker_set(small_set, tmp_path / "empty")  # into an existing empty folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]
    assert len(read_walker_set(tmp_path / "empty")) == 8


def test_writer_refuses_a_folder_filled_meanwhile(tmp_path, small_set, monkeypatch):
    """Two writers of one destination: the second to finish is refused, the first set is kept."""
    import stimuli.walkerset as walkerset

    real = walkerset._write_set_files

    def write_and_be_overtaken(walker_set, folder, **options):
        real(walker_set, folder, **options)
        (tmp_path / "set").mkdir()
        (tmp_path / "set" / "other.txt").write_text("written by another process")

    monkeypatch.setattr(walkerset, "_write_set_files", write_and_be_overtaken)
    with pytest.raises(FileExistsError, match="set is not empty"):
        write_walker_set(small_set, tmp_path / "set")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]
    assert [p.name for p in (tmp_path / "set").iterdir()] == ["other.txt"]


def test_writer_names_a_leftover_partial_folder(tmp_path, small_set, caplog):
    (tmp_path / ".set.partial-123-abcd").mkdir()
    write_walker_set(small_set, tmp_path / "set")
    assert ".set.partial-123-abcd: left by an interrupted write of" in caplog.text


def test_writer_never_overwrites(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    before = (folder / "w001.csv").read_bytes()
    with pytest.raises(FileExistsError, match="is not empty"):
        write_walker_set(small_set, folder)
    assert (folder / "w001.csv").read_bytes() == before


def test_missing_values_and_extra_columns(tmp_path):
    walker = Walker("a1", np.arange(10) / 120, np.zeros((10, 15, 3)) + 1000)
    table = pd.DataFrame([{"walker_id": "a1", "sex": pd.NA, "age_years": np.nan,
                           "weight_kg": 70.0, "height_cm": np.nan, "source": "lab",
                           "happy": 0.5, "note": "ok"}])
    folder = write_walker_set(WalkerSet(table, [walker]), tmp_path / "s")
    assert (folder / "walkers.csv").read_text().splitlines()[1] == "a1,,,70,,lab,0.5,ok"
    back = read_walker_set(folder).attributes
    assert back["sex"].isna().all() and np.isnan(back.loc[0, "age_years"])
    assert back.loc[0, "happy"] == 0.5 and back.loc[0, "note"] == "ok"


def test_walker_rejects_wrong_shape():
    with pytest.raises(ValueError, match=r"shape \(n_frames, 15, 3\)"):
        Walker("x", np.arange(5), np.zeros((5, 14, 3)))


def test_set_rejects_mismatched_ids(small_set):
    walkers = list(small_set)[:-1]
    with pytest.raises(ValueError, match="same unique walker ids"):
        WalkerSet(small_set.attributes, walkers)


def test_unknown_walker_lookup(small_set):
    with pytest.raises(KeyError, match="No walker 'nobody'"):
        small_set["nobody"]


# ---------------------------------------------------------------------------------------------
# Reader errors: each names the file, the line and the column.


@pytest.fixture
def set_copy(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    return folder


def _edit_line(path, line_number, edit):
    lines = path.read_text().splitlines()
    lines[line_number - 1] = edit(lines[line_number - 1])
    path.write_text("\n".join(lines) + "\n")


def _error(folder) -> WalkerSetError:
    with pytest.raises(WalkerSetError) as info:
        read_walker_set(folder)
    return info.value


def test_error_missing_joint_column(set_copy):
    path = set_copy / "w002.csv"
    _edit_line(path, 1, lambda h: h.replace("r_knee_y", "r_knee_q"))
    err = _error(set_copy)
    assert err.path == path and err.line == 1
    assert re.search(r"w002\.csv, line 1, column 'r_knee_y': missing column", str(err))


def test_error_columns_out_of_order(set_copy):
    path = set_copy / "w002.csv"
    _edit_line(path, 1, lambda h: h.replace("head_x,head_y", "head_y,head_x"))
    assert ("w002.csv, line 1, column 'head_y': column 2 is 'head_y', expected 'head_x'"
            in str(_error(set_copy)))


def test_error_column_absent(set_copy):
    path = set_copy / "w002.csv"
    frame = pd.read_csv(path).drop(columns=["l_ankle_z"])
    frame.to_csv(path, index=False)
    err = _error(set_copy)
    assert "w002.csv, line 1, column 'l_ankle_z': missing column" in str(err)


def test_error_extra_column(set_copy):
    path = set_copy / "w002.csv"
    frame = pd.read_csv(path)
    frame["toe_x"] = 0.0
    frame.to_csv(path, index=False)
    assert "column 'toe_x': unexpected extra column" in str(_error(set_copy))


def test_error_non_numeric_cell(set_copy):
    path = set_copy / "w003.csv"
    _edit_line(path, 7, lambda row: ",".join(
        ["abc" if i == 5 else c for i, c in enumerate(row.split(","))]))
    err = _error(set_copy)
    assert (err.line, err.column) == (7, "clavicle_y")
    assert "w003.csv, line 7, column 'clavicle_y': 'abc' is not a number" in str(err)


def test_error_empty_cell(set_copy):
    path = set_copy / "w003.csv"
    _edit_line(path, 4, lambda row: ",".join(
        ["" if i == 45 else c for i, c in enumerate(row.split(","))]))
    assert "line 4, column 'l_ankle_z': empty cell" in str(_error(set_copy))


def test_error_short_row(set_copy):
    path = set_copy / "w003.csv"
    _edit_line(path, 9, lambda row: row.rsplit(",", 1)[0])
    assert "w003.csv, line 9: has 45 cells, the header has 46" in str(_error(set_copy))


def test_error_non_increasing_time(set_copy):
    path = set_copy / "w004.csv"
    lines = path.read_text().splitlines()
    lines[5], lines[6] = lines[6], lines[5]  # file lines 6 and 7
    path.write_text("\n".join(lines) + "\n")
    err = _error(set_copy)
    assert (err.line, err.column) == (7, "time_s")
    assert "does not increase" in str(err)


def test_error_unknown_sex(set_copy):
    _edit_line(set_copy / "walkers.csv", 3, lambda row: row.replace(",male,", ",M,"))
    err = _error(set_copy)
    assert ("walkers.csv, line 3, column 'sex': unknown value 'M'; allowed values are 'female', "
            "'male' or an empty cell") in str(err)


def test_error_duplicate_walker_id(set_copy):
    _edit_line(set_copy / "walkers.csv", 4, lambda row: row.replace("w003", "w001"))
    assert ("walkers.csv, line 4, column 'walker_id': duplicate walker id 'w001' (first on line 2)"
            in str(_error(set_copy)))


def test_error_missing_trajectory_file(set_copy):
    (set_copy / "w005.csv").unlink()
    err = _error(set_copy)
    assert "walkers.csv, line 6, column 'walker_id': walker 'w005' has no trajectory file" in str(err)


def test_error_attribute_not_a_number(set_copy):
    path = set_copy / "walkers.csv"
    frame = pd.read_csv(path, dtype=str)
    frame.loc[0, "age_years"] = "old"
    frame.to_csv(path, index=False)
    assert "line 2, column 'age_years': 'old' is not a number" in str(_error(set_copy))


def test_error_attribute_out_of_range(set_copy):
    path = set_copy / "walkers.csv"
    frame = pd.read_csv(path)
    frame.loc[1, "weight_kg"] = 7000
    frame.to_csv(path, index=False)
    assert ("line 3, column 'weight_kg': 7000 is outside the allowed range [1, 400]"
            in str(_error(set_copy)))


def test_error_missing_attribute_column(set_copy):
    path = set_copy / "walkers.csv"
    pd.read_csv(path).drop(columns=["height_cm"]).to_csv(path, index=False)
    assert "walkers.csv, line 1, column 'height_cm': missing required column" in str(_error(set_copy))


def test_error_attribute_header_order(set_copy):
    path = set_copy / "walkers.csv"
    frame = pd.read_csv(path)
    frame[["sex", "walker_id", *list(ATTRIBUTE_COLUMNS[2:])]].to_csv(path, index=False)
    assert "line 1, column 'walker_id': column 1 is 'sex'" in str(_error(set_copy))


def test_error_bad_walker_id(set_copy):
    _edit_line(set_copy / "walkers.csv", 2, lambda row: row.replace("w001", "../w001"))
    assert "column 'walker_id': invalid walker id '../w001'" in str(_error(set_copy))


def test_error_empty_walkers_file(set_copy):
    (set_copy / "walkers.csv").write_text("")
    assert "walkers.csv, line 1: the file is empty" in str(_error(set_copy))


def test_error_no_walkers_listed(set_copy):
    (set_copy / "walkers.csv").write_text(",".join(ATTRIBUTE_COLUMNS) + "\n")
    assert "walkers.csv, line 2: no walkers listed" in str(_error(set_copy))


def test_error_both_plain_and_compressed(set_copy):
    data = (set_copy / "w001.csv").read_bytes()
    with gzip.open(set_copy / "w001.csv.gz", "wb") as handle:
        handle.write(data)
    assert "both w001.csv and w001.csv.gz exist" in str(_error(set_copy))


def test_error_not_a_folder(tmp_path):
    assert "is not a folder" in str(_error(tmp_path / "missing"))


def test_error_no_walkers_csv(tmp_path):
    (tmp_path / "empty").mkdir()
    assert "walkers.csv: file not found" in str(_error(tmp_path / "empty"))


def _trajectory(path, times, value="1000"):
    rows = [",".join([f"{t:g}"] + [value] * 45) for t in times]
    path.write_text(",".join(TRAJECTORY_COLUMNS) + "\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("n_frames", [1, 2, 7])
def test_error_too_few_frames(tmp_path, n_frames):
    path = _trajectory(tmp_path / "few.csv", np.arange(n_frames) / 120)
    with pytest.raises(WalkerSetError, match=f"few.csv, line 2: has {n_frames} frames; at least 8 "
                                             "are needed to fit a gait"):
        read_trajectory(path)


def test_eight_frames_are_read(tmp_path):
    assert read_trajectory(_trajectory(tmp_path / "eight.csv", np.arange(8) / 120)).n_frames == 8


def test_error_time_in_milliseconds(tmp_path):
    path = _trajectory(tmp_path / "ms.csv", np.arange(40) * 1000 / 120)
    with pytest.raises(WalkerSetError, match=r"ms.csv, line 3, column 'time_s': time_s advances by "
                                             r"8.3333 per frame, a sampling rate of 0.12 Hz .*"
                                             r"It looks like milliseconds: time_s must be in "
                                             r"seconds \(divide it by 1000\)"):
        read_trajectory(path)
    # 8 Hz is the slowest rate accepted.
    assert read_trajectory(_trajectory(tmp_path / "slow.csv", np.arange(40) / 8)).n_frames == 40


@pytest.mark.parametrize("column, cell, unit", [("l_knee_y", "1e300", "mm"),
                                                ("head_x", "-2e6", "mm"),
                                                ("time_s", "1e300", "s")])
def test_error_implausibly_large_cell(tmp_path, column, cell, unit):
    path = _trajectory(tmp_path / "big.csv", np.arange(20) / 120)
    lines = path.read_text().splitlines()
    cells = lines[5].split(",")
    index = TRAJECTORY_COLUMNS.index(column)
    cells[index] = cell
    lines[5] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(WalkerSetError, match=f"big.csv, line 6, column '{column}': {cell} {unit} "
                                             "is outside the plausible range"):
        read_trajectory(path)


def _damage(path, how):
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "corrupt":
        path.write_bytes(data[:20] + bytes(range(256)) * 4 + data[1100:])
    elif how == "not gzip":
        path.write_bytes(b"time_s,head_x\n0,1\n")
    else:  # plain text that is not UTF-8
        path.write_bytes(data[:30] + b"\xff\xfe" + data[30:])


@pytest.mark.parametrize("name, how, message", [
    ("w004.csv.gz", "truncated", "the compressed file ends early (it is truncated"),
    ("w004.csv.gz", "corrupt", "the compressed file is damaged"),
    ("w004.csv.gz", "not gzip", "is not a gzip file, although its name ends in .gz"),
    ("w004.csv", "not utf-8", "is not UTF-8 text (byte 0xff at position 30)"),
])
def test_error_damaged_file_names_it(tmp_path, small_set, name, how, message):
    folder = write_walker_set(small_set, tmp_path / "set", compress=name.endswith(".gz"))
    _damage(folder / name, how)
    assert str(_error(folder)).startswith(f"{folder / name}: {message}")


def test_error_damaged_walkers_csv(set_copy):
    _damage(set_copy / "walkers.csv", "not utf-8")
    assert f"{set_copy / 'walkers.csv'}: is not UTF-8 text" in str(_error(set_copy))


def test_error_in_compressed_file(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set", compress=True)
    path = folder / "w002.csv.gz"
    with gzip.open(path, "rt") as handle:
        lines = handle.read().splitlines()
    lines[2] = lines[2].replace(",", ",x", 1)
    path.unlink()
    with gzip.open(path, "wt") as handle:
        handle.write("\n".join(lines) + "\n")
    assert "w002.csv.gz, line 3, column 'head_x'" in str(_error(folder))


def test_implausible_units_are_warned(tmp_path, small_set, caplog):
    walker = list(small_set)[0]
    metres = Walker("m1", walker.time_s, walker.positions / 1000)
    table = small_set.attributes.iloc[:1].assign(walker_id="m1")
    folder = write_walker_set(WalkerSet(table, [metres]), tmp_path / "m", decimals=6)
    read_walker_set(folder)
    assert "implausible" in caplog.text and "millimetres" in caplog.text


def test_copying_a_set_keeps_it_readable(tmp_path, set_copy):
    shutil.copytree(set_copy, tmp_path / "copy")
    assert len(read_walker_set(tmp_path / "copy")) == 8


def test_times_at_120_hz_stay_evenly_sampled(tmp_path):
    walker = Walker("a1", np.arange(30) / 120, np.zeros((30, 15, 3)) + 1000)
    table = pd.DataFrame([{"walker_id": "a1", "sex": "male", "age_years": 30.0,
                           "weight_kg": 70.0, "height_cm": 180.0, "source": "lab"}])
    back = read_walker_set(write_walker_set(WalkerSet(table, [walker]), tmp_path / "s"))["a1"]
    np.testing.assert_allclose(np.diff(back.time_s), 1 / 120, atol=2e-6)
