"""Figures of the analysis (PNG through matplotlib's Agg canvas, no display needed).

Each function draws one figure into a new file and returns its path. Figures are made with
:class:`matplotlib.figure.Figure` directly (no pyplot state), so they are safe in any process.
PNGs are written at :data:`DPI` (200 pixels an inch, for print; the report shows them at half
their pixel size). Inside :func:`figure_options` each figure is also written as SVG or PDF beside
its PNG (vector text, lines and dots, for papers), and a callback hears of every file written
(the command's progress).
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Callable, Iterator, Sequence
from contextvars import ContextVar
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli.axes import synthesize
from stimuli.checks import check_option
from stimuli.reference import PopulationReference
from stimuli.render import default_times, render_grid
from stimuli.space import EigenwalkerSpace

from .extrapolation import distance_limit, residual_limit
from .pipeline import AxisResult
from .ratings import RatingData
from .reliability import walker_means_by_viewpoint

logger = logging.getLogger(__name__)

VIEW_COLOURS = ("#1b6ca8", "#e08a1e", "#3a9a48", "#b8336a", "#6b4c9a")
GRID_ALPHAS = (-3.0, 0.0, 3.0)
GRID_AZIMUTHS = (0.0, 30.0, 90.0)
DPI = 200
"""Pixels an inch of every PNG (the figures' sizes are in inches: a 6.4-inch figure is 1280 pixels
wide)."""
FIGURE_FORMATS = ("svg", "pdf")
"""What :func:`figure_options` may add beside each PNG (``analysis run --figure-format``)."""
GRID_PANEL_PX = 400
GRID_DOT_PX = 12.0
"""A walker grid's panels (pixels at :data:`DPI`: 2 inches) and dots (3% of a panel, 1.5 mm in
print at 200 dpi)."""
POLES = {"sex": ("more female", "more male"), "weight_kg": ("lighter", "heavier"),
         "age_years": ("younger", "older")}
"""What the low and the high end of an attribute axis are (a rated axis's are its scale's poles)."""


@dataclass(frozen=True)
class FigureOptions:
    """What :func:`figure_options` sets: vector formats written beside each PNG, and a callback
    called with the path of every file written."""

    formats: tuple[str, ...] = ()
    on_written: Callable[[Path], None] | None = None


_OPTIONS: ContextVar[FigureOptions | None] = ContextVar("figure_options", default=None)


def _options() -> FigureOptions:
    return _OPTIONS.get() or FigureOptions()


@contextlib.contextmanager
def figure_options(formats: Sequence[str] = (),
                   on_written: Callable[[Path], None] | None = None) -> Iterator[FigureOptions]:
    """While the context lasts, every figure of this module is also written in each of
    ``formats`` (of :data:`FIGURE_FORMATS`) beside its PNG, same name, and ``on_written`` is
    called with each file written (PNG, vector copy or animation).

    Raises
    ------
    stimuli.checks.ParameterError
        For a format not in :data:`FIGURE_FORMATS`.
    """
    for name in formats:
        check_option("figure_format", name, FIGURE_FORMATS)
    token = _OPTIONS.set(FigureOptions(tuple(dict.fromkeys(formats)), on_written))
    try:
        yield _options()
    finally:
        _OPTIONS.reset(token)


def _written(path: Path) -> None:
    callback = _options().on_written
    if callback is not None:
        callback(Path(path))


def figure_formats() -> tuple[str, ...]:
    """The formats :func:`figure_options` asks for beside each PNG now (none outside it)."""
    return _options().formats


def announce_written(path: Path) -> None:
    """Tell the ``on_written`` callback of :func:`figure_options` of a file that a figure drawn
    elsewhere (in a worker process) wrote."""
    _written(path)


def _figure(width: float, height: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def _save(figure, path: Path) -> Path:
    figure.savefig(path, dpi=DPI)
    logger.info("Wrote %s", path)
    _written(path)
    for name in _options().formats:
        copy = Path(path).with_suffix(f".{name}")
        figure.savefig(copy, format=name)
        logger.info("Wrote %s", copy)
        _written(copy)
    return path


MAX_SCORE_PANELS = 24
"""Up to this many observers × scales, :func:`score_distributions` draws a panel each; beyond, one
panel per scale with a row per observer (an online study's hundreds of observers)."""


def score_distributions(data: RatingData, path: Path) -> Path:
    """Counts of each score, per observer (panels, grouped by scale) and viewpoint (bars); with
    more than :data:`MAX_SCORE_PANELS` panels, each observer's shares of the scores as a row of a
    heat map per scale."""
    used = data.trials[data.trials["included"]]
    panels = (used[["scale", "observer"]].drop_duplicates().sort_values(["scale", "observer"])
              .itertuples(index=False))
    panels = list(panels)
    if len(panels) > MAX_SCORE_PANELS:
        return _score_shares(used, data.n_buttons, path)
    views = sorted(used["viewpoint_deg"].unique())
    n_columns = min(len(panels), 4)
    n_rows = int(np.ceil(len(panels) / n_columns))
    figure = _figure(3.2 * n_columns, 2.4 * n_rows + 0.4)
    scores = np.arange(1, data.n_buttons + 1)
    width = 0.8 / max(len(views), 1)
    for i, (scale, observer) in enumerate(panels):
        axes = figure.add_subplot(n_rows, n_columns, i + 1)
        rows = used[(used["scale"] == scale) & (used["observer"] == observer)]
        for j, view in enumerate(views):
            counts = rows.loc[rows["viewpoint_deg"] == view, "score"].value_counts()
            axes.bar(scores + (j - (len(views) - 1) / 2) * width,
                     [counts.get(float(s), 0) for s in scores], width=width,
                     color=VIEW_COLOURS[j % len(VIEW_COLOURS)], label=f"{view}°")
        first, second = scale.split(":")
        axes.set_title(f"{observer} ({scale})", fontsize=9)
        axes.set_xticks(scores, [f"{s}\n{second}" if s == 1 else
                                 f"{s}\n{first}" if s == data.n_buttons else str(s)
                                 for s in scores], fontsize=7)
        axes.tick_params(axis="y", labelsize=7)
        if i % n_columns == 0:
            axes.set_ylabel("trials", fontsize=8)
        if i == 0:
            axes.legend(fontsize=7, title="viewpoint", title_fontsize=7)
    figure.suptitle("Oriented scores per observer (high = the scale's first pole)", fontsize=10)
    return _save(figure, path)


def _score_shares(used: pd.DataFrame, n_buttons: int, path: Path) -> Path:
    """Per scale, one row per observer: the share of their trials (all viewpoints) at each
    oriented score."""
    scales = sorted(used["scale"].unique())
    scores = np.arange(1, n_buttons + 1)
    tallest = max(used.loc[used["scale"] == s, "observer"].nunique() for s in scales)
    figure = _figure(3.4 * len(scales) + 0.8, min(2.0 + 0.06 * tallest, 14.0))
    tables = {}
    for scale in scales:
        rows = used[used["scale"] == scale]
        tables[scale] = pd.crosstab(rows["observer"], rows["score"]).reindex(
            columns=scores.astype(float), fill_value=0)
    shares = {scale: t.to_numpy(float) / t.to_numpy().sum(axis=1, keepdims=True)
              for scale, t in tables.items()}
    top = max(float(x.max()) for x in shares.values())  # one colour scale for every panel
    image = None
    for i, scale in enumerate(scales):
        counts = tables[scale]
        axes = figure.add_subplot(1, len(scales), i + 1)
        image = axes.imshow(shares[scale], aspect="auto", cmap="viridis", vmin=0, vmax=top,
                            interpolation="nearest")
        first, second = scale.split(":")
        axes.set_xticks(range(len(scores)), [f"{s}\n{second}" if s == 1 else
                                             f"{s}\n{first}" if s == n_buttons else str(s)
                                             for s in scores], fontsize=7)
        step = max(1, len(counts) // 20)  # at most about 20 observer labels
        axes.set_yticks(range(0, len(counts), step), counts.index[::step], fontsize=6)
        axes.set_title(f"{scale}: {len(counts)} observers", fontsize=9)
        if i == 0:
            axes.set_ylabel("observer", fontsize=8)
    figure.colorbar(image, ax=figure.axes, shrink=0.8, label="share of the observer's trials")
    figure.suptitle("Oriented scores per observer (high = the scale's first pole), all viewpoints",
                    fontsize=10)
    return _save(figure, path)


def viewpoint_agreement(data: RatingData, path: Path) -> Path:
    """Walker means of each pair of viewpoints against each other, per scale."""
    scales = data.scales
    views = sorted(data.trials["viewpoint_deg"].unique())
    pairs = list(combinations(views, 2)) or [(views[0], views[0])]
    figure = _figure(3.0 * len(pairs), 3.0 * len(scales) + 0.3)
    low, high = 1, data.n_buttons
    for i, scale in enumerate(scales):
        means = walker_means_by_viewpoint(data, scale)
        for j, (a, b) in enumerate(pairs):
            axes = figure.add_subplot(len(scales), len(pairs), i * len(pairs) + j + 1)
            axes.plot([low, high], [low, high], color="0.7", lw=1, zorder=0)
            if a in means and b in means:
                both = means[[a, b]].dropna()
                axes.scatter(both[a], both[b], s=12, color="#1b6ca8", alpha=0.8)
                r = np.corrcoef(both[a], both[b])[0, 1] if len(both) > 2 else np.nan
                axes.set_title(f"{scale}: r = {r:.2f} (n = {len(both)})", fontsize=9)
            axes.set_xlim(low - 0.2, high + 0.2)
            axes.set_ylim(low - 0.2, high + 0.2)
            axes.set_aspect("equal")
            axes.set_xlabel(f"mean score from {a}°", fontsize=8)
            axes.set_ylabel(f"mean score from {b}°", fontsize=8)
            axes.tick_params(labelsize=7)
    figure.suptitle("Agreement between viewpoints (one dot per walker, mean over observers)",
                    fontsize=10)
    return _save(figure, path)


def explained_variance(space: EigenwalkerSpace, path: Path) -> Path:
    """Variance explained by each eigenwalker kept, and the cumulative fraction."""
    ratio = 100 * space.explained_variance_ratio_
    k = np.arange(1, ratio.size + 1)
    figure = _figure(6.4, 3.4)
    axes = figure.add_subplot()
    axes.bar(k, ratio, color="#1b6ca8", label="each eigenwalker")
    axes.plot(k, np.cumsum(ratio), "o-", color="#e08a1e", ms=3, label="cumulative")
    axes.set_xticks(k)
    axes.set_ylim(0, 100)
    axes.set_xlabel("eigenwalker")
    axes.set_ylabel("% of the walkers' variance")
    axes.set_title(f"{space.n_components_} eigenwalkers of {space.n_walkers_} walkers: "
                   f"{ratio.sum():.1f}% of the variance", fontsize=10)
    axes.legend(fontsize=8)
    return _save(figure, path)


def axis_loadings(result: AxisResult, path: Path) -> Path:
    """The axis' direction on each eigenwalker (c / |c|), with its share of the axis."""
    c = result.axis.coefficients / np.linalg.norm(result.axis.coefficients)
    k = np.arange(1, c.size + 1)
    figure = _figure(5.6, 3.0)  # beside axis_fit (4.6 wide) in the report's 1080 px column
    axes = figure.add_subplot()
    axes.bar(k, c, color=np.where(c >= 0, "#1b6ca8", "#b8336a"))
    axes.axhline(0, color="0.3", lw=0.8)
    axes.set_xticks(k)
    axes.set_xlabel("eigenwalker")
    axes.set_ylabel("c / |c|")
    axes.set_title(f"Axis '{result.axis.name}': its direction in the eigenwalker space",
                   fontsize=10)
    return _save(figure, path)


def axis_fit(result: AxisResult, path: Path) -> Path:
    """Each walker's r against its held-out prediction (leave-one-out, or leave-one-group-out
    when the analysis has groups; in the fixed space)."""
    axis, fit = result.axis, result.fit
    figure = _figure(4.6, 3.6)
    axes = figure.add_subplot()
    scheme = axis.metrics.cross_validation(axis.metrics.primary_by, "fixed")
    name = scheme.name if scheme is not None else "leave-one-out"
    predictions = fit.predictions
    if axis.metrics.classifies:
        rng = np.random.default_rng(0)
        jitter = rng.uniform(-0.15, 0.15, result.target.size)
        accuracy = float(np.mean(np.sign(predictions) == np.sign(result.target)))
        axes.scatter(predictions, result.target + jitter, s=14, color="#1b6ca8")
        axes.axvline(0, color="0.5", lw=0.8)
        axes.set_yticks([-1, 1], ["female", "male"] if axis.name == "sex" else ["-1", "+1"])
        axes.set_xlabel(f"{name} prediction (> 0: classified {'male' if axis.name == 'sex' else '+1'})")
        axes.set_title(f"{axis.name}: {name} accuracy {100 * accuracy:.0f}%", fontsize=10)
    else:
        axes.scatter(predictions, result.target, s=14, color="#1b6ca8")
        both = np.r_[predictions, result.target]
        axes.plot([both.min(), both.max()], [both.min(), both.max()], color="0.7", lw=1,
                  zorder=0)
        r = float(np.corrcoef(predictions, result.target)[0, 1])
        axes.set_xlabel(f"{name} prediction")
        axes.set_ylabel(f"{axis.name} ({axis.unit})")
        axes.set_title(f"{axis.name}: {name} r = {r:.2f}", fontsize=10)
    return _save(figure, path)


def k_sensitivity(table: pd.DataFrame, path: Path) -> Path:
    """Each axis's cross-validated figure against the number of eigenwalkers k, the chosen k
    marked."""
    figure = _figure(6.4, 3.8)
    axes = figure.add_subplot()
    for i, (name, rows) in enumerate(table.groupby("axis", sort=False)):
        colour = VIEW_COLOURS[i % len(VIEW_COLOURS)]
        label = f"{name} ({'accuracy' if rows['figure'].iloc[0] == 'accuracy' else 'r'})"
        axes.plot(rows["k"], rows["value"], "-", color=colour, lw=1.2, label=label)
        chosen = rows[rows["chosen"]]
        axes.plot(chosen["k"], chosen["value"], "o", color=colour, ms=6)
    chosen_k = table.loc[table["chosen"], "k"]
    if len(chosen_k):
        axes.axvline(int(chosen_k.iloc[0]), color="0.5", lw=0.8, ls="--")
    axes.set_xlabel("eigenwalkers k (dashed: the analysis's k)")
    validation = table["validation"].iloc[0] if len(table) else "leave-one-out"
    axes.set_ylabel(f"{validation}: r,\nor accuracy (two-class axes such as sex)")
    axes.set_title(f"How the axes' {validation} figures depend on k", fontsize=10)
    axes.legend(fontsize=7)
    return _save(figure, path)


def poles(result: AxisResult) -> tuple[str, str]:
    """The words for the low and the high end of an axis: a rated axis's scale's poles (``"more
    sad"``, ``"more happy"``), an attribute's from :data:`POLES`, else "less"/"more" and the name."""
    axis = result.axis
    if axis.name in POLES and axis.kind == "attribute":
        return POLES[axis.name]
    scale = re.search(r"\bon ([a-z]+):([a-z]+)\b", axis.target) if axis.kind == "rating" else None
    if scale is not None and scale.group(1) == axis.name:
        return f"more {scale.group(2)}", f"more {scale.group(1)}"
    return f"less {axis.name}", f"more {axis.name}"


def grid_labels(result: AxisResult, alphas: Sequence[float] = GRID_ALPHAS) -> list[str]:
    """The rows of an axis's walker grid: ``"−3 SD (more sad)"``, ``"mean"``, ``"+3 SD (more
    happy)"`` (a true minus sign)."""
    low, high = poles(result)
    return [f"{a:+g}".replace("-", "\u2212") + f" SD ({high if a > 0 else low})" if a else "mean"
            for a in alphas]


def axis_walkers(space: EigenwalkerSpace, result: AxisResult, path: Path, *,
                 panel_px: int = GRID_PANEL_PX, direction: str = "filter", **options) -> Path:
    """Point-light walkers at α = −3, 0, +3 SD (rows, named with the axis's poles) from 0°, 30°,
    90° (columns): PNG (at :data:`DPI`, with SVG/PDF copies inside :func:`figure_options`) or GIF.

    ``direction``: along the axis's filter or its pattern. An animation shows two gait cycles of
    the mean walker (so that the middle row loops seamlessly); the other rows walk at their own
    gait frequencies. ``options`` go to :func:`stimuli.render.render_grid`; a still's dots are
    :data:`GRID_DOT_PX` unless given.
    """
    vectors = [synthesize(space, {result.axis.name: a}, axes=[result.axis], direction=direction)
               for a in GRID_ALPHAS]
    labels = grid_labels(result)
    path = Path(path)
    still = path.suffix.lower() == ".png"
    if still:
        options.setdefault("dpi", DPI)
        options.setdefault("dot_px", GRID_DOT_PX)
    elif "times" not in options:
        options["times"] = default_times([vectors[GRID_ALPHAS.index(0.0)]],
                                         options.get("fps", 25.0))
    render_grid(vectors, path, row_labels=labels, azimuths_deg=GRID_AZIMUTHS, panel_px=panel_px,
                **options)
    _written(path)
    for name in _options().formats if still else ():
        copy = path.with_suffix(f".{name}")
        render_grid(vectors, copy, row_labels=labels, azimuths_deg=GRID_AZIMUTHS,
                    panel_px=panel_px, **options)
        _written(copy)
    return path


def _overlaps(box, boxes) -> bool:
    return any(box.overlaps(other) for other in boxes)


def place_labels(figure, axes, points: np.ndarray, labels: list[str], *, fontsize: float = 6,
                 marker_radius: float = 2.5) -> list[str]:
    """Label the points (data coordinates) so that no two labels overlap; returns the labels
    left out.

    The figure's layout is computed once and then frozen, so the labels are placed where they will
    be drawn. Each label (in the given order, so the first ones are placed where they like) goes
    just right of its point if that spot is free, else to the nearest free spot on a ladder of
    heights right or left of the point, joined to it by a thin line; a label with no free spot
    inside the axes is left out. The legend and the labelled points (markers of
    ``marker_radius`` points) count as taken.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.transforms import Bbox

    if not len(labels):
        return []
    canvas = FigureCanvasAgg(figure)
    figure.draw_without_rendering()
    figure.set_layout_engine("none")  # the positions measured now are the positions drawn
    renderer = canvas.get_renderer()
    frame = axes.get_window_extent(renderer)
    taken = [legend.get_window_extent(renderer) for legend in [axes.get_legend()] if legend]
    scale = figure.dpi / 72  # offsets in points, boxes in pixels
    radius = marker_radius * scale
    taken += [Bbox.from_extents(x - radius, y - radius, x + radius, y + radius)
              for x, y in axes.transData.transform(points)]
    left_out = []
    for (x, y), label in zip(points, labels, strict=True):
        text = axes.annotate(label, (x, y), fontsize=fontsize, xytext=(3, 2),
                             textcoords="offset points")
        box = text.get_window_extent(renderer)
        width, height = box.width / scale, box.height / scale
        ladder = [(3, 2), (-3 - width, 2), *((dx, 2 + sign * step * (height + 1))
                                             for step in range(1, 13) for sign in (1, -1)
                                             for dx in (6, -6 - width))]
        for dx, dy in ladder:
            text.xyann = (dx, dy)
            box = text.get_window_extent(renderer)
            if (box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0
                    and box.y1 <= frame.y1 and not _overlaps(box, taken)):
                break
        else:
            text.remove()
            left_out.append(label)
            continue
        taken.append(box)
        if (dx, dy) != (3, 2):
            text.remove()
            text = axes.annotate(label, (x, y), fontsize=fontsize, xytext=(dx, dy),
                                 textcoords="offset points",
                                 arrowprops={"arrowstyle": "-", "color": "0.55", "lw": 0.5,
                                             "shrinkA": 0, "shrinkB": 2})
    return left_out


def population_map(population: PopulationReference, predictions: pd.DataFrame, path: Path
                   ) -> Path:
    """Distance and residual of the predicted walkers against the training walkers left out one at a
    time, with the flag limits (log scales). The residual is in multiples of the training walkers'
    median (left out), as in the report's table.

    Every predicted walker is labelled where its label overlaps no other
    (:func:`place_labels`): flagged walkers first, then the others from the farthest in; a label
    moved off its point is joined to it by a line, and labels that find no room are left out and
    counted in the figure (every walker is in ``predictions.csv``)."""
    n, k, flag_p = population.n_walkers, population.n_components, population.flag_p
    residual = population.residual
    d_limit = distance_limit(n, k, flag_p)
    median = residual.loo_median if residual.loo_median > 0 else 1.0
    r_limit = residual_limit(residual.scale_g, residual.dof_h, flag_p) / median
    figure = _figure(6.4, 4.6)
    axes = figure.add_subplot()
    axes.scatter(population.distance.loo, np.asarray(residual.loo) / median, s=14, color="0.6",
                 label="training walkers, each left out")
    flagged = predictions["extrapolation"].to_numpy(bool)
    for mask, colour, label in ((~flagged, "#1b6ca8", "predicted walkers"),
                                (flagged, "#b8336a", "predicted, flagged")):
        if mask.any():
            axes.scatter(predictions.loc[mask, "distance"],
                         predictions.loc[mask, "residual"] / median, s=22, color=colour,
                         label=label)
    axes.axvline(d_limit, color="#b8336a", lw=0.8, ls="--")
    if r_limit > 0:
        axes.axhline(r_limit, color="#b8336a", lw=0.8, ls="--")
    from matplotlib.ticker import FuncFormatter

    axes.set_xscale("log")
    axes.set_yscale("log")
    plain = FuncFormatter(lambda value, _: f"{value:g}")
    for axis in (axes.xaxis, axes.yaxis):
        axis.set_major_formatter(plain)
        axis.set_minor_formatter(plain)
    axes.set_xlabel(f"Mahalanobis distance over {k} eigenwalker scores")
    axes.set_ylabel("residual outside the eigenwalkers\n(× the training walkers' median)")
    axes.set_title(f"Out of the training population: dashed lines at p = {flag_p:g}", fontsize=10)
    axes.legend(fontsize=7)
    order = np.lexsort((-predictions["distance"].to_numpy(float), ~flagged))
    points = np.column_stack([predictions["distance"].to_numpy(float),
                              predictions["residual"].to_numpy(float) / median])[order]
    left_out = place_labels(figure, axes, points,
                            [str(w) for w in predictions["walker_id"].to_numpy()[order]])
    if left_out:
        axes.text(0.99, 0.01, f"{len(left_out)} crowded label{'s' if len(left_out) > 1 else ''} "
                  "left out; every walker is in predictions.csv", transform=axes.transAxes,
                  ha="right", va="bottom", fontsize=6, color="0.35")
    return _save(figure, path)
