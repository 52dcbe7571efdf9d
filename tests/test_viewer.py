"""The HTML viewer: self-contained, and its synthesis equals the Python one (in a real browser).

Browser tests drive Debian's Chromium headless through Playwright. Without Chromium (a machine where
`make test` could not install it, i.e. not root) they are skipped with that reason.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import browser_test

from stimuli.linear import fit_walkers
from stimuli.space import EigenwalkerSpace
from stimuli.synthesis import invert, posture, project
from stimuli.viewer import render_page, viewer_model, write_viewer
from stimuli.walkerset import read_walker_set


@pytest.fixture(scope="module")
def space(small_set_dir):
    """The space of the walker set on disk, as `python -m stimuli viewer` fits it."""
    walkers = read_walker_set(small_set_dir)
    vectors = np.array([lw.vector for lw in fit_walkers(walkers)])
    return EigenwalkerSpace(5).fit(vectors, walker_ids=walkers.ids)


@pytest.fixture(scope="module")
def planted_axes(space):
    """Two axes along known directions (unit vectors in walker space); sex with a pattern."""
    rng = np.random.default_rng(0)
    axes = []
    for name, sd in (("sex", 12.0), ("happy", 7.5)):
        direction = space.components_.T @ rng.normal(size=space.n_components_)
        axes.append({"name": name, "label": name, "direction": direction / np.linalg.norm(direction),
                     "sd": sd})
    pattern = space.components_.T @ rng.normal(size=space.n_components_)
    axes[0]["pattern"] = {"direction": pattern / np.linalg.norm(pattern), "sd": 20.0}
    return axes


@pytest.fixture(scope="module")
def page(tmp_path_factory, space, planted_axes):
    path = tmp_path_factory.mktemp("viewer") / "viewer.html"
    path.write_text(render_page(viewer_model(space.mean_, planted_axes, space)), encoding="utf-8")
    return path


def test_page_is_self_contained(page):
    text = page.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert "http://" not in text and "https://" not in text
    model = json.loads(re.search(r'<script id="model" type="application/json">(.*?)</script>',
                                 text, re.S).group(1))
    assert len(model["mean"]) == 226 and [a["name"] for a in model["axes"]] == ["sex", "happy"]
    assert len(model["pcs"]) == 5


def test_write_viewer_refuses_to_overwrite(tmp_path, space):
    path = write_viewer(tmp_path / "v.html", space)
    with pytest.raises(FileExistsError, match="exists; choose a new file name"):
        write_viewer(path, space)


@pytest.fixture(scope="module")
def browser_page(page, chromium):
    tab = chromium.new_page(viewport={"width": 1200, "height": 800})
    errors = []
    tab.on("pageerror", lambda e: errors.append(str(e)))
    tab.goto(page.as_uri())
    tab.wait_for_function("window.viewer !== undefined")
    tab.evaluate("window.viewer.set({playing: false, time: 0})")
    yield tab, errors
    tab.close()


def _python_points(space, axes, alphas, pcs, t, azimuth, elevation, inverted=False,
                   direction="filter"):
    vector = space.mean_.copy()
    for axis in axes:
        along = axis["pattern"] if direction == "pattern" and axis.get("pattern") else axis
        vector += alphas.get(axis["name"], 0.0) * along["sd"] * along["direction"]
    for k, alpha in enumerate(pcs):
        vector += alpha * np.sqrt(space.explained_variance_[k]) * space.components_[k]
    points = project(posture(vector, t), azimuth, elevation)
    if inverted:
        from stimuli.vector import split_vector

        f = float(split_vector(vector)[1])
        cycle = project(posture(vector, np.arange(48) / (48 * f)), azimuth, elevation)
        points = invert(points, 0.5 * (cycle[..., 1].min() + cycle[..., 1].max()))
    return points


@browser_test
@pytest.mark.parametrize("setting", [
    {"alphas": {"sex": 2.5, "happy": -4.0}, "pcs": [0, 1.5, 0, 0, -2], "t": 0.37, "az": 30, "el": 0},
    {"alphas": {"sex": -6.0}, "pcs": [0, 0, 0, 0, 0], "t": 1.91, "az": 90, "el": 20},
    {"alphas": {"happy": 6.0}, "pcs": [3, 0, 0, 0, 0], "t": 0.05, "az": -135, "el": -10,
     "inverted": True},
])
def test_browser_points_equal_python(browser_page, space, planted_axes, setting):
    tab, errors = browser_page
    state = {"alphas": {"sex": 0, "happy": 0, **setting["alphas"]}, "pcs": setting["pcs"],
             "time": setting["t"], "azimuth": setting["az"], "elevation": setting["el"],
             "inverted": setting.get("inverted", False)}
    got = np.array(tab.evaluate(
        "s => { window.viewer.set(s); return window.viewer.screenPoints(); }", state))
    want = _python_points(space, planted_axes, state["alphas"], state["pcs"], state["time"],
                          state["azimuth"], state["elevation"], state["inverted"])
    assert np.abs(got - want).max() < 0.1  # mm
    assert errors == []


@browser_test
def test_browser_moves_along_the_pattern_when_toggled(browser_page, space, planted_axes):
    """The 'move along: pattern' toggle synthesises mean + α sd_p pattern for axes that have one
    (sex here) and keeps the discriminant for the others (happy), as synthesize(direction=...)."""
    tab, errors = browser_page
    state = {"alphas": {"sex": 2.0, "happy": -1.5}, "pcs": [0, 0, 0, 0, 0], "time": 0.4,
             "azimuth": 0, "elevation": 0, "inverted": False}
    tab.evaluate("s => window.viewer.set(s)", state)
    tab.check("input[name=direction][value=pattern]")
    assert tab.evaluate("window.viewer.state.direction") == "pattern"
    got = np.array(tab.evaluate("window.viewer.screenPoints()"))
    want = _python_points(space, planted_axes, state["alphas"], state["pcs"], state["time"], 0, 0,
                          direction="pattern")
    assert np.abs(got - want).max() < 0.1
    filter_points = _python_points(space, planted_axes, state["alphas"], state["pcs"],
                                   state["time"], 0, 0)
    assert np.abs(got - filter_points).max() > 5  # the toggle changed the walker
    assert tab.evaluate("window.viewer.walkerDocument().settings.direction") == "pattern"
    assert "sex (pattern) +2.0 SD" in tab.evaluate("window.viewer.walkerDocument().label")
    tab.check("input[name=direction][value=filter]")
    assert errors == []


@browser_test
def test_moving_a_slider_moves_the_dots(browser_page, tmp_path):
    tab, errors = browser_page
    tab.evaluate("window.viewer.set({alphas: {sex: 0, happy: 0}, pcs: [0,0,0,0,0], time: 0.2, "
                 "azimuth: 30, elevation: 0, inverted: false, style: 'points'})")
    before = np.array(tab.evaluate("window.viewer.lastDrawn"))
    slider = tab.locator("#axis-sex")
    slider.focus()
    for _ in range(30):
        slider.press("ArrowRight")  # step 0.1 SD each
    assert tab.locator("#axis-sex-out").inner_text() == "+3.0"
    assert tab.evaluate("window.viewer.state.alphas.sex") == pytest.approx(3.0)
    after = np.array(tab.evaluate("window.viewer.lastDrawn"))
    assert np.abs(after - before).max() > 1.0  # pixels
    tab.locator("input[name=style][value=sticks]").check()
    tab.screenshot(path=str(tmp_path / "viewer.png"))
    assert (tmp_path / "viewer.png").stat().st_size > 10_000
    assert errors == []


@browser_test
def test_download_is_a_walker_vector_file(browser_page, tmp_path, space, planted_axes):
    from stimuli.vector import read_walker_vector

    tab, _ = browser_page
    tab.evaluate("window.viewer.set({alphas: {sex: 1.0, happy: 0.5}, pcs: [0,0,0,0,0]})")
    with tab.expect_download() as info:
        tab.locator("#download").click()
    path = tmp_path / "walker.json"
    info.value.save_as(path)
    vector, document = read_walker_vector(path)
    want = space.mean_ + 1.0 * 12.0 * planted_axes[0]["direction"] + 0.5 * 7.5 * planted_axes[1][
        "direction"]
    np.testing.assert_allclose(vector, want, atol=1e-9)
    assert "sex +1.0 SD" in document["label"]


def _axes_file(path, space, name="sex", seed=1, metrics=None):
    from stimuli.axes import Axis, write_axes
    from stimuli.records import AxisMetrics

    metrics = metrics or [AxisMetrics(loo_accuracy=0.9125, target_change_per_sd=0.8)]
    names = [name] if len(metrics) == 1 else ["sex", "weight_kg"][:len(metrics)]
    axes = []
    for i, (axis_name, m) in enumerate(zip(names, metrics)):
        c = np.random.default_rng(seed + i).normal(size=space.n_components_)
        direction = space.components_.T @ c / np.linalg.norm(c)
        axes.append(Axis(name=axis_name, kind="attribute", target="+1 male, -1 female",
                         unit="sex code ±1", coefficients=c, intercept=0.0, direction=direction,
                         sd=9.0, metrics=m))
    return write_axes(path, space, axes)


GROUPED = "leave-one-subject-out"


@browser_test
def test_viewer_shows_the_analysis_headline_when_grouped(tmp_path, small_set_dir, space, chromium):
    """The sliders show the analysis's headline figure, leave-one-subject-out when it was grouped,
    with the majority base rate of an accuracy and the permutation p; the optimistic leave-one-out
    is not shown; an axis without a reliable signal says so."""
    from stimuli.cli import main
    from stimuli.records import AxisMetrics, CrossValidation

    def grouped(accuracy, r, loo, p):
        return (CrossValidation("walker", None, "fixed", 30, loo, 0.5,
                                0.933 if accuracy is not None else None),
                CrossValidation("group", "subject", "fixed", 8, r, -0.1, accuracy))

    sex = AxisMetrics(n_walkers=30, loo_accuracy=0.933, loo_r=0.84, target_mean=-0.2,
                      permutation_p=0.03, n_permutations=1000, groups="subject",
                      validation=grouped(0.8, 0.5, 0.84, 0.03), target_change_per_sd=0.8)
    weight = AxisMetrics(n_walkers=30, loo_r=0.84, target_mean=70.0, permutation_p=0.597,
                         n_permutations=1000, groups="subject",
                         validation=grouped(None, 0.65, 0.84, 0.597), target_change_per_sd=5.0)
    axes = _axes_file(tmp_path / "axes.json", space, metrics=[sex, weight])
    out = tmp_path / "viewer.html"
    assert main(["viewer", "--walkers", str(small_set_dir), "--axes", str(axes),
                 "--out", str(out)]) == 0
    _, hints, _ = _header_and_hints(chromium, out)
    assert len(hints) == 2
    assert f"{GROUPED} 80.0% correct (majority 60.0%), p = 0.03" in hints[0]
    assert f"{GROUPED} r = +0.65, p = 0.597" in hints[1]
    assert all("leave-one-out" not in h and "0.84" not in h and "93" not in h for h in hints)
    assert "no reliable signal" not in hints[0]
    assert "no reliable signal: not significant (p = 0.597, not below 0.05)" in hints[1]


def test_viewer_command_with_axes(tmp_path, small_set_dir, space, capsys):
    from stimuli.cli import main

    axes = _axes_file(tmp_path / "axes.json", space)
    out = tmp_path / "viewer.html"
    assert main(["viewer", "--walkers", str(small_set_dir), "--axes", str(axes),
                 "--out", str(out)]) == 0
    assert "open it in a web browser" in capsys.readouterr().out
    model = json.loads(re.search(r'<script id="model" type="application/json">(.*?)</script>',
                                 out.read_text(), re.S).group(1))
    assert [a["name"] for a in model["axes"]] == ["sex"]
    assert "+ = more male · leave-one-out 91.2% correct · 1 SD = 0.8 sex code ±1" == model["axes"][
        0]["hint"]
    np.testing.assert_allclose(model["mean"], space.mean_)
    assert main(["viewer", "--walkers", str(small_set_dir), "--out", str(out)]) == 1
    assert "exists; choose a new file name" in capsys.readouterr().err


def test_slider_hint_gives_the_training_walkers_range(space):
    """Where the training walkers lie along the axis (beyond it a walker extrapolates), along the
    discriminant and the pattern, in the axis's unit; nothing for axes without that range."""
    from stimuli.axes import Axis, AxisPattern
    from stimuli.viewer import axis_slider

    c = np.ones(space.n_components_)
    direction = space.components_.T @ c / np.linalg.norm(c)
    axis = Axis(name="happy", kind="rating", target="", unit="rating", coefficients=c,
                intercept=0.0, direction=direction, sd=9.0,
                description={"training_range": [-2.14, 2.46]},
                pattern=AxisPattern(c, direction, 9.0, 1.0, {"training_range": [-1.88, 2.01]}))
    slider = axis_slider(axis)
    assert slider["hint"].endswith("· training walkers -2.1 to +2.5 SD (along the pattern -1.9 "
                                   "to +2.0 SD)")
    assert slider["alpha_unit"] == "population SD"
    axis.pattern, axis.description, axis.alpha_unit = None, {}, "BMWalker.js units"
    slider = axis_slider(axis)
    assert "training walkers" not in slider["hint"] and slider["alpha_unit"] == "BMWalker.js units"


def test_viewer_refuses_axes_of_another_space(tmp_path, small_set_dir, capsys):
    from stimuli.cli import main
    from stimuli.testing import example_walker_set

    other = example_walker_set(8, seed=99)
    vectors = np.array([lw.vector for lw in fit_walkers(other)])
    same_ids = _axes_file(tmp_path / "axes.json",
                          EigenwalkerSpace(5).fit(vectors, walker_ids=other.ids))
    assert main(["viewer", "--walkers", str(small_set_dir), "--axes", str(same_ids),
                 "--out", str(tmp_path / "v.html")]) == 1
    err = capsys.readouterr().err
    assert "was built on a different eigenwalker space than this walker set gives" in err
    assert "not a regenerated or edited copy" in err
    other_ids = _axes_file(tmp_path / "axes2.json", EigenwalkerSpace(5).fit(vectors))
    assert main(["viewer", "--walkers", str(small_set_dir), "--axes", str(other_ids),
                 "--out", str(tmp_path / "v.html")]) == 1
    assert "axes2.json was made from 8 walkers (0, 1, 2, …), but" in capsys.readouterr().err
    assert not (tmp_path / "v.html").exists()


HOSTILE = '<img src=x onerror="window.__ran = 1"></script><script>window.__ran = 2</script><!--'


@browser_test
def test_hostile_axis_name_in_axes_json_is_shown_as_text(tmp_path, small_set_dir, space, chromium):
    """16.2: a hand-edited axes.json whose axis name is markup (and tries to end the script
    element) must not run in the page: every file value is text."""
    from stimuli.cli import main

    axes = _axes_file(tmp_path / "axes.json", space)
    document = json.loads(axes.read_text())
    document["axes"][0]["name"] = HOSTILE
    document["axes"][0]["unit"] = "<b>bold</b>"
    axes.write_text(json.dumps(document))
    out = tmp_path / "viewer.html"
    assert main(["viewer", "--walkers", str(small_set_dir), "--axes", str(axes),
                 "--out", str(out)]) == 0
    assert "</script><script>window.__ran" not in out.read_text()
    tab = chromium.new_page()
    errors = []
    tab.on("pageerror", lambda e: errors.append(str(e)))
    tab.goto(out.as_uri())
    try:
        tab.wait_for_load_state("load")
        tab.wait_for_timeout(200)  # an injected onerror handler would have run by now
        assert tab.evaluate("window.__ran") is None
        assert tab.evaluate("window.viewer !== undefined")
        assert tab.locator("img").count() == 0 and tab.locator("b").count() == 0
        label = tab.locator("#axes label").first
        assert label.text_content() == HOSTILE.replace("_", " ")  # attribute axes: _ shown as space
        assert "1 SD = 0.8 <b>bold</b>" in tab.locator("#axes .hint").first.text_content()
        assert tab.evaluate("Object.keys(window.viewer.state.alphas)") == [HOSTILE]
        assert errors == []
    finally:
        tab.close()


def test_page_names_the_walker_set_not_the_machine_path(tmp_path, small_set_dir):
    """16.15: the page says which set it shows by its folder's name, not an absolute path."""
    from stimuli.cli import main

    out = tmp_path / "viewer.html"
    assert main(["viewer", "--walkers", str(small_set_dir.resolve()), "--out", str(out)]) == 0
    model = json.loads(re.search(r'<script id="model" type="application/json">(.*?)</script>',
                                 out.read_text(), re.S).group(1))
    assert model["source"] == f"8 walkers of the set '{small_set_dir.name}'"
    assert str(small_set_dir.resolve().parent) not in out.read_text()


def test_page_inlines_the_shared_walker_module():
    from stimuli.viewer import WALKER_JS

    page = render_page(viewer_model(np.zeros(226) + 1.0, []))
    assert WALKER_JS.read_text() in page
    assert "/*WALKER_JS*/" not in page and "/*MODEL_JSON*/" not in page


def _header_and_hints(chromium, path):
    tab = chromium.new_page()
    errors = []
    tab.on("pageerror", lambda e: errors.append(str(e)))
    tab.goto(path.as_uri())
    tab.wait_for_function("window.viewer !== undefined")
    header = tab.text_content("#axes-title")
    hints = tab.eval_on_selector_all("#axes .hint", "nodes => nodes.map(n => n.textContent)")
    tab.evaluate("window.viewer.set({alphas: {sex: 2}})")
    label = tab.evaluate("window.viewer.walkerDocument().label")
    tab.close()
    assert errors == []
    return header, hints, label


def test_the_model_says_what_alpha_counts(space, planted_axes):
    model = viewer_model(space.mean_, planted_axes, space)
    assert [a["alpha_unit"] for a in model["axes"]] == ["population SD"] * 2
    lab = viewer_model(space.mean_, [{**planted_axes[0], "alpha_unit": "BMWalker.js units"}])
    assert lab["axes"][0]["alpha_unit"] == "BMWalker.js units"


@browser_test
def test_browser_header_says_what_alpha_counts(tmp_path, chromium, space, planted_axes):
    """An analysis's axes count population SDs; BMWalker.js's axes (imported with `import
    bmwalker`) count the lab's attribute values, and the page says so instead of 'population SD'."""
    pages = {}
    for name, units in (("ours", (None, None)), ("lab", ("BMWalker.js units",) * 2),
                        ("mixed", ("BMWalker.js units", None))):
        axes = [{**a, **({"alpha_unit": u} if u else {}), "hint": "+ = more"}
                for a, u in zip(planted_axes, units)]
        pages[name] = tmp_path / f"{name}.html"
        pages[name].write_text(render_page(viewer_model(space.mean_, axes, space)), encoding="utf-8")
    header, hints, label = _header_and_hints(chromium, pages["ours"])
    assert header == "Axes (α in population SD)" and hints == ["+ = more"] * 2
    assert label == "sex +2.0 SD"
    header, hints, label = _header_and_hints(chromium, pages["lab"])
    assert header == "Axes (α in BMWalker.js units)" and "SD" not in header
    assert label == "sex +2.0 BMWalker.js units"
    header, hints, _ = _header_and_hints(chromium, pages["mixed"])
    assert header == "Axes (α: the unit is on each slider)"
    assert hints == ["α in BMWalker.js units · + = more", "α in population SD · + = more"]
