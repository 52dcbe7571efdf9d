"""A copy of a study's session files as a BIDS dataset (behavioural data), for sharing.

``eigenwalkers export-bids DATA_DIR --out BIDS_DIR`` (:func:`export_bids`) reads every session file
under DATA_DIR (found, named and cut as :mod:`experiment.formats.session` defines them) and writes
a new folder::

    BIDS_DIR/
      dataset_description.json     Name, BIDSVersion, DatasetType "raw", GeneratedBy eigenwalkers
      README                       what the data are, and that the session CSVs are the record
      participants.tsv, .json      participant_id (sub-<observer>), scale, n_sessions, simulated,
                                   platform (lab, online)
      stimuli/walkers/             the walker set the sessions showed: walkers.csv (the walkers'
                                   attributes) and each walker's trajectory file, as in the set
      sub-<observer>/ses-<n>/beh/
        sub-<observer>_ses-<n>_task-<poles>_acq-view<deg>_beh.tsv    one row a trial
        sub-<observer>_ses-<n>_task-<poles>_acq-view<deg>_beh.json   the columns, the provenance

The TSV holds the session file's columns and rows, tab-separated, an empty cell written ``n/a``;
a last line torn by a crash is left out (and reported), as the analysis does. The JSON sidecar
describes each column under its own name (BIDS's column-key form: ``{"rating": {"Description":
…}}``), from the session's own sidecar or, without one, from the session format; ``TaskName`` is
the task label, and ``TaskDescription`` the session sidecar's. Everything else that sidecar records
(settings, schedule row, walker set, software, sittings) is kept under ``eigenwalkers``, with the
machine's paths left out: the walker set is named by where the dataset holds it
(``stimuli/walkers``) or, when it is not exported, by its folder's name, and a settings file by its
file name. (The session sidecars keep what they recorded.)

The walker set is the one given (``--walkers``), else the one the sidecars record if that folder is
still there; either way its trajectories must be those every session recorded (their checksum), so
``walker_id`` resolves to the motion that was shown. Without it the dataset has no ``stimuli/``.

The session files stay the primary record: the export never changes them, and the whole dataset
is written into a temporary folder that becomes BIDS_DIR only when complete.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from stimuli import __version__
from stimuli.checks import FileFormatError
from stimuli.files import read_text
from stimuli.outputs import check_not_an_input, write_folder
from stimuli.walkerset import WalkerSet

from .formats import (
    COLUMN_DESCRIPTIONS,
    REQUIRED_COLUMNS,
    SESSION_GLOB,
    SESSION_NAME_HELP,
    SessionName,
    read_sidecar_document,
    sidecar_path,
    split_last_line,
)

logger = logging.getLogger(__name__)

BIDS_VERSION = "1.9.0"
"""The BIDS version the dataset follows (dataset_description.json)."""
MISSING = "n/a"
"""How BIDS writes an empty cell."""
TASK_KEYS = ("TaskName", "TaskDescription", "Instructions", "CogAtlasID", "CogPOID")
"""BIDS keys of a task sidecar that a session sidecar may hold; they stay at the top level."""
PARTICIPANT_COLUMNS = {
    "participant_id": {"Description": "Observer, as sub-<observer id of the session files>."},
    "scale": {"Description": "Rating scale(s) the observer rated, 'first:second' (the poles)."},
    "n_sessions": {"Description": "Session files exported for the observer."},
    "simulated": {"Description": "true if a simulated observer answered every trial.",
                  "Levels": {"true": "simulated observer", "false": "human observer"}},
    "platform": {"Description": "Where the observer's sessions ran (from their sidecars; n/a "
                                "when none records it).",
                 "Levels": {"lab": "a PsychoPy window (eigenwalkers run)",
                            "online": "a web browser (jsPsych; eigenwalkers import-online)"}},
}
STIMULI = "stimuli/walkers"
"""Where the dataset holds the walker set (BIDS's top-level ``stimuli/`` folder)."""


class BidsExportError(FileFormatError):
    """A session file that cannot be exported (file, line and problem in the message)."""


@dataclass(frozen=True)
class ExportedSession:
    """One session file as exported."""

    source: Path
    target: Path
    observer: str
    n_trials: int
    torn_line: int | None
    has_sidecar: bool


def find_sessions(data_dir: Path | str) -> list[Path]:
    """The session files under ``data_dir`` (searched recursively), sorted; an error if none."""
    folder = Path(data_dir)
    if not folder.is_dir():
        problem = "not a folder" if folder.exists() else "no such folder"
        raise ValueError(f"DATA_DIR {data_dir}: {problem}; give the study's data folder (the run "
                         "command's --data-dir).")
    paths = sorted(folder.rglob(SESSION_GLOB))
    if not paths:
        raise ValueError(f"DATA_DIR {data_dir} holds no session files ({SESSION_NAME_HELP}).")
    for path in paths:
        if SessionName.parse(path.name) is None:
            raise BidsExportError(path, f"the name is not a session file's ({SESSION_NAME_HELP})")
    return paths


def _rows(path: Path) -> tuple[list[str], list[list[str]], int | None]:
    """Header and complete rows of a session file, and the line of a torn last line (or None)."""
    body, torn = split_last_line(read_text(path))
    rows = list(csv.reader(io.StringIO(body)))
    if not rows or tuple(rows[0][:len(REQUIRED_COLUMNS)]) != REQUIRED_COLUMNS:
        raise BidsExportError(path, f"the header is not a session file's (it must start with "
                                    f"{', '.join(REQUIRED_COLUMNS[:3])}, …)", line=1)
    header, trials = rows[0], rows[1:]
    for number, cells in enumerate(trials, start=2):
        if len(cells) != len(header):
            raise BidsExportError(path, f"{len(cells)} cells for {len(header)} columns",
                                  line=number)
        bad = next((c for c in cells if "\t" in c or "\n" in c or "\r" in c), None)
        if bad is not None:
            raise BidsExportError(path, f"the cell {bad!r} holds a tab or a line end, which a "
                                        "TSV file cannot hold", line=number)
    return header, trials, (len(rows) + 1 if torn is not None else None)


def _without_paths(document, set_name: str):
    """A sidecar's entries with the machine's paths replaced (module docstring): every
    ``walker_set.path`` by ``set_name``, every ``settings_file`` by its file name."""
    if isinstance(document, list):
        return [_without_paths(v, set_name) for v in document]
    if not isinstance(document, dict):
        return document
    out = {k: _without_paths(v, set_name) for k, v in document.items()}
    if isinstance(out.get("walker_set"), dict) and "path" in out["walker_set"]:
        out["walker_set"] = {**out["walker_set"], "path": set_name}
    if isinstance(out.get("settings_file"), str):
        out["settings_file"] = Path(out["settings_file"]).name
    return out


def _sidecar(path: Path, header: list[str], name: SessionName,
             stimuli: bool) -> tuple[dict, dict]:
    """The BIDS sidecar of a session (its columns by name, the task, the provenance) and the
    session's own sidecar document ({} without one)."""
    own = sidecar_path(path)
    document = read_sidecar_document(own) if own.exists() else {}
    described = document.get("columns") if isinstance(document.get("columns"), dict) else {}
    sidecar: dict = {}
    for column in header:
        description = described.get(column) or COLUMN_DESCRIPTIONS.get(column)
        sidecar[column] = description or {"Description": f"Column {column!r} of the session file."}
    if stimuli and "walker_id" in sidecar:
        sidecar["walker_id"] = {**sidecar["walker_id"], "Description": (
            f"{sidecar['walker_id']['Description']} Its motion is {STIMULI}/<walker_id>.csv (or "
            f".csv.gz), its attributes the walker's row of {STIMULI}/walkers.csv.")}
    sidecar["TaskName"] = name.task
    sidecar.update({key: document[key] for key in TASK_KEYS if key in document})
    provenance = {k: v for k, v in document.items() if k != "columns" and k not in TASK_KEYS}
    set_name = STIMULI if stimuli else Path(str(
        (document.get("walker_set") or {}).get("path") or "walkers")).name
    sidecar["eigenwalkers"] = {**_without_paths(provenance, set_name), "exported_from": path.name}
    return sidecar, document


def _recorded_sets(paths: list[Path]) -> dict[str, set[str]]:
    """The trajectories' checksums the sessions' sidecars record, each with the folders recorded
    for it (sessions without a readable sidecar, or without the checksum, are left out)."""
    found: dict[str, set[str]] = {}
    for path in paths:
        own = sidecar_path(path)
        try:
            facts = read_sidecar_document(own).get("walker_set") if own.exists() else None
        except (OSError, ValueError):
            continue
        if isinstance(facts, dict) and isinstance(facts.get("trajectories_sha256"), str):
            found.setdefault(facts["trajectories_sha256"], set()).add(str(facts.get("path")))
    return found


def choose_walker_set(paths: list[Path], walkers: Path | str | None) -> WalkerSet | None:
    """The walker set to export under ``stimuli/`` (module docstring), or None.

    Raises
    ------
    ValueError
        If ``walkers`` is given and its trajectories are not those the sessions recorded, or the
        sessions recorded two sets.
    """
    from stimuli.walkerset import read_walker_set

    from .formats.checksums import trajectories_sha256

    recorded = _recorded_sets(paths)
    if walkers is not None:
        walker_set = read_walker_set(walkers)
        digest = trajectories_sha256(walker_set)
        other = sorted(set(recorded) - {digest})
        if other:
            raise ValueError(f"--walkers {walkers}: its trajectories (SHA-256 {digest[:12]}…) are "
                             f"not those the sessions showed ({', '.join(d[:12] + '…' for d in other)}"
                             f", recorded for {', '.join(sorted(recorded[other[0]]))}); give the "
                             "walker set the study ran with.")
        return walker_set
    if len(recorded) != 1:
        return None
    ((digest, folders),) = recorded.items()
    for folder in sorted(folders):
        if Path(folder).is_dir():
            try:
                walker_set = read_walker_set(folder)
            except ValueError:
                continue
            if trajectories_sha256(walker_set) == digest:
                return walker_set
    return None


def _copy_walker_set(walker_set: WalkerSet, folder: Path) -> None:
    """``walkers.csv`` (as it is now), each walker's trajectory file and ``latent_traits.csv``
    when there is one, copied byte for byte."""
    source = Path(walker_set.path)
    folder.mkdir(parents=True)
    names = ["walkers.csv", "walkers.csv.gz", "latent_traits.csv"]
    names += [f"{wid}{suffix}" for wid in walker_set.ids for suffix in (".csv", ".csv.gz")]
    for name in names:
        if (source / name).is_file():
            shutil.copyfile(source / name, folder / name)


def _tsv(header: list[str], rows: list[list[str]]) -> str:
    lines = ["\t".join(header)]
    lines += ["\t".join(cell if cell != "" else MISSING for cell in row) for row in rows]
    return "\n".join(lines) + "\n"


def _json(document: dict) -> str:
    return json.dumps(document, indent=2, ensure_ascii=False) + "\n"


def check_bids_out(out: Path | str, data_dir: Path | str) -> Path:
    """Refuse a BIDS_DIR that is not new or empty, or that overlaps DATA_DIR."""
    out, data = Path(out).resolve(), Path(data_dir).resolve()
    if out == data or data in out.parents or out in data.parents:
        raise ValueError(f"--out {out}: the BIDS folder must lie outside DATA_DIR {data} (and not "
                         "hold it); the session files stay where they are.")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"--out {out} {'is a file' if not out.is_dir() else 'is not empty'}"
                              "; the BIDS dataset is written into a new or empty folder.")
    return out


def export_bids(data_dir: Path | str, out: Path | str, *, name: str | None = None,
                authors: list[str] | None = None, walkers: Path | str | None = None,
                report: Callable[[str], None] = logger.info) -> list[ExportedSession]:
    """Write the session files under ``data_dir`` as the BIDS dataset ``out`` (module docstring).

    Parameters
    ----------
    data_dir : path-like
        The study's data folder (session files in it or below it).
    out : path-like
        A new or empty folder outside ``data_dir``.
    name : str, optional
        The dataset's ``Name`` (default: "Ratings of point-light walkers (<data_dir's name>)").
    authors : list of str, optional
        Its ``Authors``, in order.
    walkers : path-like, optional
        The walker set the sessions showed, for ``stimuli/walkers`` (default: the folder the
        sidecars record, if it still holds those walkers; see :func:`choose_walker_set`).
    report : callable
        Receives a line saying which walker set went into ``stimuli/``, or why none did.

    Returns
    -------
    list of ExportedSession
        One per session file, in the order of their names.

    Raises
    ------
    BidsExportError
        A session file whose name, header or rows are not a session file's (file and line named).
    ValueError, FileExistsError
        No session files, or an output folder that is not new or empty or overlaps ``data_dir``
        or the walker set.
    """
    target = check_bids_out(out, data_dir)
    paths = find_sessions(data_dir)
    walker_set = choose_walker_set(paths, walkers)
    check_not_an_input(out, (walkers, None if walker_set is None else walker_set.path),
                       flag="--out", folder=True)
    exported, participants = [], {}

    def write(partial: Path) -> None:
        if walker_set is not None:
            _copy_walker_set(walker_set, partial / STIMULI)
        for path in paths:
            parsed = SessionName.parse(path.name)
            header, rows, torn = _rows(path)
            sidecar, document = _sidecar(path, header, parsed, walker_set is not None)
            has_sidecar = bool(document)
            beh = partial / f"sub-{parsed.observer}" / f"ses-{parsed.session}" / "beh"
            beh.mkdir(parents=True, exist_ok=True)
            stem = path.name.removesuffix(".csv")
            (beh / f"{stem}.tsv").write_text(_tsv(header, rows), encoding="utf-8")
            (beh / f"{stem}.json").write_text(_json(sidecar), encoding="utf-8")
            exported.append(ExportedSession(path, target / (beh / f"{stem}.tsv").relative_to(
                partial), parsed.observer, len(rows), torn, has_sidecar))
            entry = participants.setdefault(parsed.observer, {
                "scales": set(), "sessions": 0, "simulated": set(), "platforms": set()})
            entry["scales"].add(rows[0][header.index("scale")] if rows else parsed.task)
            entry["sessions"] += 1
            entry["simulated"].update(row[header.index("simulated")] for row in rows)
            if document:
                entry["platforms"].add(document.get("platform") or "lab")
        _write_top_level(partial, name or f"Ratings of point-light walkers "
                                          f"({Path(data_dir).resolve().name})", authors or [],
                         participants, walker_set is not None)

    write_folder(target, write, what="the BIDS dataset")  # whole or not at all (stimuli.outputs)
    logger.info("Exported %d session files to %s", len(exported), target)
    if walker_set is not None:
        report(f"{target / STIMULI}: the walker set {walker_set.path} ({len(walker_set)} walkers: "
               "walkers.csv and the trajectories), which every session's sidecar records")
    else:
        report(f"no {STIMULI} folder: the sidecars' walker set is not there (or they record none, "
               "or two); give --walkers SET_DIR to export the set the sessions showed")
    return exported


def _write_top_level(folder: Path, name: str, authors: list[str], participants: dict,
                     stimuli: bool) -> None:
    description = {
        "Name": name,
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "raw",
        "GeneratedBy": [{"Name": "eigenwalkers", "Version": __version__,
                         "Description": "eigenwalkers export-bids, from the session CSV files "
                                        "(the primary record)"}],
    }
    if authors:
        description["Authors"] = list(authors)
    (folder / "dataset_description.json").write_text(_json(description), encoding="utf-8")
    rows = []
    for observer in sorted(participants):
        entry = participants[observer]
        simulated = entry["simulated"]
        rows.append([f"sub-{observer}", ",".join(sorted(entry["scales"])),
                     str(entry["sessions"]),
                     "true" if simulated == {"true"} else "false" if simulated == {"false"}
                     else MISSING, ",".join(sorted(entry["platforms"])) or MISSING])
    (folder / "participants.tsv").write_text(_tsv(list(PARTICIPANT_COLUMNS), rows),
                                             encoding="utf-8")
    (folder / "participants.json").write_text(_json(PARTICIPANT_COLUMNS), encoding="utf-8")
    (folder / "README").write_text(
        "Ratings of point-light walkers (15 dots) on bipolar scales, one session per viewpoint,\n"
        "collected with eigenwalkers (Troje's eigenwalker method; Troje 2002). Each beh/ file is\n"
        "one session: one row a trial, rating 1 (leftmost button) to n (rightmost), n/a when no\n"
        "response was given; its JSON sidecar describes every column and keeps the session's\n"
        "settings, schedule row, walker set and software under 'eigenwalkers'.\n"
        + (f"{STIMULI}/ holds the walkers shown: walkers.csv (their attributes) and one\n"
           "trajectory file per walker_id (time_s and the 15 joints in mm).\n" if stimuli else "")
        + "\n"
        f"This dataset is a copy made by eigenwalkers {__version__} (export-bids) of the session\n"
        "CSV files, which are the primary record of the study.\n", encoding="utf-8")
