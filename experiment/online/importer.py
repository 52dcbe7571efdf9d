"""Online results into the lab's session files (``python -m experiment import-online``).

For every (observer, session) in the results:

1. Every record must belong to the study that ``--schedule``, ``--walkers`` and ``--settings`` give
   (its ``study_id``, :func:`experiment.online.study.compute_study_id`): the same schedule rows and
   seeds, walker set checksums, settings and software version as the export. A record of a study
   exported with another version is refused naming both versions first (install the export's and
   import with it), and saying whether the inputs give the study with that version's number.
2. The session must be a row of the schedule, and every trial must be the plan's
   (:func:`experiment.plan.plan_session`: the same walker and start phase at the same trial number,
   which the seed fixes). The same trial sent twice (JATOS and a download) is taken once; two
   different records of one trial are refused.
3. The trials are written as the lab writes them (:mod:`experiment.datafile`): the session CSV with
   the lab's columns, and the sidecar with the lab's fields plus ``platform = "online"`` and the
   study id. Per sitting (each load of the page that ran trials) the sitting's ``display`` holds
   the browser, the measured refresh and the pixels per degree with how they were found (virtual
   chinrest figures or the settings), and its ``frame_timing`` the lab's frame-timing summary
   (pacing ``requestAnimationFrame``). A Prolific id stays in the raw results: the session files
   name the observer by the schedule's id only. The sittings of one observer must all come from
   one Prolific participant (or none): two people on one schedule row are refused. Trials 1 … k
   are written; if trial k + 1 is missing from the results, the later ones are reported and not
   written (a session file holds its trials in order).

Importing again (JATOS exports pile up, so labs import in batches): a session whose files exist is
compared with what the results would write (:func:`compare_existing`). The same trials and the same
sidecar facts (the walker set's folder and the settings file's name aside: where they were, not what
they were) is skipped with a note; so is a file that already holds these trials and more. Results
that continue the file (its rows and sittings exactly, then more trials) are appended as ``run``
resumes a session: the rows after the file's last one, the sitting's frame-timing summary recorded
again with its new trials, later sittings added; the bytes already written stay. Anything else (a
trial, a sitting or a fact that differs, a lab session of the same name) is refused, naming the
file and what differs: a session file is never overwritten.

Nothing is written until every session has been checked. The observer's lock
(:mod:`experiment.lock`) is held while its sessions are written, so an import never writes beside
an ``experiment run`` of the same observer.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from stimuli import __version__
from stimuli.walkerset import WalkerSet

from ..datafile import (
    check_existing_rows,
    check_no_lone_sidecar,
    make_sidecar,
    open_session_file,
    planned_values,
)
from ..formats.cells import format_cell
from ..formats.checksums import walker_set_facts
from ..formats.frametiming import FrameTimingSummary
from ..formats.schedule import ScheduleRow
from ..formats.session import SESSION_COLUMNS, SessionWriter, session_paths
from ..formats.sidecar import (
    SessionSidecar,
    SidecarError,
    Sitting,
    WalkerSetFacts,
    read_sidecar_document,
    record_frame_timing,
)
from ..lock import lock_observer
from ..plan import SessionPlan, plan_session
from ..runner import RunError, observer_rows
from ..settings import Settings
from .records import ResultsError, read_results
from .study import compute_study_id, walker_set_checksums

logger = logging.getLogger(__name__)

VENDOR_JSON = Path(__file__).with_name("vendor") / "vendor.json"
ONLINE_PACING = "requestAnimationFrame"
"""The pacing of online frames in the frame-timing summary: the browser's animation frames."""

INTEGER_FIELDS = ("session", "sitting", "trial", "rating", "n_frames", "n_dropped", "n_clicks",
                  "n_early_presses", "first_trial", "window_width_px", "window_height_px",
                  "screen_width_px", "screen_height_px")
NUMBER_FIELDS = ("start_phase_rad", "rt_s", "stim_onset_s", "stim_duration_s", "longest_frame_s",
                 "js_ms_median", "js_ms_max", "refresh_hz", "frame_period_s", "px_per_deg",
                 "chinrest_px_per_mm", "chinrest_view_dist_mm", "chinrest_px_per_deg",
                 "chinrest_item_width_px", "device_pixel_ratio")
BOOLEAN_FIELDS = ("simulated", "under_jatos")
TRIAL_REQUIRED = ("observer", "session", "sitting", "trial", "walker_id", "start_phase_rad",
                  "stim_onset_s", "stim_duration_s", "n_frames", "n_dropped", "n_clicks",
                  "simulated", "started_at", "software_version")
SITTING_REQUIRED = ("observer", "session", "sitting", "started_at", "refresh_hz", "frame_period_s",
                    "px_per_deg", "size_method", "user_agent", "simulated")


class OnlineImportError(ValueError):
    """The results cannot be imported as asked; nothing was written."""


def _where(record: dict) -> tuple[str, int]:
    return record.get("_where", ("?", None))


def _fail(record: dict, column: str | None, problem: str):
    path, line = _where(record)
    raise ResultsError(path, problem, line=line, column=column)


def _typed(record: dict) -> dict:
    """The record with numbers, whole numbers and booleans parsed (CSV cells are text)."""
    out = dict(record)
    for key in INTEGER_FIELDS + NUMBER_FIELDS:
        value = out.get(key)
        if value is None:
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            _fail(record, key, f"{value!r} is not a number")
        if not math.isfinite(number):
            _fail(record, key, f"{value!r} is not a finite number")
        if key in INTEGER_FIELDS:
            if number != round(number):
                _fail(record, key, f"{value!r} is not a whole number")
            number = int(number)
        out[key] = number
    for key in BOOLEAN_FIELDS:
        value = out.get(key)
        if isinstance(value, str):
            if value not in ("true", "false"):
                _fail(record, key, f"{value!r} is not true or false")
            out[key] = value == "true"
    return out


def _other_study(record: dict, study_id: str, study_id_of: Callable[[str], str]) -> str:
    """Why a record of another study is refused: first the version, when another exported it.

    ``study_id_of(version)`` is the id the inputs give with that version's number.
    """
    found, version = record.get("study_id"), record.get("software_version")
    if version is None or str(version) == __version__:
        return (f"the record belongs to the online study {found!r}, but --schedule, --walkers and "
                f"--settings give the study {study_id!r}; give the schedule, walker set and "
                "settings the study was exported with")
    inputs = (f"; --schedule, --walkers and --settings are the study's (with version {version} "
              "they give its id)" if study_id_of(str(version)) == found else
              ", with the schedule, walker set and settings the study was exported with")
    return (f"the record comes from the online study {found!r}, exported with eigenwalkers "
            f"{version}, and this is eigenwalkers {__version__}: results are imported with the "
            "version that exported the study (its id includes the version, as another version may "
            "plan the sessions or fill in the settings otherwise). Install eigenwalkers "
            f"{version} (its wheel or a checkout of it, in a venv of its own) and import with "
            f"it{inputs}")


def _check_record(record: dict, study_id: str, n_buttons: int,
                  study_id_of: Callable[[str], str]) -> None:
    kind = record.get("type")
    if kind not in ("sitting", "trial"):
        _fail(record, "type", f"{kind!r} is not a record type ('sitting' or 'trial')")
    if record.get("study_id") != study_id:
        _fail(record, "study_id", _other_study(record, study_id, study_id_of))
    for key in TRIAL_REQUIRED if kind == "trial" else SITTING_REQUIRED:
        if record.get(key) is None:
            _fail(record, key, f"a {kind} record needs a value here")
    if kind == "trial":
        rating = record.get("rating")
        if rating is not None and not 1 <= rating <= n_buttons:
            _fail(record, "rating", f"{rating} is outside the allowed range [1, {n_buttons}]")
        if (rating is None) != (record.get("rt_s") is None):
            _fail(record, "rt_s", "a rating needs its rt_s, and no rating has none")
        for key in ("trial", "n_frames", "sitting"):
            if record[key] < 1:
                _fail(record, key, f"{record[key]} is outside the allowed range [1, inf]")
    elif not record["px_per_deg"] > 0 or not record["frame_period_s"] > 0:
        _fail(record, "px_per_deg", "pixels per degree and the frame period must be positive")


def _same(a: dict, b: dict) -> bool:
    keys = (set(a) | set(b)) - {"_where", "recorded_at"}
    return all(a.get(k) == b.get(k) for k in keys)


def _frame_timing(record: dict, trials: list[dict]) -> FrameTimingSummary:
    """The lab's frame-timing summary of one sitting (pacing ``requestAnimationFrame``)."""
    return FrameTimingSummary.from_trials(
        ONLINE_PACING, record["refresh_hz"],
        [(t["trial"], t["n_frames"], t["n_dropped"], t.get("longest_frame_s") or 0.0)
         for t in trials])


def _sitting_entry(record: dict, trials: list[dict], settings: Settings, software: dict,
                   walker_set: WalkerSetFacts) -> Sitting:
    """The sidecar's entry of one sitting: what the browser measured goes into ``display``."""
    chinrest = {key: record.get(f"chinrest_{key}") for key in
                ("px_per_mm", "view_dist_mm", "px_per_deg", "item_width_px")}
    display = {"mode": "online", "refresh_hz": record["refresh_hz"],
               "frame_period_s": record["frame_period_s"], "pace_to_clock": False,
               "browser": record["user_agent"],
               "device_pixel_ratio": record.get("device_pixel_ratio"),
               "window_size_px": [record.get("window_width_px"), record.get("window_height_px")],
               "screen_size_px": [record.get("screen_width_px"), record.get("screen_height_px")],
               "size": {"method": record["size_method"], "px_per_deg": record["px_per_deg"],
                        "chinrest": chinrest if record["size_method"] == "chinrest" else None},
               "under_jatos": record.get("under_jatos")}
    return Sitting(started_at=record["started_at"], simulated=bool(record["simulated"]),
                   display=display, software=software, walker_set=walker_set,
                   settings_file=settings.source, settings=settings.as_dict(),
                   frame_timing=_frame_timing(record, trials))


class _Session:
    """The checked records of one (observer, session)."""

    def __init__(self, plan: SessionPlan):
        self.plan = plan
        self.trials: dict[int, dict] = {}
        self.sittings: dict[int, dict] = {}

    def add(self, record: dict) -> None:
        table, key = ((self.trials, record["trial"]) if record["type"] == "trial"
                      else (self.sittings, record["sitting"]))
        earlier = table.get(key)
        if earlier is not None and not _same(earlier, record):
            path, line = _where(earlier)
            _fail(record, None, f"observer {record['observer']} session {record['session']} "
                                f"{record['type']} {key} differs from its record in {path}, line "
                                f"{line}; the results disagree")
        table.setdefault(key, record)

    def check_against_plan(self) -> None:
        plan = self.plan
        for number, record in sorted(self.trials.items()):
            if number > len(plan.trials):
                _fail(record, "trial", f"trial {number}, but {plan.describe()} has "
                                       f"{len(plan.trials)} trials")
            planned = plan.trials[number - 1]
            if record["walker_id"] != planned.walker_id or abs(
                    record["start_phase_rad"] - planned.start_phase_rad) > 1e-9:
                _fail(record, "walker_id",
                      f"trial {number} showed {record['walker_id']!r} from phase "
                      f"{record['start_phase_rad']:.6f}, but {plan.describe()} plans "
                      f"{planned.walker_id!r} from {planned.start_phase_rad:.6f}")
            if record["sitting"] not in self.sittings:
                _fail(record, "sitting", f"no sitting record {record['sitting']} of observer "
                                         f"{record['observer']} session {record['session']} in "
                                         "the results")
        kinds = {r["simulated"] for r in self.trials.values()}
        if len(kinds) > 1:
            _fail(next(iter(self.trials.values())), "simulated",
                  "simulated and human answers may not share a session")

    def contiguous(self) -> list[dict]:
        """Trials 1 … k, where k + 1 is the first trial missing."""
        out = []
        while len(out) + 1 in self.trials:
            out.append(self.trials[len(out) + 1])
        return out


def _jspsych_version() -> str | None:
    try:
        return json.loads(VENDOR_JSON.read_text())["jspsych.browser.min.js"]["version"]
    except (OSError, ValueError, KeyError):
        return None


def import_results(results: Sequence[Path | str], schedule: Sequence[ScheduleRow],
                   walker_set: WalkerSet, set_dir: Path | str, settings: Settings,
                   data_dir: Path | str, *,
                   report: Callable[[str], None] = logger.info) -> list[Path]:
    """Write the session files of the online results (see the module docstring).

    Parameters
    ----------
    results : sequence of path-like
        Result files (:func:`experiment.online.records.read_results`).
    schedule, walker_set, set_dir, settings
        Those the study was exported with.
    data_dir : path-like
        Where ``sub-<observer>/`` goes.
    report : callable
        Receives one line of text per session.

    Returns
    -------
    list of Path: the session CSVs written.

    Raises
    ------
    ResultsError
        A results file is malformed or disagrees with the study (names the file and line).
    OnlineImportError
        Nothing to import, or a session file exists.
    """
    checksums = walker_set_checksums(walker_set, set_dir)
    study_id_of = partial(compute_study_id, schedule, settings, checksums)  # by software version
    study_id = study_id_of()  # this install's
    n_buttons = settings.buttons.n_buttons
    sessions: dict[tuple[str, int], _Session] = {}
    participants: dict[str, dict[str, Path | str]] = {}  # observer: Prolific ID -> first file
    n_records = 0
    for path in results:
        for raw in read_results(path):
            record = _typed(raw)
            _check_record(record, study_id, n_buttons, study_id_of)
            n_records += 1
            key = (str(record["observer"]), record["session"])
            if key not in sessions:
                try:
                    row = observer_rows(schedule, key[0], key[1])[0]
                except (RunError, ValueError) as err:
                    _fail(record, "observer", str(err))
                sessions[key] = _Session(plan_session(row, walker_set.ids))
            sessions[key].add(record)
            if record.get("type") == "sitting" and record.get("prolific_pid"):
                participants.setdefault(key[0], {}).setdefault(str(record["prolific_pid"]), path)
    for observer, ids in participants.items():
        if len(ids) > 1:
            raise OnlineImportError(
                f"observer {observer}'s sittings come from {len(ids)} Prolific participants "
                f"({', '.join(f'{pid} in {where}' for pid, where in ids.items())}): one schedule "
                "row is one person, so nothing was written. Import each person's results into "
                "its own --data-dir, and give the second person a free row next time.")
    if not any(s.trials for s in sessions.values()):
        raise OnlineImportError(f"No trial records in {', '.join(map(str, results))} "
                                f"({n_records} records); nothing was written.")
    facts = walker_set_facts(walker_set, set_dir)
    contents = {}
    for key, session in sessions.items():
        session.check_against_plan()
        trials = session.contiguous()
        if trials:
            content = _content(session, trials, settings, facts, study_id)
            contents[key] = (content, compare_existing(data_dir, content))
    written = []
    for observer in sorted({key[0] for key in sessions}):
        with lock_observer(data_dir, observer):  # not while `experiment run` sits this observer
            for key in sorted(k for k in sessions if k[0] == observer):
                if key not in contents:
                    report(f"observer {key[0]} session {key[1]}: no trial 1 in the results; "
                           "nothing written for it.")
                    continue
                content, existing = contents[key]
                path = _write_session(content, existing, data_dir, report)
                if path is not None:
                    written.append(path)
    return written


class _Content:
    """What the results of one session write: the sidecar, and per sitting its entry and rows."""

    def __init__(self, session: _Session, trials: list[dict], sidecar: SessionSidecar,
                 sittings: list[tuple[Sitting, list[dict]]]):
        self.session, self.trials, self.sidecar, self.sittings = session, trials, sidecar, sittings
        self.plan = session.plan
        self.simulated = bool(trials[0]["simulated"])
        started_at = sittings[0][0].started_at
        self.rows = [[format_cell(values.get(c)) for c in SESSION_COLUMNS]
                     for number, (_, records) in enumerate(sittings, 1)
                     for values in (self.values(r, started_at, number) for r in records)]

    def values(self, record: dict, started_at: str, sitting: int) -> dict:
        """The cells of a trial's row (the lab's: ``started_at`` is the session's first sitting's)."""
        values = planned_values(self.plan, record["trial"] - 1, self.simulated)
        values.update(rating=record.get("rating"), rt_s=record.get("rt_s"),
                      stim_onset_s=record["stim_onset_s"],
                      stim_duration_s=record["stim_duration_s"],
                      n_frames=record["n_frames"], n_dropped=record["n_dropped"],
                      started_at=started_at, software_version=record["software_version"],
                      n_clicks=record["n_clicks"], sitting=sitting)
        return values

    def document(self) -> dict:
        """The sidecar's document as the import writes it, every sitting recorded."""
        entries = [replace(entry, settings=None, sitting=number,
                           first_trial=records[0]["trial"]).to_dict()
                   for number, (entry, records) in enumerate(self.sittings, 1)]
        return {**self.sidecar.to_dict(), "sittings": entries}

    def describe(self) -> str:
        return f"observer {self.plan.row.observer} session {self.plan.row.session}"


def _content(session: _Session, trials: list[dict], settings: Settings, facts: WalkerSetFacts,
             study_id: str) -> _Content:
    software = {"eigenwalkers": trials[0]["software_version"], "jspsych": _jspsych_version(),
                "platform": "online"}
    sidecar = replace(make_sidecar(session.plan, settings, software, facts), platform="online",
                      online={"study_id": study_id})
    by_sitting: dict[int, list[dict]] = {}
    for trial in trials:
        by_sitting.setdefault(trial["sitting"], []).append(trial)
    sittings = [(_sitting_entry(session.sittings[n], by_sitting[n], settings, software, facts),
                 by_sitting[n]) for n in sorted(by_sitting)]
    return _Content(session, trials, sidecar, sittings)


LOCATIONS = ("walker_set.path", "settings_file")
"""Sidecar entries that say where the walker set and the settings file were, not what they were
(the study id pins those): an import from another folder of the same set is the same import."""


def _differences(found, expected, where: str = "") -> list[tuple[str, object, object]]:
    """The entries (dotted paths) in which two JSON values differ, locations aside."""
    if where.split("]", 1)[-1].lstrip(".") in LOCATIONS or where in LOCATIONS:
        return []
    if isinstance(found, dict) and isinstance(expected, dict):
        return [d for key in dict.fromkeys([*found, *expected])
                for d in _differences(found.get(key), expected.get(key),
                                      f"{where}.{key}" if where else key)]
    if isinstance(found, list) and isinstance(expected, list) and len(found) == len(expected):
        return [d for k, (a, b) in enumerate(zip(found, expected))
                for d in _differences(a, b, f"{where}[{k}]")]
    return [] if found == expected else [(where, found, expected)]


@dataclass(frozen=True)
class Existing:
    """A session's files as the import found them: ``state`` is 'new' (no file), 'same' (the
    results' trials and sittings), 'more' (these and later trials) or 'continues' (the first
    ``n_rows`` trials and ``n_sittings`` sittings of the results)."""

    state: str
    n_rows: int = 0
    n_sittings: int = 0


def _show(value) -> str:
    return "absent" if value is None else json.dumps(value, ensure_ascii=False)


def compare_existing(data_dir: Path | str, content: _Content) -> Existing:
    """How a session's existing files stand to what the results would write.

    Raises
    ------
    OnlineImportError
        Naming the file and what differs, when the files are not the results' (a lab session, a
        trial or a sitting that differs).
    DataFileError
        A file that cannot be read as a session file (a torn line, another plan).
    """
    csv_path, json_path = session_paths(data_dir, content.plan.row)
    if not csv_path.exists():
        check_no_lone_sidecar(csv_path, json_path)
        return Existing("new")
    rows = check_existing_rows(csv_path, content.plan, content.simulated)
    try:
        found = read_sidecar_document(json_path)
    except (OSError, SidecarError) as err:
        raise OnlineImportError(f"{json_path}: cannot be read as the session's sidecar ({err}); "
                                "nothing was written.") from None
    what = content.describe()
    refused = ("A session file is never overwritten, so nothing was written; import these "
               "results into a new --data-dir to look at them side by side.")
    if found.get("platform") != "online":
        raise OnlineImportError(f"{csv_path}: {what} is there as a lab session (written by run), "
                                f"not imported from the online study. {refused}")
    expected = content.document()
    for k, (a, b) in enumerate(zip(rows, content.rows)):
        if a != b:
            cells = [f"{c} {a[i]!r} in the file, {b[i]!r} in the results"
                     for i, c in enumerate(SESSION_COLUMNS) if a[i] != b[i]]
            raise OnlineImportError(f"{csv_path}, line {k + 2}: {what} was imported before, and "
                                    f"trial {k + 1} differs: {'; '.join(cells)}. {refused}")
    top = _differences({k: v for k, v in found.items() if k != "sittings"},
                       {k: v for k, v in expected.items() if k != "sittings"})
    old, new = found.get("sittings") or [], expected["sittings"]
    for k, (a, b) in enumerate(zip(old, new)):
        grows = (a.get("first_trial") == b.get("first_trial") and k + 1 == min(len(old), len(new))
                 and len(rows) != len(content.rows))
        top += _differences({**a, "frame_timing": None} if grows else a,
                            {**b, "frame_timing": None} if grows else b, f"sittings[{k}]")
    if top:
        key, a, b = top[0]
        more = f" (and {len(top) - 1} more)" if len(top) > 1 else ""
        raise OnlineImportError(f"{json_path}: {what} was imported before, and its sidecar's "
                                f"{key!r} is {_show(a)} in the file but {_show(b)} from the "
                                f"results{more}. {refused}")
    if len(rows) >= len(content.rows):
        return Existing("same" if len(rows) == len(content.rows) else "more", len(rows),
                        len(old))
    return Existing("continues", len(rows), len(old))


def _write_session(content: _Content, existing: Existing, data_dir, report) -> Path | None:
    """Write (or continue) one session's files as ``existing`` found them; None when skipped."""
    plan, n_planned = content.plan, len(content.plan.trials)
    csv_path, json_path = session_paths(data_dir, plan.row)
    n_trials = len(content.trials)
    if existing.state in ("same", "more"):
        extra = existing.n_rows - n_trials
        report(f"{content.describe()}: already imported ({csv_path} holds these {n_trials} "
               f"trials{f' and {extra} more' if extra else ''}, the same sittings); skipped.")
        return None
    if existing.state == "continues" and len(check_existing_rows(
            csv_path, plan, content.simulated)) != existing.n_rows:
        raise OnlineImportError(f"{csv_path}: changed while the results were checked; nothing "
                                "more was written for it. Import again.")
    started_at = content.sittings[0][0].started_at
    timing = []
    for number, (entry, records) in enumerate(content.sittings, 1):
        new = [r for r in records if r["trial"] > existing.n_rows]
        if not new:
            continue
        timing.append(entry.frame_timing.describe())
        if number <= existing.n_sittings:  # the file's last sitting goes on
            with SessionWriter(csv_path) as writer:
                for record in new:
                    writer.append(content.values(record, started_at, number))
            record_frame_timing(json_path, number, entry.frame_timing)
            continue
        file = open_session_file(data_dir, plan, content.sidecar, entry, content.simulated)
        try:
            for record in new:
                file.append(content.values(record, file.started_at, file.sitting))
        finally:
            file.close()
    missing = sorted(set(content.session.trials) - {t["trial"] for t in content.trials})
    note = (f"; trials {', '.join(map(str, missing))} not written: trial {n_trials + 1} is "
            "missing from the results" if missing else "")
    added = (f"trials {existing.n_rows + 1}-{n_trials} added to the {existing.n_rows} imported "
             "before, now " if existing.state == "continues" else "")
    report(f"{content.describe()}: {added}{n_trials} of {n_planned} trials in {csv_path}{note}")
    for line in timing:
        report(f"  {line}")
    return csv_path
