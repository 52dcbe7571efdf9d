"""Rendering walkers to files: PNG frames, GIF and MP4 animations, grids of walkers; SVG and PDF
stills (vector dots, for papers).

Drawing uses matplotlib's Agg canvas (no display needed); animations are written with Pillow (GIF:
grey frames through :func:`_write_grey_gif`, coloured ones through imageio) and imageio (MP4,
through the ffmpeg binary that the ``imageio-ffmpeg`` package ships: the ``mp4`` extra,
``pip install 'eigenwalkers[mp4]'``, which the plain install leaves out). Every panel
of a picture uses the same millimetres-per-pixel scale, so sizes can be compared across panels.
"""

from __future__ import annotations

import importlib.util
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .checks import ParameterError, check_number, check_option
from .files import write_new
from .synthesis import invert, posture, project, segments
from .vector import check_vector, split_vector

logger = logging.getLogger(__name__)

FORMATS = (".png", ".gif", ".mp4")
"""What ``render --out`` writes: a PNG still, a GIF or MP4 animation."""
VECTOR_FORMATS = (".svg", ".pdf")
"""Stills with vector dots (:func:`render_panels` only; the figures of ``analysis run
--figure-format``)."""
STILL_FORMATS = (".png", *VECTOR_FORMATS)
STYLES = ("points", "sticks")


def check_mp4_writer() -> None:
    """Refuse MP4 up front when the ffmpeg binary of ``imageio-ffmpeg`` (the ``mp4`` extra) is
    missing, instead of failing inside imageio after every frame was drawn."""
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        raise ValueError("Writing MP4 needs the ffmpeg binary of the imageio-ffmpeg package, which "
                         "the plain install leaves out (165 MB): pip install 'eigenwalkers[mp4]', "
                         "or write a .gif instead.")


@dataclass
class Panel:
    """One walker drawn from one viewpoint.

    Attributes
    ----------
    vector : ndarray, shape (226,)
    azimuth_deg, elevation_deg : float
        Viewpoint (see :mod:`stimuli.synthesis`).
    title : str
        Text drawn above the panel (empty for none).
    """

    vector: np.ndarray
    azimuth_deg: float = 0.0
    elevation_deg: float = 0.0
    title: str = ""


def _screen_points(panel: Panel, times: np.ndarray, inverted: bool) -> np.ndarray:
    points = project(posture(panel.vector, times), panel.azimuth_deg, panel.elevation_deg)
    if inverted:
        cycle = _cycle_points(panel)
        points = invert(points, 0.5 * (cycle[..., 1].min() + cycle[..., 1].max()))
    return points


def _cycle_points(panel: Panel, n: int = 48) -> np.ndarray:
    _, frequency = split_vector(panel.vector)
    times = np.arange(n) / (n * float(frequency))
    return project(posture(panel.vector, times), panel.azimuth_deg, panel.elevation_deg)


MAX_FRAMES_BYTES = 2e9
"""The most memory the frames of one picture may take (RGB bytes): 2 GB, e.g. 4,000 frames of
400 × 400 pixels, or 80 s at 50 frames per second."""

def check_frame_memory(n_frames: int, n_panels: int, n_columns: int, panel_px: int) -> None:
    """Refuse a picture whose frames would take more than :data:`MAX_FRAMES_BYTES`.

    Raises
    ------
    ParameterError
        Naming ``times``, with the number of frames, their size and the memory they would take.
    """
    width = n_columns * int(panel_px)
    height = math.ceil(n_panels / n_columns) * int(panel_px)
    size = n_frames * width * height * 3
    if size > MAX_FRAMES_BYTES:
        raise ParameterError("times", f"{{The}} would make {n_frames:,} frames of {width}×{height} "
                             f"pixels, {size / 1e9:,.1f} GB; the frames of a picture are made in "
                             f"memory, at most {MAX_FRAMES_BYTES / 1e9:g} GB: make it shorter, or "
                             "lower the frame rate or the picture size.")


GIF_MAX_FPS = 50.0
"""Fastest GIF frame rate: browsers draw a frame of under 2 centiseconds for 10."""


def gif_frame_ms(n_frames: int, fps: float) -> list[int]:
    """Durations of ``n_frames`` GIF frames in ms, whole centiseconds (all a GIF can hold).

    Frame k lasts round(100 (k + 1) / fps) − round(100 k / fps) cs, so that frame k starts within
    5 ms of k / fps and the frames together last n_frames / fps to the nearest centisecond. At
    15 fps the frames alternate 7, 6, 7 cs; a plain 1000 / fps ms would be cut to 6 cs by the
    encoder and play 11% fast.
    """
    edges = np.round(100.0 * np.arange(n_frames + 1) / fps).astype(int)
    return (10 * np.diff(edges)).tolist()


def default_times(vectors: Sequence[np.ndarray], fps: float, cycles: float = 2.0) -> np.ndarray:
    """Frame times covering ``cycles`` gait cycles of the first walker, ending where they began.

    With one walker the animation loops seamlessly; with several, each walks at its own frequency.
    """
    _, frequency = split_vector(check_vector(vectors[0]))
    n = max(int(round(cycles * fps / float(frequency))), 1)
    return np.arange(n) * (cycles / float(frequency)) / n


TITLE_POINTS = 9.0
CHAR_WIDTH = 0.6
"""Titles are 9 points (at most); a character is about 0.6 of the font size wide."""


def title_points(titles: Sequence[str], panel_px: int, dpi: float) -> float:
    """The font size of the panels' titles: :data:`TITLE_POINTS`, or less (down to 6) so that the
    longest line fits 95% of a panel's width."""
    longest = max((len(line) for title in titles for line in title.splitlines()), default=0)
    if not longest:
        return TITLE_POINTS
    fitting = 0.95 * panel_px / (longest * CHAR_WIDTH) * 72 / dpi
    return float(min(TITLE_POINTS, max(6.0, fitting)))


def _draw(panels: Sequence[Panel], times: np.ndarray, *, n_columns: int, panel_px: int,
          style: str, inverted: bool, dot_px: float, foreground: str, background: str,
          dpi: float):
    """The figure with every panel at its first time: (figure, canvas, [(points, dots, lines)]).

    Sizes in pixels (panels, dots, sticks) stay pixels at any ``dpi``; text is in points, so a
    higher ``dpi`` draws it larger in pixels (9-point titles are 12.5 pixels high at 100 dpi, 25
    at 200)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    n_rows = math.ceil(len(panels) / n_columns)
    figure = Figure(figsize=(n_columns * panel_px / dpi, n_rows * panel_px / dpi), dpi=dpi,
                    facecolor=background)
    canvas = FigureCanvasAgg(figure)

    # One scale for all panels: the tallest figure fills 80% of a panel's height (70% below a
    # title, 62% below a title of two lines, which then keeps its distance from the head).
    extents = [_cycle_points(p) for p in panels]
    title_lines = max(len(p.title.splitlines()) for p in panels)
    titled = title_lines > 0
    title_size = title_points([p.title for p in panels], panel_px, dpi)
    fill = 0.8 if not titled else 0.7 if title_lines == 1 else 0.62
    half = 0.5 * max(max(np.ptp(e[..., 0]), np.ptp(e[..., 1])) for e in extents) / fill

    artists = []
    for i, (panel, extent) in enumerate(zip(panels, extents)):
        axes = figure.add_subplot(n_rows, n_columns, i + 1)
        axes.set_facecolor(background)
        axes.set_axis_off()
        axes.set_aspect("equal")
        cx = 0.5 * (extent[..., 0].min() + extent[..., 0].max())
        cy = 0.5 * (extent[..., 1].min() + extent[..., 1].max())
        axes.set_xlim(cx - half, cx + half)
        axes.set_ylim(cy - half, cy + half)
        if panel.title:
            # y = 1 is where matplotlib's automatic placement leaves the title of an axes without
            # ticks above it; given, it skips that placement, which measures the hidden axes'
            # ticks at every draw (a third of a still's time).
            axes.set_title(panel.title, color=foreground, fontsize=title_size, y=1.0)
        points = _screen_points(panel, times, inverted)
        dots = lines = None
        if style == "sticks":
            lines = LineCollection(segments(points[0]), colors=foreground,
                                   linewidths=dot_px / 2 * 100 / dpi)
            axes.add_collection(lines)
        dots = axes.scatter(points[0, :, 0], points[0, :, 1], s=(72 / dpi * dot_px) ** 2,
                            c=foreground, linewidths=0)
        artists.append((points, dots, lines))
    # Room above each panel for its title: its lines of 9-point text, and a small gap.
    title_px = title_lines * title_size * 1.25 * dpi / 72 + 4 * dpi / 100 if titled else 0.0
    figure.subplots_adjust(left=0, right=1, bottom=0, top=1 - title_px / (n_rows * panel_px),
                           wspace=0, hspace=title_px / (panel_px - title_px))
    return figure, canvas, artists


def _frames(panels: Sequence[Panel], times: np.ndarray, *, progress: bool, **layout
            ) -> np.ndarray:
    """The frames: shape (n, height, width) of grey levels when every pixel of every frame is grey
    (red = green = blue, as white on black), else (n, height, width, 3) RGB."""
    from tqdm.auto import tqdm

    figure, canvas, artists = _draw(panels, times, **layout)
    # Blitting: the panels' backgrounds and titles are drawn once; each frame only the dots (and
    # sticks) are drawn over a copy of them.
    moving = [a for _, dots, lines in artists for a in (dots, lines) if a is not None]
    for artist in moving:
        artist.set_visible(False)
    canvas.draw()
    still = canvas.copy_from_bbox(figure.bbox)
    for artist in moving:
        artist.set_visible(True)
    height, width = np.asarray(canvas.buffer_rgba()).shape[:2]
    # One plane a frame while the pixels are grey (a third of the memory, and copying one of the
    # four bytes of each pixel is 20 times quicker than copying three); RGB from the first frame
    # that is not.
    grey = np.empty((len(times), height, width), np.uint8)
    rgb = None
    for k in tqdm(range(len(times)), desc="Rendering", unit="frame", disable=not progress):
        canvas.restore_region(still)
        for points, dots, lines in artists:
            if lines is not None:
                lines.set_segments(segments(points[k]))
                lines.axes.draw_artist(lines)
            dots.set_offsets(points[k])
            dots.axes.draw_artist(dots)
        pixels = np.asarray(canvas.buffer_rgba())
        if rgb is None:
            plane = grey[k]
            plane[...] = pixels[..., 0]
            if np.array_equal(plane, pixels[..., 1]) and np.array_equal(plane, pixels[..., 2]):
                continue
            rgb = np.empty((len(times), height, width, 3), np.uint8)
            rgb[:k] = grey[:k, :, :, None]
            grey = None
        rgb[k] = pixels[..., :3]
    return grey if rgb is None else rgb


def _write_grey_gif(path: Path, frames: np.ndarray, durations: Sequence[int]) -> None:
    """Write grey-level frames (n, height, width) as a looping GIF whose decoded frames are
    exactly ``frames``, as Pillow's own optimisation would, in a fifth of the time.

    Each frame after the first holds only what changed since the one before: the pixels left as
    they were are transparent (an index after the grey levels used), and Pillow crops the frame to
    the box that changed. A frame equal to the one before is merged into it (its duration added), as
    Pillow does. When the frames use all 256 grey levels, none is free for transparency, and the
    frames are written whole (Pillow too has no index to spare then).
    """
    from PIL import Image

    keep = [0, *(k for k in range(1, len(frames)) if not np.array_equal(frames[k], frames[k - 1]))]
    merged = np.add.reduceat(np.asarray(durations, dtype=int), keep).tolist()
    kept = [Image.fromarray(frames[k]) for k in keep]  # mode L
    # The palette holds the grey levels used, darkest first, as Pillow's optimisation makes it
    # (so the file reads back as before: a palette other than 0, 1, 2, ... reads as RGB).
    # (Pillow's histogram and point are 5 and 3 times quicker here than numpy's bincount and take.)
    levels = np.flatnonzero(np.sum([image.histogram() for image in kept], axis=0))
    index = np.zeros(256, np.uint8)
    index[levels] = np.arange(levels.size)
    palette = np.repeat(levels.astype(np.uint8), 3).tobytes()
    transparent = levels.size if levels.size < 256 else None
    images = []
    for k, grey in enumerate(kept):
        image = grey.point(index.tolist())
        if k and transparent is not None:
            indices = np.array(image)
            np.copyto(indices, np.uint8(transparent), where=frames[keep[k]] == frames[keep[k - 1]])
            image = Image.fromarray(indices)
            image.info["transparency"] = transparent
        image.putpalette(palette)  # mode P
        images.append(image)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=merged, loop=0, optimize=False)


def render_panels(panels: Sequence[Panel], path: Path | str, *, times: np.ndarray | None = None,
                  fps: float = 25.0, n_columns: int | None = None, panel_px: int = 320,
                  style: str = "points", inverted: bool = False, dot_px: float = 6.0,
                  foreground: str = "white", background: str = "black", dpi: float = 100.0,
                  overwrite: bool = False, progress: bool = False) -> Path:
    """Draw walkers to a PNG (one frame) or an animated GIF or MP4.

    Parameters
    ----------
    panels : sequence of Panel
        Walkers and viewpoints, laid out row by row.
    path : path-like
        Output file; its suffix decides the format: a still (.png; .svg or .pdf with vector dots and
        text, for papers) or an animation (.gif, .mp4).
    times : ndarray, optional
        Frame times in seconds. Defaults: t = 0 for a still; two gait cycles of the first walker
        for an animation (a seamless loop for one walker).
    fps : float
        Frames per second of an animation (1 to 240; at most 50 for a GIF, whose frames last whole
        centiseconds: :func:`gif_frame_ms`).
    n_columns : int, optional
        Panels per row (default: all in one row).
    panel_px : int
        Width and height of each panel in pixels (a multiple of 16 keeps MP4 encoders happy).
    style : {'points', 'sticks'}
        Point-light dots, or dots joined by the stick figure's bones.
    inverted : bool
        Draw the figures upside down.
    dot_px : float
        Dot diameter in pixels.
    foreground, background : str
        Matplotlib colours of the dots and of the background.
    dpi : float
        Pixels per inch (50 to 600): recorded in a PNG, the page size of an SVG or PDF (the
        picture's pixels over ``dpi``), and the scale of the titles, whose text is 9 points.
    overwrite : bool
        Replace an existing file (refused by default).
    progress : bool
        Show a progress bar.

    Returns
    -------
    Path
    """
    import imageio.v3 as iio

    path = Path(path)
    suffix = check_option("path suffix", path.suffix.lower(), (*FORMATS, *VECTOR_FORMATS))
    if suffix == ".mp4":
        check_mp4_writer()
    check_option("style", style, STYLES)
    check_number("fps", fps, low=1, high=GIF_MAX_FPS if suffix == ".gif" else 240)
    check_number("panel_px", panel_px, low=32, high=4096, integer=True)
    check_number("dot_px", dot_px, low=0.5, high=100)
    check_number("dpi", dpi, low=50, high=600)
    if not panels:
        raise ValueError("Nothing to render: 'panels' is empty.")
    for k, panel in enumerate(panels):
        panel.vector = check_vector(panel.vector)
        frequency = float(split_vector(panel.vector)[1])
        if not frequency > 0:
            where = f"Panel {k + 1}" + (f" ({panel.title})" if panel.title else "")
            raise ValueError(f"{where}: the walker's gait frequency is {frequency:g} Hz; only a "
                             "walker with a positive gait frequency can be drawn.")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; choose a new file name (or pass overwrite=True).")
    if n_columns is None:
        n_columns = len(panels)
    if times is None:
        times = (np.zeros(1) if suffix in STILL_FORMATS
                 else default_times([p.vector for p in panels], fps))
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if suffix in STILL_FORMATS and times.shape[0] != 1:
        raise ValueError(f"A{'n' if suffix == '.svg' else ''} {suffix[1:].upper()} holds one "
                         f"frame; got {times.shape[0]} times.")
    if times.ndim != 1 or times.shape[0] == 0 or not np.isfinite(times).all():
        raise ValueError(f"The 'times' parameter must be one or more finite times in seconds, but "
                         f"got {times.tolist()!r}.")
    check_frame_memory(times.shape[0], len(panels), n_columns, panel_px)

    layout = {"n_columns": n_columns, "panel_px": int(panel_px), "style": style,
              "inverted": inverted, "dot_px": dot_px, "foreground": foreground,
              "background": background, "dpi": float(dpi)}
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix in VECTOR_FORMATS:
        figure = _draw(panels, times, **layout)[0]
        write_new(path, lambda partial: figure.savefig(partial, format=suffix[1:],
                                                       facecolor=background),
                  replace=overwrite)
        logger.info("Wrote %s", path)
        return path
    frames = _frames(panels, times, progress=progress, **layout)
    grey = frames.ndim == 3

    def rgb() -> np.ndarray:
        return np.repeat(frames[..., None], 3, axis=-1) if grey else frames

    def write(partial: Path) -> None:  # whole or not at all (stimuli.files.write_new)
        if suffix == ".png":
            iio.imwrite(partial, rgb()[0], extension=".png", dpi=(dpi, dpi))
        elif suffix == ".gif" and grey:  # white on black: no quantising
            _write_grey_gif(partial, frames, gif_frame_ms(len(frames), fps))
        elif suffix == ".gif":
            iio.imwrite(partial, frames, extension=".gif",
                        duration=gif_frame_ms(len(frames), fps), loop=0)
        else:
            import imageio

            imageio.mimwrite(partial, list(rgb()), format="FFMPEG", fps=fps, codec="libx264",
                             quality=7, macro_block_size=16, pixelformat="yuv420p")
    write_new(path, write, replace=overwrite)
    logger.info("Wrote %s (%d frame%s)", path, len(frames), "" if len(frames) == 1 else "s")
    return path


def render_walker(vector: np.ndarray, path: Path | str, *, azimuth_deg: float = 0.0,
                  elevation_deg: float = 0.0, title: str = "", **options) -> Path:
    """Draw one walker from one viewpoint; ``options`` as for :func:`render_panels`."""
    return render_panels([Panel(vector, azimuth_deg, elevation_deg, title)], path, **options)


def render_grid(vectors: Sequence[np.ndarray], path: Path | str, *,
                row_labels: Sequence[str] | None = None,
                azimuths_deg: Sequence[float] = (0.0, 30.0, 90.0), elevation_deg: float = 0.0,
                **options) -> Path:
    """Draw several walkers (rows) from several viewpoints (columns).

    Typical use: the walkers at α = −3, 0, +3 SD along an axis, from 0°, 30° and 90°, labelled
    with the poles (``"−3 SD (more sad)"``). Each panel's title is its row label and viewpoint, on
    one line where it fits the panel, else the viewpoint on a second line (for every panel alike),
    in a smaller font if the label alone is too wide (:func:`title_points`).
    """
    if row_labels is not None and len(row_labels) != len(vectors):
        raise ValueError(f"{len(row_labels)} row labels for {len(vectors)} walkers.")
    labels = list(row_labels) if row_labels is not None else []
    pixels_per_char = CHAR_WIDTH * TITLE_POINTS * options.get("dpi", 100.0) / 72
    longest = max((len(f"{label}, {a:g}°") for label in labels for a in azimuths_deg), default=0)
    joint = ", " if longest * pixels_per_char <= 0.95 * options.get("panel_px", 320) else "\n"
    panels = []
    for i, vector in enumerate(vectors):
        for azimuth in azimuths_deg:
            label = f"{labels[i]}{joint}" if labels else ""
            panels.append(Panel(vector, azimuth, elevation_deg, f"{label}{azimuth:g}°"))
    return render_panels(panels, path, n_columns=len(azimuths_deg), **options)
