"""Running an observer's sessions: one code path for the window and the no-window display.

:func:`run_observer` takes the observer's rows of the schedule, plans each session from its seed,
skips complete sessions, resumes a partial one, and hands every remaining trial to a *display*
(:class:`Display`): the PsychoPy window (:mod:`experiment.window`) or the simulated, instant one
(:mod:`experiment.headless`). Each finished trial's row is written at once
(:mod:`experiment.datafile`). Escape (a display returning None) stops the run after the last finished
trial; running the same command again resumes, with the same walker set and procedure settings (a
resume with others is refused before the display opens).
"""

from __future__ import annotations

import logging
import platform
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Protocol

from stimuli import __version__
from stimuli.walkerset import WalkerSet

from .datafile import (
    SessionFile,
    TornLineError,
    check_existing_rows,
    check_no_lone_sidecar,
    check_resumable,
    make_sidecar,
    open_session_file,
    planned_values,
)
from .formats.checksums import walker_set_facts
from .formats.frametiming import FrameTimingSummary
from .formats.labels import check_bids_label
from .formats.schedule import ScheduleRow
from .formats.session import session_paths
from .formats.sidecar import Sitting, record_frame_timing
from .lock import lock_observer
from .observer import PlannedClick, SimulatedObserver, read_traits
from .plan import SessionPlan, TrialPlan, plan_session
from .settings import Settings

logger = logging.getLogger(__name__)


class RunError(ValueError):
    """The run cannot start as asked (unknown observer, schedule and settings disagree, …).

    ``parameter`` names the argument of :func:`run_observer` whose value is refused ('observer',
    'session'), so that the command line can name its flag; None otherwise.
    """

    def __init__(self, message: str, parameter: str | None = None):
        super().__init__(message)
        self.parameter = parameter


@dataclass(frozen=True)
class TrialOutcome:
    """What a display reports about one finished trial (times on the sitting's clock, s)."""

    rating: int | None
    rt_s: float | None
    stim_onset_s: float
    stim_duration_s: float
    n_frames: int
    n_dropped: int
    n_clicks: int
    longest_frame_s: float
    """The longest interval between two flips from onset to offset (one frame period when no
    frame was late)."""


@dataclass(frozen=True)
class SittingPlan:
    """What one run (a sitting) will show: the sessions still to run, each from its next trial.

    ``sessions`` holds ``(plan, n_done)`` in the order they will run; ``n_sessions`` is the number
    of the observer's sessions in the schedule.
    """

    sessions: tuple[tuple[SessionPlan, int], ...]
    n_sessions: int

    @property
    def first(self) -> SessionPlan:
        return self.sessions[0][0]

    def describe(self) -> str:
        """One sentence for the instruction screen: how many walkers in which sessions.

        E.g. "You will see 30 walkers in each of 3 sessions.", "You will see the remaining 25 of
        the 30 walkers of session 1, then 30 walkers in each of sessions 2 and 3." The parts
        follow the order in which the sessions run; consecutive sessions shown from their first
        trial are said together.
        """
        parts = []
        whole: list[SessionPlan] = []  # consecutive sessions shown from their first trial

        def say_whole() -> None:
            if not whole:
                return
            sizes = {len(p.trials) for p in whole}
            numbers = [str(p.row.session) for p in whole]
            if len(whole) == self.n_sessions:
                where = f"in each of {self.n_sessions} sessions" if len(whole) > 1 else \
                    "in this session"
            elif len(whole) == 1:
                where = f"in session {numbers[0]} of {self.n_sessions}"
            else:
                where = f"in each of sessions {', '.join(numbers[:-1])} and {numbers[-1]}"
            count = f"{sizes.pop()} walkers" if len(sizes) == 1 else "all the walkers"
            parts.append(f"{count} {where}")
            whole.clear()

        for plan, done in self.sessions:
            n = len(plan.trials)
            if done:
                say_whole()
                parts.append(f"the remaining {n - done} of the {n} walkers of session "
                             f"{plan.row.session}")
            else:
                whole.append(plan)
        say_whole()
        return f"You will see {', then '.join(parts)}."


class Display(Protocol):
    """What shows a session: the PsychoPy window or the no-window simulation."""

    mode: str

    def describe(self) -> dict:
        """Facts for the sidecar (mode, refresh rate, pacing, screen)."""

    def instructions(self, sitting: SittingPlan) -> bool:
        """Show the instructions for what this sitting will show; False on Escape."""

    def pause(self, finished: SessionPlan, upcoming: SessionPlan, n_sessions: int) -> bool:
        """The break between sessions; False on Escape."""

    def begin_session(self, plan: SessionPlan, log_path: Path) -> None:
        """Start the session's clock and prepare its walkers; a display that keeps a log (the
        window: PsychoPy's log file) appends to ``log_path``."""

    def end_session(self) -> None:
        """The session ends (also after Escape or an error): close its log."""

    def run_trial(self, plan: SessionPlan, trial: TrialPlan,
                  clicks: list[PlannedClick] | None) -> TrialOutcome | None:
        """Blank, walker, response; None if the observer pressed Escape."""

    def finish(self) -> None:
        """The closing screen."""

    def close(self) -> None:
        """Release the display."""


@dataclass
class SessionResult:
    """How a session of this run ended."""

    plan: SessionPlan
    csv_path: Path
    status: str  # "complete", "already complete", "stopped"
    n_done: int
    n_planned: int
    resumed_at: int | None = None


def software_versions() -> dict[str, str | None]:
    """Versions of eigenwalkers, PsychoPy (installed, not necessarily imported) and Python."""
    def installed(*names):
        for name in names:
            try:
                return version(name)
            except PackageNotFoundError:
                continue
        return None
    return {"eigenwalkers": __version__, "psychopy": installed("psychopy-lib", "psychopy"),
            "python": platform.python_version(), "numpy": installed("numpy")}


def observer_rows(schedule: Sequence[ScheduleRow], observer: str,
                  session: int | None = None) -> list[ScheduleRow]:
    """The observer's schedule rows in session order (only session ``session`` if given)."""
    check_bids_label("observer id", observer)
    rows = [r for r in schedule if r.observer == observer]
    if not rows:
        known = list(dict.fromkeys(r.observer for r in schedule))
        raise RunError(f"Observer {observer!r} is not in the schedule; its observers are "
                       f"{', '.join(known)}.", "observer")
    rows.sort(key=lambda r: r.session)
    if session is not None:
        chosen = [r for r in rows if r.session == session]
        if not chosen:
            raise RunError(f"Observer {observer!r} has sessions "
                           f"{', '.join(str(r.session) for r in rows)} in the schedule, not "
                           f"{session}.", "session")
        return chosen
    return rows


def check_viewpoints(rows: Sequence[ScheduleRow], settings: Settings) -> None:
    allowed = set(settings.design.viewpoints_deg)
    for r in rows:
        if r.viewpoint_deg not in allowed:
            raise RunError(f"The schedule gives observer {r.observer} session {r.session} the "
                           f"viewpoint {r.viewpoint_deg}°, which is not among the settings' "
                           f"viewpoints {sorted(allowed)} ('design.viewpoints_deg').")


def trials_done(data_dir: Path | str, plan: SessionPlan, simulated: bool) -> int:
    """Rows already in the session's file (0 without a file); checks them against the plan."""
    csv_path, json_path = session_paths(data_dir, plan.row)
    if not csv_path.exists():
        check_no_lone_sidecar(csv_path, json_path)
        return 0
    return len(check_existing_rows(csv_path, plan, simulated))


def _row_values(plan: SessionPlan, index: int, outcome: TrialOutcome, file: SessionFile,
                simulated: bool) -> dict:
    values = planned_values(plan, index, simulated)
    values.update(rating=outcome.rating, rt_s=outcome.rt_s, stim_onset_s=outcome.stim_onset_s,
                  stim_duration_s=outcome.stim_duration_s, n_frames=outcome.n_frames,
                  n_dropped=outcome.n_dropped, started_at=file.started_at,
                  software_version=__version__, n_clicks=outcome.n_clicks, sitting=file.sitting)
    return values


def run_observer(schedule: Sequence[ScheduleRow], observer: str, walker_set: WalkerSet,
                 set_dir: Path | str, data_dir: Path | str, settings: Settings,
                 make_display: Callable[[], Display], *, simulate: bool = False,
                 session: int | None = None,
                 on_trial: Callable[[SessionPlan, TrialPlan, TrialOutcome], None] | None = None,
                 report: Callable[[str], None] = logger.info) -> list[SessionResult]:
    """Run an observer's remaining sessions in schedule order.

    Parameters
    ----------
    schedule : sequence of ScheduleRow
        The whole schedule (:func:`experiment.formats.schedule.read_schedule`).
    observer : str
        Observer id.
    walker_set : WalkerSet
        The walkers; every session shows each once.
    set_dir : path-like
        The walker set's folder (for ``latent_traits.csv`` and the sidecar).
    data_dir : path-like
        Where ``sub-<observer>/`` goes.
    settings : Settings
    make_display : callable
        Returns the display; called only if a session remains to be run.
    simulate : bool
        Answer with the simulated observer (rows marked ``simulated``).
    session : int, optional
        Run only this session of the observer.
    on_trial : callable, optional
        Called after each trial's row is on disk.
    report : callable
        Receives one line of text per event worth telling the experimenter.

    Returns
    -------
    list of SessionResult, one per session considered.
    """
    rows = observer_rows(schedule, observer, session)
    check_viewpoints(rows, settings)
    plans = [plan_session(r, walker_set.ids) for r in rows]
    n_sessions = len(observer_rows(schedule, observer))
    with lock_observer(data_dir, observer):  # held for the whole sitting (experiment.lock)
        return _run_sitting(rows, plans, n_sessions, walker_set, set_dir, data_dir, settings,
                            make_display, simulate, session, on_trial, report)


def _run_sitting(rows, plans, n_sessions, walker_set, set_dir, data_dir, settings, make_display,
                 simulate, session, on_trial, report) -> list[SessionResult]:
    observer = rows[0].observer
    results: list[SessionResult] = []
    remaining = []
    n_done = {}
    torn: TornLineError | None = None
    for plan in plans:
        try:
            done = trials_done(data_dir, plan, simulate)
        except TornLineError as err:
            torn = torn or err
            continue
        if done >= len(plan.trials):
            csv_path, _ = session_paths(data_dir, plan.row)
            report(f"Session {plan.row.session} of observer {observer} is already complete "
                   f"({done} trials in {csv_path}).")
            results.append(SessionResult(plan, csv_path, "already complete", done, done))
        else:
            remaining.append(plan)
            n_done[plan.row.session] = done
    if torn is not None:
        hint = ""
        if session is None:
            hint = (f" Observer {observer}'s other unfinished sessions can still be run, one at a "
                    f"time: {', '.join(f'--session {p.row.session}' for p in remaining)}."
                    if remaining else f" Observer {observer}'s other sessions are complete.")
        raise TornLineError(f"{torn}{hint}")
    if not remaining:
        return results

    simulated_observer = None
    if simulate:
        traits = read_traits(set_dir, walker_set.attributes, settings.simulated_observer.trait,
                             rows[0].scale)
        simulated_observer = SimulatedObserver(observer, traits, settings.simulated_observer,
                                               settings.buttons.n_buttons,
                                               settings.timing.stimulus_s)
    sidecar_common = {"software": software_versions(),
                      "walker_set": walker_set_facts(walker_set, set_dir)}
    for plan in remaining:  # refuse a resume with other walkers or settings before the window opens
        check_resumable(data_dir, plan, make_sidecar(plan, settings, sidecar_common["software"],
                                                     sidecar_common["walker_set"]), simulate)
    display = make_display()
    try:
        sitting = SittingPlan(tuple((p, n_done[p.row.session]) for p in remaining), n_sessions)
        if not display.instructions(sitting):
            report("Stopped by Escape at the instructions; nothing was recorded.")
            return results
        for number, plan in enumerate(remaining):
            if number > 0 and not display.pause(remaining[number - 1], plan, n_sessions):
                report("Stopped by Escape during the break.")
                break
            result = _run_session(plan, display, data_dir, settings, sidecar_common,
                                  simulated_observer, on_trial, report)
            results.append(result)
            if result.status == "stopped":
                break
        else:
            display.finish()
    finally:
        display.close()
    return results


def frame_timing(display: Display, trials) -> FrameTimingSummary:
    """The frame-timing summary of a sitting's trials on ``display`` (see
    :class:`experiment.formats.frametiming.FrameTimingSummary`)."""
    facts = display.describe()
    pacing = ("virtual" if facts.get("mode") == "no-window" else
              "clock" if facts.get("pace_to_clock") else "vsync")
    return FrameTimingSummary.from_trials(pacing, facts["refresh_hz"], trials)


def _run_session(plan: SessionPlan, display: Display, data_dir, settings: Settings,
                 common: dict, simulated_observer: SimulatedObserver | None, on_trial,
                 report) -> SessionResult:
    simulated = simulated_observer is not None
    sitting = Sitting(started_at=datetime.now().astimezone().isoformat(timespec="seconds"),
                      simulated=simulated, display=display.describe(),
                      software=common["software"], walker_set=common["walker_set"],
                      settings_file=settings.source, settings=settings.as_dict())
    sidecar = make_sidecar(plan, settings, common["software"], common["walker_set"])
    file = open_session_file(data_dir, plan, sidecar, sitting, simulated)
    first = file.n_done
    n = len(plan.trials)
    if first:
        report(f"Resuming session {plan.row.session} of observer {plan.row.observer} at trial "
               f"{first + 1} of {n} ({first} trials already in {file.csv_path}); same order, "
               f"same seed {plan.row.seed}.")
        if file.changed_settings:
            report(f"Note: this sitting's computer settings differ from the first sitting's: "
                   f"{'; '.join(file.changed_settings)}. They do not change what the observer "
                   f"sees (sizes are in degrees of visual angle) and are recorded with this "
                   f"sitting in {file.json_path.name}.")
    else:
        report(f"Session {plan.row.session} of observer {plan.row.observer}: {n} trials (at "
               f"least {settings.timing.least_duration(n)}), scale {plan.row.scale}, viewpoint "
               f"{plan.row.viewpoint_deg}°, writing {file.csv_path}")
    status = "complete"
    timing = []  # (trial, n_frames, n_dropped, longest_frame_s) of this sitting's trials
    try:
        display.begin_session(plan, file.csv_path.with_suffix(".log"))
        for index in range(first, n):
            trial = plan.trials[index]
            clicks = None
            if simulated_observer is not None:
                clicks = simulated_observer.clicks(trial.walker_id, plan.first_on_left,
                                                   plan.row.seed, trial.trial)
            outcome = display.run_trial(plan, trial, clicks)
            if outcome is None:
                status = "stopped"
                report(f"Stopped by Escape after {file.n_done} of {n} trials; they are saved in "
                       f"{file.csv_path}. Run the same command again to resume.")
                break
            file.append(_row_values(plan, index, outcome, file, simulated))
            timing.append((trial.trial, outcome.n_frames, outcome.n_dropped,
                           outcome.longest_frame_s))
            if on_trial is not None:
                on_trial(plan, trial, outcome)
    finally:
        display.end_session()
        file.close()
    if status == "complete":
        report(f"Session {plan.row.session} of observer {plan.row.observer} complete: "
               f"{file.n_done} trials in {file.csv_path}")
    summary = frame_timing(display, timing)
    if timing and summary.pacing != "virtual":  # the no-window display shows no frames
        record_frame_timing(file.json_path, file.sitting, summary)
        report(summary.describe())
    return SessionResult(plan, file.csv_path, status, file.n_done, n,
                         resumed_at=first + 1 if first else None)
