"""Is the study balanced? Sessions that are missing or incomplete, per scale, observer and viewpoint.

The mean rating r of a scale averages each walker over the observers and viewpoints of that scale.
When one observer lacks a complete session at a viewpoint that the others rated (the session never
started, was stopped, or its file is missing), r for that scale mixes viewpoints unevenly. The
analysis still runs, but :func:`design_warnings` lists every such gap, naming the scale, the
observer and the viewpoint, and the report and the printed summary show them prominently.

With a schedule (``--schedule schedule.csv``, the file ``python -m experiment schedule`` wrote, read
by :func:`read_schedule_rows`) the planned sessions are known too: every planned
session without a file is listed, and a session file that the schedule does not plan, or plans with
another scale or viewpoint, is refused (the schedule and the data do not belong together).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from experiment.formats.schedule import read_schedule

from .sessionfile import RatingsError


def read_schedule_rows(path: Path | str) -> list[dict]:
    """The sessions a schedule CSV plans: ``observer, session, scale, viewpoint_deg`` per row.

    The file is read and checked by :func:`experiment.formats.schedule.read_schedule`, the reader
    the runner uses, so the analysis accepts exactly the schedules the runner runs.

    Raises
    ------
    experiment.formats.ScheduleError
        Naming the file, line and column of a problem.
    """
    return [{"observer": row.observer, "scale": str(row.scale), "session": row.session,
             "viewpoint_deg": row.viewpoint_deg, "source": str(path)}
            for row in read_schedule(path)]


def check_against_schedule(sessions: pd.DataFrame, schedule: list[dict], folder: Path) -> None:
    """Refuse a session file that the schedule does not plan, or plans differently.

    ``sessions`` is the sessions table (``file`` relative to ``folder``).

    Raises
    ------
    RatingsError
        Naming the session file and the schedule.
    """
    planned = {(r["observer"], r["session"]): r for r in schedule}
    for s in sessions.itertuples(index=False):
        row = planned.get((s.observer, s.session))
        path = Path(folder) / s.file
        where = schedule[0]["source"] if schedule else "the schedule"
        if row is None:
            raise RatingsError(path, f"observer {s.observer!r} session {s.session} is not in "
                                     f"the schedule {where}; is it the study's schedule?")
        for key in ("scale", "viewpoint_deg"):
            if row[key] != getattr(s, key):
                raise RatingsError(path, f"the schedule {where} plans observer "
                                         f"{s.observer!r} session {s.session} with {key} "
                                         f"{row[key]!r}, but this file has {getattr(s, key)!r}")


def design_warnings(sessions: pd.DataFrame, schedule: list[dict] | None = None) -> list[str]:
    """One line per gap in the design (see the module docstring); empty when balanced.

    A gap is an observer of a scale without a complete session at a viewpoint that occurs in the
    scale (in its files or its schedule rows), or a planned session without a file.

    Parameters
    ----------
    sessions : DataFrame
        The sessions table of :class:`analysis.ratings.RatingData` (observer, scale, session,
        viewpoint_deg, n_trials, n_planned, complete).
    schedule : list of dict, optional
        :func:`read_schedule_rows`.
    """
    schedule = schedule or []
    out, listed = [], set()
    n = len(sessions)
    column = {c: sessions[c].tolist() if c in sessions else [None] * n
              for c in ("observer", "scale", "session", "viewpoint_deg", "n_trials", "n_planned",
                        "complete")}
    have = set(zip(column["observer"], column["session"]))
    for row in sorted(schedule, key=lambda r: (r["scale"], r["observer"], r["session"])):
        if (row["observer"], row["session"]) not in have:
            listed.add((row["scale"], row["observer"], row["viewpoint_deg"]))
            out.append(f"{row['scale']}: observer {row['observer']} session {row['session']} "
                       f"({row['viewpoint_deg']}°) is planned in the schedule but has no file")
    # One pass over the sessions: the first session of each (scale, observer, viewpoint) cell, and
    # each scale's viewpoints and observers (from its files and its schedule rows).
    cells: dict[tuple, int] = {}
    views: dict[str, set] = {}
    observers: dict[str, set] = {}
    for i, (scale, observer, view) in enumerate(zip(column["scale"], column["observer"],
                                                    column["viewpoint_deg"])):
        cells.setdefault((scale, observer, view), i)
        views.setdefault(scale, set()).add(view)
        observers.setdefault(scale, set()).add(observer)
    for r in schedule:
        views.setdefault(r["scale"], set()).add(r["viewpoint_deg"])
        observers.setdefault(r["scale"], set()).add(r["observer"])
    for scale in sorted(views):
        for observer in sorted(observers[scale]):
            for view in sorted(views[scale]):
                i = cells.get((scale, observer, view))
                if (i is not None and bool(column["complete"][i])) or \
                        (i is None and (scale, observer, view) in listed):
                    continue
                why = ("no session file" if i is None else
                       f"its session {int(column['session'][i])} is incomplete, "
                       f"{int(column['n_trials'][i])} of {int(column['n_planned'][i])} "
                       "trials")
                out.append(f"{scale}: observer {observer} has no complete session from {view}° "
                           f"({why})")
    return out
