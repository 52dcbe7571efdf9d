"""Online results into the lab's session files (``python -m experiment import-online``).

For every (observer, session) in the results:

1. Every record must belong to the study that ``--schedule``, ``--walkers`` and ``--settings`` give
   (its ``study_id``, :func:`experiment.online.study.compute_study_id`): the same schedule rows and
   seeds, walker set checksums, settings and software version as the export.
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

Nothing is written until every session has been checked, and a session file that exists is never
touched: its session is refused, with a note to import into a new ``--data-dir``. The observer's
lock (:mod:`experiment.lock`) is held while its sessions are written, so an import never writes
beside an ``experiment run`` of the same observer.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from stimuli.walkerset import WalkerSet

from ..datafile import make_sidecar, open_session_file, planned_values
from ..formats.checksums import walker_set_facts
from ..formats.frametiming import FrameTimingSummary
from ..formats.schedule import ScheduleRow
from ..formats.session import session_paths
from ..formats.sidecar import Sitting, WalkerSetFacts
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


def _check_record(record: dict, study_id: str, n_buttons: int) -> None:
    kind = record.get("type")
    if kind not in ("sitting", "trial"):
        _fail(record, "type", f"{kind!r} is not a record type ('sitting' or 'trial')")
    if record.get("study_id") != study_id:
        _fail(record, "study_id",
              f"the record belongs to the online study {record.get('study_id')!r}, but "
              f"--schedule, --walkers and --settings give the study {study_id!r}; give the "
              "schedule, walker set and settings the study was exported with")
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
    study_id = compute_study_id(schedule, settings, checksums)
    n_buttons = settings.buttons.n_buttons
    sessions: dict[tuple[str, int], _Session] = {}
    participants: dict[str, dict[str, Path | str]] = {}  # observer: Prolific ID -> first file
    n_records = 0
    for path in results:
        for raw in read_results(path):
            record = _typed(raw)
            _check_record(record, study_id, n_buttons)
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
    for session in sessions.values():
        session.check_against_plan()
        csv_path, json_path = session_paths(data_dir, session.plan.row)
        if csv_path.exists() or json_path.exists():
            raise OnlineImportError(
                f"{csv_path if csv_path.exists() else json_path} exists; a session file is never "
                "overwritten, so nothing was written. Import into a new --data-dir (or leave out "
                "the results of sessions imported before).")
    facts = walker_set_facts(walker_set, set_dir)
    written = []
    for observer in sorted({key[0] for key in sessions}):
        with lock_observer(data_dir, observer):  # not while `experiment run` sits this observer
            for key in sorted(k for k in sessions if k[0] == observer):
                session = sessions[key]
                trials = session.contiguous()
                if not trials:
                    report(f"observer {key[0]} session {key[1]}: no trial 1 in the results; "
                           "nothing written for it.")
                    continue
                written.append(_write_session(session, trials, data_dir, settings, facts,
                                              study_id, report))
    return written


def _write_session(session: _Session, trials: list[dict], data_dir, settings: Settings,
                   facts: dict, study_id: str, report) -> Path:
    plan = session.plan
    simulated = bool(trials[0]["simulated"])
    software = {"eigenwalkers": trials[0]["software_version"], "jspsych": _jspsych_version(),
                "platform": "online"}
    sidecar = replace(make_sidecar(plan, settings, software, facts), platform="online",
                      online={"study_id": study_id})
    by_sitting: dict[int, list[dict]] = {}
    for trial in trials:
        by_sitting.setdefault(trial["sitting"], []).append(trial)
    file = None
    timing = []
    for number in sorted(by_sitting):
        rows = by_sitting[number]
        entry = _sitting_entry(session.sittings[number], rows, settings, software, facts)
        timing.append(entry.frame_timing.describe())
        file = open_session_file(data_dir, plan, sidecar, entry, simulated)
        try:
            for record in rows:
                index = record["trial"] - 1
                values = planned_values(plan, index, simulated)
                values.update(rating=record.get("rating"), rt_s=record.get("rt_s"),
                              stim_onset_s=record["stim_onset_s"],
                              stim_duration_s=record["stim_duration_s"],
                              n_frames=record["n_frames"], n_dropped=record["n_dropped"],
                              started_at=file.started_at,
                              software_version=record["software_version"],
                              n_clicks=record["n_clicks"], sitting=file.sitting)
                file.append(values)
        finally:
            file.close()
    n_planned = len(plan.trials)
    missing = sorted(set(session.trials) - {t["trial"] for t in trials})
    note = (f"; trials {', '.join(map(str, missing))} not written: trial {len(trials) + 1} is "
            "missing from the results" if missing else "")
    report(f"observer {plan.row.observer} session {plan.row.session}: {len(trials)} of {n_planned} "
           f"trials in {file.csv_path}{note}")
    for line in timing:
        report(f"  {line}")
    return file.csv_path
