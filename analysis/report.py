"""The HTML report: one self-contained page (figures embedded) to read from top to bottom.

It opens with the results (the axes, the reliability of the ratings, the viewpoint effects, the
predicted walkers) and then gives what they rest on (the eigenwalker space, the data: sessions and
exclusions, the settings and software). :data:`SECTIONS` is that order; :func:`build_report`
numbers the sections.
"""

from __future__ import annotations

import platform
import re
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli import __version__

from .htmlkit import STYLE, count
from .htmlkit import ci as _ci
from .htmlkit import e as _e
from .htmlkit import image as _image
from .htmlkit import num as _num
from .htmlkit import p_value as _p
from .htmlkit import table as _table
from .pipeline import Analysis
from .ratings import DROPPED_FRAMES, UNBALANCED
from .report_axes import axes_section
from .sidecars import NO_WINDOW

PACKAGES = ("numpy", "scipy", "pandas", "statsmodels", "pingouin", "matplotlib", "imageio")

def versions() -> dict[str, str]:
    """Versions of Python, this software and the libraries the analysis used."""
    out = {"eigenwalkers": __version__, "python": sys.version.split()[0],
           "platform": platform.platform()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


# ----------------------------------------------------------------------------------------------
def _axis_exclusions(a: Analysis) -> list[str]:
    out = []
    for result in a.axes:
        excluded = result.axis.metrics.excluded_walkers
        if excluded:
            out.append(f"<li>Axis <b>{_e(result.axis.name)}</b>: {len(excluded)} walkers without "
                       f"a value left out of its fit: {_e(', '.join(excluded))}.</li>")
    for name, reason in a.skipped_axes:
        out.append(f"<li>No axis <b>{_e(name)}</b>: {_e(reason)}.</li>")
    return out


BUTTON_SOURCES = {"sidecars": "from the session sidecars", "--buttons": "from --buttons; no sidecar "
                  "records it", "default": "the default; no sidecar records it"}


def _design_warnings(data) -> str:
    """The gaps in the design, as a warning box ('' when balanced)."""
    if not data.warnings:
        return ""
    items = "".join(f"<li>{_e(w)}</li>" for w in data.warnings)
    return (f'<div class="banner">Unbalanced design: {_e(UNBALANCED)}.<ul>{items}</ul></div>')


def _frame_warnings(data) -> str:
    """The sessions with dropped frames above the thresholds, as a warning box ('' if none)."""
    if not data.frame_warnings:
        return ""
    items = "".join(f"<li>{_e(w)}</li>" for w in data.frame_warnings)
    return f'<div class="banner">Dropped frames: {_e(DROPPED_FRAMES)}.<ul>{items}</ul></div>'


def _frames_cell(s) -> str:
    """A session's dropped frames for the sessions table, marked when over the thresholds."""
    if s.pacing == NO_WINDOW:
        return "n/a (no window)"
    if not s.n_frames_planned:
        return "–"
    if not s.n_dropped:
        return "none"
    text = f"{s.dropped_fraction:.2%} (worst trial {s.worst_trial_dropped_fraction:.1%})"
    return f'<span class="bad">{text}</span>' if s.dropped_frames_warning else text


def _data_section(a: Analysis, figures: dict) -> str:
    if a.ratings is None:
        return "\n".join([
            "<h2>The data</h2>",
            f"<p>No ratings: an analysis of the attributes in <code>walkers.csv</code> only. "
            f"Walker set: <code>{_e(a.walker_set.path)}</code> ({len(a.walker_set)} walkers).</p>",
            "<h3>Exclusions</h3><ul>", *(_axis_exclusions(a) or ["<li>None.</li>"]), "</ul>"])
    data, sessions, trials = a.ratings, a.ratings.sessions, a.ratings.trials
    out = ["<h2>The data</h2>"]
    per_scale = sessions.groupby("scale")["observer"].nunique()
    out.append(f"<p>{count(len(sessions), 'session file')} from "
               f"{count(sessions['observer'].nunique(), 'observer')} "
               f"in <code>{_e(data.folder)}</code>; {count(len(trials), 'trial')}, of which "
               f"{int(trials['included'].sum())} enter the averages. Walker set: "
               f"<code>{_e(a.walker_set.path)}</code> ({len(a.walker_set)} walkers). Observers per "
               "scale: " + ", ".join(f"{_e(s)} {n}" for s, n in per_scale.items()) +
               f". Ratings are on 1–{data.n_buttons} ({_e(BUTTON_SOURCES[data.n_buttons_source])}) "
               "and oriented so that high means more of the scale's first pole, whichever side its "
               "label was on." + (" The design is unbalanced (see the warning at the top)."
                                  if data.warnings else "") + "</p>")
    online = sessions[sessions["platform"] == "online"]
    if len(online):
        out.append(f"<p>{len(online)} of {len(sessions)} sessions ran online, in observers' web "
                   "browsers (<code>experiment import-online</code>; their sidecars record the "
                   "browser, the measured refresh and the pixels per degree); they are marked "
                   "(online) below.</p>")
    rows = []
    for s in sessions.itertuples(index=False):
        status = "complete" if s.complete else f'<span class="bad">{_e(s.exclusion)}</span>'
        if s.complete and not pd.isna(s.torn_line):
            status += f" (torn line {s.torn_line} left out)"
        sidecar = _e(s.sidecar) if s.sidecar == "ok" else f'<span class="bad">{_e(s.sidecar)}</span>'
        rows.append([_e(s.scale), _e(s.observer), s.session, f"{s.viewpoint_deg}°",
                     f"{s.n_trials} of {s.n_planned}", s.n_missing,
                     status + (" (simulated)" if s.simulated else "")
                     + (" (online)" if s.platform == "online" else ""), _frames_cell(s), sidecar,
                     f"<code>{_e(s.file)}</code>"])
    out.append(_table(["scale", "observer", "session", "viewpoint", "trials",
                       "no response", "status", "frames dropped", "sidecar", "file"], rows))
    incomplete = sessions[~sessions["complete"]]
    missing = int((trials["exclusion"] == "no response").sum())
    out.append("<h3>Exclusions</h3><ul>")
    out.append("<li>Incomplete sessions (fewer trials than planned: the sidecar's "
               f"<code>n_trials_planned</code>, or the {data.n_walkers} walkers of the set), kept "
               f"out of every average: {len(incomplete)}" +
               ("" if incomplete.empty else ": " + "; ".join(
                   f"{_e(r.observer)} session {r.session} ({_e(r.scale)}, {r.viewpoint_deg}°, "
                   f"{r.n_trials} of {r.n_planned} trials)" for r in incomplete.itertuples()))
               + ".</li>")
    out.append(f"<li>Trials without a response (in complete sessions), kept out of the averages: "
               f"{missing}.</li>")
    torn = data.torn
    out.append("<li>Torn last lines (a row cut short by a crash while it was written: no line "
               f"end and malformed), left out: {len(torn)}" +
               ("" if torn.empty else ": " + "; ".join(
                   f"<code>{_e(r.file)}</code> line {r.torn_line}" for r in torn.itertuples()))
               + ".</li>")
    bare = data.without_sidecar
    out.append("<li>Session files without a readable sidecar, analysed from the CSV alone (their "
               "number of buttons, walker set and planned trials could not be checked): "
               f"{len(bare)}" + ("" if bare.empty else ": " + "; ".join(
                   f"<code>{_e(r.file)}</code> ({_e(r.sidecar)})" for r in bare.itertuples()))
               + ".</li>")
    out += _axis_exclusions(a)
    out.append("</ul>")
    out.append(_image(figures.get("scores"), "score distributions per observer"))
    return "\n".join(out)


def _size_text(a: Analysis) -> str:
    """What the report says about body size: normalised or not, and its share in each leading
    eigenwalker."""
    s = a.space
    if s.reference_height_ is not None:
        factors = s.size_factors_
        size = (f"Every walker was scaled to the population's mean head-to-ankle height, "
                f"{s.reference_height_:.0f} mm, before the PCA (factors {factors.min():.3f} to "
                f"{factors.max():.3f}), as the display scales every walker to the same size; new "
                "walkers are scaled the same way before they are projected. ")
    else:
        size = ("Body size was not normalised (<code>--normalise-size</code> would scale every "
                "walker to the mean height first, as the display does). ")
    shares = ", ".join(f"{j + 1}: {100 * share:.0f}%" for j, share in enumerate(a.height_shares))
    return (f"<p>{size}Share of each leading eigenwalker's variance that body height (head to "
            f"ankles, as recorded) explains, r²: {shares}.</p>" if shares else f"<p>{size}</p>")


def _confound_text(a: Analysis) -> str:
    if not a.confounds:
        return ""
    items = "".join(f"<li>{_e(c.text())}.</li>" for c in a.confounds)
    return ("<p class=bad>Possible confounds: a categorical column of walkers.csv explains most "
            "of the variance of these features or eigenwalkers, so an axis that uses them may "
            "describe that column rather than the trait:</p><ul>" + items + "</ul>")


def _space_section(a: Analysis, figures: dict) -> str:
    s = a.space
    return ("<h2>The eigenwalker space</h2>"
            f"<p>{s.n_walkers_} walkers linearised (second-order Fourier fit, phase-aligned) and "
            f"reduced to {s.n_components_} eigenwalkers, which hold "
            f"{100 * s.explained_variance_ratio_.sum():.1f}% of the variance of the walker "
            f"vectors. Checksum <code>{s.checksum()[:16]}…</code>.</p>"
            + _size_text(a) + _confound_text(a)
            + _image(figures.get("variance"), "explained variance"))


def _warnings(a: Analysis) -> str:
    """What the analysis warns about before anything else (as the CLI does)."""
    if not a.warnings:
        return ""
    return ('<div class="banner"><ul>' + "".join(f"<li>{_e(w)}</li>" for w in a.warnings)
            + "</ul></div>")


def _reliability_section(a: Analysis, figures: dict) -> str:
    if a.ratings is None:
        return "<h2>Reliability</h2><p>No ratings were analysed.</p>"
    t = a.reliability
    out = ["<h2>Reliability</h2>",
           "<p>Walkers are the targets and observers the raters. ICC(2,1) and ICC(2,k): absolute "
           "agreement of one observer and of the mean of the k observers (two-way random); "
           "ICC(3,k): consistency of the mean (two-way mixed); 95% confidence intervals in "
           "brackets (ICCs: McGraw &amp; Wong's 1996 F intervals; Cronbach's α: Feldt's 1965 F "
           "interval). Viewpoint "
           "<i>all</i> uses each observer's mean over the viewpoints: its ICC(2,k) is the "
           "reliability of the r that the axes are fitted to.</p>"]
    rows = [[_e(r.scale), _e(r.viewpoint if r.viewpoint == "all" else f"{r.viewpoint}°"),
             r.n_observers, r.n_walkers, _ci(r, "icc2_1"), _ci(r, "icc2_k"), _ci(r, "icc3_k"),
             _ci(r, "cronbach_alpha")] for _, r in t.iterrows()]
    out.append(_table(["scale", "viewpoint", "observers", "walkers", "ICC(2,1)", "ICC(2,k)",
                       "ICC(3,k)", "Cronbach's α"], rows))
    views = [c for c in t.columns if c.startswith("r_view")]
    rows = [[_e(r.scale), f"{r.viewpoint}°", *(_num(r[c], 2) for c in views)]
            for _, r in t[t["viewpoint"] != "all"].iterrows()]
    out.append("<p>Correlation of the walker means (over observers) between viewpoints:</p>")
    out.append(_table(["scale", "viewpoint", *(c.replace("r_view", "") + "°" for c in views)],
                      rows))
    out.append(_image(figures.get("viewpoints"), "agreement between viewpoints"))
    return "\n".join(out)


def _viewpoint_section(a: Analysis) -> str:
    out = ["<h2>Viewpoint effects</h2>",
           "<p>Linear mixed model per scale (REML): "
           "<code>score ~ C(viewpoint) + (1 | observer) + (1 | walker)</code>, observers and "
           "walkers crossed. Contrasts are against the "
           "smallest viewpoint; the Wald test asks whether any viewpoint differs. The full "
           "output is in <code>viewpoint_effects.txt</code>.</p>"]
    if a.ratings is None:
        out.append("<p>No ratings were analysed.</p>")
    elif not a.viewpoint_models:
        out.append("<p>No scale was rated from more than one viewpoint.</p>")
    for m in a.viewpoint_models:
        if m.problem:
            out.append(f"<h3>{_e(m.scale)}</h3><p>{m.n_ratings} ratings, {m.n_observers} "
                       f"observers, {m.n_walkers} walkers. <span class=\"bad\">Not fitted: "
                       f"{_e(m.problem)}.</span></p>")
            continue
        rows = [[_e(r.term), _num(r.estimate), _num(r.se), _num(r.z, 2), _p(r.p),
                 f"[{_num(r.ci_low)}, {_num(r.ci_high)}]"] for r in m.fixed.itertuples()]
        total = sum(v for v in m.variances.values() if np.isfinite(v)) or 1.0
        parts = ", ".join(f"{_e(k)} {v:.3f} ({100 * v / total:.0f}%)"
                          for k, v in m.variances.items() if np.isfinite(v))
        flag = "" if m.converged else ' <span class="bad">(the fit did not converge)</span>'
        out.append(f"<h3>{_e(m.scale)}</h3><p>{m.n_ratings} ratings, {m.n_observers} observers, "
                   f"{m.n_walkers} walkers. Viewpoint: χ²({m.wald_df}) = {m.wald_chi2:.2f}, "
                   f"p = {_p(m.wald_p)}{flag}. Variances: {parts}.</p>")
        out.append(_table(["term", "estimate", "SE", "z", "p", "95% CI"], rows))
        for warning in m.warnings:
            out.append(f'<p class="bad">{_e(warning)}</p>')
        for note in m.notes:
            out.append(f"<p class=muted>{_e(note)}</p>")
    return "\n".join(out)


def _prediction_value(row, axis, *, short: bool = False) -> tuple[str, str]:
    """The predicted value and its interval of one walker on one axis, as table cells (``short``:
    without the discriminant value of sex)."""
    name = axis.name
    if f"{name}_p_male" in row:
        value = f"P(male) = {row[f'{name}_p_male']:.2f}"
        return (value if short else f"{value} <span class=muted>(discriminant "
                f"{row[f'{name}_pred']:+.2f})</span>", "–")
    return (f"{row[f'{name}_pred']:.3g}",
            f"[{row[f'{name}_low']:.3g}, {row[f'{name}_high']:.3g}]")


def _clipping_note(axes) -> str:
    """What the report says about clipping predictions to the rating scale."""
    ranges = {ax.name: ax.prediction.value_range for ax in axes if ax.kind == "rating"}
    clipped = {n: r for n, r in ranges.items() if r}
    if not ranges:
        return ""
    if not clipped:
        return ("The predictions of the rated scales are not clipped to the rating scale (these "
                "axes do not record its range). ")
    scales = sorted({f"{_num(r[0], 0)}–{_num(r[1], 0)}" for r in clipped.values()})
    return (f"Predictions and interval ends of the rated scales ({_e(', '.join(clipped))}) are "
            f"clipped to the rating scale, {' and '.join(scales)}: a mean rating cannot lie "
            "outside it, so clipping only moves a value towards the true one and never lowers "
            "the coverage. Attribute axes (weight, age) are not clipped. ")


def _feature_text(features) -> str:
    """The per-feature range check, in words (:mod:`analysis.featurecheck`)."""
    if features is None:
        return ""
    return ("<b>Features</b>: each gait feature (height; the others measured on the walker "
            f"scaled to the training walkers' mean height of {features.reference_height_mm:.0f} "
            "mm: shoulder and hip width, their ratio, sways, elbows, bounce, frequency, "
            "obliquity) against the training walkers' (Box-Cox transformed, t prediction "
            f"interval), combined over the {len(features.names)} features by Bonferroni: "
            f"p (features). Of the training walkers, each left out, "
            f"{100 * features.loo_flag_rate:.1f}% have p (features) &lt; {features.flag_p:g}. ")


def _flag(value: bool) -> str:
    return '<span class="bad">yes</span>' if value else "no"


def prediction_section(a: Analysis, figures: dict) -> str:
    """The section of the walkers of ``--predict``, read off the axes (one table a walker)."""
    frame, population = a.predictions, a.population
    axes = [r.axis for r in a.axes]
    coverage = [f"{_e(ax.name)} {100 * ax.prediction.interval.coverage:.1f}%"
                for ax in axes if ax.prediction.interval is not None]
    out = ["<h2>Predicted walkers</h2>",
           f"<p>The {len(frame)} walkers of <code>{_e(a.predicted_set.path)}</code> were "
           "linearised like the training walkers (same frequency estimation, centring, phase "
           "alignment and ω scaling) and projected into the eigenwalker space of the analysis. "
           "<b>Score</b>: the walker's position along an axis in population SDs (α of mean + α · SD "
           "· direction). <b>Predicted</b>: intercept + scores · c in the axis's unit; for sex the "
           "probability of “male” from a logistic (Platt) calibration of the training walkers' "
           "leave-one-out discriminant values. <b>Interval</b>: the prediction plus the "
           "2.5%/97.5% order statistics of the leave-one-out residuals (jackknife); for a walker "
           "from the training population it covers " + (", ".join(coverage) or "–") + ". "
           + _clipping_note(axes) +
           "<b>Distance</b>: Mahalanobis distance over the "
           f"{population.n_components} scores (typical ≈ "
           f"{np.sqrt(population.n_components):.1f}), p-value from Hotelling's T² for a new "
           "walker. <b>Residual</b>: the length of the walker vector's part outside the "
           "eigenwalkers, in multiples of the training walkers' median (each left out of the space "
           "in turn), p-value from a scaled χ² matched to those. Of the training walkers, each "
           f"left out, {100 * population.loo_flag_rate:.1f}% have either p &lt; "
           f"{population.flag_p:g}. " + _feature_text(population.features) +
           "A walker is flagged as an extrapolation by any of these. "
           "An axis is marked <i>outside</i> when the score lies beyond every training walker's. "
           "The table is also in <code>predictions.csv</code>.</p>"]
    checked = "feature_p" in frame
    rows = [[_e(row["walker_id"]), _num(row["distance"], 2), _p(row["distance_p"]),
             _num(row["residual_ratio"], 2), _p(row["residual_p"]),
             *([_p(row["feature_p"])] if checked else []), _flag(row["extrapolation"])]
            for _, row in frame.iterrows()]
    out.append(_table(["walker", "distance", "p (distance)", "residual ×", "p (residual)",
                       *(["p (features)"] if checked else []), "flagged"], rows))
    out.append(_image(figures.get("predictions"), "distance and residual of predicted walkers"))
    out.append("<p>The predicted values (with their intervals in each walker's table below):</p>")
    rows = [[_e(row["walker_id"]), *(_prediction_value(row, ax, short=True)[0] for ax in axes)]
            for _, row in frame.iterrows()]
    out.append(_table(["walker", *(ax.name for ax in axes)], rows))
    for _, row in frame.iterrows():
        out.append(f"<h3>{_e(row['walker_id'])}</h3>")
        if row["warning"]:
            out.append(f'<p class="bad">{_e(row["warning"])}.</p>')
        table = []
        for ax in axes:
            low, high = ax.prediction.score_range
            value, interval = _prediction_value(row, ax)
            known = row.get(f"{ax.name}_known")
            outside = ' <span class="bad">outside</span>' if row[f"{ax.name}_outside"] else ""
            table.append([_e(ax.name), f"{row[f'{ax.name}_score']:+.2f}{outside}",
                          f"{low:+.2f} to {high:+.2f}", value, interval, _e(ax.unit),
                          "–" if known is None or pd.isna(known) else _e(known)])
        out.append(_table(["axis", "score (SD)", "training walkers", "predicted", "95% interval",
                           "unit", "in walkers.csv"], table))
    return "\n".join(out)


def build_report(a: Analysis, figures: dict[str, Path], files: list[Path], *, command: str = ""
                 ) -> str:
    """The report page as HTML text (figures embedded as data URIs)."""
    trials = a.ratings.trials if a.ratings is not None else None
    banner = ""
    if trials is not None and a.ratings.n_simulated:
        banner = (f'<p class="banner">This analysis includes {a.ratings.n_simulated} ratings of '
                  f"simulated observers ({int(trials['simulated'].sum() / max(len(trials), 1) * 100)}"
                  "% of all trials; rows marked simulated, accepted with --include-simulated). "
                  "Its numbers describe the simulation, not people.</p>")
    if trials is not None:
        excluded = int((~trials["included"]).sum())
        summary = (f"<p>{len(a.ratings.sessions)} sessions, {trials['observer'].nunique()} "
                   f"observers, {len(trials)} trials ({excluded} kept out of the averages), ")
    else:
        summary = "<p>No ratings, "
    summary += (f"{len(a.walker_set)} walkers, {a.space.n_components_} eigenwalkers, "
                f"{len(a.axes)} axes"
                + (f", {len(a.predictions)} predicted walkers" if a.predictions is not None else "")
                + ".</p>")
    version_rows = [[_e(k), _e(v)] for k, v in versions().items()]
    options = [[_e(k), _e(v)] for k, v in a.options.items()]
    settings = "\n".join([
        "<h2>Settings and software</h2>", _table(["setting", "value"], options),
        _table(["software", "version"], version_rows),
        "<p>Files written beside this report: "
        + ", ".join(f"<code>{_e(f)}</code>" for f in files) + "."
        + _copies_text(figures) + "</p>"])
    by_title = {"Axes": axes_section(a, figures), "Reliability": _reliability_section(a, figures),
                "Viewpoint effects": _viewpoint_section(a),
                "Predicted walkers": (prediction_section(a, figures)
                                      if a.predictions is not None else ""),
                "The eigenwalker space": _space_section(a, figures),
                "The data": _data_section(a, figures), "Settings and software": settings}
    sections = [by_title[title] for title in SECTIONS if by_title[title]]
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        "<title>Eigenwalker analysis</title>", f"<style>{STYLE}</style></head><body>",
        "<h1>Eigenwalker analysis" + (" of rating data" if trials is not None else "") + "</h1>",
        f"<p class=muted>Created {_e(a.created_at)} by eigenwalkers {_e(__version__)}"
        + (f": <code>{_e(command)}</code>" if command else "") + "</p>",
        banner, _design_warnings(a.ratings) if a.ratings is not None else "",
        _frame_warnings(a.ratings) if a.ratings is not None else "", _warnings(a), summary,
        *numbered(sections), "</body></html>",
    ]
    return "\n".join(p for p in parts if p)


def _copies_text(figures: dict[str, Path]) -> str:
    """The sentence that says in which other formats each figure was written too (``analysis run
    --figure-format``), or ''."""
    stills = [p for p in figures.values() if p.suffix == ".png"]
    formats = [name for name in ("svg", "pdf")
               if stills and all(p.with_suffix(f".{name}").is_file() for p in stills)]
    if not formats:
        return ""
    return (" Each PNG figure is also written as " + " and as ".join(n.upper() for n in formats)
            + ", with the same name, for print.")


SECTIONS = ("Axes", "Reliability", "Viewpoint effects", "Predicted walkers",
            "The eigenwalker space", "The data", "Settings and software")
"""The report's sections in their order: the results first, then what they rest on."""

_HEADING = re.compile(r"^(\s*<h2>)(?:\d+\.\s*)?")


def numbered(sections: list[str]) -> list[str]:
    """The sections (HTML, each opening with its ``<h2>``, maybe numbered already) numbered 1, 2,
    … in the order given.

    Raises
    ------
    ValueError
        If a section does not open with an ``<h2>`` heading (the layout would be wrong).
    """
    out = []
    for number, section in enumerate(sections, 1):
        if not _HEADING.match(section):
            raise ValueError(f"Report section {number} does not open with an <h2> heading: "
                             f"{section[:60]!r}")
        out.append(_HEADING.sub(rf"\g<1>{number}. ", section, count=1))
    return out
