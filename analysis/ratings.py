"""Reading a study's session files, the oriented score, and the mean ratings.

:func:`read_ratings` reads every session file under a folder, each checked by
:func:`analysis.sessionfile.read_session` (which names file, line and column of any problem), with its
JSON sidecar when there is one (:mod:`analysis.sidecars`), and

- takes the number of buttons from the sidecars (``--buttons`` must agree; it is used only when no
  sidecar records it), and refuses a sidecar that records walkers of other motion than the set
  analysed (its attributes may differ);
- takes the scale of a file without trials from its sidecar, or else from the other session files
  with the same task label, and refuses the file when neither tells;
- refuses two files of the same observer and session, or of the same observer, scale and viewpoint;
- refuses simulated rows unless asked to include them;
- marks what is kept out of the averages: every trial of an incomplete session (fewer trials than its
  sidecar's ``n_trials_planned``, or, without a sidecar, than walkers in the set) and every trial
  without a response. A torn last line (:class:`analysis.sessionfile.TornLine`) is left out and
  reported. Nothing is dropped silently: the marks are columns of the trial table, and sessions
  without a readable sidecar are listed;
- lists the gaps in the design, per scale, observer and viewpoint (:mod:`analysis.design`).

The oriented score is on 1 … n with HIGH = more of the scale's FIRST pole::

    score = (n + 1) − rating   if left_label is the first pole
    score = rating             otherwise

so that the side on which each label was shown cancels.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from experiment.formats.checksums import walker_set_facts
from experiment.formats.frametiming import (
    SESSION_DROPPED_WARNING,
    TRIAL_DROPPED_WARNING,
    dropped_fractions,
)
from experiment.formats.labels import parse_scale
from experiment.formats.session import SESSION_GLOB
from stimuli.walkerset import WalkerSet, read_walker_set

from .design import check_against_schedule, design_warnings
from .sessionfile import (
    DEFAULT_BUTTONS,
    RatingsError,
    TornLine,
    file_facts,
    iter_sessions,
    read_session,
)
from .sidecars import NO_WINDOW, Sidecar, check_session, check_walker_set, read_sidecar, study_buttons

__all__ = ["DEFAULT_BUTTONS", "RatingData", "RatingsError", "TornLine", "axis_name", "mean_ratings",
           "oriented_score", "read_ratings", "read_session"]

logger = logging.getLogger(__name__)

UNBALANCED = ("not every observer of a scale has a complete session from each of its viewpoints, so "
              "the scale's mean ratings weight the viewpoints unevenly")
"""What the design warnings mean, for the printed summary and the report."""


@functools.lru_cache(maxsize=1024)
def axis_name(scale: str) -> str:
    """The axis of scale ``first:second`` is named by its first pole."""
    return parse_scale(scale).trait


def _axis_names(scale) -> np.ndarray:
    """:func:`axis_name` of each scale in ``scale``, parsed once per distinct scale."""
    codes, distinct = pd.factorize(np.atleast_1d(np.asarray(scale, dtype=object)),
                                   use_na_sentinel=False)
    return np.array([axis_name(str(s)) for s in distinct])[codes]


def oriented_score(rating, left_label, scale, n_buttons: int = DEFAULT_BUTTONS):
    """Score on 1 … n, high = more of the scale's first pole (see the module docstring).

    Parameters
    ----------
    rating : float or array-like
        1 = leftmost button … n_buttons = rightmost; NaN for no response.
    left_label, scale : str or array-like of str
        The pole on the leftmost button, and the scale ``first:second``.
    n_buttons : int

    Returns
    -------
    float or ndarray
    """
    rating = np.asarray(rating, dtype=float)
    first = _axis_names(scale)
    left_is_first = np.asarray(left_label, dtype=str) == (first if np.ndim(scale) else first[0])
    score = np.where(left_is_first, n_buttons + 1 - rating, rating)
    return score if score.ndim else float(score)


# ----------------------------------------------------------------------------------------------
@dataclass
class RatingData:
    """All trials of a study and the sessions they came from.

    Attributes
    ----------
    trials : DataFrame
        One row a trial: the session columns, ``axis`` (the scale's first pole), ``score`` (oriented;
        NaN without a response), ``included`` (used in averages), ``exclusion`` (why not, else "")
        and ``platform`` (the session's: ``lab`` or ``online``).
    sessions : DataFrame
        One row a session file: observer, scale, session, viewpoint_deg, file, n_trials, n_planned,
        n_missing, complete, simulated, sidecar (``ok``, ``missing`` or ``unreadable: …``),
        torn_line (the line left out, or empty), exclusion, and the frame timing of its trials
        (:func:`frame_columns`): n_frames_planned, n_dropped, dropped_fraction,
        worst_trial_dropped_fraction, dropped_frames_warning, and from the sidecar's sittings
        (:func:`sitting_timing`) pacing, longest_frame_s; platform (``lab`` or ``online``, from the
        sidecar).
    n_buttons : int
    n_walkers : int
        Walkers in the set.
    folder : Path
    n_buttons_source : str
        Where ``n_buttons`` came from: ``sidecars``, ``--buttons`` or ``default``.
    warnings : list of str
        Gaps in the design (:func:`analysis.design.design_warnings`).
    frame_warnings : list of str
        Sessions whose frames were dropped above the thresholds (:func:`frame_warnings`).
    """

    trials: pd.DataFrame
    sessions: pd.DataFrame
    n_buttons: int
    n_walkers: int
    folder: Path
    n_buttons_source: str = "default"
    warnings: list[str] = field(default_factory=list)
    frame_warnings: list[str] = field(default_factory=list)

    @property
    def scales(self) -> list[str]:
        return sorted(self.trials["scale"].unique())

    @property
    def n_simulated(self) -> int:
        return int(self.trials["simulated"].sum())

    @property
    def without_sidecar(self) -> pd.DataFrame:
        """Sessions whose sidecar is missing or unreadable."""
        return self.sessions[self.sessions["sidecar"] != "ok"]

    @property
    def torn(self) -> pd.DataFrame:
        """Sessions whose torn last line was left out."""
        return self.sessions[self.sessions["torn_line"].notna()]


@dataclass
class _File:
    """One session file while the study is read."""

    path: Path
    sidecar: Sidecar
    frame: pd.DataFrame
    facts: dict  # observer, session, task, viewpoint_deg, scale (None while unknown)


def _read_file(path: Path, sidecar: Sidecar, frame: pd.DataFrame) -> _File:
    facts = file_facts(path)
    facts["scale"] = None if frame.empty else frame["scale"].iloc[0]
    check_session(sidecar, frame, facts)
    return _File(path, sidecar, frame, facts)


def _resolve_scales(files: list[_File], schedule: list[dict] | None) -> None:
    """Give every file without trials its scale: from its sidecar, else from the other files (or
    the schedule) with the same task label; refuse it when that is not one scale."""
    by_task: dict[str, set[str]] = {}
    for f in files:
        if f.facts["scale"] is not None:
            by_task.setdefault(f.facts["task"], set()).add(f.facts["scale"])
    for f in files:
        if f.facts["scale"] is not None:
            continue
        task = f.facts["task"]
        scale = f.sidecar.schedule_row.get("scale")  # agrees with the task (check_session)
        if scale is None:
            found = set(by_task.get(task, ()))
            if not found and schedule:
                found = {r["scale"] for r in schedule
                         if parse_scale(r["scale"]).task_label == task}
            advice = (f"put its sidecar {f.sidecar.path.name} back next to it, or move the file "
                      "out of the folder")
            if len(found) > 1:
                raise RatingsError(f.path, f"holds no trials and no sidecar gives its scale; the "
                                           f"task label {task!r} is {' and '.join(sorted(found))} "
                                           f"in other session files, so its scale is ambiguous; "
                                           f"{advice}")
            if not found:
                raise RatingsError(f.path, f"holds no trials and no sidecar gives its scale, and no "
                                           f"other session file has the task label {task!r}, so "
                                           f"its scale ('first:second') cannot be known; {advice}")
            scale = found.pop()
        f.facts["scale"] = scale


def _check_duplicates(files: list[_File]) -> None:
    seen: dict[tuple, Path] = {}
    for f in files:
        observer, session = f.facts["observer"], f.facts["session"]
        scale, view = f.facts["scale"], f.facts["viewpoint_deg"]
        for key, what in (((observer, session), f"session {session}"),
                          ((observer, scale, view), f"{scale} from {view}°")):
            if key in seen:
                raise RatingsError(f.path, f"observer {observer!r} has {what} twice: here and in "
                                           f"{seen[key]}; move one of the files out of the folder")
            seen[key] = f.path


def frame_columns(frame: pd.DataFrame) -> dict:
    """The frame timing of a session's trials, from their ``n_frames`` and ``n_dropped``.

    ``n_frames + n_dropped`` of a trial is the display's planned number of frames, so
    ``dropped_fraction`` = Σ n_dropped / Σ (n_frames + n_dropped) over the session and
    ``worst_trial_dropped_fraction`` the largest n_dropped / (n_frames + n_dropped) of a trial (NaN
    for a session without frames).
    """
    return _frame_columns(frame["n_frames"].fillna(0).to_numpy(dtype=float),
                          frame["n_dropped"].fillna(0).to_numpy(dtype=float))


def _frame_columns(shown: np.ndarray, dropped: np.ndarray) -> dict:
    """:func:`frame_columns` of a session's ``n_frames`` and ``n_dropped`` (NaN as 0)."""
    planned = int((shown + dropped).sum())
    fractions = dropped_fractions(shown.astype(int).tolist(), dropped.astype(int).tolist())
    session = dropped.sum() / planned if planned else np.nan
    worst = max(fractions) if planned else np.nan
    return {"n_frames_planned": planned, "n_dropped": int(dropped.sum()),
            "dropped_fraction": session, "worst_trial_dropped_fraction": worst,
            "dropped_frames_warning": bool(planned) and bool(
                session > SESSION_DROPPED_WARNING or worst > TRIAL_DROPPED_WARNING)}


def sitting_timing(summaries) -> dict:
    """What the sidecar's sittings recorded of their frames: ``pacing`` (their pacing modes, e.g.
    'clock' under Xvfb, 'vsync' on a lab monitor; empty when no sitting recorded it, as without a
    window) and ``longest_frame_s`` (the longest interval between two flips of a trial)."""
    return {"pacing": ", ".join(sorted({s.pacing for s in summaries})),
            "longest_frame_s": max((s.longest_frame_s for s in summaries), default=np.nan)}


NO_WINDOW_TIMING = {"n_frames_planned": np.nan, "n_dropped": np.nan, "dropped_fraction": np.nan,
                    "worst_trial_dropped_fraction": np.nan, "dropped_frames_warning": False,
                    "pacing": NO_WINDOW, "longest_frame_s": np.nan}
"""The frame timing of a session run without a window (every sitting's display mode
``no-window``): no frame was shown, so the counts are empty (NaN; its rows' ``n_dropped`` 0 counts
nothing) and the pacing says why."""

DROPPED_FRAMES = (f"more than {SESSION_DROPPED_WARNING:.0%} of a session's frames or "
                  f"{TRIAL_DROPPED_WARNING:.0%} of a trial's were dropped, so the walker's motion "
                  "was not smooth there")
"""What the dropped-frame warnings mean, for the printed summary and the report."""


def frame_warnings(sessions: pd.DataFrame) -> list[str]:
    """One line per session whose frames were dropped above the thresholds: more than
    ``SESSION_DROPPED_WARNING`` of all its frames, or more than ``TRIAL_DROPPED_WARNING`` of a
    trial's (the runner's rule, :mod:`experiment.formats.frametiming`)."""
    return [f"{row.file}: {row.n_dropped} of {row.n_frames_planned} frames dropped "
            f"({row.dropped_fraction:.2%}); worst trial {row.worst_trial_dropped_fraction:.1%}"
            for row in sessions.itertuples(index=False) if row.dropped_frames_warning]


def _trial_counts(frame: pd.DataFrame) -> dict:
    """What a session's trials count: ``n_missing`` (no response), ``simulated`` (any row) and
    ``frames`` (:func:`frame_columns`)."""
    return {"n_missing": int(frame["rating"].isna().sum()) if len(frame) else 0,
            "simulated": bool(len(frame) and frame["simulated"].any()),
            "frames": frame_columns(frame)}


def _session_row(f: _File, folder: Path, n_walkers: int, counts: dict | None = None) -> dict:
    """The sessions-table row of ``f``; ``counts`` its :func:`_trial_counts`, if already known."""
    frame, torn = f.frame, f.frame.attrs.get("torn")
    counts = counts if counts is not None else _trial_counts(frame)
    n_trials = len(frame)
    planned = f.sidecar.n_trials_planned if f.sidecar.n_trials_planned is not None else n_walkers
    complete = 0 < n_trials == planned
    exclusion = "" if complete else f"incomplete session: {n_trials} of {planned} trials"
    if torn is not None and not complete:
        exclusion += f"; line {torn.line} torn (left out)"
    return {"observer": f.facts["observer"], "scale": f.facts["scale"],
            "session": f.facts["session"], "viewpoint_deg": f.facts["viewpoint_deg"],
            "file": str(f.path.relative_to(folder)), "n_trials": n_trials, "n_planned": planned,
            "n_missing": counts["n_missing"], "complete": complete,
            "simulated": counts["simulated"],
            "sidecar": f.sidecar.note, "torn_line": None if torn is None else torn.line,
            "exclusion": exclusion,
            **(NO_WINDOW_TIMING if f.sidecar.windowless else
               {**counts["frames"], **sitting_timing(f.sidecar.frame_timing)}),
            "platform": f.sidecar.platform}


def read_ratings(folder: Path | str, walker_ids: Iterable[str], *,
                 n_buttons: int | None = None, include_simulated: bool = False,
                 walker_set_dir: Path | str | None = None,
                 schedule: list[dict] | None = None,
                 walker_set: WalkerSet | None = None) -> RatingData:
    """Read every session file (``*_beh.csv``) under ``folder``, recursively, and check them.

    Parameters
    ----------
    folder : path-like
    walker_ids : iterable of str
        The walker set's ids.
    n_buttons : int, optional
        Rating buttons (a rating is 1 … n_buttons); must agree with the sidecars, and is used
        when none records it (default :data:`DEFAULT_BUTTONS`).
    include_simulated : bool
        Accept rows marked ``simulated`` (from a simulated observer); refused by default.
    walker_set_dir : path-like, optional
        The walker set's folder: sidecars that record walkers of other motion are refused (read
        from the folder unless ``walker_set`` is given).
    schedule : list of dict, optional
        The planned sessions (:func:`analysis.design.read_schedule_rows`).
    walker_set : WalkerSet, optional
        The walker set read from ``walker_set_dir`` (or its own folder), if it is at hand.

    Returns
    -------
    RatingData

    Raises
    ------
    RatingsError
        On any malformed file (see :func:`read_session`), a sidecar that contradicts its file, the
        other sidecars, ``n_buttons`` or the walker set, a file without trials whose scale cannot be
        known, two files of one observer's session, no session file at all, simulated rows without
        ``include_simulated``, or a file that the schedule does not plan.
    """
    folder = Path(folder)
    ids = list(walker_ids)
    if not folder.is_dir():
        raise RatingsError(folder, "is not a folder of session files")
    paths = sorted(folder.rglob(SESSION_GLOB))
    if not paths:
        raise RatingsError(folder, "holds no session files (*_beh.csv), in any sub-folder")
    sidecars = [read_sidecar(p) for p in paths]
    n_buttons, source = study_buttons(sidecars, n_buttons, DEFAULT_BUTTONS)
    if walker_set_dir is None and walker_set is not None:
        walker_set_dir = walker_set.path
    current = None
    if walker_set_dir is not None:
        walker_set = walker_set if walker_set is not None else read_walker_set(walker_set_dir)
        current = walker_set_facts(walker_set, walker_set_dir)
    files = []
    frames = iter_sessions(paths, ids, n_buttons=n_buttons)  # all checked at once, in order
    for path, sidecar in zip(paths, sidecars):
        check_walker_set(sidecar, current, walker_set_dir)
        files.append(_read_file(path, sidecar, next(frames)))
    _resolve_scales(files, schedule)
    _check_duplicates(files)
    with_trials = [f for f in files if not f.frame.empty]
    if not with_trials:
        raise RatingsError(folder, "the session files hold no trials")
    trials = pd.concat([f.frame for f in with_trials], ignore_index=True)
    trials["platform"] = np.repeat([f.sidecar.platform for f in with_trials],
                                   [len(f.frame) for f in with_trials])

    if not include_simulated and trials["simulated"].any():
        sources = trials.loc[trials["simulated"], "source"].unique()
        first = trials.loc[trials["simulated"]].iloc[0]
        raise RatingsError(first["source"], f"{int(trials['simulated'].sum())} rows in "
                                            f"{len(sources)} file(s) are marked simulated (ratings "
                                            "of a simulated observer); they are refused unless you "
                                            "pass --include-simulated",
                           line=int(first["line"]), column="simulated")

    # What each file's trials count (_trial_counts), from the columns of all trials at once (the
    # files' rows follow each other in order).
    shown = trials["n_frames"].fillna(0).to_numpy(dtype=float)
    dropped = trials["n_dropped"].fillna(0).to_numpy(dtype=float)
    starts = np.cumsum([0] + [len(f.frame) for f in with_trials])
    n_missing = np.add.reduceat(trials["rating"].isna().to_numpy(), starts[:-1])
    simulated = np.logical_or.reduceat(trials["simulated"].to_numpy(dtype=bool), starts[:-1])
    counts = {id(f): {"n_missing": int(n_missing[i]), "simulated": bool(simulated[i]),
                      "frames": _frame_columns(shown[a:b], dropped[a:b])}
              for i, (f, a, b) in enumerate(zip(with_trials, starts[:-1], starts[1:]))}
    sessions = pd.DataFrame([_session_row(f, folder, len(ids), counts.get(id(f))) for f in files])
    sessions["torn_line"] = sessions["torn_line"].astype("Int64")
    if schedule:
        check_against_schedule(sessions, schedule, folder)
    complete = {(o, s) for o, s, c in sessions[["observer", "session", "complete"]].itertuples(
        index=False) if c}
    in_complete = pd.MultiIndex.from_arrays([trials["observer"], trials["session"]]).isin(
        list(complete))
    trials.insert(trials.columns.get_loc("scale") + 1, "axis", _axis_names(trials["scale"]))
    trials.insert(trials.columns.get_loc("rating") + 1, "score",
                  oriented_score(trials["rating"], trials["left_label"], trials["scale"],
                                 n_buttons))
    responded = trials["rating"].notna().to_numpy()
    trials["included"] = in_complete & responded
    reason = np.where(~in_complete, "incomplete session", np.where(~responded, "no response", ""))
    trials["exclusion"] = pd.Series(reason, dtype=str)
    sessions = sessions.sort_values(["scale", "observer", "session"], ignore_index=True)
    warnings = design_warnings(sessions, schedule)
    if warnings:
        logger.info("Unbalanced design (%s): %s", UNBALANCED, "; ".join(warnings))
    for row in sessions[sessions["sidecar"] != "ok"].itertuples():
        logger.info("%s: sidecar %s; analysed from the CSV alone", row.file, row.sidecar)
    logger.info("Read %d trials in %d sessions (%d complete) from %s; %d buttons (%s)", len(trials),
                len(sessions), int(sessions["complete"].sum()), folder, n_buttons, source)
    dropped = frame_warnings(sessions)
    for line in dropped:
        logger.info("Dropped frames: %s", line)
    return RatingData(trials, sessions, n_buttons, len(ids), folder, source, warnings, dropped)


def mean_ratings(data: RatingData, walker_ids: Iterable[str]) -> pd.DataFrame:
    """Per walker and scale: the mean oriented score over observers and viewpoints (the seed's r).

    Only included trials count (complete sessions, with a response).

    Returns
    -------
    DataFrame
        ``scale, axis, walker_id, mean_score, n, sd`` then ``mean_view<deg>`` and ``n_view<deg>`` for
        each viewpoint; every walker of the set appears for every scale (NaN mean and n = 0 when it
        has no included rating).
    """
    ids = list(walker_ids)
    used = data.trials[data.trials["included"]]
    views = sorted(data.trials["viewpoint_deg"].unique())
    parts = []
    for scale in data.scales:
        rows = used[used["scale"] == scale]
        grouped = rows.groupby("walker_id")["score"]
        table = pd.DataFrame({"walker_id": ids})
        table.insert(0, "axis", axis_name(scale))
        table.insert(0, "scale", scale)
        table["mean_score"] = table["walker_id"].map(grouped.mean())
        table["n"] = table["walker_id"].map(grouped.count()).fillna(0).astype(int)
        table["sd"] = table["walker_id"].map(grouped.std(ddof=1))
        for view in views:
            at = rows[rows["viewpoint_deg"] == view].groupby("walker_id")["score"]
            table[f"mean_view{view}"] = table["walker_id"].map(at.mean())
            table[f"n_view{view}"] = table["walker_id"].map(at.count()).fillna(0).astype(int)
        parts.append(table)
    return pd.concat(parts, ignore_index=True)
