"""The interactive walker viewer: one self-contained HTML page.

The page (template ``viewer.html`` beside this module) holds the mean walker, the axes and the first
eigenwalkers as JSON and synthesises walkers in the browser with the same formulas as
:mod:`stimuli.synthesis`: ``w = mean + Σ α_i sd_i direction_i`` and the second-order Fourier posture,
projected orthographically, by the walker module ``walker.js`` (shared with the online study,
:mod:`experiment.online`), whose text is inlined. It needs no network: no script, font or style is
loaded from elsewhere.

Everything the page shows from files (axis names, hints, the title, the walker set's name) is set as
text, never parsed as markup, and the embedded JSON cannot end its ``<script>`` element: a
hand-edited ``axes.json`` cannot run code in the page. The page names the walker set by its folder's
name, not by a path of the machine that wrote it.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from .axes import ALPHA_UNIT, read_axes
from .files import write_text
from .skeleton import BONE_INDEX, JOINTS
from .space import SPACE_TOLERANCE, EigenwalkerSpace
from .vector import OMEGA_SCALE, check_vector

logger = logging.getLogger(__name__)

TEMPLATE = Path(__file__).with_name("viewer.html")
WALKER_JS = Path(__file__).with_name("walker.js")
"""The posture and projection code in JavaScript, shared by the viewer and the online study."""
PLACEHOLDER = "/*MODEL_JSON*/"
WALKER_PLACEHOLDER = "/*WALKER_JS*/"
LAYOUT = ("p0, p1 (sin wt), p2 (cos wt), p3 (sin 2wt), p4 (cos 2wt): 15 joints x (x, y, z) mm each; "
          "then omega_scale * omega (rad/s)")


def viewer_model(mean: np.ndarray, axes: list[dict], space: EigenwalkerSpace | None = None, *,
                 n_eigenwalkers: int = 5, title: str = "eigenwalkers viewer",
                 source: str = "") -> dict:
    """The data the page needs, as a JSON-ready dict.

    Parameters
    ----------
    mean : ndarray, shape (226,)
        The walker at α = 0 on every slider.
    axes : list of dict
        Each with ``name``, ``label``, ``direction`` (226, unit length), ``sd``, optional ``hint``,
        optional ``pattern`` (``{"direction", "sd"}``: the axis's pattern, which the page's
        "move along" toggle switches to) and optional ``alpha_unit``, what one step of α is
        (default ``"population SD"``, the SD of the training walkers along the axis; e.g.
        ``"BMWalker.js units"`` for the lab's published axes, whose ``sd`` is the length of the
        lab's axis vector): the page's header and labels say it.
    space : EigenwalkerSpace, optional
        Its first ``n_eigenwalkers`` components get sliders too (α in SD of the scores).
    """
    mean = check_vector(mean, "mean")
    pcs = []
    if space is not None:
        for k in range(min(n_eigenwalkers, space.n_components_)):
            share = 100 * space.explained_variance_ratio_[k]
            pcs.append({"label": f"eigenwalker {k + 1} · {share:.0f}%",
                        "direction": space.components_[k].tolist(),
                        "sd": float(np.sqrt(space.explained_variance_[k]))})
    return {
        "title": title,
        "source": source,
        "joints": list(JOINTS),
        "bones": [list(b) for b in BONE_INDEX],
        "omega_scale": OMEGA_SCALE,
        "layout": LAYOUT,
        "mean": mean.tolist(),
        "axes": [{"name": a["name"], "label": a.get("label", a["name"]), "hint": a.get("hint", ""),
                  "direction": check_vector(a["direction"], "direction").tolist(),
                  "sd": float(a["sd"]), "alpha_unit": str(a.get("alpha_unit", ALPHA_UNIT)),
                  **({"pattern": {"direction": check_vector(a["pattern"]["direction"],
                                                            "pattern direction").tolist(),
                                  "sd": float(a["pattern"]["sd"])}}
                     if a.get("pattern") is not None else {})} for a in axes],
        "pcs": pcs,
    }


def script_json(document) -> str:
    """JSON text that is safe inside an HTML ``<script>`` element.

    ``<``, ``>`` and ``&`` are written as ``\\u003c``, ``\\u003e``, ``\\u0026`` (JSON.parse reads
    them back unchanged), so no value can close the element (``</script>``) or start a comment that
    changes how the parser ends it (``<!--``).
    """
    text = json.dumps(document, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def walker_module_text() -> str:
    """The text of ``walker.js``, checked to be safe for inlining in a ``<script>`` element."""
    text = WALKER_JS.read_text(encoding="utf-8")
    if "</script" in text.lower() or "<!--" in text:
        raise ValueError(f"{WALKER_JS} cannot be inlined: it contains '</script' or '<!--'.")
    return text


def render_page(model: dict) -> str:
    """The viewer page with ``model`` embedded and the walker module inlined."""
    text = TEMPLATE.read_text(encoding="utf-8")
    return (text.replace(WALKER_PLACEHOLDER, walker_module_text())
            .replace(PLACEHOLDER, script_json(model)))


def set_name(set_dir: Path | str) -> str:
    """How a page names a walker set: its folder's name (not its path on this machine)."""
    return Path(set_dir).resolve().name


def axis_slider(axis) -> dict:
    """Slider label and hint of a :class:`stimuli.axes.Axis`: what + means, and how well it predicts:
    the analysis's headline figure with its name and permutation p-value
    (:meth:`stimuli.records.AxisMetrics.headline_text`: leave-one-subject-out when it was grouped),
    why the axis has no reliable signal if it has none, and where the training walkers lie along
    it (:meth:`stimuli.axes.Axis.training_range`; beyond that a walker extrapolates)."""
    metrics = axis.metrics
    if axis.name == "sex":
        label, sign = "sex", "+ = more male"
    elif axis.kind == "rating":
        label, sign = axis.name, f"+ = more {axis.name}"
    else:
        label, sign = axis.name.replace("_", " "), f"+ = more {axis.target or axis.name}"
    parts = [sign]
    if metrics.headline_value()[1] is not None:  # the headline, grouped when grouped
        parts.append(metrics.headline_text())
    weak = metrics.weakness()
    if weak:
        parts.append(f"no reliable signal: {weak}")
    if metrics.target_change_per_sd is not None:
        parts.append(f"1 SD = {metrics.target_change_per_sd:.3g} {axis.unit}")
    pattern = None
    if axis.pattern is not None:
        parts.append(f"cos(filter, pattern) = {axis.pattern.cosine:.2f}")
        pattern = {"direction": axis.pattern.direction, "sd": axis.pattern.sd}
    ranges = []
    for where, direction in (("", "filter"), ("along the pattern ", "pattern")):
        span = axis.training_range(direction)
        if span is not None:
            ranges.append(f"{where}{span[0]:+.1f} to {span[1]:+.1f} {axis.alpha_word}")
    if ranges:
        parts.append("training walkers " + ranges[0] + "".join(f" ({r})" for r in ranges[1:]))
    return {"name": axis.name, "label": label, "hint": " · ".join(parts),
            "direction": axis.direction, "sd": axis.sd, "pattern": pattern,
            "alpha_unit": axis.alpha_unit}


def is_viewer_page(path: Path | str) -> bool:
    """Whether ``path`` is a page this module wrote (it begins as the template does, up to its
    title): what ``viewer --overwrite`` may replace."""
    template = TEMPLATE.read_text(encoding="utf-8")
    head = template[:template.index("</title>") + len("</title>")]
    try:
        with open(path, encoding="utf-8") as handle:
            return handle.read(len(head)) == head
    except (OSError, UnicodeDecodeError):
        return False


def write_viewer(path: Path | str, space: EigenwalkerSpace, *, axes_path: Path | str | None = None,
                 n_eigenwalkers: int = 5, source: str = "", overwrite: bool = False) -> Path:
    """Write the viewer page for a fitted space and, optionally, the axes of an ``axes.json``.

    Raises
    ------
    ValueError
        If the axes file was built on a different eigenwalker space than ``space``.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; choose a new file name (or pass --overwrite).")
    axes = []
    if axes_path is not None:
        document = read_axes(axes_path)
        problem = document.space.mismatch(space)
        if problem is not None:
            raise ValueError(
                f"{axes_path} was built on a different eigenwalker space than this walker set "
                f"gives: {problem} (tolerance {SPACE_TOLERANCE:g}); use the walker set the axes "
                "were made with (not a regenerated or edited copy) and the same --components.")
        axes = [axis_slider(axis) for axis in document.axes]
    model = viewer_model(space.mean_, axes, space, n_eigenwalkers=n_eigenwalkers, source=source)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, render_page(model), replace=overwrite)
    logger.info("Wrote the viewer %s (%d axes, %d eigenwalkers)", path, len(axes),
                len(model["pcs"]))
    return path
