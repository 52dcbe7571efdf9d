"""Session data files as the runner keeps them: new sessions, resumed sessions, and the checks that
keep the data safe.

The files' formats (name, columns, cells, sidecar) are :mod:`experiment.formats`; this module
decides when they are written. Rules that keep the data safe:

- The CSV appears at once with its whole header (written to a temporary file, then hard-linked into
  place, which fails if the name exists), and every trial's row is appended, flushed and fsync'ed as
  the trial ends: a crash loses at most the trial in progress.
- A second run of a session resumes it: the existing rows are checked against the plan (schedule row,
  seed, trial order) and the remaining trials are appended. The bytes already written are never
  touched. A file that disagrees with the plan or has more rows than planned is refused with a
  message; nothing is written then.
- A file whose last line is incomplete (a crash while the row was being written) cannot be resumed:
  rows appended after it would be misread, and the file is never rewritten. It is refused with a
  message that says so; the analysis reads its complete rows as an incomplete session (out of the
  averages). Moving the file and its sidecar out of the data folder lets the session run again.
- The sidecar (same stem, ``.json``) describes every column and records the settings, software
  versions, schedule row, walker set, ``n_trials_planned`` and the walker ids in presentation order.
  It is written just after the CSV's header; a resume adds an entry to its ``sittings`` list
  (written to a temporary file and renamed, so that it is never half-written). Every sitting records
  the walker set it showed. A sidecar is never replaced while its CSV is missing (the CSV was moved
  or deleted): that is refused, so that a moved data file keeps its description. A CSV without
  trials and without a sidecar (a crash between the two writes) gets its sidecar and starts at
  trial 1; nothing is lost then.
- A resume must show the same walkers with the same procedure: the walker set's checksums
  (the trajectories, which the session pins; see :mod:`experiment.formats.checksums`) and every
  setting that defines the procedure (``experiment.settings.defines_procedure``) must be those of
  the first sitting, or the resume is refused and nothing is written. Monitor, screen and pacing
  settings may differ (a session may resume on another computer); the sitting then records its own
  settings and the keys that changed.
"""

from __future__ import annotations

import csv
import io
import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from stimuli.files import read_text

from .formats.cells import format_cell
from .formats.session import (
    COLUMN_DESCRIPTIONS,
    LINE_END,
    SESSION_COLUMNS,
    SessionWriter,
    create_session_csv,
    session_paths,
)
from .formats.sidecar import (
    SessionSidecar,
    SidecarError,
    Sitting,
    WalkerSetFacts,
    append_sitting,
    read_sidecar_document,
    write_sidecar,
)
from .plan import SessionPlan
from .settings import defines_procedure, setting_differences, show_value

logger = logging.getLogger(__name__)


class DataFileError(ValueError):
    """An existing session file cannot be resumed; the message names the file and the problem."""


class TornLineError(DataFileError):
    """A session file's last line is incomplete: the session cannot be resumed."""


def planned_values(plan: SessionPlan, trial_index: int, simulated: bool) -> dict[str, Any]:
    """The cells of a row that follow from the plan (``PLANNED_COLUMNS``)."""
    row, trial = plan.row, plan.trials[trial_index]
    return {"observer": row.observer, "scale": str(row.scale), "session": row.session,
            "viewpoint_deg": row.viewpoint_deg, "trial": trial.trial,
            "walker_id": trial.walker_id, "left_label": row.left_label,
            "right_label": row.right_label, "seed": row.seed, "simulated": simulated,
            "start_phase_rad": trial.start_phase_rad}


@dataclass
class SessionFile:
    """An open session file: where it is, how many trials it holds, and the writer for more rows.

    Use :func:`open_session_file`; then :meth:`append` one row per finished trial and
    :meth:`close`.
    """

    csv_path: Path
    json_path: Path
    n_planned: int
    n_done: int
    sitting: int
    started_at: str
    changed_settings: tuple[str, ...] = ()
    """Computer settings (monitor, screen, pacing) that differ from the first sitting's, as
    ``'key old → new'``."""
    _writer: SessionWriter | None = None

    @property
    def complete(self) -> bool:
        return self.n_done >= self.n_planned

    def append(self, values: dict[str, Any]) -> None:
        """Append one trial's row; it is on disk (flushed and fsync'ed) when this returns."""
        if self._writer is None:
            self._writer = SessionWriter(self.csv_path)
        self._writer.append(values)
        self.n_done += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _new_session(csv_path: Path, json_path: Path, plan: SessionPlan, sidecar: SessionSidecar,
                 first: Sitting) -> SessionFile:
    try:
        csv_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DataFileError(f"{csv_path.parent}: cannot be made as the observer's folder of "
                            f"session files ({err.strerror}).") from None
    create_session_csv(csv_path)
    write_sidecar(json_path, replace(sidecar, sittings=(first,)))
    return SessionFile(csv_path, json_path, len(plan.trials), 0, 1, first.started_at)


def check_existing_rows(csv_path: Path, plan: SessionPlan, simulated: bool) -> list[list[str]]:
    """The rows of an existing session file, after checking them against the plan.

    Raises
    ------
    TornLineError
        If the last line is incomplete (the session cannot be resumed).
    DataFileError
        On a wrong header, too many rows, or a cell that disagrees with the plan.
    """
    try:
        text = read_text(csv_path)
    except UnicodeDecodeError as err:
        raise DataFileError(f"{csv_path}: is not UTF-8 text ({err.reason} at byte {err.start}); "
                            "it is not a session file that can be resumed.") from None
    if text and not text.endswith(LINE_END):
        n_lines = text.count("\n") + 1
        n_complete = max(n_lines - 2, 0)
        raise TornLineError(
            f"{csv_path}, line {n_lines}: the last line is incomplete (the run was interrupted "
            "while writing it), so this session cannot be resumed: rows appended after it would "
            "be misread, and a data file is never rewritten. Leave the file as it is (do not edit "
            f"it): the analysis lists its {n_complete} complete trial(s) but leaves the whole "
            "session out of the averages, as an incomplete session. To run the session again "
            f"from trial 1, move this file and {csv_path.with_suffix('.json').name} out of the "
            "data folder (keep them with the study's records) and run it again.")
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as err:
        raise DataFileError(f"{csv_path}: cannot be read as a CSV file ({err}).") from None
    if not rows or rows[0] != list(SESSION_COLUMNS):
        raise DataFileError(f"{csv_path}, line 1: the header is not that of a session file "
                            f"({', '.join(SESSION_COLUMNS[:4])}, …).")
    rows = rows[1:]
    if len(rows) > len(plan.trials):
        raise DataFileError(f"{csv_path}: holds {len(rows)} trials, but the session plans only "
                            f"{len(plan.trials)}.")
    for k, cells in enumerate(rows):
        line = k + 2
        if len(cells) != len(SESSION_COLUMNS):
            raise DataFileError(f"{csv_path}, line {line}: has {len(cells)} cells, the header has "
                                f"{len(SESSION_COLUMNS)}.")
        found = dict(zip(SESSION_COLUMNS, cells))
        for column, value in planned_values(plan, k, simulated).items():
            expected = format_cell(value)
            if found[column] != expected:
                what = ("simulated and human answers may not share a file"
                        if column == "simulated" else
                        "the file belongs to another schedule, seed or walker set")
                raise DataFileError(
                    f"{csv_path}, line {line}, column {column!r}: {found[column]!r}, but "
                    f"{plan.describe()} expects {expected!r}; {what}. Nothing was written.")
    return rows


def check_no_lone_sidecar(csv_path: Path, json_path: Path) -> None:
    """Refuse a sidecar whose CSV is missing: it is never replaced (see the module docstring)."""
    if json_path.exists() and not csv_path.exists():
        raise DataFileError(
            f"{json_path} exists, but its data file {csv_path} does not (moved or deleted?). "
            "Nothing was written: a sidecar describes its data file and is never replaced. "
            f"Put {csv_path.name} back next to it, or keep the two files together wherever the "
            "data file went. Only if the session's data are lost for good, move the sidecar out "
            "of the data folder too; running the session then starts it again from trial 1.")


def _check_sidecar(json_path: Path, csv_path: Path, plan: SessionPlan,
                   sidecar: SessionSidecar) -> tuple[dict, SessionSidecar]:
    """The sidecar's document as read and as a record, after checking it against the plan."""
    if not json_path.exists():
        raise DataFileError(f"{csv_path} has no sidecar {json_path.name}; without it the session "
                            "cannot be checked and resumed. Put the sidecar back next to it if it "
                            "was moved; otherwise the session cannot be resumed, and its trials "
                            "are analysed as an incomplete session. Nothing was written.")
    try:
        document = read_sidecar_document(json_path)
        recorded = SessionSidecar.from_dict(document)
    except (OSError, SidecarError) as err:
        raise DataFileError(f"{json_path}: cannot be read as the session's sidecar ({err}); "
                            "nothing was written.") from None
    expected, found = sidecar.to_dict(), recorded.to_dict()
    for key in ("n_trials_planned", "walker_ids", "schedule_row"):  # n_buttons: _check_settings
        if found[key] != expected[key]:
            raise DataFileError(f"{json_path}: {key!r} is {found[key]!r}, but "
                                f"{plan.describe()} gives {expected[key]!r}; the file belongs to "
                                "another schedule, walker set or settings. Nothing was written.")
    if not recorded.sittings:
        raise DataFileError(f"{json_path}: has no 'sittings' list.")
    return document, recorded


PINNED_CHECKSUMS = (("trajectories_sha256", "trajectories"),)
"""What a resumed session must show as its first sitting did: (checksum of ``walker_set``, what it
covers). The trajectories pin the motion and the ids; ``walkers.csv`` (the attributes) may change
(:mod:`experiment.formats.checksums`). A simulated session also pins ``latent_traits.csv``."""


def _short(digest: str | None) -> str:
    return f"{digest[:12]}…" if digest else "none"


def _check_walker_set(json_path: Path, recorded: WalkerSetFacts, current: WalkerSetFacts,
                      simulated: bool) -> None:
    """Refuse a resume with other walkers than the first sitting's (see the module docstring).

    A checksum the sidecar does not record (written by an older version) is not compared.
    """
    checks = PINNED_CHECKSUMS + ((("latent_traits_csv_sha256", "latent_traits.csv"),)
                                 if simulated else ())
    differing = [(key, what) for key, what in checks
                 if getattr(recorded, key) is not None
                 and getattr(recorded, key) != getattr(current, key)]
    if not differing:
        return
    before, now = recorded.path, current.path
    names = [w for _, w in differing]
    what = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"
    details = "; ".join(f"{w} SHA-256 {_short(getattr(recorded, k))} recorded, "
                        f"{_short(getattr(current, k))} now" for k, w in differing)
    if before == now:
        problem = (f"the walker set {now} has changed since this session was started: its {what} "
                   f"differ")
        remedy = (f"Put the original walker set back in {now} (or resume with --walkers and an "
                  "exact copy of it); to show the changed set, run it with a new --data-dir.")
    else:
        problem = (f"this session was started with the walker set {before}, but is being resumed "
                   f"with {now}, whose {what} differ")
        remedy = (f"Resume with --walkers {before} (or an exact copy of that set); to show {now} "
                  "instead, run it with a new --data-dir.")
    raise DataFileError(f"{json_path}: {problem} ({details}). A session shows one walker set "
                        f"throughout, so nothing was written. {remedy}")


def _check_settings(json_path: Path, recorded: SessionSidecar, sidecar: SessionSidecar,
                    simulated: bool) -> list[tuple[str, Any, Any]]:
    """Refuse a resume whose procedure differs from the first sitting's; return the computer
    settings that differ (allowed)."""
    differences = setting_differences(recorded.settings, sidecar.settings)
    procedure = [d for d in differences if defines_procedure(d[0], simulated)]
    if procedure:
        key, before, now = procedure[0]
        others = [d[0] for d in procedure[1:]]
        more = f" (and {len(others)} more: {', '.join(others)})" if others else ""
        first_file = recorded.settings_file
        raise DataFileError(
            f"{json_path}: the setting '{key}' is {show_value(now)} in this run's settings "
            f"({sidecar.settings_file}), but the session was started with "
            f"{show_value(before)}{f' ({first_file})' if first_file else ''}{more}. A session "
            "keeps one procedure throughout, so nothing was written. Resume with the settings the "
            "session was started with (recorded under 'settings' in this sidecar); to run the "
            "changed procedure, use a new --data-dir.")
    return [d for d in differences if not defines_procedure(d[0], True)]


@dataclass(frozen=True)
class _Existing:
    rows: list[list[str]]
    document: dict | None  # None: a header without trials and without a sidecar
    recorded: SessionSidecar | None
    changed: list[tuple[str, Any, Any]]


def _check_existing(csv_path: Path, json_path: Path, plan: SessionPlan, sidecar: SessionSidecar,
                    simulated: bool) -> _Existing:
    rows = check_existing_rows(csv_path, plan, simulated)
    if not rows and not json_path.exists():
        return _Existing(rows, None, None, [])
    document, recorded = _check_sidecar(json_path, csv_path, plan, sidecar)
    _check_walker_set(json_path, recorded.walker_set, sidecar.walker_set, simulated)
    changed = _check_settings(json_path, recorded, sidecar, simulated)
    return _Existing(rows, document, recorded, changed)


def check_resumable(data_dir: Path | str, plan: SessionPlan, sidecar: SessionSidecar,
                    simulated: bool) -> None:
    """Raise the error :func:`open_session_file` would raise for this session, writing nothing.

    Lets the runner refuse a session before the window opens.
    """
    csv_path, json_path = session_paths(data_dir, plan.row)
    if not csv_path.exists():
        check_no_lone_sidecar(csv_path, json_path)
        return
    _check_existing(csv_path, json_path, plan, sidecar, simulated)


def open_session_file(data_dir: Path | str, plan: SessionPlan, sidecar: SessionSidecar,
                      sitting: Sitting, simulated: bool) -> SessionFile:
    """Create a session's files, or open an existing one to resume it.

    Parameters
    ----------
    data_dir : path-like
    plan : SessionPlan
    sidecar : SessionSidecar
        The sidecar (:func:`make_sidecar`) for a new file; for an existing file its
        ``n_trials_planned``, ``walker_ids`` and ``schedule_row``, its walker set's checksums and
        its procedure settings must agree (see the module docstring).
    sitting : Sitting
        This run's entry for the sidecar's ``sittings`` (``started_at``, mode, pacing, walker
        set, this run's ``settings``, …); ``sitting`` and ``first_trial`` are filled in here, and
        the settings are kept only when they differ from the sidecar's.
    simulated : bool

    Returns
    -------
    SessionFile
        With ``n_done`` rows already in the file (0 for a new one).

    Raises
    ------
    DataFileError
        If an existing file disagrees with the plan, the walker set or the settings, or is damaged.
    """
    csv_path, json_path = session_paths(data_dir, plan.row)
    first = replace(sitting, settings=None, sitting=1, first_trial=1)
    if not csv_path.exists():
        check_no_lone_sidecar(csv_path, json_path)
        return _new_session(csv_path, json_path, plan, sidecar, first)
    existing = _check_existing(csv_path, json_path, plan, sidecar, simulated)
    rows, document, recorded = existing.rows, existing.document, existing.recorded
    if document is None:
        # Stopped between writing the header and the sidecar: no trial to describe, nothing lost.
        write_sidecar(json_path, replace(sidecar, sittings=(first,)))
        return SessionFile(csv_path, json_path, len(plan.trials), 0, 1, sitting.started_at)
    started_at = recorded.sittings[0].started_at
    changed = tuple(f"{key} {show_value(before)} → {show_value(now)}"
                    for key, before, now in existing.changed)
    done = SessionFile(csv_path, json_path, len(plan.trials), len(rows),
                       len(recorded.sittings) + 1, started_at, changed)
    if done.complete:
        return done
    entry = replace(sitting, sitting=done.sitting, first_trial=len(rows) + 1,
                    settings=None if sitting.settings == recorded.settings else sitting.settings,
                    changed_settings=tuple(key for key, _, _ in existing.changed) or None)
    append_sitting(json_path, document, entry)
    return done


def make_sidecar(plan: SessionPlan, settings, software: dict,
                 walker_set: WalkerSetFacts) -> SessionSidecar:
    """The sidecar of a session (see :mod:`experiment.formats.sidecar`), without sittings."""
    return SessionSidecar(
        task_name=plan.row.scale.task_label,
        task_description=(f"Rating point-light walkers on the scale {plan.row.scale}: "
                          f"'{plan.row.left_label}' on the leftmost button, "
                          f"'{plan.row.right_label}' on the rightmost."),
        n_trials_planned=len(plan.trials),
        walker_ids=tuple(plan.walker_ids),
        n_buttons=settings.buttons.n_buttons,
        schedule_row=plan.row,
        walker_set=walker_set,
        settings=settings.as_dict(),
        settings_file=settings.source,
        software=software,
        columns=COLUMN_DESCRIPTIONS,
    )
