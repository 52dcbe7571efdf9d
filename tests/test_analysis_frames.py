"""Dropped frames surfaced by the analysis (issue 16.5): sessions.csv columns, the printed warning
and the report's banner, for sessions written by the real runner with planted dropped frames."""

from __future__ import annotations

import dataclasses
import json

import pandas as pd
import pytest
from experiment_support import make_schedule_file, make_walker_folder

from analysis.cli import main
from experiment.formats.schedule import read_schedule
from experiment.formats.sidecar import SidecarError, read_sidecar, record_frame_timing
from experiment.headless import HeadlessDisplay
from experiment.runner import run_observer
from experiment.settings import load_settings
from stimuli.walkerset import read_walker_set

N_WALKERS = 8


class Dropping(HeadlessDisplay):
    """The no-window display, reporting ``drops[(observer, session, trial)]`` of a trial's 420
    frames as dropped in one stall, as a window paced to the clock under load would (so the runner
    records the sittings' frame timing in the sidecars, as it does for a window)."""

    def describe(self):
        return {**super().describe(), "mode": "window", "pace_to_clock": True}

    def __init__(self, settings, drops):
        super().__init__(settings)
        self.drops = drops
        self.session = None

    def begin_session(self, plan, log_path):
        super().begin_session(plan, log_path)
        self.session = plan.row.session

    def run_trial(self, plan, trial, clicks):
        outcome = super().run_trial(plan, trial, clicks)
        dropped = self.drops.get((plan.row.observer, self.session, trial.trial), 0)
        return dataclasses.replace(outcome, n_frames=outcome.n_frames - dropped,
                                   n_dropped=dropped, longest_frame_s=(dropped + 1) / 60)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    root = tmp_path_factory.mktemp("frames")
    walkers = make_walker_folder(root / "walkers", N_WALKERS, seed=6)
    schedule = read_schedule(make_schedule_file(root / "schedule.csv", 4, seed=2))
    settings = load_settings()
    # Observer 01, session 1: one trial loses 30 of its 420 frames (7.1%, 0.9% of the session).
    # Observer 02, session 2: every trial loses 5 (1.2% of each trial and of the session).
    # Observer 03, session 3: one trial loses 20 (4.8%), under both thresholds.
    # Observer 04, session 1: 7 trials lose 5 (1.04% of the session: just over, said as such).
    drops = {("01", 1, 3): 30, **{("02", 2, k): 5 for k in range(1, N_WALKERS + 1)},
             ("03", 3, 5): 20, **{("04", 1, k): 5 for k in range(1, N_WALKERS)}}
    walker_set = read_walker_set(walkers)
    for observer in ("01", "02", "03", "04"):
        run_observer(schedule, observer, walker_set, walkers, root / "data", settings,
                     lambda: Dropping(settings, drops), simulate=True)
    return root, walkers


def test_each_sitting_records_its_frame_timing(analysed):
    root, _ = analysed
    (path,) = (root / "data" / "sub-01").glob("sub-01_ses-1_*_beh.json")
    (sitting,) = read_sidecar(path).sittings
    timing = sitting.frame_timing
    assert (timing.pacing, timing.n_trials, timing.n_frames_planned, timing.n_dropped) == (
        "clock", N_WALKERS, N_WALKERS * 420, 30)
    assert (timing.worst_trial, timing.n_trials_over) == (3, 1)
    assert timing.worst_dropped_fraction == pytest.approx(30 / 420)
    assert timing.longest_frame_s == pytest.approx(31 / 60)
    document = json.loads(path.read_text())
    assert document["sittings"][0]["frame_timing"]["n_dropped"] == 30


def test_a_bad_frame_timing_entry_is_refused(analysed, tmp_path):
    root, _ = analysed
    (path,) = (root / "data" / "sub-01").glob("sub-01_ses-1_*_beh.json")
    document = json.loads(path.read_text())
    document["sittings"][0]["frame_timing"]["n_dropped"] = "many"
    bad = tmp_path / path.name
    bad.write_text(json.dumps(document))
    with pytest.raises(SidecarError, match=r"'frame_timing.n_dropped' is 'many', not a number"):
        read_sidecar(bad)
    with pytest.raises(SidecarError, match="has no sitting 2"):
        record_frame_timing(bad, 2, read_sidecar(path).sittings[0].frame_timing)


def test_sessions_csv_has_the_frame_timing_and_the_warning(analysed, capsys):
    root, walkers = analysed
    out = root / "analysis"
    assert main(["run", "--ratings", str(root / "data"), "--walkers", str(walkers), "--out",
                 str(out), "--components", "3", "--permutations", "0", "--no-figures",
                 "--include-simulated"]) == 0
    printed = capsys.readouterr().out
    sessions = pd.read_csv(out / "sessions.csv", dtype={"observer": str})
    assert set(sessions["n_frames_planned"]) == {N_WALKERS * 420}
    by_session = sessions.set_index(["observer", "session"])
    assert by_session.loc[("01", 1), "n_dropped"] == 30
    assert by_session.loc[("01", 1), "dropped_fraction"] == pytest.approx(30 / (8 * 420))
    assert by_session.loc[("01", 1), "worst_trial_dropped_fraction"] == pytest.approx(30 / 420)
    assert by_session.loc[("02", 2), "dropped_fraction"] == pytest.approx(5 / 420)
    assert by_session.loc[("03", 3), "worst_trial_dropped_fraction"] == pytest.approx(20 / 420)
    assert set(sessions["pacing"]) == {"clock"}  # from the sidecars' sittings
    assert by_session.loc[("01", 1), "longest_frame_s"] == pytest.approx(31 / 60)
    assert by_session.loc[("04", 2), "longest_frame_s"] == pytest.approx(1 / 60)
    warned = sessions.loc[sessions["dropped_frames_warning"], ["observer", "session"]]
    assert sorted(map(tuple, warned.to_numpy())) == [("01", 1), ("02", 2), ("04", 1)]
    assert int(sessions["n_dropped"].sum()) == 30 + 40 + 20 + 35

    assert ("WARNING: dropped frames: more than 1% of a session's frames or 5% of a trial's were "
            "dropped, so the walker's motion was not smooth there:") in printed
    lines = [line for line in printed.splitlines() if "frames dropped (" in line]
    assert len(lines) == 3
    assert lines[0].startswith("  sub-01/sub-01_ses-1_") and lines[0].endswith(
        ": 30 of 3360 frames dropped (0.89%); worst trial 7.1%")
    assert lines[1].endswith(": 40 of 3360 frames dropped (1.19%); worst trial 1.2%")
    # Over 1%, and said so (it was '(1.0%)', under the warning 'more than 1%').
    assert lines[2].endswith(": 35 of 3360 frames dropped (1.04%); worst trial 1.2%")

    report = (out / "report.html").read_text(encoding="utf-8")
    assert '<div class="banner">Dropped frames: more than 1% of a session' in report
    assert '<span class="bad">0.89% (worst trial 7.1%)</span>' in report
    assert '<span class="bad">1.04% (worst trial 1.2%)</span>' in report
    assert "<td class=text>0.60% (worst trial 4.8%)</td>" in report  # 03: under both thresholds
    assert report.count("<td class=text>none</td>") == 12 - 4


def test_sessions_without_a_window_show_no_frame_counts(analysed, tmp_path):
    """`run --no-window` shows no frame, so it dropped none and kept none: sessions.csv leaves the
    counts empty (read back as NaN), pacing says 'no-window', and the report says n/a."""
    root, walkers = analysed
    data = tmp_path / "data"
    schedule = read_schedule(make_schedule_file(tmp_path / "schedule.csv", 4, seed=2))
    settings = load_settings()
    run_observer(schedule, "02", read_walker_set(walkers), walkers, data, settings,
                 lambda: HeadlessDisplay(settings), simulate=True, session=1)
    for path in (root / "data" / "sub-01").iterdir():  # beside a window session
        (data / "sub-01").mkdir(exist_ok=True)
        (data / "sub-01" / path.name).write_bytes(path.read_bytes())
    out = tmp_path / "analysis"
    assert main(["run", "--ratings", str(data), "--walkers", str(walkers), "--out", str(out),
                 "--components", "3", "--permutations", "0", "--no-figures",
                 "--include-simulated"]) == 0
    sessions = pd.read_csv(out / "sessions.csv", dtype={"observer": str}, keep_default_na=False,
                           na_values=[""]).set_index(["observer", "session"])
    headless = sessions.loc[("02", 1)]
    for column in ("n_frames_planned", "n_dropped", "dropped_fraction",
                   "worst_trial_dropped_fraction", "longest_frame_s"):
        assert pd.isna(headless[column]), column
    assert headless["pacing"] == "no-window" and not headless["dropped_frames_warning"]
    assert sessions["dropped_frames_warning"].dtype == bool
    assert sessions["n_dropped"].dtype == float
    assert sessions.loc[("01", 1), "n_dropped"] == 30
    report = (out / "report.html").read_text(encoding="utf-8")
    assert report.count("n/a (no window)") == 1
    assert '<span class="bad">0.89% (worst trial 7.1%)</span>' in report
