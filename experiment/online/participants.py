"""Prolific participants mapped to schedule observers, for a study on a static host.

Under JATOS a link without ``?observer=`` gets the next free schedule row through the batch
session (``study.js``). A static web host has no server to hand out rows, so there the lab gives
the export a list: ``export-online --participants CSV``, one row per participant::

    PROLIFIC_PID,observer
    5f0c0ffee0000000000000aa,01
    60aa11bb22cc33dd44ee55ff,02

Each Prolific ID appears once and each observer once (one person per schedule row, never two:
the map is checked for collisions here, so none can occur on the page), and every observer must
be in the schedule. The page reads ``PROLIFIC_PID`` from the link Prolific opens
(``…/index.html?PROLIFIC_PID={{%PROLIFIC_PID%}}``) and takes that participant's row; a Prolific ID
that is not in the list is told so and not let in.

The page does not carry the IDs themselves, which would be public on a web host: it carries
``sha256(study_id + ":" + PROLIFIC_PID)`` (hex) for each, and computes the same digest of the ID
in its link (the browser's ``crypto.subtle``, available on ``https://``, ``localhost`` and file
URLs). The map is the lab's own record and stays with the lab.

This suits participants the lab knows before they start: an allow-list of a screening study,
a pre-registered pool, or the same people invited back. A study open to any new Prolific
participant needs the next free row, that is JATOS (see README.txt of the export).
"""

from __future__ import annotations

import csv
import hashlib
from collections.abc import Iterable
from pathlib import Path

from stimuli.files import open_text

COLUMNS = ("PROLIFIC_PID", "observer")


class ParticipantMapError(ValueError):
    """A participant map that cannot be used; the message names the file and line."""


def participant_digest(study_id: str, participant: str) -> str:
    """The digest the page compares: SHA-256 of ``study_id + ":" + participant``, in hex."""
    return hashlib.sha256(f"{study_id}:{participant}".encode()).hexdigest()


def read_participant_map(path: Path | str, observers: Iterable[str]) -> dict[str, str]:
    """Read and check a participant map (the rules are in the module docstring).

    Parameters
    ----------
    path : path-like
        CSV file with the header ``PROLIFIC_PID,observer``.
    observers : iterable of str
        The schedule's observer ids.

    Returns
    -------
    dict
        Prolific ID to observer id, in the file's order.

    Raises
    ------
    ParticipantMapError
        Naming the line of the first problem: a missing file or header, an empty cell, an
        observer not in the schedule, a Prolific ID or an observer given twice.
    """
    path = Path(path)
    known = list(dict.fromkeys(observers))
    try:
        with open_text(path) as handle:
            table = list(csv.reader(handle))
    except FileNotFoundError:
        raise ParticipantMapError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ParticipantMapError(f"{path}: cannot be read as a CSV file ({err})") from None
    if not table or [h.strip() for h in table[0]] != list(COLUMNS):
        found = ",".join(table[0]) if table else "an empty file"
        raise ParticipantMapError(f"{path}, line 1: the header must be {','.join(COLUMNS)}, "
                                  f"not {found!r}")
    mapping: dict[str, str] = {}
    line_of: dict[str, int] = {}
    for line, cells in enumerate(table[1:], start=2):
        if not any(c.strip() for c in cells):
            continue
        if len(cells) != 2 or not all(c.strip() for c in cells):
            raise ParticipantMapError(f"{path}, line {line}: needs a Prolific ID and an "
                                      f"observer id, got {cells!r}")
        participant, observer = (c.strip() for c in cells)
        if observer not in known:
            raise ParticipantMapError(f"{path}, line {line}: observer {observer!r} is not in the "
                                      f"schedule (its observers: {', '.join(known)})")
        if participant in mapping:
            raise ParticipantMapError(f"{path}, line {line}: Prolific ID {participant!r} is given "
                                      f"twice (line {line_of[participant]} too)")
        for other, taken in mapping.items():
            if taken == observer:
                raise ParticipantMapError(
                    f"{path}, line {line}: observer {observer!r} is given to two participants "
                    f"({other!r} on line {line_of[other]} and {participant!r}); each schedule "
                    "row is one person")
        mapping[participant] = observer
        line_of[participant] = line
    if not mapping:
        raise ParticipantMapError(f"{path}: no participants (one row per participant after the "
                                  f"header {','.join(COLUMNS)})")
    return mapping


def participant_table(study_id: str, mapping: dict[str, str]) -> dict:
    """The study document's ``participants`` entry: the digest of each ID to its observer."""
    return {"id_parameter": COLUMNS[0], "digest": "sha256(study_id:PROLIFIC_PID)",
            "observers": {participant_digest(study_id, p): o for p, o in mapping.items()}}
