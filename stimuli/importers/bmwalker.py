"""The BioMotion Lab's published walker model (BMWalker.js) as an eigenwalkers axes file.

BMWalker.js (Nakayama & Troje 2022) ships Troje's lab's mean walker and four attribute axes (body
structure, i.e. sex; weight; nervousness; happiness), computed from the lab's own walker database with
the method of Troje (2002). The arrays are licensed CC BY-NC-SA 4.0: none of them is part of this
project. A user who has a copy (the library's ``bmwalker.js``, or a JSON object of its five arrays)
converts it with ``python -m stimuli import bmwalker FILE --out DIR``.

**Layout** of each of the five arrays (230 numbers): five blocks of 46, block 0 the mean posture,
then the coefficients of sin ωt, cos ωt, sin 2ωt, cos 2ωt. Within a block 15 forward
(antero-posterior) coordinates, 15 lateral, 15 vertical, then one extra: in block 0 the gait period
in frames at 120 Hz, in block 2 the translation speed in mm per frame (unused here: our walkers walk
in place); the others are unused. The library draws ``posture(t) = block0 + block1 sin ωt + …`` with
ω = 2π · 120 / period, and an attribute value a adds a × axis to the mean walker (its sliders are
clamped to ±6).

**Conversion** to this project's walker vector (:mod:`stimuli.vector`):

1. *Markers*: Head, Clavicles, L-Shoulder, L-Elbow, L-Hand, R-Shoulder, R-Elbow, R-Hand, Belly,
   L-Hip, L-Knee, L-Ankle, R-Hip, R-Knee, R-Ankle become ``head, clavicle, l_shoulder, l_elbow,
   l_wrist, r_shoulder, r_elbow, r_wrist, pelvis, l_hip, …`` (:data:`MARKER_JOINTS`).
2. *Coordinates*: the lab's lateral coordinate is positive on the walker's left (its left shoulder
   has lateral +184 mm in the mean walker), so x = −lateral, y = forward, z = vertical (mm).
3. *Phase*: our t = 0 is the moment the right ankle is furthest in front of the left (the
   fundamental of ``r_ankle_y − l_ankle_y`` is a positive cosine, :func:`stimuli.linear.align_phase`).
   The phase φ that aligns the lab's mean walker is found and the same shift is applied to the mean
   and to every axis: (p1, p2) → (p1 cos φ − p2 sin φ, p1 sin φ + p2 cos φ), and 2φ for p3, p4.
   (For the published mean walker φ = π: the lab's t = 0 has the left ankle in front.)
4. *Centring*: like every linearised walker, the mean pelvis is put at x = y = 0; an axis's
   displacement of the mean pelvis in x and y (a global shift of the whole figure) is removed too.
5. *Gait frequency*: the vector holds 100 · ω with ω = 2π · 120 / P rad/s. An axis changes the
   period by dP frames per unit; ω is not linear in P, so the axis gets the derivative at the mean,
   d(100 ω) = −100 · 2π · 120 / P² · dP. At the library's extreme of ±6 units this linearisation is
   off by under 1% of ω for the published axes (:attr:`BMWalkerModel.omega_error`).

**The axes file.** The lab publishes no walkers and no eigenwalker space, only the mean and four
directions. The file therefore holds the smallest honest space: its components are the orthonormal
principal directions of the four axis vectors (SVD of the 226 × 4 matrix), so that every axis lies
exactly in it; ``explained_variance`` is what the variance along them would be if the four attribute
values were independent with SD 1 (an assumption, said so in the file); ``walker_ids`` is empty. Each
axis has ``sd`` = the length of the lab's axis vector and ``direction`` = the axis over its length,
so ``stimuli.axes.synthesize(axes, {"sex": a})`` is the lab's walker at attribute value a.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files import read_text, write_text
from ..linear import phase_shift
from ..skeleton import JOINT_INDEX, N_JOINTS
from ..vector import N_POSITION_VALUES, OMEGA_INDEX, OMEGA_SCALE, VECTOR_LENGTH
from .errors import MocapImportError

logger = logging.getLogger(__name__)

N_VALUES = 230
N_BLOCKS = 5
BLOCK = 46
RATE_HZ = 120.0
"""The lab's frame rate: the period in block 0 is in frames at this rate."""
ALPHA_UNIT = "BMWalker.js units"
"""What α counts on the lab's axes (their ``alpha_unit`` and ``unit``): its attribute values."""

ARRAYS = ("mean_walker", "body_structure_axis", "weight_axis", "nervous_axis", "happy_axis")
"""The five arrays, by the names of a JSON file."""
JS_ARRAYS = {"mean_walker": "meanwalker[0]", "body_structure_axis": "bodyStructureaxis",
             "weight_axis": "weightaxis", "nervous_axis": "nervousaxis", "happy_axis": "happyaxis"}
"""Their names in BMWalker.js (``this.<name> = new Array(…)``; index 0 of meanwalker is the human)."""
AXIS_NAMES = {"body_structure_axis": "sex", "weight_axis": "weight", "nervous_axis": "nervous",
              "happy_axis": "happy"}
"""The axes' names in the axes file."""
AXIS_TARGETS = {
    "sex": "BMWalker.js body structure: + = male-like (broader shoulders, narrower hips), "
           "- = female-like",
    "weight": "BMWalker.js weight: + = heavy, - = light",
    "nervous": "BMWalker.js nervousness: + = nervous, - = relaxed",
    "happy": "BMWalker.js happiness: + = happy, - = sad",
}
MARKERS = ("Head", "Clavicles", "L-Shoulder", "L-Elbow", "L-Hand", "R-Shoulder", "R-Elbow",
           "R-Hand", "Belly", "L-Hip", "L-Knee", "L-Ankle", "R-Hip", "R-Knee", "R-Ankle")
MARKER_JOINTS = ("head", "clavicle", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow",
                 "r_wrist", "pelvis", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")
"""Our joint for each of the lab's markers, in the lab's order."""
LICENCE = "CC BY-NC-SA 4.0 (Attribution-NonCommercial-ShareAlike 4.0 International)"
CREDIT = ("BMWalker.js, Tetsunori Nakayama and Nikolaus F. Troje (2022); the mean walker and axes "
          "were computed by Troje's BioMotion Lab (York University, www.biomotionlab.ca) from "
          "its walker database with the method of Troje (2002), J. Vision 2(5):2.")
PERIOD_RANGE = (40.0, 400.0)
"""Plausible gait periods of the mean walker in frames at 120 Hz (0.3 … 3 Hz)."""


@dataclass
class BMWalkerModel:
    """The lab's model converted to this project's conventions.

    Attributes
    ----------
    mean : ndarray, shape (226,)
        The mean walker as a walker vector.
    axes : dict of str to ndarray, shape (226,)
        Change of the walker vector per unit of each attribute (``sex``, ``weight``, ``nervous``,
        ``happy``).
    period_frames : float
        The mean walker's gait period in frames at 120 Hz.
    speed_m_s : float
        The mean walker's translation speed (block 2's extra), m/s; not part of the vector.
    phase_rad : float
        The phase shift applied to align the lab's cycle with ours (module docstring, step 3).
    omega_error : float
        Largest relative error of ω from linearising the period at ±6 units of any axis.
    """

    mean: np.ndarray
    axes: dict[str, np.ndarray]
    period_frames: float
    speed_m_s: float
    phase_rad: float
    omega_error: float = 0.0
    source: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
def _numbers(values: list, name: str, path: Path) -> np.ndarray:
    if len(values) != N_VALUES:
        raise MocapImportError(f"{path}: {name!r} has {len(values)} numbers; BMWalker.js's arrays "
                               f"have {N_VALUES} (5 blocks of 46).")
    out = np.empty(N_VALUES)
    for i, value in enumerate(values):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise MocapImportError(f"{path}: {name!r}[{i}] is {value!r}, not a finite number.")
        out[i] = value
    return out


def _from_json(document, path: Path) -> dict[str, list]:
    if not isinstance(document, dict):
        raise MocapImportError(f"{path}: a JSON file must hold an object with the five arrays "
                               f"{', '.join(ARRAYS)}; it holds a {type(document).__name__}.")
    out = {}
    for name in ARRAYS:
        value = document.get(name, document.get(JS_ARRAYS[name].split("[")[0]))
        if name == "mean_walker" and isinstance(value, list) and value and isinstance(value[0], list):
            value = value[0]  # BMWalker.js's meanwalker holds one array per species; 0 is human
        if value is None:
            raise MocapImportError(f"{path}: no {name!r} array; the file must hold "
                                   f"{', '.join(map(repr, ARRAYS))}.")
        if not isinstance(value, list):
            raise MocapImportError(f"{path}: {name!r} must be a list of {N_VALUES} numbers, got a "
                                   f"{type(value).__name__}.")
        out[name] = value
    return out


_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _from_javascript(text: str, path: Path) -> dict[str, list]:
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    out = {}
    for name, js_name in JS_ARRAYS.items():
        match = re.search(r"this\." + re.escape(js_name) + r"\s*=\s*new\s+Array\s*\(([^)]*)\)", text)
        if match is None:
            raise MocapImportError(f"{path}: BMWalker.js's 'this.{js_name} = new Array(…)' is not "
                                   "in the file; give the library's bmwalker.js or a JSON object "
                                   f"of the arrays {', '.join(ARRAYS)}.")
        cells = [c.strip() for c in match.group(1).split(",")]
        if cells and cells[-1] == "":
            cells.pop()
        values = []
        for i, cell in enumerate(cells):
            if not _NUMBER.match(cell):
                raise MocapImportError(f"{path}: {js_name}[{i}] is {cell!r}, not a number.")
            values.append(float(cell))
        out[name] = values
    return out


def read_bmwalker(path: Path | str) -> dict[str, np.ndarray]:
    """Read the five 230-number arrays from BMWalker.js's source or from a JSON file.

    Parameters
    ----------
    path : path-like
        ``bmwalker.js`` (the arrays ``this.meanwalker[0]``, ``this.bodyStructureaxis``,
        ``this.weightaxis``, ``this.nervousaxis``, ``this.happyaxis``), or a JSON object with the
        arrays ``mean_walker, body_structure_axis, weight_axis, nervous_axis, happy_axis`` (or the
        library's names).

    Returns
    -------
    dict of str to ndarray, shape (230,)
        Keyed by the JSON names (:data:`ARRAYS`).

    Raises
    ------
    MocapImportError
        If the file cannot be read, an array is missing, has the wrong length or holds a value that
        is not a finite number; the message names the file and the array.
    """
    path = Path(path)
    try:
        text = read_text(path)
    except (OSError, UnicodeDecodeError) as err:
        raise MocapImportError(f"{path}: cannot be read as a text file ({err}).") from err
    stripped = text.lstrip()
    if stripped.startswith(("{", "[")):
        try:
            raw = _from_json(json.loads(text), path)
        except json.JSONDecodeError as err:
            raise MocapImportError(f"{path}: not valid JSON ({err}).") from err
    else:
        raw = _from_javascript(text, path)
    return {name: _numbers(values, name, path) for name, values in raw.items()}


# ----------------------------------------------------------------------------------------------
def _positions(array: np.ndarray) -> np.ndarray:
    """(5, 15, 3) coefficients in our joint order and axes from one 230-number array."""
    blocks = array.reshape(N_BLOCKS, BLOCK)[:, :45].reshape(N_BLOCKS, 3, N_JOINTS)
    forward, lateral, vertical = blocks[:, 0], blocks[:, 1], blocks[:, 2]
    out = np.zeros((N_BLOCKS, N_JOINTS, 3))
    for marker, joint in enumerate(MARKER_JOINTS):
        j = JOINT_INDEX[joint]
        out[:, j, 0] = -lateral[:, marker]
        out[:, j, 1] = forward[:, marker]
        out[:, j, 2] = vertical[:, marker]
    return out


def _centre(coefficients: np.ndarray) -> np.ndarray:
    out = coefficients.copy()
    out[0, :, :2] -= coefficients[0, JOINT_INDEX["pelvis"], :2]
    return out


def convert_bmwalker(arrays: dict[str, np.ndarray], where: str = "BMWalker data") -> BMWalkerModel:
    """Convert the lab's five arrays to walker vectors (module docstring, steps 1–5).

    Parameters
    ----------
    arrays : dict of str to ndarray, shape (230,)
        As :func:`read_bmwalker` returns them.
    where : str
        Named in error messages (the file).

    Returns
    -------
    BMWalkerModel

    Raises
    ------
    MocapImportError
        If the mean walker's period is outside 40–400 frames or its ankles do not move fore and
        aft (no phase reference).
    """
    mean_raw = arrays["mean_walker"]
    period = float(mean_raw[45])
    low, high = PERIOD_RANGE
    if not low <= period <= high:
        raise MocapImportError(f"{where}: the mean walker's gait period (block 0's extra, frames at "
                               f"120 Hz) is {period:g}; expected {low:g}–{high:g} frames.")
    mean_c = _positions(mean_raw)
    right, left = JOINT_INDEX["r_ankle"], JOINT_INDEX["l_ankle"]
    diff = mean_c[:, right, 1] - mean_c[:, left, 1]
    amplitude = math.hypot(diff[1], diff[2])
    if amplitude < 10.0:
        raise MocapImportError(f"{where}: the mean walker's ankles swing only {amplitude:.3g} mm "
                               "fore and aft (at least 10 mm needed to align its phase with ours).")
    phi = math.atan2(diff[1], diff[2]) % (2 * math.pi)
    omega = 2 * math.pi * RATE_HZ / period
    d_omega_d_period = -2 * math.pi * RATE_HZ / period**2

    def vector(coefficients: np.ndarray, omega_scaled: float) -> np.ndarray:
        out = np.empty(VECTOR_LENGTH)
        out[:N_POSITION_VALUES] = _centre(phase_shift(coefficients, phi)).ravel()
        out[OMEGA_INDEX] = omega_scaled
        return out

    mean = vector(mean_c, OMEGA_SCALE * omega)
    axes, errors = {}, []
    for name, axis_name in AXIS_NAMES.items():
        d_period = float(arrays[name][45])
        axes[axis_name] = vector(_positions(arrays[name]), OMEGA_SCALE * d_omega_d_period * d_period)
        for a in (-6.0, 6.0):
            if period + a * d_period > 0:
                exact = 2 * math.pi * RATE_HZ / (period + a * d_period)
                errors.append(abs(omega + a * d_omega_d_period * d_period - exact) / exact)
    speed = float(mean_raw[2 * BLOCK + 45]) * RATE_HZ / 1000.0
    return BMWalkerModel(mean=mean, axes=axes, period_frames=period, speed_m_s=speed,
                         phase_rad=phi, omega_error=max(errors, default=0.0),
                         source={"credit": CREDIT, "licence": LICENCE})


# ----------------------------------------------------------------------------------------------
def bmwalker_axes(model: BMWalkerModel):
    """The eigenwalker space and the four axes of the lab's model (module docstring, last part).

    Returns
    -------
    space : EigenwalkerSpace
        Mean = the lab's mean walker; components = principal directions of the four axis vectors.
    axes : list of Axis
        ``sex``, ``weight``, ``nervous``, ``happy``; ``synthesize(…, {name: a})`` is the lab's walker
        at attribute value a.
    """
    from ..axes import Axis
    from ..space import EigenwalkerSpace

    names = list(model.axes)
    matrix = np.column_stack([model.axes[n] for n in names])  # (226, 4)
    u, s, _ = np.linalg.svd(matrix, full_matrices=False)
    keep = s > 1e-9 * s.max()
    if not keep.all():
        raise MocapImportError("The four BMWalker axes are linearly dependent; they cannot span an "
                               "eigenwalker space.")
    flip = np.sign(u[np.argmax(np.abs(u), axis=0), np.arange(u.shape[1])])
    components = (u * flip).T
    space = EigenwalkerSpace.from_arrays(model.mean, components, s**2)
    axes = []
    for name in names:
        vector = model.axes[name]
        length = float(np.linalg.norm(vector))
        coefficients = components @ vector
        axes.append(Axis(
            name=name, kind="attribute", target=AXIS_TARGETS[name], unit=ALPHA_UNIT,
            coefficients=coefficients, intercept=0.0,
            direction=components.T @ coefficients / float(np.linalg.norm(coefficients)),
            sd=length, alpha_unit=ALPHA_UNIT,
            description={"source": CREDIT, "licence": LICENCE,
                         "sd": "the length of the lab's axis vector: alpha is the attribute value "
                               "of BMWalker.js (its sliders go from -6 to +6)"}))
    return space, axes


def write_bmwalker(model: BMWalkerModel, out: Path | str, *, alphas: tuple[float, ...] = ()
                   ) -> list[Path]:
    """Write ``axes.json`` and ``viewer.html`` (and, with ``alphas``, a walker set) into ``out``.

    Parameters
    ----------
    model : BMWalkerModel
    out : path-like
        A new or empty folder.
    alphas : tuple of float
        If given, ``out/walkers/`` gets a walker set: the mean walker (``bml_mean``) and, for each
        axis and each α, the walker α units along it (``bml_sex_m2``, ``bml_sex_p2`` for ±2), 10
        gait cycles at 120 Hz each, for the experiment (``source`` names the axis and α).

    Returns
    -------
    list of Path
        The files and folders written.
    """
    import pandas as pd

    from ..axes import axes_document
    from ..synthesis import posture
    from ..vector import split_vector
    from ..viewer import render_page, viewer_model
    from ..walkerset import Walker, WalkerSet, write_walker_set

    out = Path(out)
    space, axes = bmwalker_axes(model)
    document = axes_document(space, axes)
    document["source"] = {"data": "BMWalker.js (BioMotion Lab mean walker and axes)",
                          "credit": CREDIT, "licence": LICENCE,
                          "explained_variance": "variance along each component if the four "
                                                "attribute values were independent with SD 1 (an "
                                                "assumption; the lab publishes no walker scores)",
                          "period_frames": model.period_frames, "speed_m_s": model.speed_m_s,
                          "phase_shift_deg": math.degrees(model.phase_rad)}
    out.mkdir(parents=True, exist_ok=True)
    written = []
    written.append(write_text(out / "axes.json",
                              json.dumps(document, indent=1, allow_nan=False) + "\n"))
    sliders = [{"name": a.name, "label": a.name, "hint": a.target, "direction": a.direction,
                "sd": a.sd, "alpha_unit": a.alpha_unit} for a in axes]
    page = viewer_model(model.mean, sliders, title="BioMotion Lab walker (BMWalker.js)",
                        source=f"BMWalker.js mean walker and axes, {LICENCE}")
    written.append(write_text(out / "viewer.html", render_page(page)))
    if alphas:
        vectors = {"bml_mean": (model.mean, "BMWalker.js mean walker")}
        for axis in axes:
            for alpha in alphas:
                if alpha == 0:
                    continue
                tag = f"{'m' if alpha < 0 else 'p'}{abs(alpha):g}"
                vectors[f"bml_{axis.name}_{tag}"] = (
                    model.mean + alpha * axis.sd * axis.direction,
                    f"BMWalker.js {axis.name} {alpha:+g}")
        walkers, rows = [], []
        for walker_id, (vector, source) in vectors.items():
            frequency = float(split_vector(vector)[1])
            time_s = np.arange(int(round(10 * RATE_HZ / frequency))) / RATE_HZ
            walkers.append(Walker(walker_id, time_s, posture(vector, time_s)))
            rows.append({"walker_id": walker_id, "sex": "", "age_years": "", "weight_kg": "",
                         "height_cm": "", "source": source})
        folder = write_walker_set(WalkerSet(pd.DataFrame(rows), walkers), out / "walkers",
                                  compress=True)
        written.append(folder)
    return written
