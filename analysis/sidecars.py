"""The JSON sidecars of session files, and what the analysis checks with them.

Next to every ``…_beh.csv`` the experiment writes a ``…_beh.json`` (same stem), whose format is
:mod:`experiment.formats.sidecar` (``docs/formats.md``). It records, among much else, ``n_buttons``,
``n_trials_planned``, the planned ``walker_ids`` in presentation order, the ``schedule_row``
(observer, scale, labels, session, viewpoint, seed) and, in ``walker_set``, the checksums of the
rated walker set (:mod:`experiment.formats.checksums`).

The CSV is the data: a session without a sidecar, or with one that cannot be read (not JSON, not a
JSON object, another format or a newer version, or an entry missing), is still analysed, and the
sidecar's absence is reported. A sidecar that can be read is believed, so a value in it of the wrong
type or range, or one that contradicts its CSV, the other sidecars or the walker set given, is
refused with a :class:`RatingsError` that names the file and the key:

- ``n_buttons``: one value for the study (:func:`study_buttons`); ``--buttons`` must agree with it,
  and is used only when no sidecar records it;
- ``walker_set.trajectories_sha256``: must be that of the walker set being analysed. It pins the
  walkers' motion and ids, not their attributes: adding or correcting a column of ``walkers.csv``
  after the study keeps every session valid, while a walker whose motion changed (or a walker added,
  removed or reordered) is refused. A sidecar from before that checksum was recorded is compared by
  ``walkers_csv_sha256`` instead;
- ``n_trials_planned`` and ``walker_ids``: a session is complete when it holds that many trials, and
  its rows must be the planned walkers in the planned order;
- ``schedule_row``: observer, session, scale and viewpoint must be those of the file.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from experiment.formats.frametiming import FrameTimingSummary
from experiment.formats.labels import parse_scale
from experiment.formats.session import sidecar_path
from experiment.formats.sidecar import SidecarError, WalkerSetFacts
from experiment.formats.sidecar import read_sidecar as read_sidecar_record

from .sessionfile import RatingsError

logger = logging.getLogger(__name__)

NO_WINDOW = "no-window"
"""The display mode a sitting without a window records (``display.mode``)."""


@dataclass
class Sidecar:
    """What the analysis uses of one session's sidecar.

    ``status`` is ``"ok"``, ``"missing"`` or ``"unreadable"`` (then ``problem`` says why); the other
    fields are None (empty) unless the status is ``"ok"``.
    """

    path: Path
    status: str
    problem: str = ""
    n_buttons: int | None = None
    n_trials_planned: int | None = None
    walker_ids: list[str] | None = None
    schedule_row: dict = field(default_factory=dict)
    walker_set: WalkerSetFacts | None = None
    frame_timing: tuple[FrameTimingSummary, ...] = ()
    """The frame timing of the sittings that recorded one (window sittings)."""
    platform: str = "lab"
    """``lab`` (PsychoPy) or ``online`` (``experiment import-online``); ``lab`` when not recorded."""
    windowless: bool = False
    """Every sitting ran without a window (``run --simulate --no-window``, display mode
    :data:`NO_WINDOW`): no frame was shown, so none can have been dropped."""

    @property
    def note(self) -> str:
        """``ok``, ``missing`` or ``unreadable: <why>``, for the sessions table."""
        return f"unreadable: {self.problem}" if self.status == "unreadable" else self.status


def read_sidecar(csv_path: Path | str) -> Sidecar:
    """Read the sidecar of one session file.

    Returns
    -------
    Sidecar
        With ``status`` ``"missing"`` or ``"unreadable"`` when there is nothing to use.

    Raises
    ------
    RatingsError
        If the sidecar is a session sidecar but a value in it has the wrong type or range.
    """
    path = sidecar_path(csv_path)
    if not path.exists():
        return Sidecar(path, "missing")
    try:
        record = read_sidecar_record(path)
    except OSError as err:
        return Sidecar(path, "unreadable", f"cannot be read ({err.strerror})")
    except SidecarError as err:
        if err.unreadable:
            return Sidecar(path, "unreadable", err.problem)
        raise RatingsError(path, err.problem) from None
    return Sidecar(path, "ok", n_buttons=record.n_buttons,
                   n_trials_planned=record.n_trials_planned, walker_ids=list(record.walker_ids),
                   schedule_row=record.schedule_row.to_dict(), walker_set=record.walker_set,
                   frame_timing=tuple(t.frame_timing for t in record.sittings
                                      if t.frame_timing is not None),
                   platform=record.platform or "lab",
                   windowless=bool(record.sittings) and all(
                       t.display.get("mode") == NO_WINDOW for t in record.sittings))


def study_buttons(sidecars: list[Sidecar], given: int | None, default: int) -> tuple[int, str]:
    """The study's number of buttons, and where it came from (``sidecars``, ``--buttons``,
    ``default``).

    Raises
    ------
    RatingsError
        If two sidecars disagree, or ``given`` disagrees with them.
    """
    recorded = [s for s in sidecars if s.n_buttons is not None]
    for other in recorded[1:]:
        if other.n_buttons != recorded[0].n_buttons:
            raise RatingsError(other.path, f"records n_buttons = {other.n_buttons}, but "
                                           f"{recorded[0].path} records {recorded[0].n_buttons}; "
                                           "sessions rated on different scales cannot be "
                                           "analysed together")
    if recorded:
        value = recorded[0].n_buttons
        if given is not None and given != value:
            raise RatingsError(recorded[0].path, f"records n_buttons = {value}, but --buttons "
                                                 f"{given} was given; leave --buttons out (the "
                                                 f"sidecars give it) or pass --buttons {value}")
        return value, "sidecars"
    return (given, "--buttons") if given is not None else (default, "default")


def _short(digest: str) -> str:
    return f"{digest[:12]}…"


def check_walker_set(sidecar: Sidecar, current: WalkerSetFacts | None,
                     set_dir: Path | str | None) -> None:
    """Refuse a session whose sidecar records other walkers than ``current`` (the facts of the set
    being analysed, :func:`experiment.formats.checksums.walker_set_facts`); see the module
    docstring."""
    recorded = sidecar.walker_set
    if current is None or recorded is None:
        return
    if recorded.trajectories_sha256 is not None:
        if recorded.trajectories_sha256 == current.trajectories_sha256:
            return
        raise RatingsError(sidecar.path, f"the session was run with the walker set "
                                         f"{recorded.path} (trajectories sha256 "
                                         f"{_short(recorded.trajectories_sha256)}), but --walkers "
                                         f"{set_dir} has trajectories sha256 "
                                         f"{_short(current.trajectories_sha256)}: walkers that "
                                         "move differently (or other or reordered walkers), even "
                                         "if the ids are the same; analyse against the walker set "
                                         "that was rated (only its attributes may have changed)")
    if recorded.walkers_csv_sha256 is not None and \
            recorded.walkers_csv_sha256 != current.walkers_csv_sha256:
        raise RatingsError(sidecar.path, f"the session was run with the walker set "
                                         f"{recorded.path} (walkers.csv sha256 "
                                         f"{_short(recorded.walkers_csv_sha256)}), but --walkers "
                                         f"{set_dir} has walkers.csv sha256 "
                                         f"{_short(current.walkers_csv_sha256 or '(none)')}: a "
                                         "different walker set, even if its ids are the same "
                                         "(this sidecar is older than the trajectories checksum, "
                                         "so walkers.csv is compared); analyse against the walker "
                                         "set that was rated")


def check_session(sidecar: Sidecar, frame: pd.DataFrame, facts: dict) -> None:
    """Check a session's rows and file-name facts (observer, session, task, viewpoint, scale if
    known) against its sidecar."""
    if sidecar.status != "ok":
        return
    row = sidecar.schedule_row
    for key in ("observer", "session", "viewpoint_deg", "scale"):
        if key in row and facts.get(key) is not None and row[key] != facts[key]:
            raise RatingsError(sidecar.path, f"its schedule row gives {key} {row[key]!r}, but "
                                             f"the session file holds {facts[key]!r}; the "
                                             "sidecar belongs to another session")
    if "scale" in row and facts.get("scale") is None and \
            parse_scale(row["scale"]).task_label != facts["task"]:
        raise RatingsError(sidecar.path, f"its schedule row gives the scale {row['scale']!r}, but "
                                         f"the file name has the task label {facts['task']!r}")
    planned = sidecar.n_trials_planned
    if planned is not None and len(frame) > planned:
        raise RatingsError(frame["source"].iloc[0], f"holds {len(frame)} trials, but its sidecar "
                                                    f"{sidecar.path.name} plans {planned}")
    if sidecar.walker_ids is not None and len(frame):
        shown = frame["walker_id"].to_list()
        for k, (seen, plan) in enumerate(zip(shown, sidecar.walker_ids)):
            if seen != plan:
                raise RatingsError(frame["source"].iloc[0],
                                   f"{seen!r} is trial {k + 1}, but the sidecar "
                                   f"{sidecar.path.name} plans {plan!r}; the file and its "
                                   "sidecar do not belong together",
                                   line=int(frame["line"].iloc[k]), column="walker_id")
