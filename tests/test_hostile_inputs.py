"""The hostile pass of issue 16 kept as tests: malformed input to every command.

One table of cases, run against a small but complete study (a walker set, its fit, a schedule,
simulated sessions, an analysis with axes). Each case damages a copy of the study or passes a bad
value, runs one command of the three command lines in-process, and checks what a user would:

- the exit status is not 0;
- stderr has no traceback and names what is wrong: the file (and line) or the flag, as the case
  says;
- no file changed: every file of the study is hashed before and after, and nothing appeared or
  disappeared (no half-written output, no hidden partial folder, no replaced input).

A second, shorter table holds well-formed variants that must be accepted (a UTF-8 byte-order mark,
as Excel writes it; a study whose first session is unfinished; a lab-wide attribute table). Two
imports run concurrently.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from analysis.cli import main as analysis_main
from experiment.cli import main as experiment_main
from stimuli.cli import main as stimuli_main
from stimuli.files import partial_name
from stimuli.testing import example_coefficients, example_walker_set
from stimuli.vector import make_vector, write_walker_vector
from stimuli.walkerset import write_walker_set

CMU = Path(__file__).parent / "data" / "cmu"
MAINS = {"stimuli": stimuli_main, "experiment": experiment_main, "analysis": analysis_main}
SESSION = "data/sub-01/sub-01_ses-1_task-happysad_acq-view30_beh.csv"


# ------------------------------------------------------------------------------------------------
# The study every case starts from


def _run(package: str, *argv: str) -> None:
    assert MAINS[package](list(argv)) == 0, (package, argv)


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """A complete small study, made once through the command lines."""
    root = tmp_path_factory.mktemp("hostile") / "study"
    walkers = example_walker_set(10, seed=3)
    write_walker_set(walkers, root / "set")
    write_walker_set(walkers, root / "gzset", compress=True)
    (root / "settings.toml").write_text('[simulated_observer]\ntrait = "weight_kg"\n')
    cwd = Path.cwd()
    os.chdir(root)
    try:
        _run("stimuli", "fit", "set", "--out", "model", "--components", "4")
        _run("experiment", "schedule", "--observers", "2", "--scales", "happy:sad", "--seed", "1",
             "--out", "schedule.csv")
        for observer in ("01", "02"):
            _run("experiment", "run", "--schedule", "schedule.csv", "--observer", observer,
                 "--walkers", "set", "--data-dir", "data", "--simulate", "--no-window",
                 "--settings", "settings.toml")
        _run("analysis", "run", "--ratings", "data", "--walkers", "set", "--out", "analysis",
             "--include-simulated", "--no-figures", "--permutations", "20", "--components", "4")
    finally:
        os.chdir(cwd)
    write_walker_vector(root / "walker.json", make_vector(example_coefficients(), 1.0))
    (root / "mocap").mkdir()
    shutil.copy(CMU / "02_01.bvh", root / "mocap" / "02_01.bvh")
    (root / "attributes.csv").write_text("walker_id,sex,weight_kg\n02_01,male,70\n")
    return root


@pytest.fixture
def workspace(study, tmp_path, monkeypatch) -> Path:
    """A fresh copy of the study, as the current folder."""
    copy = tmp_path / "study"
    shutil.copytree(study, copy, symlinks=True)
    monkeypatch.chdir(copy)
    return copy


def snapshot(folder: Path) -> dict[str, str]:
    """Every file and folder under ``folder`` (hidden ones too), with a hash of each file."""
    state = {}
    for path in sorted(folder.rglob("*")):
        name = str(path.relative_to(folder))
        state[name] = (hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file()
                       else "folder")
    return state


# ------------------------------------------------------------------------------------------------
# Ways to damage a file


def _lines(path: Path) -> list[str]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="utf-8", newline="") as handle:
        return handle.read().splitlines()


def _write_lines(path: Path, lines: list[str]) -> None:
    text = "\n".join(lines) + "\n"
    if path.suffix == ".gz":
        path.write_bytes(gzip.compress(text.encode("utf-8"), mtime=0))
    else:
        path.write_text(text, encoding="utf-8")


def set_cell(name: str, line: int, column: str, value: str) -> Callable[[Path], None]:
    """Set one cell of a CSV file (line 1 is the header)."""
    def damage(root: Path) -> None:
        path = root / name
        lines = _lines(path)
        header = lines[0].split(",")
        cells = lines[line - 1].split(",")
        cells[header.index(column)] = value
        lines[line - 1] = ",".join(cells)
        _write_lines(path, lines)
    return damage


def keep_lines(name: str, n: int) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        path = root / name
        _write_lines(path, _lines(path)[:n])
    return damage


def truncate(name: str, fraction: float = 0.5) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        data = (root / name).read_bytes()
        (root / name).write_bytes(data[: int(len(data) * fraction)])
    return damage


def overwrite_bytes(name: str, offset: int, data: bytes) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        raw = bytearray((root / name).read_bytes())
        raw[offset : offset + len(data)] = data
        (root / name).write_bytes(bytes(raw))
    return damage


def write_file(name: str, text: str | bytes) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, encoding="utf-8")
    return damage


def edit_json(name: str, edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        document = json.loads((root / name).read_text())
        edit(document)
        (root / name).write_text(json.dumps(document))
    return damage


def times_in_ms(name: str) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        path = root / name
        lines = _lines(path)
        for k in range(1, len(lines)):
            cells = lines[k].split(",")
            cells[0] = f"{1000 * float(cells[0]):.3f}"
            lines[k] = ",".join(cells)
        _write_lines(path, lines)
    return damage


def all_ratings(value: str) -> Callable[[Path], None]:
    """Every rating of every session the same (a scale nobody varied on)."""
    def damage(root: Path) -> None:
        for path in sorted((root / "data").rglob("*.csv")):
            lines = _lines(path)
            header = lines[0].split(",")
            for k in range(1, len(lines)):
                cells = lines[k].split(",")
                cells[header.index("rating")] = value
                lines[k] = ",".join(cells)
            _write_lines(path, lines)
    return damage


def only_incomplete_sessions(root: Path) -> None:
    """The state after a first pilot observer quit early: one session, unfinished."""
    for path in sorted((root / "data").rglob("*_beh.*")):
        if "sub-01_ses-1" not in path.name:
            path.unlink()
    keep_lines(SESSION, 4)(root)


def both(*damages: Callable[[Path], None]) -> Callable[[Path], None]:
    def damage(root: Path) -> None:
        for d in damages:
            d(root)
    return damage


# ------------------------------------------------------------------------------------------------
# The cases


@dataclass
class Case:
    """A command, the damage done first, and what its error message must contain.

    ``says`` are substrings of stderr (``{ws}`` is the study folder); ``owner`` names the issue
    item and the developer whose change makes the case pass, while it is still open.
    """

    id: str
    argv: list[str]
    says: list[str]
    damage: Callable[[Path], None] | None = None
    owner: str = ""
    marks: list = field(default_factory=list)

    def param(self):
        marks = list(self.marks)
        if self.owner:
            marks.append(pytest.mark.xfail(strict=True, reason=f"not yet fixed: {self.owner}"))
        return pytest.param(self, id=self.id, marks=marks)


FIT = ["stimuli", "fit", "set", "--out", "fit-out"]
FIT_GZ = ["stimuli", "fit", "gzset", "--out", "fit-out"]
RENDER = ["stimuli", "render", "--walkers", "set"]
VIEWER = ["stimuli", "viewer", "--walkers", "set", "--out", "viewer.html"]
IMPORT = ["stimuli", "import", "bvh", "mocap/02_01.bvh", "--out", "imported"]
SCHEDULE = ["experiment", "schedule", "--observers", "2", "--scales", "happy:sad"]
RUN = ["experiment", "run", "--schedule", "schedule.csv", "--observer", "03", "--walkers", "set",
       "--data-dir", "data", "--simulate", "--no-window", "--settings", "settings.toml"]
ANALYSE = ["analysis", "run", "--ratings", "data", "--walkers", "set", "--out", "out",
           "--include-simulated", "--no-figures", "--permutations", "5", "--components", "4"]
PREDICT = ["analysis", "predict", "--axes", "analysis/axes.json", "--walkers", "set", "--out",
           "predictions.csv"]
EXPORT_ONLINE = ["experiment", "export-online", "--schedule", "schedule.csv", "--walkers", "set",
                 "--out", "web"]
IMPORT_ONLINE = ["experiment", "import-online", "results.txt", "--schedule", "schedule.csv",
                 "--walkers", "set", "--settings", "settings.toml", "--data-dir", "web-data"]

CASES = [
    # --- damaged walker sets, read by fit (and by every other command through the same reader)
    Case("fit-truncated-gz", FIT_GZ, ["gzset/w003.csv.gz: the compressed file ends early"],
         truncate("gzset/w003.csv.gz")),
    Case("fit-corrupt-gz", FIT_GZ, ["gzset/w009.csv.gz: the compressed file is damaged"],
         overwrite_bytes("gzset/w009.csv.gz", 200, bytes(range(0, 256, 3)) * 4)),
    Case("fit-gz-not-gzip", FIT_GZ, ["gzset/w004.csv.gz: is not a gzip file"],
         write_file("gzset/w004.csv.gz", "time_s,head_x\n0,1\n")),
    Case("fit-not-utf8", FIT, ["set/w009.csv: is not UTF-8 text (byte 0xff"],
         overwrite_bytes("set/w009.csv", 500, b"\xff\xfe\xfa")),
    Case("fit-huge-cell", FIT, ["set/w002.csv, line 7, column 'l_knee_y': 1e300 mm is outside "
                                "the plausible range"],
         set_cell("set/w002.csv", 7, "l_knee_y", "1e300")),
    Case("fit-nan-cell", FIT, ["set/w002.csv, line 5, column 'head_z': 'nan' is not a finite"],
         set_cell("set/w002.csv", 5, "head_z", "nan")),
    Case("fit-text-cell", FIT, ["set/w002.csv, line 5, column 'head_z': 'abc' is not a number"],
         set_cell("set/w002.csv", 5, "head_z", "abc")),
    Case("fit-time-in-ms", FIT, ["set/w005.csv, line 3, column 'time_s'", "milliseconds"],
         times_in_ms("set/w005.csv")),
    Case("fit-two-frames", FIT, ["set/w006.csv, line 2: has 2 frames; at least 8"],
         keep_lines("set/w006.csv", 3)),
    Case("fit-short-row", FIT, ["set/w006.csv, line 4: has"],
         lambda root: _write_lines(root / "set/w006.csv", [
             *_lines(root / "set/w006.csv")[:3], "0.1,2,3", *_lines(root / "set/w006.csv")[4:]])),
    Case("fit-time-not-increasing", FIT, ["set/w001.csv, line 6, column 'time_s'",
                                          "does not increase"],
         set_cell("set/w001.csv", 6, "time_s", "0")),
    Case("fit-walkers-csv-bad-sex", FIT, ["set/walkers.csv, line 3, column 'sex': unknown value "
                                          "'m'"],
         set_cell("set/walkers.csv", 3, "sex", "m")),
    Case("fit-walkers-csv-weight", FIT, ["set/walkers.csv, line 4, column 'weight_kg': 4000 is "
                                         "outside the allowed range"],
         set_cell("set/walkers.csv", 4, "weight_kg", "4000")),
    Case("fit-walkers-csv-empty", FIT, ["set/walkers.csv, line 1: the file is empty"],
         write_file("set/walkers.csv", "")),
    Case("fit-missing-trajectory", FIT, ["set/walkers.csv, line 8, column 'walker_id': walker "
                                         "'w007' has no trajectory file"],
         lambda root: (root / "set/w007.csv").unlink()),
    Case("fit-no-set", ["stimuli", "fit", "nowhere", "--out", "fit-out"], ["nowhere: is not a "
                                                                           "folder"]),
    Case("fit-components-0", [*FIT, "--components", "0"], ["--components"]),
    Case("fit-components-text", [*FIT, "--components", "many"], ["--components"]),
    Case("fit-components-too-many", [*FIT, "--components", "40"], ["--components"]),
    Case("fit-out-is-the-set", ["stimuli", "fit", "set", "--out", "set"], ["--out", "set"]),
    Case("fit-out-is-a-file", ["stimuli", "fit", "set", "--out", "schedule.csv"],
         ["schedule.csv"]),
    Case("fit-overwrite-other-files", ["stimuli", "fit", "set", "--out", "data/sub-01",
                                       "--overwrite"], ["--out", "sub-01"],
         write_file("data/sub-01/linear_walkers.csv", "walker_id\n")),

    # --- render
    Case("render-duration-negative", [*RENDER, "--out", "w.gif", "--duration", "-1"],
         ["--duration must be a positive number of seconds, got -1"]),
    Case("render-duration-huge", [*RENDER, "--out", "w.gif", "--duration", "1e9"],
         ["--duration would make 25,000,000,000 frames of 400×400 pixels, 12,000,000.0 GB; the "
          "frames of a picture are made in memory, at most 2 GB"]),  # was a MemoryError
    Case("render-time-nan", [*RENDER, "--out", "w.png", "--time", "nan"],
         ["--time must be a finite number"]),
    Case("render-fps-zero", [*RENDER, "--out", "w.gif", "--fps", "0"], ["--fps"]),
    Case("render-gif-fps-too-high", [*RENDER, "--out", "w.gif", "--fps", "60"], ["--fps"]),
    Case("render-size-0", [*RENDER, "--out", "w.png", "--size", "0"], ["--size"]),
    Case("render-unknown-walker", [*RENDER, "--walker", "w099", "--out", "w.png"],
         ["--walker: No walker 'w099'"]),
    Case("render-suffix", [*RENDER, "--out", "w.jpg"], ["--out w.jpg: the suffix chooses"]),
    Case("render-out-exists", [*RENDER, "--out", "schedule.csv.png"], ["exists"],
         write_file("schedule.csv.png", "not a picture")),
    Case("render-vector-zero-frequency", ["stimuli", "render", "--vector", "walker.json", "--out",
                                          "w.gif"],
         ["walker.json: the walker's gait frequency", "is 0 Hz"],
         edit_json("walker.json", lambda d: d["vector"].__setitem__(225, 0.0))),
    Case("render-vector-not-json", ["stimuli", "render", "--vector", "schedule.csv", "--out",
                                    "w.png"], ["schedule.csv: cannot be read as a walker-vector"]),
    Case("render-space-not-npz", ["stimuli", "render", "--space", "schedule.csv", "--out",
                                  "w.png"], ["schedule.csv"]),
    Case("render-component-out-of-range", ["stimuli", "render", "--space",
                                           "model/eigenwalkers.npz", "--component", "9", "--out",
                                           "w.png"], ["--component must lie in [1, 4], got 9"]),
    Case("render-unknown-axis", ["stimuli", "render", "--axes", "analysis/axes.json", "--axis",
                                 "gloomy", "--out", "w.png"], ["--axis", "gloomy"]),
    Case("render-into-the-set", [*RENDER, "--out", "set/w001.png"], ["--out", "set"]),

    # --- viewer
    Case("viewer-eigenwalkers-negative", [*VIEWER, "--eigenwalkers", "-1"],
         ["argument --eigenwalkers: expected a whole number ≥ 0, got -1"]),
    Case("viewer-axes-of-another-set", [*VIEWER, "--axes", "analysis/axes.json"],
         ["analysis/axes.json was made from 10 walkers", "give the walker set the axes were "
                                                          "made with"],
         lambda root: (root / "set/walkers.csv").write_text(
             "\n".join(_lines(root / "set/walkers.csv")[:-1]) + "\n")),
    Case("viewer-axes-not-json", [*VIEWER, "--axes", "schedule.csv"], ["schedule.csv"]),
    Case("viewer-over-an-input", ["stimuli", "viewer", "--walkers", "set", "--out",
                                  "set/walkers.csv", "--overwrite"], ["set/walkers.csv"]),

    # --- import
    Case("import-rate-0", [*IMPORT, "--rate", "0"], ["--rate"]),
    Case("import-min-cycles-below-1", [*IMPORT, "--min-cycles", "0.5"], ["--min-cycles"]),
    Case("import-min-cycles-text", [*IMPORT, "--min-cycles", "two"],
         ["argument --min-cycles: invalid float value: 'two'"]),
    Case("import-too-short", [*IMPORT, "--min-cycles", "5"],
         ["mocap/02_01.bvh: only 2.", "at least 5 are needed", "Nothing was written",
          "--skip-bad", "--min-cycles"]),
    Case("import-missing-file", ["stimuli", "import", "bvh", "mocap/*.bvh", "mocap/x.bvh", "--out",
                                 "imported"], ["mocap/*.bvh: file not found (a shell pattern"]),
    Case("import-out-not-empty", ["stimuli", "import", "bvh", "mocap/02_01.bvh", "--out",
                                  "mocap"], ["--out mocap holds the input mocap/02_01.bvh"]),
    Case("import-truncated-bvh", IMPORT, ["mocap/02_01.bvh"], truncate("mocap/02_01.bvh", 0.01)),
    Case("import-bvh-bad-number", IMPORT, ["mocap/02_01.bvh", "line 200"],
         lambda root: _write_lines(root / "mocap/02_01.bvh", [
             *(lines := _lines(root / "mocap/02_01.bvh"))[:199], "x" + lines[199][1:],
             *lines[200:]])),
    Case("import-attributes-bad-sex", [*IMPORT, "--attributes", "attributes.csv"],
         ["attributes.csv, line 2, column 'sex': unknown value 'M'"],
         set_cell("attributes.csv", 2, "sex", "M")),
    Case("import-attributes-duplicate", [*IMPORT, "--attributes", "attributes.csv"],
         ["attributes.csv, line 3, column 'walker_id': duplicate walker id '02_01'"],
         write_file("attributes.csv", "walker_id,sex\n02_01,male\n02_01,female\n")),
    Case("import-asf-for-bvh", [*IMPORT, "--asf", "mocap/35.asf"],
         ["--asf and --source-rate apply to amc files only"]),

    # --- merge and attributes
    Case("merge-duplicate-ids", ["stimuli", "merge", "set", "gzset", "--out", "merged"],
         ["Walker id 'w001' is in both set and gzset"]),
    Case("merge-into-an-input", ["stimuli", "merge", "set", "gzset", "--out", "set"],
         ["--out set is the input set"]),
    Case("attributes-missing-table", ["stimuli", "attributes", "set", "--from", "nowhere.csv"],
         ["nowhere.csv: attributes file not found"]),
    Case("attributes-no-matching-row", ["stimuli", "attributes", "set", "--from",
                                        "attributes.csv"],
         ["attributes.csv: 0 of 1 row matched", "nothing was changed"]),
    Case("attributes-conflict", ["stimuli", "attributes", "set", "--from", "attributes.csv"],
         ["attributes.csv would change 1 value already filled in: w001 sex", "--replace"],
         write_file("attributes.csv", "walker_id,sex\nw001,male\n")),
    Case("make-default-negative-seed", ["stimuli", "make-default", "--out", "pop", "--seed", "-1"],
         ["argument --seed: expected a whole number from 0"]),
    Case("make-default-not-empty", ["stimuli", "make-default", "--out", "set"],
         ["set is not empty"]),

    # --- experiment schedule
    Case("schedule-no-observers", [*SCHEDULE[:3], "0", *SCHEDULE[4:], "--out", "s.csv"],
         ["argument --observers"]),
    Case("schedule-too-many-observers", [*SCHEDULE[:3], "100000000", *SCHEDULE[4:], "--out",
                                          "s.csv"],  # ran for minutes, writing nothing
         ["argument --observers: expected a whole number from 1 to 100000, got 100000000"]),
    Case("schedule-one-pole", [*SCHEDULE[:5], "happy", "--out", "s.csv"], ["happy"]),
    Case("schedule-same-poles", [*SCHEDULE[:5], "happy:happy", "--out", "s.csv"], ["happy"]),
    Case("schedule-exists", [*SCHEDULE, "--out", "schedule.csv"],
         ["schedule.csv already exists; a schedule is never overwritten"]),
    Case("schedule-out-is-a-folder", [*SCHEDULE, "--out", "data"], ["--out data is a folder"]),
    Case("schedule-out-in-missing-folder", [*SCHEDULE, "--out", "no/such/s.csv"],
         ["--out no/such/s.csv: the folder", "does not exist"]),
    Case("schedule-bad-settings", [*SCHEDULE, "--out", "s.csv", "--settings", "settings.toml"],
         ["settings.toml", "colour"],
         write_file("settings.toml", "[screen]\ncolour = 3\n")),

    # --- experiment settings
    Case("settings-exists", ["experiment", "settings", "--out", "settings.toml"],
         ["settings.toml already exists; a settings file is never overwritten"]),
    Case("settings-out-in-missing-folder", ["experiment", "settings", "--out", "no/such/s.toml"],
         ["--out no/such/s.toml: the folder", "does not exist"]),

    # --- experiment export-bids
    Case("bids-no-data-dir", ["experiment", "export-bids", "nowhere", "--out", "bids"],
         ["DATA_DIR nowhere: no such folder"]),
    Case("bids-no-sessions", ["experiment", "export-bids", "set", "--out", "bids"],
         ["DATA_DIR set holds no session files"]),
    Case("bids-out-inside-data", ["experiment", "export-bids", "data", "--out", "data/bids"],
         ["data/bids: the BIDS folder must lie outside DATA_DIR"]),
    Case("bids-out-not-empty", ["experiment", "export-bids", "data", "--out", "analysis"],
         ["--out {ws}/analysis is not empty"]),
    Case("bids-out-inside-the-given-walker-set", ["experiment", "export-bids", "data", "--out",
                                                  "set/bids", "--walkers", "set"],
         ["--out set/bids lies inside the input folder set"]),

    # --- experiment run
    Case("run-unknown-observer", RUN, ["--observer 03", "schedule.csv"]),
    Case("run-truncated-gz-walker", [*RUN[:5], "01", RUN[6], "gzset", *RUN[8:]],
         ["gzset/w008.csv.gz: the compressed file ends early"], truncate("gzset/w008.csv.gz")),
    Case("run-missing-schedule", [*RUN[:3], "nowhere.csv", *RUN[4:]], ["nowhere.csv"]),
    Case("run-schedule-bad-viewpoint", [*RUN[:5], "01", *RUN[6:]],
         ["schedule.csv, line 2, column 'viewpoint_deg'"],
         set_cell("schedule.csv", 2, "viewpoint_deg", "sideways")),
    Case("run-settings-unknown-key", RUN, ["settings.toml", "trail_s"],
         write_file("settings.toml", "[timing]\ntrail_s = 7\n")),
    Case("run-settings-out-of-range", RUN, ["settings.toml", "blank_s"],
         write_file("settings.toml", "[timing]\nblank_s = -3\n")),
    Case("run-session-out-of-range", [*RUN[:5], "01", *RUN[6:], "--session", "9"],
         ["--session 9"]),
    Case("run-data-dir-is-a-file", [*RUN[:9], "schedule.csv", *RUN[10:]],
         ["--data-dir schedule.csv is a file"]),
    Case("run-torn-session", [*RUN[:5], "01", *RUN[6:]],
         [f"{SESSION}, line 11: the last line is incomplete"],
         lambda root: (root / SESSION).write_bytes((root / SESSION).read_bytes()[:-25])),

    # --- analysis run
    Case("analysis-rating-out-of-range", ANALYSE, [f"{SESSION}, line 4, column 'rating'", "7"],
         set_cell(SESSION, 4, "rating", "7")),
    Case("analysis-unknown-walker", ANALYSE, [f"{SESSION}, line 3, column 'walker_id'", "w999"],
         set_cell(SESSION, 3, "walker_id", "w999")),
    Case("analysis-missing-ratings", [*ANALYSE[:3], "nowhere", *ANALYSE[4:]], ["nowhere"]),
    Case("analysis-out-exists", [*ANALYSE[:7], "analysis", *ANALYSE[8:]], ["analysis"]),
    Case("analysis-out-inside-ratings", [*ANALYSE[:7], "data/out", *ANALYSE[8:]], ["data"]),
    Case("analysis-components-0", [*ANALYSE[:-2], "--components", "0"], ["--components"]),
    Case("analysis-permutations-negative", [*ANALYSE[:-4], "--permutations", "-2"],
         ["argument --permutations"]),
    Case("analysis-corrupt-walker-gz", [*ANALYSE[:5], "gzset", *ANALYSE[6:]],
         ["gzset/w010.csv.gz: the compressed file ends early"], truncate("gzset/w010.csv.gz")),
    Case("analysis-schedule-text-seed", [*ANALYSE, "--schedule", "schedule.csv"],
         ["schedule.csv, line 3, column 'seed'"], set_cell("schedule.csv", 3, "seed", "abc")),

    # --- analysis predict
    Case("predict-out-exists", [*PREDICT[:-1], "schedule.csv"], ["schedule.csv"]),
    Case("predict-axes-missing", ["analysis", "predict", "--axes", "nowhere.json", "--walkers",
                                  "set", "--out", "p.csv"], ["nowhere.json"]),
    Case("predict-axes-corrupt", PREDICT, ["analysis/axes.json"],
         truncate("analysis/axes.json", 0.3)),
    Case("predict-flag-p", [*PREDICT, "--flag-p", "2"], ["argument --flag-p"]),
    Case("predict-space-missing", [*PREDICT, "--space", "nowhere.npz"],
         ["--space nowhere.npz: no such file"]),

    # --- the online study
    Case("export-online-out-not-empty", [*EXPORT_ONLINE[:-1], "data"],
         ["--out: data exists and is not an empty folder"]),
    Case("export-online-out-inside-the-walker-set", [*EXPORT_ONLINE[:-1], "set/web"],
         ["--out set/web lies inside the input folder set"]),
    Case("export-online-out-holds-the-schedule", [*EXPORT_ONLINE[:-1], "."],
         ["--out . holds the input schedule.csv"]),
    Case("export-online-schedule-bad-viewpoint", EXPORT_ONLINE,
         ["--schedule schedule.csv", "the viewpoint 45°"],
         set_cell("schedule.csv", 2, "viewpoint_deg", "45")),
    Case("export-online-settings-bad-size", [*EXPORT_ONLINE, "--settings", "settings.toml"],
         ["settings.toml", "'online.size'"], write_file("settings.toml", '[online]\nsize = "x"\n')),
    Case("import-online-missing", [*IMPORT_ONLINE[:2], "nowhere.txt", *IMPORT_ONLINE[3:]],
         ["nowhere.txt: no such file"]),
    Case("import-online-not-json", IMPORT_ONLINE, ["results.txt, line 2: not a JSON record"],
         write_file("results.txt", '{"type": "trial"}\n{"type"\n')),
    Case("import-online-other-study", IMPORT_ONLINE,
         ["results.txt, line 1, column 'study_id'", "--schedule, --walkers and --settings"],
         write_file("results.txt", '{"type": "trial", "study_id": "0"}\n')),
]


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_malformed_input_is_refused_cleanly(workspace, capsys, case):
    if case.damage is not None:
        case.damage(workspace)
    before = snapshot(workspace)
    package, *argv = case.argv
    try:
        status = MAINS[package](argv)
    except SystemExit as stop:  # argparse refusing a value
        status = stop.code
    except BaseException as err:  # what a user would see as a traceback
        pytest.fail(f"{' '.join(case.argv)} raised {type(err).__name__}: {err}")
    out, err = capsys.readouterr()
    assert status not in (0, None), f"exit status {status}; printed:\n{out}{err}"
    assert "Traceback" not in err
    for text in case.says:
        assert text.format(ws=workspace) in err, f"{text!r} not in:\n{err}"
    assert snapshot(workspace) == before, "a file changed, appeared or disappeared"


def test_every_command_has_cases():
    """Every sub-command of the three command lines has a case (an alias counts as its command)."""
    import argparse
    import importlib

    missing = []
    for package in MAINS:
        parser = importlib.import_module(f"{package}.cli").build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        covered = {id(sub.choices[c.argv[1]]) for c in CASES if c.argv[0] == package}
        missing += [f"{package} {name}" for name, command in sub.choices.items()
                    if id(command) not in covered]
    assert missing == []


# ------------------------------------------------------------------------------------------------
# Well-formed variants that must be accepted

BOM = "\ufeff"


def with_bom(name: str) -> Callable[[Path], None]:
    def change(root: Path) -> None:
        path = root / name
        path.write_text(BOM + path.read_text(encoding="utf-8"), encoding="utf-8")
    return change


ACCEPTED = [
    Case("bom-walkers-csv", ["stimuli", "fit", "set", "--out", "fit-out"], [],
         with_bom("set/walkers.csv")),
    Case("bom-settings", [*SCHEDULE, "--out", "s.csv", "--settings", "settings.toml"], [],
         with_bom("settings.toml")),
    Case("bom-schedule", [*ANALYSE, "--schedule", "schedule.csv"], [], with_bom("schedule.csv")),
    Case("bom-session", ANALYSE, [], with_bom(SESSION)),
    Case("analysis-constant-ratings", ANALYSE,  # 16.4: the rest is fitted and written
         ["no viewpoint model of happy:sad: "], all_ratings("3")),
    Case("analysis-no-complete-session-yet", ANALYSE,
         ["no axis happy: no session of happy:sad is complete yet"], only_incomplete_sessions),
    # A run killed while it created a session file leaves its temporary file; the analysis and
    # the export refused the whole study over it ('the file name does not follow …').
    Case("analysis-temporary-of-a-killed-run", ANALYSE, [],
         write_file(str(partial_name(Path(SESSION))), "observer,scale\n")),
    Case("bids-temporary-of-a-killed-run", ["experiment", "export-bids", "data", "--out", "bids"],
         [], write_file(str(partial_name(Path(SESSION))), "observer,scale\n")),
    Case("lab-attributes-cover-more-walkers", [*IMPORT, "--attributes", "attributes.csv"],
         ["attributes.csv: 1 of 2 rows matched walkers of the set (1 for other walkers: "
          "99_01)"],
         write_file("attributes.csv", "walker_id,sex\n02_01,male\n99_01,female\n")),
]


@pytest.mark.parametrize("case", [c.param() for c in ACCEPTED])
def test_well_formed_variants_are_accepted(workspace, capsys, case):
    case.damage(workspace)
    package, *argv = case.argv
    status = MAINS[package](argv)
    out, err = capsys.readouterr()
    assert status == 0, err
    for text in case.says:
        assert text in out, f"{text!r} not in:\n{out}"


# ------------------------------------------------------------------------------------------------
# Two commands at once


def _start(root: Path, *argv: str) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", *argv], cwd=root, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_two_imports_into_one_folder(workspace):
    """Two imports into one new folder at once: one writes the set, the other is refused (by the
    check at its start, or when its finished set cannot be renamed onto the first one's) and
    leaves nothing behind. (Two sittings of one observer: tests/test_experiment_sitting.py.)"""
    runs = [_start(workspace, "stimuli", "import", "bvh", "mocap/02_01.bvh", "--out", "imported")
            for _ in range(2)]
    results = [(run.wait(timeout=120), run.stderr.read()) for run in runs]
    assert sorted(status for status, _ in results) == [0, 1]
    for status, err in results:
        assert "Traceback" not in err
        if status:
            assert "imported is not empty" in err
    assert sorted(p.name for p in (workspace / "imported").iterdir()) == ["02_01.csv",
                                                                         "walkers.csv"]
    assert not list(workspace.glob(".imported.partial-*"))
