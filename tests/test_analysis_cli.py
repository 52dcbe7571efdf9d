"""``python -m analysis run`` end to end: planted axes are recovered, outputs are complete and readable
by ``stimuli``, and bad input leaves the output folder untouched."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from analysis.cli import main
from analysis.testing import simulate_study, write_session
from experiment.formats import REQUIRED_COLUMNS as SESSION_COLUMNS
from stimuli.axes import read_axes, synthesize
from stimuli.cli import main as stimuli_main
from stimuli.linear import fit_walkers
from stimuli.skeleton import JOINT_INDEX
from stimuli.space import EigenwalkerSpace
from stimuli.testing import make_recording, random_coefficients
from stimuli.walkerset import WalkerSet, read_walker_set, write_walker_set


def sex_walker_set(n: int = 80, seed: int = 0, strength: float = 1.0) -> WalkerSet:
    """Random walkers with a planted sex difference: men have wider shoulders, narrower hips,
    elbows further out, more lateral sway and a slightly lower gait frequency."""
    rng = np.random.default_rng(seed)
    j, x = JOINT_INDEX, 0
    delta = np.zeros((5, 15, 3))
    for joint, shift in (("r_shoulder", 10), ("l_shoulder", -10), ("r_hip", -5), ("l_hip", 5),
                         ("r_elbow", 14), ("l_elbow", -14)):
        delta[0, j[joint], x] = shift
    delta[1, :, x] = 6.0
    walkers, rows = [], []
    for i in range(n):
        sign = 1.0 if i % 2 else -1.0
        walker_id = f"w{i + 1:03d}"
        frequency = rng.uniform(0.85, 1.05) - 0.02 * sign
        walkers.append(make_recording(random_coefficients(rng) + sign * strength * delta,
                                      frequency, 4,
                                      start_phase=rng.uniform(0, 2 * math.pi), noise_mm=1.0,
                                      rng=rng, walker_id=walker_id))
        weight = round(70 + 8 * sign + rng.normal(0, 6), 1)
        rows.append({"walker_id": walker_id, "sex": "male" if sign > 0 else "female",
                     "age_years": float(rng.integers(18, 60)),
                     "weight_kg": np.nan if i in (5, 6, 7) else weight,
                     "height_cm": 170.0, "source": "test"})
    return WalkerSet(pd.DataFrame(rows), walkers)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """An 80-walker set with a planted sex difference, and a study of 6 observers (3 per scale)
    rating two traits planted along known directions of its eigenwalker space; plus an incomplete
    session and three missing responses."""
    root = tmp_path_factory.mktemp("study")
    write_walker_set(sex_walker_set(strength=0.5), root / "walkers", compress=True)
    walker_set = read_walker_set(root / "walkers")
    space = EigenwalkerSpace(15).fit(np.array([w.vector for w in fit_walkers(walker_set)]),
                                     walker_ids=walker_set.ids)
    rng = np.random.default_rng(42)
    planted, traits = {}, {}
    for scale in ("happy:sad", "nervous:relaxed"):
        u = rng.normal(size=15)
        u /= np.linalg.norm(u)
        trait = space.scores_ @ u
        traits[scale] = (trait - trait.mean()) / trait.std()
        planted[scale.split(":")[0]] = space.components_.T @ u
    ratings = root / "ratings"
    simulate_study(ratings, walker_set.ids, traits, observers_per_scale=3, noise=1.0,
                   simulated=False, seed=1)
    write_session(ratings, observer="s99", scale="happy:sad", session=1, viewpoint_deg=0,
                  walker_ids=walker_set.ids[:40], ratings=[3.0] * 40, simulated=False,
                  planned=walker_set.ids)
    path = next(ratings.rglob("sub-s02_ses-1_*_beh.csv"))
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    for row in rows[1:4]:
        row[SESSION_COLUMNS.index("rating")] = row[SESSION_COLUMNS.index("rt_s")] = ""
    with open(path, "w", newline="") as handle:
        csv.writer(handle, lineterminator="\n").writerows(rows)
    return {"root": root, "ratings": ratings, "walkers": root / "walkers", "space": space,
            "planted": planted}


@pytest.fixture(scope="module")
def analysed(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis") / "out"
    import io
    from contextlib import redirect_stdout

    printed = io.StringIO()
    with redirect_stdout(printed):
        status = main(["run", "--ratings", str(study["ratings"]), "--walkers",
                       str(study["walkers"]), "--out", str(out), "--seed", "3"])
    assert status == 0
    return out, printed.getvalue()


def test_planted_trait_axes_are_recovered(study, analysed):
    document = read_axes(analysed[0] / "axes.json")
    for name in ("happy", "nervous"):
        cosine = float(document[name].direction @ study["planted"][name])
        assert cosine > 0.9, (name, cosine)
        assert document[name].metrics.permutation_p < 0.01


def test_sex_axis_classifies_in_leave_one_out(analysed):
    sex = read_axes(analysed[0] / "axes.json")["sex"]
    assert sex.metrics.loo_accuracy > 0.9
    assert sex.kind == "attribute" and sex.target == "+1 male, -1 female"
    # +3 SD along the sex axis is the more male walker: wider shoulders than the mean.
    features = {f["name"]: f["values"] for f in sex.description["features"]}
    assert features["shoulder_hip_ratio"][2] > features["shoulder_hip_ratio"][0]


def test_walkers_without_an_attribute_are_left_out_and_reported(analysed):
    out, printed = analysed
    weight = read_axes(out / "axes.json")["weight_kg"]
    assert weight.metrics.excluded_walkers == ("w006", "w007", "w008")
    assert weight.metrics.n_walkers == 77
    report = (out / "report.html").read_text()
    assert "3 walkers without a value left out of its fit: w006, w007, w008" in report


def test_outputs(study, analysed):
    out, printed = analysed
    for name in ("ratings_long.csv", "sessions.csv", "mean_ratings.csv", "reliability.csv",
                 "viewpoint_effects.txt", "axis_metrics.csv", "axes.json", "report.html",
                 "figures/explained_variance.png", "figures/score_distributions.png",
                 "figures/viewpoint_agreement.png", "figures/axis_sex_walkers.png",
                 "figures/axis_happy_walkers.gif", "figures/axis_happy_loadings.png",
                 "figures/axis_happy_fit.png"):
        assert (out / name).is_file(), name
    assert not list(out.parent.glob(".out.*"))
    long = pd.read_csv(out / "ratings_long.csv")
    assert len(long) == 18 * 80 + 40
    assert {"score", "included", "exclusion", "source", "line"} <= set(long.columns)
    assert (long["exclusion"] == "no response").sum() == 3
    assert (long["exclusion"] == "incomplete session").sum() == 40
    means = pd.read_csv(out / "mean_ratings.csv")
    assert set(means["scale"]) == {"happy:sad", "nervous:relaxed"} and len(means) == 160
    assert means.loc[means["scale"] == "happy:sad", "n"].sum() == 9 * 80 - 3
    reliability = pd.read_csv(out / "reliability.csv")
    assert len(reliability) == 8 and (reliability["icc2_k"] > 0.5).all()
    assert "Scale nervous:relaxed" in (out / "viewpoint_effects.txt").read_text()
    assert "incomplete session: 40 of 80 trials" in printed
    assert "happy" in printed and "permutation p" in printed
    # The CSV says "p < 0.001" at the floor too, beside the number (the bound 1/1001).
    metrics = pd.read_csv(out / "axis_metrics.csv").set_index("axis")
    assert metrics.loc["happy", "permutation_p_text"] == "p < 0.001"
    assert metrics.loc["happy", "permutation_p"] == pytest.approx(1 / 1001)


def test_axes_file_is_what_stimuli_reads(study, analysed):
    document = read_axes(analysed[0] / "axes.json")
    space = study["space"]
    assert document.space.checksum() == space.checksum()
    assert set(document.names) == {"happy", "nervous", "sex", "weight_kg", "age_years"}
    raw = json.loads((analysed[0] / "axes.json").read_text())
    assert raw["format"] == "eigenwalkers-axes" and raw["space"]["omega_scale"] == 100
    happy = document["happy"]
    walker = synthesize(document, {"happy": 2.0, "sex": -1.0})
    np.testing.assert_allclose(walker, space.mean_ + 2 * happy.sd * happy.direction
                               - document["sex"].sd * document["sex"].direction, atol=1e-9)
    # The intercept is mean(r) because every walker was rated (scores are mean-free).
    means = pd.read_csv(analysed[0] / "mean_ratings.csv")
    r = means.loc[means["scale"] == "happy:sad", "mean_score"]
    assert happy.intercept == pytest.approx(r.mean(), rel=1e-9)
    # Predictions of rated scales are clipped to the rating scale of the analysis; attributes not.
    assert [document[n].prediction.value_range for n in document.names] == [
        (1.0, 6.0), (1.0, 6.0), None, None, None]


def test_report_reads_top_to_bottom(analysed):
    report = (analysed[0] / "report.html").read_text()
    # The results first (the axes, the reliability, the viewpoint effects), then what they rest
    # on (the space, the data), each section numbered.
    order = ["1. Axes", "2. Reliability", "3. Viewpoint effects", "4. The eigenwalker space",
             "5. The data", "Exclusions", "6. Settings and software"]
    positions = [report.index(h) for h in order]
    assert positions == sorted(positions)
    assert "simulated observers" not in report
    # 3 data figures and the k-sensitivity, and per axis the loadings, the fit and the walkers
    # along the pattern; the walkers along the discriminant as an animation only
    assert report.count("data:image/png;base64,") == 4 + 5 * 3
    assert report.count("data:image/gif;base64,") == 5
    assert "statsmodels" in report and "pingouin" in report
    assert "s99 session 1 (happy:sad, 0°, 40 of 80 trials)" in report
    # s99 rated only from 0°, and incompletely: an unbalanced design, shown before the data.
    banner = report.index("Unbalanced design")
    assert banner < report.index("1. Axes")
    assert "happy:sad: observer s99 has no complete session from 30° (no session file)" in report
    assert ("happy:sad: observer s99 has no complete session from 0° (its session 1 is incomplete, "
            "40 of 80 trials)") in report
    assert "Vertical hip phase (right hip highest above the left)</b>: phase at which" in report
    # p at the floor is a bound, "p < 0.001", never "p ≤ 0.0010" or "p = 0.0010".
    axes = report[report.index("<h2>1. Axes</h2>"):]
    assert "p &lt; 0.001" in axes and "≤" not in axes and "0.0010" not in axes
    # Each axis: its validation both ways, both directions, their cosine and the k-sensitivity.
    assert "space refitted" in axes and "Along the pattern" in axes
    assert "The discriminant and its pattern have cosine" in axes
    assert "How the figures depend on the number of eigenwalkers" in axes
    assert "Share of each leading eigenwalker's variance that body height" in report


def test_printed_summary(analysed):
    printed = analysed[1]
    assert "ratings 1..6 (from the sidecars)" in printed
    assert "WARNING: unbalanced design: not every observer of a scale" in printed
    assert "  happy:sad: observer s99 has no complete session from 90° (no session file)" in printed
    assert "no sidecar" not in printed and "torn line" not in printed
    # Planted traits: no permutation of 1000 reaches them, and p is stated as that bound.
    happy = next(line for line in printed.splitlines() if line.startswith("happy "))
    assert happy.endswith("p < 0.001") and "0.0010" not in happy
    # The rated axes have a noise ceiling; the attribute axes have none.
    assert 0.9 < float(happy.split()[-4]) <= 1.0
    sex = next(line for line in printed.splitlines() if line.startswith("sex "))
    assert sex.split()[-4] == "-"
    assert (f"wrote {analysed[0]}/ (report.html, axes.json, 6 tables (CSV), viewpoint_effects.txt, "
            "24 figures and 5 animations in figures/) in ") in printed


def test_render_along_an_axis(analysed, tmp_path, capsys):
    axes = str(analysed[0] / "axes.json")
    assert stimuli_main(["render", "--axes", axes, "--axis", "sex", "--alpha", "-3",
                         "--out", str(tmp_path / "female.png")]) == 0
    printed = capsys.readouterr().out
    assert "axis sex, -3 SD" in printed
    # Not only the gait frequency: the features that change most, in between-walker SDs.
    assert "largest changes along the discriminant of sex, at -3 SD: " in printed
    assert printed.count("walker SD)") == 3
    assert f"'in words' tables in {analysed[0] / 'report.html'})" in printed
    assert stimuli_main(["render", "--axes", axes, "--out", str(tmp_path / "mean.png")]) == 0
    assert stimuli_main(["render", "--axes", axes, "--axis", "tall", "--out",
                         str(tmp_path / "x.png")]) == 1
    assert "--axis: No axis 'tall'; the axes are 'happy'" in capsys.readouterr().err
    assert stimuli_main(["render", "--space", axes, "--axis", "sex", "--out",
                         str(tmp_path / "y.png")]) == 1
    assert "error: --axis needs --axes AXES_JSON." in capsys.readouterr().err
    # Along the pattern: another walker than along the discriminant, as synthesize() gives it.
    assert stimuli_main(["render", "--axes", axes, "--axis", "sex", "--alpha", "-3",
                         "--direction", "pattern", "--out", str(tmp_path / "pattern.png")]) == 0
    printed = capsys.readouterr().out
    assert "axis sex along its pattern, -3 SD" in printed
    assert "largest changes along the pattern of sex, at -3 SD: " in printed
    import imageio.v3 as iio

    assert not np.array_equal(iio.imread(tmp_path / "pattern.png"),
                              iio.imread(tmp_path / "female.png"))
    assert stimuli_main(["render", "--space", axes, "--direction", "pattern", "--out",
                         str(tmp_path / "z.png")]) == 1
    assert "error: --direction needs --axes AXES_JSON and --axis NAME." in capsys.readouterr().err
    # An axes file without patterns (an old one, or published axes without their walkers).
    document = json.loads((analysed[0] / "axes.json").read_text(encoding="utf-8"))
    for entry in document["axes"]:
        entry.pop("pattern")
    (tmp_path / "old.json").write_text(json.dumps(document), encoding="utf-8")
    assert stimuli_main(["render", "--axes", str(tmp_path / "old.json"), "--axis", "sex",
                         "--direction", "pattern", "--out", str(tmp_path / "old.png")]) == 1
    err = capsys.readouterr().err
    assert "error: --direction pattern: The axis 'sex' has no pattern: a pattern is computed" in err
    assert "or move along the filter (direction='filter', --direction filter)." in err
    assert not (tmp_path / "old.png").exists()


def test_render_notes_an_alpha_beyond_the_training_walkers(analysed, tmp_path, capsys, caplog):
    """axes.json records the training walkers' range of α along each direction; an α beyond it is
    noted with that range (the walker extrapolates), one within it is not."""
    axes = str(analysed[0] / "axes.json")
    sex = read_axes(axes)["sex"]
    for direction, what in (("filter", "discriminant"), ("pattern", "pattern")):
        low, high = sex.training_range(direction)
        for alpha, beyond in ((high + 0.5, True), (low - 0.5, True), (0.5 * (low + high), False)):
            caplog.clear()
            assert stimuli_main(["render", "--axes", axes, "--axis", "sex", "--alpha", str(alpha),
                                 "--direction", direction, "--overwrite",
                                 "--out", str(tmp_path / "a.png")]) == 0
            assert f"{alpha:+g} SD" in capsys.readouterr().out
            note = (f"--alpha {alpha:+g} lies beyond every training walker along the {what} of "
                    f"sex (they lie from {low:+.2f} to {high:+.2f} SD): this walker extrapolates "
                    "the linear model.")
            assert (note in caplog.text) == beyond, (direction, alpha, caplog.text)
            assert ("extrapolates" in caplog.text) == beyond


# ----------------------------------------------------------------------------------------------
def _run(ratings, walkers, out, *extra):
    return main(["run", "--ratings", str(ratings), "--walkers", str(walkers), "--out", str(out),
                 "--components", "3", "--permutations", "50", "--no-figures", *extra])


def _small_ratings(folder, small_set, small_set_dir, **options):
    traits = {"happy:sad": np.linspace(-1, 1, 8)}
    simulate_study(folder, small_set.ids, traits, observers_per_scale=2, simulated=False,
                   walker_set_dir=small_set_dir, **options)
    return folder


@pytest.fixture(scope="module")
def earlier_output(tmp_path_factory, small_set_dir, small_set):
    """The output folder of an earlier ``analysis run`` (with figures)."""
    root = tmp_path_factory.mktemp("earlier")
    ratings = _small_ratings(root / "ratings", small_set, small_set_dir)
    assert main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
                 str(root / "out"), "--components", "3", "--permutations", "0",
                 "--no-animations"]) == 0
    return root / "out"


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}


@pytest.fixture
def small_study(tmp_path, small_set_dir, small_set, earlier_output):
    """Eight walkers, two observers (fast: the refusals are checked before any fitting), and an
    earlier analysis in OUT."""
    ratings = _small_ratings(tmp_path / "ratings", small_set, small_set_dir)
    out = tmp_path / "out"
    shutil.copytree(earlier_output, out)
    return ratings, small_set_dir, out


def _corrupt(ratings, column, value, row=1):
    path = sorted(ratings.rglob("*_beh.csv"))[0]
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    rows[row][SESSION_COLUMNS.index(column)] = value
    with open(path, "w", newline="") as handle:
        csv.writer(handle, lineterminator="\n").writerows(rows)
    return path


@pytest.mark.parametrize("column, value, message", [
    ("rating", "9", "line 2, column 'rating': 9 is outside the allowed range [1, 6]"),
    ("walker_id", "nobody", "line 2, column 'walker_id': unknown walker id 'nobody'"),
    ("trial", "2", "line 3, column 'trial': '2' appears twice in this session"),
    ("left_label", "sad", "line 3, column 'left_label': 'happy' differs from 'sad' on line 2"),
    ("observer", "s77", "line 3, column 'observer': 's01' differs from 's77'"),
    ("simulated", "yes", "line 2, column 'simulated': 'yes' is not 'true' or 'false'"),
    ("rt_s", "fast", "line 2, column 'rt_s': 'fast' is not a number"),
])
def test_corrupted_file_leaves_output_untouched(small_study, capsys, column, value, message):
    ratings, walkers, out = small_study
    before = _snapshot(out)
    path = _corrupt(ratings, column, value)
    assert _run(ratings, walkers, out, "--overwrite") == 1
    err = capsys.readouterr().err
    assert f"error: {path}, {message}" in err
    assert _snapshot(out) == before
    assert not list(out.parent.glob(".out.*"))
    new = out.parent / "new"
    assert _run(ratings, walkers, new) == 1 and not new.exists()


def test_simulated_rows_need_the_option(tmp_path, small_set_dir, small_set, capsys):
    ratings = tmp_path / "ratings"
    simulate_study(ratings, small_set.ids, {"happy:sad": np.zeros(8)}, observers_per_scale=2)
    assert _run(ratings, small_set_dir, tmp_path / "a") == 1
    assert "are marked simulated" in capsys.readouterr().err and not (tmp_path / "a").exists()
    assert _run(ratings, small_set_dir, tmp_path / "b", "--include-simulated") == 0
    report = (tmp_path / "b" / "report.html").read_text()
    assert report.index('class="banner"') < report.index("1. Axes")
    assert "This analysis includes 48 ratings of simulated observers" in report


def test_non_empty_output_refused_without_overwrite(small_study, capsys):
    ratings, walkers, out = small_study
    before = _snapshot(out)
    assert _run(ratings, walkers, out) == 1
    assert (f"error: {out} is not empty; choose a new output folder (or pass --overwrite to "
            "replace the output of an earlier 'eigenwalkers analyse' there)."
            in capsys.readouterr().err)
    assert _snapshot(out) == before


def test_overwrite_replaces_an_earlier_run(small_study, capsys):
    ratings, walkers, out = small_study
    assert (out / "figures").is_dir()
    assert _run(ratings, walkers, out, "--overwrite") == 0  # --no-figures this time
    assert (f"wrote {out}/ (report.html, axes.json, 6 tables (CSV), viewpoint_effects.txt, no "
            "figures) in " in capsys.readouterr().out)
    manifest = json.loads((out / "analysis-run.json").read_text())
    assert manifest["format"] == "eigenwalkers-analysis-run"
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert manifest["files"] == [f for f in on_disk if f != "analysis-run.json"]
    assert "axes.json" in manifest["files"] and "report.html" in manifest["files"]
    assert not (out / "figures").exists()  # the earlier run's figures went with it
    assert sorted(p.name for p in out.parent.iterdir()) == ["out", "ratings"]  # nothing left over
    assert "analysis-run.json" in (out / "report.html").read_text()


def test_overwrite_refuses_a_folder_with_data(tmp_path, small_study, capsys):
    """The reviewer's case: a folder with a session file and a lab book is never wiped."""
    ratings, walkers, _ = small_study
    folder = tmp_path / "study"
    session = write_session(folder, observer="09", scale="happy:sad", session=1, viewpoint_deg=0,
                            walker_ids=["w1"], ratings=[2.0], simulated=False, sidecar=False)
    (folder / "labbook.txt").write_text("day 1: all fine")
    before = _snapshot(folder)
    assert _run(ratings, walkers, folder, "--overwrite") == 1
    assert (f"error: --overwrite refused: --out {folder} holds session data files "
            f"(sub-09/{session.name}); an output never replaces a folder with data. Choose a new "
            "output folder." in capsys.readouterr().err)
    assert _snapshot(folder) == before
    session.unlink()
    assert _run(ratings, walkers, folder, "--overwrite") == 1
    assert (f"error: --overwrite refused: --out {folder} was not written by 'eigenwalkers "
            "analyse' (it "
            "has no analysis-run.json), so it is not replaced. It holds: labbook.txt, sub-09/ (0 "
            "files). Choose a new output folder." in capsys.readouterr().err)
    assert (folder / "labbook.txt").read_text() == "day 1: all fine"


def test_overwrite_refuses_what_the_manifest_does_not_list(small_study, capsys):
    ratings, walkers, out = small_study
    (out / "notes.txt").write_text("mine")
    (out / "figures" / "extra").mkdir()
    before = _snapshot(out)
    assert _run(ratings, walkers, out, "--overwrite") == 1
    assert (f"error: --overwrite refused: --out {out} holds what the earlier analysis did not "
            "write (not "
            "in its analysis-run.json): notes.txt, figures/extra/. Move that out of the folder, or "
            "choose a new output folder." in capsys.readouterr().err)
    assert _snapshot(out) == before
    # A manifest that lists a session file does not make it replaceable either.
    (out / "notes.txt").rename(out / "sub-01_ses-1_task-happysad_acq-view0_beh.csv")
    manifest = json.loads((out / "analysis-run.json").read_text())
    manifest["files"].append("sub-01_ses-1_task-happysad_acq-view0_beh.csv")
    (out / "analysis-run.json").write_text(json.dumps(manifest))
    assert _run(ratings, walkers, out, "--overwrite") == 1
    assert "holds session data files (sub-01_ses-1_task-happysad_acq-view0_beh.csv)" in \
        capsys.readouterr().err
    (out / "sub-01_ses-1_task-happysad_acq-view0_beh.csv").unlink()
    (out / "analysis-run.json").write_text("{not json")
    assert _run(ratings, walkers, out, "--overwrite") == 1
    assert "its analysis-run.json cannot be read (" in capsys.readouterr().err


def test_replacing_is_all_or_nothing(small_study, monkeypatch):
    """A failure while writing leaves the earlier output as it was; a file that appears in it
    during the run stops the replacement, and nothing is deleted."""
    from analysis import output
    from analysis.pipeline import run_analysis

    ratings, walkers, out = small_study
    analysis = run_analysis(ratings, walkers, n_components=3, n_permutations=0)
    before = _snapshot(out)

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(output, "build_report", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        output.write_outputs(analysis, out, figures=False, overwrite=True)
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["out", "ratings"]
    monkeypatch.undo()

    from stimuli.outputs import Manifest

    write_manifest = Manifest.write

    def late(self, folder):
        (out / "late.txt").write_text("written by someone else during the run")
        return write_manifest(self, folder)

    monkeypatch.setattr(Manifest, "write", late)
    with pytest.raises(FileExistsError, match=r"holds what the earlier analysis did not write "
                                              r"\(not in its analysis-run.json\): late.txt"):
        output.write_outputs(analysis, out, figures=False, overwrite=True)
    assert _snapshot(out) == {**before, "late.txt": b"written by someone else during the run"}
    assert sorted(p.name for p in out.parent.iterdir()) == ["out", "ratings"]


def test_output_may_not_overlap_the_data(small_study, capsys):
    ratings, walkers, _ = small_study
    assert _run(ratings, walkers, ratings, "--overwrite") == 1
    assert f"--out {ratings} is the input {ratings}" in capsys.readouterr().err
    assert _run(ratings, walkers, ratings.parent, "--overwrite") == 1
    assert f"--out {ratings.parent} holds the input {ratings}" in capsys.readouterr().err
    assert _run(ratings, walkers, ratings / "sub-s01" / "out") == 1
    assert f"lies inside the input folder {ratings}" in capsys.readouterr().err
    assert any(ratings.rglob("*_beh.csv"))


@pytest.mark.parametrize("option, value, message", [
    ("--permutations", "-5", "argument --permutations: expected a whole number ≥ 0, got -5"),
    ("--seed", "-1", "argument --seed: expected a whole number from 0 to 4294967295, got -1"),
    ("--seed", "1.5", "argument --seed: expected a whole number, got '1.5'"),
    ("--buttons", "1", "argument --buttons: expected a whole number ≥ 2, got 1"),
    ("--components", "0", "argument --components: expected a whole number ≥ 1 (e.g. 15) or a "
                          "fraction of variance in (0, 1) (e.g. 0.8), got '0'"),
    ("--components", "1.5", "argument --components: expected a whole number ≥ 1 (e.g. 15) or a "
                            "fraction"),
])
def test_bad_options(small_study, capsys, option, value, message):
    ratings, walkers, out = small_study
    with pytest.raises(SystemExit) as info:
        main(["run", "--ratings", str(ratings), "--walkers", str(walkers), "--out",
              str(out.parent / "new"), option, value])
    assert info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (out.parent / "new").exists()


def test_bad_predict_options(capsys, tmp_path):
    for value, message in (("1.5", "expected a probability in (0, 1), got 1.5"),
                           ("0", "expected a probability in (0, 1), got 0"),
                           ("x", "expected a probability in (0, 1), got 'x'")):
        with pytest.raises(SystemExit):
            main(["predict", "--axes", "a.json", "--walkers", str(tmp_path), "--out",
                  str(tmp_path / "p.csv"), "--flag-p", value])
        assert f"argument --flag-p: {message}" in capsys.readouterr().err


def test_missing_walker_set(small_study, capsys):
    ratings, walkers, out = small_study
    assert _run(ratings, walkers.parent / "none", out.parent / "x") == 1
    assert "is not a folder" in capsys.readouterr().err


def test_module_help():
    for command in ([], ["run"]):
        result = subprocess.run([sys.executable, "-m", "analysis", *command, "--help"],
                                capture_output=True, text=True)
        assert result.returncode == 0 and "usage: python -m analysis" in result.stdout


def test_out_dir_under_a_file_is_refused_cleanly(tmp_path, small_set_dir, capsys):
    from analysis.cli import main as analysis_main

    (tmp_path / "afile").write_text("x")
    assert analysis_main(["run", "--walkers", str(small_set_dir), "--out",
                          str(tmp_path / "afile" / "x"), "--components", "3",
                          "--permutations", "0", "--no-figures"]) == 1
    assert f"cannot be made: {tmp_path / 'afile'} is a file, not a folder" in (
        capsys.readouterr().err)


def test_os_errors_are_messages_not_tracebacks(tmp_path, small_set_dir, capsys, monkeypatch):
    import stimuli.outputs
    from analysis.cli import main as analysis_main

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "out"))

    monkeypatch.setattr(stimuli.outputs, "_RunLock", refuse)
    assert analysis_main(["run", "--walkers", str(small_set_dir), "--out", str(tmp_path / "out"),
                          "--components", "3", "--permutations", "0", "--no-figures"]) == 1
    shown = capsys.readouterr().err  # the progress lines, then the error alone
    assert shown.endswith(f"\nerror: {tmp_path / 'out'}: Permission denied\n")
    assert "Traceback" not in shown


def test_no_complete_session_yet_gives_attribute_axes_and_says_why(tmp_path, small_set_dir,
                                                                    small_set, capsys):
    """16.4: a first pilot observer who quit early leaves only an incomplete session; the analysis
    runs (with figures) and says why there is no rating axis."""
    write_session(tmp_path / "ratings", observer="01", scale="happy:sad", session=1,
                  viewpoint_deg=0, walker_ids=small_set.ids[:3], ratings=[2, 5, 3],
                  planned=small_set.ids, walker_set_dir=small_set_dir)
    assert main(["run", "--ratings", str(tmp_path / "ratings"), "--walkers", str(small_set_dir),
                 "--out", str(tmp_path / "out"), "--components", "3", "--permutations", "20",
                 "--include-simulated", "--no-animations"]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    reason = ("no session of happy:sad is complete yet (1 incomplete session, kept out of the "
              "averages; an axis needs the ratings of complete sessions)")
    assert f"no axis happy: {reason}" in captured.out
    assert "1 session (0 complete) from 1 observer, 3 trials" in captured.out
    report = (tmp_path / "out" / "report.html").read_text()
    axes_section = report[report.index("<h2>1. Axes</h2>"):]
    assert f"<li><b>happy</b>: {reason}.</li>" in axes_section
    assert "1 session file from 1 observer in" in report
    assert (tmp_path / "out" / "figures" / "explained_variance.png").is_file()
    assert not (tmp_path / "out" / "figures" / "score_distributions.png").exists()


def test_a_platform_confounded_with_one_observer_is_warned_about(tmp_path, small_set,
                                                                  small_set_dir, capsys):
    """One observer sat online, the others in the lab: the CLI and viewpoint_effects.txt warn
    that the platform effect is that observer's own intercept, and the table holds the term."""
    ratings = tmp_path / "ratings"
    simulate_study(ratings, small_set.ids, {"happy:sad": np.linspace(-1, 1, 8)},
                   observers_per_scale=4, simulated=False, walker_set_dir=small_set_dir)
    observers = sorted(p.name for p in ratings.glob("sub-*"))
    for sidecar in (ratings / observers[-1]).rglob("*_beh.json"):
        document = json.loads(sidecar.read_text())
        sidecar.write_text(json.dumps({**document, "platform": "online"}))
    assert _run(ratings, small_set_dir, tmp_path / "out") == 0
    printed = capsys.readouterr().out
    warning = (f"platform is constant within every observer (lab: {len(observers) - 1} "
               "observers, online: 1 observer): its effect is not separable from those "
               "observers' own intercepts")
    assert f"WARNING: viewpoint model of happy:sad: {warning}" in printed
    text = (tmp_path / "out" / "viewpoint_effects.txt").read_text()
    assert f"WARNING: {warning}" in text
    report = (tmp_path / "out" / "report.html").read_text(encoding="utf-8")
    assert '<p class="bad">platform is constant within every observer (lab: ' in report
    row = next(line for line in text.splitlines() if line.startswith("C(platform"))
    assert row.startswith("C(platform, Treatment('lab'))[T.online]  ") and len(row.split()) == 8
