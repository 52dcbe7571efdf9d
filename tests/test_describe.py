"""Axis descriptions measure changes against the walkers' own differences (analysis.describe).

A change smaller than a quarter of the training walkers' SD of a feature "hardly changes", an
extremum at the mean is named only when it stands out by that much, and a phase is not compared
at an α where its harmonic's amplitude is within one between-walker SD of zero.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.describe import (
    NEAR_ZERO,
    SMALL_CHANGE,
    describe_axis,
    feature_sentence,
    feature_spread,
    gait_features,
    phase_amplitudes,
)
from analysis.discriminant import make_axis
from stimuli.axes import Axis
from stimuli.skeleton import JOINT_INDEX
from stimuli.space import EigenwalkerSpace
from stimuli.testing import example_coefficients
from stimuli.vector import make_vector


def _with_obliquity(sin_mm: float, cos_mm: float, *, sway_mm: float = 25.0) -> np.ndarray:
    """The example walker with a pelvic obliquity (right − left hip height) of
    sin_mm sin ωt + cos_mm cos ωt, and its hips swaying sway_mm sin ωt sideways."""
    coefficients = example_coefficients().copy()
    for joint, sign in (("r_hip", 0.5), ("l_hip", -0.5)):
        coefficients[1, JOINT_INDEX[joint], 2] = sign * sin_mm
        coefficients[2, JOINT_INDEX[joint], 2] = sign * cos_mm
        coefficients[1, JOINT_INDEX[joint], 0] = sway_mm
    return make_vector(coefficients, 0.9)


def test_feature_spread_is_the_walkers_sd():
    rng = np.random.default_rng(3)
    amplitudes = rng.uniform(5, 25, 12)
    phases = rng.uniform(-30, 30, 12)  # around 0°: the circular SD must not see a wrap at 360°
    vectors = np.array([_with_obliquity(a * math.sin(math.radians(p)), a * math.cos(math.radians(p)),
                                        sway_mm=10 + i) for i, (a, p) in enumerate(zip(amplitudes,
                                                                                       phases))])
    spread = feature_spread(vectors)
    assert spread["hip_obliquity_mm"] == pytest.approx(np.std(amplitudes, ddof=1), rel=1e-9)
    assert spread["hip_lateral_fundamental_mm"] == pytest.approx(np.std(10 + np.arange(12.0),
                                                                        ddof=1), rel=1e-9)
    resultant = abs(np.mean(np.exp(1j * np.radians(phases))))
    assert spread["vertical_hip_phase_deg"] == pytest.approx(
        math.degrees(math.sqrt(-2 * math.log(resultant))), rel=1e-9)
    assert spread["vertical_hip_phase_deg"] < 25  # not the ~180° of a linear SD across 0°/360°
    features = [gait_features(v) for v in vectors]
    assert spread["shoulder_width_mm"] == pytest.approx(
        np.std([f["shoulder_width_mm"] for f in features], ddof=1), abs=1e-9)
    assert phase_amplitudes(vectors[0])["hip_obliquity_mm"] == pytest.approx(amplitudes[0])
    with pytest.raises(ValueError, match="feature_spread needs at least 2 walkers, got 1"):
        feature_spread(vectors[:1])


def test_small_changes_are_measured_against_the_walkers_sd():
    # The age axis of the default set: a ratio of 1.952, 1.941, 1.945 is not "smallest at the
    # mean" when the walkers' ratios differ by an SD of 0.209; without that SD, it was.
    assert "smallest at the mean walker" in feature_sentence("Ratio", "", 1.952, 1.945, mid=1.941)
    assert feature_sentence("Ratio", "", 1.952, 1.945, mid=1.941, sd=0.209) == (
        "Ratio hardly changes: 1.95 at −3 SD, 1.95 at +3 SD (0.03 between-walker SD).")
    # An extremum that stands out by a quarter of the SD is named.
    sd = 4.0
    dip = SMALL_CHANGE * sd
    assert "smallest at the mean" in feature_sentence("Bounce", "mm", 16.0, 16.0, mid=16.0 - dip,
                                                      sd=sd)
    assert "smallest" not in feature_sentence("Bounce", "mm", 16.0, 16.0, mid=16.0 - 0.9 * dip,
                                              sd=sd)
    # A change of 12 mm in height is nothing against walkers who differ by 86 mm, but 12 mm of
    # shoulder width is a third of their SD of 31 mm.
    assert feature_sentence("Height", "mm", 1449.0, 1437.0, sd=86.3).startswith(
        "Height hardly changes: 1449 mm at −3 SD, 1437 mm at +3 SD (0.14 between-walker SD)")
    assert feature_sentence("Shoulder width", "mm", 357.0, 369.0, sd=31.4) == (
        "Shoulder width rises from 357 mm at −3 SD to 369 mm at +3 SD (+3%, 0.38 between-walker "
        "SD).")
    # Without an SD (or with 0) the old relative rule: under 1% hardly changes.
    assert feature_sentence("Ratio", "", 1.96, 1.93, sd=0.209).startswith("Ratio hardly changes")
    assert feature_sentence("Ratio", "", 1.96, 1.93) == (
        "Ratio falls from 1.96 at −3 SD to 1.93 at +3 SD (-2%).")
    assert feature_sentence("Ratio", "", 1.96, 1.93, sd=0.0).startswith("Ratio falls")
    assert feature_sentence("Height", "mm", 1449.0, 1437.0).startswith("Height hardly changes")


def test_a_phase_is_not_compared_where_its_amplitude_is_near_zero():
    kwargs = {"phase": True, "sd": 9.0, "amplitude_words": "the pelvic obliquity"}
    # The sex axis of the default set: 36 mm of obliquity at -3 SD, 6.4 mm at +3 SD, against an
    # SD of 6.9 mm: the 180° "shift" is that of a harmonic that has all but vanished.
    text = feature_sentence("Vertical hip phase", "°", 132.0, 311.0, amplitudes=(36.2, 6.36),
                            amplitude_sd=6.89, **kwargs)
    assert text == ("Vertical hip phase: peaks at 132° of the cycle at −3 SD; at +3 SD the pelvic "
                    "obliquity is only 6.36 mm, less than 1 between-walker SD (6.89 mm), so its "
                    "phase there (311°) is not meaningful and no shift is given (0° = right ankle "
                    "furthest forward).")
    assert "shift of" not in text
    text = feature_sentence("Vertical hip phase", "°", 132.0, 311.0, amplitudes=(1.0, 36.2),
                            amplitude_sd=6.89, **kwargs)
    assert text.startswith("Vertical hip phase: peaks at 311° of the cycle at +3 SD; at −3 SD")
    text = feature_sentence("Vertical hip phase", "°", 132.0, 311.0, amplitudes=(1.2, 0.66),
                            amplitude_sd=6.89, **kwargs)
    assert text == ("Vertical hip phase: not meaningful along this axis: the pelvic obliquity is "
                    "only 1.20 mm at −3 SD and 0.660 mm at +3 SD, less than 1 between-walker SD "
                    "(6.89 mm).")
    # With both amplitudes above the bound the shift is given, in the walkers' SDs too...
    at_bound = NEAR_ZERO * 6.89
    assert feature_sentence("Vertical hip phase", "°", 132.0, 311.0, amplitudes=(36.2, at_bound),
                            amplitude_sd=6.89, **kwargs) == (
        "Vertical hip phase: peaks at 132° of the cycle at −3 SD and at 311° at +3 SD (a shift "
        "of +179°, 19.89 between-walker SD; 0° = right ankle furthest forward).")
    # ... and a shift under a quarter of the walkers' circular SD hardly changes.
    assert feature_sentence("Vertical hip phase", "°", 132.0, 134.0, amplitudes=(15.0, 15.0),
                            amplitude_sd=6.89, **kwargs).startswith(
        "Vertical hip phase hardly changes: peaks at 132° of the cycle at −3 SD and at 134° at +3 "
        "SD (a shift of +2°, 0.22 between-walker SD;")


def test_describe_axis_of_a_reversing_obliquity_with_and_without_the_walkers_spread():
    """An axis that turns 10 mm of obliquity at 0° into 20 mm at 180° at +3 SD (through zero at
    +1 SD): compared with walkers whose obliquity varies by 5 mm the reversal is real at both
    ends; by 30 mm, +3 SD's 20 mm is within one SD of zero and its phase is not compared."""
    mean = _with_obliquity(0.0, 10.0)
    direction = _with_obliquity(0.0, -10.0) - mean
    sd = float(np.linalg.norm(direction)) / 2
    direction /= np.linalg.norm(direction)
    space = EigenwalkerSpace(1)
    space.mean_, space.components_ = mean, direction[None, :]
    axis = Axis("hips", "rating", "t", "u", np.ones(1), 0.0, direction, sd)
    spread = feature_spread(np.array([_with_obliquity(0.0, c) for c in (4.0, 10.0, 16.0)]))
    assert spread["hip_obliquity_mm"] == pytest.approx(6.0)

    def phase(spread_):
        features = {f["name"]: f for f in describe_axis(space, axis, spread=spread_)["features"]}
        return features["vertical_hip_phase_deg"]

    narrow = phase(spread)
    np.testing.assert_allclose(narrow["amplitudes"], [40.0, 10.0, 20.0], rtol=1e-9)
    assert narrow["amplitude_walker_sd"] == pytest.approx(6.0)
    assert "a shift of -180°" in narrow["sentence"]
    wide = phase({**spread, "hip_obliquity_mm": 30.0})
    assert "at +3 SD the pelvic obliquity is only 20.0 mm, less than 1 between-walker SD (30.0 mm)" \
        in wide["sentence"] and "shift of" not in wide["sentence"]
    assert "walker_sd" not in phase(None) and "a shift of -180°" in phase(None)["sentence"]


def test_the_default_sex_axis_reports_no_reversed_obliquity(default_set):
    """The default population's women tilt their hips far more than its men (an effect planted
    from the lab's sex axis); at +3 SD along the sex axis the obliquity has all but vanished, so
    the description does not report the 180° turn of its phase that the linear axis makes."""
    from stimuli.linear import fit_walkers

    vectors = np.array([w.vector for w in fit_walkers(default_set)])
    space = EigenwalkerSpace(15).fit(vectors, walker_ids=default_set.ids)
    sex = np.where(default_set.attributes["sex"] == "male", 1.0, -1.0)
    axis, _ = make_axis(space, space.scores_, sex, name="sex", kind="attribute", target_text="t",
                        unit="u", binary=True, n_permutations=0)
    spread = feature_spread(vectors)
    for direction in ("filter", "pattern"):
        features = {f["name"]: f for f in describe_axis(space, axis, direction=direction,
                                                        spread=spread)["features"]}
        phase = features["vertical_hip_phase_deg"]
        assert phase["amplitudes"][2] < spread["hip_obliquity_mm"], direction
        assert "not meaningful" in phase["sentence"] and "shift of" not in phase["sentence"]
        # The lateral hip motion keeps its amplitude, and its (small) shift is reported.
        assert "a shift of" in features["hip_phase_deg"]["sentence"]
