"""Figures for papers: PNGs at 200 dpi (shown at their 100-dpi size in the report), SVG/PDF copies
with ``--figure-format``, walker grids with readable dots and the poles named; and what
``analysis run`` shows while it works (progress lines) and at the end (the reliability line)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from analysis import figures
from analysis.cli import main
from analysis.htmlkit import image, png_width
from analysis.pipeline import run_analysis
from analysis.report import numbered
from analysis.testing import simulate_study
from stimuli.checks import ParameterError
from stimuli.render import Panel, render_grid, render_panels
from stimuli.testing import example_coefficients
from stimuli.vector import make_vector

WALKER = make_vector(example_coefficients(), 0.95)


@pytest.fixture(scope="module")
def study(tmp_path_factory, small_set, small_set_dir):
    """A small rated study (one scale, two observers) and its analysis in memory."""
    root = tmp_path_factory.mktemp("print")
    simulate_study(root / "ratings", small_set.ids, {"happy:sad": np.linspace(-1.5, 1.5, 8)},
                   observers_per_scale=2, simulated=False, walker_set_dir=small_set_dir)
    analysis = run_analysis(root / "ratings", small_set_dir, n_components=3, n_permutations=0,
                            progress=False)
    return root, analysis


@pytest.fixture(scope="module")
def run_svg(study, small_set_dir, tmp_path_factory):
    """``analysis run --figure-format svg`` on the study: (out, stdout, stderr)."""
    root, _ = study
    out = tmp_path_factory.mktemp("svg") / "analysis"
    capture = pytest.MonkeyPatch()
    import io
    import sys

    stdout, stderr = io.StringIO(), io.StringIO()
    capture.setattr(sys, "stdout", stdout)
    capture.setattr(sys, "stderr", stderr)
    try:
        status = main(["run", "--ratings", str(root / "ratings"), "--walkers", str(small_set_dir),
                       "--out", str(out), "--components", "3", "--permutations", "0",
                       "--no-animations", "--figure-format", "svg"])
    finally:
        capture.undo()
    assert status == 0, stderr.getvalue()
    return out, stdout.getvalue(), stderr.getvalue()


def _dpi(path: Path) -> tuple[float, float]:
    with Image.open(path) as picture:
        return picture.info["dpi"]


def test_pngs_are_200_dpi_with_svg_copies_listed_in_the_manifest(run_svg):
    out, _, _ = run_svg
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 8
    for png in pngs:
        assert _dpi(png) == pytest.approx((200, 200), abs=0.1), png.name
        svg = png.with_suffix(".svg")
        assert svg.read_text(encoding="utf-8").lstrip().startswith("<?xml"), svg.name
    # The loadings figure is 5.6 × 3.0 inches: 1120 × 600 pixels.
    assert iio.imread(out / "figures" / "axis_happy_loadings.png").shape[:2] == (600, 1120)
    files = json.loads((out / "analysis-run.json").read_text(encoding="utf-8"))["files"]
    assert {f"figures/{p.name}" for p in (out / "figures").iterdir()} <= set(files)
    report = (out / "report.html").read_text(encoding="utf-8")
    assert "Each PNG figure is also written as SVG, with the same name, for print." in report


def test_the_summary_says_the_figures_were_written_as_svg_too(run_svg):
    _, printed, _ = run_svg
    assert re.search(r"^wrote .*\d+ figures in figures/ \(no animations\); each figure also as "
                     r"SVG\) in \d+\.\d s$", printed, re.M), printed


def test_an_svg_walker_grid_has_vector_dots(run_svg):
    out, _, _ = run_svg
    svg = (out / "figures" / "axis_happy_walkers.svg").read_text(encoding="utf-8")
    # 9 panels of 15 dots: matplotlib writes a scatter's marker once and uses it per dot.
    assert len(re.findall(r'<use xlink:href="#m', svg)) == 9 * 15
    assert "more sad" in svg and "more happy" in svg


def test_another_run_replaces_a_run_with_vector_copies(run_svg, study, small_set_dir):
    out, _, _ = run_svg
    root, _ = study
    status = main(["run", "--ratings", str(root / "ratings"), "--walkers", str(small_set_dir),
                   "--out", str(out), "--components", "3", "--permutations", "0", "--no-figures",
                   "--overwrite"])
    assert status == 0
    assert not (out / "figures").exists()


def test_progress_lines_and_the_reliability_line(run_svg):
    _, printed, shown = run_svg
    lines = shown.splitlines()
    stamped = [line for line in lines if re.match(r"\[\s*\d+\.\d s\] ", line)]
    assert stamped and stamped[0].endswith("and the sessions in " + stamped[0].split(" in ")[-1])
    assert any("Read " in line and "walkers" in line for line in stamped)
    assert any("axes fitted; writing the tables, figures and the report" in line
               for line in stamped)
    assert re.search(r"figures: \d+ written \(the last [a-z_]+\.(png|svg)\)", shown)
    times = [float(re.match(r"\[\s*(\d+\.\d) s\]", line).group(1)) for line in stamped]
    assert times == sorted(times)
    assert not [line for line in lines if line.startswith("INFO")]  # not the -v log
    reliability = re.search(r"^  happy:sad +ICC\(2,k\) = (\d\.\d\d) \[(\d\.\d\d), (\d\.\d\d)\], "
                            r"ICC\(2,1\) = \d\.\d\d \[.*\], Cronbach's α = \d\.\d\d \[.*\] "
                            r"\(2 observers, \d+ walkers\)$", printed, re.M)
    assert reliability, printed
    value, low, high = map(float, reliability.groups())
    assert low <= value <= high
    assert printed.index("reliability (") < printed.index("axis ")


def test_verbose_shows_the_log_instead_of_the_progress(study, small_set_dir, tmp_path, capsys):
    root, _ = study
    status = main(["run", "--ratings", str(root / "ratings"), "--walkers", str(small_set_dir),
                   "--out", str(tmp_path / "a"), "--components", "3", "--permutations", "0",
                   "--no-figures", "-v"])
    assert status == 0
    shown = capsys.readouterr().err
    assert not re.search(r"^\[\s*\d+\.\d s\]", shown, re.M)


@pytest.mark.parametrize("argv, message", [
    (["--figure-format", "eps"], "argument --figure-format: invalid choice: 'eps' (choose from "
                                 "svg, pdf)"),
    (["--figure-format", "pdf", "--no-figures"], "--figure-format pdf writes the figures in "
                                                  "another format too, but --no-figures draws "
                                                  "none; give one or the other."),
])
def test_bad_figure_formats_are_refused(argv, message, study, small_set_dir, tmp_path, capsys):
    root, _ = study
    try:
        status = main(["run", "--ratings", str(root / "ratings"), "--walkers", str(small_set_dir),
                       "--out", str(tmp_path / "a"), *argv])
    except SystemExit as exit:
        status = exit.code
    assert status != 0
    assert message.replace("'", "") in capsys.readouterr().err.replace("'", "")
    assert not (tmp_path / "a").exists()


def test_figure_options_refuse_an_unknown_format():
    with pytest.raises(ParameterError, match=r"'figure_format'.*'svg' and 'pdf', but got 'eps'"):
        with figures.figure_options(("eps",)):
            pass


def test_poles_name_the_ends_of_each_axis(study):
    _, analysis = study
    by_name = {r.axis.name: r for r in analysis.axes}
    assert figures.grid_labels(by_name["happy"]) == ["\u22123 SD (more sad)", "mean",
                                                     "+3 SD (more happy)"]
    assert figures.poles(by_name["sex"]) == ("more female", "more male")
    assert figures.poles(by_name["weight_kg"]) == ("lighter", "heavier")


def test_a_report_grid_has_readable_dots_and_named_poles(study, tmp_path):
    _, analysis = study
    result = next(r for r in analysis.axes if r.axis.name == "happy")
    path = figures.axis_walkers(analysis.space, result, tmp_path / "grid.png")
    picture = iio.imread(path).max(axis=-1)
    assert picture.shape == (1200, 1200)  # 3 × 3 panels of 2 inches at 200 dpi
    assert _dpi(path) == pytest.approx((200, 200), abs=0.1)
    # The bottom-left panel (no title text): 15 dots, each about 12 pixels across (1.5 mm at
    # 200 dpi), not the 6-pixel dots of a 100-dpi picture.
    panel = picture[900:, :400] > 128
    labels, n = ndimage.label(panel)
    assert n <= 15  # dots of the 0° view may touch
    sizes = ndimage.sum(panel, labels, range(1, n + 1))
    assert np.median(sizes) == pytest.approx(np.pi * 6 ** 2, rel=0.25)


def test_grid_titles_move_the_viewpoint_to_a_second_line_when_long(tmp_path):
    # matplotlib's SVG names each line of text in a comment.
    long = render_grid([WALKER, WALKER], tmp_path / "long.svg",
                       row_labels=["+3 SD (more relaxed)", "mean"], panel_px=144)
    lines = re.findall(r"<!-- (.*?) -->", long.read_text(encoding="utf-8"))
    assert lines == ["+3 SD (more relaxed)", "0°", "+3 SD (more relaxed)", "30°",
                     "+3 SD (more relaxed)", "90°", "mean", "0°", "mean", "30°", "mean", "90°"]
    short = render_grid([WALKER], tmp_path / "short.svg", row_labels=["mean"], panel_px=144)
    assert re.findall(r"<!-- (.*?) -->", short.read_text(encoding="utf-8")) == [
        "mean, 0°", "mean, 30°", "mean, 90°"]


def test_vector_stills_and_their_refusals(tmp_path):
    pdf = render_panels([Panel(WALKER, 30, 0, "a walker")], tmp_path / "w.pdf", dpi=200)
    assert pdf.read_bytes().startswith(b"%PDF")
    with pytest.raises(ValueError, match="An SVG holds one frame; got 3 times"):
        render_panels([Panel(WALKER)], tmp_path / "w.svg", times=np.arange(3) / 10)
    with pytest.raises(ValueError, match=r"'dpi' parameter. Allowed range is \[50, 600\], but got 1000"):
        render_panels([Panel(WALKER)], tmp_path / "w.png", dpi=1000)
    with pytest.raises(FileExistsError, match="exists; choose a new file name"):
        render_panels([Panel(WALKER)], pdf)


def test_the_report_shows_a_200_dpi_png_at_its_100_dpi_size(tmp_path):
    render_panels([Panel(WALKER)], tmp_path / "hi.png", panel_px=400, dpi=200)
    render_panels([Panel(WALKER)], tmp_path / "lo.png", panel_px=400)
    assert png_width((tmp_path / "hi.png").read_bytes()) == 200
    assert png_width((tmp_path / "lo.png").read_bytes()) is None
    assert png_width(b"GIF89a") is None
    assert ' width="200" ' in image(tmp_path / "hi.png", "a walker")
    assert "width=" not in image(tmp_path / "lo.png", "a walker")


def test_sections_are_numbered_in_order_and_must_open_with_a_heading():
    assert numbered(["<h2>5. Axes</h2><p>x</p>", "<h2>The data</h2>"]) == [
        "<h2>1. Axes</h2><p>x</p>", "<h2>2. The data</h2>"]
    with pytest.raises(ValueError, match=r"Report section 1 does not open with an <h2> heading: "
                                         r"'<p>no heading</p>'"):
        numbered(["<p>no heading</p>"])


def test_many_observers_get_one_heat_map_row_each(tmp_path, small_set):
    """26 observer panels (13 per scale) become a heat map per scale, an observer a row: a study
    of hundreds of observers stays a figure one can open (120 observers took 61 s and
    2560 × 14480 px as panels)."""
    from analysis.ratings import read_ratings

    rng = np.random.default_rng(3)
    traits = {s: rng.normal(size=len(small_set)) for s in ("happy:sad", "nervous:relaxed")}
    simulate_study(tmp_path / "r", small_set.ids, traits, observers_per_scale=13,
                   viewpoints=(0,), seed=2)
    data = read_ratings(tmp_path / "r", small_set.ids, include_simulated=True)
    assert data.trials[["scale", "observer"]].drop_duplicates().shape[0] == 26
    path = figures.score_distributions(data, tmp_path / "scores.png")
    height, width = iio.imread(path).shape[:2]
    # two heat maps (3.4 in each, a row of 0.06 in per observer), not 7 rows of 4 panels (17.2 in)
    assert (width, height) == (round(7.6 * figures.DPI), round((2.0 + 0.06 * 13) * figures.DPI))
    few = read_ratings(tmp_path / "r", small_set.ids, include_simulated=True)
    few.trials = few.trials[few.trials["observer"].isin(["s01", "s02", "s03", "s04"])]
    panels = iio.imread(figures.score_distributions(few, tmp_path / "few.png")).shape[:2]
    assert panels == (round(2.8 * figures.DPI), round(12.8 * figures.DPI))  # a panel each
