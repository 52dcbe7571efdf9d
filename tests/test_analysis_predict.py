"""Reading attributes off new walkers: ``python -m analysis predict`` and ``analysis run --predict``.

The training set has a planted sex difference and a planted weight effect. The tests check that the
training walkers read back their in-sample fitted values, that a walker whose label was held out
reads back its leave-one-out value, that a walker synthesised at α = +2 reads back +2, that the
intervals, the sex probabilities and the out-of-population flag are honest on fresh walkers from the
same population, that incompatible walkers are refused or flagged, and every refusal's message.
"""

from __future__ import annotations

import gzip
import io
import json
import logging
import math
import shutil
from contextlib import redirect_stdout

import numpy as np
import pandas as pd
import pytest

from analysis.cli import main
from analysis.output import write_outputs
from analysis.pipeline import run_analysis
from analysis.predict import predict_vectors, predict_walkers, read_model
from analysis.testing import simulate_study
from stimuli.axes import read_axes, synthesize
from stimuli.cli import main as stimuli_main
from stimuli.linear import fit_walkers
from stimuli.skeleton import JOINT_INDEX
from stimuli.space import EigenwalkerSpace
from stimuli.testing import make_recording, random_coefficients
from stimuli.vector import split_vector
from stimuli.walkerset import WalkerSet, read_walker_set, write_walker_set

J, X, Z = JOINT_INDEX, 0, 2


def _deltas() -> tuple[np.ndarray, np.ndarray]:
    """Per unit of sex (+1 male) and per 10 kg: changes of the coefficients (5, 15, 3)."""
    sex = np.zeros((5, 15, 3))
    for joint, shift in (("r_shoulder", 10), ("l_shoulder", -10), ("r_hip", -5), ("l_hip", 5),
                         ("r_elbow", 14), ("l_elbow", -14)):
        sex[0, J[joint], X] = shift
    sex[1, :, X] = 6.0
    weight = np.zeros((5, 15, 3))
    for joint, shift in (("r_ankle", 8), ("l_ankle", -8), ("r_knee", 6), ("l_knee", -6),
                         ("r_wrist", 8), ("l_wrist", -8)):
        weight[0, J[joint], X] = shift
    weight[4, :, Z] = 3.0  # less vertical bounce (p4 z is -18 mm in the example walker)
    return sex, weight


def population(n: int, seed: int, first: int = 1) -> WalkerSet:
    """Random walkers with a planted sex difference and weight effect (4 cycles, 1 mm noise)."""
    rng = np.random.default_rng(seed)
    sex_delta, weight_delta = _deltas()
    walkers, rows = [], []
    for i in range(n):
        sign = 1.0 if rng.random() < 0.5 else -1.0
        weight = 70 + 8 * sign + rng.normal(0, 8)
        walker_id = f"w{first + i:03d}"
        coefficients = (random_coefficients(rng) + 0.5 * sign * sex_delta
                        + (weight - 70) / 10 * weight_delta)
        frequency = rng.uniform(0.85, 1.05) - 0.01 * sign - 0.01 * (weight - 70) / 10
        walkers.append(make_recording(coefficients, frequency, 4,
                                      start_phase=rng.uniform(0, 2 * math.pi), noise_mm=1.0,
                                      rng=rng, walker_id=walker_id))
        rows.append({"walker_id": walker_id, "sex": "male" if sign > 0 else "female",
                     "age_years": float(rng.integers(18, 60)), "weight_kg": round(weight, 1),
                     "height_cm": 170.0, "source": "test"})
    return WalkerSet(pd.DataFrame(rows), walkers)


def _quiet(argv) -> tuple[int, str]:
    printed = io.StringIO()
    with redirect_stdout(printed):
        status = main(argv)
    return status, printed.getvalue()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """80 training walkers, their attribute-only analysis (in memory and written), and 5 new ones."""
    root = tmp_path_factory.mktemp("predict")
    write_walker_set(population(80, seed=11), root / "train", compress=True)
    write_walker_set(population(5, seed=12, first=101), root / "new", compress=True)
    analysis = run_analysis(None, root / "train", n_permutations=0, progress=False)
    write_outputs(analysis, root / "out", figures=False)
    return {"root": root, "train": root / "train", "new": root / "new", "analysis": analysis,
            "axes": root / "out" / "axes.json"}


def _predict(trained, walkers, out, *extra):
    return _quiet(["predict", "--axes", str(trained["axes"]), "--walkers", str(walkers),
                   "--out", str(out), *extra])


# ----------------------------------------------------------------------------------------------
def test_training_walkers_read_back_their_fitted_values(trained, tmp_path):
    status, printed = _predict(trained, trained["train"], tmp_path / "self.csv")
    assert status == 0 and "80 walkers predicted with 3 axes" in printed
    lines = printed.splitlines()
    assert lines[0].split() == ["walker", "distance", "p(dist)", "residual×", "p(res)", "p(feat)",
                                "flagged", "P(sex=male)", "weight_kg", "age_years"]
    assert lines[81] == ("distance: Mahalanobis, from the training walkers (typical 3.9); "
                         "residual×: part outside the eigenwalkers, in training walkers' medians; "
                         "p(dist), p(res): their p-values; p(feat): of the per-feature range "
                         "check; flagged: p(dist) or p(res) < 0.01, or p(feat) < 0.01; axes: "
                         "prediction [95% interval]")
    frame = pd.read_csv(tmp_path / "self.csv")
    analysis = trained["analysis"]
    assert list(frame["walker_id"]) == list(analysis.space.walker_ids_)
    for result in analysis.axes:
        name = result.axis.name
        np.testing.assert_allclose(frame[f"{name}_pred"], result.fit.fitted, rtol=1e-9, atol=1e-9)
        # Scores in SD units: the training walkers' projections have SD 1 along every axis.
        assert np.std(frame[f"{name}_score"], ddof=1) == pytest.approx(1.0, rel=1e-8)
    population = analysis.population
    np.testing.assert_allclose(frame["distance"], population.distance.training, rtol=1e-9)
    np.testing.assert_allclose(frame["residual"], population.residual.training, rtol=1e-8)
    # The in-memory model and the one read back from axes.json predict the same, bit for bit.
    again = predict_walkers(read_model(trained["axes"]), read_walker_set(trained["new"]))
    direct = predict_walkers(analysis.prediction_model(), read_walker_set(trained["new"]))
    pd.testing.assert_frame_equal(again, direct)


def test_walker_with_a_held_out_label_reads_back_its_leave_one_out_value(trained, tmp_path):
    walker_set = read_walker_set(trained["train"])
    attributes = walker_set.attributes.copy()
    j_weight, j_sex = 6, 41  # w007 loses its weight, w042 its sex
    attributes.loc[j_weight, "weight_kg"] = np.nan
    attributes.loc[j_sex, "sex"] = pd.NA
    write_walker_set(WalkerSet(attributes, list(walker_set)), tmp_path / "blanked", compress=True)
    status, _ = _quiet(["run", "--walkers", str(tmp_path / "blanked"), "--out",
                        str(tmp_path / "out"), "--permutations", "0", "--no-figures"])
    assert status == 0
    document = read_axes(tmp_path / "out" / "axes.json")
    assert document["weight_kg"].metrics.excluded_walkers == ("w007",)
    assert document["sex"].metrics.excluded_walkers == ("w042",)
    # The space is fitted to all walkers' motion, so it is the same space.
    assert document.space.checksum() == trained["analysis"].space.checksum()

    status, _ = _quiet(["predict", "--axes", str(tmp_path / "out" / "axes.json"), "--walkers",
                        str(trained["train"]), "--out", str(tmp_path / "held_out.csv")])
    frame = pd.read_csv(tmp_path / "held_out.csv")
    full = {r.axis.name: r.fit for r in trained["analysis"].axes}
    assert frame.loc[j_weight, "weight_kg_pred"] == pytest.approx(
        full["weight_kg"].loo_predictions[j_weight], rel=1e-9)
    assert frame.loc[j_sex, "sex_pred"] == pytest.approx(full["sex"].loo_predictions[j_sex],
                                                         rel=1e-9, abs=1e-12)
    # ... and the walkers whose labels were used differ from their leave-one-out values.
    assert abs(frame.loc[0, "weight_kg_pred"] - full["weight_kg"].loo_predictions[0]) > 1e-6


@pytest.mark.parametrize("name", ["weight_kg", "sex", "age_years"])
def test_walker_synthesised_at_plus_two_sd_reads_back_plus_two(trained, tmp_path, name):
    document = read_axes(trained["axes"])
    vector = synthesize(document, {name: 2.0})
    coefficients, frequency = split_vector(vector)
    walker = make_recording(coefficients, float(frequency), 4, start_phase=1.3, noise_mm=1.0,
                            rng=np.random.default_rng(5), walker_id="synth")
    attributes = pd.DataFrame([{"walker_id": "synth", "sex": pd.NA, "age_years": np.nan,
                                "weight_kg": np.nan, "height_cm": np.nan, "source": "synth"}])
    write_walker_set(WalkerSet(attributes, [walker]), tmp_path / "synth")
    assert _predict(trained, tmp_path / "synth", tmp_path / "synth.csv")[0] == 0
    row = pd.read_csv(tmp_path / "synth.csv").iloc[0]
    assert row[f"{name}_score"] == pytest.approx(2.0, abs=0.05)
    axis = document[name]
    expected = axis.intercept + 2.0 * axis.metrics.target_change_per_sd
    assert row[f"{name}_pred"] == pytest.approx(expected, abs=0.05 * axis.metrics.target_change_per_sd)
    # The mean walker moved along one axis is inside the population: no residual outside the space.
    assert row["residual_ratio"] < 0.2


@pytest.mark.slow
def test_intervals_probabilities_and_flags_are_honest_on_fresh_walkers(trained, tmp_path):
    """300 fresh walkers of the training population, read with the axes of three training sets
    (the coverage of one training set's interval is itself random: 0.88 to 0.97 for weight)."""
    fresh = population(300, seed=99, first=201)
    vectors = np.array([lw.vector for lw in fit_walkers(fresh)])
    known = fresh.attributes
    male = (known["sex"] == "male").to_numpy()
    models = [trained["analysis"].prediction_model()]
    for seed in (12, 13):
        write_walker_set(population(80, seed=seed), tmp_path / f"train{seed}")
        models.append(run_analysis(None, tmp_path / f"train{seed}", n_permutations=0,
                                   progress=False).prediction_model())
    coverages, errors = [], []
    for model in models:
        frame = predict_vectors(model, vectors, fresh.ids)
        for name in ("weight_kg", "age_years"):
            interval = next(a for a in model.axes if a.name == name).prediction.interval
            assert interval.coverage == pytest.approx(77 / 81)  # order statistics 2 and 79
            inside = ((known[name] >= frame[f"{name}_low"])
                      & (known[name] <= frame[f"{name}_high"]))
            coverages.append(inside.mean())
        # Calibration: in bins of P(male), the fraction of men matches the mean probability
        # (expected calibration error; the mean probability follows the training set's own share
        # of men, 0.49 to 0.58 here, so it is not compared with the fresh walkers' share).
        p = frame["sex_p_male"].to_numpy()
        bins = np.digitize(p, [0.2, 0.4, 0.6, 0.8])
        errors.append(sum(abs(p[bins == b].mean() - male[bins == b].mean()) * np.mean(bins == b)
                          for b in np.unique(bins)))
        assert np.mean((p > 0.5) == male) > 0.85
        # Walkers of the training population are rarely flagged (about 2% false alarms).
        assert frame["extrapolation"].mean() <= 0.05
        assert model.population.loo_flag_rate <= 0.06
        # A fresh walker's residual is like a training walker's left out, not like its in-sample
        # residual (which the space was fitted to make small).
        assert 0.85 < np.median(frame["residual_ratio"]) < 1.2
        assert np.median(frame["residual"]) > 1.15 * np.median(
            model.population.residual.training)
    assert min(coverages) > 0.85
    assert 0.91 <= np.mean(coverages) <= 0.98, coverages
    assert max(errors) < 0.1 and np.mean(errors) < 0.08, errors


def test_wrong_units_are_flagged_loudly(trained, tmp_path, caplog):
    walker_set = read_walker_set(trained["new"])
    walkers = list(walker_set)
    scaled = [type(w)(f"{w.walker_id}cm", w.time_s, w.positions / 10) for w in walkers[:1]]
    scaled += [type(w)(f"{w.walker_id}x10", w.time_s, w.positions * 10) for w in walkers[1:2]]
    attributes = pd.DataFrame([{"walker_id": w.walker_id, "sex": pd.NA, "age_years": np.nan,
                                "weight_kg": np.nan, "height_cm": np.nan, "source": "units"}
                               for w in scaled])
    write_walker_set(WalkerSet(attributes, scaled), tmp_path / "units")
    with caplog.at_level(logging.WARNING, logger="analysis.predict"):
        assert _predict(trained, tmp_path / "units", tmp_path / "units.csv")[0] == 0
    frame = pd.read_csv(tmp_path / "units.csv")
    assert frame["extrapolation"].all()
    assert (frame["distance_p"] < 1e-6).all() and (frame["residual_ratio"] > 10).all()
    assert frame["warning"].str.contains("distance .* from the training population").all()
    # The smallest p-values are stated as a bound ("p < 1e-6"), never "p = < 1e-6".
    assert frame["warning"].str.contains("(p < 1e-6; typical about", regex=False).all()
    assert not frame["warning"].str.contains("p = <", regex=False).any()
    flagged = [r for r in caplog.records if "lies outside the training population" in r.message]
    assert len(flagged) == 2 and "its predictions are extrapolations" in flagged[0].message


def test_other_joints_get_the_readers_error(trained, tmp_path, capsys):
    shutil.copytree(trained["new"], tmp_path / "other")
    path = tmp_path / "other" / "w101.csv"
    with gzip.open(tmp_path / "other" / "w101.csv.gz", "rt") as handle:
        text = handle.read()
    (tmp_path / "other" / "w101.csv.gz").unlink()
    path.write_text(text.replace("head_x", "Head_X", 1))
    assert main(["predict", "--axes", str(trained["axes"]), "--walkers", str(tmp_path / "other"),
                 "--out", str(tmp_path / "p.csv")]) == 1
    assert (f"error: {path}, line 1, column 'head_x': missing column; expected time_s then "
            "<joint>_x, _y, _z for the 15 joints in order" in capsys.readouterr().err)
    assert not (tmp_path / "p.csv").exists()


def test_space_file_must_match_the_axes(trained, tmp_path, capsys):
    assert stimuli_main(["fit", str(trained["train"]), "--out", str(tmp_path / "same")]) == 0
    same = tmp_path / "same" / "eigenwalkers.npz"
    status, printed = _predict(trained, trained["new"], tmp_path / "a.csv", "--space", str(same))
    assert status == 0
    # Another set's space is refused.
    assert stimuli_main(["fit", str(trained["new"]), "--out", str(tmp_path / "other"),
                         "--components", "3"]) == 0
    capsys.readouterr()
    assert main(["predict", "--axes", str(trained["axes"]), "--walkers", str(trained["new"]),
                 "--out", str(tmp_path / "b.csv"), "--space",
                 str(tmp_path / "other" / "eigenwalkers.npz")]) == 1
    err = capsys.readouterr().err
    assert "is not the one the axes in" in err and "it has 3 eigenwalkers, not 15" in err
    assert not (tmp_path / "b.csv").exists()
    # A difference far below the tolerance passes; one above it is refused.
    space = EigenwalkerSpace.load(same)
    for size, accepted in ((1e-12, True), (1e-6, False)):
        space.components_ = space.components_.copy()
        space.components_[0, 0] += size
        path = tmp_path / f"nudged{size:g}.npz"
        space.save(path)
        status = main(["predict", "--axes", str(trained["axes"]), "--walkers",
                       str(trained["new"]), "--out", str(tmp_path / f"c{size:g}.csv"), "--space",
                       str(path)])
        assert (status == 0) == accepted
    assert "its eigenwalkers differ by up to 1e-06 (tolerance 1e-08)" in capsys.readouterr().err
    assert main(["predict", "--axes", str(trained["axes"]), "--walkers", str(trained["new"]),
                 "--out", str(tmp_path / "d.csv"), "--space", str(tmp_path / "none.npz")]) == 1
    assert "error: --space " in capsys.readouterr().err


def _edited_axes(trained, tmp_path, change):
    document = json.loads(trained["axes"].read_text())
    change(document)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(document))
    return path


def _drop_population(d):
    d.pop("population")


def _other_space(d):
    d["population"]["space_checksum"] = "0" * 64


def _bad_calibration(d):
    d["axes"][0]["prediction"]["calibration"]["a"] = "x"


def _no_prediction(d):
    for axis in d["axes"]:
        axis.pop("prediction")


def _no_loo(d):
    d["population"]["residual"]["loo"] = []


def _bad_value_range(d):
    d["axes"][1]["prediction"]["value_range"] = [6, 1]


@pytest.mark.parametrize("change, message", [
    (_drop_population, "has no 'population' entry (the training walkers' distances and "
                       "residuals)"),
    (_other_space, "'population' belongs to the space with checksum '0000"),
    (_bad_calibration, "axes[0] ('sex'): 'prediction' calibration 'a' must be a finite number, "
                       "got 'x'"),
    (_no_prediction, "no axis has a 'prediction' entry; make the axes again"),
    (_no_loo, "population residual 'loo' must be a non-empty list of numbers"),
    (_bad_value_range, "axes[1] ('weight_kg'): 'prediction' 'value_range' must be [lowest, "
                       "highest] with lowest < highest, got [6, 1]"),
])
def test_axes_files_that_cannot_predict(trained, tmp_path, capsys, change, message):
    path = _edited_axes(trained, tmp_path, change)
    assert main(["predict", "--axes", str(path), "--walkers", str(trained["new"]), "--out",
                 str(tmp_path / "p.csv")]) == 1
    err = capsys.readouterr().err
    assert f"error: {path}: " in err and message in err
    assert not (tmp_path / "p.csv").exists()


def test_an_axis_without_prediction_data_is_left_out_with_a_warning(trained, tmp_path, caplog):
    path = _edited_axes(trained, tmp_path, lambda d: d["axes"][2].pop("prediction"))
    with caplog.at_level(logging.WARNING):
        model = read_model(path)
    assert [a.name for a in model.axes] == ["sex", "weight_kg"]
    assert "axes[2] ('age_years') has no 'prediction' entry; it is left out" in caplog.text


def test_refusals(trained, tmp_path, capsys):
    new, out = trained["new"], tmp_path / "p.csv"
    cases = []
    out.write_text("earlier results\n")
    cases.append((["--axes", str(trained["axes"]), "--walkers", str(new), "--out", str(out)],
                  f"error: {out} already exists; a predictions file is never overwritten"))
    cases.append((["--axes", str(tmp_path / "none.json"), "--walkers", str(new), "--out",
                   str(tmp_path / "q.csv")], "none.json: no such axes file"))
    (tmp_path / "corrupt.json").write_text('{"format": "eigenwalkers-axes", ')
    cases.append((["--axes", str(tmp_path / "corrupt.json"), "--walkers", str(new), "--out",
                   str(tmp_path / "q.csv")], "corrupt.json: cannot be read as a JSON file"))
    cases.append((["--axes", str(trained["axes"]), "--walkers", str(new), "--out",
                   str(new / "p.csv")], "lies inside the input folder"))
    cases.append((["--axes", str(trained["axes"]), "--walkers", str(new), "--out",
                   str(tmp_path)], "is a folder; give the name of a new file in it"))
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "walkers.csv").write_text(
        "walker_id,sex,age_years,weight_kg,height_cm,source\n")
    cases.append((["--axes", str(trained["axes"]), "--walkers", str(tmp_path / "empty"), "--out",
                   str(tmp_path / "q.csv")], "walkers.csv, line 2: no walkers listed"))
    cases.append((["--axes", str(trained["axes"]), "--walkers", str(tmp_path / "nowhere"),
                   "--out", str(tmp_path / "q.csv")], "nowhere: is not a folder"))
    for argv, message in cases:
        assert main(["predict", *argv]) == 1, message
        assert message in capsys.readouterr().err
    assert out.read_text() == "earlier results\n"
    assert not (tmp_path / "q.csv").exists() and not (new / "p.csv").exists()
    with pytest.raises(SystemExit):
        main(["predict", "--axes", str(trained["axes"]), "--walkers", str(new), "--out",
              str(tmp_path / "q.csv"), "--flag-p", "2"])
    assert "expected a probability in (0, 1), got 2" in capsys.readouterr().err


def test_walker_too_short_to_linearise(trained, tmp_path, capsys):
    walker = make_recording(random_coefficients(np.random.default_rng(1)), 0.9, 0.5,
                            walker_id="short")
    attributes = pd.DataFrame([{"walker_id": "short", "sex": "male", "age_years": 30.0,
                                "weight_kg": 70.0, "height_cm": 170.0, "source": "x"}])
    write_walker_set(WalkerSet(attributes, [walker]), tmp_path / "short")
    assert main(["predict", "--axes", str(trained["axes"]), "--walkers", str(tmp_path / "short"),
                 "--out", str(tmp_path / "p.csv")]) == 1
    err = capsys.readouterr().err
    assert "Walker 'short' of" in err and "cannot be linearised" in err


def test_run_with_predict_writes_the_csv_and_a_report_section(trained, tmp_path):
    out = tmp_path / "run"
    status, printed = _quiet(["run", "--walkers", str(trained["train"]), "--out", str(out),
                              "--permutations", "0", "--no-animations", "--predict",
                              str(trained["new"])])
    assert status == 0
    assert "no ratings: attribute axes only" in printed
    assert "predicted 5 walkers of" in printed and "P(sex=male)" in printed
    in_run = pd.read_csv(out / "predictions.csv")
    assert _predict(trained, trained["new"], tmp_path / "alone.csv")[0] == 0
    pd.testing.assert_frame_equal(in_run, pd.read_csv(tmp_path / "alone.csv"))
    assert (out / "figures" / "predicted_walkers.png").is_file()
    report = (out / "report.html").read_text()
    order = ["1. Axes", "4. Predicted walkers", "5. The eigenwalker space", "6. The data",
             "No ratings: an analysis", "7. Settings"]
    positions = [report.index(h) for h in order]
    assert positions == sorted(positions)
    for walker_id in in_run["walker_id"]:
        assert f"<h3>{walker_id}</h3>" in report
    assert "P(male) = " in report and "95% interval" in report
    assert "weight_kg 95.1%" in report  # the interval's coverage, (79 - 2) / 81
    raw = json.loads((out / "axes.json").read_text())
    assert raw["version"] == 1 and raw["linearisation"]["band_hz"] == [0.4, 3.0]
    assert len(raw["population"]["distance"]["loo"]) == 80


def test_run_without_ratings_needs_attribute_axes(trained, tmp_path, capsys):
    walker_set = read_walker_set(trained["new"])
    attributes = walker_set.attributes.copy()
    attributes[["age_years", "weight_kg"]] = np.nan
    attributes["sex"] = "female"
    write_walker_set(WalkerSet(attributes, list(walker_set)), tmp_path / "bare")
    for extra in ([], ["--predict", str(trained["new"])]):
        assert main(["run", "--walkers", str(tmp_path / "bare"), "--out", str(tmp_path / "out"),
                     "--components", "2", "--no-figures", *extra]) == 1
        assert ("error: Without --ratings only the attribute axes of walkers.csv are fitted, and "
                "none could be (sex: all 5 walkers with a value have the same sex; weight_kg: no "
                "walker has a value; age_years: no walker has a value)"
                in capsys.readouterr().err)
        assert not (tmp_path / "out").exists()


def test_run_predict_needs_axes(small_set_dir, small_set, trained, tmp_path, capsys):
    ratings = tmp_path / "ratings"
    simulate_study(ratings, small_set.ids, {"happy:sad": np.linspace(-1, 1, 8)},
                   observers_per_scale=2, simulated=False)
    # 6 eigenwalkers need 9 walkers per axis; the set has 8, so no axis can be fitted.
    assert main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
                 str(tmp_path / "out"), "--components", "6", "--no-figures", "--permutations", "0",
                 "--predict", str(trained["new"])]) == 1
    err = capsys.readouterr().err
    assert ("error: --predict needs axes, but none could be fitted (happy: A discriminant over 6 "
            "components needs at least 9 walkers" in err)
    assert not (tmp_path / "out").exists()


def test_one_walker_is_counted_in_the_singular(trained, tmp_path):
    one = read_walker_set(trained["new"])
    walker = next(iter(one))
    write_walker_set(WalkerSet(one.attributes.iloc[:1], [walker]), tmp_path / "one")
    status, printed = _predict(trained, tmp_path / "one", tmp_path / "one.csv")
    assert status == 0
    assert "\n1 walker predicted with 3 axes of " in printed and "1 walkers" not in printed


def test_prediction_figure_shows_the_residual_in_the_tables_ratio(trained, tmp_path, monkeypatch):
    """The map's vertical axis is the residual in multiples of the training walkers' median, the
    `residual ×` of the tables, not raw vector units."""
    from analysis import figures

    model = trained["analysis"].prediction_model()
    frame = predict_walkers(model, read_walker_set(trained["new"]))
    drawn = {}
    monkeypatch.setattr(figures, "_save", lambda figure, path: drawn.setdefault("figure", figure))
    figures.population_map(model.population, frame, tmp_path / "map.png")
    axes = drawn["figure"].axes[0]
    assert "median" in axes.get_ylabel()
    predicted = axes.collections[1].get_offsets()[:, 1]
    np.testing.assert_allclose(np.sort(predicted), np.sort(frame["residual_ratio"]), rtol=1e-12)
