"""What a reader must know before trusting an axis's figures: too many eigenwalkers for the walkers
or groups (overfitting), which figure is the headline, an r that its p-value contradicts, and an
axis without a reliable signal. The CLI and the report print the same sentences.

The overfitting rule
--------------------
An axis is a least-squares fit of k eigenwalker scores plus an intercept. With n walkers it has
n − k − 1 residual degrees of freedom, and its in-sample R² is close to 1 for any target once k
nears n. With ``--groups`` the independent units are the G groups: a target that is one value per
group (a subject's sex, age or weight) is matched exactly by k + 1 ≥ G parameters. So the analysis
warns when

    k > n / 3   (fewer than three walkers per eigenwalker), or, with groups,   k > G − 2

(at most G − 2 eigenwalkers leave a group's value at least one degree of freedom to be predicted
rather than fitted). The largest k that passes is suggested for ``--components``; the k-sensitivity
figure shows how much the figures move with k.
"""

from __future__ import annotations

import math

import numpy as np

from stimuli.records import AxisMetrics

HEADLINE_WHY = (
    "The headline figure is the {name} one in the space of all walkers (the seed's scheme): each "
    "walker is predicted by an axis fitted without it{group}. The figure with the space refitted "
    "also leaves the held-out walkers out of the eigenwalkers and is fully out of sample; when "
    "the two disagree much, the axis depends on which walkers shape the space, and neither is "
    "stable (see the k-sensitivity). The in-sample R² measures the fit to the walkers it was "
    "fitted to, never how well it predicts. The permutation p-value tests that fit against "
    "targets shuffled {across}, so it accounts for the number of eigenwalkers and of independent "
    "{units}.")

NEGATIVE_R = (
    "A cross-validated r well below 0 means no signal, not an opposite one: each held-out walker "
    "is predicted from the others, and when the axis only fits noise, leaving out a walker with a "
    "high value lowers the others' mean, so its prediction regresses the other way.")


def largest_safe_k(n_walkers: int, n_groups: int | None = None) -> int:
    """The largest number of eigenwalkers the overfitting rule (see the module) allows:
    ⌊n / 3⌋, and at most G − 2 with G groups (0 or less: no number is safe)."""
    k = n_walkers // 3
    if n_groups is not None:
        k = min(k, n_groups - 2)
    return k


def overfitting_warning(n_components: int, n_walkers: int, n_groups: int | None = None,
                        column: str | None = None) -> str | None:
    """The warning when k eigenwalkers are many against ``n_walkers`` or ``n_groups`` (see the
    module), naming what to do; None when the rule passes."""
    safe = largest_safe_k(n_walkers, n_groups)
    if n_components <= safe:
        return None
    against = []
    if n_components > n_walkers / 3:
        against.append(f"{n_walkers} walkers (the rule: k ≤ n/3 = {n_walkers // 3})")
    if n_groups is not None and n_components > n_groups - 2:
        against.append(f"{n_groups} independent {column or 'group'}s (the rule: k ≤ groups − 2 "
                       f"= {n_groups - 2})")
    advice = (f"Analyse again with a smaller --components (at most {safe} by this rule)"
              if safe >= 1 else
              "No number of eigenwalkers passes this rule: record more "
              f"{'independent ' + (column or 'group') + 's' if n_groups is not None else 'walkers'}")
    return (f"Likely overfitting: {n_components} eigenwalkers are many against "
            + " and ".join(against)
            + ". The in-sample R² is then close to 1 whatever the target and says nothing, and the "
            f"cross-validated figures swing with k. {advice} and read the k-sensitivity figure "
            "(k_sensitivity.png, k_sensitivity.csv) before quoting a figure.")


MORE_K_GAIN = 0.1
"""A cross-validated figure (r, or accuracy as a share) higher by more than this at a larger k that
the overfitting rule allows is noted: the chosen k may be too few for the set."""


def more_components_notes(sensitivity, chosen_k: int, n_walkers, n_groups=None) -> list[str]:
    """One sentence per axis whose headline cross-validated figure in the k-sensitivity table
    (:func:`analysis.sensitivity.k_sensitivity`) rises by more than :data:`MORE_K_GAIN` at some
    k > ``chosen_k`` that still passes the overfitting rule (:func:`largest_safe_k`) for the
    walkers (and groups) that axis was fitted to: the default 15 eigenwalkers describe 80 walkers
    but may be too few for 800. ``n_walkers`` and ``n_groups`` are numbers, or dicts of them by
    axis name (an attribute known for some walkers only)."""
    notes = []
    if sensitivity is None or not len(sensitivity):
        return notes
    for axis, rows in sensitivity.groupby("axis", sort=False):
        n = n_walkers[axis] if isinstance(n_walkers, dict) else n_walkers
        g = n_groups[axis] if isinstance(n_groups, dict) else n_groups
        safe = largest_safe_k(n, g)
        chosen = rows[rows["k"] == chosen_k]
        larger = rows[(rows["k"] > chosen_k) & (rows["k"] <= safe)].dropna(subset=["value"])
        if chosen.empty or larger.empty or not np.isfinite(chosen["value"].iloc[0]):
            continue
        at = float(chosen["value"].iloc[0])
        best = larger.loc[larger["value"].idxmax()]
        if float(best["value"]) - at <= MORE_K_GAIN:
            continue
        figure, validation = str(best["figure"]), str(best["validation"])
        shown = (lambda v: f"{100 * v:.0f}%") if figure == "accuracy" else (lambda v: f"{v:.2f}")
        notes.append(
            f"Axis {axis}: its {validation} {figure} is {shown(at)} at the chosen k = {chosen_k} "
            f"but {shown(float(best['value']))} at k = {int(best['k'])}, which the overfitting "
            f"rule still allows (k ≤ {safe}): {chosen_k} eigenwalkers may be too few for this "
            "set. See the k-sensitivity figure; a k picked from that curve makes its figure "
            "optimistic, so fix k on other grounds (e.g. --components 0.9 for 90% of the "
            "variance) or confirm it on new walkers.")
    return notes


def disagreement_note(metrics: AxisMetrics, alpha: float = 0.05) -> str | None:
    """One sentence when the headline figure looks strong but its permutation p-value is not
    significant (few independent groups behind many walkers); None otherwise."""
    p = metrics.permutation_p
    if p is None or not metrics.n_permutations or p < alpha:
        return None
    name, value = metrics.headline_value()
    if value is None:
        return None
    if metrics.classifies:
        base = metrics.base_rate
        strong = base is not None and value >= base + 0.1
        shown = f"{100 * value:.1f}% correct"
    else:
        strong = value >= 0.3
        shown = f"r = {value:+.2f}"
    if not strong:
        return None
    headline = metrics.headline
    groups = headline.n_folds if headline is not None and headline.by == "group" else None
    if groups is not None:
        return (f"{shown} looks like a signal, but {metrics.p_text()}: the figure pools "
                f"{metrics.n_walkers} walkers from only {groups} independent "
                f"{headline.column}s, and with so few independent units a figure this large "
                "arises by chance often; the p-value, from targets permuted across groups, is "
                "the honest one.")
    return (f"{shown} looks like a signal, but {metrics.p_text()}: with {metrics.n_walkers} "
            "walkers and this many eigenwalkers, a figure this large arises by chance that "
            "often; the p-value, from targets permuted across walkers, is the honest one.")


def headline_why(grouped: bool, column: str | None) -> str:
    """Which figure is the headline and why (one paragraph)."""
    name = f"leave-one-{column}-out" if grouped else "leave-one-out"
    return HEADLINE_WHY.format(
        name=name, group=f" or any other walker of its {column}" if grouped else "",
        across=f"across {column}s" if grouped else "across walkers",
        units=f"{column}s" if grouped else "walkers")


def weak_axis_note(metrics: AxisMetrics) -> str | None:
    """``No reliable signal: …`` when :meth:`AxisMetrics.weakness` finds a reason, adding why a
    cross-validated r can be strongly negative when it is; None otherwise."""
    reason = metrics.weakness()
    if reason is None:
        return None
    _, value = metrics.headline_value()
    negative = (not metrics.classifies and value is not None and not math.isnan(value)
                and value < -0.1)
    return f"No reliable signal: {reason}." + (f" {NEGATIVE_R}" if negative else "")


def axis_notes(metrics: AxisMetrics, predictions: np.ndarray | None = None,
               target: np.ndarray | None = None, unit: str = "") -> str | None:
    """Everything a reader must know about one axis's figures in one paragraph
    (:func:`weak_axis_note`, :func:`disagreement_note`, :func:`unstable_note` and, given the
    headline held-out ``predictions`` and the ``target``, :func:`prediction_range_note`), or
    None."""
    notes = [weak_axis_note(metrics), disagreement_note(metrics), unstable_note(metrics)]
    if predictions is not None and target is not None:
        notes.append(prediction_range_note(metrics, predictions, target, unit))
    return " ".join(n for n in notes if n) or None


BEYOND = 0.5
"""A held-out prediction more than this share of the observed range beyond it is noted (a linear
axis predicts its most extreme walkers somewhat beyond the observed values even when it predicts
well: the demo's happy axis, r = 0.69, reaches a quarter of the range past the lowest mean
rating)."""


def prediction_range_note(metrics: AxisMetrics, predictions: np.ndarray, target: np.ndarray,
                          unit: str = "") -> str | None:
    """One sentence when the headline held-out predictions of a graded axis run far beyond the
    values observed (more than :data:`BEYOND` of their range past either end), the mark of an
    axis fitting noise; None otherwise and for a ±1 target."""
    predictions, target = np.asarray(predictions, float), np.asarray(target, float)
    if metrics.classifies or len(target) < 2 or not np.ptp(target):
        return None
    low, high, spread = float(target.min()), float(target.max()), float(np.ptp(target))
    p_low, p_high = float(predictions.min()), float(predictions.max())
    if p_low >= low - BEYOND * spread and p_high <= high + BEYOND * spread:
        return None
    name, _ = metrics.headline_value()
    unit = f" {unit}" if unit else ""
    return (f"The {name} predictions run from {p_low:.3g} to {p_high:.3g}{unit}, against "
            f"{low:.3g} to {high:.3g}{unit} observed: held-out walkers are predicted far outside "
            "anything seen, a sign that the axis fits noise (fewer eigenwalkers may help).")


UNSTABLE = 0.3
"""Fixed- and refitted-space headline figures further apart than this (r, or accuracy as a share)
are noted."""


def unstable_note(metrics: AxisMetrics) -> str | None:
    """One sentence when the headline figure in the space of all walkers and the one with the space
    refitted are further apart than :data:`UNSTABLE`; None otherwise."""
    fixed = metrics.headline
    if fixed is None:
        return None
    refitted = metrics.cross_validation(fixed.by, "refitted")
    if refitted is None or fixed.value is None or refitted.value is None:
        return None
    if abs(fixed.value - refitted.value) <= UNSTABLE:
        return None
    return (f"The {fixed.name} figure is {fixed.text()} in the space of all walkers but "
            f"{refitted.text()} with the space refitted: the axis depends on which walkers shape "
            "the eigenwalkers, and neither figure is stable.")
