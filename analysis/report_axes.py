"""Section 5 of the report: the axes, how well they predict, and what changes along them.

Each part is one function of the analysis and the figures, so that the report can order them as it
likes: :func:`axes_section` puts them together.
"""

from __future__ import annotations

from stimuli.records import AxisMetrics

from .caveats import axis_notes, disagreement_note, headline_why, weak_axis_note
from .describe import DEFINITIONS, FEATURES, NEAR_ZERO, SMALL_CHANGE, format_value
from .htmlkit import e, figure, num, table
from .pipeline import Analysis, AxisResult

DIRECTION_WORDS = {
    "filter": ("Along the discriminant (the seed's eq. 6, the filter)",
               "The direction V cᵀ that reads the trait off a walker. It changes the predicted "
               "trait fastest, but it also moves along low-variance components that the fit uses "
               "to cancel what does not go with the trait, so it is not what typically differs "
               "between walkers."),
    "pattern": ("Along the pattern",
                "Cov(W) V cᵀ (Haufe et al. 2014): how walkers with more of the trait differ, on "
                "average, from walkers with less. Look here to see what changes with the trait."),
}


def _cv_text(metrics: AxisMetrics, by: str, space: str) -> str:
    figure_ = metrics.cross_validation(by, space)
    return "–" if figure_ is None else figure_.text()


def _headline(metrics: AxisMetrics) -> str:
    """The headline figure with its scheme and base rate: ``leave-one-subject-out r = +0.41``,
    ``leave-one-out 80.0% correct (majority 60.0%)``."""
    name, value = metrics.headline_value()
    if value is None:
        return f"{name} –"
    return f"{name} " + (metrics.accuracy_text(value) if metrics.classifies
                         else f"r = {value:+.2f}")


def _ceiling_cells(metrics: AxisMetrics) -> tuple[str, str]:
    if metrics.noise_ceiling is None:
        return "–", "–"
    headline = metrics.cross_validation(metrics.primary_by, "fixed")
    r = headline.r if headline is not None else metrics.loo_r
    return num(metrics.noise_ceiling, 2), "–" if r is None else num(r / metrics.noise_ceiling, 2)


def summary(a: Analysis) -> str:
    """The table of every axis: fit, cross-validation both ways, ceiling, pattern, p-value."""
    grouped = any(r.axis.metrics.groups for r in a.axes)
    by = "group" if grouped else "walker"
    name = next((v.name for r in a.axes for v in r.axis.metrics.validation if v.by == by),
                "leave-one-out")
    classifies = any(r.axis.metrics.classifies for r in a.axes)
    rows, notes = [], []  # (the base rate goes under the headline accuracy: no wider table)
    for r in a.axes:
        m = r.axis.metrics
        ceiling, ratio = _ceiling_cells(m)
        weak = {"not significant": "n.s.", "at chance": "at chance"}.get(m.weakness_label())
        base = m.base_rate
        rows.append([e(r.axis.name) + (f" <b class=bad>{weak}</b>" if weak else ""),
                     e(r.axis.kind), m.n_walkers, num(m.r2),
                     "<b>" + _cv_text(m, by, "fixed") + "</b>"
                     + ("" if base is None else
                        f"<br><span class=muted>majority {100 * base:.1f}%</span>"),
                     _cv_text(m, by, "refitted"),
                     *([_cv_text(m, "walker", "fixed")] if grouped else []), ceiling, ratio,
                     "–" if r.axis.pattern is None else num(r.axis.pattern.cosine, 2),
                     e(m.p_text())])
        if note := axis_notes(m, r.fit.predictions, r.target, r.axis.unit):
            notes.append(f"<li><b>{e(r.axis.name)}</b>: {e(note)}</li>")
    header = ["axis", "kind", "walkers", "in-sample R²", name,
              "space refitted",
              *(["leave-one-out"] if grouped else []), "noise ceiling", "r / ceiling",
              "cos(filter, pattern)", "permutation"]
    text = (f"<p><b>{e(name)}</b>, the headline figure (bold), predicts each walker "
            + ("with its whole group held out" if grouped else "from the others")
            + " in the eigenwalker space of all walkers, as the seed's analysis does; <b>space "
            "refitted</b> also fits the eigenwalker space again without the held-out walkers, so "
            "that nothing of them enters their prediction (fully out of sample)."
            + (f" Walkers of one {e(a.options.get('groups'))} are held out together; "
               "leave-one-out, which keeps a person's other walks in training, is shown for "
               "comparison." if grouped else "")
            + " <b>Noise ceiling</b> (rated axes): the largest correlation with the mean ratings "
            "that their own reliability allows, √ICC(2,k); <b>r / ceiling</b> is the share of it "
            "the motion reaches. <b>cos(filter, pattern)</b>: how far the discriminant lies from "
            "what differs between the walkers (1: the same direction). The permutation p-value "
            "compares R² with that of r permuted "
            + ("across groups" if grouped else "across walkers")
            + "; when no permutation reached it, p is below 1/(N + 1)."
            + (" <b>Majority</b> under an accuracy: the base rate, the accuracy of always "
               "guessing the larger class, the chance level an accuracy is read against."
               if classifies else "")
            + " <b>n.s.</b>: not significant; <b>at chance</b>: significant in sample, but the "
            "cross-validated headline is at chance; either way no reliable signal (see below)."
            + "</p>"
            + f"<p>{e(headline_why(grouped, a.options.get('groups') if grouped else None))}</p>")
    overfit = (f'<p class="bad"><b>{e(a.overfitting)}</b></p>'
               if a.overfitting else "")
    caveats = ("<p>Caveats: axes without a reliable signal, an r that the p-value contradicts, "
               "predictions far outside the observed values (the pictures and descriptions below "
               "show what the fit found; for an axis without a signal that is not an effect):</p>"
               "<ul>"
               + "".join(notes) + "</ul>") if notes else ""
    return overfit + table(header, rows) + text + caveats


def sensitivity(a: Analysis, figures: dict) -> str:
    """The k-sensitivity figure and, per axis, the range it spans."""
    frame = a.sensitivity
    if frame is None or frame.empty:
        return ""
    k = a.space.n_components_
    items = []
    for name, rows in frame.groupby("axis", sort=False):
        scale = 100 if rows["figure"].iloc[0] == "accuracy" else 1
        fmt = (lambda v: f"{v:.1f}%") if scale == 100 else (lambda v: f"{v:+.2f}")
        chosen = rows.loc[rows["chosen"], "value"]
        at = f"; {fmt(scale * chosen.iloc[0])} at k = {k}" if len(chosen) else ""
        items.append(f"<li><b>{e(name)}</b>: {fmt(scale * rows['value'].min())} to "
                     f"{fmt(scale * rows['value'].max())} over k = {rows['k'].min()} … "
                     f"{rows['k'].max()}{at}.</li>")
    return ("<h3>How the figures depend on the number of eigenwalkers</h3>"
            f"<p>The axes refitted with the first k eigenwalkers, k = 3 … min(40, n − 2), and "
            f"cross-validated as above ({e(frame['validation'].iloc[0])}, in the fixed space); "
            f"this analysis uses k = {k} (also in <code>k_sensitivity.csv</code>):</p><ul>"
            + "".join(items) + "</ul>"
            + figure(figures.get("k_sensitivity"), "cross-validated figures over k"))


def _description_table(description: dict) -> str:
    """The features at each α, marking the α beyond every training walker."""
    alphas = description.get("alphas", [])
    beyond = description.get("beyond_training", [False] * len(alphas))
    marks = ["\u00a0‡" if b else "" for b in beyond]
    header = [f"α\u00a0=\u00a0{x:+g}{m}" if x else f"α\u00a0=\u00a00{m}"
              for x, m in zip(alphas, marks)]
    features = description.get("features", [])
    spread = bool(features) and all("walker_sd" in f for f in features)
    rows = [[e(f["label"]), *(format_value(v) for v in f["values"]),
             *([format_value(f["walker_sd"])] if spread else []), e(f["sentence"])]
            for f in features]
    note = ""
    if any(beyond):
        low, high = description["training_range"]
        note = (f"<p class=muted>‡ beyond every training walker along this direction (they lie "
                f"from {low:+.1f} to {high:+.1f} SD): these walkers extrapolate the linear "
                "model.</p>")
    return table(["feature", *header, *(["between-walker SD"] if spread else []), "in words"],
                 rows) + note


def _animation_caption(description: dict) -> str:
    """How the animation of an axis loops, from the gait frequencies of its description."""
    frequency = next((f["values"] for f in description.get("features", [])
                      if f["name"] == "frequency_hz"), None)
    alphas = description.get("alphas", [])
    if frequency is None or 0.0 not in alphas:
        return "Animation, looping (each walker moves at its own gait frequency)."
    mean = frequency[alphas.index(0.0)]
    ends = " and ".join(f"{v:.2f} Hz at {a:+g} SD" for a, v in zip(alphas, frequency) if a)
    return (f"Animation, looping every {2 / mean:.2f} s: two gait cycles of the mean walker "
            f"({mean:.2f} Hz). The other walkers move at their own gait frequencies ({ends}), "
            "so their loops do not close exactly.")


def _walkers(name: str, figures: dict, description: dict) -> str:
    """The walkers along the filter: the animation if there is one (the still frame is linked,
    not shown a second time), else the still frame."""
    still, animation = figures.get(f"{name}:walkers"), figures.get(f"{name}:animation")
    what = f"{name} walkers at −3 SD, the mean and +3 SD, from 0°, 30° and 90°"
    frame = "t = 0 (the right ankle furthest in front of the left)"
    if animation is not None:
        link = ""
        if still is not None:
            href = f"{still.parent.name}/{still.name}"
            link = (f' The still frame at {frame}, larger: <a href="{e(href)}"><code>'
                    f"{e(href)}</code></a>.")
        return figure(animation, f"{what} (animation)", "Along the discriminant: "
                      + _animation_caption(description) + link, css="walkers")
    return figure(still, f"{what} (still frame)", f"Along the discriminant: still frame at "
                  f"{frame}; no animation was made.", css="walkers")


def _validation_table(m: AxisMetrics) -> str:
    rows = []
    for v in m.validation:
        if v.space != "fixed":
            continue
        refitted = m.cross_validation(v.by, "refitted")
        rows.append([e(v.name), v.n_folds, e(m.figure_text(v)), num(v.q2, 3),
                     "–" if refitted is None else e(m.figure_text(refitted)),
                     "–" if refitted is None else num(refitted.q2, 3)])
    if not rows:
        return ""
    return table(["held out", "folds", "space of all walkers", "q²", "space refitted", "q²"],
                 rows)


def axis_block(a: Analysis, result: AxisResult, figures: dict) -> str:
    """One axis: its numbers, its cross-validation, and the walkers along filter and pattern."""
    axis, m = result.axis, result.axis.metrics
    name = axis.name
    ceiling = ""
    if m.noise_ceiling is not None:
        ceiling_text, ratio = _ceiling_cells(m)
        ceiling = (f" Noise ceiling {ceiling_text} ({e(m.ceiling_source)}); the headline r is "
                   f"{ratio} of it.")
    out = [f"<h3 id='axis-{e(name)}'>{e(name)} <span class=muted>({e(axis.kind)})</span></h3>",
           *([f'<p class="bad"><b>{e(weak)}</b> The pictures and the description below '
              "show what the fit found in these walkers; they are not evidence of an effect.</p>"]
             if (weak := weak_axis_note(m)) else []),
           *([f'<p class="bad">{e(note)}</p>'] if (note := disagreement_note(m)) else []),
           f"<p>r = {e(axis.target)} [{e(axis.unit)}], {m.n_walkers} walkers. "
           f"In-sample R² = {num(m.r2)} (the fit to these walkers, not a prediction); headline "
           f"{e(_headline(m))}, {e(m.p_text())} ({m.n_permutations} "
           f"permutations{' across groups' if m.groups else ''}). One population SD along the "
           f"discriminant ({axis.sd:.1f} units of the walker vector) changes the predicted r by "
           f"{m.target_change_per_sd:.3g} ({e(axis.unit)}).{ceiling}</p>",
           _validation_table(m)]
    grids = [_walkers(name, figures, axis.description)]
    directions = [("filter", axis.description)]
    if axis.pattern is not None:
        grids.append(figure(
            figures.get(f"{name}:pattern"), f"{name} walkers along the pattern",
            "Along the pattern: still frame at t = 0, walkers at −3 SD, the mean and +3 SD of "
            "the pattern.", css="walkers"))
        directions.append(("pattern", axis.pattern.description))
        out.append(f"<p>The discriminant and its pattern have cosine "
                   f"{axis.pattern.cosine:.2f}; one SD along the pattern is "
                   f"{axis.pattern.sd:.1f} units of the walker vector.</p>")
    if any(grids):
        # side by side at one size: the animation's smaller frames are scaled to the still's
        out.append('<div class="pair grids">' + "".join(grids) + "</div>")
    for direction, description in directions:
        title, words = DIRECTION_WORDS[direction]
        out += [f"<h4>{e(title)}</h4>", f"<p>{e(words)}</p>", _description_table(description)]
    out.append('<div class="pair">' + figure(figures.get(f"{name}:loadings"), "loadings") +
               figure(figures.get(f"{name}:fit"), "held-out fit") + "</div>")
    return "\n".join(out)


def axes_section(a: Analysis, figures: dict) -> str:
    """Section 5: the summary, the k-sensitivity, the feature definitions and each axis."""
    out = ["<h2>5. Axes</h2>",
           "<p>Each axis is the least-squares solution of c K = r over the walkers' scores K in "
           "the eigenwalkers (Troje 2002, eq. 5). Its discriminant direction V cᵀ/|V cᵀ| (the "
           "filter) and its pattern, the covariance of the walkers with the prediction, are both "
           "shown; walkers along either are mean + α · SD · direction, each direction with its "
           "own population SD (rows of the pictures: −3, 0, +3 SD; columns: 0°, 30°, 90°).</p>",
           summary(a)]
    if a.skipped_axes:
        out.append("<p>Axes that could not be fitted:</p><ul>" + "".join(
            f"<li><b>{e(name)}</b>: {e(reason)}.</li>" for name, reason in a.skipped_axes)
            + "</ul>")
    out.append(sensitivity(a, figures))
    out.append("<p>Each axis is described by gait features of its walkers at −3, 0 and +3 SD, "
               "computed over one gait cycle in the walker's own frame; phases are degrees of the "
               "gait cycle, 0° = the right ankle furthest in front of the left. Each change is also "
               "measured against the training walkers' own differences, the between-walker SD of "
               f"the feature: one below {SMALL_CHANGE:g} of it hardly changes, a minimum or "
               "maximum at the mean walker is named only when it stands out by that much, and a "
               "phase is not compared at an α where the amplitude of its harmonic is below "
               f"{NEAR_ZERO:g} between-walker SD of that amplitude (there the phase means little, "
               "and a linear axis that takes the amplitude through zero turns the phase by 180° "
               "without any walker doing so):</p><ul>"
               + "".join(f"<li><b>{e(label)}</b>: {e(DEFINITIONS[key])}.</li>"
                         for key, label, _ in FEATURES) + "</ul>")
    out += [axis_block(a, r, figures) for r in a.axes]
    return "\n".join(out)
