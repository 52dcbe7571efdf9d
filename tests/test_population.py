"""The default population: attributes, determinism, realism and the structure it plants."""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stimuli import population
from stimuli.cli import main
from stimuli.gaitmodel import SERIES, Body, body_positions, series_from_positions
from stimuli.gaitranges import RANGES, out_of_range, phase_coherence, walker_features
from stimuli.linear import fit_walkers
from stimuli.population import DEFAULT_SET_DIR, ensure_default_set, load_cmu_gait, make_population
from stimuli.population_report import population_summary
from stimuli.skeleton import JOINT_INDEX as J
from stimuli.space import EigenwalkerSpace
from stimuli.walkerset import read_walker_set


@pytest.fixture(scope="module")
def fitted(default_set):
    linear = fit_walkers(default_set)
    vectors = np.array([lw.vector for lw in linear])
    return linear, EigenwalkerSpace(15).fit(vectors, walker_ids=default_set.ids)


@pytest.fixture(scope="module")
def traits():
    return pd.read_csv(DEFAULT_SET_DIR / "latent_traits.csv")


def test_attributes(default_set):
    a = default_set.attributes
    assert len(a) == 80 and (a["sex"] == "female").sum() == 40 and (a["sex"] == "male").sum() == 40
    assert list(a["walker_id"]) == [f"d{i:03d}" for i in range(1, 81)]
    assert a["height_cm"].between(150, 200).all() and a["weight_kg"].between(42, 120).all()
    assert a["age_years"].between(19, 65).all() and (a["age_years"] % 1 == 0).all()
    bmi = a["weight_kg"] / (a["height_cm"] / 100) ** 2
    assert bmi.between(17.3, 36.3).all()
    by_sex = a.groupby("sex")["height_cm"].mean()
    assert 160 < by_sex["female"] < 171 and 173 < by_sex["male"] < 185
    pattern = r"synthetic \(CMU \d\d_\d\dm? × 0\.\d\d \+ \d\d_\d\dm? × 0\.\d\d\)"
    assert a["source"].str.match(pattern).all()


def test_recordings_are_ten_cycles_at_120_hz(default_set, fitted):
    linear, _ = fitted
    for walker, lw in zip(default_set, linear):
        np.testing.assert_allclose(np.diff(walker.time_s), 1 / 120, atol=1e-6)
        assert walker.n_frames / 120 * lw.frequency_hz == pytest.approx(10, abs=0.3)
        assert 0.7 < lw.frequency_hz < 1.3
        z = walker.positions[..., 2]
        assert (z[:, J["head"]] > z[:, J["pelvis"]]).all()
    starts = np.array([lw.start_phase_rad for lw in linear])
    assert np.ptp(starts) > 5  # random start phases over the whole cycle


def test_latent_traits(default_set, traits):
    assert list(traits.columns) == ["walker_id", "happy", "nervous"]
    assert list(traits["walker_id"]) == default_set.ids
    for trait in ("happy", "nervous"):
        assert traits[trait].mean() == pytest.approx(0, abs=1e-5)
        assert traits[trait].std(ddof=1) == pytest.approx(1, abs=1e-5)
        a = default_set.attributes
        for other in ((a["sex"] == "male").astype(float), a["weight_kg"], a["age_years"]):
            assert abs(np.corrcoef(traits[trait], other)[0, 1]) < 1e-4
    assert abs(np.corrcoef(traits["happy"], traits["nervous"])[0, 1]) < 0.3


def test_fit_is_realistic(fitted, capsys):
    linear, space = fitted
    residual = np.array([lw.residual_power for lw in linear])
    variance = space.explained_variance_ratio_.sum()
    with capsys.disabled():
        print(f"\n[default set] residual power median {100 * np.median(residual):.2f}%, largest "
              f"{100 * residual.max():.2f}%; 15 eigenwalkers explain {100 * variance:.1f}%")
    assert 0.02 <= np.median(residual) <= 0.05 and residual.max() < 0.1
    # The individual differences are blends of 8 CMU subjects' walks: fewer independent directions
    # than 80 real people (the seed: about 80% in 15 components).
    assert 0.75 < variance < 0.95


def _loo_prediction(scores, target):
    n = len(target)
    out = np.empty(n)
    for i in range(n):
        keep = np.arange(n) != i
        design = np.column_stack([np.ones(n - 1), scores[keep]])
        c, *_ = np.linalg.lstsq(design, target[keep], rcond=None)
        out[i] = np.r_[1.0, scores[i]] @ c
    return out


def test_sex_is_classified_well_above_chance_but_not_perfectly(default_set, fitted, capsys):
    _, space = fitted
    r = np.where(default_set.attributes["sex"] == "male", 1.0, -1.0)
    accuracy = np.mean(np.sign(_loo_prediction(space.scores_[:, :15], r)) == r)
    with capsys.disabled():
        print(f"\n[default set] leave-one-out sex classification from 15 eigenwalker scores: "
              f"{100 * accuracy:.1f}% correct")
    assert 0.80 <= accuracy <= 0.95


def test_traits_and_weight_are_in_the_motion(default_set, fitted, traits):
    _, space = fitted
    # The lab's nervous axis is its smallest (39 mm per unit against happy's 64 mm), and its effects
    # are planted per SD of the trait, so nervous is the hardest to read off the motion.
    for values, low in ((traits["happy"], 0.45), (traits["nervous"], 0.35),
                        (default_set.attributes["weight_kg"], 0.5)):
        values = values.to_numpy(float)
        assert np.corrcoef(_loo_prediction(space.scores_, values), values)[0, 1] > low


@pytest.fixture(scope="module")
def summary(default_set, traits):
    return population_summary(default_set, traits, load_cmu_gait())


def test_every_walker_is_within_the_human_ranges(summary):
    features = summary["features"]
    assert len(features) == 80
    for name, (low, high, source) in RANGES.items():
        values = features[name]
        assert values.between(low, high).all(), (name, values.min(), values.max(), source)
    # the failures of the first version, each well inside now
    assert features["head_sway_mm"].max() < 60 and features["wrist_swing_mm"].max() < 330
    assert features["hip_width_mm"].min() > 140 and features["shoulder_hip_ratio"].max() < 2.6
    assert features["step_width_mm"].min() > 30 and features["obliquity_deg"].max() < 10


def test_marker_placement_offsets_are_a_few_mm(default_set):
    """Shoulder width varies within a walker's recording only by noise, and the placement offsets
    (3 mm per marker) add about 4 mm to the between-walker spread of a width, not 21 mm."""
    assert population.PLACEMENT_MM <= 5 and population.MARKER_NOISE_MM <= 1.5
    walker = default_set["d001"]
    width = np.linalg.norm(walker.positions[:, J["r_shoulder"]] - walker.positions[:, J["l_shoulder"]],
                           axis=1)
    assert np.std(width) < 10


def test_phase_coherence_is_close_to_the_cmu_walks(summary):
    for label, ours, cmu in summary["coherence"]:
        assert ours >= cmu - 0.1, (label, ours, cmu)  # never scattered more than the real walks
        if label.startswith("right hip height"):
            continue  # CMU's overground walks are more asymmetric (CALIBRATION): 0.64
        # the bounce's timing is pulled a little together (BOUNCE_PHASE_PULL): CMU 0.73
        assert ours <= cmu + (0.15 if "bounce" in label else 0.1), (label, ours, cmu)


def test_the_mean_walker_keeps_the_bounce(summary):
    assert summary["mean_bounce_mm"] >= 0.7 * summary["median_bounce_mm"]


def test_planted_effects_show_in_the_set(summary):
    """The effects of EFFECTS (measured on the lab's axes) appear in the set's features, with the
    sign and about the size that the lab's axes give for 2 units of sex and 1 SD of the rest."""
    e = summary["effects"]
    assert e.loc["shoulder_hip_ratio", "male - female"] > 0.15  # lab: +0.27 for 2 units
    assert e.loc["hip_width_mm", "male - female"] < -5  # lab: -20 mm
    assert e.loc["head_sway_mm", "male - female"] > 2  # lab: +11 mm
    assert e.loc["obliquity_deg", "male - female"] < -0.8  # lab: -1.8°
    assert e.loc["wrist_swing_mm", "per SD weight"] < -10  # lab: -27 mm per unit
    assert e.loc["elbow_out_mm", "per SD weight"] > 3  # lab: +5 mm
    assert e.loc["frequency_hz", "per SD weight"] < -0.01  # lab: -0.012 Hz; here also leg length
    assert e.loc["wrist_swing_mm", "per SD happy"] > 10  # lab: +29 mm
    assert e.loc["bounce_mm", "per SD happy"] > 0.5  # lab: +2.4 mm
    assert e.loc["frequency_hz", "per SD nervous"] > 0.01  # lab: +0.015 Hz
    assert e.loc["hip_width_mm", "per SD nervous"] < -5  # lab: -12 mm
    # no obliquity phase shift between the sexes is planted (the first version claimed 180°)
    assert abs(e.loc["obliquity_phase_deg", "male - female"]) < 20


def test_report_is_the_readme_table(tmp_path, capsys):
    """make-default --report prints the table that data/walkers/default/README.md quotes."""
    assert main(["make-default", "--bundled", "--report"]) == 0
    out = capsys.readouterr().out
    assert "What the set shows, per feature" in out and "Phase coherence across walkers" in out
    readme = (DEFAULT_SET_DIR / "README.md").read_text(encoding="utf-8")
    table = out[out.index("Population: 80 walkers"):].rstrip()
    assert table in readme


def test_same_seed_same_bytes(tmp_path):
    small = {"n_female": 2, "n_male": 1}
    a = population.write_population(make_population(5, **small), tmp_path / "a")
    b = population.write_population(make_population(5, **small), tmp_path / "b")
    c = population.write_population(make_population(6, **small), tmp_path / "c")
    names = sorted(p.name for p in a.iterdir())
    assert names == ["d001.csv.gz", "d002.csv.gz", "d003.csv.gz", "latent_traits.csv",
                     "population.json", "walkers.csv"]
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes()
    assert (a / "d001.csv.gz").read_bytes() != (c / "d001.csv.gz").read_bytes()


@pytest.mark.slow
def test_make_default_reproduces_the_bundled_set(tmp_path, default_set, capsys):
    assert main(["make-default", "--out", str(tmp_path / "again")]) == 0
    assert "wrote 80 synthetic walkers (40 female, 40 male; seed 2002)" in capsys.readouterr().out
    for path in sorted((tmp_path / "again").iterdir()):
        assert path.read_bytes() == (DEFAULT_SET_DIR / path.name).read_bytes(), path.name


def test_ensure_default_set_keeps_the_readme(tmp_path, monkeypatch, caplog):
    small = make_population(1, n_female=1, n_male=1)
    monkeypatch.setattr(population, "make_population", lambda: small)
    folder = tmp_path / "default"
    folder.mkdir()
    (folder / "README.md").write_text("keep me\n")
    assert ensure_default_set(folder) == (folder, True)
    assert (folder / "README.md").read_text() == "keep me\n"
    assert sorted(p.name for p in folder.iterdir()) == [
        "README.md", "d001.csv.gz", "d002.csv.gz", "latent_traits.csv", "population.json",
        "walkers.csv"]
    assert not list(tmp_path.glob(".*partial"))
    assert ensure_default_set(folder) == (folder, False)
    # A set of an older generator version is made again, when it holds only generated files.
    meta = json.loads((folder / "population.json").read_text())
    meta["generator_version"] = 0
    (folder / "population.json").write_text(json.dumps(meta))
    (folder / "d003.csv.gz").write_bytes(b"stale")
    with caplog.at_level(logging.WARNING):
        assert ensure_default_set(folder) == (folder, True)
    assert "was made by generator version 0; making it again with version 3" in caplog.text
    assert json.loads((folder / "population.json").read_text())["generator_version"] == 3
    assert not (folder / "d003.csv.gz").exists() and (folder / "README.md").read_text() == "keep me\n"
    # ... and left alone, with the reason, when it holds anything else.
    meta["generator_version"] = 0
    (folder / "population.json").write_text(json.dumps(meta))
    (folder / "notes.txt").write_text("mine")
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert ensure_default_set(folder) == (folder, False)
    assert ("was made by generator version 0, this is version 3, and it holds other files too; "
            "delete its generated files") in caplog.text
    assert (folder / "notes.txt").read_text() == "mine"


def test_make_default_command_errors(tmp_path, capsys):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    assert main(["make-default", "--out", str(tmp_path / "full")]) == 1
    assert "full is not empty; a walker set is written into a new or empty folder" \
           in capsys.readouterr().err
    assert main(["make-default"]) == 1
    assert "give --out SET_DIR (or --bundled" in capsys.readouterr().err
    assert main(["make-default", "--bundled", "--seed", "3"]) == 1
    assert "give either --bundled or --out [--seed]" in capsys.readouterr().err
    assert main(["make-default", "--bundled", "--walkers", "30"]) == 1
    assert ("--bundled writes the bundled set of 80 walkers with the default seed; give either "
            "--bundled or --out [--seed] [--walkers N].") in capsys.readouterr().err
    for n in ("2", "23", "10001"):
        assert main(["make-default", "--out", str(tmp_path / "n"), "--walkers", n]) == 1
        assert (f"--walkers {n}: the generator makes 24 to 10000 walkers (fewer could not keep "
                "the planted attribute and trait effects apart).") in capsys.readouterr().err
    assert not (tmp_path / "n").exists()


def test_make_default_makes_a_set_of_any_size(tmp_path, capsys):
    """--walkers N: a larger (here smaller) set of the same population, its latent traits too."""
    assert main(["make-default", "--out", str(tmp_path / "w31"), "--walkers", "31", "--seed",
                 "4"]) == 0
    assert "wrote 31 synthetic walkers (16 female, 15 male; seed 4)" in capsys.readouterr().out
    walkers = read_walker_set(tmp_path / "w31")
    assert walkers.ids == [f"d{k:03d}" for k in range(1, 32)]
    traits = pd.read_csv(tmp_path / "w31" / "latent_traits.csv")
    assert traits["walker_id"].tolist() == walkers.ids
    assert abs(np.corrcoef(traits["happy"], traits["nervous"])[0, 1]) < 0.5  # two traits, not one
    assert traits[["happy", "nervous"]].std(ddof=1).to_numpy() == pytest.approx([1, 1], abs=0.01)


def test_gait_model_round_trip(rng):
    body = Body(thigh=420, shank=430, uarm=320, farm=250, trunk=440, neck_head=200, hip_width=170,
                hip_drop=60, shoulder_width=340, shoulder_drop=20, pelvis_height=980,
                ankle_height=70)
    series = rng.normal(0, 0.15, (50, len(SERIES)))
    positions = body_positions(body, series)
    back = series_from_positions(positions, body.leg)
    # positions are taken about their mean, so compare the pelvis oscillation that way
    expected = series.copy()
    expected[:, :3] -= expected[:, :3].mean(axis=0)
    np.testing.assert_allclose(back, expected, atol=1e-9)
    assert math.isclose(np.linalg.norm(positions[0, J["r_knee"]] - positions[0, J["r_hip"]]), 420)


def test_walker_features_of_a_planted_walker():
    """Features of a walker built from known coefficients: widths, sway, bounce, swing, obliquity."""
    c = np.zeros((5, 15, 3))
    for side, sign in (("r", 1), ("l", -1)):
        c[0, J[f"{side}_shoulder"]] = (sign * 180, 0, 1400)
        c[0, J[f"{side}_elbow"]] = (sign * 210, 0, 1120)
        c[0, J[f"{side}_wrist"]] = (sign * 220, 0, 900)
        c[0, J[f"{side}_hip"]] = (sign * 90, 0, 900)
        c[0, J[f"{side}_ankle"]] = (sign * 50, 0, 70)
        c[2, J[f"{side}_wrist"], 1] = -sign * 150  # arm swing, opposite the same-side leg
    c[0, J["pelvis"]] = (0, 0, 1000)
    c[0, J["head"]] = (0, 0, 1650)
    c[1, J["pelvis"], 0] = 12.0  # sideways sway, sin ωt
    c[1, J["head"], 0] = 20.0
    c[4, J["pelvis"], 2] = -18.0  # bounce at 2ω
    small = math.radians(4.0)  # obliquity: right hip up by 90 tan(4°) at ωt = 0, left down
    c[2, J["r_hip"], 2] = 90 * math.tan(small)
    c[2, J["l_hip"], 2] = -90 * math.tan(small)
    f = walker_features(c, 0.95)
    expected = {"shoulder_width_mm": 360, "hip_width_mm": 180, "shoulder_hip_ratio": 2.0,
                "step_width_mm": 100, "elbow_out_mm": 30, "pelvis_sway_mm": 12, "head_sway_mm": 20,
                "bounce_mm": 18, "wrist_swing_mm": 150, "obliquity_deg": 4.0, "frequency_hz": 0.95}
    for name, value in expected.items():  # 64 phases: peaks are sampled within 0.2%
        assert f[name] == pytest.approx(value, rel=2e-3), name
    assert f["obliquity_phase_deg"] == pytest.approx(0.0, abs=0.5) or f["obliquity_phase_deg"] > 359.5
    assert out_of_range(f) == []
    f["head_sway_mm"] = 143.0
    assert out_of_range(f) == ["head_sway_mm 143 (5–55)"]


def test_phase_coherence_of_planted_phases(rng):
    c = np.zeros((200, 5, 15, 3))
    c[:, 2, J["pelvis"], 2] = 1.0  # every walker: the same phase
    assert phase_coherence(c, "pelvis", 2, 1) == pytest.approx(1.0)
    phases = rng.uniform(0, 2 * math.pi, 200)  # scattered phases
    c[:, 3, J["pelvis"], 2], c[:, 4, J["pelvis"], 2] = np.sin(phases), np.cos(phases)
    assert phase_coherence(c, "pelvis", 2, 2) < 0.2


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("script", ["cmu_residuals.py", "extract_cmu_gait.py"])
def test_cmu_scripts_need_a_folder_of_walks(script, tmp_path):
    """The CMU walks are the user's own copy: no default folder, and an empty one is named."""
    command = [sys.executable, str(ROOT / "scripts" / script)]
    missing = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert missing.returncode == 2 and "the following arguments are required: --cmu" in missing.stderr
    empty = subprocess.run([*command, "--cmu", str(tmp_path)], capture_output=True, text=True,
                           cwd=tmp_path)
    assert empty.returncode == 2
    assert f"--cmu {tmp_path}: no walks there (expected bvh/*.bvh or asf_amc/*.amc)" in empty.stderr


def test_no_script_or_shipped_file_names_a_folder_of_this_machine():
    """Scripts, code and shipped data name no machine path (e.g. where the CMU walks were read)."""
    suffixes = {".py", ".json", ".js", ".html", ".toml", ".md", ".txt", ".css"}
    for folder in ("scripts", "stimuli", "experiment", "analysis", "benchmarks", "eigenwalkers"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in suffixes and path.is_file():
                text = path.read_text(encoding="utf-8")
                assert "/work/" not in text, path  # this machine's folders (e.g. /work/shared)
