"""import bmwalker: BMWalker.js's layout read, converted to this project's conventions and written
as axes that reproduce the file's numbers exactly; malformed files refused with clear messages.

The file is made up here (random numbers in BMWalker.js's layout); no BMWalker.js data is used.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from stimuli.axes import read_axes, synthesize
from stimuli.cli import main
from stimuli.importers import MocapImportError
from stimuli.importers.bmwalker import (
    ARRAYS,
    JS_ARRAYS,
    MARKER_JOINTS,
    bmwalker_axes,
    convert_bmwalker,
    read_bmwalker,
)
from stimuli.skeleton import JOINT_INDEX as J
from stimuli.vector import make_vector, split_vector
from stimuli.walkerset import read_walker_set

PERIOD = 126.0
D_PERIOD = {"body_structure_axis": -0.9, "weight_axis": 1.6, "nervous_axis": -2.0,
            "happy_axis": -1.5}
NAMES = {"body_structure_axis": "sex", "weight_axis": "weight", "nervous_axis": "nervous",
         "happy_axis": "happy"}
DELTA = 2.2  # the made-up file's time origin lies 2.2 rad of phase after ours


def _to_lab(ours: np.ndarray, pelvis_shift=(0.0, 0.0)) -> np.ndarray:
    """Our coefficients (5, 15, 3) written in the lab's layout (5 blocks × 46), by hand: lab
    phase θ_L = θ + DELTA, markers in the lab's order, forward = y, lateral = −x, vertical = z."""
    lab = np.zeros((5, 46))
    for k, (s, c) in ((1, (1, 2)), (2, (3, 4))):
        sin_term, cos_term = ours[s].copy(), ours[c].copy()
        ours = ours.copy()
        ours[s] = sin_term * math.cos(k * DELTA) + cos_term * math.sin(k * DELTA)
        ours[c] = cos_term * math.cos(k * DELTA) - sin_term * math.sin(k * DELTA)
    for marker, joint in enumerate(MARKER_JOINTS):
        x, y, z = ours[:, J[joint]].T
        lab[:, marker] = y
        lab[:, 15 + marker] = -x
        lab[:, 30 + marker] = z
    lab[0, :15] += pelvis_shift[0]  # the whole figure shifted: forward
    lab[0, 15:30] += pelvis_shift[1]  # and sideways
    return lab


@pytest.fixture(scope="module")
def made_up():
    """A made-up model in our conventions and the same numbers in BMWalker.js's layout."""
    rng = np.random.default_rng(7)
    mean = np.zeros((5, 15, 3))
    mean[0] = rng.normal(0, 200, (15, 3))
    mean[0, J["pelvis"], :2] = 0.0
    mean[1:] = rng.normal(0, 30, (4, 15, 3))
    mean[1, J["r_ankle"], 1], mean[2, J["r_ankle"], 1] = 0.0, 300.0
    mean[1, J["l_ankle"], 1], mean[2, J["l_ankle"], 1] = 0.0, -300.0
    axes = {}
    arrays = {"mean_walker": _to_lab(mean, (17.8, 3.0))}
    arrays["mean_walker"][0, 45] = PERIOD
    arrays["mean_walker"][2, 45] = 11.3  # speed, mm per frame
    for name, d_period in D_PERIOD.items():
        axis = rng.normal(0, 5, (5, 15, 3))
        shift = rng.normal(0, 2, 2)
        centred = axis.copy()
        centred[0, :, :2] -= axis[0, J["pelvis"], :2]
        axes[NAMES[name]] = centred
        arrays[name] = _to_lab(axis)
        arrays[name][0, :15] += shift[0]  # an axis that shifts the whole figure: removed
        arrays[name][0, 15:30] += shift[1]
        arrays[name][0, 45] = d_period
    flat = {name: [float(v) for v in array.ravel()] for name, array in arrays.items()}
    return mean, axes, flat


def _js(arrays: dict) -> str:
    parts = ["// BMWalker.js (made up for a test)\nclass BMWData {\n  constructor() {\n"
             "    this.meanwalker = [];\n"]
    for name, values in arrays.items():
        target = "this." + JS_ARRAYS[name]
        body = ",\n      ".join(repr(v) for v in values)
        parts.append(f"    {target} = new Array(\n      {body}\n    );\n")
        if name == "mean_walker":
            parts.append("    this.meanwalker[1] = new Array(\n      1, 2, 3 // the cat\n    );\n")
    parts.append("  }\n}\n")
    return "".join(parts)


@pytest.fixture(params=["json", "js"])
def file(request, tmp_path, made_up):
    _, _, arrays = made_up
    if request.param == "json":
        path = tmp_path / "bml.json"
        path.write_text(json.dumps(arrays))
    else:
        path = tmp_path / "bmwalker.js"
        path.write_text(_js(arrays))
    return path


def test_axes_reproduce_the_made_up_numbers_exactly(file, made_up, tmp_path):
    mean, axes, _ = made_up
    assert main(["import", "bmwalker", str(file), "--out", str(tmp_path / "bml")]) == 0
    document = read_axes(tmp_path / "bml" / "axes.json")
    assert document.names == ["sex", "weight", "nervous", "happy"]
    omega = 2 * math.pi * 120 / PERIOD
    np.testing.assert_allclose(synthesize(document, {}), make_vector(mean, omega / 2 / math.pi),
                               rtol=0, atol=1e-9)
    for name, d_period in zip(axes, D_PERIOD.values()):
        for a in (-6.0, 2.5):
            walker = synthesize(document, {name: a})
            coefficients, frequency = split_vector(walker)
            np.testing.assert_allclose(coefficients, mean + a * axes[name], rtol=0, atol=1e-9)
            # ω linearised at the mean period: d(ω) = −2π·120/P² · dP per unit
            expected = omega - a * 2 * math.pi * 120 / PERIOD**2 * d_period
            assert 2 * math.pi * frequency == pytest.approx(expected, rel=1e-12)
            exact = 2 * math.pi * 120 / (PERIOD + a * d_period)
            assert 2 * math.pi * frequency == pytest.approx(exact, rel=0.01)
    both = synthesize(document, {"sex": 1.0, "happy": -2.0})
    np.testing.assert_allclose(split_vector(both)[0], mean + axes["sex"] - 2 * axes["happy"],
                               rtol=0, atol=1e-9)


def test_the_phase_reference_is_ours(made_up, file):
    model = convert_bmwalker(read_bmwalker(file), str(file))
    assert model.phase_rad == pytest.approx(DELTA)
    coefficients, _ = split_vector(model.mean)
    diff = coefficients[:, J["r_ankle"], 1] - coefficients[:, J["l_ankle"], 1]
    assert diff[1] == pytest.approx(0, abs=1e-9) and diff[2] > 0
    assert model.speed_m_s == pytest.approx(11.3 * 120 / 1000)


def test_the_space_spans_the_axes(made_up, file):
    space, axes = bmwalker_axes(convert_bmwalker(read_bmwalker(file)))
    np.testing.assert_allclose(space.components_ @ space.components_.T, np.eye(4), atol=1e-12)
    for axis in axes:
        vector = axis.sd * axis.direction
        np.testing.assert_allclose(space.components_.T @ space.components_ @ vector, vector,
                                   atol=1e-9)


def test_command_writes_viewer_walkers_and_licence(made_up, tmp_path, capsys):
    _, _, arrays = made_up
    path = tmp_path / "bml.json"
    path.write_text(json.dumps(arrays))
    out = tmp_path / "bml"
    assert main(["import", "bmwalker", str(path), "--out", str(out), "--alphas=-2,2"]) == 0
    printed = capsys.readouterr().out
    assert "Licence of this data: CC BY-NC-SA 4.0" in printed and "Nakayama" in printed
    assert "phase shifted by 126°" in printed
    page = (out / "viewer.html").read_text(encoding="utf-8")
    assert '"nervous"' in page and str(tmp_path) not in page
    assert page.count('BMWalker.js units') == 4  # alpha_unit of each axis (the header says it)
    walkers = read_walker_set(out / "walkers")
    assert len(walkers) == 9 and "bml_sex_m2" in walkers.ids and "bml_mean" in walkers.ids
    document = read_axes(out / "axes.json")
    walker = walkers["bml_happy_p2"]
    frequency = split_vector(synthesize(document, {"happy": 2}))[1]
    assert walker.n_frames == round(10 * 120 / frequency)
    assert document["sex"].alpha_unit == "BMWalker.js units"


def test_render_says_what_alpha_counts(made_up, tmp_path, capsys, caplog):
    """render of the lab's axes says α in the lab's unit, not in SD; it points to no report.html
    (an import has none) and, as the lab's axes carry no training walkers, notes no range."""
    _, _, arrays = made_up
    path = tmp_path / "bml.json"
    path.write_text(json.dumps(arrays))
    out = tmp_path / "bml"
    assert main(["import", "bmwalker", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["render", "--axes", str(out / "axes.json"), "--axis", "sex", "--alpha", "4",
                 "--out", str(tmp_path / "sex.png")]) == 0
    printed = capsys.readouterr().out
    assert "axis sex, +4 BMWalker.js units, azimuth 0°" in printed
    assert "SD" not in printed and "report.html" not in printed
    assert "training walker" not in caplog.text and "extrapolates" not in caplog.text


def _write(tmp_path, arrays, name="bml.json"):
    path = tmp_path / name
    path.write_text(json.dumps(arrays) if name.endswith(".json") else arrays)
    return path


@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("happy_axis"), "no 'happy_axis' array; the file must hold"),
    (lambda a: a["weight_axis"].pop(), "'weight_axis' has 229 numbers; BMWalker.js's arrays have "
                                       r"230 \(5 blocks of 46\)"),
    (lambda a: a["mean_walker"].__setitem__(3, "abc"), r"'mean_walker'\[3\] is 'abc', not a "
                                                       "finite number"),
    (lambda a: a.__setitem__("nervous_axis", 5), "'nervous_axis' must be a list of 230 numbers, "
                                                 "got a int"),
    (lambda a: a["mean_walker"].__setitem__(45, 5.0), r"the mean walker's gait period \(block 0's "
                                                      r"extra, frames at 120 Hz\) is 5; expected "
                                                      "40–400 frames"),
])
def test_malformed_json_files(made_up, tmp_path, change, message):
    arrays = json.loads(json.dumps(made_up[2]))
    change(arrays)
    path = _write(tmp_path, arrays)
    with pytest.raises(MocapImportError, match=message):
        convert_bmwalker(read_bmwalker(path), str(path))


def test_a_mean_walker_that_does_not_stride_is_refused(made_up, tmp_path):
    arrays = json.loads(json.dumps(made_up[2]))
    for block in range(1, 5):
        for marker in (11, 14):  # L-Ankle, R-Ankle forward coordinates
            arrays["mean_walker"][block * 46 + marker] = 0.0
    path = _write(tmp_path, arrays)
    with pytest.raises(MocapImportError, match="the mean walker's ankles swing only 0 mm fore and "
                                               "aft"):
        convert_bmwalker(read_bmwalker(path), str(path))


def test_malformed_javascript_and_other_files(made_up, tmp_path):
    text = _js(made_up[2])
    bad = _write(tmp_path, text.replace("this.happyaxis", "this.sadaxis"), "a.js")
    with pytest.raises(MocapImportError, match=r"'this.happyaxis = new Array\(…\)' is not in the "
                                               "file"):
        read_bmwalker(bad)
    start = text.index("this.weightaxis = new Array(") + len("this.weightaxis = new Array(")
    bad = _write(tmp_path, text[:start] + "\n      foo," + text[start:], "b.js")
    with pytest.raises(MocapImportError, match=r"weightaxis\[0\] is 'foo', not a number"):
        read_bmwalker(bad)
    bad = _write(tmp_path, "{not json", "c.js")
    with pytest.raises(MocapImportError, match="not valid JSON"):
        read_bmwalker(bad)
    bad = _write(tmp_path, "[1, 2]", "d.js")
    with pytest.raises(MocapImportError, match="a JSON file must hold an object with the five "
                                               "arrays .* it holds a list"):
        read_bmwalker(bad)
    with pytest.raises(MocapImportError, match="cannot be read as a text file"):
        read_bmwalker(tmp_path / "missing.js")
    assert set(ARRAYS) == set(JS_ARRAYS)


def test_command_line_errors(made_up, tmp_path, capsys):
    path = _write(tmp_path, made_up[2])
    out = str(tmp_path / "out")
    cases = [
        (["import", "bmwalker", str(path), str(path), "--out", out],
         "import bmwalker takes one FILE (BMWalker.js or a JSON of its five arrays), got 2."),
        (["import", "bmwalker", str(path), "--out", out, "--attributes", "a.csv"],
         "--attributes do not apply to import bmwalker."),
        (["import", "bvh", str(path), "--out", out, "--alphas=1"],
         "--alphas applies to import bmwalker only."),
        (["import", "bmwalker", str(path), "--out", out, "--alphas=1,x"],
         "argument --alphas: 'x' is not a number (give numbers separated by commas, e.g. -2,2)"),
        (["import", "bmwalker", str(path), "--out", out, "--alphas=7"],
         "argument --alphas: 7 is outside BMWalker.js's range [-6, 6]"),
    ]
    for argv, message in cases:
        try:
            status = main(argv)
        except SystemExit as exit_:
            status = exit_.code
        assert status != 0
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
    bad = tmp_path / "empty.json"
    bad.write_text("{}")
    assert main(["import", "bmwalker", str(bad), "--out", out]) == 1
    assert "no 'mean_walker' array" in capsys.readouterr().err
    assert not (tmp_path / "out" / "axes.json").exists()
