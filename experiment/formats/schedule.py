"""The schedule file: one row per observer and session, written once and read strictly.

A schedule is a CSV file (UTF-8; a byte-order mark is accepted) with this header and one row per
session::

    observer,scale,left_label,right_label,session,viewpoint_deg,seed

``observer`` is a BIDS label, ``scale`` is ``first:second`` and the labels are its two poles in the
order shown (left, right), ``session`` is 1 … 99, ``viewpoint_deg`` 0 … 359 and ``seed``
0 … 2³¹ − 1. Every observer has one scale and one label side throughout, sessions 1, 2, … in order
without gaps, and distinct viewpoints; every session has its own seed. :func:`read_schedule` is the
one reader (the runner's and the analysis's): it refuses anything else, naming the file, the line
and the column. How a schedule is balanced is :mod:`experiment.schedule`'s business.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stimuli.checks import FileFormatError
from stimuli.files import open_text, write_text

from .labels import Scale, check_bids_label, parse_scale

SCHEDULE_COLUMNS: tuple[str, ...] = ("observer", "scale", "left_label", "right_label", "session",
                                     "viewpoint_deg", "seed")
"""The header of a schedule file, in order."""
MAX_SEED = 2**31 - 1
"""The largest session seed."""
MAX_SESSION = 99
"""The largest session number."""


class ScheduleError(FileFormatError):
    """A schedule file is malformed; the message names the file, the line and the column."""


@dataclass(frozen=True)
class ScheduleRow:
    """One session of one observer (a row of the schedule; ``schedule_row`` in a sidecar)."""

    observer: str
    scale: Scale
    left_label: str
    right_label: str
    session: int
    viewpoint_deg: int
    seed: int

    def to_dict(self) -> dict[str, Any]:
        """The row as the sidecar's ``schedule_row`` holds it (keys in the schedule's order)."""
        return {"observer": self.observer, "scale": str(self.scale),
                "left_label": self.left_label, "right_label": self.right_label,
                "session": self.session, "viewpoint_deg": self.viewpoint_deg, "seed": self.seed}

    @classmethod
    def from_dict(cls, document: Mapping[str, Any]) -> ScheduleRow:
        """The row from a ``schedule_row`` document, checked as :func:`read_schedule` checks a row.

        Raises
        ------
        KeyError
            Naming a missing key.
        ValueError
            Naming the key whose value is wrong.
        """
        missing = [key for key in SCHEDULE_COLUMNS if key not in document]
        if missing:
            raise KeyError(missing[0])
        cells = {key: document[key] for key in SCHEDULE_COLUMNS}
        for key in ("observer", "scale", "left_label", "right_label"):
            if not isinstance(cells[key], str):
                raise ValueError(f"{key!r} is {cells[key]!r}; expected a string")
        for key in ("session", "viewpoint_deg", "seed"):
            value = cells[key]
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{key!r} is {value!r}; expected a whole number")
        return _checked_row({k: str(v) for k, v in cells.items()},
                            lambda key, problem: ValueError(f"{key!r}: {problem}"))


def _checked_row(record: Mapping[str, str], error) -> ScheduleRow:
    """A row from its cells (strings), or ``error(column, problem)`` raised for the first bad one."""
    try:
        observer = check_bids_label("observer id", record["observer"])
    except ValueError as err:
        raise error("observer", str(err)) from None
    try:
        scale = parse_scale(record["scale"])
    except ValueError as err:
        raise error("scale", str(err)) from None
    labels = (record["left_label"], record["right_label"])
    if labels not in (scale.labels(True), scale.labels(False)):
        raise error("left_label", f"labels {labels[0]!r} and {labels[1]!r} are not the poles of "
                                  f"the scale {str(scale)!r}")
    numbers = {}
    for column, low, high in (("session", 1, MAX_SESSION), ("viewpoint_deg", 0, 359),
                              ("seed", 0, MAX_SEED)):
        try:
            value = int(record[column])
        except ValueError:
            raise error(column, f"{record[column]!r} is not a whole number") from None
        if not low <= value <= high:
            raise error(column, f"{value} is outside the allowed range [{low}, {high}]")
        numbers[column] = value
    return ScheduleRow(observer, scale, *labels, **numbers)


def schedule_text(rows: Sequence[ScheduleRow]) -> str:
    """The schedule file's text (header and rows, ``\\n`` line ends)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SCHEDULE_COLUMNS)
    for row in rows:
        writer.writerow([row.observer, str(row.scale), row.left_label, row.right_label,
                         row.session, row.viewpoint_deg, row.seed])
    return buffer.getvalue()


def write_schedule(rows: Sequence[ScheduleRow], path: Path | str) -> Path:
    """Write a schedule CSV, whole or not at all; an existing file is never overwritten.

    Raises
    ------
    FileExistsError
        If ``path`` exists.
    """
    path = Path(path)
    try:
        return write_text(path, schedule_text(rows))
    except FileExistsError:
        raise FileExistsError(f"{path} already exists; a schedule is never overwritten. Choose "
                              "another --out file (or delete this one if it was never used).")\
            from None


def read_schedule(path: Path | str) -> list[ScheduleRow]:
    """Read and check a schedule CSV (the rules are in the module docstring).

    Raises
    ------
    ScheduleError
        Naming the file, line and column of the first problem.
    """
    path = Path(path)
    try:
        with open_text(path) as handle:
            table = list(csv.reader(handle))
    except FileNotFoundError:
        raise ScheduleError(path, "file not found; make one with 'eigenwalkers "
                                  "schedule'") from None
    except OSError as err:
        raise ScheduleError(path, f"cannot be read ({err.strerror})") from None
    except (UnicodeDecodeError, csv.Error) as err:
        raise ScheduleError(path, f"cannot be read as a CSV file ({err})") from None
    if not table or [h.strip() for h in table[0]] != list(SCHEDULE_COLUMNS):
        raise ScheduleError(path, f"the header must be {', '.join(SCHEDULE_COLUMNS)}", 1)
    rows: list[ScheduleRow] = []
    for offset, cells in enumerate(table[1:]):
        line = offset + 2
        if len(cells) != len(SCHEDULE_COLUMNS):
            raise ScheduleError(path, f"has {len(cells)} cells, the header has "
                                      f"{len(SCHEDULE_COLUMNS)}", line)
        record = dict(zip(SCHEDULE_COLUMNS, (c.strip() for c in cells)))
        rows.append(_checked_row(record, lambda column, problem, line=line:
                                 ScheduleError(path, problem, line, column)))
    if not rows:
        raise ScheduleError(path, "lists no sessions", 2)
    _check_observers(path, rows)
    return rows


def _check_observers(path: Path, rows: list[ScheduleRow]) -> None:
    first_line: dict[str, int] = {}
    for offset, row in enumerate(rows):
        line = offset + 2
        if row.observer not in first_line:
            first_line[row.observer] = line
            continue
        ref = rows[first_line[row.observer] - 2]
        if (row.scale, row.left_label) != (ref.scale, ref.left_label):
            raise ScheduleError(path, f"observer {row.observer!r} has scale {str(row.scale)!r} "
                                      f"with {row.left_label!r} on the left here, but "
                                      f"{str(ref.scale)!r} with {ref.left_label!r} on line "
                                      f"{first_line[row.observer]}", line, "scale")
    for observer in first_line:
        mine = [(offset + 2, r) for offset, r in enumerate(rows) if r.observer == observer]
        sessions = [r.session for _, r in mine]
        if sessions != list(range(1, len(mine) + 1)):
            raise ScheduleError(path, f"observer {observer!r} has sessions {sessions}; they must "
                                      f"be 1 … {len(mine)} in order", mine[0][0], "session")
        views = [r.viewpoint_deg for _, r in mine]
        if len(set(views)) != len(views):
            raise ScheduleError(path, f"observer {observer!r} has the viewpoints {views}; each "
                                      "must appear once", mine[0][0], "viewpoint_deg")
    seeds = [r.seed for r in rows]
    if len(set(seeds)) != len(seeds):
        dup = next(s for s in seeds if seeds.count(s) > 1)
        line = len(seeds) - seeds[::-1].index(dup) + 1
        raise ScheduleError(path, f"seed {dup} is used by two sessions; every session needs "
                                  "its own", line, "seed")
