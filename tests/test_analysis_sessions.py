"""What the analysis takes from the session sidecars, torn last lines, files without trials, and
the gaps of an unbalanced design (with and without a schedule)."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from analysis.cli import main
from analysis.pipeline import run_analysis
from analysis.ratings import RatingsError, read_ratings, read_session
from analysis.testing import simulate_study, write_session
from experiment.formats import REQUIRED_COLUMNS as SESSION_COLUMNS
from experiment.formats import trajectories_sha256
from stimuli.testing import example_walker_set
from stimuli.walkerset import read_walker_set, write_walker_set

IDS = ["w001", "w002", "w003", "w004"]
ORDER = ["w003", "w001", "w004", "w002"]


def _session(folder, observer="A", session=1, view=0, scale="happy:sad", ids=ORDER,
             ratings=(1, 2, 3, 4), **options):
    return write_session(folder, observer=observer, scale=scale, session=session,
                         viewpoint_deg=view, walker_ids=list(ids), ratings=list(ratings),
                         simulated=False, **options)


def _edit_sidecar(path, change):
    sidecar = path.with_suffix(".json")
    document = json.loads(sidecar.read_text())
    change(document)
    sidecar.write_text(json.dumps(document))
    return sidecar


# ----------------------------------------------------------------------------------------------
# n_buttons

def test_buttons_come_from_the_sidecars_so_label_sides_cancel(tmp_path, small_set):
    """Four buttons, label sides alternated, every observer giving each walker the same oriented
    score: read with the sidecars' n_buttons, the observers agree exactly."""
    simulate_study(tmp_path, small_set.ids, {"happy:sad": np.linspace(-1.2, 1.2, 8)},
                   observers_per_scale=4, n_buttons=4, noise=0.0, observer_bias_sd=0.0,
                   simulated=False)
    data = read_ratings(tmp_path, small_set.ids)
    assert (data.n_buttons, data.n_buttons_source) == (4, "sidecars")
    assert data.trials["score"].between(1, 4).all()
    spread = data.trials.groupby("walker_id")["score"].std()
    assert spread.max() == 0.0
    with pytest.raises(RatingsError, match=r"_beh.json: records n_buttons = 4, but --buttons 6 was "
                                           r"given; leave --buttons out \(the sidecars give it\) or "
                                           r"pass --buttons 4$"):
        read_ratings(tmp_path, small_set.ids, n_buttons=6)
    assert read_ratings(tmp_path, small_set.ids, n_buttons=4).n_buttons == 4


def test_predictions_of_a_rated_scale_are_clipped_to_its_buttons(tmp_path, small_set,
                                                                  small_set_dir):
    """The axis of a scale rated on four buttons records [1, 4], the range its predictions of new
    walkers are clipped to."""
    simulate_study(tmp_path / "ratings", small_set.ids, {"happy:sad": np.linspace(-1.2, 1.2, 8)},
                   observers_per_scale=2, n_buttons=4, simulated=False)
    analysis = run_analysis(tmp_path / "ratings", small_set_dir, n_components=3,
                            n_permutations=0, progress=False)
    happy = next(r.axis for r in analysis.axes if r.axis.name == "happy")
    assert happy.prediction.value_range == (1.0, 4.0)
    assert "(1 to 4, high = happy)" in happy.target


def test_sidecars_that_disagree_on_buttons(tmp_path):
    first = _session(tmp_path, n_buttons=6)
    second = _session(tmp_path, session=2, view=30, n_buttons=7)
    with pytest.raises(RatingsError) as info:
        read_ratings(tmp_path, IDS)
    assert str(info.value) == (f"{second.with_suffix('.json')}: records n_buttons = 7, but "
                               f"{first.with_suffix('.json')} records 6; sessions rated on "
                               "different scales cannot be analysed together")


def test_buttons_option_is_the_fallback_without_sidecars(tmp_path):
    _session(tmp_path, sidecar=False, ratings=(1, 2, 3, 7))
    with pytest.raises(RatingsError, match="7 is outside the allowed range \\[1, 6\\]"):
        read_ratings(tmp_path, IDS)
    data = read_ratings(tmp_path, IDS, n_buttons=7)
    assert (data.n_buttons, data.n_buttons_source) == (7, "--buttons")


# ----------------------------------------------------------------------------------------------
# The walker set

def test_sidecar_of_another_walker_set_is_refused(tmp_path, small_set, small_set_dir):
    """Same ids, other walkers (as make-default --seed 7 would give): refused, naming both."""
    other = tmp_path / "other_set"
    write_walker_set(example_walker_set(8, seed=4), other, compress=True)
    ratings = tmp_path / "ratings"
    path = write_session(ratings, observer="A", scale="happy:sad", session=1, viewpoint_deg=0,
                         walker_ids=small_set.ids, ratings=[3.0] * 8, simulated=False,
                         walker_set_dir=small_set_dir)
    recorded = trajectories_sha256(read_walker_set(small_set_dir))
    given = trajectories_sha256(read_walker_set(other))
    assert recorded != given
    with pytest.raises(RatingsError) as info:
        read_ratings(ratings, small_set.ids, walker_set_dir=other)
    assert str(info.value) == (
        f"{path.with_suffix('.json')}: the session was run with the walker set "
        f"{small_set_dir.resolve()} (trajectories sha256 {recorded[:12]}…), but --walkers {other} "
        f"has trajectories sha256 {given[:12]}…: walkers that move differently (or other or "
        "reordered walkers), even if the ids are the same; analyse against the walker set that "
        "was rated (only its attributes may have changed)")
    assert read_ratings(ratings, small_set.ids, walker_set_dir=small_set_dir).sessions[
        "complete"].all()


def test_an_older_sidecar_is_compared_by_walkers_csv(tmp_path, small_set, small_set_dir):
    """A sidecar without the trajectories checksum (written before it existed) pins walkers.csv."""
    ratings = tmp_path / "ratings"
    path = write_session(ratings, observer="A", scale="happy:sad", session=1, viewpoint_deg=0,
                         walker_ids=small_set.ids, ratings=[3.0] * 8, simulated=False,
                         walker_set_dir=small_set_dir)
    _edit_sidecar(path, lambda d: d["walker_set"].pop("trajectories_sha256"))
    assert read_ratings(ratings, small_set.ids, walker_set_dir=small_set_dir).sessions[
        "complete"].all()
    edited = tmp_path / "edited"
    shutil.copytree(small_set_dir, edited)
    table = (edited / "walkers.csv").read_text().splitlines()
    table[1] = table[1] + "x"  # the last attribute cell of the first walker
    (edited / "walkers.csv").write_text("\n".join(table) + "\n")
    with pytest.raises(RatingsError, match=r"\(walkers.csv sha256 [0-9a-f]{12}…\), but --walkers "
                                           r".*older than the trajectories checksum"):
        read_ratings(ratings, small_set.ids, walker_set_dir=edited)


def test_cli_refuses_the_wrong_walker_set(tmp_path, small_set, small_set_dir, capsys):
    other = tmp_path / "other_set"
    write_walker_set(example_walker_set(8, seed=4), other, compress=True)
    simulate_study(tmp_path / "ratings", small_set.ids, {"happy:sad": np.zeros(8)},
                   observers_per_scale=2, simulated=False, walker_set_dir=small_set_dir)
    assert main(["run", "--ratings", str(tmp_path / "ratings"), "--walkers", str(other), "--out",
                 str(tmp_path / "out"), "--components", "3", "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "the session was run with the walker set" in err and f"--walkers {other}" in err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------
# Planned trials and the sidecar's other facts

def test_planned_trials_decide_completeness(tmp_path):
    """A session planned with 3 of the 4 walkers is complete with 3 trials; without a sidecar 3 of
    4 walkers is incomplete."""
    _session(tmp_path, ids=ORDER[:3], ratings=(1, 2, 3))
    _session(tmp_path, observer="B", ids=ORDER[:3], ratings=(1, 2, 3), sidecar=False)
    _session(tmp_path, observer="C", ids=ORDER[:2], ratings=(1, 2), planned=ORDER)
    sessions = read_ratings(tmp_path, IDS).sessions.set_index("observer")
    assert sessions.loc["A", ["n_trials", "n_planned", "complete"]].tolist() == [3, 3, True]
    assert sessions.loc["B", ["n_planned", "complete", "sidecar"]].tolist() == [4, False, "missing"]
    assert sessions.loc["B", "exclusion"] == "incomplete session: 3 of 4 trials"
    assert sessions.loc["C", "exclusion"] == "incomplete session: 2 of 4 trials"


def test_written_rows_must_begin_the_plan(tmp_path):
    with pytest.raises(ValueError, match="walker_ids must be the beginning of the planned order"):
        _session(tmp_path, ids=ORDER[1:3], ratings=(1, 2), planned=ORDER)


def test_missing_and_unreadable_sidecars_are_reported_not_fatal(tmp_path, small_set,
                                                                small_set_dir, capsys):
    paths = simulate_study(tmp_path / "ratings", small_set.ids, {"happy:sad": np.zeros(8)},
                           observers_per_scale=2, simulated=False, walker_set_dir=small_set_dir)
    paths[0].with_suffix(".json").unlink()
    paths[1].with_suffix(".json").write_text("{truncated")
    paths[2].with_suffix(".json").write_text('{"format": "bids-other"}')
    data = read_ratings(tmp_path / "ratings", small_set.ids)
    notes = data.sessions.set_index("file")["sidecar"]
    folder = tmp_path / "ratings"
    assert notes[str(paths[0].relative_to(folder))] == "missing"
    assert notes[str(paths[1].relative_to(folder))].startswith("unreadable: not valid JSON (")
    assert notes[str(paths[2].relative_to(folder))] == ("unreadable: format 'bids-other', not "
                                                        "'eigenwalkers-session'")
    assert len(data.without_sidecar) == 3 and data.sessions["complete"].all()

    out = tmp_path / "out"
    assert main(["run", "--ratings", str(folder), "--walkers", str(small_set_dir), "--out",
                 str(out), "--components", "3", "--permutations", "0", "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert (f"no sidecar: {paths[0].relative_to(folder)}: missing; analysed from the CSV alone "
            "(buttons, walker set and planned trials not checked)") in printed
    assert f"no sidecar: {paths[1].relative_to(folder)}: unreadable: not valid JSON" in printed
    report = (out / "report.html").read_text()
    assert "Session files without a readable sidecar, analysed from the CSV alone" in report
    assert f"<code>{paths[0].relative_to(folder)}</code> (missing)" in report
    sessions = (out / "sessions.csv").read_text()
    assert ",missing," in sessions and "True" not in sessions and "False" not in sessions
    assert ",true,false,ok," in sessions  # complete, simulated, sidecar


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(n_buttons="six"), r"'n_buttons' is 'six'; expected a whole number ≥ 2$"),
    (lambda d: d.update(n_buttons=1), r"'n_buttons' is 1; expected a whole number ≥ 2$"),
    (lambda d: d.update(n_trials_planned=-1), r"'n_trials_planned' is -1; expected a whole"),
    (lambda d: d.update(walker_ids="w001"), r"'walker_ids' must be a list of walker ids"),
    (lambda d: d.update(n_trials_planned=5), r"'walker_ids' lists 4 walkers but "
                                             r"'n_trials_planned' is 5$"),
    (lambda d: d["schedule_row"].update(scale="Happy"), r"in 'schedule_row', 'scale': Invalid "
                                                       r"scale 'Happy'"),
    (lambda d: d["schedule_row"].update(observer="B"), r"its schedule row gives observer 'B', "
                                                       r"but the session file holds 'A'; the "
                                                       r"sidecar belongs to another session$"),
    (lambda d: d["schedule_row"].update(viewpoint_deg=90), r"its schedule row gives "
                                                           r"viewpoint_deg 90, but"),
    (lambda d: d["schedule_row"].update(scale="happy:glad", right_label="glad"),
     r"its schedule row gives scale "
                                                             r"'happy:glad', but the session "
                                                             r"file holds 'happy:sad'"),
])
def test_bad_sidecar_values_are_refused(tmp_path, change, message):
    sidecar = _edit_sidecar(_session(tmp_path), change)
    with pytest.raises(RatingsError, match=message) as info:
        read_ratings(tmp_path, IDS)
    assert str(info.value).startswith(f"{sidecar}: ")


def test_rows_must_follow_the_sidecars_plan(tmp_path):
    path = _session(tmp_path)
    _edit_sidecar(path, lambda d: d.update(walker_ids=["w003", "w002", "w004", "w001"]))
    with pytest.raises(RatingsError) as info:
        read_ratings(tmp_path, IDS)
    assert str(info.value) == (f"{path}, line 3, column 'walker_id': 'w001' is trial 2, but the "
                               f"sidecar {path.with_suffix('.json').name} plans 'w002'; the file "
                               "and its sidecar do not belong together")
    _edit_sidecar(path, lambda d: d.update(walker_ids=ORDER[:3], n_trials_planned=3))
    with pytest.raises(RatingsError, match=r"_beh.csv: holds 4 trials, but its sidecar .*_beh.json "
                                           r"plans 3$"):
        read_ratings(tmp_path, IDS)


# ----------------------------------------------------------------------------------------------
# Torn last lines

def _append(path, text):
    with open(path, "a", encoding="utf-8", newline="") as handle:
        handle.write(text)


def test_torn_last_line_is_left_out_and_reported(tmp_path):
    path = _session(tmp_path, ids=ORDER[:3], ratings=(1, 2, 3), planned=ORDER)
    _append(path, "A,happy:sad,1,0,4,w0")  # a crash while trial 4 was written
    frame = read_session(path, IDS)
    assert len(frame) == 3 and frame.attrs["torn"].line == 5
    assert frame.attrs["torn"].describe() == ("line 5 is torn (no line end, 6 of 21 cells: the "
                                              "run stopped while writing it) and is left out")
    data = read_ratings(tmp_path, IDS)
    row = data.sessions.iloc[0]
    assert row["torn_line"] == 5 and not row["complete"]
    assert row["exclusion"] == "incomplete session: 3 of 4 trials; line 5 torn (left out)"
    assert len(data.torn) == 1 and len(data.trials) == 3


def test_torn_line_with_all_cells_but_a_bad_one(tmp_path):
    """Without a sidecar (a file not written by the experiment) an unterminated last line is torn
    when it does not pass the checks."""
    path = _session(tmp_path, ids=ORDER[:3], ratings=(1, 2, 3), planned=ORDER, sidecar=False)
    with open(path, newline="") as handle:
        cells = list(csv.reader(handle))[-1]
    cells[SESSION_COLUMNS.index("trial")] = "4"
    cells[SESSION_COLUMNS.index("walker_id")] = "w002"
    cells[SESSION_COLUMNS.index("started_at")] = "2026-03-02T10:0"  # cut short here
    cells[SESSION_COLUMNS.index("software_version")] = ""
    _append(path, ",".join(cells))
    frame = read_session(path, IDS)
    assert len(frame) == 3
    assert frame.attrs["torn"].problem == ("started_at: '2026-03-02T10:0' differs from "
                                           "'2026-03-02T10:00:00+01:00' on line 2; a session has "
                                           "one started_at")


def test_unterminated_but_valid_last_line_is_an_ordinary_row(tmp_path):
    """A file without a sidecar may come from an editor that drops the final line end."""
    path = _session(tmp_path, sidecar=False)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    frame = read_session(path, IDS)
    assert len(frame) == 4 and frame.attrs["torn"] is None
    assert read_ratings(tmp_path, IDS, n_buttons=6).sessions["complete"].all()


def test_unterminated_last_line_of_the_experiment_is_torn_even_if_it_parses(tmp_path):
    """The experiment ends every row with its line end in the same write: a row without one was
    cut short, perhaps inside its last cell, so it is left out even when it looks complete."""
    path = _session(tmp_path)
    path.write_bytes(path.read_bytes().rstrip(b"\n")[:-1])  # last cell cut by one character
    frame = read_session(path, IDS)
    assert len(frame) == 3 and frame.attrs["torn"].line == 5
    assert frame.attrs["torn"].problem == "21 of 21 cells"
    assert not read_ratings(tmp_path, IDS).sessions["complete"].any()


def test_other_malformed_lines_stay_errors(tmp_path):
    path = _session(tmp_path, ids=ORDER[:3], ratings=(1, 2, 3), planned=ORDER)
    _append(path, "A,happy:sad,1\n")  # terminated: not torn
    with pytest.raises(RatingsError, match=r"line 5: has 3 cells, the header has 21$"):
        read_ratings(tmp_path, IDS)


def test_cli_reports_the_torn_line(tmp_path, small_set, small_set_dir, capsys):
    paths = simulate_study(tmp_path / "ratings", small_set.ids, {"happy:sad": np.zeros(8)},
                           observers_per_scale=2, simulated=False)
    _append(paths[0], "s01,happy:sad,1,0,9,w0")
    out = tmp_path / "out"
    assert main(["run", "--ratings", str(tmp_path / "ratings"), "--walkers", str(small_set_dir),
                 "--out", str(out), "--components", "3", "--permutations", "0",
                 "--no-figures"]) == 0
    name = paths[0].relative_to(tmp_path / "ratings")
    printed = capsys.readouterr().out
    assert (f"torn line: {name}, line 10: incomplete (a crash while it was written), left "
            "out") in printed
    report = (out / "report.html").read_text()
    assert f"left out: 1: <code>{name}</code> line 10." in report
    assert "8 of 8" in report  # the session itself is complete


# ----------------------------------------------------------------------------------------------
# Files without trials

def test_file_without_trials_gets_its_scale_from_the_sidecar(tmp_path):
    _session(tmp_path, scale="nervous:relaxed")
    empty = _session(tmp_path, session=2, view=30, ids=[], ratings=[], planned=ORDER)
    data = read_ratings(tmp_path, IDS)
    row = data.sessions[data.sessions["file"].str.contains(empty.name)].iloc[0]
    assert row["scale"] == "happy:sad" and row["n_trials"] == 0 and row["n_planned"] == 4


def test_file_without_trials_or_sidecar_takes_the_scale_of_its_task(tmp_path):
    _session(tmp_path)
    empty = _session(tmp_path, observer="B", view=30, ids=[], ratings=[], sidecar=False)
    row = read_ratings(tmp_path, IDS).sessions.set_index("observer").loc["B"]
    assert row["scale"] == "happy:sad" and row["sidecar"] == "missing"
    # ... so a second file of A from 0° is caught although it holds no trials.
    duplicate = _session(tmp_path, session=2, ids=[], ratings=[], sidecar=False)
    with pytest.raises(RatingsError) as info:
        read_ratings(tmp_path, IDS)
    assert str(info.value).startswith(f"{duplicate}: observer 'A' has happy:sad from 0° twice")
    assert empty.exists()


def test_file_without_trials_of_an_unknown_scale_is_refused(tmp_path):
    _session(tmp_path)
    empty = _session(tmp_path, observer="B", scale="calm:angry", ids=[], ratings=[], sidecar=False)
    with pytest.raises(RatingsError) as info:
        read_ratings(tmp_path, IDS)
    assert str(info.value) == (
        f"{empty}: holds no trials and no sidecar gives its scale, and no other session file has "
        "the task label 'calmangry', so its scale ('first:second') cannot be known; put its sidecar "
        f"{empty.with_suffix('.json').name} back next to it, or move the file out of the folder")


def test_sidecar_scale_must_match_the_task_label(tmp_path):
    _session(tmp_path)
    empty = _session(tmp_path, session=2, view=30, ids=[], ratings=[])
    sidecar = _edit_sidecar(empty, lambda d: d["schedule_row"].update(
        scale="nervous:relaxed", left_label="nervous", right_label="relaxed"))
    with pytest.raises(RatingsError) as info:
        read_ratings(tmp_path, IDS)
    assert str(info.value) == (f"{sidecar}: its schedule row gives the scale 'nervous:relaxed', "
                               "but the file name has the task label 'happysad'")


# ----------------------------------------------------------------------------------------------
# An unbalanced design

def _three_views(folder, observers, scale="happy:sad"):
    for i, observer in enumerate(observers):
        for session, view in enumerate((0, 30, 90)[i % 3:] + (0, 30, 90)[:i % 3], start=1):
            _session(folder, observer=observer, session=session, view=view, scale=scale,
                     seed=10 * i + session, left_first=i % 2 == 0)


def test_session_that_never_started_is_warned_about(tmp_path):
    _three_views(tmp_path, ["A", "B"])
    next(tmp_path.rglob("sub-B_ses-3_*_beh.csv")).unlink()  # B's session 3 (0°) never started
    data = read_ratings(tmp_path, IDS)
    assert data.warnings == ["happy:sad: observer B has no complete session from 0° (no session "
                             "file)"]


def test_incomplete_session_is_a_gap_too(tmp_path):
    _three_views(tmp_path, ["A", "B"])
    _session(tmp_path, observer="C", ids=ORDER[:2], ratings=(1, 2), planned=ORDER)
    assert read_ratings(tmp_path, IDS).warnings == [
        "happy:sad: observer C has no complete session from 0° (its session 1 is incomplete, 2 of "
        "4 trials)",
        "happy:sad: observer C has no complete session from 30° (no session file)",
        "happy:sad: observer C has no complete session from 90° (no session file)"]


def test_balanced_design_has_no_warnings(tmp_path):
    _three_views(tmp_path, ["A", "B", "C"])
    assert read_ratings(tmp_path, IDS).warnings == []


def _schedule(path, rows):
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(["observer", "scale", "left_label", "right_label", "session",
                         "viewpoint_deg", "seed"])
        writer.writerows(rows)
    return path


def _planned(observer, first_view_index, seed, left_first=True):
    views = (0, 30, 90)[first_view_index:] + (0, 30, 90)[:first_view_index]
    labels = ("happy", "sad") if left_first else ("sad", "happy")
    return [[observer, "happy:sad", *labels, s, v, seed + s] for s, v in enumerate(views, 1)]


def test_schedule_lists_planned_sessions_without_a_file(tmp_path, small_set, small_set_dir,
                                                        capsys):
    ratings = tmp_path / "ratings"
    simulate_study(ratings, small_set.ids, {"happy:sad": np.linspace(-1, 1, 8)},
                   observers_per_scale=2, simulated=False)
    rows = _planned("s01", 0, 0) + _planned("s02", 1, 10, False) + _planned("s03", 2, 20)
    schedule = _schedule(tmp_path / "schedule.csv", rows)
    out = tmp_path / "out"
    assert main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
                 str(out), "--components", "3", "--permutations", "0", "--no-figures",
                 "--schedule", str(schedule)]) == 0
    printed = capsys.readouterr().out
    for session, view in ((1, 90), (2, 0), (3, 30)):
        line = (f"happy:sad: observer s03 session {session} ({view}°) is planned in the schedule "
                "but has no file")
        assert f"  {line}\n" in printed
        assert line in (out / "report.html").read_text()
    assert "observer s03 has no complete session" not in printed  # not listed twice


def test_schedule_that_does_not_plan_a_file_is_refused(tmp_path, small_set, small_set_dir, capsys):
    ratings = tmp_path / "ratings"
    simulate_study(ratings, small_set.ids, {"happy:sad": np.zeros(8)}, observers_per_scale=2,
                   simulated=False)
    schedule = _schedule(tmp_path / "schedule.csv", _planned("s01", 0, 0))
    assert main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
                 str(tmp_path / "out"), "--components", "3", "--schedule", str(schedule)]) == 1
    assert (f"_beh.csv: observer 's02' session 1 is not in the schedule {schedule}; is it the "
            "study's schedule?") in capsys.readouterr().err
    schedule = _schedule(tmp_path / "other.csv", _planned("s01", 1, 0) + _planned("s02", 1, 10))
    assert main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
                 str(tmp_path / "out"), "--components", "3", "--schedule", str(schedule)]) == 1
    assert (f"the schedule {schedule} plans observer 's01' session 1 with viewpoint_deg 30, but "
            "this file has 0") in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("observer,scale\n")
    assert main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
                 str(tmp_path / "out"), "--schedule", str(bad)]) == 1
    assert (f"error: {bad}, line 1: the header must be observer, scale, left_label, right_label, "
            "session, viewpoint_deg, seed") in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("rows, message", [
    ([], r"line 2: lists no sessions"),
    ([["01", "happy:sad", "happy", "sad", "one", 0, 1]], r"line 2, column 'session': 'one' is not a "
                                                         r"whole number"),
    ([["01", "happy:sad", "happy", "sad", 1, "x", 1]], r"line 2, column 'viewpoint_deg'"),
    ([["", "happy:sad", "happy", "sad", 1, 0, 1]], r"line 2, column 'observer': Invalid observer "
                                                   r"id ''"),
    ([["01", "happy", "happy", "sad", 1, 0, 1]], r"line 2, column 'scale': Invalid scale 'happy'"),
    ([["01", "happy:sad", "happy", "sad", 1, 0, "x"]], r"line 2, column 'seed': 'x' is not a "
                                                       r"whole number"),
])
def test_schedule_reader_errors(tmp_path, rows, message):
    """The analysis reads a schedule with the runner's reader: what the runner would refuse
    (e.g. a seed that is not a number) is refused, naming line and column."""
    from analysis.design import read_schedule_rows
    from experiment.formats import ScheduleError

    with pytest.raises(ScheduleError, match=message):
        read_schedule_rows(_schedule(tmp_path / "schedule.csv", rows))


def test_schedule_reader_reads_the_experiments_schedule(tmp_path):
    from analysis.design import read_schedule_rows
    from experiment.formats import parse_scales, write_schedule
    from experiment.schedule import make_schedule

    path = write_schedule(make_schedule(4, parse_scales("happy:sad,nervous:relaxed"), (0, 30, 90),
                                        seed=3), tmp_path / "schedule.csv")
    rows = read_schedule_rows(path)
    assert len(rows) == 12 and {r["scale"] for r in rows} == {"happy:sad", "nervous:relaxed"}
    assert {r["viewpoint_deg"] for r in rows} == {0, 30, 90}


def test_design_warnings_order_and_wording_from_an_unsorted_table():
    """Scales, then observers, then viewpoints in sorted order, whatever the table's row order; a
    viewpoint or observer known only from the schedule counts for its scale alone."""
    import pandas as pd

    from analysis.design import design_warnings
    rows = [("B", "nervous:relaxed", 4, 30, 3, 4, False), ("A", "happy:sad", 1, 0, 4, 4, True),
            ("B", "happy:sad", 2, 0, 4, 4, True), ("A", "happy:sad", 3, 30, 4, 4, True),
            ("A", "nervous:relaxed", 5, 30, 4, 4, True)]
    sessions = pd.DataFrame(rows, columns=["observer", "scale", "session", "viewpoint_deg",
                                           "n_trials", "n_planned", "complete"])
    schedule = [{"observer": "C", "scale": "happy:sad", "session": 7, "viewpoint_deg": 90}]
    assert design_warnings(sessions.sample(frac=1, random_state=3), schedule) == [
        "happy:sad: observer C session 7 (90°) is planned in the schedule but has no file",
        "happy:sad: observer A has no complete session from 90° (no session file)",
        "happy:sad: observer B has no complete session from 30° (no session file)",
        "happy:sad: observer B has no complete session from 90° (no session file)",
        "happy:sad: observer C has no complete session from 0° (no session file)",
        "happy:sad: observer C has no complete session from 30° (no session file)",
        "nervous:relaxed: observer B has no complete session from 30° (its session 4 is "
        "incomplete, 3 of 4 trials)"]
    assert design_warnings(sessions[sessions["complete"]].iloc[:0]) == []


def test_files_read_together_keep_their_own_first_bad_cell_and_numbers(tmp_path):
    """Numeric cells are parsed once per distinct text: the same text on many rows of several
    files still gives each row its number, and each file its own first bad line."""
    from analysis.sessionfile import iter_sessions

    def with_cells(path, cells):  # {line: {column: text}}
        rows = list(csv.reader(path.open(newline="")))
        for line, change in cells.items():
            for column, text in change.items():
                rows[line - 1][rows[0].index(column)] = text
        with path.open("w", newline="") as handle:
            csv.writer(handle, lineterminator="\n").writerows(rows)
        return path

    good = _session(tmp_path / "a", observer="A", ratings=(2, 2, 5, 2))
    bad = with_cells(_session(tmp_path / "b", observer="B"),
                     {3: {"rating": "2.5"}, 5: {"rating": "2.5"}, 4: {"rt_s": "x"}})
    other = with_cells(_session(tmp_path / "c", observer="C"), {5: {"rating": "2.5"}})
    frames = iter_sessions([good], IDS)
    assert next(frames)["rating"].tolist() == [2.0, 2.0, 5.0, 2.0]
    for path, line, column, text in ((bad, 3, "rating", "'2.5' is not a whole number"),
                                     (other, 5, "rating", "'2.5' is not a whole number")):
        with pytest.raises(RatingsError, match=f"line {line}, column '{column}': {text}"):
            list(iter_sessions([good, path], IDS))
