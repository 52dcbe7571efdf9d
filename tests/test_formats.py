"""The formats home: cells, names, typed sidecar records, the schedule row, and the file writer."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from experiment.formats import (
    SESSION_COLUMNS,
    ScheduleRow,
    SessionName,
    SessionSidecar,
    SidecarError,
    Sitting,
    format_cell,
    parse_scale,
    read_sidecar,
    split_last_line,
    trial_row,
)
from stimuli.files import STALE_PARTIAL_S, partial_name, read_text, write_new, write_text

GOLDEN = Path(__file__).parent / "data" / "golden"
SIDECARS = sorted(GOLDEN.glob("*_beh.json"))


@pytest.mark.parametrize("value, cell", [
    (None, ""), (float("nan"), ""), (np.float64("nan"), ""), (True, "true"), (np.bool_(False), "false"),
    (7.0, "7.000000"), (np.float32(0.5), "0.500000"), (3, "3"), (np.int64(12), "12"), ("w001", "w001"),
])
def test_cells(value, cell):
    assert format_cell(value) == cell


def test_trial_row_fills_missing_columns_with_empty_cells():
    line = trial_row({"observer": "01", "rating": None, "simulated": False, "rt_s": 1.25})
    cells = line.removesuffix("\n").split(",")
    assert line.endswith("\n") and len(cells) == len(SESSION_COLUMNS)
    assert cells[SESSION_COLUMNS.index("rt_s")] == "1.250000"
    assert cells[SESSION_COLUMNS.index("simulated")] == "false"
    assert cells[SESSION_COLUMNS.index("rating")] == ""


def test_session_names_round_trip():
    row = ScheduleRow("07", parse_scale("happy:sad"), "sad", "happy", 2, 30, 99)
    name = SessionName.of_row(row)
    assert name.stem == "sub-07_ses-2_task-happysad_acq-view30_beh"
    assert SessionName.parse(name.stem + ".csv") == name
    assert SessionName.parse("sub-07_ses-2_task-happysad_acq-view30_run-1_beh.csv") == name
    assert SessionName.parse("sub-0_7_ses-2_task-happysad_acq-view30_beh.csv") is None


@pytest.mark.parametrize("text, body, tail", [
    ("a\nb\n", "a\nb\n", None), ("a\nb", "a\n", "b"), ("a", "a", None), ("", "", None),
    ("a\r\nb", "a\r\n", "b"),
])
def test_split_last_line(text, body, tail):
    assert split_last_line(text) == (body, tail)


@pytest.mark.parametrize("path", SIDECARS, ids=lambda p: p.name)
def test_sidecar_records_round_trip_the_golden_files(path):
    document = json.loads(path.read_text(encoding="utf-8"))
    record = SessionSidecar.from_dict(document)
    assert record.to_dict() == document
    assert record.text() == path.read_text(encoding="utf-8")
    assert SessionSidecar.from_dict(record.to_dict()) == record
    for sitting in record.sittings:
        assert Sitting.from_dict(sitting.to_dict()) == sitting


def test_a_field_that_is_none_is_left_out_and_read_back():
    """How a new optional field behaves (see experiment.formats.sidecar): absent when None."""
    record = SessionSidecar.from_dict(json.loads(SIDECARS[0].read_text(encoding="utf-8")))
    sitting = record.sittings[0]
    assert "changed_settings" not in sitting.to_dict() and sitting.changed_settings is None
    changed = replace(sitting, changed_settings=("monitor.distance_cm",))
    assert changed.to_dict()["changed_settings"] == ["monitor.distance_cm"]
    assert list(changed.to_dict())[-1] == "changed_settings"
    assert Sitting.from_dict(changed.to_dict()) == changed


def _golden() -> dict:
    return json.loads(SIDECARS[0].read_text(encoding="utf-8"))


@pytest.mark.parametrize("edit, message, unreadable", [
    (lambda d: d.update(format="bids"), r"^format 'bids', not 'eigenwalkers-session'$", True),
    (lambda d: d.update(version=2), r"^version 2; this software reads versions 1 to 1$", True),
    (lambda d: d.pop("n_buttons"), r"^has no 'n_buttons'$", True),
    (lambda d: d.update(n_buttons=1), r"^'n_buttons' is 1; expected a whole number ≥ 2$", False),
    (lambda d: d.update(n_buttons=True), r"^'n_buttons' is True; expected a whole number", False),
    (lambda d: d.update(walker_ids=["w001"]), r"^'walker_ids' lists 1 walkers but "
                                              r"'n_trials_planned' is 6$", False),
    (lambda d: d["schedule_row"].update(seed=-1), r"^in 'schedule_row', 'seed': -1 is outside "
                                                  r"the allowed range \[0, 2147483647\]$", False),
    (lambda d: d["schedule_row"].pop("seed"), r"^'schedule_row' has no 'seed'$", False),
    (lambda d: d["walker_set"].update(trajectories_sha256=5), r"^'walker_set.trajectories_sha256' "
                                                              r"is 5; expected a string$", False),
    (lambda d: d["sittings"][0].update(simulated="yes"), r"^'simulated' is 'yes'; expected true "
                                                         r"or false$", False),
    (lambda d: d.update(settings=[]), r"^'settings' is \[\]; expected an object$", False),
])
def test_sidecar_values_are_checked(edit, message, unreadable):
    document = _golden()
    edit(document)
    with pytest.raises(SidecarError, match=message) as info:
        SessionSidecar.from_dict(document)
    assert info.value.unreadable is unreadable


def test_older_sidecars_without_newer_entries_are_read():
    """Sidecars of earlier versions lack settings_file and the sittings' walker set."""
    document = _golden()
    del document["settings_file"]
    for sitting in document["sittings"]:
        del sitting["walker_set"], sitting["settings_file"]
    del document["walker_set"]["trajectories_sha256"]
    record = SessionSidecar.from_dict(document)
    assert record.settings_file is None and record.sittings[0].walker_set is None
    assert record.walker_set.trajectories_sha256 is None
    assert record.to_dict()["walker_set"]["trajectories_sha256"] is None


def test_read_sidecar_accepts_a_bom_and_names_what_it_is_not(tmp_path):
    path = tmp_path / "s.json"
    path.write_bytes(b"\xef\xbb\xbf" + SIDECARS[0].read_bytes())
    assert read_sidecar(path).n_trials_planned == 6
    path.write_text("[1, 2]", encoding="utf-8")
    with pytest.raises(SidecarError, match=r"^a JSON list, not an object$"):
        read_sidecar(path)
    path.write_text("{", encoding="utf-8")
    with pytest.raises(SidecarError, match=r"^not valid JSON \("):
        read_sidecar(path)


def test_schedule_row_from_dict_checks_like_the_reader():
    row = ScheduleRow("01", parse_scale("happy:sad"), "happy", "sad", 1, 0, 5)
    assert ScheduleRow.from_dict(row.to_dict()) == row
    with pytest.raises(KeyError, match="seed"):
        ScheduleRow.from_dict({k: v for k, v in row.to_dict().items() if k != "seed"})
    with pytest.raises(ValueError, match=r"^'session' is '1'; expected a whole number$"):
        ScheduleRow.from_dict({**row.to_dict(), "session": "1"})
    with pytest.raises(ValueError, match=r"^'observer': Invalid observer id '0/1'"):
        ScheduleRow.from_dict({**row.to_dict(), "observer": "0/1"})


# ----------------------------------------------------------------------------------------------
# Writing new files, reading text

def test_write_text_never_replaces_and_leaves_no_temporary_file(tmp_path):
    path = write_text(tmp_path / "a.txt", "one\n")
    with pytest.raises(FileExistsError, match=r"a.txt already exists; it is never overwritten"):
        write_text(path, "two\n")
    assert path.read_text() == "one\n"
    write_text(path, "two\n", replace=True, fsync=True)
    assert path.read_text() == "two\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_a_failed_write_leaves_nothing(tmp_path):
    def broken(partial):
        partial.write_text("half")
        raise RuntimeError("disk full")
    with pytest.raises(RuntimeError, match="disk full"):
        write_new(tmp_path / "a.csv", broken)
    assert list(tmp_path.iterdir()) == []


def test_the_writer_gives_the_temporary_file_the_real_suffix(tmp_path):
    """The suffix stays (imageio, pandas choose the format by it); the real files' search patterns
    do not find the temporary (a killed run's temporary session file stopped the analysis)."""
    import fnmatch

    from experiment.formats.session import SESSION_GLOB

    seen = []
    write_new(tmp_path / "walker.gif", lambda p: (seen.append(p.name), p.write_bytes(b"GIF89a")))
    assert seen[0].startswith(".partial-") and seen[0].endswith("-walker~.gif")
    name = "sub-01_ses-1_task-happysad_acq-view0_beh.csv"
    write_text(tmp_path / name, "x\n")
    assert fnmatch.fnmatch(name, SESSION_GLOB)
    assert not fnmatch.fnmatch(partial_name(tmp_path / name).name, SESSION_GLOB)


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(tmp_path, caplog):
    """Only one whose process has ended and that is older than STALE_PARTIAL_S."""
    import logging
    import os
    import subprocess
    import sys
    import time

    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)
    dead = int(ended.stdout)
    old = time.time() - STALE_PARTIAL_S - 10
    left = {}
    for key, token, pid, age in (("stale", "a1b2c3", dead, old), ("young", "d4e5f6", dead, None),
                                 ("running", "0a0b0c", os.getppid(), old)):
        partial = tmp_path / f".partial-{pid}-{token}-a~.txt"
        partial.write_text("half")
        if age is not None:
            os.utime(partial, (age, age))
        left[key] = partial
    others = [tmp_path / f".partial-{dead}-abcdef-b~.txt",  # other files' (b.txt, x-a.txt)
              tmp_path / f".partial-{dead}-abcdef-x-a~.txt"]
    for other in others:
        other.write_text("half")
        os.utime(other, (old, old))
    with caplog.at_level(logging.WARNING, logger="stimuli.files"):
        write_text(tmp_path / "a.txt", "whole\n")
    assert not left["stale"].exists()
    assert left["young"].exists() and left["running"].exists()
    assert all(other.exists() for other in others)
    assert f"Removed {left['stale']}, left by an interrupted write of a.txt." in caplog.text


def test_read_text_drops_a_byte_order_mark(tmp_path):
    import gzip

    (tmp_path / "a.csv").write_bytes(b"\xef\xbb\xbfwalker_id,sex\r\n")
    assert read_text(tmp_path / "a.csv") == "walker_id,sex\r\n"
    (tmp_path / "b.csv.gz").write_bytes(gzip.compress("\ufefftime_s\n".encode()))
    assert read_text(tmp_path / "b.csv.gz") == "time_s\n"
