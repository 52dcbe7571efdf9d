"""Counterbalanced schedules: balance for N = 1 … 12, reproducibility, the file, and refusals."""

from __future__ import annotations

import itertools
import re
from collections import Counter

import pytest

from experiment.cli import main
from experiment.formats.labels import Scale, check_bids_label, parse_scale, parse_scales
from experiment.formats.schedule import SCHEDULE_COLUMNS, ScheduleError, read_schedule, write_schedule
from experiment.schedule import (
    balance_notes,
    balance_table,
    make_schedule,
    observer_ids,
    viewpoint_orders,
)

SCALES = [Scale("happy", "sad"), Scale("nervous", "relaxed")]
VIEWS = (0, 30, 90)


def _by_observer(rows):
    out = {}
    for r in rows:
        out.setdefault(r.observer, []).append(r)
    return out


@pytest.mark.parametrize("n", range(1, 13))
@pytest.mark.parametrize("counterbalance", [False, True])
def test_schedule_is_balanced(n, counterbalance):
    rows = make_schedule(n, SCALES, VIEWS, seed=n, counterbalance_labels=counterbalance)
    observers = _by_observer(rows)
    assert list(observers) == observer_ids(n)
    assert len(rows) == 3 * n

    # Scales split as evenly as N allows.
    per_scale = Counter(rs[0].scale for rs in observers.values())
    assert max(per_scale.values()) - min(per_scale.get(s, 0) for s in SCALES) <= 1

    for scale in SCALES:
        mine = [rs for rs in observers.values() if rs[0].scale == scale]
        for rs in mine:  # one scale, one label side, sessions 1..3, each viewpoint once
            assert [r.session for r in rs] == [1, 2, 3]
            assert sorted(r.viewpoint_deg for r in rs) == sorted(VIEWS)
            assert len({(r.scale, r.left_label, r.right_label) for r in rs}) == 1
        # Latin-square position balance: each viewpoint equally often in each position, ±1.
        for position in range(3):
            counts = Counter(rs[position].viewpoint_deg for rs in mine)
            values = [counts.get(v, 0) for v in VIEWS]
            assert max(values) - min(values) <= 1, (scale, position, values)
            if len(mine) % 3 == 0:
                assert len(set(values)) == 1
        # All 6 orders used equally, as far as the group size allows.
        orders = Counter(tuple(r.viewpoint_deg for r in rs) for rs in mine)
        used = [orders.get(p, 0) for p in itertools.permutations(VIEWS)]
        assert max(used) - min(used) <= 1
        # Labels: first pole left for everybody, or alternating (counts differ by ≤ 1).
        left_first = sum(rs[0].left_label == scale.first for rs in mine)
        if counterbalance:
            assert abs(left_first - (len(mine) - left_first)) <= 1
        else:
            assert left_first == len(mine)
    seeds = [r.seed for r in rows]
    assert len(set(seeds)) == len(seeds)


def test_six_observers_per_scale_use_all_six_orders_once():
    rows = make_schedule(12, SCALES, VIEWS, seed=3)
    for scale in SCALES:
        orders = [tuple(r.viewpoint_deg for r in rs) for rs in _by_observer(rows).values()
                  if rs[0].scale == scale]
        assert sorted(orders) == sorted(itertools.permutations(VIEWS))


@pytest.mark.parametrize("n_scales", [1, 2])
@pytest.mark.parametrize("n", range(1, 14))
def test_a_note_for_every_scale_that_cannot_be_balanced(n, n_scales):
    rows = make_schedule(n, SCALES[:n_scales], VIEWS, seed=n)
    notes = balance_notes(rows, SCALES[:n_scales])
    observers = _by_observer(rows)
    sizes = {scale: sum(rs[0].scale == scale for rs in observers.values())
             for scale in SCALES[:n_scales]}
    unbalanced = [scale for scale, size in sizes.items() if size % 6 or size == 0]
    assert [note.split(" has ")[0] for note in notes] == [f"note: {s}" for s in unbalanced]
    total = ("with 2 scales, --observers 12, 24, …" if n_scales == 2 else "--observers 6, 12, …")
    for scale, note in zip(unbalanced, notes):
        size = sizes[scale]
        assert note.endswith(f"6 observers per scale (or a multiple) would balance it: {total}")
        if size == 0:
            assert note.startswith(f"note: {scale} has no observers (fewer observers than "
                                   "scales). ")
            continue
        assert note.startswith(f"note: {scale} has {size} observer(s): ")
        positions = (f"{size} is not a multiple of 3, so its viewpoints cannot be equally often in "
                     "every session position, and its 6 viewpoint orders cannot all be used "
                     "equally often (that needs a multiple of 6).")
        orders = ("every viewpoint is equally often in every session position, but its 6 "
                  "viewpoint orders cannot all be used equally often (that needs a multiple of 6).")
        assert (orders if size % 3 == 0 else positions) in note
        # The note is true: the orders of this scale are used unequally.
        used = Counter(tuple(r.viewpoint_deg for r in rs) for rs in observers.values()
                       if rs[0].scale == scale)
        assert len({used.get(p, 0) for p in itertools.permutations(VIEWS)}) > 1


def test_two_viewpoints_need_a_multiple_of_two():
    assert balance_notes(make_schedule(4, SCALES[:1], (0, 90))) == []
    (note,) = balance_notes(make_schedule(3, SCALES[:1], (0, 90)))
    assert note == ("note: happy:sad has 3 observer(s): 3 is not a multiple of 2, so its viewpoints "
                    "cannot be equally often in every session position. 2 observers per scale (or "
                    "a multiple) would balance it: --observers 2, 4, …")


def test_viewpoint_orders_are_latin_square_blocks():
    for k in (2, 3, 4):
        blocks = viewpoint_orders(list(range(k)))
        orders = [o for b in blocks for o in b]
        assert sorted(orders) == sorted(itertools.permutations(range(k)))
        for block in blocks:
            for position in range(k):
                assert sorted(o[position] for o in block) == list(range(k))


def test_same_seed_same_schedule_other_seed_differs():
    a = make_schedule(9, SCALES, VIEWS, seed=11, counterbalance_labels=True)
    b = make_schedule(9, SCALES, VIEWS, seed=11, counterbalance_labels=True)
    c = make_schedule(9, SCALES, VIEWS, seed=12, counterbalance_labels=True)
    assert a == b
    assert [r.seed for r in a] != [r.seed for r in c]


def test_observer_ids_are_zero_padded_bids_labels():
    assert observer_ids(3) == ["01", "02", "03"]
    assert observer_ids(120)[0] == "001" and observer_ids(120)[-1] == "120"
    for oid in observer_ids(12):
        check_bids_label("observer id", oid)


def test_write_and_read_round_trip(tmp_path):
    rows = make_schedule(5, SCALES, VIEWS, seed=2, counterbalance_labels=True)
    path = write_schedule(rows, tmp_path / "s.csv")
    assert path.read_text().splitlines()[0] == ",".join(SCHEDULE_COLUMNS)
    assert read_schedule(path) == rows


def test_write_refuses_to_overwrite(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("keep me")
    with pytest.raises(FileExistsError, match="already exists; a schedule is never overwritten"):
        write_schedule(make_schedule(1, SCALES[:1]), path)
    assert path.read_text() == "keep me"


@pytest.mark.parametrize("text, message", [
    ("", "give one or more scales separated by commas"),
    ("happy:sad,", "give one or more scales separated by commas"),
    ("happy", "two lowercase words joined by a colon"),
    ("Happy:sad", "two lowercase words joined by a colon"),
    ("happy:sad:x", "two lowercase words joined by a colon"),
    ("happy:happy", "its two poles must differ"),
    ("happy:sad,happy:sad", "is listed twice"),
    ("happy:sad,sad:happy", "is listed twice"),
    ("ab:c,a:bc", "the same BIDS task label 'abc'"),
])
def test_bad_scales_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        parse_scales(text)


def test_scale_parts():
    scale = parse_scale("nervous:relaxed")
    assert scale.task_label == "nervousrelaxed" and scale.trait == "nervous"
    assert scale.labels(True) == ("nervous", "relaxed")
    assert scale.labels(False) == ("relaxed", "nervous")


@pytest.mark.parametrize("n", [0, -3, 100_001, 10**8, 2.5])
def test_make_schedule_refuses_observer_counts_outside_1_to_100000(n):
    """Too many observers is refused at once (10⁸ ran for minutes, writing nothing)."""
    kind = "must be a whole number" if n == 2.5 else r"Allowed range is \[1, 100000\]"
    with pytest.raises(ValueError, match=rf"'n_observers' parameter.*{kind}.*{n}"):
        make_schedule(n, SCALES)


# ----------------------------------------------------------------------------------------------
# The command


def test_schedule_command_writes_and_prints(tmp_path, capsys):
    out = tmp_path / "schedule.csv"
    assert main(["schedule", "--observers", "6", "--scales", "happy:sad,nervous:relaxed",
                 "--out", str(out), "--seed", "5", "--counterbalance-labels"]) == 0
    printed = capsys.readouterr().out
    assert "6 observer(s) × 3 sessions, schedule seed 5" in printed
    assert "happy:sad: 3 observer(s) (01, 03, 05); first pole on the left for 2" in printed
    assert "session 1: 0°×1, 30°×1, 90°×1" in printed
    rows = read_schedule(out)
    assert rows == make_schedule(6, SCALES, VIEWS, seed=5, counterbalance_labels=True)


def test_schedule_command_notes_unbalanced_scales(tmp_path, capsys, caplog):
    out = tmp_path / "schedule.csv"
    with caplog.at_level("INFO", logger="experiment.schedule"):
        assert main(["schedule", "--observers", "5", "--scales", "happy:sad,nervous:relaxed",
                     "--out", str(out), "--seed", "1"]) == 0
    printed = capsys.readouterr().out.splitlines()
    notes = [
        "note: happy:sad has 3 observer(s): every viewpoint is equally often in every session "
        "position, but its 6 viewpoint orders cannot all be used equally often (that needs a "
        "multiple of 6). 6 observers per scale (or a multiple) would balance it: with 2 scales, "
        "--observers 12, 24, …",
        "note: nervous:relaxed has 2 observer(s): 2 is not a multiple of 3, so its viewpoints "
        "cannot be equally often in every session position, and its 6 viewpoint orders cannot "
        "all be used equally often (that needs a multiple of 6). 6 observers per scale (or a "
        "multiple) would balance it: with 2 scales, --observers 12, 24, …"]
    assert printed[-2:] == notes
    assert [r.getMessage() for r in caplog.records if r.name == "experiment.schedule"] == notes
    assert read_schedule(out) == make_schedule(5, SCALES, VIEWS, seed=1)
    out.unlink()
    assert main(["schedule", "--observers", "12", "--scales", "happy:sad,nervous:relaxed",
                 "--out", str(out), "--seed", "1"]) == 0
    assert "note:" not in capsys.readouterr().out


def test_schedule_command_same_seed_same_bytes(tmp_path):
    for name in ("a.csv", "b.csv"):
        main(["schedule", "--observers", "4", "--scales", "happy:sad", "--out",
              str(tmp_path / name), "--seed", "9"])
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_schedule_command_uses_viewpoints_of_settings(tmp_path):
    settings = tmp_path / "s.toml"
    settings.write_text("[design]\nviewpoints_deg = [0, 45]\n")
    out = tmp_path / "s.csv"
    main(["schedule", "--observers", "2", "--scales", "happy:sad", "--out", str(out),
          "--settings", str(settings), "--seed", "1"])
    rows = read_schedule(out)
    assert {r.viewpoint_deg for r in rows} == {0, 45} and max(r.session for r in rows) == 2


@pytest.mark.parametrize("value, message", [
    ("0", "argument --observers: expected a whole number from 1 to 100000, got 0"),
    ("-2", "argument --observers: expected a whole number from 1 to 100000, got -2"),
    ("100000000", "argument --observers: expected a whole number from 1 to 100000, got 100000000"),
    ("two", "argument --observers: expected a whole number, got 'two'"),
])
def test_schedule_command_refuses_bad_observer_counts(tmp_path, capsys, value, message):
    out = tmp_path / "s.csv"
    with pytest.raises(SystemExit) as exit_info:
        main(["schedule", "--observers", value, "--scales", "happy:sad", "--out", str(out)])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("scales, message", [
    ("", "give one or more scales separated by commas"),
    (",", "give one or more scales separated by commas"),
    ("happy-sad", "two lowercase words joined by a colon"),
    ("happy:sad,happy:sad", "is listed twice"),
])
def test_schedule_command_refuses_bad_scales(tmp_path, capsys, scales, message):
    out = tmp_path / "s.csv"
    assert main(["schedule", "--observers", "3", "--scales", scales, "--out", str(out)]) == 1
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_schedule_command_refuses_existing_file(tmp_path, capsys):
    out = tmp_path / "s.csv"
    out.write_text("precious")
    assert main(["schedule", "--observers", "2", "--scales", "happy:sad", "--out", str(out)]) == 1
    assert "already exists; a schedule is never overwritten" in capsys.readouterr().err
    assert out.read_text() == "precious"


@pytest.mark.parametrize("where, message", [
    ("missing/s.csv", "--out {out}: the folder {tmp}/missing does not exist; make it first "
                      "(mkdir -p {tmp}/missing)."),
    ("a_file/s.csv", "--out {out}: {tmp}/a_file is a file, not a folder."),
    ("a_file/sub/s.csv", "--out {out}: {tmp}/a_file is a file, not a folder."),
    ("folder", "--out {out} is a folder; give the name of a new file in it."),
])
def test_schedule_command_checks_the_out_folder(tmp_path, capsys, where, message):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "folder").mkdir()
    out = tmp_path / where
    assert main(["schedule", "--observers", "2", "--scales", "happy:sad", "--out", str(out)]) == 1
    assert capsys.readouterr().err == f"error: {message.format(out=out, tmp=tmp_path)}\n"
    assert (tmp_path / "a_file").read_text() == "x" and not any((tmp_path / "folder").iterdir())


def test_schedule_command_reports_a_failed_write(tmp_path, capsys, monkeypatch):
    out = tmp_path / "s.csv"

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(out))
    monkeypatch.setattr("experiment.cli.write_schedule", refuse)
    assert main(["schedule", "--observers", "2", "--scales", "happy:sad", "--out", str(out)]) == 1
    assert capsys.readouterr().err == (f"error: {out}: cannot write the schedule (Permission "
                                       "denied).\n")


def test_schedule_command_interrupted(tmp_path, capsys, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr("experiment.cli.make_schedule", interrupt)
    out = tmp_path / "s.csv"
    assert main(["schedule", "--observers", "2", "--scales", "happy:sad", "--out", str(out)]) == 130
    assert capsys.readouterr().err == "interrupted.\n" and not out.exists()


# ----------------------------------------------------------------------------------------------
# Reading a schedule someone edited


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("observer,scale", "obs,scale"), "line 1: the header must be"),
    (lambda t: t.replace("\n01,", "\n0/1,", 1), "line 2, column 'observer': Invalid observer id"),
    (lambda t: t.replace("happy:sad,happy,sad", "happy:sad,happy,glad", 1),
     "line 2, column 'left_label': labels 'happy' and 'glad' are not the poles"),
    (lambda t: t.replace(",1,0,", ",1,zero,", 1),
     "column 'viewpoint_deg': 'zero' is not a whole number"),
    (lambda t: t.replace(",1,0,", ",1,400,", 1), "400 is outside the allowed range [0, 359]"),
    (lambda t: t.replace("happy,sad,2,", "happy,sad,3,", 1),
     "observer '01' has sessions [1, 3, 3]; they must be 1 … 3 in order"),
    (lambda t: t.replace("happy:sad,happy,sad,2,30", "happy:sad,happy,sad,2,0", 1),
     "observer '01' has the viewpoints [0, 0, 90]; each must appear once"),
    (lambda t: t.replace("happy:sad,happy,sad,2,", "happy:sad,sad,happy,2,", 1),
     "line 3, column 'scale': observer '01' has scale 'happy:sad' with 'sad' on the left here"),
    (lambda t: t.split("\n")[0] + "\n", "line 2: lists no sessions"),
    (lambda t: t.replace(",1,0,", ",1,0,1,", 1), "line 2: has 8 cells, the header has 7"),
])
def test_read_schedule_refuses_bad_files(tmp_path, edit, message):
    text = ("observer,scale,left_label,right_label,session,viewpoint_deg,seed\n"
            "01,happy:sad,happy,sad,1,0,11\n"
            "01,happy:sad,happy,sad,2,30,12\n"
            "01,happy:sad,happy,sad,3,90,13\n")
    path = tmp_path / "s.csv"
    path.write_text(edit(text))
    with pytest.raises(ScheduleError, match=re.escape(message)):
        read_schedule(path)


def test_read_schedule_refuses_shared_seeds_and_missing_file(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("observer,scale,left_label,right_label,session,viewpoint_deg,seed\n"
                    "01,happy:sad,happy,sad,1,0,11\n02,happy:sad,happy,sad,1,0,11\n")
    with pytest.raises(ScheduleError, match="line 3, column 'seed': seed 11 is used by two"):
        read_schedule(path)
    with pytest.raises(ScheduleError, match="file not found; make one with"):
        read_schedule(tmp_path / "none.csv")
    with pytest.raises(ScheduleError, match=re.escape(f"{tmp_path}: cannot be read (Is a "
                                                      "directory)")):
        read_schedule(tmp_path)


def test_large_studies_list_a_few_observer_ids():
    from experiment.schedule import id_list

    assert id_list(["01", "02", "03"]) == "01, 02, 03"
    ids = [f"{k:03d}" for k in range(1, 301)]
    assert id_list(ids) == "001, 002, 003, 004, 005, 006, …, 299, 300; 300 in all"
    rows = make_schedule(300, parse_scales("happy:sad"), (0, 30, 90), seed=1)
    assert balance_table(rows)[0].startswith(
        "happy:sad: 300 observer(s) (001, 002, 003, 004, 005, 006, …, 299, 300; 300 in all); ")
