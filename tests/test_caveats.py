"""What the analysis says before a figure is trusted (analysis.caveats): the overfitting warning on
few subjects, the headline and why, the majority base rate, axes without a reliable signal, and a
large r that its p-value contradicts; and the render command's leading changes of an axis."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis.caveats import (
    disagreement_note,
    largest_safe_k,
    more_components_notes,
    overfitting_warning,
    prediction_range_note,
    unstable_note,
    weak_axis_note,
)
from analysis.cli import main
from stimuli.axes import leading_changes, read_axes
from stimuli.records import AxisMetrics, CrossValidation
from stimuli.testing import make_recording, random_coefficients
from stimuli.walkerset import WalkerSet, write_walker_set

WALKS = (11, 6, 4, 3, 2, 2, 1, 1)  # 30 walks of 8 subjects, 11 of one, as the CMU trial


@pytest.fixture(scope="module")
def few_subjects(tmp_path_factory):
    """30 walks of 8 subjects whose sex, age and weight are made up per subject (no signal)."""
    rng = np.random.default_rng(21)
    walkers, rows = [], []
    for person, n in enumerate(WALKS):
        own = random_coefficients(rng)
        sex = ("female", "male")[person % 3 != 0]
        age, weight = float(rng.integers(20, 60)), float(rng.integers(55, 90))
        for walk in range(n):
            wid = f"{person + 1:02d}_{walk + 1:02d}"
            walkers.append(make_recording(own + rng.normal(0, 2.0, own.shape), 0.9 + 0.02 * person,
                                          4, noise_mm=1.0, rng=rng, walker_id=wid,
                                          start_phase=rng.uniform(0, 2 * math.pi)))
            rows.append({"walker_id": wid, "sex": sex, "age_years": age, "weight_kg": weight,
                         "height_cm": 170.0, "source": "lab", "subject": f"{person + 1:02d}"})
    folder = tmp_path_factory.mktemp("few") / "walkers"
    write_walker_set(WalkerSet(pd.DataFrame(rows), walkers), folder)
    return folder, pd.DataFrame(rows)


@pytest.fixture(scope="module")
def analysed(few_subjects, tmp_path_factory):
    import io
    from contextlib import redirect_stdout

    out = tmp_path_factory.mktemp("few_out") / "out"
    printed = io.StringIO()
    with redirect_stdout(printed):
        assert main(["run", "--walkers", str(few_subjects[0]), "--out", str(out), "--groups",
                     "subject", "--permutations", "200", "--no-figures"]) == 0
    return out, printed.getvalue()


def test_the_rule_and_its_warning():
    assert largest_safe_k(30) == 10 and largest_safe_k(30, 8) == 6 and largest_safe_k(2, 2) == 0
    assert overfitting_warning(10, 30) is None and overfitting_warning(6, 30, 8, "subject") is None
    warning = overfitting_warning(15, 30, 8, "subject")
    assert warning.startswith("Likely overfitting: 15 eigenwalkers are many against 30 walkers "
                              "(the rule: k ≤ n/3 = 10) and 8 independent subjects (the rule: "
                              "k ≤ groups − 2 = 6).")
    assert "a smaller --components (at most 6 by this rule)" in warning
    assert "k_sensitivity.png" in warning
    assert "against 30 walkers" not in overfitting_warning(8, 30, 8, "subject")


def test_few_subjects_are_warned_about_in_the_cli_and_the_report(analysed):
    out, printed = analysed
    assert ("WARNING: Likely overfitting: 15 eigenwalkers are many against 30 walkers (the rule: "
            "k ≤ n/3 = 10) and 8 independent subjects") in printed
    report = (out / "report.html").read_text(encoding="utf-8")
    assert report.index("Likely overfitting") < report.index("1. Axes")
    assert report.count("Likely overfitting") == 2  # at the top and above the axes' table
    # the in-sample R² is labelled as such, beside the headline figure, in both
    header = next(line for line in printed.splitlines() if line.startswith("axis "))
    assert "in-sample R²  headline: leave-one-subject-out" in header
    assert "<th>in-sample R²</th><th class=text>leave-one-subject-out</th>" in report
    assert "The headline figure is the leave-one-subject-out one" in printed
    assert "The headline figure is the leave-one-subject-out one" in report


def test_base_rate_is_the_majority_share_by_hand(analysed, few_subjects):
    out, printed = analysed
    table = few_subjects[1]
    majority = max((table["sex"] == "male").mean(), (table["sex"] == "female").mean())
    sex = read_axes(out / "axes.json")["sex"].metrics
    assert sex.base_rate == pytest.approx(majority, abs=1e-12)
    line = next(line for line in printed.splitlines() if line.startswith("sex "))
    assert f"{100 * majority:.1f}%" in line.split()
    report = (out / "report.html").read_text(encoding="utf-8")
    assert f"majority {100 * majority:.1f}%" in report


def test_axes_without_signal_are_marked(analysed):
    out, printed = analysed
    metrics = {a.name: a.metrics for a in read_axes(out / "axes.json").axes}
    weak = [name for name, m in metrics.items() if m.weakness()]
    assert weak  # made-up attributes: at least one has no signal
    for name in weak:
        line = next(line for line in printed.splitlines() if line.startswith(f"{name} "))
        assert line.endswith(metrics[name].weakness_label().upper())
        assert f"  {name}: No reliable signal: " in printed
    report = (out / "report.html").read_text(encoding="utf-8")
    assert (report.count("<b class=bad>n.s.</b>") + report.count("<b class=bad>at chance</b>")
            == len(weak))
    assert report.count("they are not evidence of an effect") == len(weak)


def _metrics(value, p, *, accuracy=False, target_mean=0.0, groups=8):
    folds = (CrossValidation("walker", None, "fixed", 30, 0.9, 0.5),
             CrossValidation("group", "subject", "fixed", groups, None if accuracy else value,
                             0.1, value if accuracy else None))
    return AxisMetrics(n_walkers=30, loo_r=0.9, loo_accuracy=0.9 if accuracy else None,
                       permutation_p=p, n_permutations=1000, target_mean=target_mean,
                       validation=folds, groups="subject")


def test_weakness_and_disagreement_sentences():
    # weight: r = +0.65 with p = 0.597 (the trial's figures)
    weight = _metrics(0.65, 0.597)
    assert weight.headline_text() == "leave-one-subject-out r = +0.65, p = 0.597"
    assert weight.weakness() == "not significant (p = 0.597, not below 0.05)"
    assert disagreement_note(weight) == (
        "r = +0.65 looks like a signal, but p = 0.597: the figure pools 30 walkers from only 8 "
        "independent subjects, and with so few independent units a figure this large arises by "
        "chance often; the p-value, from targets permuted across groups, is the honest one.")
    # sex refitted below the base rate of 60%: at chance
    sex = _metrics(0.467, 0.2, accuracy=True, target_mean=0.2)
    assert sex.base_rate == pytest.approx(0.6)
    assert "leave-one-subject-out at chance (46.7% correct, no better than always guessing the " \
           "majority, 60.0%)" in sex.weakness()
    assert disagreement_note(sex) is None
    assert sex.headline_text() == ("leave-one-subject-out 46.7% correct (majority 60.0%), "
                                   "p = 0.2")
    # a strongly negative r: at chance, and why
    age = _metrics(-0.39, 0.98)
    note = weak_axis_note(age)
    assert "leave-one-subject-out at chance (r = -0.39, not above 0)" in note
    assert "regresses the other way" in note
    # a real axis: nothing to say
    good = _metrics(0.6, 0.001)
    assert good.weakness() is None and weak_axis_note(good) is None
    assert disagreement_note(good) is None


def test_leading_changes_rank_by_walker_sd():
    description = {"alphas": [-3.0, 0.0, 3.0], "features": [
        {"label": "Height", "unit": "mm", "values": [1500.0, 1560.0, 1620.0], "walker_sd": 60.0},
        {"label": "Sway", "unit": "mm", "values": [20.0, 25.0, 31.0], "walker_sd": 2.0},
        {"label": "Phase", "unit": "°", "values": [10.0, 90.0, 170.0], "walker_sd": 1.0},
        {"label": "Ratio", "unit": "", "values": [1.3, 1.31, 1.32], "walker_sd": 0.1}]}
    assert leading_changes(description, 2.0, n=2) == (
        "at +3 SD: Sway 31.0 mm (mean 25.0; +3.0 walker SD); Height 1620 mm (mean 1560; "
        "+1.0 walker SD)")
    assert leading_changes(description, -1.0, n=1) == "at -3 SD: Sway 20.0 mm (mean 25.0; " \
                                                       "-2.5 walker SD)"
    assert leading_changes(description, 0.0) == "" and leading_changes({}, 1.0) == ""
    assert leading_changes(description, 1.0, n=1, unit="BMWalker.js units").startswith(
        "at +3 BMWalker.js units: Sway 31.0 mm")


def test_predictions_far_outside_the_observed_values_are_noted():
    weight = _metrics(0.3, 0.7)
    target = np.array([55.0, 60.0, 70.0, 90.0])
    note = prediction_range_note(weight, np.array([8.0, 60.0, 70.0, 118.0]), target, "kg")
    assert note == ("The leave-one-subject-out predictions run from 8 to 118 kg, against 55 to 90 "
                    "kg observed: held-out walkers are predicted far outside anything seen, a sign "
                    "that the axis fits noise (fewer eigenwalkers may help).")
    # within half the range (35 kg) past either end: nothing to say
    assert prediction_range_note(weight, np.array([40.0, 107.0]), target, "kg") is None
    assert prediction_range_note(_metrics(0.6, 0.2, accuracy=True), np.array([-9.0, 9.0]),
                                 np.array([-1.0, 1.0])) is None


def test_the_cli_notes_wild_predictions(analysed):
    _, printed = analysed
    notes = [line for line in printed.splitlines() if line.startswith("  ")]
    assert any("predictions run from" in line and "observed" in line for line in notes)


def test_fixed_and_refitted_far_apart_are_noted():
    folds = (CrossValidation("group", "subject", "fixed", 8, -0.02, -0.3),
             CrossValidation("group", "subject", "refitted", 8, 0.82, 0.4))
    nervous = AxisMetrics(n_walkers=30, validation=folds, groups="subject")
    assert unstable_note(nervous) == (
        "The leave-one-subject-out figure is r = -0.02 in the space of all walkers but r = +0.82 "
        "with the space refitted: the axis depends on which walkers shape the eigenwalkers, and "
        "neither figure is stable.")
    close = AxisMetrics(validation=(folds[0], CrossValidation("group", "subject", "refitted", 8,
                                                              0.2, 0.0)))
    assert unstable_note(close) is None


def test_the_rule_with_two_groups_or_fewer_allows_no_k():
    warning = overfitting_warning(1, 30, 2, "subject")
    assert warning is not None and "(the rule: k ≤ groups − 2 = 0)" in warning
    assert "No number of eigenwalkers passes this rule: record more independent subjects" in warning
    assert "at most" not in warning


def test_a_significant_fit_at_chance_is_not_called_not_significant():
    metrics = _metrics(-0.05, 0.004)
    assert metrics.weakness_label() == "at chance"
    assert _metrics(0.5, 0.4).weakness_label() == "not significant"
    assert _metrics(0.5, 0.001).weakness_label() is None


def test_the_disagreement_sentence_without_groups_names_walkers_once():
    metrics = AxisMetrics(n_walkers=40, loo_r=0.35, permutation_p=0.08, n_permutations=1000,
                          validation=(CrossValidation("walker", None, "fixed", 40, 0.35, 0.1),))
    note = disagreement_note(metrics)
    assert note.startswith("r = +0.35 looks like a signal, but p = 0.08: with 40 walkers")
    assert "independent" not in note and "from 40 walkers" not in note


def test_an_axis_fitted_to_fewer_walkers_is_checked_against_its_own(few_subjects, tmp_path):
    import io
    from contextlib import redirect_stdout

    folder, table = few_subjects
    known = table.copy()
    known.loc[:10, "age_years"] = np.nan  # age unknown for subject 01's 11 walks: known for 19
    walkers = tmp_path / "walkers"
    from stimuli.walkerset import read_walker_set

    original = read_walker_set(folder)
    write_walker_set(WalkerSet(known, [original[w] for w in original.ids]), walkers)
    printed = io.StringIO()
    with redirect_stdout(printed):
        assert main(["run", "--walkers", str(walkers), "--out", str(tmp_path / "out"),
                     "--components", "7", "--permutations", "20", "--no-figures"]) == 0
    text = printed.getvalue()
    assert "Axis age_years, fitted to 19 walkers: Likely overfitting: 7 eigenwalkers are many " \
           "against 19 walkers (the rule: k ≤ n/3 = 6)" in text
    assert "Axis weight_kg" not in text  # fitted to all 30: 7 ≤ 10


def _sensitivity(axis: str, figure: str, values: dict[int, float]) -> pd.DataFrame:
    return pd.DataFrame([{"axis": axis, "k": k, "validation": "leave-one-out", "figure": figure,
                          "value": v, "chosen": k == 15} for k, v in values.items()])


def test_a_figure_that_rises_past_the_chosen_k_is_noted():
    """800 walkers, k = 15: nervous r 0.64 → 0.80 at k = 40 (what a new user saw) is noted;
    a rise only beyond the overfitting rule's k ≤ n/3, or by at most 0.1, is not."""
    rising = {15: 0.64, 20: 0.70, 30: 0.75, 40: 0.80}
    table = pd.concat([_sensitivity("nervous", "r", rising),
                       _sensitivity("sex", "accuracy", {15: 0.85, 25: 0.90, 40: 0.95}),
                       _sensitivity("happy", "r", {15: 0.71, 40: 0.79})])
    notes = more_components_notes(table, 15, 800)
    assert notes == [
        "Axis nervous: its leave-one-out r is 0.64 at the chosen k = 15 but 0.80 at k = 40, "
        "which the overfitting rule still allows (k ≤ 266): 15 eigenwalkers may be too few for "
        "this set. See the k-sensitivity figure; a k picked from that curve makes its figure "
        "optimistic, so fix k on other grounds (e.g. --components 0.9 for 90% of the variance) "
        "or confirm it on new walkers."]
    # 80 walkers: k ≤ 26, so the rise at 30 and 40 does not count; 0.70 − 0.64 ≤ 0.1
    assert more_components_notes(table, 15, 80) == []
    # accuracies as percentages; groups limit k too (G − 2)
    sex = _sensitivity("sex", "accuracy", {15: 0.70, 18: 0.85, 30: 0.95})
    assert more_components_notes(sex, 15, 800, n_groups=20) == [
        "Axis sex: its leave-one-out accuracy is 70% at the chosen k = 15 but 85% at k = 18, "
        "which the overfitting rule still allows (k ≤ 18): 15 eigenwalkers may be too few for "
        "this set. See the k-sensitivity figure; a k picked from that curve makes its figure "
        "optimistic, so fix k on other grounds (e.g. --components 0.9 for 90% of the variance) "
        "or confirm it on new walkers."]
    # per axis: nervous rated for all 800, an attribute known for 36 walkers only (k ≤ 12)
    both = pd.concat([_sensitivity("nervous", "r", rising),
                      _sensitivity("age", "r", {15: -0.12, 16: 0.14})])
    assert [n.split(":")[0] for n in more_components_notes(
        both, 15, {"nervous": 800, "age": 36})] == ["Axis nervous"]
    # groups too: 10 subjects allow k ≤ 8 for nervous; 300 leave age's k ≤ 266 as without them
    assert more_components_notes(both, 15, 800, n_groups={"nervous": 10, "age": 300}) == \
        more_components_notes(both.query("axis == 'age'"), 15, 800)
    assert more_components_notes(pd.DataFrame(), 15, 800) == []
    assert more_components_notes(_sensitivity("x", "r", {15: float("nan"), 20: 0.9}), 15,
                                 800) == []
