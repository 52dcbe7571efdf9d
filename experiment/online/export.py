"""Writing the online study: one static folder that needs no network and no server.

Layout of the folder (``python -m experiment export-online``)::

    index.html                       the page (open it, or put the folder on a web host or JATOS)
    study.js                         sessions, observers, storage, the timeline
    plugin-eigenwalker-rating.js     the jsPsych plugin of one trial (and the message screens)
    walker.js                        posture and projection, shared with the viewer (stimuli)
    study-data.js                    the study document (experiment.online.study), as a script
    style.css
    jspsych/                         jsPsych 8.3.0 and the virtual-chinrest plugin 3.1.0, MIT
    README.txt                       how to run it and how to get the results back

The study document is a script (``window.EIGENWALKERS_STUDY = …``), not a JSON file, because a page
opened from a file URL may not fetch files. The folder is written into a temporary sibling and
renamed into place, so it appears complete or not at all; an existing, non-empty folder is refused.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

from stimuli.outputs import write_folder
from stimuli.viewer import WALKER_JS, script_json

from ..schedule import id_list

logger = logging.getLogger(__name__)

HERE = Path(__file__).parent
STATIC = HERE / "static"
VENDOR = HERE / "vendor"
STATIC_FILES = ("index.html", "study.js", "plugin-eigenwalker-rating.js", "style.css")
VENDOR_FILES = ("jspsych.browser.min.js", "plugin-virtual-chinrest.browser.min.js",
                "LICENSE-jspsych.txt")

README = """\
eigenwalkers online study {study_id}: {n_observers} observer(s), {n_sessions} session(s), walker set
'{set_name}' ({n_walkers} walkers). Written by eigenwalkers {version}.

Run it
- From this folder: open index.html?observer={first} in a browser (Chrome, Firefox, Edge, Safari). The
  answers stay in that browser; at the end (and after a reload) the page offers them as a CSV file.
- On any static web host: upload the whole folder; give each observer the link
  .../index.html?observer=ID (the ids of the schedule: {observers}).
- On JATOS: make a new study, add one component whose HTML file is index.html, and copy this
  folder's files into the study's assets folder (or zip the folder and import it as the study's
  assets), and tick the component's "Allow reload" so that a reload resumes. Each trial is sent to
  JATOS as it ends. Links with ?observer=ID take that schedule row;
  a link without one (e.g. a Prolific link with PROLIFIC_PID) takes the next free row, handed out
  once per participant through the batch session (use one batch per study). Set the study's end
  redirect to Prolific's completion URL if you recruit there.
- With Prolific on a static host (no JATOS): export with --participants LIST.csv (PROLIFIC_PID,
  observer) and give Prolific the link .../index.html?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}; each
  listed participant gets their row, anyone else is told they are not on the list. The page
  holds only digests of the IDs. {participants} The answers stay in the participant's browser:
  the end screen asks them to download the file and send it to you, then (with
  --completion-url) links back to Prolific.
- ?simulate=1 lets a simulated observer answer (pilot runs; its rows are marked simulated).

Get the results back
  eigenwalkers import-online RESULTS... --schedule SCHEDULE --walkers SET_DIR \\
      [--settings TOML] --data-dir DATA_DIR
RESULTS are JATOS result files (exported data, or the results archive) or the CSV files the page
offered for download; --schedule, --walkers and --settings must be those of the export.
Import again into the same DATA_DIR as results pile up: sessions imported before are skipped,
those with more trials now are continued, and one that differs from its file is refused.
"""


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out} exists and is not an empty folder; the online study is "
                              "written into a new or empty folder (choose another --out).")
    if not out.absolute().parent.is_dir():
        raise FileNotFoundError(f"{out}: the folder {out.absolute().parent} does not exist; make "
                                "it first.")


def export_study(out: Path | str, study: dict) -> Path:
    """Write the static folder of ``study`` (:func:`experiment.online.study.build_study`).

    Raises
    ------
    FileExistsError
        If ``out`` exists and is not an empty folder.
    FileNotFoundError
        If the folder that should hold ``out`` does not exist.
    """
    out = Path(out)
    _check_out(out)

    def write(staging: Path) -> None:
        for name in STATIC_FILES:
            shutil.copyfile(STATIC / name, staging / name)
        shutil.copyfile(WALKER_JS, staging / "walker.js")
        (staging / "jspsych").mkdir()
        for name in VENDOR_FILES:
            shutil.copyfile(VENDOR / name, staging / "jspsych" / name)
        (staging / "study-data.js").write_text(
            f"window.EIGENWALKERS_STUDY = {script_json(study)};\n", encoding="utf-8")
        sessions = study["sessions"]
        (staging / "README.txt").write_text(README.format(
            study_id=study["study_id"], n_observers=len(study["observers"]),
            n_sessions=len(sessions), set_name=study["walker_set"]["name"],
            n_walkers=study["walker_set"]["n_walkers"], version=study["software_version"],
            first=study["observers"][0], observers=id_list(study["observers"]),
            participants=("This export has no list." if study.get("participants") is None else
                          f"This export lists {len(study['participants']['observers'])} "
                          "participant(s).")), encoding="utf-8")

    write_folder(out, write, what="the online study")  # whole or not at all (stimuli.outputs)
    logger.info("Wrote the online study %s into %s", study["study_id"], out)
    return out
