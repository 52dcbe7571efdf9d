"""Sessions in a real PsychoPy window (under Xvfb in ``make test``): real mouse clicks from xdotool,
in-process events, a screenshot, stale presses, Escape, and a trial at the real 7 s."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from experiment_support import make_schedule_file, make_walker_folder, read_rows, write_toml
from scipy import ndimage

from experiment.formats import read_schedule
from experiment.runner import run_observer
from experiment.settings import load_settings
from stimuli.walkerset import read_walker_set

pytestmark = pytest.mark.window
ROOT = Path(__file__).resolve().parents[1]

FAST = """
[timing]
stimulus_s = {stimulus_s}
blank_s = 0.2
response_timeout_s = 30   # a lost click fails the test instead of hanging it
[screen]
full_screen = false
window_size_px = [1024, 768]
[monitor]
width_cm = 34.0
resolution_px = [1280, 1024]   # the Xvfb screen of make test
[simulated_observer]
rt_min_s = 0.1
rt_median_s = 0.3
rt_sigma = 0.2
"""


@pytest.fixture
def study(tmp_path):
    walkers = make_walker_folder(tmp_path / "walkers", 3, seed=2)
    schedule = make_schedule_file(tmp_path / "schedule.csv", 2, seed=3)
    return tmp_path, walkers, read_schedule(schedule), read_walker_set(walkers)


def _settings(folder, stimulus_s=1.0, extra=""):
    return load_settings(write_toml(folder / "fast.toml", FAST.format(stimulus_s=stimulus_s)
                                    + extra))


def _run(study, settings, *, simulate, on_event=None, observer="01", session=1, on_trial=None):
    from experiment.window import WindowDisplay

    folder, walkers, schedule, walker_set = study
    displays = []

    def make_display():
        displays.append(WindowDisplay(settings, walker_set, simulated=simulate,
                                      on_event=on_event))
        return displays[0]

    results = run_observer(schedule, observer, walker_set, walkers, folder / "data", settings,
                           make_display, simulate=simulate, session=session, on_trial=on_trial)
    return results, displays[0]


class Mouse:
    """Real pointer and button events through the X server, with xdotool (run asynchronously, so
    that the session keeps flipping while the mouse moves)."""

    def __init__(self):
        if shutil.which("xdotool") is None:
            pytest.fail("xdotool is not installed (make test installs it as root)")
        self.processes = []

    def run(self, display, *steps):
        """Steps: ('click', button), ('down', button), ('up',), ('sleep', s), ('centre',)."""
        win = display.win
        window_id = str(win.winHandle._window)
        height = int(win.size[1])
        command = ["xdotool"]
        for step in steps:
            if step[0] in ("click", "down", "centre"):
                x_deg, y_deg = (0.0, 0.0) if step[0] == "centre" else \
                    display.screen.row.centre(step[1])
                x, y = display.input.deg_to_pyglet(x_deg, y_deg)
                command += ["mousemove", "--window", window_id, str(x), str(height - y)]
                command += ["mousedown", "1"]
                if step[0] != "down":
                    command += ["sleep", "0.05", "mouseup", "1"]
            elif step[0] == "up":
                command += ["mouseup", "1"]
            elif step[0] == "sleep":
                command += ["sleep", str(step[1])]
        self.processes.append(subprocess.Popen(command))

    def wait(self):
        for process in self.processes:
            assert process.wait(timeout=30) == 0


def test_real_mouse_clicks_are_the_ratings(study):
    """xdotool clicks buttons 2, 6 and 1; trial 2 changes its mind from 3 to 6."""
    settings = _settings(study[0], stimulus_s=3.0)
    mouse = Mouse()
    plan = {1: [("click", 2)], 2: [("click", 3), ("sleep", 0.3), ("click", 6)],
            3: [("click", 1)]}

    def on_event(name, info):
        if name in ("instructions", "finish"):
            mouse.run(info["display"], ("centre",))
        elif name == "onset":
            mouse.run(info["display"], *plan[info["trial"]])

    results, display = _run(study, settings, simulate=False, on_event=on_event)
    mouse.wait()
    assert results[0].status == "complete"
    rows = read_rows(results[0].csv_path)
    assert [r["rating"] for r in rows] == ["2", "6", "1"]
    assert [r["n_clicks"] for r in rows] == ["1", "2", "1"]
    assert all(r["simulated"] == "false" for r in rows)
    assert all(float(r["rt_s"]) > 0 for r in rows)
    assert float(rows[1]["rt_s"]) > 0.3  # the choice that counts is the later click


def test_a_press_held_over_from_the_previous_trial_never_counts(study):
    """Trial 1: the button goes down on 2 and stays down into trial 2, where it is released; only
    the new click on 5 counts. Trial 3: a press injected during the blank does not count."""
    settings = _settings(study[0])
    mouse = Mouse()

    def on_event(name, info):
        display = info["display"]
        if name in ("instructions", "finish"):
            mouse.run(display, ("centre",))
        elif name == "onset" and info["trial"] == 1:
            mouse.run(display, ("down", 2))
        elif name == "onset" and info["trial"] == 2:
            mouse.run(display, ("up",), ("sleep", 0.3), ("click", 5))
        elif name == "blank" and info["trial"] == 3:
            display.input.inject_press(*display.screen.row.centre(1))
        elif name == "onset" and info["trial"] == 3:
            mouse.run(display, ("sleep", 0.2), ("click", 4))

    results, _ = _run(study, settings, simulate=False, on_event=on_event)
    mouse.wait()
    rows = read_rows(results[0].csv_path)
    assert [r["rating"] for r in rows] == ["2", "5", "4"]
    assert [r["n_clicks"] for r in rows] == ["1", "1", "1"]
    assert float(rows[1]["rt_s"]) > 0.3 and float(rows[2]["rt_s"]) > 0.2


def test_simulated_observer_answers_through_the_window_events(study, tmp_path):
    """In-process events: the simulated observer's clicks are posted to the window's event queue;
    with a change of mind on every trial, the ratings equal those of the no-window path."""
    from experiment.headless import HeadlessDisplay

    settings = _settings(study[0], stimulus_s=1.5, extra="change_probability = 1.0\n")
    longest = []
    results, display = _run(study, settings, simulate=True,
                            on_trial=lambda plan, trial, outcome: longest.append(
                                outcome.longest_frame_s))
    assert display.pacing.pace_to_clock  # Xvfb: flips do not wait, so the loop paces itself
    rows = read_rows(results[0].csv_path)

    folder, walkers, schedule, walker_set = study
    reference = run_observer(schedule, "01", walker_set, walkers, tmp_path / "headless", settings,
                             lambda: HeadlessDisplay(settings), simulate=True, session=1)
    expected = read_rows(reference[0].csv_path)
    assert [r["rating"] for r in rows] == [r["rating"] for r in expected]
    assert [r["n_clicks"] for r in rows] == [r["n_clicks"] for r in expected] == ["2"] * 3
    frame = 1 / 60
    assert len(longest) == len(rows) == 3
    for got, planned, longest_s in zip(rows, expected, longest):
        # The click is posted when due and delivered at the next flip (later if the machine is
        # busy), never earlier.
        assert float(planned["rt_s"]) <= float(got["rt_s"]) < float(planned["rt_s"]) + 0.5
        n_frames, n_dropped = int(got["n_frames"]), int(got["n_dropped"])
        assert n_frames <= 90 <= n_frames + n_dropped
        # As long as planned, within what the pacing allows and records. Shorter by at most a
        # frame, or by the flip latency the schedule allows for (frames are scheduled from when
        # frame 0 appeared less a flip's usual latency; a busy machine's flips take up to 20 ms
        # and a quick offset flip then ends the display early: 1.480 s seen at load 12). Longer
        # only by the dropped frames, or by a late flip after the last frame, at most the longest
        # frame (1.587 s seen at load 4 with 2 dropped frames, beyond 1.5 s + 3 frames).
        duration = float(got["stim_duration_s"])
        latency = display.pacing.measured_interval_s
        assert 1.5 - max(frame, latency) <= duration
        assert duration <= 1.5 + n_dropped * frame + max(frame, longest_s)
        assert got["simulated"] == "true"
    sidecar = json.loads(results[0].csv_path.with_suffix(".json").read_text())
    assert sidecar["sittings"][0]["display"]["pace_to_clock"] is True


def test_screenshot_shows_15_dots_and_6_labelled_buttons(study, tmp_path):
    settings = _settings(study[0])
    shots = []

    def on_event(name, info):
        if name == "onset" and info["trial"] == 1:
            display = info["display"]
            # Image rows (from the top) of the band that holds the walker: centre ± 3.5°.
            band = [int(display.win.size[1]) - display.input.deg_to_pyglet(0, y)[1]
                    for y in (3.5, -3.5)]
            shots.append((display.screenshot(), band))

    # Observer 01, session with the frontal view (0°): all 15 dots are apart.
    schedule = study[2]
    session = next(r.session for r in schedule if r.observer == "01" and r.viewpoint_deg == 0)
    _run(study, settings, simulate=True, on_event=on_event, session=session)
    image, (top, bottom) = shots[0]
    image.save(tmp_path / "trial.png")
    grey = np.asarray(image.convert("L"), dtype=float)

    # Dots: bright blobs in the walker's band, and nothing bright between it and the buttons.
    dots, n_dots = ndimage.label(grey[top:bottom] > 128)
    sizes = ndimage.sum_labels(np.ones_like(grey[top:bottom]), dots, range(1, n_dots + 1))
    assert n_dots == 15, sizes
    assert sizes.min() > 10 and sizes.max() < 200
    assert (grey[bottom:] > 128).sum() == 0

    # Buttons: regions of the button fill colour (#303030), each with its outline.
    fill, n_fill = ndimage.label(np.abs(grey - 0x30) < 4)
    areas = ndimage.sum_labels(np.ones_like(grey), fill, range(1, n_fill + 1))
    buttons = [k + 1 for k, a in enumerate(areas) if a > 2000]
    assert len(buttons) == 6
    # The end buttons carry their labels (bright text pixels inside), the others none.
    centres = sorted((ndimage.center_of_mass(fill == k)[1], k) for k in buttons)
    bright = []
    for _, k in centres:
        rows, cols = np.nonzero(fill == k)
        box = grey[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
        bright.append(int((box > 160).sum()))
    assert bright[0] > 50 and bright[-1] > 50 and max(bright[1:-1]) == 0


def test_escape_stops_after_saving_and_the_session_resumes(study):
    from pyglet.window import key

    settings = _settings(study[0])

    def on_event(name, info):
        if name == "onset" and info["trial"] == 2:
            info["display"].win.winHandle.dispatch_event("on_key_press", key.ESCAPE, 0)

    results, _ = _run(study, settings, simulate=True, on_event=on_event)
    assert results[0].status == "stopped" and results[0].n_done == 1
    assert len(read_rows(results[0].csv_path)) == 1

    results, _ = _run(study, settings, simulate=True)
    assert results[0].status == "complete" and results[0].resumed_at == 2
    rows = read_rows(results[0].csv_path)
    assert [r["sitting"] for r in rows] == ["1", "2", "2"]


def _one_trial_display(study, settings, on_event=None):
    from experiment.plan import plan_session
    from experiment.window import WindowDisplay

    _, _, schedule, walker_set = study
    plan = plan_session(schedule[0], walker_set.ids)
    display = WindowDisplay(settings, walker_set, simulated=True, on_event=on_event)
    display.begin_session(plan, study[0] / "one-trial.log")
    return display, plan


def test_a_click_planned_in_the_last_frame_counts_as_without_a_window(study):
    """The simulated observer's final click falls in the last frame of a 0.5 s display (issue
    16.3: it was delivered after the trial had ended, so the window kept the first click)."""
    from experiment.headless import HeadlessDisplay
    from experiment.observer import PlannedClick

    settings = _settings(study[0], stimulus_s=0.5)
    display, plan = _one_trial_display(study, settings)
    period = display.pacing.period_s
    n = round(0.5 / period)
    clicks = [PlannedClick(0.1, 2), PlannedClick((n - 0.5) * period, 5)]
    headless = HeadlessDisplay(settings)
    headless.begin_session(plan, Path("unused.log"))
    try:
        assert headless.run_trial(plan, plan.trials[0], clicks).rating == 5
        for _ in range(3):
            outcome = display.run_trial(plan, plan.trials[0], clicks)
            assert (outcome.rating, outcome.n_clicks) == (5, 2)
            # Delivered by the flip that ends the display, stamped then: at most a frame early,
            # or by the flip latency that the schedule allows for on a busy machine (see
            # test_simulated_observer_answers_through_the_window_events), and never after it.
            early = max(period, display.pacing.measured_interval_s)
            assert clicks[1].time_s - early <= outcome.rt_s <= outcome.stim_duration_s
    finally:
        display.close()


@pytest.mark.parametrize("when", ["last frame", "offset flip's wait"])
def test_a_real_press_in_the_last_frame_counts(study, when):
    """xdotool presses button 5 after a first click on 2: at the start of the last stimulus frame
    (right after its flip), or while the flip that removes the walker waits for the vertical
    blank. Xvfb's flips do not wait, so that wait is made here: the press is sent after PsychoPy
    has dispatched the frame's events and before the flip returns, which is when a press made in
    the last ~15 ms of a lab monitor's last frame arrives."""
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed (make test installs it as root)")
    settings = _settings(study[0], stimulus_s=0.5)
    state = {"armed": False, "releases": []}

    def xdotool(*args, wait=True):
        run = subprocess.run if wait else subprocess.Popen
        return run(["xdotool", *args])

    def press():
        xdotool("mousedown", "1")  # returns once the X server has the press
        state["releases"].append(xdotool("sleep", "0.05", "mouseup", "1", wait=False))

    def on_event(name, info):
        display = info["display"]
        if name == "onset":
            win = display.win
            window_id, height = str(win.winHandle._window), int(win.size[1])
            for button, click in ((2, True), (5, False)):
                x, y = display.input.deg_to_pyglet(*display.screen.row.centre(button))
                xdotool("mousemove", "--window", window_id, str(x), str(height - y),
                        *(("click", "1") if click else ()))
        elif name == "last_frame":
            if when == "last frame":
                press()
            else:
                state["armed"] = True

    display, plan = _one_trial_display(study, settings, on_event)
    flip = display.win.flip

    def flip_that_waits():  # dispatch events, swap, then "wait for the blank" (press comes now)
        stamp = flip()
        if state["armed"]:
            state["armed"] = False
            press()
        return stamp

    display.win.flip = flip_that_waits
    try:
        for _ in range(3):
            outcome = display.run_trial(plan, plan.trials[0], None)
            for process in state["releases"]:
                process.wait(timeout=30)
            assert (outcome.rating, outcome.n_clicks) == (5, 2), outcome
    finally:
        display.close()


def test_a_press_while_the_onset_flip_waits_does_not_count(study):
    """xdotool presses button 3 while the flip that shows the walker waits for the vertical blank
    (made here as in the test above: after PsychoPy has dispatched the frame's events, before the
    flip returns), so the press came before the walker appeared; it is delivered right after that
    flip. It must not count: the trial waits for a choice, and the click on 5 then is the rating.
    """
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed (make test installs it as root)")
    settings = _settings(study[0], stimulus_s=0.3)
    state = {"armed": False, "processes": []}

    def move_to(display, button, *then):
        win = display.win
        x, y = display.input.deg_to_pyglet(*display.screen.row.centre(button))
        return ["xdotool", "mousemove", "--window", str(win.winHandle._window), str(x),
                str(int(win.size[1]) - y), *then]

    def on_event(name, info):
        display = info["display"]
        if name == "blank":
            subprocess.run(move_to(display, 3))
        elif name == "waiting":
            state["processes"].append(subprocess.Popen(move_to(display, 5, "click", "1")))

    display, plan = _one_trial_display(study, settings, on_event)
    flip, start = display.win.flip, display.pacer.start

    def start_onset(not_before_s=None):
        state["armed"] = not_before_s is not None  # the onset flip follows the blank
        return start(not_before_s)

    def flip_that_waits():
        stamp = flip()
        if state["armed"]:
            state["armed"] = False
            subprocess.run(["xdotool", "mousedown", "1"])
            state["processes"].append(subprocess.Popen(["xdotool", "sleep", "0.05", "mouseup",
                                                        "1"]))
        return stamp

    display.win.flip, display.pacer.start = flip_that_waits, start_onset
    try:
        for _ in range(3):
            outcome = display.run_trial(plan, plan.trials[0], None)
            for process in state["processes"]:
                assert process.wait(timeout=30) == 0
            assert (outcome.rating, outcome.n_clicks) == (5, 1), outcome
            assert outcome.rt_s > outcome.stim_duration_s
    finally:
        display.close()


@pytest.mark.slow
def test_a_seven_second_trial_lasts_seven_seconds(tmp_path):
    walkers = make_walker_folder(tmp_path / "walkers", 1, seed=5)
    schedule = read_schedule(make_schedule_file(tmp_path / "schedule.csv", 1, seed=1))
    settings = _settings(tmp_path, stimulus_s=7.0)
    outcomes = []
    results, display = _run((tmp_path, walkers, schedule, read_walker_set(walkers)), settings,
                            simulate=True, on_trial=lambda plan, trial, o: outcomes.append(o))
    (row,) = read_rows(results[0].csv_path)
    frame = display.pacing.period_s
    # Frames lost during the display count as dropped; a late flip after the last stimulus frame
    # does not (it lengthens the display instead, by less than the longest frame).
    assert int(row["n_frames"]) + int(row["n_dropped"]) == 420
    longest = outcomes[0].longest_frame_s
    assert 7.0 - frame <= float(row["stim_duration_s"]) <= 7.0 + longest
    print(f"7 s trial: stim_duration_s = {row['stim_duration_s']}, n_frames = {row['n_frames']}, "
          f"n_dropped = {row['n_dropped']}, longest frame {1000 * longest:.1f} ms, "
          f"{display.pacing.describe()}")


def test_full_screen_of_another_size_than_the_settings_is_refused():
    from experiment.runner import RunError
    from experiment.settings import replace_settings
    from experiment.window import open_window

    settings = replace_settings(load_settings(), monitor={"resolution_px": [1001, 701]},
                                screen={"full_screen": True})
    with pytest.raises(RunError, match=r"The screen is \d+×\d+ pixels, but the settings "
                                       r"\(replace_settings\(\)\) say "
                                       r"'monitor.resolution_px' = \[1001, 701\]"):
        open_window(settings)


def test_the_command_reports_a_wrong_screen_size_as_one_error_line(tmp_path):
    walkers = make_walker_folder(tmp_path / "walkers", 2, seed=1)
    schedule = make_schedule_file(tmp_path / "schedule.csv", 1, seed=1)
    settings = write_toml(tmp_path / "lab.toml", "[monitor]\nresolution_px = [1001, 701]\n"
                                                 "[screen]\nfull_screen = true\n")
    result = subprocess.run(
        [sys.executable, "-m", "experiment", "run", "--schedule", str(schedule), "--observer",
         "01", "--walkers", str(walkers), "--data-dir", str(tmp_path / "data"), "--settings",
         str(settings), "--simulate"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    match = re.fullmatch(r"error: The screen is (\d+)×(\d+) pixels, but the settings \((.*)\) say "
                         r"'monitor.resolution_px' = \[1001, 701\]; set it to \[(\d+), (\d+)\] "
                         r"so that degrees of visual angle come out right \(or "
                         r"'screen.full_screen' = false to run in a window\)\.\n", result.stderr)
    assert match, result.stderr
    assert match[3] == str(settings) and match.group(1, 2) == match.group(4, 5)
    assert result.stdout == "" and not (tmp_path / "data").exists()


def test_the_session_ends_with_its_frame_timing_and_a_real_card_without_vsync_is_warned(
        study, monkeypatch, caplog):
    """Under Xvfb (llvmpipe) clock pacing is expected and not warned about; the same flips on a
    renderer that names a real graphics card mean vsync is off, which is warned about."""
    import logging

    from experiment.window import WindowDisplay

    folder, walkers, schedule, walker_set = study
    settings = _settings(folder, stimulus_s=0.3)
    lines = []
    caplog.set_level(logging.WARNING)
    run_observer(schedule, "01", walker_set, walkers, folder / "data", settings,
                 lambda: WindowDisplay(settings, walker_set, simulated=True), simulate=True,
                 session=1, report=lines.append)
    summary = [line for line in lines if "frames dropped" in line]
    assert len(summary) == 1 and re.search(r"\d+ of \d+ frames dropped \(\d+\.\d\d%\), longest "
                                           r"frame \d+\.\d ms, .*; 60\.00 Hz, paced to the clock",
                                           summary[0]), summary
    assert "vertical blank" not in caplog.text
    (path,) = (folder / "data" / "sub-01").glob("sub-01_ses-1_*_beh.json")
    timing = json.loads(path.read_text())["sittings"][0]["frame_timing"]
    rows = read_rows(path.with_suffix(".csv"))
    assert timing["pacing"] == "clock" and timing["n_trials"] == len(rows) == 3
    assert timing["n_dropped"] == sum(int(r["n_dropped"]) for r in rows)
    assert timing["n_frames_planned"] == 3 * 18  # 0.3 s at 60 Hz

    monkeypatch.setattr("experiment.window.gl_info.get_renderer",
                        lambda: "NVIDIA GeForce RTX 3060/PCIe/SSE2")
    # Flips that do not wait, as an idle Xvfb gives them: a busy machine's can look like a display
    # that waits (medians up to 8 ms), and then there is no vsync-off to warn about.
    monkeypatch.setattr("experiment.window.measure_flip_intervals", lambda flip: [0.001] * 60)
    display = WindowDisplay(settings, walker_set, simulated=True)
    display.close()
    assert ("The display's flips do not wait for the vertical blank" in caplog.text
            and "(NVIDIA GeForce RTX 3060/PCIe/SSE2): vsync is off" in caplog.text)
    assert display.describe()["virtual_display"] is False
