"""The HTML report as a reader sees it: figures never distorted at any window width (in a real
browser), each walker grid shown once and captioned, no blank table columns, and the clipping of
rated predictions said in words."""

from __future__ import annotations

import re

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import browser_test

from analysis.cli import main
from analysis.output import write_outputs, written_summary
from analysis.pipeline import run_analysis
from analysis.testing import simulate_study

WIDTHS = (1200, 900, 600, 360)


@pytest.fixture(scope="module")
def reports(tmp_path_factory, small_set, small_set_dir):
    """Reports of one small study (a rated scale, attribute axes, predicted walkers): with
    animations, with still frames only, and without figures."""
    root = tmp_path_factory.mktemp("report")
    simulate_study(root / "ratings", small_set.ids, {"happy:sad": np.linspace(-1.5, 1.5, 8)},
                   observers_per_scale=2, simulated=False, walker_set_dir=small_set_dir)
    analysis = run_analysis(root / "ratings", small_set_dir, n_components=3, n_permutations=0,
                            progress=False, predict_dir=small_set_dir)
    out = {}
    for name, options in (("animated", {}), ("still", {"animations": False}),
                          ("bare", {"figures": False})):
        out[name] = write_outputs(analysis, root / name, **options)
    return out


def _report(reports, name) -> str:
    return (reports[name] / "report.html").read_text(encoding="utf-8")


def test_each_walker_grid_is_shown_once_with_a_caption(reports):
    animated = _report(reports, "animated")
    axes = re.findall(r"<h3 id='axis-([a-z_]+)'>", animated)
    assert axes == ["happy", "sex", "weight_kg", "age_years"]
    # One animation per axis (along the discriminant); the still frame is linked beside it, not
    # embedded a second time; and a still frame along the pattern.
    assert animated.count("data:image/gif;base64,") == len(axes)
    assert animated.count('<figure class="walkers">') == 2 * len(axes)
    assert animated.count("walkers along the pattern") == len(axes)
    for name in axes:
        assert f'<a href="figures/axis_{name}_walkers.png">' in animated
        assert (reports["animated"] / "figures" / f"axis_{name}_walkers.png").is_file()
    captions = re.findall(r"<figcaption>Animation, looping every (\d\.\d\d) s: two gait cycles of "
                          r"the mean walker \((\d\.\d\d) Hz\)\. The other walkers move at their "
                          r"own gait frequencies \(\d\.\d\d Hz at -3 SD and \d\.\d\d Hz at \+3 "
                          r"SD\), so their loops do not close exactly\. The still frame at t = 0 "
                          r"\(the right ankle furthest in front of the left\), larger:", animated)
    assert len(captions) == len(axes)
    for period, frequency in captions:
        assert float(period) == pytest.approx(2 / float(frequency), abs=0.01)
    # The animation is those two cycles: its frame count at 15 fps.
    frames = iio.imread(reports["animated"] / "figures" / "axis_sex_walkers.gif", index=None)
    assert len(frames) == round(float(captions[1][0]) * 15)
    # explained variance, scores, viewpoints, the predicted walkers' map, the k-sensitivity, and
    # per axis loadings, fit and the pattern's walkers: nothing else is a PNG.
    assert animated.count("data:image/png;base64,") == 5 + 3 * len(axes)
    still = _report(reports, "still")
    assert "data:image/gif;base64," not in still
    assert still.count("data:image/png;base64,") == 5 + 4 * len(axes)
    assert still.count("<figcaption>Still frame at t = 0 (the right ankle furthest in front of the "
                       "left); no animation was made.</figcaption>") == len(axes)
    assert "<img" not in _report(reports, "bare")


def test_no_table_has_a_blank_column(reports):
    report = _report(reports, "animated")
    assert "4. Predicted walkers" in report
    headers = re.findall(r"<th(?: class=text)?>(.*?)</th>", report)
    assert headers and all(h.strip() for h in headers)
    rows = re.findall(r"<tr>(.*?)</tr>", report)
    # every row has as many cells as its table's header
    for table in re.findall(r"<table>(.*?)</table>", report):
        lengths = {len(re.findall(r"<t[hd]", row)) for row in re.findall(r"<tr>(.*?)</tr>", table)}
        assert len(lengths) == 1, table[:200]
    assert rows
    assert "<th>p (distance)</th>" in report and "<th>p (residual)</th>" in report


def test_report_says_which_predictions_are_clipped(reports):
    report = _report(reports, "animated")
    assert ("Predictions and interval ends of the rated scales (happy) are clipped to the rating "
            "scale, 1–6: a mean rating cannot lie outside it, so clipping only moves a value "
            "towards the true one and never lowers the coverage. Attribute axes (weight, age) are "
            "not clipped.") in report


def test_summary_of_what_was_written(reports):
    assert written_summary(reports["animated"]) == (
        "report.html, axes.json, predictions.csv, 6 tables (CSV), viewpoint_effects.txt, "
        "21 figures and 4 animations in figures/")
    assert written_summary(reports["still"]).endswith("21 figures in figures/ (no animations)")
    assert written_summary(reports["bare"]) == (
        "report.html, axes.json, predictions.csv, 6 tables (CSV), viewpoint_effects.txt, "
        "no figures")


MEASURE = """() => ({
  page: document.documentElement.scrollWidth,
  tables: [...document.querySelectorAll('div.table')].filter(d => d.scrollWidth > d.clientWidth + 1)
          .map(d => d.querySelector('th').parentElement.textContent),
  images: [...document.images].map(i => ({alt: i.alt, nw: i.naturalWidth, nh: i.naturalHeight,
                                           w: i.clientWidth, h: i.clientHeight,
                                           top: Math.round(i.getBoundingClientRect().top)})),
})"""


@browser_test
def test_figures_keep_their_aspect_ratio_at_any_width(reports, chromium):
    """In the run's one Chromium (conftest's ``chromium``: a second Playwright in the same process
    fails once that one has started, so the test failed after any browser test); a page gets two
    minutes to load, not Playwright's 30 s, which a busy machine can take for the animations."""
    page = (reports["animated"] / "report.html").as_uri()
    measured = {}
    for width in WIDTHS:
        tab = chromium.new_page(viewport={"width": width, "height": 900})
        try:
            tab.goto(page, timeout=120_000)
            measured[width] = tab.evaluate(MEASURE)
        finally:
            tab.close()
    for width, found in measured.items():
        assert found["page"] <= width, f"the page overflows a {width} px window: {found['page']}"
        # Tables wider than the column scroll inside it; at 900 px and more none needs to.
        assert width < 900 or not found["tables"], (width, found["tables"])
        assert len(found["images"]) == 5 + 4 * 4
        for image in found["images"]:
            where = f"{image['alt']} at {width} px: {image}"
            assert image["nw"] > 0 and image["w"] > 0, where
            # Scaled uniformly (within a pixel of rounding), and never beyond its own size.
            assert image["h"] == pytest.approx(image["w"] * image["nh"] / image["nw"], abs=1.0), where
            assert image["w"] <= image["nw"], where
    # At 1200 px the loadings and the leave-one-out plot of an axis sit side by side, each at its
    # size at 100 dpi (half the pixels of its 200-dpi PNG); at 600 px they are stacked, each scaled
    # to the column.
    for width, side_by_side in ((1200, True), (600, False)):
        images = measured[width]["images"]
        for i, image in enumerate(images):
            if image["alt"] == "loadings":
                fit = images[i + 1]
                assert fit["alt"] == "held-out fit"
                assert (fit["top"] == image["top"]) == side_by_side, (width, image, fit)
                if side_by_side:
                    assert (image["w"], fit["w"]) == (image["nw"] / 2, fit["nw"] / 2)


def test_printed_predictions_say_that_ratings_are_clipped(reports, small_set_dir, tmp_path, capsys):
    assert main(["predict", "--axes", str(reports["animated"] / "axes.json"), "--walkers",
                 str(small_set_dir), "--out", str(tmp_path / "p.csv"), "--flag-p", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:8] == ["walker", "distance", "p(dist)", "residual×", "p(res)",
                                    "p(feat)", "flagged", "happy"]
    assert lines[9].startswith("distance: Mahalanobis, from the training walkers (typical 1.7);")
    assert lines[9].endswith("flagged: p(dist) or p(res) < 0.05, or p(feat) < 0.05; axes: "
                             "prediction [95% interval], ratings clipped to 1-6")
