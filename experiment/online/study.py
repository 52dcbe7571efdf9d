"""The study an online export carries: the lab's plan, walkers and settings as one JSON document.

Everything the browser shows follows from the same inputs as ``python -m experiment run``:

- the schedule rows (observer, scale, label sides, session, viewpoint, seed);
- each session's plan, from :func:`experiment.plan.plan_session` (the same seed gives the same
  trial order and start phases as in the lab);
- every walker linearised once (:func:`stimuli.linear.fit_walker`, as the lab window does), as
  its 226-number walker vector; the page draws it with the shared walker module;
- the settings (procedure, stimulus, buttons, colours and the ``[online]`` section);
- optionally, Prolific participants mapped to observers (:mod:`.participants`) and the completion
  link the end screen offers, for a static host;
- for pilots with ``?simulate=1``, the simulated observer's clicks of every trial
  (:class:`experiment.observer.SimulatedObserver`, the lab's), when the walker set has the trait
  it needs.

``study_id`` is a SHA-256 over the schedule, the settings, the walkers' motion (their ids and
trajectories, ``trajectories_sha256``) and the software version. The version is in it because
the import checks the results against the plans and settings as this install makes them, and
another version may plan, fill in the settings or draw otherwise; results of a study exported with
another version are refused naming both versions. It leaves out the vectors, whose last digits can
differ between machines' linear algebra, and the attribute table ``walkers.csv``, so that
attributes added after the study keep its results importable. ``import-online`` recomputes it from
the same ``--schedule``, ``--walkers`` and ``--settings`` and refuses results of another study.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path

from stimuli import __version__
from stimuli.checks import ParameterError
from stimuli.linear import fit_walker
from stimuli.skeleton import JOINTS
from stimuli.vector import OMEGA_SCALE
from stimuli.viewer import set_name
from stimuli.walkerset import WalkerSet

from ..formats.checksums import walker_set_facts
from ..formats.schedule import ScheduleRow
from ..observer import SimulatedObserver, TraitError, read_traits
from ..plan import plan_session
from ..runner import check_viewpoints
from ..settings import Settings
from ..stimulus import walker_height_mm
from .participants import participant_table
from .records import RECORD_FIELDS

logger = logging.getLogger(__name__)

STUDY_FORMAT = "eigenwalkers-online-study"
STUDY_VERSION = 1


def walker_set_checksums(walker_set: WalkerSet, set_dir: Path | str) -> dict:
    """The walker set's name and checksums (the lab sidecar's, without the machine's path)."""
    facts = walker_set_facts(walker_set, set_dir).to_dict()
    return {"name": set_name(set_dir), **{k: v for k, v in facts.items() if k != "path"}}


def compute_study_id(schedule: Sequence[ScheduleRow], settings: Settings, walker_set: dict,
                     software_version: str | None = None) -> str:
    """The study's fingerprint (see the module docstring), 16 hex digits.

    Parameters
    ----------
    schedule : sequence of ScheduleRow
    settings : Settings
    walker_set : dict
        :func:`walker_set_checksums`.
    software_version : str, optional
        The eigenwalkers version the study is exported with; this install's by default (the
        import gives a record's, to tell whether only the version differs).
    """
    basis = {"schedule": [r.to_dict() for r in schedule], "settings": settings.as_dict(),
             "walkers": [walker_set["n_walkers"], walker_set["trajectories_sha256"]],
             "software_version": __version__ if software_version is None else software_version}
    text = json.dumps(basis, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _simulated_clicks(rows: Sequence[ScheduleRow], plans, walker_set: WalkerSet,
                      set_dir: Path | str, settings: Settings) -> list | None:
    """Per row, per trial, the simulated observer's clicks as [time after onset (s), button]."""
    out = []
    traits_by_scale: dict[str, dict] = {}
    for row, plan in zip(rows, plans):
        scale = str(row.scale)
        if scale not in traits_by_scale:
            try:
                traits_by_scale[scale] = read_traits(set_dir, walker_set.attributes,
                                                     settings.simulated_observer.trait, row.scale)
            except TraitError as err:
                logger.warning("No simulated observer in this export (?simulate=1 then clicks "
                               "the buttons in turn): %s", err)
                return None
        observer = SimulatedObserver(row.observer, traits_by_scale[scale],
                                     settings.simulated_observer, settings.buttons.n_buttons,
                                     settings.timing.stimulus_s)
        out.append([[[round(c.time_s, 6), c.button] for c in
                     observer.clicks(t.walker_id, plan.first_on_left, row.seed, t.trial)]
                    for t in plan.trials])
    return out


def check_completion_url(url: str | None) -> None:
    """Refuse a completion link that is not an ``https://`` address (``None`` is no link).

    Raises
    ------
    stimuli.checks.ParameterError
    """
    if url is not None and not re.fullmatch(r"https://[^\s\"'<>]+", url):
        raise ParameterError("completion_url", "{The} must be an https:// address (such as "
                             f"Prolific's completion link), but got {url!r}.")


def build_study(schedule: Sequence[ScheduleRow], walker_set: WalkerSet, set_dir: Path | str,
                settings: Settings, participants: dict[str, str] | None = None,
                completion_url: str | None = None) -> dict:
    """The study document the page runs (see the module docstring).

    Parameters
    ----------
    schedule : sequence of ScheduleRow
        The whole schedule (:func:`experiment.formats.schedule.read_schedule`).
    walker_set : WalkerSet
    set_dir : path-like
        The walker set's folder (checksums, ``latent_traits.csv`` for the simulated observer).
    settings : Settings
    participants : dict of str to str, optional
        Prolific ID to observer id, for a static host
        (:func:`experiment.online.participants.read_participant_map`); the page carries only
        their digests. It does not change ``study_id``.
    completion_url : str, optional
        Where the end screen sends the participant after the download, off JATOS (Prolific's
        ``https://app.prolific.com/submissions/complete?cc=CODE``); ``https://`` only. It does not
        change ``study_id``.

    Returns
    -------
    dict, ready for JSON.

    Raises
    ------
    experiment.runner.RunError
        If the schedule gives a viewpoint that the settings do not have.
    stimuli.checks.ParameterError
        If ``completion_url`` is not an ``https://`` address.
    """
    check_completion_url(completion_url)
    check_viewpoints(schedule, settings)
    rows = sorted(schedule, key=lambda r: (r.observer, r.session))
    plans = [plan_session(r, walker_set.ids) for r in rows]
    vectors = {w.walker_id: fit_walker(w).vector for w in walker_set}
    heights = [walker_height_mm(v) for v in vectors.values()]
    reference = None if settings.stimulus.scale_each_walker else sum(heights) / len(heights)
    checksums = walker_set_checksums(walker_set, set_dir)
    clicks = _simulated_clicks(rows, plans, walker_set, set_dir, settings)
    study_id = compute_study_id(schedule, settings, checksums)
    sessions = []
    for k, (row, plan) in enumerate(zip(rows, plans)):
        sessions.append({**row.to_dict(), "first_on_left": plan.first_on_left,
                         "trials": [[t.walker_id, t.start_phase_rad] for t in plan.trials],
                         "simulated_clicks": None if clicks is None else clicks[k]})
    return {
        "format": STUDY_FORMAT,
        "version": STUDY_VERSION,
        "study_id": study_id,
        "software_version": __version__,
        "walker_set": checksums,
        "joints": list(JOINTS),
        "omega_scale": OMEGA_SCALE,
        "reference_height_mm": reference,
        "settings": settings.as_dict(),
        "observers": list(dict.fromkeys(r.observer for r in rows)),
        "sessions": sessions,
        "walkers": {walker_id: [float(x) for x in v] for walker_id, v in vectors.items()},
        "record_fields": list(RECORD_FIELDS),
        "participants": None if participants is None else participant_table(study_id, participants),
        "completion_url": completion_url,
    }
