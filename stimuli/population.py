"""The bundled default population: 80 synthetic walkers built from real CMU gait kinematics.

``python -m stimuli make-default --out SET_DIR [--seed S]`` and :func:`make_population` write 40
female and 40 male walkers, 10 gait cycles each at 120 Hz, with ``walker_id, sex, age_years,
weight_kg, height_cm, source`` and, in ``latent_traits.csv``, two latent traits per walker
(``happy``, ``nervous``; standardised) that shape the gait. The same seed gives the same bytes.
``data/walkers/default/README.md`` describes the set for its users; in short, each walker is made so:

1. **Attributes.** Sex alternates; height ~ N(166, 6.5) cm for women, N(179, 7) cm for men; body
   mass index log-normal around 22 (women) and 23.5 (men); weight = BMI × height²; age 19 + a
   gamma(2, 6) variate (mean 31, at most 65), independent of sex. The traits are drawn N(0, 1)
   independently of everything, then made exactly uncorrelated with sex, weight and age in the
   sample (least-squares residuals) and standardised (mean 0, SD 1 with ddof = 1).
2. **Body** (:class:`stimuli.gaitmodel.Body`). Segment lengths are fractions of height after
   Drillis & Contini (1966) as tabulated by Winter (2009, fig. 4.1): thigh 0.245 H, shank 0.246 H,
   upper arm 0.186 H, forearm 0.146 H, ankle height 0.039 H, hip joints at 0.530 H, shoulders at
   0.818 H, head centre at 0.936 H; the joint-centre widths are 0.21 H (shoulders) and 0.108 H
   (hips), the lab's mean walker's. Each dimension varies between walkers (:data:`BODY_SPREAD`)
   and is changed by the effects (step 4).
3. **Kinematics.** The angle time courses (:mod:`stimuli.gaitmodel`) of two CMU walks of different
   subjects (``stimuli/cmu_gait.json``, made by ``scripts/extract_cmu_gait.py``; their sway and
   bounce calibrated first, :data:`CALIBRATION`) are blended with a random weight (blending Fourier
   coefficients blends gaits; Unuma et al. 1995); each walker then deviates by 0.9 of the spread
   between the CMU walks in the series' means and 0.3 of it in their harmonics (so that their
   timing stays as coherent across walkers as the CMU walks'), every series' oscillation is scaled
   by a random 5% and its mean shifted by 1°. The CMU joints are not Troje's (their clavicle point
   is on the spine), so the mean forward lean of the trunk and of the head are the lab's mean
   walker's (:data:`LEAN_DEG`).
4. **Attribute and trait effects** (:data:`EFFECTS`): per unit of sex (+1 men, −1 women), weight
   (one SD of BMI), age and the two traits, changes of segment angles (means, amplitudes of the
   first and second harmonic), of body dimensions and of the gait frequency, measured on the
   BioMotion Lab's published axes (see :data:`EFFECTS`). Changes add up over the terms.
   The walkers' own random parts (steps 2, 3 and the frequency's) are then made exactly
   uncorrelated with the terms in the sample (:func:`_decorrelate`), as the traits are with the
   attributes, so that the set's attribute patterns are what was planted.
5. **Gait frequency**: 0.93 Hz × (leg / 0.87 m)^−½ (dynamic similarity) × the effects × a random 4%.
6. **Human ranges**: a walker whose features (:mod:`stimuli.gaitranges`) fall outside the human
   ranges is drawn again (steps 2–3 with new random numbers); ``population.json`` counts the
   redraws.
7. **Recording**: forward kinematics to the 15 joints; each gait cycle lasts 1/f × (1 + N(0, 1.2%))
   (stride-time variability; Hausdorff et al. 1996); the angle coefficients drift from cycle to
   cycle by a quarter of the CMU walks' own cycle-to-cycle variation; the walker drifts slowly on
   the treadmill (about 20 mm); every virtual marker of a walker is offset by N(0, 3 mm) (marker
   placement); 1 mm marker noise; a random start phase. Each walker draws from its own random
   stream (seed, walker number), so changing one effect does not reshuffle the others.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import shutil
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline

from .checks import check_number
from .datadir import data_dir
from .files import write_text
from .gaitmodel import SERIES, SERIES_INDEX, Body, body_positions, harmonic_basis
from .gaitranges import out_of_range, walker_features
from .skeleton import JOINT_INDEX
from .walkerset import Walker, WalkerSet, read_walker_set, write_walker_set

logger = logging.getLogger(__name__)

DEFAULT_SEED = 2002
GENERATOR_VERSION = 3
"""Changes whenever the population for a seed changes; recorded in ``population.json``."""
N_CYCLES = 10
RATE_HZ = 120.0
MARKER_NOISE_MM = 1.0
STRIDE_TIME_CV = 0.012
CYCLE_VARIATION = 0.25  # cycle-to-cycle drift of the angle coefficients, relative to the CMU walks'
INDIVIDUAL_SPREAD = (0.9, 0.3)  # each walker's own deviation of the series' means and harmonics,
# relative to the spread between CMU walks (harmonics less: their phases stay as coherent as CMU's)
PLACEMENT_MM = 3.0  # each walker's own offset of every virtual marker (marker placement)
MAX_REDRAWS = 50
MIN_WALKERS, MAX_WALKERS = 24, 10_000
"""The sizes ``make-default --walkers`` makes (10,000 walkers' files take about 4 GB). Below
4 × (5 terms + 1) = 24 walkers their own deviations are not made uncorrelated with the attribute
and trait terms (:func:`_decorrelate`), and the latent traits, residuals of two draws after the
attributes, degenerate (at 5 walkers happy and nervous are one trait). :func:`make_population`
itself makes sets from 2 walkers, for tests."""
RANGE_MARGIN = 0.06  # a walker is checked before its recording noise: keep it this far inside
DEFAULT_SET_DIR = data_dir() / "walkers" / "default"
"""A checkout's ``data/walkers/default``, else the user data folder (:mod:`stimuli.datadir`)."""
GENERATED_FILES = ("latent_traits.csv", "population.json")

SEGMENT_FRACTIONS = {"thigh": 0.245, "shank": 0.246, "uarm": 0.186, "farm": 0.146}
"""Segment lengths as fractions of body height (Drillis & Contini 1966; Winter 2009, fig. 4.1)."""
HEIGHT_FRACTIONS = {"ankle": 0.039, "hip": 0.530, "shoulder": 0.818, "head": 0.936,
                    "pelvis_above_hip": 0.035, "shoulder_below_clavicle": 0.012}
WIDTH_FRACTIONS = {"shoulder": 0.21, "hip": 0.108}
"""Distance between the shoulder joints and between the hip joints as fractions of height, before
the effects: the lab's mean walker has 368 and 190 mm at about 1.75 m (0.21 H, 0.108 H)."""
LEAN_DEG = {"trunk_flex": (-3.5, 2.0), "head_flex": (-1.5, 3.0)}
"""Mean and SD of the forward lean of the trunk (pelvis → clavicle) and of the head (clavicle →
head), degrees: the lab's mean walker (the CMU skeletons' clavicle and head points differ)."""

CALIBRATION: dict[str, float] = {"amp1:pelvis_x": 0.6, "amp1:trunk_lat": 0.45, "amp1:head_lat": 0.4,
                                 "amp1:pelvis_z": 0.6, "amp2:pelvis_z": 1.5}
"""Factors on the CMU walks' lateral sway, vertical asymmetry and bounce before blending (kinds as
in :data:`EFFECTS`). The CMU walks are short overground trials: their median pelvis sway (27 mm),
head sway (49 mm), trunk and head sideways tilt (1.9°, 3.2°) are 2–3 times the lab's treadmill mean
walker's (12 mm, 17.5 mm, 0.84°, 1.3°), and their bounce (16 mm) is below it (21 mm) and below the
vertical pelvic excursion of about 45 mm peak to peak in Saunders, Inman & Eberhart (1953). The
factors bring the population's medians between the two."""

BOUNCE_PHASE_PULL = 0.2
"""Fraction by which each CMU walk's timing of the bounce (the pelvis's vertical second harmonic)
is pulled toward the walks' mean timing before blending: over a third of their scatter is the
short overground trials' (their phase coherence is 0.73, and the mean walker would bounce less
than most walkers)."""

# Effects on the gait, per unit of each term: "sex" is +1 for men and -1 for women, "weight" is
# (BMI - 22.75) / 2.8 (about one SD of BMI; at most ±3, the lab's own caricatures), "age" is
# (age - 30) / 10 for ages above 30 (0 below),
# "happy" and "nervous" are the standardised traits. Kinds: "mean:<series>" adds degrees to the
# series' mean; "amp1:<series>" / "amp2:<series>" multiply its fundamental / second harmonic by
# (1 + value); "body:<dimension>" multiplies a body dimension by (1 + value); "shoulder_raise_mm"
# raises the shoulders; "frequency" multiplies the gait frequency by (1 + value). A left/right
# series name (uarm_flex) changes both sides.
EFFECTS: dict[str, dict[str, float]] = {
    "sex": {"body:shoulder_width": 0.013, "body:hip_width": -0.053, "body:thigh": -0.011,
            "body:uarm": -0.009, "body:trunk": 0.008, "body:neck_head": 0.005,
            "shoulder_raise_mm": 1.9,
            "mean:trunk_flex": 1.0, "mean:head_flex": 1.5, "mean:thigh_abd": 1.5,
            "mean:thigh_flex": -0.6, "mean:uarm_abd": 0.7, "mean:farm_abd": -1.0,
            "mean:farm_flex": -0.65,
            "amp1:trunk_lat": 0.54, "amp1:head_lat": 0.41, "amp1:shoulder_roll": 0.35,
            "amp1:pelvis_roll": -0.21, "amp1:uarm_flex": -0.14, "amp1:farm_flex": -0.07,
            "amp2:pelvis_y": -0.11, "frequency": 0.007},
    "weight": {"body:shoulder_width": 0.026, "body:hip_width": -0.011, "body:thigh": -0.005,
               "body:shank": 0.004, "body:uarm": -0.007, "body:farm": 0.005, "body:trunk": -0.008,
               "shoulder_raise_mm": -0.65,
               "mean:trunk_flex": 1.0, "mean:head_flex": 1.1, "mean:thigh_abd": 1.1,
               "mean:shank_flex": 0.9, "mean:uarm_abd": 1.1, "mean:farm_abd": -0.7,
               "mean:farm_flex": -1.2,
               "amp1:trunk_lat": 0.55, "amp1:head_lat": 0.43, "amp1:pelvis_x": 0.13,
               "amp1:shoulder_roll": 0.34, "amp1:pelvis_roll": -0.23, "amp1:pelvis_yaw": -0.22,
               "amp1:uarm_flex": -0.19, "amp1:farm_flex": -0.16, "amp2:pelvis_y": -0.09,
               "frequency": -0.013},
    "age": {"frequency": -0.015, "amp1:thigh_flex": -0.03, "amp1:shank_flex": -0.03,
            "amp1:uarm_flex": -0.05},
    "happy": {"body:thigh": -0.008, "body:trunk": 0.009, "body:neck_head": 0.009,
              "shoulder_raise_mm": 3.5,
              "mean:head_flex": -1.4, "mean:trunk_flex": -0.8, "mean:uarm_flex": 1.2,
              "mean:farm_flex": 1.25, "mean:farm_abd": -0.9, "mean:thigh_flex": -0.7,
              "amp1:uarm_flex": 0.20, "amp1:farm_flex": 0.18, "amp1:thigh_flex": 0.044,
              "amp1:pelvis_yaw": 0.21, "amp1:pelvis_x": 0.06, "amp1:uarm_abd": 0.19,
              "amp1:pelvis_roll": 0.08, "amp1:trunk_lat": -0.12, "amp2:pelvis_z": 0.12,
              "amp2:pelvis_y": 0.055, "frequency": 0.012},
    "nervous": {"body:shoulder_width": -0.019, "body:hip_width": -0.062, "body:trunk": 0.0075,
                "body:thigh": -0.003, "shoulder_raise_mm": 1.8,
                "mean:trunk_flex": -1.0, "mean:thigh_flex": -1.0, "mean:thigh_abd": 0.6,
                "mean:uarm_abd": -1.1, "mean:farm_flex": 0.8,
                "amp1:pelvis_x": -0.14, "amp1:thigh_flex": 0.04, "amp1:farm_flex": 0.06,
                "amp1:uarm_flex": 0.04, "amp1:pelvis_yaw": 0.11, "amp1:pelvis_roll": 0.09,
                "amp2:pelvis_z": 0.08, "frequency": 0.016},
}
"""What sex, weight, age and the two latent traits do to the gait (module docstring, step 4).

Sources: sex, weight, happy and nervous are measured on the BioMotion Lab's published axes
(BMWalker.js, Nakayama & Troje 2022; Troje 2002): one unit of each of the lab's axes, converted to
this project's conventions (:mod:`stimuli.importers.bmwalker`), changes the lab's mean walker's
segment angles, body dimensions and gait frequency by these amounts, read through the inverse of
:mod:`stimuli.gaitmodel` and rounded (``scripts/measure_bmwalker.py`` prints them). Amplitude
changes are relative to the lab's mean walker's (e.g. its trunk sways sideways by 0.84°; one unit
of the sex axis adds 0.45°, so ``amp1:trunk_lat`` is 0.54). The units are assumptions: men at +1
and women at −1 of the sex axis, one SD of BMI, one SD of each trait. Age: Murray, Kory & Clarkson
(1969), Winter et al. (1990) (slower, shorter steps; small)."""

@dataclass
class Population:
    """A generated population: the walker set and the generator's truth."""

    walker_set: WalkerSet
    latent_traits: pd.DataFrame
    metadata: dict


def load_cmu_gait() -> dict:
    """The CMU angle series (``stimuli/cmu_gait.json``), with ``coefficients`` as arrays."""
    text = resources.files(__package__).joinpath("cmu_gait.json").read_text(encoding="utf-8")
    document = json.loads(text)
    if document.get("series") != list(SERIES):
        raise ValueError("stimuli/cmu_gait.json does not match stimuli.gaitmodel.SERIES; run "
                         "scripts/extract_cmu_gait.py again.")
    for trial in document["trials"]:
        trial["coefficients"] = np.array(trial["coefficients"])
        trial["residual_sd"] = np.array(trial["residual_sd"])
    document["between_sd"] = np.std([t["coefficients"] for t in document["trials"]], axis=0)
    return document


def _attributes(rng: np.random.Generator, n_female: int, n_male: int) -> pd.DataFrame:
    sexes = ["female", "male"] * max(n_female, n_male)
    sexes = [s for s in sexes if s == "female"][:n_female] + [s for s in sexes if s == "male"][:n_male]
    order = np.argsort(np.r_[np.arange(n_female) * 2, np.arange(n_male) * 2 + 1], kind="stable")
    sexes = [sexes[i] for i in order]
    rows = []
    for i, sex in enumerate(sexes):
        male = sex == "male"
        height = float(np.clip(rng.normal(179.0 if male else 166.0, 7.0 if male else 6.5),
                               150 if not male else 160, 185 if not male else 198))
        bmi = float(np.clip(np.exp(rng.normal(math.log(23.5 if male else 22.0), 0.12)), 17.5, 36))
        age = float(min(65, 19 + math.floor(rng.gamma(2.0, 6.0))))
        rows.append({"walker_id": f"d{i + 1:03d}", "sex": sex, "age_years": age,
                     "weight_kg": round(bmi * (height / 100) ** 2, 1),
                     "height_cm": round(height, 1), "source": ""})
    return pd.DataFrame(rows)


def _traits(rng: np.random.Generator, table: pd.DataFrame) -> pd.DataFrame:
    raw = rng.normal(size=(len(table), 2))
    covariates = np.column_stack([np.ones(len(table)), (table["sex"] == "male").to_numpy(float),
                                  table["weight_kg"].to_numpy(float),
                                  table["age_years"].to_numpy(float)])
    fitted, *_ = np.linalg.lstsq(covariates, raw, rcond=None)
    residual = raw - covariates @ fitted
    standard = (residual - residual.mean(axis=0)) / residual.std(axis=0, ddof=1)
    return pd.DataFrame({"walker_id": table["walker_id"], "happy": standard[:, 0],
                         "nervous": standard[:, 1]})


BODY_SPREAD = {"thigh": 0.03, "shank": 0.03, "uarm": 0.03, "farm": 0.03, "trunk": 0.03,
               "neck_head": 0.04, "shoulder_width": 0.035, "hip_width": 0.045, "frequency": 0.04}
"""SD of each walker's own log-deviation of a body dimension (and of its gait frequency)."""


def _body(height_cm: float, deviations: dict[str, float], factors: dict[str, float],
          raise_mm: float) -> Body:
    """The walker's body: proportions of height, its own ``deviations`` (log factors,
    :data:`BODY_SPREAD`), then the effects' ``factors`` on each dimension (:func:`_apply_effects`)."""
    h = height_cm * 10.0
    f = HEIGHT_FRACTIONS
    pelvis = (f["hip"] + f["pelvis_above_hip"]) * h
    clavicle = (f["shoulder"] + f["shoulder_below_clavicle"]) * h
    size = {k: fraction * h for k, fraction in SEGMENT_FRACTIONS.items()}
    size["trunk"] = clavicle - pelvis
    size["neck_head"] = f["head"] * h - clavicle
    size["shoulder_width"] = WIDTH_FRACTIONS["shoulder"] * h
    size["hip_width"] = WIDTH_FRACTIONS["hip"] * h
    size = {k: v * math.exp(deviations[k]) * factors.get(k, 1.0) for k, v in size.items()}
    return Body(thigh=size["thigh"], shank=size["shank"], uarm=size["uarm"], farm=size["farm"],
                trunk=size["trunk"], neck_head=size["neck_head"], hip_width=size["hip_width"],
                hip_drop=f["pelvis_above_hip"] * h, shoulder_width=size["shoulder_width"],
                shoulder_drop=f["shoulder_below_clavicle"] * h - raise_mm,
                pelvis_height=pelvis, ankle_height=f["ankle"] * h)


def _apply_effects(coefficients: np.ndarray, terms: dict[str, float],
                   effects: dict[str, dict[str, float]] = EFFECTS
                   ) -> tuple[np.ndarray, float, dict[str, float], float]:
    """Coefficients (N_SERIES, 2K+1) changed by the effects of ``terms``; also the frequency
    factor, the factor on each body dimension and the shoulder raise in mm.

    The terms' changes add up, as along the lab's linear axes: a relative change is applied once,
    as 1 + Σ value × term (at least 0.2), so that two effects on one amplitude do not compound.
    """
    total: dict[str, float] = {}
    for term, value in terms.items():
        for key, size in effects[term].items():
            total[key] = total.get(key, 0.0) + size * value
    out = coefficients.copy()
    factors = {}
    for key, amount in total.items():
        if key in ("frequency", "shoulder_raise_mm"):
            continue
        kind, name = key.split(":")
        if kind == "body":
            factors[name] = max(0.2, 1.0 + amount)
            continue
        rows = [SERIES_INDEX[n] for n in (f"r_{name}", f"l_{name}", name) if n in SERIES_INDEX]
        for row in rows:
            if kind == "mean":
                out[row, 0] += math.radians(amount)
            elif kind == "amp1":
                out[row, 1:3] *= max(0.2, 1.0 + amount)
            elif kind == "amp2":
                out[row, 3:5] *= max(0.2, 1.0 + amount)
    frequency = max(0.2, 1.0 + total.get("frequency", 0.0))
    return out, frequency, factors, total.get("shoulder_raise_mm", 0.0)


def _blend(rng: np.random.Generator, trials: list[dict]) -> tuple[np.ndarray, np.ndarray, str]:
    subjects = sorted({t["subject"] for t in trials})
    first, second = rng.choice(len(subjects), size=2, replace=False)
    picks = []
    for s in (subjects[first], subjects[second]):
        pool = [t for t in trials if t["subject"] == s]
        picks.append(pool[int(rng.integers(len(pool)))])
    weight = float(rng.uniform(0.15, 0.85))
    coefficients = weight * picks[0]["coefficients"] + (1 - weight) * picks[1]["coefficients"]
    spread = weight * picks[0]["residual_sd"] + (1 - weight) * picks[1]["residual_sd"]
    label = (f"CMU {picks[0]['trial']} × {weight:.2f} + {picks[1]['trial']} × {1 - weight:.2f}")
    return coefficients, spread, label


def _individual(rng: np.random.Generator, coefficients: np.ndarray, between_sd: np.ndarray
                ) -> np.ndarray:
    spread = INDIVIDUAL_SPREAD[1] * between_sd
    spread[:, 0] = INDIVIDUAL_SPREAD[0] * between_sd[:, 0]
    spread[:, 5:] *= 0.3  # harmonics 3 and up vary less: they are what the linear model leaves
    out = coefficients + rng.normal(0, 1, coefficients.shape) * spread
    out[:, 1:] *= np.exp(rng.normal(0, 0.05, size=(out.shape[0], 1)))
    out[:, 0] += np.radians(rng.normal(0, 1.0, size=out.shape[0]))
    for name, (mean, sd) in LEAN_DEG.items():
        out[SERIES_INDEX[name], 0] = math.radians(rng.normal(mean, sd))
    return out


def model_features(body: Body, coefficients: np.ndarray, frequency: float) -> dict[str, float]:
    """:func:`stimuli.gaitranges.walker_features` of a walker before recording (no noise, no
    drift): its second-order Fourier fit over one cycle of the model."""
    phase = np.linspace(0, 2 * math.pi, 32, endpoint=False)
    n_harmonics = (coefficients.shape[1] - 1) // 2
    positions = body_positions(body, harmonic_basis(phase, n_harmonics) @ coefficients.T)
    basis = harmonic_basis(phase, 2)
    linear, *_ = np.linalg.lstsq(basis, positions.reshape(len(phase), -1), rcond=None)
    return walker_features(linear.reshape(5, *positions.shape[1:]), frequency)


def _record(rng: np.random.Generator, body: Body, coefficients: np.ndarray, spread: np.ndarray,
            frequency: float, walker_id: str) -> Walker:
    n_frames = int(round(N_CYCLES * RATE_HZ / frequency))
    time_s = np.arange(n_frames) / RATE_HZ
    n_edges = N_CYCLES + 4
    durations = (1.0 + rng.normal(0, STRIDE_TIME_CV, n_edges)) / frequency
    edges = np.concatenate([[0.0], np.cumsum(durations)]) - durations[0]
    start = rng.uniform(0, 2 * math.pi)
    phase = CubicSpline(edges, 2 * math.pi * np.arange(n_edges + 1))(time_s) + start
    n_harmonics = (coefficients.shape[1] - 1) // 2
    drift = rng.normal(0, 1, (n_edges + 1, *coefficients.shape))
    drift *= CYCLE_VARIATION * spread[None, :, None] / math.sqrt(n_harmonics)
    drift[:, :, 0] *= math.sqrt(n_harmonics)
    varying = coefficients + CubicSpline(edges, drift, axis=0)(time_s)
    series = np.einsum("tk,tsk->ts", harmonic_basis(phase, n_harmonics), varying)
    positions = body_positions(body, series)
    lowest = np.minimum(positions[:, JOINT_INDEX["r_ankle"], 2], positions[:, JOINT_INDEX["l_ankle"], 2])
    positions[..., 2] += body.ankle_height - float(np.mean(lowest))
    slow = [rng.uniform(0.03, 0.15) for _ in range(4)]
    offsets = [rng.uniform(0, 2 * math.pi) for _ in range(4)]
    positions[..., 1] += (14 * np.sin(2 * math.pi * slow[0] * time_s + offsets[0])
                          + 10 * np.sin(2 * math.pi * slow[1] * time_s + offsets[1]))[:, None]
    positions[..., 0] += (8 * np.sin(2 * math.pi * slow[2] * time_s + offsets[2])
                          + 5 * np.sin(2 * math.pi * slow[3] * time_s + offsets[3]))[:, None]
    positions += rng.normal(0, PLACEMENT_MM, (1, *positions.shape[1:]))
    positions += rng.normal(0, MARKER_NOISE_MM, positions.shape)
    return Walker(walker_id, time_s, positions)


def _pull_phases(trials: list[dict], row: int, harmonic: int, pull: float) -> None:
    """Rotate each walk's phase of one harmonic of one series toward the walks' circular mean by
    the fraction ``pull`` (amplitudes kept)."""
    s, c = 2 * harmonic - 1, 2 * harmonic
    values = np.array([t["coefficients"][row, [s, c]] for t in trials])
    phases = np.arctan2(values[:, 0], values[:, 1])
    centre = float(np.angle(np.mean(np.exp(1j * phases))))
    for trial, phase, (a, b) in zip(trials, phases, values):
        turned = phase - pull * float(np.angle(np.exp(1j * (phase - centre))))
        amplitude = math.hypot(a, b)
        trial["coefficients"][row, [s, c]] = amplitude * math.sin(turned), amplitude * math.cos(turned)


@dataclass
class _Draw:
    """A walker's own random part: kinematics (before the effects), body and frequency deviations."""

    coefficients: np.ndarray
    spread: np.ndarray
    label: str
    deviations: dict[str, float]


def _draw(rng: np.random.Generator, cmu: dict) -> _Draw:
    coefficients, spread, label = _blend(rng, cmu["trials"])
    coefficients = _individual(rng, coefficients, cmu["between_sd"])
    deviations = {k: float(rng.normal(0, sd)) for k, sd in BODY_SPREAD.items()}
    return _Draw(coefficients, spread, label, deviations)


def _decorrelate(draws: list[_Draw], terms: np.ndarray) -> None:
    """Make the walkers' own deviations exactly uncorrelated, in this sample, with the attribute
    and trait terms (least-squares residuals, the mean kept), as the traits are made uncorrelated
    with the attributes: the population's attribute patterns are then the planted effects, not
    the chance resemblance of 40 idiosyncratic walkers."""
    if len(draws) < 4 * (terms.shape[1] + 1):
        return  # too few walkers: the residuals would take away most of their variation
    design = terms - terms.mean(axis=0)
    keys = list(BODY_SPREAD)
    data = np.column_stack([np.array([d.coefficients.ravel() for d in draws]),
                            np.array([[d.deviations[k] for k in keys] for d in draws])])
    fitted, *_ = np.linalg.lstsq(design, data - data.mean(axis=0), rcond=None)
    data = data - design @ fitted
    size = draws[0].coefficients.size
    for d, row in zip(draws, data):
        d.coefficients = row[:size].reshape(d.coefficients.shape)
        d.deviations = dict(zip(keys, row[size:].tolist()))


def _make_walker(row: pd.Series, terms: dict[str, float], draw: _Draw
                 ) -> tuple[Body, np.ndarray, float, list[str]]:
    """A walker's body, angle coefficients and gait frequency from its draw and the effects, and
    the features outside :data:`stimuli.gaitranges.RANGES` (empty when it is human)."""
    coefficients, frequency_factor, factors, raise_mm = _apply_effects(draw.coefficients, terms)
    body = _body(float(row["height_cm"]), draw.deviations, factors, raise_mm)
    frequency = (0.93 * (body.leg / 870.0) ** -0.5 * frequency_factor
                 * math.exp(draw.deviations["frequency"]))
    features = model_features(body, coefficients, frequency)
    return body, coefficients, frequency, out_of_range(features, RANGE_MARGIN)


def make_population(seed: int = DEFAULT_SEED, *, n_female: int = 40, n_male: int = 40
                    ) -> Population:
    """Generate the default population (module docstring).

    Parameters
    ----------
    seed : int
        Seed of the one random generator; the same seed gives the same population.
    n_female, n_male : int

    Returns
    -------
    Population
    """
    check_number("n_female + n_male", n_female + n_male, low=2, high=MAX_WALKERS, integer=True)
    rng = np.random.default_rng([seed, 0])
    cmu = load_cmu_gait()
    calibration = {"calibration": {k: v - 1.0 for k, v in CALIBRATION.items()}}
    for trial in cmu["trials"]:
        trial["coefficients"] = _apply_effects(trial["coefficients"], {"calibration": 1.0},
                                               calibration)[0]
    _pull_phases(cmu["trials"], SERIES_INDEX["pelvis_z"], 2, BOUNCE_PHASE_PULL)
    table = _attributes(rng, n_female, n_male)
    traits = _traits(rng, table)
    male = table["sex"] == "male"
    bmi = table["weight_kg"] / (table["height_cm"] / 100) ** 2
    terms = pd.DataFrame({"sex": np.where(male, 1.0, -1.0),
                          "weight": np.clip((bmi - 22.75) / 2.8, -3, 3),
                          "age": np.maximum(table["age_years"] - 30.0, 0.0) / 10.0,
                          "happy": traits["happy"], "nervous": traits["nervous"]})
    streams = [np.random.default_rng([seed, i + 1]) for i in range(len(table))]  # one per walker
    draws: list[_Draw | None] = [None] * len(table)
    redraws = 0
    for _ in range(MAX_REDRAWS):
        for i, draw in enumerate(draws):
            for _ in range(MAX_REDRAWS if draw is None else 0):  # a draw that is human as drawn
                draws[i] = _draw(streams[i], cmu)
                if not _make_walker(table.iloc[i], terms.iloc[i].to_dict(), draws[i])[3]:
                    break
                redraws += 1
        _decorrelate(draws, terms.to_numpy())
        walkers = [_make_walker(table.iloc[i], terms.iloc[i].to_dict(), draw)
                   for i, draw in enumerate(draws)]
        bad = [i for i, (_, _, _, problems) in enumerate(walkers) if problems]
        for i in bad:
            logger.debug("%s: %s; drawn again", table["walker_id"].iloc[i],
                         ", ".join(walkers[i][3]))
            draws[i] = None
        redraws += len(bad)
        if not bad:
            break
    else:
        raise RuntimeError(f"{len(bad)} walkers are still outside the human ranges after "
                           f"{MAX_REDRAWS} rounds of redrawing, e.g. {walkers[bad[0]][3]}.")
    recorded = [_record(streams[i], body, coefficients, draws[i].spread, frequency,
                        table["walker_id"].iloc[i])
                for i, (body, coefficients, frequency, _) in enumerate(walkers)]
    sources = [f"synthetic ({draw.label})" for draw in draws]
    table["source"] = sources
    metadata = {"format": "eigenwalkers-default-population", "generator_version": GENERATOR_VERSION,
                "seed": seed, "n_female": n_female, "n_male": n_male, "n_cycles": N_CYCLES,
                "rate_hz": RATE_HZ, "marker_noise_mm": MARKER_NOISE_MM,
                "placement_mm": PLACEMENT_MM, "redraws": redraws, "calibration": CALIBRATION,
                "effects": EFFECTS,
                "kinematics": cmu["source"]}
    return Population(WalkerSet(table, recorded), traits, metadata)


def write_population(population: Population, path: Path | str) -> Path:
    """Write the walker set (compressed trajectories), ``latent_traits.csv`` and
    ``population.json`` into a new or empty folder."""
    folder = write_walker_set(population.walker_set, path, compress=True)
    population.latent_traits.to_csv(folder / "latent_traits.csv", index=False,
                                    float_format="%.6f", lineterminator="\n")
    write_text(folder / "population.json", json.dumps(population.metadata, indent=1) + "\n")
    return folder


def _generated_by_us(folder: Path) -> bool:
    """Whether ``folder`` holds only a README.md and files that :func:`write_population` writes."""
    pattern = re.compile(r"d\d{3}\.csv(\.gz)?")
    return all(p.name in ("README.md", "walkers.csv", *GENERATED_FILES) or pattern.fullmatch(p.name)
               for p in folder.iterdir())


def ensure_default_set(folder: Path | str = DEFAULT_SET_DIR) -> tuple[Path, bool]:
    """Generate the bundled default set into ``folder`` unless it is there; returns (folder, made).

    The folder keeps its committed README.md: the set is written into a new temporary folder
    beside it and its files are then moved in, ``walkers.csv`` last, so that a set with
    ``walkers.csv`` is complete. A set made by another generator version is made again when the
    folder holds nothing but the generator's files (its ``walkers.csv`` is removed first, so that an
    interrupted swap leaves an incomplete set, which is made again next time); a folder with other
    files is reported and left alone.
    """
    folder = Path(folder)
    if (folder / "walkers.csv").exists():
        meta_path = folder / "population.json"
        version = json.loads(meta_path.read_text())["generator_version"] if meta_path.exists() else None
        if version == GENERATOR_VERSION:
            return folder, False
        if not _generated_by_us(folder):
            logger.warning("%s was made by generator version %s, this is version %s, and it holds "
                           "other files too; delete its generated files (all but README.md) to "
                           "make it again.", folder, version, GENERATOR_VERSION)
            return folder, False
        logger.warning("%s was made by generator version %s; making it again with version %s.",
                       folder, version, GENERATOR_VERSION)
        (folder / "walkers.csv").unlink()
    folder.mkdir(parents=True, exist_ok=True)
    temporary = folder.parent / f".{folder.name}-{os.getpid()}.partial"
    shutil.rmtree(temporary, ignore_errors=True)
    try:
        write_population(make_population(), temporary)
        names = sorted(p.name for p in temporary.iterdir() if p.name != "walkers.csv")
        ours = _generated_by_us(folder)
        stale = [p for p in folder.iterdir() if ours and p.name not in ("README.md", *names)]
        for name in names:
            os.replace(temporary / name, folder / name)
        for path in stale:
            path.unlink()
        os.replace(temporary / "walkers.csv", folder / "walkers.csv")
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    logger.info("Generated the default walker set in %s", folder)
    return folder, True


def read_default_set(folder: Path | str = DEFAULT_SET_DIR) -> WalkerSet:
    """The bundled default set, generated first if needed (:func:`ensure_default_set`)."""
    return read_walker_set(ensure_default_set(folder)[0])
