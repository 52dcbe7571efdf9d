"""stimuli.axes: axes.json round trip, synthesis along axes, and every refusal of a bad file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stimuli.axes import AxesFileError, Axis, read_axes, synthesize, write_axes
from stimuli.records import AxisMetrics
from stimuli.space import EigenwalkerSpace


@pytest.fixture(scope="module")
def space():
    rng = np.random.default_rng(1)
    vectors = rng.normal(0, 300, 226) + rng.normal(0, 1, (20, 8)) @ rng.normal(0, 30, (8, 226))
    return EigenwalkerSpace(5).fit(vectors, walker_ids=[f"w{i:02d}" for i in range(20)])


def _axis(space, name, c, sd=2.0, kind="rating"):
    c = np.asarray(c, dtype=float)
    direction = space.components_.T @ c / np.linalg.norm(c)
    return Axis(name, kind, "target", "unit", c, 3.5, direction, sd,
                AxisMetrics(r2=0.5, loo_r=float("nan")), {"features": []})


@pytest.fixture
def written(tmp_path, space):
    axes = [_axis(space, "happy", [1, 0, 0, 2, 0]),
            _axis(space, "sex", [0, -1, 1, 0, 0.5], sd=5.0, kind="attribute")]
    path = write_axes(tmp_path / "axes.json", space, axes, software_version="0.1.0",
                      created_at="2026-01-01T00:00:00+00:00")
    return path, axes


def test_round_trip_is_exact(written, space):
    path, axes = written
    document = read_axes(path)
    assert document.names == ["happy", "sex"] and document.software_version == "0.1.0"
    assert document.space.checksum() == space.checksum()
    np.testing.assert_array_equal(document.space.mean_, space.mean_)
    np.testing.assert_array_equal(document.space.components_, space.components_)
    for axis, original in zip(document.axes, axes):
        np.testing.assert_array_equal(axis.direction, original.direction)
        np.testing.assert_array_equal(axis.coefficients, original.coefficients)
        assert axis.sd == original.sd and axis.intercept == 3.5
    assert document["happy"].metrics == AxisMetrics(r2=0.5)  # NaN is written as null
    assert list(document.space.walker_ids_) == list(space.walker_ids_)


def test_synthesize_adds_axes_in_sd_units(written, space):
    path, axes = written
    document = read_axes(path)
    happy, sex = document["happy"], document["sex"]
    np.testing.assert_allclose(synthesize(document, {}), space.mean_)
    walker = synthesize(path, {"happy": 3, "sex": -1.5})
    np.testing.assert_allclose(walker, space.mean_ + 3 * 2.0 * happy.direction
                               - 1.5 * 5.0 * sex.direction, atol=1e-9)
    # Its projection on a unit direction moves by alpha * sd.
    one = document.synthesize({"happy": 2.0})
    assert (one - space.mean_) @ happy.direction == pytest.approx(4.0, rel=1e-12)
    base = space.mean_ + 1.0
    np.testing.assert_allclose(synthesize(space, {"happy": 1}, axes=axes, base=base),
                               base + 2.0 * axes[0].direction)
    scores = space.transform(walker)
    assert happy.predict(scores) == pytest.approx(3.5 + scores @ happy.coefficients)


def test_synthesize_errors(written, space):
    path, axes = written
    with pytest.raises(KeyError, match="No axis 'tall'; the axes are 'happy', 'sex'"):
        synthesize(path, {"tall": 1})
    with pytest.raises(ValueError, match="'alpha of axis happy' parameter must be finite"):
        synthesize(path, {"happy": float("inf")})
    with pytest.raises(TypeError, match="needs the 'axes'"):
        synthesize(space, {"happy": 1})
    with pytest.raises(TypeError, match="takes an AxesDocument"):
        synthesize(42, {})


def test_write_refuses_to_overwrite_and_bad_axes(written, space, tmp_path):
    path, axes = written
    with pytest.raises(FileExistsError):
        write_axes(path, space, axes)
    with pytest.raises(ValueError, match="The axis name 'happy' appears more than once"):
        write_axes(tmp_path / "b.json", space, [axes[0], axes[0]])
    wrong = _axis(space, "x", [1, 0, 0, 0, 0])
    wrong.direction = -wrong.direction
    with pytest.raises(AxesFileError, match=r"axes\[0\] \('x'\): 'direction' differs from V"):
        write_axes(tmp_path / "c.json", space, [wrong])
    with pytest.raises(ValueError, match="no axes"):
        write_axes(tmp_path / "d.json", space, [])


def test_alpha_unit_and_training_range(space, tmp_path):
    """An axis says what α counts (population SD unless it says otherwise, as BMWalker.js's axes
    do); its description may hold the training walkers' range of α (``analysis run``)."""
    ours = _axis(space, "happy", [1, 0, 0, 2, 0])
    ours.description["training_range"] = [-2.25, 1.75]
    lab = _axis(space, "sex", [0, -1, 1, 0, 0.5])
    lab.alpha_unit = "BMWalker.js units"
    document = read_axes(write_axes(tmp_path / "axes.json", space, [ours, lab]))
    entries = json.loads((tmp_path / "axes.json").read_text())["axes"]
    assert "alpha_unit" not in entries[0] and entries[1]["alpha_unit"] == "BMWalker.js units"
    happy, sex = document["happy"], document["sex"]
    assert (happy.alpha_unit, happy.alpha_word) == ("population SD", "SD")
    assert (sex.alpha_unit, sex.alpha_word) == ("BMWalker.js units", "BMWalker.js units")
    assert happy.training_range() == (-2.25, 1.75)
    assert happy.training_range("pattern") is None  # no pattern
    assert sex.training_range() is None
    with pytest.raises(ValueError, match="direction"):
        happy.training_range("sideways")


def _edit(path, change):
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))


def _unit_error(d):
    d["axes"][0]["direction"] = [2 * v for v in d["axes"][0]["direction"]]


def _set_axis(key, value):
    return lambda d: d["axes"][1].__setitem__(key, value)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.__setitem__("format", "other"), r"not an axes file \(expected \"format\": "
                                                 r"\"eigenwalkers-axes\"\)"),
    (lambda d: d.__setitem__("version", 3), "axes format version 3 is not supported \\(this "
                                            "software reads versions 1 and 2\\)"),
    (lambda d: d["space"].pop("mean"), "'space' lacks 'mean'"),
    (lambda d: d["space"]["mean"].pop(), r"space 'mean' has 225 entries, expected 226"),
    (lambda d: d["space"]["mean"].__setitem__(0, "x"), r"space 'mean' must be a list of numbers"),
    (lambda d: d["space"].__setitem__("omega_scale", 1), "'omega_scale' is 1; this software uses"),
    (lambda d: d["space"]["joints"].reverse(), "space 'joints' .* differ from this software's"),
    (lambda d: d["space"]["mean"].__setitem__(3, d["space"]["mean"][3] + 1e-3),
     "do not match its checksum"),
    (lambda d: d["space"]["components"].pop(), r"'components' must hold 5 lists"),
    (lambda d: d["space"].__setitem__("n_components", 0), "'n_components' must be a whole number"),
    (lambda d: d.__setitem__("axes", []), "'axes' must be a non-empty list"),
    (lambda d: d["axes"][0].pop("sd"), r"axes\[0\] lacks 'sd'"),
    (_set_axis("sd", -1.0), r"axes\[1\] \('sex'\): 'sd' must be a positive number, got -1.0"),
    (_set_axis("sd", "big"), r"axes\[1\] \('sex'\): 'sd' must be a number, got 'big'"),
    (_set_axis("kind", "guess"), r"'kind' must be 'attribute' or 'rating', got 'guess'"),
    (_set_axis("coefficients", [1.0, 2.0]), r"'coefficients' has 2 entries; the space has 5"),
    (_set_axis("coefficients", [0.0] * 5), "'coefficients' are all zero"),
    (_set_axis("name", ""), r"axes\[1\]: 'name' must be a non-empty string"),
    (_set_axis("name", "happy"), "the axis name 'happy' appears more than once"),
    (_set_axis("metrics", []), r"'metrics' must be an object"),
    (_set_axis("alpha_unit", ""), r"axes\[1\] \('sex'\): 'alpha_unit' must be a non-empty string "
                                  r"\(what one step of alpha is, e.g. 'population SD'\), got ''"),
    (_unit_error, r"axes\[0\] \('happy'\): 'direction' has length 2; it must be a unit vector"),
    (lambda d: d["axes"][0]["coefficients"].__setitem__(0, 5.0),
     r"axes\[0\] \('happy'\): 'direction' differs from V cᵀ/\|V cᵀ\|"),
])
def test_bad_axes_files(written, change, message):
    path, _ = written
    _edit(path, change)
    with pytest.raises(AxesFileError, match=message) as info:
        read_axes(path)
    assert str(info.value).startswith(str(path))


def test_not_json(tmp_path):
    path = tmp_path / "axes.json"
    path.write_text("{not json")
    with pytest.raises(AxesFileError, match="cannot be read as a JSON file"):
        read_axes(path)
    with pytest.raises(AxesFileError, match="cannot be read"):
        read_axes(tmp_path / "missing.json")
