"""``eigenwalkers export-bids``: a study's session files as a BIDS dataset that the BIDS validator
(npm bids-validator 1.15.0, installed by ``make test``) passes with 0 errors; the session files
are not touched; every refusal names what is wrong."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from eigenwalkers.cli import main
from experiment.bids import MISSING, export_bids
from experiment.formats import COLUMN_DESCRIPTIONS
from stimuli.testing import example_walker_set
from stimuli.walkerset import write_walker_set

ROOT = Path(__file__).resolve().parents[1]
VALIDATOR = Path(os.environ.get("EIGENWALKERS_BIDS_VALIDATOR")
                 or ROOT / ".bids-validator" / "package" / "bin" / "bids-validator")
SETTINGS = """\
[timing]
stimulus_s = 1.0
response_timeout_s = 1.5

[simulated_observer]
trait = "weight_kg"
"""
"""A 1.5 s timeout against the simulated observer's reaction times: some trials have no rating."""


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """Three observers run through the commands; one session's last line is torn, one session
    has lost its sidecar."""
    root = tmp_path_factory.mktemp("bids-study")
    write_walker_set(example_walker_set(10, seed=2), root / "walkers")
    (root / "lab.toml").write_text(SETTINGS, encoding="utf-8")
    assert main(["schedule", "--observers", "3", "--scales", "happy:sad,nervous:relaxed",
                 "--seed", "4", "--out", str(root / "schedule.csv")]) == 0
    for observer in ("01", "02", "03"):
        assert main(["run", "--schedule", str(root / "schedule.csv"), "--observer", observer,
                     "--walkers", str(root / "walkers"), "--data-dir", str(root / "data"),
                     "--settings", str(root / "lab.toml"), "--simulate", "--no-window"]) == 0
    (torn, *_) = sorted((root / "data" / "sub-03").glob("*_beh.csv"))
    with open(torn, "a", encoding="utf-8") as handle:
        handle.write("03,happy:sad,1,")  # a crash while a row was written
    (lost, *_) = sorted((root / "data" / "sub-02").glob("*_beh.json"))
    lost.unlink()
    return root


def _digests(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def exported(study, tmp_path_factory) -> tuple[Path, list, dict[str, str]]:
    before = _digests(study / "data")
    out = tmp_path_factory.mktemp("bids") / "dataset"
    sessions = export_bids(study / "data", out, authors=["A. Lab", "B. Lab"])
    return out, sessions, before


def test_the_session_files_are_not_touched(study, exported):
    _, _, before = exported
    assert _digests(study / "data") == before


def test_every_session_becomes_a_beh_tsv_with_n_a_for_empty_cells(study, exported):
    out, sessions, _ = exported
    assert len(sessions) == 9
    empty_ratings = 0
    for session in sessions:
        with open(session.source, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
        if session.torn_line is not None:
            assert session.torn_line == len(rows) and rows[-1] == ["03", "happy:sad", "1", ""]
            rows = rows[:-1]
        expected = "\n".join("\t".join(c if c else MISSING for c in row) for row in rows) + "\n"
        assert session.target.read_text(encoding="utf-8") == expected
        assert session.target.relative_to(out).parts[:3] == (
            f"sub-{session.observer}", f"ses-{rows[1][2]}", "beh")
        assert session.n_trials == len(rows) - 1
        empty_ratings += sum(row[rows[0].index("rating")] == "" for row in rows[1:])
    assert empty_ratings > 0  # the timeout left some trials without a rating: they read n/a
    table = pd.read_csv(sessions[0].target, sep="\t", na_values=MISSING, keep_default_na=False,
                        dtype={"walker_id": str, "observer": str})
    assert table["observer"].unique().tolist() == ["01"]
    assert [s.torn_line is not None for s in sessions].count(True) == 1
    assert [s.has_sidecar for s in sessions].count(False) == 1


def test_sidecars_describe_each_column_by_name(exported):
    _, sessions, _ = exported
    for session in sessions:
        sidecar = json.loads(session.target.with_suffix(".json").read_text(encoding="utf-8"))
        header = session.target.read_text(encoding="utf-8").splitlines()[0].split("\t")
        assert set(header) <= set(sidecar)
        assert all("Description" in sidecar[column] for column in header)
        assert sidecar["rating"] == COLUMN_DESCRIPTIONS["rating"]
        assert sidecar["TaskName"] == session.target.name.split("_task-")[1].split("_")[0]
        assert sidecar["eigenwalkers"]["exported_from"] == session.source.name
        assert "columns" not in sidecar and "columns" not in sidecar["eigenwalkers"]
        if session.has_sidecar:
            assert sidecar["eigenwalkers"]["schedule_row"]["observer"] == session.observer
            assert "TaskDescription" in sidecar


def test_participants_and_the_dataset_description(exported):
    out, _, _ = exported
    participants = pd.read_csv(out / "participants.tsv", sep="\t", dtype=str)
    assert participants.to_dict("list") == {
        "participant_id": ["sub-01", "sub-02", "sub-03"],
        "scale": ["happy:sad", "nervous:relaxed", "happy:sad"],
        "n_sessions": ["3", "3", "3"], "simulated": ["true", "true", "true"],
        "platform": ["lab", "lab", "lab"]}
    assert set(json.loads((out / "participants.json").read_text())) == set(participants)
    description = json.loads((out / "dataset_description.json").read_text())
    assert description["BIDSVersion"] == "1.9.0" and description["DatasetType"] == "raw"
    assert description["Authors"] == ["A. Lab", "B. Lab"]
    assert description["GeneratedBy"][0]["Name"] == "eigenwalkers"
    assert "primary record" in (out / "README").read_text()


def test_the_sidecars_name_the_set_not_the_machine(study, exported):
    """The raw sidecars record the walker set's absolute folder; the export names where the
    dataset holds it, and a settings file by its name (the session sidecars are not changed)."""
    out, sessions, _ = exported
    machine = str(study)
    for session in sessions:
        text = session.target.with_suffix(".json").read_text(encoding="utf-8")
        assert machine not in text
        if session.has_sidecar:
            provenance = json.loads(text)["eigenwalkers"]
            assert provenance["walker_set"]["path"] == "stimuli/walkers"
            assert {s["walker_set"]["path"] for s in provenance["sittings"]} == {"stimuli/walkers"}
            assert provenance["settings_file"] == "lab.toml"
            assert machine in session.source.with_suffix(".json").read_text()  # as recorded


def test_the_walker_set_goes_to_stimuli_so_walker_ids_resolve(study, exported):
    out, sessions, _ = exported
    stimuli = out / "stimuli" / "walkers"
    assert (stimuli / "walkers.csv").read_bytes() == (study / "walkers" / "walkers.csv").read_bytes()
    assert _digests(stimuli) == _digests(study / "walkers")
    for session in sessions:
        table = pd.read_csv(session.target, sep="\t", na_values=MISSING, keep_default_na=False,
                            dtype={"walker_id": str})
        assert all((stimuli / f"{w}.csv").is_file() for w in table["walker_id"])
        sidecar = json.loads(session.target.with_suffix(".json").read_text(encoding="utf-8"))
        assert "stimuli/walkers/walkers.csv" in sidecar["walker_id"]["Description"]
    assert "stimuli/walkers/ holds the walkers shown" in (out / "README").read_text()


def test_the_walker_set_must_be_the_one_the_sessions_showed(study, tmp_path, capsys):
    other = tmp_path / "other"
    write_walker_set(example_walker_set(10, seed=3), other)
    assert main(["export-bids", str(study / "data"), "--out", str(tmp_path / "b1"), "--walkers",
                 str(other)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: --walkers {other}: its trajectories (SHA-256 ") and \
        "are not those the sessions showed" in err and "give the walker set the study ran with" in err
    assert not (tmp_path / "b1").exists()
    # the sidecars' set moved away: no stimuli/ unless --walkers gives it
    moved = tmp_path / "study"
    shutil.copytree(study / "data", moved / "data")
    shutil.copytree(study / "walkers", moved / "walkers-copy")
    for path in (moved / "data").rglob("*_beh.json"):  # as if recorded on another machine
        document = json.loads(path.read_text())
        document["walker_set"]["path"] = str(tmp_path / "gone")
        path.write_text(json.dumps(document))
    assert main(["export-bids", str(moved / "data"), "--out", str(tmp_path / "b2")]) == 0
    assert "no stimuli/walkers folder: the sidecars' walker set is not there" in \
        capsys.readouterr().out
    assert not (tmp_path / "b2" / "stimuli").exists()
    assert main(["export-bids", str(moved / "data"), "--out", str(tmp_path / "b3"), "--walkers",
                 str(moved / "walkers-copy")]) == 0
    assert "b3/stimuli/walkers: the walker set " in capsys.readouterr().out
    assert (tmp_path / "b3" / "stimuli" / "walkers" / "walkers.csv").is_file()


def test_an_online_session_is_on_the_online_platform(study, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(study / "data" / "sub-01", data / "sub-01")
    (first, *_) = sorted((data / "sub-01").glob("*_beh.json"))
    first.write_text(json.dumps({**json.loads(first.read_text()), "platform": "online"}))
    export_bids(data, tmp_path / "bids")
    participants = pd.read_csv(tmp_path / "bids" / "participants.tsv", sep="\t", dtype=str)
    assert participants["platform"].tolist() == ["lab,online"]


def test_the_bids_validator_finds_no_error(exported):
    if not VALIDATOR.is_file():
        if os.environ.get("EIGENWALKERS_BIDS_VALIDATOR"):
            pytest.fail(f"EIGENWALKERS_BIDS_VALIDATOR={VALIDATOR} does not exist")
        pytest.skip("no BIDS validator: make test installs it (npm pack bids-validator@1.15.0)")
    if shutil.which("node") is None:
        pytest.fail("the BIDS validator needs node, which is missing")
    out, _, _ = exported
    result = subprocess.run(["node", str(VALIDATOR), "--json", str(out)], capture_output=True,
                            text=True, timeout=300)
    report = json.loads(result.stdout)
    errors = [(e["key"], e["reason"]) for e in report["issues"]["errors"]]
    assert errors == []
    warnings = {w["key"] for w in report["issues"]["warnings"]}
    # sessions differ between observers by design (scale, viewpoint order), and the validator
    # counts a file of stimuli/ as used only when an events.tsv's stim_file names it (a
    # behavioural dataset has no events.tsv): nothing else warns
    assert warnings <= {"INCONSISTENT_SUBJECTS", "UNUSED_STIMULUS"}, warnings


def test_the_command_prints_what_it_did(study, tmp_path, capsys):
    assert main(["export-bids", str(study / "data"), "--out", str(tmp_path / "bids")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote {tmp_path / 'bids'}: 9 session(s) of 3 observer(s), ")
    assert "torn line: " in out and ", left out" in out and "no sidecar: " in out
    assert f"{tmp_path / 'bids' / 'stimuli' / 'walkers'}: the walker set {study / 'walkers'} " \
           "(10 walkers: walkers.csv and the trajectories)" in out
    assert "stay the primary record; nothing there changed" in out


def test_refusals_name_the_problem(study, tmp_path, capsys):
    data = study / "data"
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    bad = tmp_path / "bad"
    shutil.copytree(data / "sub-01", bad / "sub-01")
    (first, *_) = sorted((bad / "sub-01").glob("*_beh.csv"))
    first.write_text("observer,rating\n01,3\n", encoding="utf-8")
    misnamed = tmp_path / "misnamed"
    misnamed.mkdir()
    (misnamed / "notes_beh.csv").write_text("a\n", encoding="utf-8")
    cases = [
        ([str(tmp_path / "nowhere"), "--out", str(tmp_path / "o1")],
         f"DATA_DIR {tmp_path / 'nowhere'}: no such folder; give the study's data folder"),
        ([str(tmp_path / "full"), "--out", str(tmp_path / "o2")],
         "holds no session files (sub-<observer>_ses-<n>_task-<poles>_acq-view<deg>_beh.csv)"),
        ([str(data), "--out", str(tmp_path / "full")], "is not empty; the BIDS dataset is "
                                                        "written into a new or empty folder"),
        ([str(data), "--out", str(data / "bids")], "the BIDS folder must lie outside DATA_DIR"),
        ([str(data), "--out", str(study / "walkers" / "bids")],  # the set the sidecars record
         f"--out {study / 'walkers' / 'bids'} lies inside the input folder {study / 'walkers'}"),
        ([str(bad), "--out", str(tmp_path / "o3")],
         f"{first}, line 1: the header is not a session file's (it must start with observer, "
         "scale, session, …)"),
        ([str(misnamed), "--out", str(tmp_path / "o4")],
         "notes_beh.csv: the name is not a session file's"),
    ]
    for argv, message in cases:
        assert main(["export-bids", *argv]) == 1, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err, (argv, err)
        assert "Traceback" not in err
    assert not any(p.name.startswith(".partial") for p in tmp_path.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "full", "misnamed"]


def test_the_dataset_appears_whole_or_not_at_all(study, tmp_path, monkeypatch):
    from experiment import bids

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bids, "_write_top_level", fail)
    with pytest.raises(OSError, match="No space left on device"):
        export_bids(study / "data", tmp_path / "dataset")
    assert list(tmp_path.iterdir()) == []
