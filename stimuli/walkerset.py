"""Walker sets: a folder with ``walkers.csv`` and one trajectory file per walker.

Layout (``docs/formats.md``, "Walker sets")::

    SET_DIR/
        walkers.csv            walker_id, sex, age_years, weight_kg, height_cm, source[, more columns]
        <walker_id>.csv        time_s, head_x, head_y, head_z, ..., l_ankle_z   (millimetres)

Either file may be gzip-compressed (``.csv.gz``). ``sex`` is ``female``, ``male`` or empty; unknown
numbers are empty cells. Readers refuse anything else with a :class:`WalkerSetError` that names the
file, the line and the column. Writers never overwrite: they write into a new or empty folder.
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import io
import logging
import math
import re
import zlib
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .checks import FileFormatError
from .files import open_text as _open_text
from .outputs import write_folder
from .skeleton import N_JOINTS, TRAJECTORY_COLUMNS

logger = logging.getLogger(__name__)

ATTRIBUTE_COLUMNS: tuple[str, ...] = (
    "walker_id",
    "sex",
    "age_years",
    "weight_kg",
    "height_cm",
    "source",
)
"""Required columns of ``walkers.csv``, in this order; more columns may follow."""

NUMERIC_ATTRIBUTES: dict[str, tuple[float, float]] = {
    "age_years": (0.0, 130.0),
    "weight_kg": (1.0, 400.0),
    "height_cm": (30.0, 260.0),
}
"""Numeric attribute columns and the range a value must lie in."""

SEX_VALUES = ("female", "male")
WALKER_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
PLAUSIBLE_BODY_HEIGHT_MM = (500.0, 2500.0)
MIN_FRAMES = 8
"""Fewest frames of a trajectory (what a gait-frequency estimate needs)."""
MAX_FRAME_STEP_S = 0.125
"""Largest median step of ``time_s``: 8 Hz sampling, below which no gait can be fitted."""
MAX_ABS_COORDINATE_MM = 1e6
"""Largest joint coordinate accepted (1 km): larger values are an error, not a walk."""
MAX_ABS_TIME_S = 1e6
"""Largest ``time_s`` accepted (about 11 days)."""


class WalkerSetError(FileFormatError):
    """A walker-set file is malformed; the message names the file, the line and the column."""


@dataclass
class Walker:
    """One recorded walker: a time series of 15-joint postures.

    Attributes
    ----------
    walker_id : str
        Identifier, also the trajectory file's stem.
    time_s : ndarray, shape (n_frames,)
        Strictly increasing sample times in seconds.
    positions : ndarray, shape (n_frames, 15, 3)
        Joint positions in millimetres (x right, y forward, z up), joints in :data:`JOINTS` order.
    """

    walker_id: str
    time_s: np.ndarray
    positions: np.ndarray

    def __post_init__(self) -> None:
        self.time_s = np.asarray(self.time_s, dtype=float)
        self.positions = np.asarray(self.positions, dtype=float)
        n = self.time_s.shape[0]
        if self.time_s.ndim != 1 or self.positions.shape != (n, N_JOINTS, 3):
            raise ValueError(
                f"Walker {self.walker_id!r}: positions must have shape (n_frames, {N_JOINTS}, 3) "
                f"matching time_s of length {n}, but got {self.positions.shape}."
            )

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if self.n_frames else 0.0

    def to_frame(self) -> pd.DataFrame:
        """The trajectory as a DataFrame with the trajectory-file columns."""
        data = np.column_stack([self.time_s, self.positions.reshape(self.n_frames, -1)])
        return pd.DataFrame(data, columns=list(TRAJECTORY_COLUMNS))


class WalkerSet:
    """A population of walkers with their attributes.

    Parameters
    ----------
    attributes : DataFrame
        One row a walker, with at least the columns :data:`ATTRIBUTE_COLUMNS`.
    walkers : list of Walker
        One trajectory per row of ``attributes``, in any order.
    path : Path, optional
        The folder the set was read from.
    """

    def __init__(self, attributes: pd.DataFrame, walkers: list[Walker], path: Path | None = None):
        missing = [c for c in ATTRIBUTE_COLUMNS if c not in attributes.columns]
        if missing:
            raise ValueError(f"Walker attributes lack the required columns {missing}.")
        ids = list(attributes["walker_id"])
        by_id = {w.walker_id: w for w in walkers}
        if len(by_id) != len(walkers) or set(by_id) != set(ids) or len(set(ids)) != len(ids):
            raise ValueError(
                "Walker attributes and trajectories must name the same unique walker ids; "
                f"attributes have {len(ids)}, trajectories {len(walkers)}."
            )
        self.attributes = attributes.reset_index(drop=True)
        self._walkers = by_id
        self._files: dict[str, Path] = {}
        self.path = path

    @classmethod
    def from_files(cls, attributes: pd.DataFrame, files: dict[str, Path],
                   path: Path | None = None) -> WalkerSet:
        """A set whose trajectories stay on disk: each is read (:func:`read_trajectory`) when
        the walker is asked for, and not kept, so the set is never in memory as a whole.

        ``files`` maps every walker id of ``attributes`` to its trajectory file.
        """
        ids = list(attributes["walker_id"])
        if set(files) != set(ids) or len(set(ids)) != len(ids):
            raise ValueError("Walker attributes and trajectory files must name the same unique "
                             f"walker ids; attributes have {len(ids)}, files {len(files)}.")
        walker_set = cls(attributes.iloc[:0], [], path)
        walker_set.attributes = attributes.reset_index(drop=True)
        walker_set._files = dict(files)
        return walker_set

    @property
    def ids(self) -> list[str]:
        """Walker ids in the order of ``walkers.csv``."""
        return list(self.attributes["walker_id"])

    def __len__(self) -> int:
        return len(self.attributes)

    def __iter__(self) -> Iterator[Walker]:
        return (self[i] for i in self.ids)

    def __getitem__(self, walker_id: str) -> Walker:
        if walker_id in self._files:
            return read_trajectory(self._files[walker_id], walker_id, cache=False)
        try:
            return self._walkers[walker_id]
        except KeyError:
            raise KeyError(f"No walker {walker_id!r} in this set; it has {len(self)} walkers, "
                           f"e.g. {self.ids[:3]}.") from None

    def __repr__(self) -> str:
        where = f" from {self.path}" if self.path else ""
        return f"WalkerSet({len(self)} walkers{where})"


# --------------------------------------------------------------------------------------------
# Reading


UNREADABLE = (OSError, EOFError, zlib.error, UnicodeDecodeError, csv.Error)
"""What reading a damaged walker-set file raises (see :func:`unreadable_file`)."""


def unreadable_file(path: Path, err: BaseException) -> WalkerSetError:
    """A :class:`WalkerSetError` naming ``path`` for an error raised while reading it: a truncated
    or damaged gzip file, text that is not UTF-8, a file that cannot be opened."""
    if isinstance(err, EOFError):
        problem = ("the compressed file ends early (it is truncated, e.g. by an interrupted copy); "
                   "copy or export it again")
    elif isinstance(err, gzip.BadGzipFile):
        problem = "is not a gzip file, although its name ends in .gz"
    elif isinstance(err, zlib.error):
        problem = f"the compressed file is damaged ({err}); copy or export it again"
    elif isinstance(err, UnicodeDecodeError):
        problem = (f"is not UTF-8 text (byte 0x{err.object[err.start]:02x} at position "
                   f"{err.start}); save it as UTF-8 CSV")
    elif isinstance(err, OSError) and err.strerror:
        problem = f"cannot be read ({err.strerror})"
    else:
        problem = f"cannot be read as a CSV file ({err})"
    return WalkerSetError(path, problem)


def _find_file(folder: Path, stem: str) -> Path | None:
    plain, packed = folder / f"{stem}.csv", folder / f"{stem}.csv.gz"
    if plain.exists() and packed.exists():
        raise WalkerSetError(plain, f"both {plain.name} and {packed.name} exist; keep one of them")
    if plain.exists():
        return plain
    return packed if packed.exists() else None


def _read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        with _open_text(path) as handle:
            rows = list(csv.reader(handle))
    except UNREADABLE as err:
        raise unreadable_file(path, err) from err
    if not rows:
        raise WalkerSetError(path, "the file is empty; expected a header line", line=1)
    return [h.strip() for h in rows[0]], rows[1:]


def check_attribute_cells(path: Path, record: dict, line: int) -> None:
    """Check one row of walker attributes: ``sex`` and the numeric attributes that are present.

    Raises
    ------
    WalkerSetError
        Naming the file, the line and the column of an unknown ``sex`` or a bad number.
    """
    if record.get("sex", "") not in (*SEX_VALUES, ""):
        raise WalkerSetError(path, f"unknown value {record['sex']!r}; allowed values are "
                                   "'female', 'male' or an empty cell", line=line, column="sex")
    for name, (low, high) in NUMERIC_ATTRIBUTES.items():
        cell = record.get(name, "")
        if cell == "":
            continue
        try:
            value = float(cell)
        except ValueError:
            raise WalkerSetError(path, f"{cell!r} is not a number", line=line,
                                 column=name) from None
        if not (math.isfinite(value) and low <= value <= high):
            raise WalkerSetError(path, f"{value:g} is outside the allowed range "
                                       f"[{low:g}, {high:g}]", line=line, column=name)


def read_attributes(path: Path | str) -> pd.DataFrame:
    """Read and check a ``walkers.csv`` file.

    Returns a DataFrame with ``walker_id``, ``sex`` and ``source`` as strings (missing sex as
    ``pd.NA``), the numeric attributes as floats (missing as NaN), and any further columns numeric
    if every value parses as a number, else strings.

    Raises
    ------
    WalkerSetError
        On a missing required column, an unknown ``sex``, a non-numeric or out-of-range number, an
        empty, malformed or duplicate ``walker_id``, or a row of the wrong length.
    """
    path = Path(path)
    header, rows = _read_rows(path)
    for i, name in enumerate(ATTRIBUTE_COLUMNS):
        if name not in header:
            raise WalkerSetError(path, f"missing required column; the header must start with "
                                       f"{', '.join(ATTRIBUTE_COLUMNS)}", line=1, column=name)
        if header[i] != name:
            raise WalkerSetError(path, f"column {i + 1} is {header[i]!r}; the header must start "
                                       f"with {', '.join(ATTRIBUTE_COLUMNS)}", line=1, column=name)
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise WalkerSetError(path, "column name appears twice", line=1, column=dup)
    if not rows:
        raise WalkerSetError(path, "no walkers listed", line=2)

    seen: dict[str, int] = {}
    records = []
    for offset, row in enumerate(rows):
        line = offset + 2
        if not row or all(not cell.strip() for cell in row):
            raise WalkerSetError(path, "empty line", line=line)
        if len(row) != len(header):
            raise WalkerSetError(path, f"has {len(row)} cells, the header has {len(header)}",
                                 line=line)
        record = dict(zip(header, (cell.strip() for cell in row)))
        wid = record["walker_id"]
        if not WALKER_ID_PATTERN.match(wid):
            raise WalkerSetError(path, f"invalid walker id {wid!r}: use letters, digits, '_', '-' "
                                       "and '.', starting with a letter or digit",
                                 line=line, column="walker_id")
        if wid in seen:
            raise WalkerSetError(path, f"duplicate walker id {wid!r} (first on line {seen[wid]})",
                                 line=line, column="walker_id")
        seen[wid] = line
        check_attribute_cells(path, record, line)
        records.append(record)

    return typed_attributes(pd.DataFrame.from_records(records, columns=header))


TEXT_ATTRIBUTES = ("subject",)
"""Further columns that stay text even when every value reads as a number."""


def typed_attributes(frame: pd.DataFrame) -> pd.DataFrame:
    """Walker attributes given as strings (``""`` for empty), typed as :func:`read_attributes`
    returns them: numeric attributes as floats (NaN), ``sex`` with ``pd.NA``, further columns
    numeric if every value parses as a number, except :data:`TEXT_ATTRIBUTES` (identifiers such
    as ``subject`` ``07``, whose leading zero matters)."""
    frame = frame.copy()
    for name in NUMERIC_ATTRIBUTES:
        if name in frame.columns:
            frame[name] = pd.to_numeric(frame[name].replace("", np.nan)).astype(float)
    if "sex" in frame.columns:
        frame["sex"] = frame["sex"].replace("", pd.NA)
    for name in frame.columns:
        if name in ATTRIBUTE_COLUMNS or name in NUMERIC_ATTRIBUTES or name in TEXT_ATTRIBUTES:
            continue
        as_number = pd.to_numeric(frame[name].replace("", np.nan), errors="coerce")
        if as_number.notna().sum() == (frame[name] != "").sum():
            frame[name] = as_number.astype(float)
    return frame


def _locate_bad_cell(path: Path, header: list[str]) -> WalkerSetError:
    """Scan a trajectory file for the first cell that is not a finite number."""
    _, rows = _read_rows(path)
    for offset, row in enumerate(rows):
        line = offset + 2
        if len(row) != len(header):
            return WalkerSetError(path, f"has {len(row)} cells, the header has {len(header)}",
                                  line=line)
        for name, cell in zip(header, row):
            try:
                value = float(cell)
            except ValueError:
                problem = "empty cell" if not cell.strip() else f"{cell!r} is not a number"
                return WalkerSetError(path, problem, line=line, column=name)
            if not math.isfinite(value):
                return WalkerSetError(path, f"{cell!r} is not a finite number", line=line,
                                      column=name)
            limit, unit = ((MAX_ABS_TIME_S, "s") if name == "time_s"
                           else (MAX_ABS_COORDINATE_MM, "mm"))
            if abs(value) > limit:
                return WalkerSetError(path, f"{cell.strip()} {unit} is outside the plausible "
                                            f"range [{-limit:g}, {limit:g}] {unit}", line=line,
                                      column=name)
    return WalkerSetError(path, "cannot be parsed as numbers")


_PARSED: OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = OrderedDict()
_PARSED_SIZE = [0]
PARSED_CACHE_BYTES = 256 * 2**20
"""Trajectories already read and checked are kept (by the hash of the file's bytes) up to this
many bytes of arrays, so that reading a set again in one process (the demo's commands) is cheap.
The least recently used go first. :func:`read_walker_set` keeps no more than the first walker of
a set that would not fit (reading it again would find none of the others: each would have pushed
out an earlier one), and keeps a set's walkers only while they fit beside each other, so that a
second read finds those it kept; the others are neither hashed nor copied."""


def _content_key(raw: bytes) -> bytes:
    """The cache key of a file's bytes: SHA-256, which CPUs with SHA extensions hash at about
    1.4 GB/s (blake2b: 0.8 GB/s)."""
    return hashlib.sha256(raw).digest()[:16]


def read_trajectory(path: Path | str, walker_id: str | None = None, *,
                    cache: bool = True, room: int | None = None) -> Walker:
    """Read and check one trajectory file.

    A file whose bytes were read and checked before in this process is not parsed again (unless
    ``cache`` is false); the walker returned holds copies. A file parsed anew is kept for next
    time if its arrays take at most ``room`` bytes (default: the whole cache,
    :data:`PARSED_CACHE_BYTES`).

    A file in the layout :func:`write_walker_set` writes is parsed by a quicker route
    (:func:`_plain_values`); any other file, and every damaged one, by the checked reader
    (:func:`_checked_values`), whose messages name the line and the column. Both give the same
    numbers, bit for bit.

    Raises
    ------
    WalkerSetError
        On a damaged or unreadable file, a header other than :data:`TRAJECTORY_COLUMNS`, a
        non-numeric, empty or implausibly large cell (beyond :data:`MAX_ABS_COORDINATE_MM`), fewer
        than :data:`MIN_FRAMES` frames, ``time_s`` that does not strictly increase, or steps of
        ``time_s`` too long for seconds (:data:`MAX_FRAME_STEP_S`).
    """
    path = Path(path)
    if walker_id is None:
        walker_id = path.name.removesuffix(".gz").removesuffix(".csv")
    raw = key = None
    if cache:
        try:
            raw = path.read_bytes()
        except OSError as err:
            raise unreadable_file(path, err) from err
        key = _content_key(raw)
        if key in _PARSED:
            _PARSED.move_to_end(key)
            time_s, positions = _PARSED[key]
            return Walker(walker_id, time_s.copy(), positions.copy())
    values = _plain_values(path, raw)
    if values is None:
        values = _checked_values(path)
    if values.shape[0] < MIN_FRAMES:
        raise WalkerSetError(path, f"has {values.shape[0]} frames; at least {MIN_FRAMES} are "
                                   "needed to fit a gait", line=2)
    steps = np.diff(values[:, 0])
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        raise WalkerSetError(path, f"time {values[k, 0]:g} s does not increase on the previous "
                                   f"{values[k - 1, 0]:g} s", line=k + 2, column="time_s")
    step = float(np.median(steps))
    if step > MAX_FRAME_STEP_S:
        hint = (" It looks like milliseconds: time_s must be in seconds (divide it by 1000)."
                if 1.0 <= step <= 100.0 else " time_s must be in seconds.")
        raise WalkerSetError(path, f"time_s advances by {step:g} per frame, a sampling rate of "
                                   f"{1 / step:.3g} Hz (at least {1 / MAX_FRAME_STEP_S:g} Hz is "
                                   f"needed).{hint}", line=3, column="time_s")
    positions = values[:, 1:].reshape(-1, N_JOINTS, 3)
    walker = Walker(walker_id, values[:, 0], positions)
    _warn_if_implausible(walker, path)
    if key is not None and _array_bytes(walker) <= (PARSED_CACHE_BYTES if room is None else room):
        _PARSED[key] = (walker.time_s.copy(), walker.positions.copy())
        _PARSED_SIZE[0] += _array_bytes(walker)
        while _PARSED_SIZE[0] > PARSED_CACHE_BYTES:
            _, (t, p) = _PARSED.popitem(last=False)
            _PARSED_SIZE[0] -= t.nbytes + p.nbytes
    return walker


def _array_bytes(walker: Walker) -> int:
    return walker.time_s.nbytes + walker.positions.nbytes


def _within_limits(values: np.ndarray) -> bool:
    """Whether every value is finite and within :data:`MAX_ABS_TIME_S` (time_s, the first column)
    or :data:`MAX_ABS_COORDINATE_MM` (the rest)."""
    if values.size == 0:
        return True
    time_s, coordinates = values[:, 0], values[:, 1:]  # min and max are NaN if a value is NaN
    return bool(-MAX_ABS_TIME_S <= time_s.min() and time_s.max() <= MAX_ABS_TIME_S
                and -MAX_ABS_COORDINATE_MM <= coordinates.min()
                and coordinates.max() <= MAX_ABS_COORDINATE_MM)


def _checked_values(path: Path) -> np.ndarray:
    """The values of any trajectory file, checked, with a message naming the line and the column
    of the first problem (the header, a cell that is not a finite number or is too large)."""
    try:
        with _open_text(path) as handle:
            first = handle.readline()
    except UNREADABLE as err:
        raise unreadable_file(path, err) from err
    header = [h.strip() for h in next(csv.reader([first]), [])]
    expected = list(TRAJECTORY_COLUMNS)
    for i, name in enumerate(expected):
        if name not in header:
            raise WalkerSetError(path, "missing column; expected time_s then <joint>_x, _y, _z "
                                       "for the 15 joints in order", line=1, column=name)
        if header[i] != name:
            raise WalkerSetError(path, f"column {i + 1} is {header[i]!r}, expected {name!r}",
                                 line=1, column=header[i])
    if len(header) > len(expected):
        raise WalkerSetError(path, "unexpected extra column", line=1, column=header[len(expected)])
    try:
        table = pd.read_csv(path, dtype=float, engine="c", skipinitialspace=True)
    except (EOFError, OSError, zlib.error) as err:
        raise unreadable_file(path, err) from err
    except (ValueError, pd.errors.ParserError):
        raise _locate_bad_cell(path, header) from None
    values = table.to_numpy()
    if not _within_limits(values):
        raise _locate_bad_cell(path, header)
    return values


_PLAIN_HEADER = (",".join(TRAJECTORY_COLUMNS) + "\n").encode("ascii")
_PLAIN_CHARACTERS = b"0123456789.-,\n"
_PLAIN_HEADER_LETTERS = _PLAIN_HEADER.translate(None, _PLAIN_CHARACTERS)


def _plain_values(path: Path, raw: bytes | None) -> np.ndarray | None:
    """The values of a trajectory file in the writer's layout, or None for any other file.

    The layout: a name ending in ``.csv`` or ``.csv.gz``, exactly the header line of
    :data:`TRAJECTORY_COLUMNS`, then lines made only of digits, ``.``, ``-``, commas and ``\\n``,
    each of 46 cells, every value finite and within the limits of :func:`_within_limits`. Such a
    file holds no quotes, spaces or other line ends, so its cells are the very strings that
    :func:`_checked_values` reads, and pandas converts them with the same function: the values are
    the same, bit for bit. (None of pandas' missing-value words is made of these characters; an
    empty cell, a short or a long row fail here.) It is quicker only because pandas neither looks
    for missing values nor names 46 columns, and parses the file in one piece rather than in
    chunks (``low_memory=False``, which changes no number of a column typed float). Any other or
    damaged file gives None, and :func:`_checked_values` then reads it and names its problem.

    ``raw`` is the file's bytes if they were read already.
    """
    if not path.name.endswith((".csv", ".csv.gz")):
        return None
    try:
        if raw is None:
            raw = path.read_bytes()
        if path.suffix == ".gz":  # one whole gzip member, its checksum right, nothing after it
            packed = zlib.decompressobj(wbits=31)
            raw = packed.decompress(raw)
            if not packed.eof or packed.unused_data:
                return None
    except (OSError, zlib.error):
        return None
    # the header, then only the characters of plain numbers (what is left of the whole file once
    # they are deleted is what is left of the header alone)
    if (not raw.startswith(_PLAIN_HEADER)
            or raw.translate(None, _PLAIN_CHARACTERS) != _PLAIN_HEADER_LETTERS):
        return None
    try:
        table = pd.read_csv(io.BytesIO(raw), header=None, skiprows=1, dtype=np.float64,
                            na_filter=False, engine="c", low_memory=False)
    except ValueError:  # a cell that is not a number, a short or a long row; or no rows
        return None
    values = table.to_numpy()
    if values.shape[1] != len(TRAJECTORY_COLUMNS) or not _within_limits(values):
        return None
    return values


def _warn_if_implausible(walker: Walker, path: Path) -> None:
    z = walker.positions[..., 2]
    height = float(np.median(z[:, 0]) - np.median(np.minimum(z[:, 11], z[:, 14])))
    low, high = PLAUSIBLE_BODY_HEIGHT_MM
    if not (low <= height <= high):
        logger.warning("%s: the head is %.0f units above the ankles; walker sets are in "
                       "millimetres, so a body of %.0f mm is implausible (expected %g to %g mm).",
                       path, height, height, low, high)


def _warn_unlisted(folder: Path, files: dict[str, Path]) -> None:
    """Warn of trajectory files in ``folder`` that walkers.csv does not list (a row deleted by
    hand): they are not part of the set. Other CSV files (their first line is not the trajectory
    header) are not trajectories and pass in silence."""
    listed = {p.name for p in files.values()}
    header = ",".join(TRAJECTORY_COLUMNS)
    unlisted = []
    for candidate in sorted(folder.iterdir()):
        name = candidate.name
        if name in listed or not name.endswith((".csv", ".csv.gz")) or name.startswith("walkers."):
            continue
        try:
            with _open_text(candidate) as handle:
                first = handle.readline().strip()
        except UNREADABLE:
            continue
        if first.replace(" ", "") == header:
            unlisted.append(name)
    if unlisted:
        shown = ", ".join(unlisted[:5]) + (f" and {len(unlisted) - 5} more" if len(unlisted) > 5
                                           else "")
        logger.warning("%s: %d trajectory file(s) have no row in %s and are not part of the set: "
                       "%s. Add their rows to walkers.csv, or move the files out of the folder.",
                       folder, len(unlisted), "walkers.csv", shown)


def read_walker_set(path: Path | str, *, lazy: bool = False) -> WalkerSet:
    """Read a walker set folder, checking every file.

    Parameters
    ----------
    path : path-like
        Folder with ``walkers.csv`` (or ``.csv.gz``) and one ``<walker_id>.csv`` (or ``.csv.gz``)
        per listed walker.
    lazy : bool
        Read ``walkers.csv`` and find every trajectory file now, but read (and check) each
        trajectory only when its walker is used (:meth:`WalkerSet.from_files`): for sets too large
        to hold in memory, e.g. to fit them in chunks.

    Returns
    -------
    WalkerSet

    Raises
    ------
    WalkerSetError
        If a file is missing or malformed; the message names the file, line and column.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise WalkerSetError(folder, "is not a folder; a walker set is a folder with walkers.csv "
                                     "and one trajectory file per walker")
    table_path = _find_file(folder, "walkers")
    if table_path is None:
        raise WalkerSetError(folder / "walkers.csv", "file not found; a walker set needs a "
                                                     "walkers.csv listing its walkers")
    attributes = read_attributes(table_path)
    files = {}
    for offset, wid in enumerate(attributes["walker_id"]):
        traj_path = _find_file(folder, wid)
        if traj_path is None:
            raise WalkerSetError(table_path, f"walker {wid!r} has no trajectory file "
                                             f"({wid}.csv or {wid}.csv.gz) in {folder}",
                                 line=offset + 2, column="walker_id")
        files[wid] = traj_path
    _warn_unlisted(folder, files)
    if lazy:
        return WalkerSet.from_files(attributes, files, path=folder)
    walkers: list[Walker] = []
    cache, held = True, 0  # held: bytes of this set's walkers in the cache
    for wid, traj_path in files.items():
        room = PARSED_CACHE_BYTES - held
        walkers.append(read_trajectory(traj_path, wid, cache=cache, room=room))
        size = _array_bytes(walkers[-1])
        # A set too large for the cache would find none of it there again (each walker would push
        # out an earlier one): judged first by the first walker's size, then, should the later
        # walkers be longer, by the first that does not fit beside those kept, after which none
        # is hashed or kept.
        if cache and size <= room and (held or len(files) * size <= PARSED_CACHE_BYTES):
            held += size
        else:
            cache = False
    logger.info("Read %d walkers from %s", len(walkers), folder)
    return WalkerSet(attributes, walkers, path=folder)


# --------------------------------------------------------------------------------------------
# Writing


def merge_walker_sets(walker_sets: list[WalkerSet]) -> WalkerSet:
    """One walker set holding the walkers of several (e.g. imports of different formats).

    Attribute columns are united (a column missing from a set is empty for its walkers). Walker ids
    must be unique across the sets.

    Raises
    ------
    ValueError
        If a walker id occurs in two sets, naming both.
    """
    if not walker_sets:
        raise ValueError("No walker sets to merge.")
    seen: dict[str, str] = {}
    for walker_set in walker_sets:
        where = str(walker_set.path or "a walker set")
        for wid in walker_set.ids:
            if wid in seen:
                raise ValueError(f"Walker id {wid!r} is in both {seen[wid]} and {where}; walker "
                                 "ids must be unique in a set (rename one of the walkers).")
            seen[wid] = where
    table = pd.concat([ws.attributes for ws in walker_sets], ignore_index=True, sort=False)
    walkers = [w for ws in walker_sets for w in ws]
    return WalkerSet(table, walkers)


def format_cell(value) -> str:
    """A ``walkers.csv`` cell: empty for a missing value, whole floats without ``.0``."""
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def write_walker_set(walker_set: WalkerSet, path: Path | str, *, compress: bool = False,
                     decimals: int = 3) -> Path:
    """Write a walker set into a new (or empty) folder, all or nothing; never overwrites.

    The files are written into a hidden folder beside the destination, which is then renamed to
    the destination in one step (:func:`stimuli.outputs.write_folder`): an error or a crash leaves
    no half-written set (a crash leaves that hidden folder, which the next write to the same
    destination removes).

    Parameters
    ----------
    walker_set : WalkerSet
    path : path-like
        Destination folder; created if missing, refused if it holds any file.
    compress : bool
        Write ``.csv.gz`` trajectory files (``walkers.csv`` stays plain text). The gzip header
        carries no time stamp, so the same set gives the same bytes.
    decimals : int
        Decimal places for positions (mm); 3 gives micrometre resolution. Times (s) get at least 6,
        so that a rate such as 120 Hz (steps of 0.008333 s) stays evenly sampled.

    Returns
    -------
    Path
        The folder written.

    Raises
    ------
    FileExistsError
        If the destination holds any file, or is a file (also when another process filled it
        while this one was writing).
    """
    folder = Path(path)
    not_empty = FileExistsError(f"{folder} is not empty; a walker set is written into a new or "
                                "empty folder so that no data file is ever overwritten.")
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise not_empty
    write_folder(folder, lambda partial: _write_set_files(walker_set, partial, compress=compress,
                                                          decimals=decimals), what="a walker set")
    logger.info("Wrote %d walkers to %s", len(walker_set), folder)
    return folder


def write_attribute_table(table: pd.DataFrame, path: Path | str) -> None:
    """Write a ``walkers.csv`` table to a new file (``open(..., "x")``: never over another)."""
    with open(path, "x", encoding="utf-8", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(list(table.columns))
        for row in table.itertuples(index=False):
            writer.writerow([format_cell(v) for v in row])


def _write_set_files(walker_set: WalkerSet, folder: Path, *, compress: bool,
                     decimals: int) -> None:
    write_attribute_table(walker_set.attributes, folder / "walkers.csv")
    header = ",".join(TRAJECTORY_COLUMNS) + "\n"
    fmt = [f"%.{max(decimals, 6)}f"] + [f"%.{decimals}f"] * (len(TRAJECTORY_COLUMNS) - 1)
    for walker in walker_set:
        data = np.column_stack([walker.time_s, walker.positions.reshape(walker.n_frames, -1)])
        buffer = io.StringIO()
        buffer.write(header)
        np.savetxt(buffer, data, fmt=fmt, delimiter=",")
        text = buffer.getvalue()
        name = f"{walker.walker_id}.csv" + (".gz" if compress else "")
        if compress:
            with open(folder / name, "xb") as raw, gzip.GzipFile(
                filename="", mode="wb", fileobj=raw, mtime=0
            ) as packed:
                packed.write(text.encode("utf-8"))
        else:
            with open(folder / name, "x", encoding="utf-8", newline="") as handle:
                handle.write(text)
