"""Running sessions without a window: complete files, resume after SIGKILL, refusals."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from experiment_support import (
    make_schedule_file,
    make_walker_folder,
    partial_session,
    read_rows,
    write_toml,
)

from experiment.cli import main
from experiment.datafile import DataFileError
from experiment.formats import COLUMN_DESCRIPTIONS, SESSION_COLUMNS, read_schedule
from experiment.headless import HeadlessDisplay
from experiment.runner import run_observer
from experiment.settings import load_settings
from stimuli.walkerset import read_walker_set

CONTRACT_COLUMNS = ["observer", "scale", "session", "viewpoint_deg", "trial", "walker_id",
                    "rating", "rt_s", "left_label", "right_label", "stim_onset_s",
                    "stim_duration_s", "n_frames", "n_dropped", "seed", "simulated",
                    "started_at", "software_version"]
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """12 walkers with latent traits and a schedule of 2 observers (labels counterbalanced)."""
    folder = tmp_path_factory.mktemp("study")
    walkers = make_walker_folder(folder / "walkers", 12, seed=4)
    schedule = make_schedule_file(folder / "schedule.csv", 2, seed=7)
    return walkers, schedule


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "experiment", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def _run(study, data_dir, *extra):
    walkers, schedule = study
    return main(["run", "--schedule", str(schedule), "--observer", "01", "--walkers",
                 str(walkers), "--data-dir", str(data_dir), "--simulate", "--no-window", *extra])


def _files(data_dir, observer="01"):
    return sorted((Path(data_dir) / f"sub-{observer}").glob("*_beh.csv"))


def test_no_window_run_writes_complete_valid_files(study, tmp_path, capsys):
    walkers, schedule = study
    assert _run(study, tmp_path) == 0
    out = capsys.readouterr().out
    assert "Session 3 of observer 01 complete: 12 trials" in out
    assert "Session 1 of observer 01: 12 trials (at least 2 min), scale " in out  # 12 × (7 + 3) s
    rows_of_schedule = [r for r in read_schedule(schedule) if r.observer == "01"]
    files = _files(tmp_path)
    assert len(files) == 3
    ids = read_walker_set(walkers).ids
    for row in rows_of_schedule:
        stem = (f"sub-01_ses-{row.session}_task-{row.scale.task_label}_acq-view"
                f"{row.viewpoint_deg}_beh")
        csv_path = tmp_path / "sub-01" / f"{stem}.csv"
        header = csv_path.read_text().splitlines()[0].split(",")
        assert header[:18] == CONTRACT_COLUMNS and header == list(SESSION_COLUMNS)
        rows = read_rows(csv_path)
        sidecar = json.loads((tmp_path / "sub-01" / f"{stem}.json").read_text())
        assert len(rows) == len(ids) == sidecar["n_trials_planned"]
        assert sorted(r["walker_id"] for r in rows) == sorted(ids)
        assert [r["walker_id"] for r in rows] == sidecar["walker_ids"]
        assert [int(r["trial"]) for r in rows] == list(range(1, len(ids) + 1))
        for r in rows:
            assert (r["observer"], r["scale"], r["session"], r["viewpoint_deg"], r["seed"]) == (
                "01", str(row.scale), str(row.session), str(row.viewpoint_deg), str(row.seed))
            assert (r["left_label"], r["right_label"]) == (row.left_label, row.right_label)
            assert 1 <= int(r["rating"]) <= 6 and float(r["rt_s"]) > 0
            assert r["simulated"] == "true" and r["sitting"] == "1"
            assert float(r["stim_duration_s"]) == pytest.approx(7.0)
            assert r["n_frames"] == "420" and r["n_dropped"] == "0"
            assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d[+-]\d\d:\d\d$", r["started_at"])
        onsets = [float(r["stim_onset_s"]) for r in rows]
        assert all(b - a >= 10.0 - 1e-9 for a, b in zip(onsets, onsets[1:]))  # 3 s + 7 s
        assert set(sidecar["columns"]) == set(SESSION_COLUMNS) == set(COLUMN_DESCRIPTIONS)
        assert sidecar["schedule_row"] == row.to_dict()
        assert set(sidecar["software"]) >= {"eigenwalkers", "psychopy", "python"}
        assert sidecar["settings"]["timing"]["stimulus_s"] == 7.0
        assert sidecar["TaskName"] == row.scale.task_label
        assert sidecar["sittings"][0]["display"]["mode"] == "no-window"
        assert sidecar["walker_set"]["n_walkers"] == len(ids)


def test_second_run_says_complete_and_changes_nothing(study, tmp_path, capsys):
    _run(study, tmp_path)
    before = {p: p.read_bytes() for p in (tmp_path / "sub-01").iterdir()}
    capsys.readouterr()
    assert _run(study, tmp_path) == 0
    assert capsys.readouterr().out.count("is already complete (12 trials in") == 3
    assert {p: p.read_bytes() for p in (tmp_path / "sub-01").iterdir()} == before


def test_oriented_scores_recover_the_trait(tmp_path):
    walkers = make_walker_folder(tmp_path / "walkers", 40, seed=9)
    schedule = make_schedule_file(tmp_path / "s.csv", 4, seed=1, scales="happy:sad")
    for observer in ("01", "02", "03", "04"):
        assert main(["run", "--schedule", str(schedule), "--observer", observer, "--walkers",
                     str(walkers), "--data-dir", str(tmp_path / "data"), "--simulate",
                     "--no-window"]) == 0
    import pandas as pd
    data = pd.concat(pd.read_csv(p) for p in (tmp_path / "data").rglob("*_beh.csv"))
    assert set(data["left_label"]) == {"happy", "sad"}  # labels were counterbalanced
    score = (7 - data["rating"]).where(data["left_label"] == "happy", data["rating"])
    mean = score.groupby(data["walker_id"]).mean()
    traits = pd.read_csv(walkers / "latent_traits.csv").set_index("walker_id")["happy"]
    assert mean.corr(traits.loc[mean.index]) > 0.9


def test_only_one_session(study, tmp_path):
    assert _run(study, tmp_path, "--session", "2") == 0
    files = _files(tmp_path)
    assert len(files) == 1 and "_ses-2_" in files[0].name


def test_response_timeout_is_recorded_as_missing(study, tmp_path):
    settings = write_toml(tmp_path / "slow.toml", "[timing]\nresponse_timeout_s = 9\n"
                                                  "[simulated_observer]\nrt_median_s = 8\n"
                                                  "rt_min_s = 0\n")
    assert _run(study, tmp_path / "data", "--settings", str(settings), "--session", "1") == 0
    rows = read_rows(_files(tmp_path / "data")[0])
    missing = [r for r in rows if r["rating"] == ""]
    answered = [r for r in rows if r["rating"] != ""]
    assert missing and answered
    assert all(r["rt_s"] == "" and r["n_clicks"] == "0" for r in missing)
    assert all(float(r["rt_s"]) <= 9.0 for r in answered)


# ----------------------------------------------------------------------------------------------
# Crash and resume

KILLER = textwrap.dedent("""
    import os, signal, sys
    from experiment.formats import read_schedule
    from experiment.headless import HeadlessDisplay
    from experiment.runner import run_observer
    from experiment.settings import load_settings
    from stimuli.walkerset import read_walker_set

    schedule, walkers, data_dir, session, after = sys.argv[1:]
    settings = load_settings()
    walker_set = read_walker_set(walkers)

    def on_trial(plan, trial, outcome):
        if plan.row.session == int(session) and trial.trial == int(after):
            os.kill(os.getpid(), signal.SIGKILL)

    run_observer(read_schedule(schedule), "01", walker_set, walkers, data_dir, settings,
                 lambda: HeadlessDisplay(settings), simulate=True, on_trial=on_trial)
""")


@pytest.mark.parametrize("session, after", [(1, 5), (2, 1), (3, 11)])
def test_killed_session_resumes_with_every_walker_once(study, tmp_path, session, after):
    walkers, schedule = study
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    data = tmp_path / "data"
    killed = subprocess.run([sys.executable, str(script), str(schedule), str(walkers), str(data),
                             str(session), str(after)], cwd=ROOT, capture_output=True, text=True,
                            timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    files = _files(data)
    assert len(files) == session
    partial = files[session - 1]
    before = partial.read_bytes()
    assert before.count(b"\n") == 1 + after  # header + the finished trials, nothing more

    result = run_cli("run", "--schedule", str(schedule), "--observer", "01", "--walkers",
                     str(walkers), "--data-dir", str(data), "--simulate", "--no-window")
    assert result.returncode == 0, result.stderr
    assert (f"Resuming session {session} of observer 01 at trial {after + 1} of 12 ({after} "
            f"trials already in") in result.stdout
    after_bytes = partial.read_bytes()
    assert after_bytes.startswith(before)

    rows = read_rows(partial)
    sidecar = json.loads(partial.with_suffix(".json").read_text())
    assert [r["walker_id"] for r in rows] == sidecar["walker_ids"]
    assert sorted(r["walker_id"] for r in rows) == sorted(read_walker_set(walkers).ids)
    assert [int(r["trial"]) for r in rows] == list(range(1, 13))
    assert [r["sitting"] for r in rows] == ["1"] * after + ["2"] * (12 - after)
    assert len({r["started_at"] for r in rows}) == 1
    assert [s["first_trial"] for s in sidecar["sittings"]] == [1, after + 1]
    assert len(_files(data)) == 3

    # The simulated answers are those of an uninterrupted run (they depend on seed and trial).
    fresh = tmp_path / "fresh"
    _run(study, fresh)
    reference = read_rows(_files(fresh)[session - 1])
    assert [(r["walker_id"], r["rating"], r["rt_s"], r["start_phase_rad"]) for r in rows] == [
        (r["walker_id"], r["rating"], r["rt_s"], r["start_phase_rad"]) for r in reference]


def _partial_session(study, data_dir, n_done=4):
    """Session 1 of observer 01 with ``n_done`` finished trials (stopped like Escape would)."""
    walkers, schedule = study
    return partial_session(walkers, schedule, data_dir, n_done)


def test_rows_that_disagree_with_the_schedule_are_refused(study, tmp_path, capsys):
    walkers, schedule = study
    csv_path = _partial_session(study, tmp_path / "data")
    before = csv_path.read_bytes(), csv_path.with_suffix(".json").read_bytes()
    text = schedule.read_text().splitlines()
    fields = text[1].split(",")
    fields[-1] = str(int(fields[-1]) + 1)  # another seed for observer 01, session 1
    other = tmp_path / "other.csv"
    other.write_text("\n".join([text[0], ",".join(fields), *text[2:]]) + "\n")
    status = main(["run", "--schedule", str(other), "--observer", "01", "--walkers", str(walkers),
                   "--data-dir", str(tmp_path / "data"), "--simulate", "--no-window"])
    err = capsys.readouterr().err
    assert status == 1
    assert re.search(r"_beh\.csv, line 2, column '(walker_id|seed)': .* expects .*; the file "
                     r"belongs to another schedule, seed or walker set\. Nothing was written", err)
    assert (csv_path.read_bytes(), csv_path.with_suffix(".json").read_bytes()) == before


def test_simulated_and_human_rows_do_not_mix(study, tmp_path):
    walkers, schedule = study
    _partial_session(study, tmp_path)
    settings = load_settings()
    with pytest.raises(DataFileError, match="column 'simulated': 'true', but .* expects 'false'; "
                                            "simulated and human answers may not share a file"):
        run_observer(read_schedule(schedule), "01", read_walker_set(walkers), walkers, tmp_path,
                     settings, lambda: HeadlessDisplay(settings), simulate=False, session=1)


def test_torn_last_line_is_refused_and_the_other_sessions_still_run(study, tmp_path, capsys):
    csv_path = _partial_session(study, tmp_path)
    with open(csv_path, "a") as handle:
        handle.write("01,happy:sad,1")
    sidecar = csv_path.with_suffix(".json")
    before = csv_path.read_bytes(), sidecar.read_bytes()
    assert _run(study, tmp_path, "--session", "1") == 1
    err = capsys.readouterr().err
    assert err == (
        f"error: {csv_path}, line 6: the last line is incomplete (the run was interrupted while "
        "writing it), so this session cannot be resumed: rows appended after it would be "
        "misread, and a data file is never rewritten. Leave the file as it is (do not edit it): "
        "the analysis lists its 4 complete trial(s) but leaves the whole session out of the "
        "averages, as an incomplete session. To run the session again from trial 1, move this "
        f"file and {sidecar.name} out of the data folder (keep them with the study's records) "
        "and run it again.\n")
    assert _run(study, tmp_path) == 1  # all sessions: says which others can be run
    assert capsys.readouterr().err.endswith(
        "and run it again. Observer 01's other unfinished sessions can still be "
        "run, one at a time: --session 2, --session 3.\n")
    for k in (2, 3):
        assert _run(study, tmp_path, "--session", str(k)) == 0
    assert _run(study, tmp_path) == 1
    assert capsys.readouterr().err.endswith("Observer 01's other sessions are complete.\n")
    assert (csv_path.read_bytes(), sidecar.read_bytes()) == before
    assert len(_files(tmp_path)) == 3
    # what the message advises: the torn files moved out, the session runs again from trial 1
    kept = tmp_path.with_name(tmp_path.name + "-kept")
    kept.mkdir()
    csv_path.rename(kept / csv_path.name)
    sidecar.rename(kept / sidecar.name)
    assert _run(study, tmp_path, "--session", "1") == 0
    assert "Session 1 of observer 01 complete: 12 trials" in capsys.readouterr().out
    assert ((kept / csv_path.name).read_bytes(), (kept / sidecar.name).read_bytes()) == before


def test_moved_data_file_keeps_its_sidecar(study, tmp_path, capsys):
    csv_path = _partial_session(study, tmp_path / "data")
    sidecar = csv_path.with_suffix(".json")
    description = sidecar.read_bytes()
    aside = tmp_path / "aside.csv"
    csv_path.rename(aside)
    assert _run(study, tmp_path / "data", "--session", "1") == 1
    err = capsys.readouterr().err
    assert err == (
        f"error: {sidecar} exists, but its data file {csv_path} does not (moved or deleted?). "
        "Nothing was written: a sidecar describes its data file and is never replaced. Put "
        f"{csv_path.name} back next to it, or keep the two files together wherever the data file "
        "went. Only if the session's data are lost for good, move the sidecar out of the data "
        "folder too; running the session then starts it again from trial 1.\n")
    assert sidecar.read_bytes() == description and not csv_path.exists()
    aside.rename(csv_path)  # put back: the session resumes
    assert _run(study, tmp_path / "data", "--session", "1") == 0
    assert len(read_rows(csv_path)) == 12


def test_crash_between_header_and_sidecar_loses_nothing(study, tmp_path, monkeypatch):
    walkers, schedule = study
    settings = load_settings()

    def crash(path, sidecar):
        raise RuntimeError("power cut")
    with monkeypatch.context() as patch:
        patch.setattr("experiment.datafile.write_sidecar", crash)
        with pytest.raises(RuntimeError, match="power cut"):
            run_observer(read_schedule(schedule), "01", read_walker_set(walkers), walkers,
                         tmp_path, settings, lambda: HeadlessDisplay(settings), simulate=True,
                         session=1)
    (csv_path,) = _files(tmp_path)
    assert csv_path.read_text() == ",".join(SESSION_COLUMNS) + "\n"  # the whole header, no sidecar
    assert not csv_path.with_suffix(".json").exists()
    assert [p.name for p in csv_path.parent.iterdir()] == [csv_path.name]  # no temporary file
    assert _run(study, tmp_path, "--session", "1") == 0
    sidecar = json.loads(csv_path.with_suffix(".json").read_text())
    assert [s["first_trial"] for s in sidecar["sittings"]] == [1]
    assert [r["sitting"] for r in read_rows(csv_path)] == ["1"] * 12


def test_header_without_hard_links_and_never_over_a_file(tmp_path, monkeypatch):
    from experiment.formats import create_session_csv as _create_with_header

    def no_links(source, target):
        raise PermissionError(1, "Operation not permitted")
    with monkeypatch.context() as patch:
        patch.setattr("stimuli.files.os.link", no_links)
        _create_with_header(tmp_path / "a.csv")
    assert (tmp_path / "a.csv").read_text() == ",".join(SESSION_COLUMNS) + "\n"
    (tmp_path / "b.csv").write_text("precious")
    with pytest.raises(FileExistsError):
        _create_with_header(tmp_path / "b.csv")
    assert (tmp_path / "b.csv").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv"]


def test_ctrl_c_keeps_the_finished_trials(study, tmp_path, capsys, monkeypatch):
    original = HeadlessDisplay.run_trial

    def interrupted(self, plan, trial, clicks):
        if trial.trial == 4:
            raise KeyboardInterrupt
        return original(self, plan, trial, clicks)
    monkeypatch.setattr(HeadlessDisplay, "run_trial", interrupted)
    assert _run(study, tmp_path) == 130
    assert capsys.readouterr().err == ("interrupted: every finished trial is saved; run the same "
                                       "command again to resume.\n")
    (csv_path,) = _files(tmp_path)
    assert len(read_rows(csv_path)) == 3


def test_missing_sidecar_is_refused(study, tmp_path, capsys):
    csv_path = _partial_session(study, tmp_path)
    before = csv_path.read_bytes()
    csv_path.with_suffix(".json").unlink()
    assert _run(study, tmp_path, "--session", "1") == 1
    assert (f"{csv_path} has no sidecar {csv_path.stem}.json; without it the session cannot be "
            "checked and resumed. Put the sidecar back next to it if it was moved; otherwise the "
            "session cannot be resumed, and its trials are analysed as an incomplete session. "
            "Nothing was written.") in capsys.readouterr().err
    assert csv_path.read_bytes() == before and not csv_path.with_suffix(".json").exists()


def test_changed_number_of_buttons_is_refused(study, tmp_path, capsys):
    _partial_session(study, tmp_path)
    settings = write_toml(tmp_path / "five.toml", "[buttons]\nn_buttons = 5\n")
    assert _run(study, tmp_path, "--session", "1", "--settings", str(settings)) == 1
    assert (f"the setting 'buttons.n_buttons' is 5 in this run's settings ({settings}), but the session "
            "was started with 6 (default_settings.toml)") in capsys.readouterr().err


def test_stopped_session_resumes_in_process(study, tmp_path, capsys):
    csv_path = _partial_session(study, tmp_path, n_done=7)
    assert _run(study, tmp_path, "--session", "1") == 0
    assert "at trial 8 of 12 (7 trials already in" in capsys.readouterr().out
    assert len(read_rows(csv_path)) == 12


# ----------------------------------------------------------------------------------------------
# Refusals of the run command

@pytest.mark.parametrize("observer, message", [
    ("../x", "Invalid observer id '../x': a BIDS label has letters and digits only"),
    ("01/../../x", "Invalid observer id '01/../../x'"),
    ("sub-01", "Invalid observer id 'sub-01'"),
    ("", "Invalid observer id ''"),
    ("09", "error: --observer 09: Observer '09' is not in the schedule; its observers are 01, "
           "02 (schedule {schedule})."),
])
def test_bad_observer_ids_are_refused(study, tmp_path, capsys, observer, message):
    walkers, schedule = study
    assert main(["run", "--schedule", str(schedule), "--observer", observer, "--walkers",
                 str(walkers), "--data-dir", str(tmp_path / "data"), "--simulate",
                 "--no-window"]) == 1
    assert message.format(schedule=schedule) in capsys.readouterr().err
    assert not (tmp_path / "data").exists()


def test_no_window_needs_simulate(study, tmp_path, capsys):
    walkers, schedule = study
    assert main(["run", "--schedule", str(schedule), "--observer", "01", "--walkers",
                 str(walkers), "--data-dir", str(tmp_path), "--no-window"]) == 1
    assert "use it together with --simulate" in capsys.readouterr().err


def test_unknown_session_is_refused(study, tmp_path, capsys):
    assert _run(study, tmp_path, "--session", "4") == 1
    assert capsys.readouterr().err == (f"error: --session 4: Observer '01' has sessions 1, 2, 3 in "
                                       f"the schedule, not 4 (schedule {study[1]}).\n")


def test_viewpoints_must_match_the_settings(study, tmp_path, capsys):
    settings = write_toml(tmp_path / "v.toml", "[design]\nviewpoints_deg = [0, 45, 90]\n")
    assert _run(study, tmp_path / "d", "--settings", str(settings)) == 1
    assert "the viewpoint 30°, which is not among the settings' viewpoints [0, 45, 90]" in \
        capsys.readouterr().err


def test_missing_latent_traits_are_refused_before_anything_is_written(tmp_path, capsys):
    walkers = make_walker_folder(tmp_path / "w", 4, seed=1)
    (walkers / "latent_traits.csv").unlink()
    schedule = make_schedule_file(tmp_path / "s.csv", 1)
    assert main(["run", "--schedule", str(schedule), "--observer", "01", "--walkers",
                 str(walkers), "--data-dir", str(tmp_path / "data"), "--simulate",
                 "--no-window"]) == 1
    assert "latent_traits.csv not found" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*_beh.*"))


def test_trait_from_a_walkers_column(tmp_path):
    walkers = make_walker_folder(tmp_path / "w", 6, seed=1)
    (walkers / "latent_traits.csv").unlink()
    schedule = make_schedule_file(tmp_path / "s.csv", 1)
    settings = write_toml(tmp_path / "t.toml", '[simulated_observer]\ntrait = "weight_kg"\n')
    assert main(["run", "--schedule", str(schedule), "--observer", "01", "--walkers",
                 str(walkers), "--data-dir", str(tmp_path / "data"), "--simulate", "--no-window",
                 "--settings", str(settings)]) == 0
    assert len(list((tmp_path / "data").rglob("*_beh.csv"))) == 3


def test_bad_schedule_and_settings_are_reported(study, tmp_path, capsys):
    walkers, _ = study
    bad = tmp_path / "bad.csv"
    bad.write_text("observer,scale\n")
    assert main(["run", "--schedule", str(bad), "--observer", "01", "--walkers", str(walkers),
                 "--data-dir", str(tmp_path), "--simulate", "--no-window"]) == 1
    assert "bad.csv, line 1: the header must be observer, scale" in capsys.readouterr().err
    settings = write_toml(tmp_path / "s.toml", "[timing]\nstimulus_s = -1\n")
    assert _run(study, tmp_path, "--settings", str(settings)) == 1
    assert "'timing.stimulus_s' parameter. Allowed range is (0, 600]" in capsys.readouterr().err


@pytest.mark.parametrize("where, message", [
    ("a_file", "--data-dir {d} is a file, not a folder; give the study's data folder (it is made "
               "if it does not exist)."),
    ("a_file/data", "--data-dir {d} cannot be made: {tmp}/a_file is a file, not a folder."),
])
def test_data_dir_is_checked_before_anything_runs(study, tmp_path, capsys, where, message):
    (tmp_path / "a_file").write_text("x")
    data_dir = tmp_path / where
    assert _run(study, data_dir) == 1
    assert capsys.readouterr().err == f"error: {message.format(d=data_dir, tmp=tmp_path)}\n"
    assert (tmp_path / "a_file").read_text() == "x"


def test_os_errors_are_reported_without_a_traceback(study, tmp_path, capsys, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.csv"))
    monkeypatch.setattr("experiment.runner.open_session_file", refuse)
    assert _run(study, tmp_path) == 1
    assert capsys.readouterr().err == f"error: {tmp_path / 'x.csv'}: Permission denied\n"


@pytest.mark.parametrize("display, detail", [
    (None, "DISPLAY is not set"),  # said before PsychoPy is imported
    pytest.param(":4321", "cannot connect to the display ':4321'", marks=pytest.mark.skipif(
        importlib.util.find_spec("psychopy") is None,
        reason="a display that cannot be reached is found by PsychoPy, not installed here")),
])
def test_window_without_a_display_says_what_to_do(study, tmp_path, display, detail):
    walkers, schedule = study
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    if display is not None:
        env["DISPLAY"] = display
    result = subprocess.run(
        [sys.executable, "-m", "experiment", "run", "--schedule", str(schedule), "--observer",
         "01", "--walkers", str(walkers), "--data-dir", str(tmp_path / "data")],
        cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 1
    assert result.stderr.endswith(
        f"error: Cannot open the PsychoPy window: no display ({detail}). Run the command under a "
        "virtual display (xvfb-run -a eigenwalkers run …), or let a simulated observer "
        "answer without a window (--simulate --no-window).\n"), result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "data").exists()


def test_the_module_runs_and_has_help():
    result = run_cli("run", "--help")
    assert result.returncode == 0 and "--no-window" in result.stdout


def test_no_window_path_does_not_import_psychopy():
    code = ("import sys, experiment.cli, experiment.headless, experiment.runner, "
            "experiment.observer, experiment.datafile, experiment.timing, experiment.stimulus; "
            "print('psychopy' in sys.modules, 'pyglet' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                            text=True, timeout=60)
    assert result.stdout.split() == ["False", "False"], result.stderr


def test_all_observers_run_in_one_process_as_one_at_a_time(study, tmp_path, capsys):
    """run --all-observers --simulate --no-window: the files `run --observer ID` makes, for every
    observer of the schedule (the same trials and answers; only the clock times differ)."""
    walkers, schedule = study
    common = ["--schedule", str(schedule), "--walkers", str(walkers), "--simulate", "--no-window"]
    assert main(["run", *common, "--all-observers", "--data-dir", str(tmp_path / "all")]) == 0
    assert "2 observer(s): 6 session(s) finished in this run" in capsys.readouterr().out
    for observer in ("01", "02"):
        assert main(["run", *common, "--observer", observer, "--data-dir",
                     str(tmp_path / "one")]) == 0
    capsys.readouterr()
    kept = ["observer", "session", "trial", "walker_id", "rating", "rt_s", "seed", "left_label"]
    for observer in ("01", "02"):
        together, alone = _files(tmp_path / "all", observer), _files(tmp_path / "one", observer)
        assert [p.name for p in together] == [p.name for p in alone] and len(together) == 3
        for a, b in zip(together, alone):
            assert [[r[c] for c in kept] for r in read_rows(a)] == \
                   [[r[c] for c in kept] for r in read_rows(b)]
    assert main(["run", *common, "--all-observers", "--data-dir", str(tmp_path / "all")]) == 0
    out = capsys.readouterr().out
    assert "Session 3 of observer 02 is already complete" in out
    assert "2 observer(s): 0 session(s) finished in this run" in out


def test_all_observers_needs_the_simulated_observer_without_a_window(study, tmp_path, capsys):
    walkers, schedule = study
    common = ["run", "--schedule", str(schedule), "--walkers", str(walkers), "--data-dir",
              str(tmp_path / "d")]
    assert main([*common, "--all-observers", "--simulate"]) == 1
    assert ("--all-observers runs every observer of the schedule in turn, which only the "
            "simulated observer can: use it with --simulate --no-window.") in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*common, "--all-observers", "--observer", "01", "--simulate", "--no-window"])
    assert "argument --observer: not allowed with argument --all-observers" in \
        capsys.readouterr().err
    assert main([*common, "--all-observers", "--simulate", "--no-window", "--session", "9"]) == 1
    assert "--session 9: no observer of the schedule" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_all_observers_goes_on_past_one_observers_torn_file(study, tmp_path, capsys):
    """A torn file of observer 01 does not keep observer 02 from running; the run names 01 and
    ends with status 1."""
    walkers, schedule = study
    common = ["run", "--schedule", str(schedule), "--walkers", str(walkers), "--data-dir",
              str(tmp_path), "--simulate", "--no-window"]
    csv_path = _partial_session(study, tmp_path)
    with open(csv_path, "a") as handle:
        handle.write("01,happy:sad,1")
    assert main([*common, "--all-observers"]) == 1
    captured = capsys.readouterr()
    assert f"error: observer 01: {csv_path}, line 6: the last line is incomplete" in captured.err
    assert ("error: 1 observer(s) not run to the end because of their files (the messages "
            "above): 01; the others ran.") in captured.err
    assert "2 observer(s): 3 session(s) finished in this run" in captured.out
    assert len(_files(tmp_path, "02")) == 3
