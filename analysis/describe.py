"""Describe a walker, and an axis, by gait features a scientist can check.

Every feature is computed from the walker's postures over one gait cycle (64 phases, with
:func:`stimuli.synthesis.phase_posture`), in the walker's own frame (x to its right, y forward, z up):

- ``height_mm``: the head-to-ankle height (:mod:`stimuli.size`): the head joint's height above the
  mean of the ankle joints in the mean posture;
- ``shoulder_width_mm`` / ``hip_width_mm``: mean distance between the shoulder joints / between the
  hip joints;
- ``shoulder_hip_ratio``: mean distance between the shoulders / mean distance between the hip joints;
- ``pelvis_sway_mm`` / ``head_sway_mm``: amplitude (half the peak-to-peak range) of the pelvis' / the
  head's lateral (x) motion;
- ``elbow_distance_mm``: mean lateral distance of the two elbows from the trunk's midline (the line
  from the pelvis to the clavicle, taken at the elbow's height);
- ``vertical_bounce_mm``: amplitude of the pelvis' vertical (z) motion;
- ``frequency_hz``: gait-cycle frequency;
- ``hip_phase_deg``: phase of the cycle at which the hips' midpoint is furthest to the walker's right,
  from the fundamental of its lateral motion; 0° is the phase reference of :mod:`stimuli.linear` (the
  right ankle furthest in front of the left). This is nearly the pelvis' lateral sway;
- ``hip_obliquity_mm``: amplitude of the pelvic obliquity at the stride frequency: the fundamental
  (sin ωt, cos ωt) of the right hip joint's height minus the left hip joint's;
- ``vertical_hip_phase_deg``: phase of the cycle at which that fundamental peaks, i.e. at which the
  right hip is highest relative to the left (same 0° as above). It is the hips' *vertical* motion
  relative to the stride: a shift of 180° means that the right hip is high where it was low.
  (Troje 2002 reports the male walker's hip motion phase-shifted by 180° against the female's;
  the lab's published sex axis reduces the obliquity instead, and so does the default population,
  whose sex effects follow that axis.) With an obliquity
  near 0 mm the phase is not meaningful.

:func:`describe_axis` evaluates them at α = −3, 0 and +3 SD along an axis and writes one sentence
per feature. What counts as a change is measured against the training walkers' own differences
(:func:`feature_spread`, the between-walker SD of each feature): a feature whose change from −3 to
+3 SD is below :data:`SMALL_CHANGE` of its SD "hardly changes", a minimum or maximum at the mean
walker is named only when it stands out by that much, and the phase of a harmonic is not reported
at an α where the harmonic's amplitude is within :data:`NEAR_ZERO` SDs of zero (a walker whose
pelvic obliquity is 1 mm has no meaningful obliquity phase, and a linear axis that takes the
obliquity through zero turns its phase by 180° without any walker's hips doing so).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from stimuli.axes import Axis, synthesize
from stimuli.size import body_height
from stimuli.skeleton import JOINT_INDEX
from stimuli.space import EigenwalkerSpace
from stimuli.synthesis import phase_posture
from stimuli.vector import split_vector

FEATURES: tuple[tuple[str, str, str], ...] = (
    ("height_mm", "Head-to-ankle height", "mm"),
    ("shoulder_width_mm", "Shoulder width (between the shoulder joints)", "mm"),
    ("hip_width_mm", "Hip width (between the hip joints)", "mm"),
    ("shoulder_hip_ratio", "Shoulder-to-hip width ratio", ""),
    ("pelvis_sway_mm", "Lateral sway of the pelvis", "mm"),
    ("head_sway_mm", "Lateral sway of the head", "mm"),
    ("elbow_distance_mm", "Elbow distance from the trunk", "mm"),
    ("vertical_bounce_mm", "Vertical bounce of the pelvis", "mm"),
    ("frequency_hz", "Gait frequency", "Hz"),
    ("hip_phase_deg", "Phase of the hips' lateral motion", "°"),
    ("hip_obliquity_mm", "Pelvic obliquity (right minus left hip height, at the stride frequency)",
     "mm"),
    ("vertical_hip_phase_deg", "Vertical hip phase (right hip highest above the left)", "°"),
)
"""(key, label, unit) of each feature, in report order."""

DEFINITIONS: dict[str, str] = {
    "height_mm": "height of the head joint above the mean of the two ankle joints in the mean "
                 "posture (proportional to stature)",
    "shoulder_width_mm": "mean distance between the shoulder joints over the cycle",
    "hip_width_mm": "mean distance between the hip joints over the cycle",
    "shoulder_hip_ratio": "mean distance between the shoulder joints / mean distance between the "
                          "hip joints",
    "pelvis_sway_mm": "half the peak-to-peak range of the pelvis' lateral (x) motion",
    "head_sway_mm": "half the peak-to-peak range of the head's lateral (x) motion",
    "elbow_distance_mm": "mean lateral distance of the elbows from the trunk's midline (pelvis to "
                         "clavicle) at the elbow's height",
    "vertical_bounce_mm": "half the peak-to-peak range of the pelvis' vertical (z) motion",
    "frequency_hz": "gait-cycle (stride) frequency",
    "hip_phase_deg": "phase at which the hips' midpoint is furthest to the walker's right (the "
                     "fundamental of its lateral motion; nearly the pelvis' sway)",
    "hip_obliquity_mm": "amplitude of the fundamental (stride frequency) of the right hip joint's "
                        "height minus the left hip joint's",
    "vertical_hip_phase_deg": "phase at which that fundamental peaks: the right hip is highest "
                              "relative to the left (the hips' vertical motion relative to the "
                              "stride; meaningless when the obliquity is near 0 mm)",
}
"""One line per feature, for the report; phases are degrees of the gait cycle, 0° = the right
ankle furthest in front of the left."""

PHASE_FEATURES = ("hip_phase_deg", "vertical_hip_phase_deg")
PHASE_AMPLITUDES: dict[str, tuple[str, str]] = {
    "hip_phase_deg": ("hip_lateral_fundamental_mm", "the hips' lateral motion"),
    "vertical_hip_phase_deg": ("hip_obliquity_mm", "the pelvic obliquity"),
}
"""Each phase feature → (key, words) of the amplitude of the harmonic whose phase it is
(:func:`phase_amplitudes`)."""
ALPHAS = (-3.0, 0.0, 3.0)
N_PHASES = 64

SMALL_CHANGE = 0.25
"""A change from −3 to +3 SD below this many between-walker SDs of the feature "hardly changes"
(for a phase: a shift below this many circular SDs); an extremum at the mean walker is named only
when it stands out from both ends by at least this many."""
NEAR_ZERO = 1.0
"""A harmonic whose amplitude at an α is below this many between-walker SDs of that amplitude has
no phase worth reporting there."""


def gait_features(vector: np.ndarray) -> dict[str, float]:
    """The gait features of one walker vector (see the module docstring).

    Parameters
    ----------
    vector : ndarray, shape (226,)

    Returns
    -------
    dict of str to float
    """
    coefficients, frequency = split_vector(vector)
    cycle = phase_posture(coefficients, np.linspace(0, 2 * math.pi, N_PHASES, endpoint=False))
    j = JOINT_INDEX

    def width(right: str, left: str) -> float:
        return float(np.mean(np.linalg.norm(cycle[:, j[right]] - cycle[:, j[left]], axis=-1)))

    def amplitude(joint: str, axis: int) -> float:
        return 0.5 * float(np.ptp(cycle[:, j[joint], axis]))

    pelvis, clavicle = cycle[:, j["pelvis"]], cycle[:, j["clavicle"]]
    distances = []
    for elbow in ("r_elbow", "l_elbow"):
        point = cycle[:, j[elbow]]
        height = clavicle[:, 2] - pelvis[:, 2]
        share = np.where(np.abs(height) > 1e-9, (point[:, 2] - pelvis[:, 2]) / height, 0.0)
        midline_x = pelvis[:, 0] + share * (clavicle[:, 0] - pelvis[:, 0])
        distances.append(np.abs(point[:, 0] - midline_x))
    hips = 0.5 * (coefficients[:, j["r_hip"], 0] + coefficients[:, j["l_hip"], 0])
    obliquity = coefficients[:, j["r_hip"], 2] - coefficients[:, j["l_hip"], 2]
    shoulder_width, hip_width = width("r_shoulder", "l_shoulder"), width("r_hip", "l_hip")
    return {
        "height_mm": float(body_height(vector)),
        "shoulder_width_mm": shoulder_width,
        "hip_width_mm": hip_width,
        "shoulder_hip_ratio": shoulder_width / hip_width,
        "pelvis_sway_mm": amplitude("pelvis", 0),
        "head_sway_mm": amplitude("head", 0),
        "elbow_distance_mm": float(np.mean(distances)),
        "vertical_bounce_mm": amplitude("pelvis", 2),
        "frequency_hz": float(frequency),
        "hip_phase_deg": _peak_phase(hips),
        "hip_obliquity_mm": math.hypot(obliquity[1], obliquity[2]),
        "vertical_hip_phase_deg": _peak_phase(obliquity),
    }


def phase_amplitudes(vector: np.ndarray) -> dict[str, float]:
    """Amplitudes (mm) of the harmonics whose phases :func:`gait_features` reports.

    ``hip_lateral_fundamental_mm``: the fundamental of the hips' midpoint's lateral motion (its
    phase is ``hip_phase_deg``); ``hip_obliquity_mm``: the pelvic obliquity's fundamental (its
    phase is ``vertical_hip_phase_deg``).
    """
    coefficients, _ = split_vector(vector)
    j = JOINT_INDEX
    hips = 0.5 * (coefficients[:, j["r_hip"], 0] + coefficients[:, j["l_hip"], 0])
    obliquity = coefficients[:, j["r_hip"], 2] - coefficients[:, j["l_hip"], 2]
    return {"hip_lateral_fundamental_mm": math.hypot(hips[1], hips[2]),
            "hip_obliquity_mm": math.hypot(obliquity[1], obliquity[2])}


def feature_spread(vectors: np.ndarray) -> dict[str, float]:
    """The between-walker SD of every feature, and of the amplitude behind each phase.

    Parameters
    ----------
    vectors : ndarray, shape (n, 226)
        The training walkers, in the frame the axes are described in (size-normalised when the
        space normalises size); n ≥ 2.

    Returns
    -------
    dict of str to float
        The SD (ddof 1) of each key of :func:`gait_features` and of :func:`phase_amplitudes`; for
        the phases the circular SD in degrees, √(−2 ln R̄) with R̄ the mean resultant length.
    """
    vectors = np.atleast_2d(vectors)
    if len(vectors) < 2:
        raise ValueError(f"feature_spread needs at least 2 walkers, got {len(vectors)}.")
    rows = [{**gait_features(v), **phase_amplitudes(v)} for v in vectors]
    out = {}
    for key in rows[0]:
        values = np.array([row[key] for row in rows])
        if key in PHASE_FEATURES:
            resultant = float(np.abs(np.mean(np.exp(1j * np.radians(values)))))
            out[key] = math.degrees(math.sqrt(-2.0 * math.log(max(resultant, 1e-300))))
        else:
            out[key] = float(np.std(values, ddof=1))
    return out


def _peak_phase(coefficients: np.ndarray) -> float:
    """Phase (degrees, 0 … 360) at which the fundamental a sin φ + b cos φ peaks: atan2(a, b)."""
    return math.degrees(math.atan2(coefficients[1], coefficients[2])) % 360.0


def format_value(value: float, unit: str = "") -> str:
    """Three significant digits, keeping trailing zeros (2.00, 24.0, 201)."""
    magnitude = math.floor(math.log10(abs(value))) if value != 0 else 0
    text = f"{value:.{max(0, 2 - magnitude)}f}"
    return f"{text} {unit}" if unit else text


def _walker_sds(change: float, sd: float | None) -> str:
    """``0.36 between-walker SD``: a change in units of the walkers' own SD of the feature."""
    return "" if not sd else f"{abs(change) / sd:.2f} between-walker SD"


def _phase_sentence(label: str, low: float, high: float, *, sd: float | None,
                    amplitudes: tuple[float, float] | None, amplitude_sd: float | None,
                    amplitude_words: str, amplitude_unit: str) -> str:
    reference = "0° = right ankle furthest forward"
    if amplitudes is not None and amplitude_sd:
        near = [a < NEAR_ZERO * amplitude_sd for a in amplitudes]
        limit = (f"less than {NEAR_ZERO:g} between-walker SD "
                 f"({format_value(amplitude_sd, amplitude_unit)})")
        if all(near):
            return (f"{label}: not meaningful along this axis: {amplitude_words} is only "
                    f"{format_value(amplitudes[0], amplitude_unit)} at −3 SD and "
                    f"{format_value(amplitudes[1], amplitude_unit)} at +3 SD, {limit}.")
        if any(near):
            kept, dropped = (0, 1) if near[1] else (1, 0)
            ends, phases = ("−3 SD", "+3 SD"), (low, high)
            return (f"{label}: peaks at {phases[kept]:.0f}° of the cycle at {ends[kept]}; at "
                    f"{ends[dropped]} {amplitude_words} is only "
                    f"{format_value(amplitudes[dropped], amplitude_unit)}, {limit}, so its phase "
                    f"there ({phases[dropped]:.0f}°) is not meaningful and no shift is given "
                    f"({reference}).")
    shift = (high - low + 180.0) % 360.0 - 180.0
    size = _walker_sds(shift, sd)
    if sd and abs(shift) < SMALL_CHANGE * sd:
        return (f"{label} hardly changes: peaks at {low:.0f}° of the cycle at −3 SD and at "
                f"{high:.0f}° at +3 SD (a shift of {shift:+.0f}°, {size}; {reference}).")
    return (f"{label}: peaks at {low:.0f}° of the cycle at −3 SD and at {high:.0f}° at +3 SD "
            f"(a shift of {shift:+.0f}°{', ' + size if size else ''}; {reference}).")


def feature_sentence(label: str, unit: str, low: float, high: float, *, mid: float | None = None,
                     phase: bool = False, sd: float | None = None,
                     amplitudes: tuple[float, float] | None = None,
                     amplitude_sd: float | None = None, amplitude_words: str = "the harmonic",
                     amplitude_unit: str = "mm") -> str:
    """One sentence comparing a feature at −3 SD (``low``) and +3 SD (``high``).

    Parameters
    ----------
    label, unit : str
    low, high : float
        The feature at −3 and +3 SD.
    mid : float, optional
        The value at the mean walker: a feature that is smaller (or larger) there than at both
        ends is said to be so, instead of reporting only the two ends (an amplitude whose timing
        turns along the axis passes through a minimum there), when it stands out by more than a
        tenth of the feature's range over the three walkers and, with ``sd``, by at least
        :data:`SMALL_CHANGE` between-walker SDs.
    phase : bool
        The feature is a phase in degrees (the shift is taken round the circle).
    sd : float, optional
        The training walkers' SD of the feature (:func:`feature_spread`; for a phase its circular
        SD): a change below :data:`SMALL_CHANGE` of it "hardly changes", and every change is also
        given in these units. Without it (or when it is 0), a change below 1% hardly changes.
    amplitudes : (float, float), optional
        For a phase: the amplitude of its harmonic at −3 and +3 SD. With ``amplitude_sd`` (the
        walkers' SD of that amplitude) the phase is not compared at an end where the amplitude is
        below :data:`NEAR_ZERO` SDs of it.
    amplitude_words, amplitude_unit : str
        What the amplitude is (``"the pelvic obliquity"``) and its unit, for the sentence.
    """
    if phase:
        return _phase_sentence(label, low, high, sd=sd, amplitudes=amplitudes,
                               amplitude_sd=amplitude_sd, amplitude_words=amplitude_words,
                               amplitude_unit=amplitude_unit)
    if mid is not None:
        spread = max(low, high, mid) - min(low, high, mid)
        dip = min(low, high) - mid
        peak = mid - max(low, high)
        stands = max(dip, peak)
        if spread > 0 and stands > 0.1 * spread and (not sd or stands >= SMALL_CHANGE * sd):
            where = "smallest" if dip > 0 else "largest"
            return (f"{label} is {where} at the mean walker: {format_value(low, unit)} at −3 SD, "
                    f"{format_value(mid, unit)} at the mean, {format_value(high, unit)} at +3 SD "
                    "(the axis changes the motion's timing, not only its size).")
    size = _walker_sds(high - low, sd)
    if sd:
        small = abs(high - low) < SMALL_CHANGE * sd
    else:
        small = abs(high - low) <= 0.01 * max(abs(low), abs(high), 1e-12)
    if small:
        return (f"{label} hardly changes: {format_value(low, unit)} at −3 SD, "
                f"{format_value(high, unit)} at +3 SD{f' ({size})' if size else ''}.")
    parts = [] if low == 0 else [f"{100 * (high - low) / abs(low):+.0f}%"]
    parts += [size] if size else []
    change = f" ({', '.join(parts)})" if parts else ""
    verb = "rises" if high > low else "falls"
    return (f"{label} {verb} from {format_value(low, unit)} at −3 SD to {format_value(high, unit)} at "
            f"+3 SD{change}.")


def describe_axis(space: EigenwalkerSpace, axis: Axis, alphas=ALPHAS, *,
                  direction: str = "filter", training_scores: np.ndarray | None = None,
                  spread: Mapping[str, float] | None = None) -> dict:
    """Gait features of the walkers at α = −3, 0, +3 SD along an axis, with a sentence each.

    Parameters
    ----------
    space : EigenwalkerSpace
    axis : Axis
    alphas : sequence of float
    direction : {'filter', 'pattern'}
        Along the axis's filter (its discriminant direction) or its pattern.
    training_scores : ndarray, shape (n, k), optional
        The scores of the walkers the axis was fitted to: their range along the direction (in its
        population SDs) is recorded, and every α beyond it is flagged as an extrapolation.
    spread : mapping of str to float, optional
        The training walkers' between-walker SDs (:func:`feature_spread`): the sentences measure
        each change against them (see :func:`feature_sentence`). Without it a change below 1%
        hardly changes and every phase is compared.

    Returns
    -------
    dict
        ``{"alphas": [...], "features": [{"name", "label", "unit", "values", "definition",
        "sentence"}, ...], "definitions": str}``, ready for ``Axis.description`` and the report;
        a phase feature also has ``"amplitudes"`` (its harmonic's amplitude at each α, mm); with
        ``spread`` each feature has ``"walker_sd"`` (and a phase ``"amplitude_walker_sd"``); with
        ``training_scores`` also ``"training_range": [lowest, highest]`` and
        ``"beyond_training": [bool per alpha]``.
    """
    walkers = [synthesize(space, {axis.name: a}, axes=[axis], direction=direction)
               for a in alphas]
    values = [gait_features(w) for w in walkers]
    amplitudes = [phase_amplitudes(w) for w in walkers]
    low, high = alphas.index(min(alphas)), alphas.index(max(alphas))
    centre = alphas.index(0) if 0 in alphas else None
    features = []
    for key, label, unit in FEATURES:
        row = [v[key] for v in values]
        entry = {"name": key, "label": label, "unit": unit, "values": row,
                 "definition": DEFINITIONS[key]}
        extra = {}
        if key in PHASE_AMPLITUDES:
            amplitude_key, words = PHASE_AMPLITUDES[key]
            amplitude = [a[amplitude_key] for a in amplitudes]
            entry["amplitudes"] = amplitude
            extra = {"amplitudes": (amplitude[low], amplitude[high]), "amplitude_words": words}
            if spread is not None:
                entry["amplitude_walker_sd"] = extra["amplitude_sd"] = float(spread[amplitude_key])
        if spread is not None:
            entry["walker_sd"] = float(spread[key])
        entry["sentence"] = feature_sentence(
            label, unit, row[low], row[high], mid=row[centre] if centre is not None else None,
            phase=key in PHASE_FEATURES, sd=entry.get("walker_sd"), **extra)
        features.append(entry)
    out = {"alphas": list(alphas), "features": features,
           "definitions": "Computed over one gait cycle of each synthesised walker; see "
                          "analysis.describe for the definitions."}
    if training_scores is not None:
        coefficients = axis.coefficients if direction == "filter" else axis.pattern.coefficients
        _, sd = axis.along(direction)
        positions = training_scores @ coefficients / np.linalg.norm(coefficients) / sd
        low, high = float(positions.min()), float(positions.max())
        out["training_range"] = [low, high]
        out["beyond_training"] = [bool(a < low or a > high) for a in alphas]
    return out
