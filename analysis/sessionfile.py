"""Reading and checking one session data file.

A session file (its name, columns and cells are :mod:`experiment.formats.session`; see
``docs/formats.md``) is ``sub-<observer>_ses-<n>_task-<pole1><pole2>_acq-view<deg>_beh.csv`` (an
optional ``_run-<n>`` may follow ``acq``) with the columns of ``REQUIRED_COLUMNS`` in this order (more
may follow); a byte-order mark at its start is accepted. :func:`read_session` checks every cell and
every rule below, and refuses the file with a :class:`RatingsError` that names the file, the line
(1 = the header) and the column:

- the header, and every row's number of cells;
- types and ranges: ``rating`` empty or a whole number 1 … n_buttons; ``trial``, ``session``,
  ``n_frames``, ``n_dropped`` whole numbers; times numbers; ``simulated`` ``true``/``false``;
  ``started_at`` ISO 8601 with a time zone; observer ids BIDS labels; scales ``first:second``;
- ``observer``, ``scale``, ``session``, ``viewpoint_deg``, ``started_at``, ``left_label`` and
  ``right_label`` the same on every row, and ``observer``, ``session``, task and viewpoint as the file
  name says; the labels are the scale's two poles;
- walker ids known in the walker set; no trial number and no walker twice in a session.

**A torn last line.** The experiment appends each trial's row with its line end in one write, so a
last line *without* a line end is a row that a crash cut short. When that line is malformed (the
wrong number of cells, or a cell that fails the checks above) it is a torn trial: it is left out,
returned as a :class:`TornLine` in the frame's ``attrs["torn"]``, and the rest of the file is read
as usual (the session is then incomplete). In a file with a sidecar (one the experiment wrote) an
unterminated last line is torn even when its cells look complete: the cut may fall inside its last
cell. Without a sidecar, an unterminated last line that passes every check (a file saved without a
final line end) is an ordinary row. Any other malformed line is an error.

**Many files at once.** :func:`iter_sessions` reads a study's files: each file's text is split into
rows by the csv module, the rows of all files are put together, and each check runs once over all of
them, column by column (an online study's 3,000 files are read in seconds, not minutes). Every file
keeps the first problem the checks find in it, in the order above, at its first bad row, so its
message is the one :func:`read_session` (the same checks on one file) gives.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from experiment.formats.cells import EMPTY, FALSE, TRUE
from experiment.formats.labels import BIDS_LABEL_PATTERN, parse_scale
from experiment.formats.session import (
    REQUIRED_COLUMNS,
    SESSION_NAME_HELP,
    SessionName,
    sidecar_path,
    split_last_line,
)
from stimuli.checks import FileFormatError
from stimuli.files import open_text

logger = logging.getLogger(__name__)

DEFAULT_BUTTONS = 6
"""Rating buttons assumed for sessions without a sidecar (the seed's six)."""


class RatingsError(FileFormatError):
    """A session file is malformed; the message names the file, the line and the column."""


@dataclass(frozen=True)
class TornLine:
    """The unterminated, malformed last line of a session file (a trial cut short by a crash)."""

    line: int
    problem: str

    def describe(self) -> str:
        return (f"line {self.line} is torn (no line end, {self.problem}: the run stopped while "
                "writing it) and is left out")


def file_facts(path: Path) -> dict:
    """observer, session, task and viewpoint_deg from a session file's name (empty if it does not
    follow the pattern)."""
    name = SessionName.parse(path.name)
    if name is None:
        return {}
    return {"observer": name.observer, "session": name.session, "task": name.task,
            "viewpoint_deg": name.viewpoint_deg}


# ----------------------------------------------------------------------------------------------
CHUNK_ROWS = 50_000
"""Rows checked together at most (the files of a study are read in chunks, so memory stays bounded)."""


@dataclass(frozen=True)
class _Rows:
    """One session file's rows as text, before their cells are checked."""

    path: Path
    name: SessionName
    rows: list[list[str]]
    """The trials' rows (the header left out), each with the header's number of cells."""
    unterminated: bool
    """The last of ``rows`` had no line end: if its cells fail a check, it is a torn line."""
    torn: TornLine | None
    """The unterminated last line, already left out (wrong number of cells, or a sidecar)."""


def _read_rows(path: Path) -> _Rows:
    """A session file's rows, its name, header, number of cells and last line checked.

    Raises
    ------
    RatingsError
    """
    name = SessionName.parse(path.name)
    if name is None:
        raise RatingsError(path, f"the file name does not follow {SESSION_NAME_HELP}")
    try:
        with open_text(path) as handle:
            body, tail = split_last_line(handle.read())
        rows = list(csv.reader(io.StringIO(body)))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise RatingsError(path, f"cannot be read as a CSV file ({err})") from err
    if not rows:
        raise RatingsError(path, "the file is empty; expected a header line", line=1)
    header = [h.strip() for h in rows[0]]
    for i, column in enumerate(REQUIRED_COLUMNS):
        if column not in header:
            raise RatingsError(path, "missing required column; the header must start with "
                                     f"{', '.join(REQUIRED_COLUMNS)}", line=1, column=column)
        if header[i] != column:
            raise RatingsError(path, f"column {i + 1} is {header[i]!r}; the header must start with "
                                     f"{', '.join(REQUIRED_COLUMNS)}", line=1, column=column)
    torn, unterminated = None, False
    if tail is not None:
        try:
            cells = next(csv.reader(io.StringIO(tail)), [])
        except csv.Error:
            cells = []
        if sidecar_path(path).exists():
            # The experiment (which writes the sidecar) ends every row with its line end in one
            # write, so a row without one was cut short, even if its cells look complete.
            torn = TornLine(len(rows) + 1, f"{len(cells)} of {len(header)} cells")
        elif len(cells) == len(header):
            rows.append(cells)
            unterminated = True
        else:
            torn = TornLine(len(rows) + 1, f"{len(cells)} of {len(header)} cells")
    for offset, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise RatingsError(path, f"has {len(row)} cells, the header has {len(header)}",
                               line=offset + 2)
    return _Rows(path, name, rows[1:], unterminated, torn)


class _Problems:
    """The first problem of each of many files whose rows are checked together.

    The rows of all files are numbered together (``i``); a file that has a problem keeps it, and
    later checks pass it by.
    """

    def __init__(self, files: Sequence[_Rows]):
        counts = np.array([len(f.rows) for f in files], dtype=int)
        self.files = files
        self.start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
        self.of_row = np.repeat(np.arange(len(files)), counts)
        self.errors: list[RatingsError | None] = [None] * len(files)
        self.failed = np.zeros(len(files), dtype=bool)

    def ok(self) -> list[int]:
        """The files without a problem so far."""
        return np.flatnonzero(~self.failed).tolist()

    def fail(self, f: int, problem: str, *, line: int | None = None,
             column: str | None = None) -> None:
        """File ``f`` has ``problem``."""
        self.errors[f] = RatingsError(self.files[f].path, problem, line=line, column=column)
        self.failed[f] = True

    def rows(self, bad: np.ndarray, column: str, problem: Callable[[int], str]) -> None:
        """Each file without a problem yet that has a True in ``bad`` (one a row) fails at its first
        one; ``problem(i)`` says what is wrong with row ``i``."""
        hits = np.flatnonzero(np.asarray(bad, dtype=bool))
        if not hits.size:
            return
        hits = hits[~self.failed[self.of_row[hits]]]
        files, first = np.unique(self.of_row[hits], return_index=True)
        for f, i in zip(files.tolist(), hits[first].tolist()):
            self.fail(f, problem(i), line=i - int(self.start[f]) + 2, column=column)


def _checked(files: Sequence[_Rows], known: set[str], n_buttons: int
             ) -> list[pd.DataFrame | RatingsError]:
    """The typed trial table of each file, or its first problem; every check runs once over the
    rows of all files (each file with at least one row)."""
    problems = _Problems(files)
    start, of_row = problems.start, problems.of_row
    columns = list(zip(*(row for f in files for row in f.rows)))
    text = {c: np.array([cell.strip() for cell in columns[k]], dtype=object)
            for k, c in enumerate(REQUIRED_COLUMNS)}
    series: dict[str, pd.Series] = {}

    def cells(column: str) -> pd.Series:
        if column not in series:
            series[column] = pd.Series(text[column], dtype=str)
        return series[column]

    def constant(column: str) -> np.ndarray:
        """Each file's value of ``column``, which must be the same on all its rows."""
        values, first = text[column], text[column][start]
        problems.rows(values != first[of_row], column,
                      lambda i: f"{values[i]!r} differs from {first[of_row[i]]!r} on line 2; a "
                                f"session has one {column}")
        return first

    def numbers(column: str, *, integer: bool = False, low: float | None = None,
                high: float | None = None, empty_ok: bool = True) -> np.ndarray:
        # Each distinct cell is parsed once (a column holds few: sessions, trials, ratings).
        codes, distinct = pd.factorize(text[column])
        raw = pd.Series(distinct, dtype=str)
        values = pd.to_numeric(raw.where(raw != EMPTY), errors="coerce").astype(float).to_numpy()
        values, empty = values[codes], (raw == EMPTY).to_numpy()[codes]
        kind = "a whole number" if integer else "a number"
        shown = text[column]
        problems.rows(empty & (not empty_ok), column, lambda i: f"empty cell; expected {kind}")
        problems.rows(~empty & ~np.isfinite(values), column,
                      lambda i: f"{shown[i]!r} is not {kind}")
        if integer:
            problems.rows(~empty & (values != np.round(values)), column,
                          lambda i: f"{shown[i]!r} is not a whole number")
        if low is not None or high is not None:
            lo = -np.inf if low is None else low
            hi = np.inf if high is None else high
            rng = (f"[{'-inf' if low is None else f'{low:g}'}, "
                   f"{'inf' if high is None else f'{high:g}'}]")
            problems.rows(~empty & ((values < lo) | (values > hi)), column,
                          lambda i: f"{shown[i]} is outside the allowed range {rng}")
        return values

    # Types and ranges, column by column in file order.
    observer = constant("observer")
    for f in problems.ok():
        if not BIDS_LABEL_PATTERN.match(observer[f]):
            problems.fail(f, f"invalid observer id {observer[f]!r}: letters and digits only",
                          line=2, column="observer")
    scale = constant("scale")
    poles = {}
    for f in problems.ok():
        try:
            poles[f] = parse_scale(scale[f])
        except ValueError as err:
            problems.fail(f, str(err), line=2, column="scale")
    session = numbers("session", integer=True, low=1, empty_ok=False)
    constant("session")
    viewpoint = numbers("viewpoint_deg", integer=True, low=0, high=359, empty_ok=False)
    constant("viewpoint_deg")
    trial = numbers("trial", integer=True, low=1, empty_ok=False)
    rating = numbers("rating", integer=True, low=1, high=n_buttons)
    rt = numbers("rt_s", low=0)
    labels = {}
    for column in ("left_label", "right_label"):
        labels[column] = constant(column)
        for f in problems.ok():
            if labels[column][f] not in (poles[f].first, poles[f].second):
                problems.fail(f, f"{labels[column][f]!r} is not a pole of the scale "
                                 f"{scale[f]!r}", line=2, column=column)
    for f in problems.ok():
        if labels["left_label"][f] == labels["right_label"][f]:
            problems.fail(f, "the left and right labels are the same pole", line=2,
                          column="right_label")
    onset = numbers("stim_onset_s")
    duration = numbers("stim_duration_s", low=0)
    n_frames = numbers("n_frames", integer=True, low=0)
    n_dropped = numbers("n_dropped", integer=True, low=0)
    seed = numbers("seed", integer=True)
    flags = cells("simulated").str.lower()
    problems.rows(~flags.isin([TRUE, FALSE]).to_numpy(), "simulated",
                  lambda i: f"{text['simulated'][i]!r} is not {TRUE!r} or {FALSE!r}")
    started = constant("started_at")
    for f in problems.ok():
        problem = _iso_time_problem(started[f])
        if problem:
            problems.fail(f, problem, line=2, column="started_at")

    # The file name and the contents must agree.
    for f in problems.ok():
        name = files[f].name
        facts = {"observer": (name.observer, observer[f]),
                 "session": (name.session, int(session[start[f]])),
                 "viewpoint_deg": (name.viewpoint_deg, int(viewpoint[start[f]])),
                 "scale": (name.task, poles[f].task_label)}
        for column, (from_name, from_rows) in facts.items():
            if from_name != from_rows:
                what = "task label" if column == "scale" else column
                problems.fail(f, f"the file name says {what} {from_name!r} but the rows hold "
                                 f"{from_rows!r}", line=2, column=column)
                break

    walkers = text["walker_id"]
    problems.rows(~cells("walker_id").isin(known).to_numpy(), "walker_id",
                  lambda i: f"unknown walker id {walkers[i]!r}; it is not in the walker set "
                            f"({len(known)} walkers)")
    for column, values in (("trial", trial), ("walker_id", walkers)):
        repeated = pd.DataFrame({"file": of_row, "value": values}).duplicated().to_numpy()

        def twice(i: int, column: str = column, values: np.ndarray = values) -> str:
            a = int(start[of_row[i]])
            first = int(np.argmax(values[a:i + 1] == values[i]))
            return (f"{text[column][i]!r} appears twice in this session (first on line "
                    f"{first + 2})")
        problems.rows(repeated, column, twice)

    keep = ~problems.failed[of_row]
    counts = np.bincount(of_row[keep], minlength=len(files))
    kept_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    sources = np.array([str(f.path) for f in files], dtype=object)

    def strings(values: np.ndarray) -> pd.Series:
        return pd.Series(values[keep], dtype=str)

    with np.errstate(invalid="ignore"):  # a whole number beyond int64 wraps, as pandas' astype
        whole = {c: v[keep].astype(int) for c, v in (("session", session),
                                                    ("viewpoint_deg", viewpoint),
                                                    ("trial", trial))}
    table = pd.DataFrame({
        "source": strings(sources[of_row]),
        "line": (np.arange(len(of_row)) - start[of_row] + 2)[keep],
        "observer": strings(text["observer"]), "scale": strings(text["scale"]),
        **whole, "walker_id": strings(walkers),
        "rating": rating[keep], "rt_s": rt[keep],
        "left_label": strings(text["left_label"]), "right_label": strings(text["right_label"]),
        "stim_onset_s": onset[keep], "stim_duration_s": duration[keep],
        "n_frames": n_frames[keep], "n_dropped": n_dropped[keep], "seed": seed[keep],
        "simulated": (flags == TRUE).to_numpy()[keep],
        "started_at": strings(text["started_at"]),
        "software_version": strings(text["software_version"])})
    out: list[pd.DataFrame | RatingsError] = []
    for f in range(len(files)):
        if problems.failed[f]:
            out.append(problems.errors[f])
        else:
            a = int(kept_start[f])
            out.append(table.iloc[a:a + int(counts[f])].reset_index(drop=True))
    return out


def _iso_time_problem(text: str) -> str | None:
    """What is wrong with ``started_at``'s ``text`` (None if nothing)."""
    try:
        stamp = datetime.fromisoformat(text)
    except ValueError:
        return f"{text!r} is not an ISO 8601 time"
    if stamp.tzinfo is None:
        return f"{text!r} has no time zone (e.g. +01:00 or Z)"
    return None


def _checked_files(files: list[_Rows], known: set[str], n_buttons: int
                   ) -> list[pd.DataFrame | RatingsError]:
    """:func:`_checked` of files with rows; a file without rows gives its empty frame."""
    with_rows = [k for k, f in enumerate(files) if f.rows]
    checked = _checked([files[k] for k in with_rows], known, n_buttons) if with_rows else []
    out: dict[int, pd.DataFrame | RatingsError] = dict(zip(with_rows, checked))
    return [out[k] if k in out else _empty_session(f.path) for k, f in enumerate(files)]


def _read_chunk(paths: list[Path], known: set[str], n_buttons: int
                ) -> list[tuple[pd.DataFrame, TornLine | None] | RatingsError]:
    """Each file's frame and torn line, or its first problem."""
    results: list = [None] * len(paths)
    files: dict[int, _Rows] = {}
    for k, path in enumerate(paths):
        try:
            files[k] = _read_rows(path)
        except RatingsError as err:
            results[k] = err
    order = list(files)
    retry = []
    for k, result in zip(order, _checked_files([files[k] for k in order], known, n_buttons)):
        rows = files[k]
        if isinstance(result, RatingsError) and rows.unterminated and \
                result.line == len(rows.rows) + 1:
            problem = f"{result.column}: {result.problem}" if result.column else result.problem
            files[k] = _Rows(rows.path, rows.name, rows.rows[:-1], False,
                             TornLine(result.line, problem))
            retry.append(k)
        else:
            results[k] = result
    for k, result in zip(retry, _checked_files([files[k] for k in retry], known, n_buttons)):
        results[k] = result
    for k, rows in files.items():
        if not isinstance(results[k], RatingsError):
            results[k] = (results[k], rows.torn)
    return results


def iter_sessions(paths: Iterable[Path | str], walker_ids: Iterable[str], *,
                  n_buttons: int = DEFAULT_BUTTONS) -> Iterator[pd.DataFrame]:
    """Read and check many session files at once (the checks run over the rows of many files
    together, in chunks of about :data:`CHUNK_ROWS` rows).

    Parameters
    ----------
    paths : iterable of path-like
        ``*_beh.csv`` files.
    walker_ids : iterable of str
        The walker set's ids.
    n_buttons : int
        Number of rating buttons.

    Yields
    ------
    DataFrame
        Each file's trial table, in the order of ``paths``, as :func:`read_session` returns it.

    Raises
    ------
    RatingsError
        A malformed file's, when its turn comes (the files before it have been yielded), with the
        message :func:`read_session` gives.
    """
    paths, known = [Path(p) for p in paths], set(walker_ids)
    chunk: list[Path] = []
    rows = 0
    for k, path in enumerate(paths):
        chunk.append(path)
        # Sessions are small: size a chunk by its files' bytes (about 100 bytes a row).
        try:
            rows += path.stat().st_size // 100 + 1
        except OSError:
            rows += 1
        if rows < CHUNK_ROWS and k + 1 < len(paths):
            continue
        for path_k, result in zip(chunk, _read_chunk(chunk, known, n_buttons)):
            if isinstance(result, RatingsError):
                raise result
            frame, torn = result
            if frame.empty:
                logger.warning("%s holds no trials.", path_k)
            if torn is not None:
                logger.warning("%s: %s.", path_k, torn.describe())
            frame.attrs["torn"] = torn
            yield frame
        chunk, rows = [], 0


def read_session(path: Path | str, walker_ids: Iterable[str], *,
                 n_buttons: int = DEFAULT_BUTTONS) -> pd.DataFrame:
    """Read and check one session file.

    Parameters
    ----------
    path : path-like
        A ``*_beh.csv`` file (:data:`experiment.formats.session.SESSION_NAME_PATTERN`).
    walker_ids : iterable of str
        The walker set's ids; every ``walker_id`` must be one of them.
    n_buttons : int
        Number of rating buttons: a rating is 1 … n_buttons or empty.

    Returns
    -------
    DataFrame
        One row a trial, the columns of ``REQUIRED_COLUMNS`` typed (``rating``, ``rt_s`` and the
        times float with NaN for empty, ``session``, ``trial``, ``viewpoint_deg`` int,
        ``simulated`` bool), plus ``source`` (the path) and ``line`` (its line in the file).
        ``attrs["torn"]`` is the :class:`TornLine` left out, or None. A file with a header and no
        rows gives an empty frame whose ``attrs`` hold the facts of its name.

    Raises
    ------
    RatingsError
    """
    return next(iter_sessions([path], walker_ids, n_buttons=n_buttons))


def _empty_session(path: Path) -> pd.DataFrame:
    """A session file with a header and no trials: facts from its name (the scale is resolved by
    :func:`analysis.ratings.read_ratings`, from the sidecar or the other sessions)."""
    frame = pd.DataFrame({c: pd.Series(dtype=float) for c in ("source", "line", *REQUIRED_COLUMNS)})
    frame.attrs.update(file_facts(path))
    return frame
