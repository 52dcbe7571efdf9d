"""Walker attributes from a lab's own table: reading it, matching it to a walker set, updating a set.

A lab keeps one table of everyone it recorded, ``attributes.csv``: a ``walker_id`` column and any of
``sex`` (``female``/``male``), ``age_years``, ``weight_kg``, ``height_cm``, ``source`` and further
columns, in any order. An import, a merge or ``python -m stimuli attributes`` takes the rows whose
``walker_id`` is a walker of the set and leaves the other rows alone (a lab-wide table covers more
walkers than one import); what matched is reported (:class:`AttributeMatch`).

Updating a set (:func:`update_set_attributes`) changes only its ``walkers.csv``, the table of the
walkers' attributes; the trajectories, the recorded motion, are never touched. The new table is
written beside the old one and renamed over it in one step, after the old one has been copied to
``walkers-history/walkers-<date>T<time>.csv`` in the set folder, so that every earlier version stays.
An empty cell in the given table leaves the walker's value as it is; a cell that would change a
value already filled in is refused unless ``replace`` is given.
"""

from __future__ import annotations

import contextlib
import csv
import logging
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .checks import ParameterError
from .files import open_text, write_new
from .walkerset import (
    UNREADABLE,
    WALKER_ID_PATTERN,
    WalkerSetError,
    check_attribute_cells,
    format_cell,
    read_attributes,
    typed_attributes,
    unreadable_file,
    write_attribute_table,
)

logger = logging.getLogger(__name__)

HISTORY_FOLDER = "walkers-history"
"""Sub-folder of a walker set that keeps the earlier versions of its ``walkers.csv``."""


def read_attribute_table(path: Path | str) -> pd.DataFrame:
    """Read a lab's table of walker attributes: ``walker_id`` and any further columns.

    Returns
    -------
    DataFrame
        Every cell as a stripped string (``""`` for empty), one row a walker, blank lines skipped.

    Raises
    ------
    WalkerSetError
        On a missing ``walker_id`` column, an empty or repeated column name, a bad or duplicate id,
        a row of the wrong length, an unknown sex or a number out of range (the message names the
        file, line and column).
    """
    path = Path(path)
    try:
        with open_text(path) as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise WalkerSetError(path, "attributes file not found") from None
    except UNREADABLE as err:
        raise unreadable_file(path, err) from err
    if not rows or "walker_id" not in [h.strip() for h in rows[0]]:
        raise WalkerSetError(path, "the header must name a walker_id column", line=1,
                             column="walker_id")
    header = [h.strip() for h in rows[0]]
    for i, name in enumerate(header):
        if not name:
            raise WalkerSetError(path, f"column {i + 1} has no name", line=1)
        if header.index(name) != i:
            raise WalkerSetError(path, "column name appears twice", line=1, column=name)
    records, seen = [], {}
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise WalkerSetError(path, f"has {len(row)} cells, the header has {len(header)}",
                                 line=line)
        record = dict(zip(header, (cell.strip() for cell in row)))
        wid = record["walker_id"]
        if not WALKER_ID_PATTERN.match(wid) or wid in seen:
            problem = (f"duplicate walker id {wid!r} (first on line {seen[wid]})" if wid in seen
                       else f"invalid walker id {wid!r}")
            raise WalkerSetError(path, problem, line=line, column="walker_id")
        seen[wid] = line
        check_attribute_cells(path, record, line)
        records.append(record)
    return pd.DataFrame.from_records(records, columns=header)


class AttributeConflictError(ParameterError):
    """Given attributes would change values that are already filled in (and ``replace`` is off).

    A :class:`~stimuli.checks.ParameterError` of ``replace``, so that a command's message names
    its flag (``--replace``) and the library's the parameter."""

    def __init__(self, template: str):
        super().__init__("replace", template)


@dataclass
class AttributeMatch:
    """What matching a table of attributes to a walker set found and did.

    Attributes
    ----------
    table : DataFrame
        The walkers' attributes after the update, typed as :func:`~stimuli.walkerset.
        read_attributes` returns them.
    origin : str
        Where the given attributes came from (a file name), for messages.
    matched : list of str
        Walkers of the set with a row in the given table.
    without_row : list of str
        Walkers of the set without a row (their attributes are unchanged).
    other_rows : list of str
        Walker ids of rows for no walker of the set (left alone).
    added_columns : list of str
        Columns new to the set.
    filled : list of (walker_id, column, new)
        Empty cells given a value.
    changed : list of (walker_id, column, old, new)
        Cells whose value changed.
    """

    table: pd.DataFrame
    origin: str
    matched: list[str] = field(default_factory=list)
    without_row: list[str] = field(default_factory=list)
    other_rows: list[str] = field(default_factory=list)
    added_columns: list[str] = field(default_factory=list)
    filled: list[tuple[str, str, str]] = field(default_factory=list)
    changed: list[tuple[str, str, str, str]] = field(default_factory=list)

    def summary(self) -> str:
        """One line: how many rows matched, and what changed."""
        n = len(self.matched) + len(self.other_rows)
        text = (f"{self.origin}: {len(self.matched)} of {n} row{'' if n == 1 else 's'} matched "
                f"walkers of the set")
        if self.other_rows:
            text += f" ({len(self.other_rows)} for other walkers: {_few(self.other_rows)})"
        if self.without_row:
            text += (f"; {len(self.without_row)} walker{'' if len(self.without_row) == 1 else 's'}"
                     f" without a row: {_few(self.without_row)}")
        return text + "."


def _few(ids: list[str], n: int = 5) -> str:
    return ", ".join(ids[:n]) + (f", … ({len(ids) - n} more)" if len(ids) > n else "")


def _same(old: str, new: str) -> bool:
    """Whether two cells hold the same value: equal numbers (70 and 70.0), else equal text."""
    try:
        return math.isclose(float(old), float(new), rel_tol=1e-12, abs_tol=0.0)
    except ValueError:
        return old == new


def attach_attributes(attributes: pd.DataFrame, given: pd.DataFrame, *, origin: str = "attributes",
                      replace: bool = False) -> AttributeMatch:
    """Apply the rows of ``given`` (:func:`read_attribute_table`) to a set's ``attributes``.

    Parameters
    ----------
    attributes : DataFrame
        The set's attributes (:attr:`WalkerSet.attributes`).
    given : DataFrame
        ``walker_id`` and further columns, cells as strings; rows for walkers that are not in the
        set are left alone, empty cells change nothing, new columns are appended.
    origin : str
        Name of the given table, for messages.
    replace : bool
        Allow changing a value that is already filled in.

    Returns
    -------
    AttributeMatch

    Raises
    ------
    AttributeConflictError
        If ``replace`` is off and a given value differs from one already filled in (every such cell
        is listed).
    """
    ids = [str(w) for w in attributes["walker_id"]]
    strings = {c: [format_cell(v) for v in attributes[c]] for c in attributes.columns}
    given_ids = [str(w) for w in given["walker_id"]]
    match = AttributeMatch(attributes, origin)
    match.matched = [w for w in ids if w in set(given_ids)]
    match.without_row = [w for w in ids if w not in set(given_ids)]
    match.other_rows = [w for w in given_ids if w not in set(ids)]
    position = {w: i for i, w in enumerate(ids)}
    for column in given.columns:
        if column == "walker_id":
            continue
        if column not in strings:
            strings[column] = [""] * len(ids)
            match.added_columns.append(column)
        for wid, new in zip(given_ids, given[column]):
            new = "" if new is None or (isinstance(new, float) and math.isnan(new)) else str(new)
            if wid not in position or new == "":
                continue
            old = strings[column][position[wid]]
            if old == "":
                match.filled.append((wid, column, new))
            elif not _same(old, new):
                match.changed.append((wid, column, old, new))
            else:
                continue
            strings[column][position[wid]] = new
    if match.changed and not replace:
        cells = "; ".join(f"{w} {c}: {o} → {n}" for w, c, o, n in match.changed[:10])
        more = f" (and {len(match.changed) - 10} more)" if len(match.changed) > 10 else ""
        raise AttributeConflictError(
            f"{origin} would change {len(match.changed)} value{'s' * (len(match.changed) != 1)} "
            f"already filled in: {cells}{more}. Nothing was changed (to replace them: {{the}}).")
    match.table = typed_attributes(pd.DataFrame(strings, columns=list(strings)))
    return match


@contextlib.contextmanager
def _exclusive(folder: Path):
    """Hold an OS lock on ``folder`` (POSIX ``flock``), so that two updates never interleave."""
    try:
        import fcntl
    except ImportError:  # Windows: no lock
        yield
        return
    handle = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise WalkerSetError(folder, "another command is changing this walker set's "
                                         "attributes right now; try again when it has finished"
                                 ) from None
        yield
    finally:
        os.close(handle)


def update_set_attributes(set_dir: Path | str, given: pd.DataFrame, *, origin: str = "attributes",
                          replace: bool = False, dry_run: bool = False
                          ) -> tuple[AttributeMatch, Path | None]:
    """Add or change attribute columns of a walker set's ``walkers.csv`` (module docstring).

    Parameters
    ----------
    set_dir : path-like
        The walker set folder.
    given : DataFrame
        The attributes (:func:`read_attribute_table`).
    origin : str
        Name of the given table, for messages.
    replace : bool
        Allow changing values already filled in.
    dry_run : bool
        Only report what would change: the values that would replace filled-in ones are listed in
        ``changed`` even without ``replace`` (which the real run then needs).

    Returns
    -------
    (AttributeMatch, Path or None)
        What matched and changed, and the copy of the previous ``walkers.csv`` (None if nothing
        was written).

    Raises
    ------
    WalkerSetError
        If the set has no plain ``walkers.csv``, or it is malformed.
    AttributeConflictError
        As :func:`attach_attributes`.
    """
    folder = Path(set_dir)
    table_path = folder / "walkers.csv"
    if not table_path.is_file():
        if (folder / "walkers.csv.gz").is_file():
            raise WalkerSetError(folder / "walkers.csv.gz", "a compressed walkers.csv cannot be "
                                 "updated; decompress it (gunzip) first")
        raise WalkerSetError(table_path, "file not found; a walker set needs a walkers.csv "
                                         "listing its walkers")
    with _exclusive(folder):
        match = attach_attributes(read_attributes(table_path), given, origin=origin,
                                  replace=replace or dry_run)
        if dry_run or not (match.filled or match.changed or match.added_columns):
            return match, None
        backup = _backup_path(folder)

        def write(partial: Path) -> None:
            write_attribute_table(match.table, partial)
            read_attributes(partial)  # what is written reads back
            backup.parent.mkdir(exist_ok=True)
            shutil.copy2(table_path, backup)
        write_new(table_path, write, replace=True)  # renamed over walkers.csv (stimuli.files)
    logger.info("Updated %s; the previous version is %s", table_path, backup)
    return match, backup


def _backup_path(folder: Path) -> Path:
    stamp = time.strftime("%Y-%m-%dT%H%M%S")
    path = folder / HISTORY_FOLDER / f"walkers-{stamp}.csv"
    k = 2
    while path.exists():
        path = folder / HISTORY_FOLDER / f"walkers-{stamp}-{k}.csv"
        k += 1
    return path
