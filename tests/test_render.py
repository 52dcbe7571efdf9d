"""Rendering to PNG, GIF and MP4: what is in the pictures, and the refusals."""

from __future__ import annotations

import importlib.util

import imageio.v3 as iio
import numpy as np
import pytest
from scipy import ndimage

from stimuli.checks import ParameterError
from stimuli.render import (
    Panel,
    default_times,
    gif_frame_ms,
    render_grid,
    render_panels,
    render_walker,
)
from stimuli.synthesis import scramble
from stimuli.testing import example_coefficients
from stimuli.vector import make_vector

WALKER = make_vector(example_coefficients(), 0.95)
HAS_FFMPEG = importlib.util.find_spec("imageio_ffmpeg") is not None
needs_ffmpeg = pytest.mark.skipif(not HAS_FFMPEG, reason="MP4 needs the [mp4] extra "
                                                         "(imageio-ffmpeg), not installed")


def _blobs(image: np.ndarray) -> int:
    bright = image.max(axis=-1) > 128
    return ndimage.label(bright)[1]


def test_png_shows_fifteen_white_dots_on_black(tmp_path):
    path = render_walker(WALKER, tmp_path / "w.png", azimuth_deg=45, elevation_deg=10,
                         panel_px=400, times=np.array([0.2]))
    image = iio.imread(path)
    assert image.shape == (400, 400, 3)
    assert np.all(image[0, 0] == 0) and image.max() == 255
    assert _blobs(image) == 15


def test_colours_are_settable(tmp_path):
    path = render_walker(WALKER, tmp_path / "w.png", foreground="black", background="white",
                         azimuth_deg=45)
    image = iio.imread(path)
    assert np.all(image[0, 0] == 255) and image.min() == 0


def test_sticks_draw_more_than_points(tmp_path):
    points = iio.imread(render_walker(WALKER, tmp_path / "p.png", azimuth_deg=45))
    sticks = iio.imread(render_walker(WALKER, tmp_path / "s.png", azimuth_deg=45, style="sticks"))
    assert (sticks.max(axis=-1) > 128).sum() > 3 * (points.max(axis=-1) > 128).sum()
    assert _blobs(sticks) == 1  # one connected figure


def test_inverted_picture_is_upside_down(tmp_path):
    upright = iio.imread(render_walker(WALKER, tmp_path / "u.png", azimuth_deg=45)).max(axis=-1)
    inverted = iio.imread(render_walker(WALKER, tmp_path / "i.png", azimuth_deg=45,
                                        inverted=True)).max(axis=-1)
    rows_up = np.nonzero(upright.max(axis=1) > 128)[0]
    rows_inv = np.nonzero(inverted.max(axis=1) > 128)[0]
    # the head dot is alone at the top upright; at the bottom inverted
    assert upright[rows_up[0]].astype(bool).sum() < upright[rows_up[-1]].astype(bool).sum()
    assert inverted[rows_inv[-1]].astype(bool).sum() < inverted[rows_inv[0]].astype(bool).sum()


def test_gif_is_a_seamless_two_cycle_loop(tmp_path):
    path = render_walker(WALKER, tmp_path / "w.gif", fps=20)
    frames = iio.imread(path)
    expected = default_times([WALKER], 20)
    assert frames.shape[0] == len(expected) == round(2 * 20 / 0.95)
    step = expected[1] - expected[0]
    assert expected[-1] + step == pytest.approx(2 / 0.95)


@needs_ffmpeg
def test_mp4_is_readable(tmp_path):
    path = render_walker(WALKER, tmp_path / "w.mp4", times=np.arange(10) / 25, panel_px=160)
    frames = list(iio.imiter(path))
    assert len(frames) == 10 and frames[0].shape == (160, 160, 3)


def test_grid_has_a_panel_per_walker_and_view(tmp_path):
    vectors = [WALKER, scramble(WALKER, seed=1)]
    path = render_grid(vectors, tmp_path / "g.png", row_labels=["intact", "scrambled"],
                       azimuths_deg=(0, 45, 90), panel_px=160)
    image = iio.imread(path)
    assert image.shape == (320, 480, 3)


def test_refusals(tmp_path):
    path = render_walker(WALKER, tmp_path / "w.png")
    with pytest.raises(FileExistsError, match="exists; choose a new file name"):
        render_walker(WALKER, path)
    render_walker(WALKER, path, overwrite=True)
    with pytest.raises(ValueError, match=r"'path suffix'.*'.png', '.gif', '.mp4', '.svg' and "
                                         r"'.pdf', but got '.jpg'"):
        render_walker(WALKER, tmp_path / "w.jpg")
    with pytest.raises(ValueError, match="'style'.*but got 'dots'"):
        render_walker(WALKER, tmp_path / "x.png", style="dots")
    with pytest.raises(ValueError, match="A PNG holds one frame"):
        render_walker(WALKER, tmp_path / "y.png", times=np.arange(3) / 10)
    with pytest.raises(ValueError, match="'panels' is empty"):
        render_panels([], tmp_path / "z.png")
    with pytest.raises(ValueError, match="226 entries"):
        render_panels([Panel(np.zeros(3))], tmp_path / "z.png")
    with pytest.raises(ValueError, match="2 row labels for 1 walkers"):
        render_grid([WALKER], tmp_path / "z.png", row_labels=["a", "b"])
    # Frames that would not fit in memory are refused before any is made (a MemoryError before).
    with pytest.raises(ParameterError, match=r"^The 'times' parameter would make 2,000 frames of "
                                             r"1200×400 pixels, 2.9 GB; .* at most 2 GB"):
        render_panels([Panel(WALKER)] * 3, tmp_path / "z.gif", times=np.zeros(2000), panel_px=400)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.png"]


@pytest.mark.parametrize("fps", [15, 25, 30, 50, 7.3])
def test_gif_frame_times_add_up(tmp_path, fps):
    """A GIF's frames last whole centiseconds; they alternate so that every frame starts within
    5 ms of k / fps and the loop lasts n / fps to the centisecond (read back from the file;
    the encoder merges a frame equal to the one before into it)."""
    from PIL import Image

    times = np.arange(24) / fps
    path = render_walker(WALKER, tmp_path / "w.gif", fps=fps, times=times, panel_px=64)
    with Image.open(path) as gif:
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
    assert len(durations) > 12 and all(d % 10 == 0 and d >= 20 for d in durations)
    starts = np.concatenate([[0], np.cumsum(durations)]) / 1000.0
    assert starts[-1] == pytest.approx(24 / fps, abs=0.005)
    nearest = np.abs(starts[:, None] - np.arange(25)[None, :] / fps).min(axis=1)
    assert nearest.max() <= 0.005 + 1e-12


def test_gif_frame_ms_examples():
    assert gif_frame_ms(3, 15) == [70, 60, 70] and sum(gif_frame_ms(15, 15)) == 1000
    assert gif_frame_ms(4, 30) == [30, 40, 30, 30] and sum(gif_frame_ms(30, 30)) == 1000
    assert gif_frame_ms(5, 25) == [40] * 5


def test_render_refuses_what_cannot_be_drawn(tmp_path):
    with pytest.raises(ValueError, match=r"'fps' parameter. Allowed range is \[1, 50\], but "
                                         r"got 60"):
        render_walker(WALKER, tmp_path / "fast.gif", fps=60)
    if HAS_FFMPEG:  # an MP4 may be faster than a GIF
        render_walker(WALKER, tmp_path / "fast.mp4", fps=60, times=np.arange(4) / 60, panel_px=64)
    for times in (np.array([]), np.array([0.0, np.nan])):
        with pytest.raises(ValueError, match="'times' parameter must be one or more finite "
                                             "times"):
            render_walker(WALKER, tmp_path / "t.gif", times=times)
    still = WALKER.copy()
    still[-1] = 0.0
    with pytest.raises(ValueError, match="Panel 1 .a.: the walker's gait frequency is 0 Hz; only a "
                                         "walker with a positive gait frequency can be drawn"):
        render_walker(still, tmp_path / "s.png", title="a")
    assert not any(tmp_path.glob("[ts].*")) and not (tmp_path / "fast.gif").exists()


@pytest.mark.parametrize("labels, dpi", [(["−3 SD (more sad)", "mean"], 100.0),
                                         (["a label too long to share the line", "b"], 200.0)])
def test_titles_stand_where_matplotlib_would_place_them(tmp_path, monkeypatch, labels, dpi):
    """The panels' titles are given their place (y = 1, which skips matplotlib's automatic
    placement, the slow part of a still); the pixels are those of the automatic placement, on one
    line and on two."""
    import matplotlib.axes

    vectors = [WALKER, scramble(WALKER, seed=1)]
    given = iio.imread(render_grid(vectors, tmp_path / "given.png", row_labels=labels,
                                   panel_px=160, dpi=dpi))
    set_title = matplotlib.axes.Axes.set_title

    def automatic(self, label, *args, y=None, **kwargs):
        return set_title(self, label, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "set_title", automatic)
    placed = iio.imread(render_grid(vectors, tmp_path / "auto.png", row_labels=labels,
                                    panel_px=160, dpi=dpi))
    assert np.array_equal(given, placed)
    assert (given[:20].max(axis=-1) > 128).any()  # the titles are drawn
