"""PsychoPy's habits in ``experiment run``: a Monitor Center profile (``--monitor``), a PsychoPy
log file next to each session, and the observer dialog when ``--observer`` is not given (driven
with xdotool under Xvfb)."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from experiment_support import make_schedule_file, make_walker_folder, read_rows, write_toml

from experiment.cli import main
from experiment.extras import install_command

ROOT = Path(__file__).resolve().parents[1]

WINDOW = """
[timing]
stimulus_s = 0.3
blank_s = 0.1
response_timeout_s = 30
[screen]
full_screen = false
window_size_px = [1024, 768]
[monitor]
width_cm = 34.0
resolution_px = [1280, 1024]
[simulated_observer]
rt_min_s = 0.05
rt_median_s = 0.1
rt_sigma = 0.1
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    walkers = make_walker_folder(folder / "walkers", 3, seed=2)
    schedule = make_schedule_file(folder / "schedule.csv", 2, seed=3)
    return walkers, schedule


def _env(home: Path) -> dict:
    home.mkdir(exist_ok=True)
    return {**os.environ, "HOME": str(home)}


def _save_profile(home: Path, name: str, width, distance, pixels) -> None:
    code = textwrap.dedent(f"""
        from psychopy import monitors
        m = monitors.Monitor({name!r}, width={width!r}, distance={distance!r})
        if {pixels!r} is not None:
            m.setSizePix({pixels!r})
        m.save()
    """)
    subprocess.run([sys.executable, "-c", code], env=_env(home), check=True, timeout=120,
                   capture_output=True)


def _run(study, data, *extra, home, observer=("--observer", "01"),
         flags=("--simulate", "--no-window"), timeout=120):
    walkers, schedule = study
    return subprocess.run(
        [sys.executable, "-m", "experiment", "run", "--schedule", str(schedule), *observer,
         "--walkers", str(walkers), "--data-dir", str(data), *flags, *extra],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=_env(home))


# ----------------------------------------------------------------------------------------------
# --monitor NAME

def test_a_saved_monitor_profile_replaces_the_defaults(study, tmp_path):
    home = tmp_path / "home"
    _save_profile(home, "lab3", 40.0, 60.0, [1280, 1024])
    result = _run(study, tmp_path / "data", "--monitor", "lab3", "--session", "1", home=home)
    assert result.returncode == 0, result.stderr
    profile = home / ".psychopy3" / "monitors" / "lab3.json"
    assert result.stdout.splitlines()[0] == (
        "Monitor 'lab3' from PsychoPy's Monitor Center: width 40 cm, distance 60 cm, 1280×1024 "
        "pixels; it replaces the settings' defaults: width 40 cm (default 53), distance 60 cm "
        "(default 57), size in pixels 1280×1024 (default 1920×1080).")
    assert profile.exists()
    (csv_path,) = (tmp_path / "data" / "sub-01").glob("*_beh.csv")
    monitor = json.loads(csv_path.with_suffix(".json").read_text())["settings"]["monitor"]
    assert (monitor["name"], monitor["width_cm"], monitor["distance_cm"],
            monitor["resolution_px"]) == ("lab3", 40.0, 60.0, [1280, 1024])


def test_a_settings_file_that_disagrees_with_the_profile_is_refused(study, tmp_path):
    home = tmp_path / "home"
    _save_profile(home, "lab3", 40.0, 60.0, [1280, 1024])
    lab = write_toml(tmp_path / "lab.toml", "[monitor]\nwidth_cm = 50.0\ndistance_cm = 60\n")
    result = _run(study, tmp_path / "data", "--monitor", "lab3", "--settings", str(lab),
                  home=home)
    assert result.returncode == 1
    profile = home / ".psychopy3" / "monitors" / "lab3.json"
    assert result.stderr == (
        f"error: --monitor 'lab3': the profile ({profile}) says width 40 cm, but {lab} sets "
        "'monitor.width_cm' = 50. Which one is right is for you to say: remove "
        "'monitor.width_cm' from the settings file to use the profile, or correct the profile "
        "in the Monitor Center. Nothing was run.\n")
    assert not (tmp_path / "data").exists()
    # The same values in the settings file are not a disagreement.
    agree = write_toml(tmp_path / "agree.toml", "[monitor]\nwidth_cm = 40.0\n")
    result = _run(study, tmp_path / "data", "--monitor", "lab3", "--settings", str(agree),
                  "--session", "1", home=home)
    assert result.returncode == 0, result.stderr
    assert "it replaces the settings' defaults: distance 60 cm (default 57), size in pixels" \
        in result.stdout


def test_an_unknown_or_incomplete_profile_is_refused(study, tmp_path):
    home = tmp_path / "home"
    _save_profile(home, "lab3", 40.0, 60.0, None)
    result = _run(study, tmp_path / "data", "--monitor", "lab9", home=home)
    assert result.returncode == 1
    folder = home / ".psychopy3" / "monitors"
    assert result.stderr.startswith(
        f"error: --monitor 'lab9': PsychoPy's Monitor Center has no saved monitor of that name "
        f"(in {folder}; saved: 'lab3'")
    result = _run(study, tmp_path / "data", "--monitor", "lab3", home=home)
    assert result.returncode == 1
    assert result.stderr == (
        f"error: --monitor 'lab3': the profile ({folder / 'lab3.json'}) has no size in pixels, "
        "and the settings give only the default 'monitor.resolution_px' = 1920×1080; set it in "
        "the Monitor Center or in the settings file.\n")
    assert not (tmp_path / "data").exists()


@pytest.mark.parametrize("text, error", [("not json", "JSONDecodeError: Expecting value"),
                                         ("[1, 2]", "IndexError: list index out of range")])
def test_a_damaged_profile_file_is_named(study, tmp_path, text, error):
    home = tmp_path / "home"
    _save_profile(home, "lab3", 40.0, 60.0, [1280, 1024])
    path = home / ".psychopy3" / "monitors" / "lab3.json"
    path.write_text(text)
    result = _run(study, tmp_path / "data", "--monitor", "lab3", home=home)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert result.stderr.startswith(f"error: PsychoPy cannot read the saved monitor 'lab3' "
                                    f"({path}: {error}")
    assert result.stderr.endswith("Save the monitor again in the Monitor Center, or move the "
                                  "damaged file away.\n")
    assert not (tmp_path / "data").exists()


def test_without_psychopy_monitor_and_the_dialog_say_what_to_install(study, tmp_path,
                                                                    monkeypatch, capsys):
    """The plain install has no PsychoPy: --monitor and the observer dialog say so (--monitor was a
    traceback)."""
    walkers, schedule = study
    monkeypatch.setitem(sys.modules, "psychopy", None)  # import psychopy now fails
    monkeypatch.setenv("DISPLAY", os.environ.get("DISPLAY", ":0"))
    common = ["run", "--schedule", str(schedule), "--walkers", str(walkers), "--data-dir",
              str(tmp_path / "data")]
    assert main([*common, "--observer", "01", "--simulate", "--no-window", "--monitor",
                 "lab3"]) == 1
    # the command installs into this interpreter, from this checkout
    install = (f"Install the experiment's extra (PsychoPy; about 1 GB, 2-3 minutes): "
               f"{sys.executable} -m pip install -e '{Path(__file__).resolve().parents[1]}"
               "[experiment]'")
    assert install_command().startswith(f"{shlex.quote(sys.executable)} -m pip install -e ")
    assert capsys.readouterr().err == (
        "error: --monitor 'lab3': PsychoPy's Monitor Center profiles need PsychoPy, which is not "
        f"installed. {install}; or describe the screen in the settings file's [monitor] "
        "section instead.\n")
    assert main(common) == 1
    assert capsys.readouterr().err == (
        f"error: PsychoPy's observer dialog needs PsychoPy, which is not installed. {install}. "
        "Or give the observer on the command line: --observer ID (and --session K).\n")
    monkeypatch.setitem(sys.modules, "experiment.window", None)  # even if imported before
    assert main([*common, "--observer", "01", "--simulate"]) == 1  # the window
    err = capsys.readouterr().err
    assert err.startswith("error: Cannot open the PsychoPy window: import of ") and \
        err.endswith(f"halted; None in sys.modules. {install}.\n")
    assert not (tmp_path / "data").exists()
    monkeypatch.setattr("experiment.extras.is_checkout", lambda: False)  # from a wheel
    assert install_command() == f"{shlex.quote(sys.executable)} -m pip install " \
                                "'eigenwalkers[experiment]'"


@pytest.mark.window
def test_a_screen_of_another_size_than_the_profile_says_to_correct_the_profile(study, tmp_path):
    """With --monitor the size in pixels comes from the profile: the refusal names it (it named
    the settings file, whose correction --monitor would then refuse)."""
    home = tmp_path / "home"
    _save_profile(home, "lab3", 40.0, 60.0, [1001, 701])
    full = write_toml(tmp_path / "full.toml", "[screen]\nfull_screen = true\n")
    result = _run(study, tmp_path / "data", "--monitor", "lab3", "--settings", str(full),
                  home=home, flags=("--simulate",))
    assert result.returncode == 1, result.stderr
    profile = home / ".psychopy3" / "monitors" / "lab3.json"
    match = re.fullmatch(
        rf"error: The screen is (\d+)×(\d+) pixels, but the monitor 'lab3' of PsychoPy's Monitor "
        rf"Center \(--monitor, {re.escape(str(profile))}\) says 1001×701; correct its size in "
        r"pixels to (\d+)×(\d+) in the Monitor Center so that degrees of visual angle come out "
        r"right \(or 'screen.full_screen' = false to run in a window\)\.\n", result.stderr)
    assert match, result.stderr
    assert match.group(1, 2) == match.group(3, 4)
    assert not (tmp_path / "data").exists()


@pytest.mark.window
def test_settings_naming_a_saved_profile_with_other_values_are_warned_about(caplog):
    from psychopy import monitors

    from experiment.settings import load_settings, replace_settings
    from experiment.window import _warn_if_a_saved_profile_differs

    name = "eigenwalkers-test-profile"
    monitors.Monitor(name, width=40.0, distance=60.0).save()
    path = Path(monitors.calibTools.monitorFolder) / f"{name}.json"
    try:
        settings = replace_settings(load_settings(), monitor={"name": name})
        _warn_if_a_saved_profile_differs(settings)
        assert (f"The settings name the monitor {name!r}, which is saved in PsychoPy's Monitor "
                "Center, but the window uses the settings' width_cm") not in caplog.text
        assert "but the window uses the settings' width 53.0 instead of the profile's 40.0; " \
               "distance 57.0 instead of the profile's 60.0. Run with --monitor " in caplog.text
    finally:
        path.unlink()


# ----------------------------------------------------------------------------------------------
# The PsychoPy log file of a session

@pytest.mark.window
def test_each_session_has_a_psychopy_log_that_a_resume_appends_to(study, tmp_path):
    home = tmp_path / "home"
    settings = write_toml(tmp_path / "window.toml", WINDOW)
    data = tmp_path / "data"
    result = _run(study, data, "--settings", str(settings), "--session", "1", home=home,
                  flags=("--simulate",))
    assert result.returncode == 0, result.stderr
    (csv_path,) = (data / "sub-01").glob("*_beh.csv")
    log = csv_path.with_suffix(".log")
    lines = log.read_text().splitlines()
    (start,) = [line for line in lines if "\tEXP \teigenwalkers " in line]
    assert "observer 01, session 1 (scale" in start and "sitting clock zero at" in start
    trials = [line for line in lines if "\tDATA \ttrial " in line]
    rows = read_rows(csv_path)
    assert len(trials) == len(rows) == 3
    for line, row in zip(trials, rows):
        assert f"trial {row['trial']} walker {row['walker_id']}:" in line
        assert f"{row['n_frames']} frames, {row['n_dropped']} dropped" in line
        assert f"rating {row['rating']}," in line
    # Another sitting of the same session (here: already complete, so nothing is appended) and
    # the next session's log are separate files.
    result = _run(study, data, "--settings", str(settings), "--session", "2", home=home,
                  flags=("--simulate",))
    assert result.returncode == 0, result.stderr
    assert len(list((data / "sub-01").glob("*_beh.log"))) == 2
    assert log.read_text().splitlines() == lines


# ----------------------------------------------------------------------------------------------
# The observer dialog

def test_without_a_display_or_a_window_the_observer_is_needed(study, tmp_path, capsys):
    walkers, schedule = study
    assert main(["run", "--schedule", str(schedule), "--walkers", str(walkers), "--data-dir",
                 str(tmp_path), "--simulate", "--no-window"]) == 1
    assert capsys.readouterr().err == ("error: --observer ID is needed with --no-window (without "
                                       "a window there is no dialog to ask for it).\n")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    result = subprocess.run(
        [sys.executable, "-m", "experiment", "run", "--schedule", str(schedule), "--walkers",
         str(walkers), "--data-dir", str(tmp_path / "data")], cwd=ROOT, capture_output=True,
        text=True, timeout=120, env=env)
    assert result.returncode == 1
    assert result.stderr.startswith("error: --observer ID is needed: PsychoPy's observer dialog "
                                    "cannot open without a display (DISPLAY is not set).")
    assert not (tmp_path / "data").exists()


def test_a_dialog_that_cannot_open_says_what_to_do(study, tmp_path, monkeypatch, capsys):
    """Qt aborts when it has no usable display plugin; the dialog's child process turns that into
    a message (here Qt is asked for a platform plugin that does not exist)."""
    walkers, schedule = study
    monkeypatch.setenv("DISPLAY", os.environ.get("DISPLAY", ":0"))
    monkeypatch.setenv("QT_QPA_PLATFORM", "no-such-platform")
    assert main(["run", "--schedule", str(schedule), "--walkers", str(walkers), "--data-dir",
                 str(tmp_path / "data")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: PsychoPy's observer dialog could not open (")
    assert 'no-such-platform' in err
    assert err.endswith("Or give the observer on the command line: --observer ID (and "
                        "--session K).\n")
    assert not (tmp_path / "data").exists()


def test_a_dialog_that_ends_without_an_answer_is_an_error(monkeypatch):
    from experiment.dialog import DialogError, ask_observer

    monkeypatch.setattr("experiment.dialog.subprocess.run",
                        lambda *a, **k: subprocess.CompletedProcess(a, 0, "", ""))
    with pytest.raises(DialogError, match=r"^PsychoPy's observer dialog ended without an answer; "
                                          r"nothing was run\. Give the observer on the command "
                                          r"line: --observer ID \(and --session K\)\.$"):
        ask_observer(["01"], [1, 2, 3])


def _xdotool(*args) -> str:
    return subprocess.run(["xdotool", *args], capture_output=True, text=True, check=True,
                          timeout=60).stdout


@pytest.mark.window
def test_the_dialog_asks_for_the_observer_and_the_session(study, tmp_path):
    """Types an id that is not in the schedule (asked again, with a note), then 02 and session 2:
    only observer 02's session 2 runs, in the window."""
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed (make test installs it as root)")
    from experiment.dialog import TITLE

    walkers, schedule = study
    settings = write_toml(tmp_path / "window.toml", WINDOW)
    process = subprocess.Popen(
        [sys.executable, "-m", "experiment", "run", "--schedule", str(schedule), "--walkers",
         str(walkers), "--data-dir", str(tmp_path / "data"), "--settings", str(settings),
         "--simulate"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=_env(tmp_path / "home"))
    try:
        def dialog():
            return _xdotool("search", "--sync", "--onlyvisible", "--name", TITLE).split()[0]

        first = dialog()
        _xdotool("windowfocus", "--sync", first)
        _xdotool("type", "--delay", "30", "07")
        _xdotool("key", "Return")
        second = dialog()  # asked again, with the note
        deadline = time.monotonic() + 30
        while second == first and time.monotonic() < deadline:
            time.sleep(0.1)
            second = dialog()
        _save_screenshot(tmp_path / "dialog.png")
        _xdotool("windowfocus", "--sync", second)
        _xdotool("key", "ctrl+a")
        _xdotool("type", "--delay", "30", "02")
        _xdotool("key", "Tab")
        _xdotool("key", "Down", "Down")  # all remaining → 1 → 2
        _xdotool("key", "Return")
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert out.startswith("observer 02, session 2 (from the dialog)\n")
    files = sorted((tmp_path / "data").rglob("*_beh.csv"))
    assert [p.name.split("_task")[0] for p in files] == ["sub-02_ses-2"]
    assert len(read_rows(files[0])) == 3


def _save_screenshot(path: Path) -> None:
    try:
        from PIL import ImageGrab

        ImageGrab.grab(xdisplay=os.environ["DISPLAY"]).save(path)
    except OSError:  # a screenshot is for looking at, not for the test
        pass


@pytest.mark.window
@pytest.mark.parametrize("lab_script", [False, True])
def test_cancel_in_the_dialog_runs_nothing(study, tmp_path, lab_script):
    """Escape in the dialog cancels. With ``lab_script``, the working folder holds a lab's own
    experiment.py (PsychoPy Builder's name for a script): the dialog's child process ran
    ``python -m experiment.dialog``, which looks there first, so the dialog never opened (and the
    message gave advice about Qt). The command is then started as the console script is, without
    the working folder on sys.path (-P)."""
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed (make test installs it as root)")
    from experiment.dialog import TITLE

    cwd, python = ROOT, [sys.executable]
    if lab_script:
        cwd, python = tmp_path / "lab", [sys.executable, "-P"]
        cwd.mkdir()
        (cwd / "experiment.py").write_text("raise SystemExit(\"the lab's experiment.py ran\")\n")
    process = subprocess.Popen(
        [*python, "-m", "experiment", "run", "--schedule", str(study[1]), "--walkers",
         str(study[0]), "--data-dir", str(tmp_path / "data")], cwd=cwd,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp_path / "home"))
    try:
        deadline, window = time.monotonic() + 60, None
        while window is None and process.poll() is None and time.monotonic() < deadline:
            found = subprocess.run(["xdotool", "search", "--onlyvisible", "--name", TITLE],
                                   capture_output=True, text=True).stdout.split()
            window = found[0] if found else time.sleep(0.2)
        if window is not None:
            _xdotool("windowfocus", "--sync", window)
            _xdotool("key", "Escape")
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert err == "Cancelled in the observer dialog; nothing was run.\n", err
    assert process.returncode == 1 and out == ""
    assert not (tmp_path / "data").exists()


# ----------------------------------------------------------------------------------------------
# Screenshots of a pilot's window

@pytest.mark.window
def test_screenshot_saves_the_instructions_and_the_chosen_trials(study, tmp_path):
    """A simulated observer passes the instructions in under a second, so a grab from outside
    catches a blank frame; --screenshot saves what the window showed, from inside it."""
    import numpy as np
    from PIL import Image

    home = tmp_path / "home"
    settings = write_toml(tmp_path / "window.toml", WINDOW)
    shots = tmp_path / "shots"
    result = _run(study, tmp_path / "data", "--settings", str(settings), "--session", "2",
                  "--screenshot", str(shots), "--screenshot-trials", "1,3", home=home,
                  flags=("--simulate",))
    assert result.returncode == 0, result.stderr
    names = ["sub-01_ses-2_instructions.png", "sub-01_ses-2_trial-001.png",
             "sub-01_ses-2_trial-003.png"]
    assert sorted(p.name for p in shots.iterdir()) == names
    assert f"3 screenshot(s) in {shots}: {', '.join(names)}" in result.stdout
    for name in names:
        grey = np.asarray(Image.open(shots / name).convert("L"), dtype=float)
        assert grey.shape == (768, 1024)  # the window, not the screen
        assert (grey > 128).sum() > 50, name  # text, or dots and labels: not a black frame
    # a folder with files is refused before anything runs; so is --screenshot without a window
    result = _run(study, tmp_path / "data2", "--settings", str(settings), "--screenshot",
                  str(shots), home=home, flags=("--simulate",))
    assert result.returncode == 1
    assert f"error: --screenshot {shots} is not empty; screenshots go into a new or empty " \
           "folder." in result.stderr
    assert not (tmp_path / "data2").exists()
    result = _run(study, tmp_path / "data2", "--screenshot", str(tmp_path / "s2"), home=home)
    assert result.returncode == 1 and "--screenshot saves pictures of the window, and " \
                                      "--no-window has none" in result.stderr
    result = _run(study, tmp_path / "data2", "--screenshot", "s", "--screenshot-trials", "0,2",
                  home=home, flags=("--simulate",))
    assert result.returncode == 2 and "argument --screenshot-trials: '0,2' is not a list of " \
                                      "trial numbers (whole numbers from 1" in result.stderr
