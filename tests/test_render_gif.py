"""The grey GIF writer: the same decoded frames, frame count, durations and read-back shape as
Pillow's own optimising writer (which it replaces, five times quicker), on planted frames."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image, ImageSequence

from stimuli.render import Panel, _write_grey_gif, render_panels, render_walker
from stimuli.testing import example_coefficients
from stimuli.vector import make_vector

WALKER = make_vector(example_coefficients(), 0.95)


def _decoded(path) -> tuple[np.ndarray, list[int]]:
    """Every frame as a viewer shows it (RGB, composited over the frames before), and the
    durations."""
    with Image.open(path) as gif:
        frames, durations = [], []
        for frame in ImageSequence.Iterator(gif):
            frames.append(np.asarray(frame.convert("RGB")))
            durations.append(frame.info["duration"])
    return np.stack(frames), durations


def _pillows(path, frames, durations) -> None:
    """What render wrote before: Pillow's writer with its optimisation (the default)."""
    iio.imwrite(path, frames, extension=".gif", duration=durations, loop=0)


def _planted(kind: str) -> np.ndarray:
    rng = np.random.default_rng(7)
    frames = np.zeros((6, 40, 56), np.uint8)
    if kind == "all levels":  # no grey level left for transparency
        frames[:] = rng.integers(0, 256, frames.shape)
        frames[0].flat[:256] = np.arange(256)
    elif kind == "levels from 0":  # 0, 1, 2, ...: a palette that reads back as grey (mode L)
        frames[:] = rng.integers(0, 4, frames.shape)
    else:  # dots moving on black, with gaps between the grey levels used
        for k in range(len(frames)):
            frames[k, 5 + 3 * k:12 + 3 * k, 10:20] = 255
            frames[k, 30, 40 - k] = 128
    if kind == "repeats":  # equal neighbours are merged into one frame
        frames[2] = frames[1]
        frames[3] = frames[1]
        frames[5] = frames[4]
    if kind == "one frame":
        frames[1:] = frames[0]
    return frames


@pytest.mark.parametrize("kind", ["moving dots", "all levels", "levels from 0", "repeats",
                                  "one frame"])
def test_grey_gif_reads_back_as_pillows_own(tmp_path, kind):
    frames = _planted(kind)
    durations = [70, 60, 70, 70, 60, 70]
    _write_grey_gif(tmp_path / "new.gif", frames, durations)
    _pillows(tmp_path / "old.gif", frames, durations)
    new, new_ms = _decoded(tmp_path / "new.gif")
    old, old_ms = _decoded(tmp_path / "old.gif")
    assert new_ms == old_ms and sum(new_ms) == sum(durations)
    assert np.array_equal(new, old)
    starts = [k for k in range(len(frames)) if not k or not np.array_equal(frames[k],
                                                                            frames[k - 1])]
    assert np.array_equal(new, np.repeat(frames[starts][..., None], 3, axis=-1))
    assert iio.imread(tmp_path / "new.gif", index=None).shape == \
        iio.imread(tmp_path / "old.gif", index=None).shape


def test_gif_frames_are_the_stills_at_their_times(tmp_path):
    """Every decoded frame of a rendered GIF is, pixel for pixel, the PNG still at its time."""
    times = np.arange(5) / 12.5
    panels = [Panel(WALKER, 0.0, 0.0, "0°"), Panel(WALKER, 90.0, 0.0, "90°")]
    gif, durations = _decoded(render_panels(panels, tmp_path / "w.gif", times=times, fps=12.5,
                                            panel_px=96))
    assert len(gif) == len(times) and durations == [80] * 5
    for k, time in enumerate(times):
        still = iio.imread(render_panels(panels, tmp_path / f"{k}.png", times=[time],
                                         panel_px=96))
        assert np.array_equal(gif[k], still), k


def test_a_coloured_gif_keeps_its_colours(tmp_path):
    """Frames that are not grey go to Pillow's quantising writer, as before."""
    path = render_walker(WALKER, tmp_path / "red.gif", times=np.arange(3) / 10, fps=10,
                         foreground="red", panel_px=64)
    frames, _ = _decoded(path)
    assert len(frames) == 3
    red = frames[..., 0] > 128
    assert red.any() and not (frames[..., 1][red] > 128).any()
