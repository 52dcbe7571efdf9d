"""Command line of the experiment: ``python -m experiment {schedule,run} …``."""

from __future__ import annotations

import argparse
import os
import secrets
import sys
import time
from pathlib import Path

from stimuli import __version__
from stimuli.cliutils import CommandError, command_parser, run_command, seed, setup_logging, whole_number
from stimuli.outputs import check_not_an_input, check_output_file
from stimuli.walkerset import WalkerSetError, read_walker_set

from .datafile import DataFileError
from .extras import install_hint
from .formats.labels import check_bids_label, parse_scales
from .formats.schedule import ScheduleError, read_schedule, write_schedule
from .observer import TraitError
from .runner import RunError, observer_rows, run_observer
from .schedule import MAX_OBSERVERS, balance_notes, balance_table, id_list, make_schedule
from .settings import SettingsError, load_settings

NO_DISPLAY_HINT = ("Run the command under a virtual display (xvfb-run -a eigenwalkers "
                   "run …), or let a simulated observer answer without a window (--simulate "
                   "--no-window).")


def check_schedule_out(path: Path, settings: str | None = None) -> None:
    """Refuse a schedule file that exists, is an input, or whose folder does not exist."""
    check_output_file(path, inputs=(settings,), kind="a schedule", make_folder=False)


def check_data_dir(path: Path, inputs=()) -> None:
    """Refuse a data folder that is a file, cannot be made (it is made when needed), or is or lies
    inside an input (the walker set, say)."""
    if path.exists() and not path.is_dir():
        raise CommandError(f"--data-dir {path} is a file, not a folder; give the study's data "
                           "folder (it is made if it does not exist).")
    check_not_an_input(path, inputs, flag="--data-dir")
    if path.exists():
        return
    existing = next(p for p in (path.absolute(), *path.absolute().parents) if p.exists())
    if not existing.is_dir():
        raise CommandError(f"--data-dir {path} cannot be made: {existing} is a file, not a "
                           "folder.")


def window_display(settings, walker_set, simulated: bool, profile=None, on_event=None):
    """Open the PsychoPy window display (``profile``: the --monitor profile the settings' monitor
    came from; ``on_event``: its hook, e.g. the screenshots'); without a display, a CommandError
    that says what to do."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise CommandError(f"Cannot open the PsychoPy window: no display (DISPLAY is not set). "
                           f"{NO_DISPLAY_HINT}")
    try:
        from .window import WindowDisplay  # imports PsychoPy, which connects to the display

        return WindowDisplay(settings, walker_set, simulated=simulated, profile=profile,
                             on_event=on_event)
    except ImportError as err:
        raise CommandError(f"Cannot open the PsychoPy window: {err}. {install_hint()}.") from None
    except Exception as err:
        if type(err).__name__ != "NoSuchDisplayException":  # pyglet's; its module varies
            raise
        raise CommandError(f"Cannot open the PsychoPy window: no display (cannot connect to the "
                           f"display {os.environ.get('DISPLAY')!r}). {NO_DISPLAY_HINT}") from None


def trial_list(text: str) -> tuple[int, ...]:
    """An argparse type: trial numbers ≥ 1, comma-separated ('1,5')."""
    try:
        numbers = tuple(int(part) for part in text.split(","))
    except ValueError:
        numbers = ()
    if not numbers or min(numbers) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of trial numbers (whole "
                                         "numbers from 1, comma-separated, e.g. '1,5')")
    return numbers


def cmd_schedule(args: argparse.Namespace) -> int:
    scales = parse_scales(args.scales)
    settings = load_settings(args.settings)
    out = Path(args.out)
    check_schedule_out(out, args.settings)
    seed = args.seed if args.seed is not None else secrets.randbelow(2**31)
    rows = make_schedule(args.observers, scales, settings.design.viewpoints_deg, seed=seed,
                         counterbalance_labels=args.counterbalance_labels)
    try:
        write_schedule(rows, out)
    except FileExistsError:
        raise
    except OSError as err:
        raise CommandError(f"{out}: cannot write the schedule ({err.strerror}).") from None
    n_observers = len({r.observer for r in rows})
    print(f"wrote {out}: {n_observers} observer(s) × {len(settings.design.viewpoints_deg)} "
          f"sessions, schedule seed {seed} (--seed {seed} makes the same schedule again)")
    for line in balance_table(rows) + balance_notes(rows, scales):
        print(line)
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    if args.no_window and not args.simulate:
        raise CommandError("--no-window runs without a screen, so nobody could answer: use it "
                           "together with --simulate.")
    if args.no_window and args.screenshot is not None:
        raise CommandError("--screenshot saves pictures of the window, and --no-window has none: "
                           "leave out --no-window (a pilot under Xvfb: xvfb-run -a -s '-screen 0 "
                           "WIDTHxHEIGHTx24' …).")
    if args.all_observers and not args.no_window:
        raise CommandError("--all-observers runs every observer of the schedule in turn, which "
                           "only the simulated observer can: use it with --simulate --no-window.")
    if args.observer is not None:
        check_bids_label("observer id", args.observer)
    elif args.all_observers:
        pass
    elif args.no_window:
        raise CommandError("--observer ID is needed with --no-window (without a window there is "
                           "no dialog to ask for it).")
    elif sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise CommandError("--observer ID is needed: PsychoPy's observer dialog cannot open "
                           f"without a display (DISPLAY is not set). {NO_DISPLAY_HINT}")
    data_dir = Path(args.data_dir)
    check_data_dir(data_dir, (args.walkers, args.schedule, args.settings))
    if args.screenshot is not None:
        check_not_an_input(args.screenshot, (args.walkers, args.schedule, args.settings,
                                             args.data_dir), flag="--screenshot", folder=True)
    settings = load_settings(args.settings)
    profile = None
    if args.monitor is not None:
        from .monitor import apply_monitor_profile, read_monitor_profile

        profile = read_monitor_profile(args.monitor)
        settings, line = apply_monitor_profile(settings, profile)
        print(line)
    schedule = read_schedule(args.schedule)
    if args.all_observers:
        return _run_all_observers(args, schedule, data_dir, settings)
    if args.observer is None:
        from .dialog import ask_observer

        answer = ask_observer(list(dict.fromkeys(r.observer for r in schedule)),
                              sorted({r.session for r in schedule}), args.session)
        if answer is None:
            print("Cancelled in the observer dialog; nothing was run.", file=sys.stderr)
            return 1
        args.observer, args.session = answer
        print(f"observer {args.observer}, "
              f"{'all remaining sessions' if args.session is None else f'session {args.session}'}"
              " (from the dialog)")
    try:  # refused with the flag and the schedule named, before the walkers are read
        observer_rows(schedule, args.observer, args.session)
    except RunError as err:
        if err.parameter is None:
            raise
        value = args.observer if err.parameter == "observer" else args.session
        raise CommandError(f"--{err.parameter} {value}: {str(err).rstrip('.')} (schedule "
                           f"{args.schedule}).") from None
    walker_set = read_walker_set(args.walkers)

    if args.no_window:
        from .headless import HeadlessDisplay

        def make_display():
            return HeadlessDisplay(settings)
    else:
        hook, shots = None, []
        if args.screenshot is not None:
            from .screenshots import check_screenshot_dir, screenshot_hook

            hook = screenshot_hook(check_screenshot_dir(args.screenshot), args.observer,
                                   args.screenshot_trials, shots)

        def make_display():
            return window_display(settings, walker_set, args.simulate, profile, hook)

    started = time.monotonic()
    results = run_observer(schedule, args.observer, walker_set, args.walkers, data_dir, settings,
                           make_display, simulate=args.simulate, session=args.session,
                           report=print)
    stopped = any(r.status == "stopped" for r in results)
    done = sum(r.status == "complete" for r in results)
    print(f"observer {args.observer}: {done} session(s) finished in this run"
          f"{', stopped early' if stopped else ''} ({time.monotonic() - started:.1f} s)")
    if args.screenshot is not None and not args.no_window:
        print(f"{len(shots)} screenshot(s) in {args.screenshot}"
              + (f": {', '.join(p.name for p in shots[:4])}{', …' if len(shots) > 4 else ''}"
                 if shots else ""))
    return 0


def _run_all_observers(args: argparse.Namespace, schedule, data_dir: Path, settings) -> int:
    """``run --all-observers --simulate --no-window``: each observer of the schedule in turn, as
    ``run --observer ID`` would run them (the same files, the same seeds, one lock at a time)."""
    from .headless import HeadlessDisplay

    observers = list(dict.fromkeys(r.observer for r in schedule))
    if args.session is not None:
        observers = [o for o in observers if any(r.observer == o and r.session == args.session
                                                 for r in schedule)]
        if not observers:
            raise CommandError(f"--session {args.session}: no observer of the schedule "
                               f"{args.schedule} has that session.")
    from .datafile import DataFileError
    from .lock import ObserverLockedError

    walker_set = read_walker_set(args.walkers)
    started, done, stopped, refused = time.monotonic(), 0, False, []
    for observer in observers:
        try:
            results = run_observer(schedule, observer, walker_set, args.walkers, data_dir,
                                   settings, lambda: HeadlessDisplay(settings), simulate=True,
                                   session=args.session, report=print)
        except (DataFileError, ObserverLockedError) as err:  # one observer's files: go on
            print(f"error: observer {observer}: {err}", file=sys.stderr)
            refused.append(observer)
            continue
        done += sum(r.status == "complete" for r in results)
        stopped = stopped or any(r.status == "stopped" for r in results)
    print(f"{len(observers)} observer(s): {done} session(s) finished in this run"
          f"{', some stopped early' if stopped else ''} ({time.monotonic() - started:.1f} s)")
    if refused:
        print(f"error: {len(refused)} observer(s) not run to the end because of their files (the "
              f"messages above): {id_list(refused)}; the others ran. Deal with those files as "
              "the messages say, then run --all-observers again (finished sessions are "
              "skipped).", file=sys.stderr)
        return 1
    return 0


def cmd_settings(args: argparse.Namespace) -> int:
    from stimuli.files import write_text

    from .settings import DEFAULT_SETTINGS_PATH

    text = DEFAULT_SETTINGS_PATH.read_text(encoding="utf-8")
    if args.out is None:
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    check_output_file(out, kind="a settings file", make_folder=False)
    try:
        write_text(out, text)
    except FileExistsError:
        raise
    except OSError as err:
        raise CommandError(f"--out {out}: cannot write the settings file ({err.strerror}).") from None
    print(f"wrote {out}: every setting with its default and what it means. Keep the keys you "
          f"change (describe the lab's [monitor]), delete the others, and give it to schedule, "
          f"run and export-online as --settings {out}.")
    return 0


def cmd_export_bids(args: argparse.Namespace) -> int:
    from .bids import export_bids

    notes: list[str] = []
    sessions = export_bids(args.data_dir, args.out, name=args.name, authors=args.author,
                           walkers=args.walkers, report=notes.append)
    observers = {s.observer for s in sessions}
    print(f"wrote {args.out}: {len(sessions)} session(s) of {len(observers)} observer(s), "
          f"{sum(s.n_trials for s in sessions)} trials, as BIDS behavioural data "
          f"(dataset_description.json, participants.tsv, sub-*/ses-*/beh/*_beh.tsv and .json)")
    for line in notes:
        print(line)
    for session in sessions:
        if session.torn_line is not None:
            print(f"torn line: {session.source}, line {session.torn_line}: incomplete (a crash "
                  "while it was written), left out")
        if not session.has_sidecar:
            print(f"no sidecar: {session.source}: its columns are described from the session "
                  "format")
    print(f"The session files in {args.data_dir} stay the primary record; nothing there changed.")
    return 0


def cmd_export_online(args: argparse.Namespace) -> int:
    from stimuli.checks import ParameterError

    from .online.export import export_study
    from .online.participants import ParticipantMapError, read_participant_map
    from .online.study import build_study, check_completion_url

    check_not_an_input(args.out, (args.schedule, args.walkers, args.settings, args.participants),
                       folder=True)
    settings = load_settings(args.settings)
    schedule = read_schedule(args.schedule)
    walker_set = read_walker_set(args.walkers)
    participants = None
    if args.participants is not None:
        try:
            participants = read_participant_map(args.participants, (r.observer for r in schedule))
        except ParticipantMapError as err:
            raise CommandError(f"--participants {err}") from None
    try:
        check_completion_url(args.completion_url)
    except ParameterError as err:
        raise CommandError(err.naming("--completion-url")) from None
    try:
        study = build_study(schedule, walker_set, args.walkers, settings, participants,
                            args.completion_url)
    except ValueError as err:
        raise CommandError(f"--schedule {args.schedule}: {err}") from None
    try:
        out = export_study(args.out, study)
    except (FileExistsError, FileNotFoundError) as err:
        raise CommandError(f"--out: {err}") from None
    simulated = "" if study["sessions"][0]["simulated_clicks"] is not None else (
        " (no trait for the simulated observer: ?simulate=1 clicks the buttons in turn)")
    longest = max(len(s["trials"]) for s in study["sessions"])
    print(f"wrote {out}: study {study['study_id']}, {len(study['observers'])} observer(s), "
          f"{len(study['sessions'])} session(s) of {len(walker_set)} walkers (each at least "
          f"{settings.timing.least_duration(longest)}){simulated}")
    print(f"open {out / 'index.html'}?observer={study['observers'][0]} in a browser, or put the "
          f"folder on a web host or JATOS ({out / 'README.txt'} says how)")
    if participants is not None:
        print(f"{len(participants)} Prolific participant(s) mapped to their observers: give "
              "Prolific the link .../index.html?PROLIFIC_PID={{%PROLIFIC_PID%}}")
    return 0


def cmd_import_online(args: argparse.Namespace) -> int:
    from .online.importer import import_results

    check_data_dir(Path(args.data_dir))
    settings = load_settings(args.settings)
    schedule = read_schedule(args.schedule)
    walker_set = read_walker_set(args.walkers)
    written = import_results(args.results, schedule, walker_set, args.walkers, settings,
                             args.data_dir, report=print)
    print(f"imported {len(written)} session file(s) into {args.data_dir}")
    return 0


def build_parser(prog: str = "python -m experiment") -> argparse.ArgumentParser:
    parser, commands = command_parser(
        prog,
        "The point-light walker rating experiment: schedules and observer sessions.",
        __version__)

    schedule = commands.add_parser(
        "schedule", help="write a counterbalanced schedule of observers and sessions",
        description="Split N observers between the scales, give each one session per viewpoint "
                    "in a counterbalanced order (Latin squares of all orders), optionally "
                    "alternate the label sides, and give every session its own seed. Writes one "
                    "row per observer and session.")
    schedule.add_argument("--observers", type=whole_number(1, MAX_OBSERVERS), required=True,
                          metavar="N",
                          help="number of observers (ids 01, 02, …)")
    schedule.add_argument("--scales", required=True, metavar="LIST",
                          help="comma-separated scales, e.g. 'happy:sad,nervous:relaxed'")
    schedule.add_argument("--out", required=True, metavar="CSV", help="new schedule file")
    schedule.add_argument("--seed", type=seed, metavar="S",
                          help="seed of the schedule (default: random, printed)")
    schedule.add_argument("--counterbalance-labels", action="store_true",
                          help="alternate which pole is on the left within each scale")
    schedule.add_argument("--settings", metavar="TOML",
                          help="settings file (its design.viewpoints_deg; default 0, 30, 90)")
    schedule.set_defaults(func=cmd_schedule)

    run = commands.add_parser(
        "run", help="run an observer's remaining sessions",
        description="Run the observer's sessions of the schedule in order: instructions, each "
                    "session, a break between sessions. A session that was interrupted resumes "
                    "where it stopped, with the same walker set and procedure settings (monitor "
                    "and screen settings may change); complete sessions are skipped. Escape stops "
                    "cleanly.")
    run.add_argument("--schedule", required=True, metavar="CSV",
                     help="the study's schedule (from 'eigenwalkers schedule'): the "
                          "observer's rows give the sessions' scales, viewpoints and seeds")
    who = run.add_mutually_exclusive_group()
    who.add_argument("--observer", metavar="ID",
                     help="observer id (e.g. 01); without it PsychoPy's dialog asks for the "
                          "observer and the session")
    who.add_argument("--all-observers", action="store_true",
                     help="with --simulate --no-window: every observer of the schedule in turn, "
                          "in this one process (a pilot of a large study)")
    run.add_argument("--walkers", required=True, metavar="SET_DIR", help="walker set folder")
    run.add_argument("--data-dir", required=True, metavar="DIR",
                     help="data folder (sub-<observer>/ is made inside)")
    run.add_argument("--settings", metavar="TOML", help="settings overriding the defaults")
    run.add_argument("--simulate", action="store_true",
                     help="a simulated observer answers (rows marked simulated)")
    run.add_argument("--no-window", action="store_true",
                     help="with --simulate: no PsychoPy window, no real-time waiting")
    run.add_argument("--session", type=whole_number(1), metavar="K",
                     help="run only the observer's session K")
    run.add_argument("--monitor", metavar="NAME",
                     help="use the monitor saved as NAME in PsychoPy's Monitor Center (its width, "
                          "distance and pixels replace the [monitor] defaults)")
    run.add_argument("--screenshot", metavar="DIR",
                     help="save PNG pictures of the window into DIR (new or empty): each "
                          "sitting's instruction screen and the first walker frame of the trials "
                          "--screenshot-trials names")
    run.add_argument("--screenshot-trials", type=trial_list, default=(1,), metavar="LIST",
                     help="with --screenshot: the trials to save, e.g. '1,5' (default 1)")
    run.set_defaults(func=cmd_run)

    settings = commands.add_parser(
        "settings", help="write the default settings file, every key documented",
        description="Write the session settings with their defaults and what each key means (the "
                    "package's default_settings.toml), as a start for the lab's own file: keep "
                    "the keys you change and give the file to schedule, run and export-online "
                    "with --settings.")
    settings.add_argument("--out", metavar="TOML",
                          help="new settings file (default: print it)")
    settings.set_defaults(func=cmd_settings)

    export = commands.add_parser(
        "export-online", help="write the study as a jsPsych web page (a static folder)",
        description="Write a self-contained static folder that runs the schedule's sessions in a "
                    "web browser with jsPsych: from a file URL, any static web host, or JATOS. The "
                    "same plan (trial order, start phases), walkers and settings as 'run'; the "
                    "[online] settings say how degrees become pixels (virtual chinrest or a fixed "
                    "px_per_deg). Its README.txt says how to run it and get the results back.")
    export.add_argument("--schedule", required=True, metavar="CSV",
                        help="the schedule (eigenwalkers schedule): its observers and "
                             "sessions")
    export.add_argument("--walkers", required=True, metavar="SET_DIR", help="walker set folder")
    export.add_argument("--out", required=True, metavar="DIR", help="new (or empty) folder")
    export.add_argument("--settings", metavar="TOML", help="settings overriding the defaults")
    export.add_argument("--participants", metavar="CSV",
                        help="for a static host with Prolific: PROLIFIC_PID,observer, one row per "
                             "participant (the page takes the row of the PROLIFIC_PID in its "
                             "link; it carries only their SHA-256 digests)")
    export.add_argument("--completion-url", metavar="URL",
                        help="off JATOS, the end screen's link back to the recruiter after the "
                             "download, e.g. https://app.prolific.com/submissions/complete?cc=CODE")
    export.set_defaults(func=cmd_export_online)

    imp = commands.add_parser(
        "import-online", help="turn online results into session files",
        description="Read JATOS result files (or the CSV files the page offers for download) and "
                    "write each session as the lab does: a session CSV and its JSON sidecar under "
                    "DATA_DIR/sub-<observer>/, with platform 'online' and the observer's screen as "
                    "measured. The results are checked against the export's schedule, walker set "
                    "and settings (give the same --schedule, --walkers and --settings). Import "
                    "again as results pile up: a session imported before is skipped, one that "
                    "has more trials now is continued (appended, as run resumes), one that "
                    "differs is refused; a session file is never overwritten.")
    imp.add_argument("results", nargs="+", metavar="RESULTS",
                     help="JATOS result data (.txt), a JATOS results archive (.zip/.jrzip), or a "
                          "downloaded .csv")
    imp.add_argument("--schedule", required=True, metavar="CSV",
                     help="the schedule the study was exported with")
    imp.add_argument("--walkers", required=True, metavar="SET_DIR", help="walker set folder")
    imp.add_argument("--settings", metavar="TOML", help="the settings of the export")
    imp.add_argument("--data-dir", required=True, metavar="DIR",
                     help="data folder (sub-<observer>/ is made inside)")
    imp.set_defaults(func=cmd_import_online)

    bids = commands.add_parser(
        "export-bids", help="copy a study's session files as a BIDS dataset",
        description="Write every session file under DATA_DIR as BIDS behavioural data into a new "
                    "folder: sub-*/ses-*/beh/*_beh.tsv (n/a for empty cells) with JSON sidecars "
                    "that describe each column, participants.tsv, dataset_description.json, a "
                    "README and the walker set under stimuli/walkers. The session files are not "
                    "changed; they stay the primary record.")
    bids.add_argument("data_dir", metavar="DATA_DIR", help="the study's data folder (--data-dir "
                                                           "of 'run')")
    bids.add_argument("--out", required=True, metavar="BIDS_DIR",
                      help="new or empty folder outside DATA_DIR")
    bids.add_argument("--name", metavar="TEXT",
                      help="the dataset's name (default: 'Ratings of point-light walkers (DATA_DIR)')")
    bids.add_argument("--author", action="append", metavar="NAME",
                      help="an author of the dataset (repeat for each, in order)")
    bids.add_argument("--walkers", metavar="SET_DIR",
                      help="the walker set the sessions showed, copied to stimuli/walkers so that "
                           "walker_id resolves (default: the folder the sidecars record, if it "
                           "still holds those walkers)")
    bids.set_defaults(func=cmd_export_bids)
    return parser


def main(argv: list[str] | None = None, *, prog: str = "python -m experiment") -> int:
    """Run the command line (``prog`` names it in messages); returns the exit status."""
    args = build_parser(prog).parse_args(argv)
    setup_logging(args.verbose)
    interrupted = ("interrupted: every finished trial is saved; run the same command again to "
                   "resume." if args.command == "run" else "interrupted.")
    from .online.importer import OnlineImportError
    from .online.records import ResultsError

    return run_command(args, (ScheduleError, SettingsError, DataFileError, RunError, TraitError,
                              WalkerSetError, ResultsError, OnlineImportError),
                       interrupted=interrupted)
