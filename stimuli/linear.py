"""Linearisation of walking: gait frequency, second-order Fourier fit and phase alignment.

Each walker's postures p(t) (15 joints × 3 coordinates) are fitted as (Troje 2002, eq. 1)::

    p(t) = p0 + p1 sin ωt + p2 cos ωt + p3 sin 2ωt + p4 cos 2ωt + err(t)

1. **Frequency.** ω is the least-squares estimate: the minimum of the residual sum of squares of the
   whole Fourier fit,

       RSS(ω) = ‖Y‖² − tr(Bᵀ A⁻¹ B),    A = XᵀX,  B = XᵀY,

   with Y the n × 45 mean-free coordinates and X(ω) = [1, sin ωt, cos ωt, sin 2ωt, cos 2ωt] the
   n × 5 design. The search starts at the highest peak of the summed power spectra of the 45
   coordinates in the gait band (0.4–3 Hz by default), on a Hann-windowed FFT zero-padded to 1/8 of
   a bin. The spectrum only has to find the peak's lobe, so it is computed after averaging blocks of
   samples down to about 8× the top of the band (the average's gain, a Dirichlet kernel, is divided
   out). From the peak, and from half of it (in case the vertical bounce at 2ω dominates), Newton's
   method on RSS(ω) runs to the local minimum within one spectral bin (1/duration), with the
   closed-form derivatives (X′ = ∂X/∂ω, X″ = ∂²X/∂ω², β = A⁻¹B)::

       A′ = X′ᵀX + XᵀX′,   A″ = X″ᵀX + 2X′ᵀX′ + XᵀX″,   B′ = X′ᵀY,   B″ = X″ᵀY,   E = B′ − A′β
       RSS′ = −2 tr(B′ᵀβ) + tr(βᵀA′β)
       RSS″ = −2 tr(B″ᵀβ) − 2 tr(EᵀA⁻¹E) + tr(βᵀA″β)

   RSS is unchanged by a shift of the time origin, so these sums use t minus the recording's mean
   time. The half-frequency candidate must fit clearly better (RSS below 0.8 × the other's) to win:
   with no power at 2ω both explain the same motion and the peak itself is the fundamental. A
   candidate whose Newton iteration does not converge inside its bin (rare: a flat or non-convex
   residual) is refined by a bounded Brent search instead. Many walkers are refined at once, every
   sum a batched matrix product.
2. **Fit.** With ω fixed the model is linear: p0 … p4 = A⁻¹B (normal equations; A is a
   well-conditioned 5 × 5 matrix once a cycle is recorded).
3. **Residual power.** Σ err² / Σ (p − mean p)², the fraction of the mean-free input's power that the
   model leaves out (Troje reports under 3% for treadmill walking).
4. **Centring.** Walking in place has no net translation, but walkers stand at different places on the
   treadmill; the mean pelvis position is moved to x = 0, y = 0 (heights are kept).
5. **Phase alignment.** The time origin is shifted so that t = 0 is the moment the right ankle is
   furthest in front of the left ankle: the fundamental of ``r_ankle_y − l_ankle_y`` becomes a pure,
   positive cosine (its sin ωt coefficient is 0, its cos ωt coefficient positive). Without this,
   averaging walkers that started at different points of their cycle would cancel their motion.

:func:`fit_walkers` fits a whole set this way, :data:`CHUNK_WALKERS` walkers at a time, so a set read
lazily from disk (``read_walker_set(..., lazy=True)``) is never in memory at once;
:func:`fit_walker` and :func:`estimate_frequency` are its one-walker calls. Warnings about the
walkers (few cycles, an unreliable phase reference, a poor fit) are logged once per call, as a
summary.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import fourierfit
from .blas import one_blas_thread
from .checks import check_number
from .skeleton import COEFFICIENT_COLUMNS, JOINT_INDEX, N_JOINTS
from .vector import make_vector
from .walkerset import Walker, WalkerSet

logger = logging.getLogger(__name__)

DEFAULT_BAND_HZ = (0.4, 3.0)
"""Gait-cycle frequencies searched by default (a cycle is two steps)."""

PHASE_REFERENCE = ("r_ankle", "l_ankle", 1)
"""Phase reference: the fundamental of (r_ankle − l_ankle) along y (axis 1) peaks at t = 0."""

MIN_CYCLES = 1.0
MIN_SAMPLES_PER_CYCLE = 8.0
MAX_PLAUSIBLE_RESIDUAL = 0.25
FEW_CYCLES = 1.95
"""A walk of fewer cycles is warned about (two whole cycles, the importers' minimum, is not)."""
MIN_REFERENCE_MM = 10.0
"""The ankles' fore-aft fundamental below which the phase alignment is warned about."""

CHUNK_WALKERS = 64
"""Walkers linearised at once by :func:`fit_walkers` (bounds the memory of a batch)."""


class LinearisationError(ValueError):
    """A walker cannot be linearised: ``walker_id`` and the ``problem`` (a sentence); the message
    names the walker."""

    def __init__(self, walker_id: str, problem: str):
        self.walker_id, self.problem = walker_id, problem
        joiner = " " if problem.startswith("does not move") else ": "
        super().__init__(f"Walker {walker_id!r}{joiner}{problem}")


@dataclass
class LinearWalker:
    """A walker reduced to its second-order Fourier representation.

    Attributes
    ----------
    walker_id : str
    frequency_hz : float
        Gait-cycle frequency ω / 2π.
    coefficients : ndarray, shape (5, 15, 3)
        p0 … p4 (mean, sin ωt, cos ωt, sin 2ωt, cos 2ωt) per joint and coordinate, mm, centred and
        phase-aligned as described in this module.
    residual_power : float
        Fraction of the mean-free input's power not explained by the fit.
    start_phase_rad : float
        Phase ωt of the aligned cycle at which the recording began, in [0, 2π).
    n_cycles : float
        Number of gait cycles in the recording.
    """

    walker_id: str
    frequency_hz: float
    coefficients: np.ndarray
    residual_power: float
    start_phase_rad: float = 0.0
    n_cycles: float = float("nan")

    @property
    def vector(self) -> np.ndarray:
        """The 226-number walker vector (see :mod:`stimuli.vector`)."""
        return make_vector(self.coefficients, self.frequency_hz)


def fourier_design(time_s: np.ndarray, omega: float) -> np.ndarray:
    """Design matrix [1, sin ωt, cos ωt, sin 2ωt, cos 2ωt], shape (n_frames, 5)."""
    phase = omega * np.asarray(time_s, dtype=float)
    return np.column_stack(
        [np.ones_like(phase), np.sin(phase), np.cos(phase), np.sin(2 * phase), np.cos(2 * phase)]
    )


def _problems(rec: fourierfit.Recordings, band_hz: tuple[float, float]) -> list[str | None]:
    """Why each recording's gait frequency cannot be estimated, or None."""
    low, high = band_hz
    out: list[str | None] = []
    for k, duration, dt in zip(rec.n_frames, rec.duration, rec.step):
        if duration <= 0 or k < 8:
            out.append(f"a walk of {k} frames over {duration:g} s is too short to estimate a gait "
                       "frequency")
            continue
        n_fft = 1 << int(math.ceil(math.log2(8 * round(duration / dt + 1))))
        if math.ceil(low * n_fft * dt) > min(math.floor(high * n_fft * dt), n_fft // 2):
            out.append(f"no frequency in the band {band_hz} Hz is resolvable at a sampling "
                       f"interval of {dt:g} s")
            continue
        out.append(None)
    return out


def _checked_band(band_hz: tuple[float, float]) -> tuple[float, float]:
    low, high = band_hz
    check_number("band_hz[0]", low, low=0, low_inclusive=False)
    check_number("band_hz[1]", high, low=low, low_inclusive=False)
    return float(low), float(high)


def estimate_frequency(time_s: np.ndarray, positions: np.ndarray,
                       band_hz: tuple[float, float] = DEFAULT_BAND_HZ) -> float:
    """Estimate a walker's gait-cycle frequency in Hz.

    Parameters
    ----------
    time_s : ndarray, shape (n_frames,)
    positions : ndarray, shape (n_frames, 15, 3) or (n_frames, n_coordinates)
    band_hz : (float, float)
        Range of gait-cycle frequencies searched.

    Returns
    -------
    float
        The least-squares gait frequency (see the module docstring).

    Raises
    ------
    ValueError
        If the walk is too short, or no frequency of the band is resolvable.
    """
    band_hz = _checked_band(band_hz)
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(positions, dtype=float).reshape(time_s.shape[0], -1)
    if time_s.shape[0] < 2:
        raise ValueError(f"A walk of {time_s.shape[0]} frames is too short to estimate a gait "
                         "frequency.")
    rec = fourierfit.pack([time_s], [values], spectrum_top_hz=band_hz[1])
    problem = _problems(rec, band_hz)[0]
    if problem is not None:
        raise ValueError(problem[0].upper() + problem[1:] + ".")
    with one_blas_thread():
        return float(fourierfit.fit_estimated(rec, band_hz)[0][0])


# --------------------------------------------------------------------------------------------
# Fitting


def _phase_shift(coefficients: np.ndarray, phi: float) -> np.ndarray:
    """Re-express coefficients for t' = t − φ/ω, i.e. the cycle moved earlier by phase φ."""
    out = coefficients.copy()
    for k, (s, c) in ((1, (1, 2)), (2, (3, 4))):
        cos_k, sin_k = math.cos(k * phi), math.sin(k * phi)
        a, b = coefficients[s], coefficients[c]
        out[s] = a * cos_k - b * sin_k
        out[c] = a * sin_k + b * cos_k
    return out


phase_shift = _phase_shift
"""Public name of :func:`_phase_shift`, for other modules (the BMWalker.js importer)."""


def _reference_amplitude(coefficients: np.ndarray) -> tuple[float, float]:
    right, left, axis = PHASE_REFERENCE
    diff = coefficients[:, JOINT_INDEX[right], axis] - coefficients[:, JOINT_INDEX[left], axis]
    return math.hypot(diff[1], diff[2]), math.atan2(diff[1], diff[2]) % (2 * math.pi)


def align_phase(coefficients: np.ndarray) -> tuple[np.ndarray, float]:
    """Shift a walker's time origin to the phase reference.

    Parameters
    ----------
    coefficients : ndarray, shape (5, 15, 3)

    Returns
    -------
    aligned : ndarray, shape (5, 15, 3)
        Coefficients for which the fundamental of ``r_ankle_y − l_ankle_y`` is a positive cosine.
    phi : float
        The phase removed, in [0, 2π): the original walker's t = 0 lies at phase −φ of the aligned
        cycle.
    """
    amplitude, phi = _reference_amplitude(coefficients)
    if amplitude < MIN_REFERENCE_MM:
        logger.warning("The ankles' fore-aft fundamental is only %.1f mm; the phase alignment of "
                       "this walker is unreliable.", amplitude)
    return _phase_shift(coefficients, phi), phi


class _Notes:
    """Walkers to warn about, collected over a call and logged once, as a summary."""

    def __init__(self) -> None:
        self.few: list[tuple[str, float]] = []
        self.reference: list[tuple[str, float]] = []
        self.poor: list[tuple[str, float]] = []

    @staticmethod
    def _names(items: list[tuple[str, float]]) -> str:
        names = ", ".join(repr(w) for w, _ in items[:5])
        return names + (f" and {len(items) - 5} more" if len(items) > 5 else "")

    def log(self, n_walkers: int) -> None:
        def lead(items):
            if n_walkers == 1:
                return f"Walker {items[0][0]!r}"
            return f"{len(items)} of {n_walkers} walkers ({self._names(items)})"

        if self.few:
            from .importers.errors import floor_text

            # rounded down, as the import's refusals are: a walk under the threshold is never
            # shown as holding it (1.949 as '1.95', 1.999 as '2.00')
            low, high = (floor_text(f([v for _, v in self.few])) for f in (min, max))
            logger.warning("%s: only %s gait cycles; the fit is less reliable with fewer than 2.",
                           lead(self.few), low if low == high else f"{low}–{high}")
        if self.reference:
            values = [v for _, v in self.reference]
            logger.warning("%s: the ankles' fore-aft fundamental is only %s mm; the phase "
                           "alignment is unreliable.", lead(self.reference),
                           _span(values, "{:.1f}"))
        if self.poor:
            values = [100 * v for _, v in self.poor]
            logger.warning("%s: the Fourier fit leaves %s%% of the motion unexplained (walking "
                           "usually leaves under 10%%); is this a steady walk?", lead(self.poor),
                           _span(values, "{:.0f}"))


def _span(values: list[float], fmt: str) -> str:
    low, high = fmt.format(min(values)), fmt.format(max(values))
    return low if low == high else f"{low}–{high}"


def _aligned(coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centred and phase-aligned coefficients (N, 5, 15, 3), the phases removed and the phase
    reference's amplitudes (see the module docstring and :func:`align_phase`)."""
    out = coefficients.copy()
    pelvis = JOINT_INDEX["pelvis"]
    out[:, 0, :, :2] -= out[:, 0, pelvis : pelvis + 1, :2]
    right, left, axis = PHASE_REFERENCE
    diff = out[:, :, JOINT_INDEX[right], axis] - out[:, :, JOINT_INDEX[left], axis]
    amplitude = np.hypot(diff[:, 1], diff[:, 2])
    phi = np.arctan2(diff[:, 1], diff[:, 2]) % (2 * math.pi)
    shifted = out.copy()
    for k, (s, c) in ((1, (1, 2)), (2, (3, 4))):
        cos_k, sin_k = np.cos(k * phi)[:, None, None], np.sin(k * phi)[:, None, None]
        a, b = out[:, s], out[:, c]
        shifted[:, s] = a * cos_k - b * sin_k
        shifted[:, c] = a * sin_k + b * cos_k
    return shifted, phi, amplitude


def _fit_group(walkers: list[Walker], frequency: np.ndarray, band_hz: tuple[float, float]
               ) -> tuple[dict[int, LinearisationError], tuple[np.ndarray, ...]]:
    """Frequencies, raw coefficients (N, 5, 45), residual powers and durations of walkers fitted as
    one batch, or the problems that stop them (walker index → message)."""
    problems: dict[int, LinearisationError] = {}
    hz = frequency.copy()
    estimate = np.isnan(hz)
    rec = fourierfit.pack([w.time_s for w in walkers],
                          [w.positions.reshape(w.n_frames, -1) for w in walkers],
                          spectrum_top_hz=band_hz[1] if estimate.any() else None)
    for i, problem in enumerate(_problems(rec, band_hz)):
        if problem is not None and estimate[i]:
            problems[i] = LinearisationError(walkers[i].walker_id, f"{problem}.")
    motionless = np.sqrt(rec.total / (rec.n_frames * rec.values.shape[2])) < 1e-7
    for i in np.flatnonzero(motionless):
        problems[i] = LinearisationError(walkers[i].walker_id, (
            "does not move: every coordinate is constant over the recording, so there is no gait "
            "to fit."))
    if problems:
        return problems, ()
    solution = np.zeros((len(walkers), 5, rec.values.shape[2]))
    residual_power = np.zeros(len(walkers))
    for rows, estimated in ((np.flatnonzero(estimate), True), (np.flatnonzero(~estimate), False)):
        if not rows.size:
            continue
        part = rec if rows.size == len(walkers) else rec.rows(rows)
        if estimated:
            hz[rows], solution[rows], residual_power[rows] = fourierfit.fit_estimated(part, band_hz)
        else:
            solution[rows], residual_power[rows] = fourierfit.fit_given(part, hz[rows])
    duration = rec.duration + rec.step
    for i, w in enumerate(walkers):
        cycles, rate = duration[i] * hz[i], 1.0 / rec.step[i]
        if cycles < MIN_CYCLES:
            from .importers.errors import floor_text

            problems[i] = LinearisationError(w.walker_id, (
                f"the recording of {duration[i]:.2f} s holds {floor_text(cycles)} gait cycles at "
                f"{hz[i]:.3f} Hz; at least {MIN_CYCLES:g} is needed."))
        elif rate / hz[i] < MIN_SAMPLES_PER_CYCLE:
            problems[i] = LinearisationError(w.walker_id, (
                f"{rate:g} Hz sampling gives {rate / hz[i]:.1f} samples per gait cycle; at least "
                f"{MIN_SAMPLES_PER_CYCLE:g} are needed."))
    return problems, (hz, solution, residual_power, duration)


def _length_groups(lengths: list[int], ratio: float = 1.25) -> list[np.ndarray]:
    """Indices grouped so that no group's longest recording is over ``ratio`` × its shortest
    (padding a batch to its longest recording wastes no more than that)."""
    order = np.argsort(lengths, kind="stable")
    groups, current = [], [order[0]]
    for i in order[1:]:
        if lengths[i] > ratio * lengths[current[0]]:
            groups.append(np.array(current))
            current = []
        current.append(i)
    groups.append(np.array(current))
    return groups


def _fit_chunk(walkers: list[Walker], frequency: list[float | None], band_hz: tuple[float, float],
               align: bool, notes: _Notes) -> list[LinearWalker]:
    """Linearise a list of walkers at once; raises for the first that cannot be."""
    problems: dict[int, LinearisationError] = {}
    for i, w in enumerate(walkers):
        if w.n_frames < 2:
            problems[i] = LinearisationError(w.walker_id, (
                f"a walk of {w.n_frames} frames is too short to estimate a gait frequency."))
    if problems:
        raise problems[min(problems)]
    size = len(walkers)
    hz = np.array([np.nan if f is None else f for f in frequency], dtype=float)
    solution, residual_power, duration = np.zeros((size, 5, 3 * N_JOINTS)), np.zeros(size), hz * 0
    for group in _length_groups([w.n_frames for w in walkers]):
        found, fitted = _fit_group([walkers[i] for i in group], hz[group], band_hz)
        problems.update({int(group[i]): message for i, message in found.items()})
        if not found:
            hz[group], solution[group], residual_power[group], duration[group] = fitted
    if problems:
        raise problems[min(problems)]

    cycles = duration * hz
    coefficients = solution.reshape(size, 5, N_JOINTS, 3)
    start_phase = np.zeros(size)
    if align:
        coefficients, phi, amplitude = _aligned(coefficients)
        start_phase = (-phi) % (2 * math.pi)
        notes.reference += [(w.walker_id, float(a)) for w, a in zip(walkers, amplitude)
                            if a < MIN_REFERENCE_MM]
    notes.few += [(w.walker_id, float(c)) for w, c in zip(walkers, cycles) if c < FEW_CYCLES]
    notes.poor += [(w.walker_id, float(p)) for w, p in zip(walkers, residual_power)
                   if p > MAX_PLAUSIBLE_RESIDUAL]
    return [LinearWalker(w.walker_id, float(f), c, float(p), float(s), float(n))
            for w, f, c, p, s, n in zip(walkers, hz, coefficients, residual_power, start_phase,
                                        cycles)]




def _chunks(items: Iterable, size: int) -> Iterator[list]:
    chunk = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def fit_walkers(walkers: WalkerSet | Iterable[Walker], *,
                band_hz: tuple[float, float] = DEFAULT_BAND_HZ, align: bool = True,
                progress: bool = False, chunk_size: int = CHUNK_WALKERS) -> list[LinearWalker]:
    """Linearise every walker of a set: frequency, Fourier coefficients, residual power, alignment.

    The walkers are taken :data:`CHUNK_WALKERS` at a time and each batch is fitted at once (see
    the module docstring), so a lazily read set is never in memory as a whole.

    Parameters
    ----------
    walkers : WalkerSet or iterable of Walker
    band_hz : (float, float)
        Gait-cycle frequencies searched (Hz).
    align : bool
        Centre each walker and align its phase (see the module docstring).
    progress : bool
        Show a progress bar.
    chunk_size : int
        Walkers fitted at once.

    Returns
    -------
    list of LinearWalker
        In the order of ``walkers``.

    Raises
    ------
    LinearisationError
        A ValueError, if a walker cannot be linearised (it does not move, is too short, too
        coarsely sampled, or holds less than one gait cycle); the message names the walker.
    """
    from tqdm.auto import tqdm

    band_hz = _checked_band(band_hz)
    check_number("chunk_size", chunk_size, low=1, integer=True)
    total = len(walkers) if hasattr(walkers, "__len__") else None
    notes, out = _Notes(), []
    with tqdm(total=total, desc="Linearising", unit="walker", disable=not progress) as bar, \
            one_blas_thread():
        for chunk in _chunks(walkers, chunk_size):
            out += _fit_chunk(chunk, [None] * len(chunk), band_hz, align, notes)
            bar.update(len(chunk))
    notes.log(len(out))
    return out


def fit_walker(walker: Walker, frequency_hz: float | None = None, *,
               band_hz: tuple[float, float] = DEFAULT_BAND_HZ, align: bool = True) -> LinearWalker:
    """Linearise one walker (the one-walker call of :func:`fit_walkers`).

    Parameters
    ----------
    walker : Walker
    frequency_hz : float, optional
        Use this gait frequency instead of estimating it.
    band_hz : (float, float)
        Frequencies searched by :func:`estimate_frequency`.
    align : bool
        Centre the walker and align its phase (see the module docstring). Without it the
        coefficients are those of the raw recording's time axis.

    Returns
    -------
    LinearWalker
    """
    band_hz = _checked_band(band_hz)
    notes = _Notes()
    with one_blas_thread():
        fitted = _fit_chunk([walker], [frequency_hz], band_hz, align, notes)[0]
    notes.log(1)
    return fitted


def linear_table(linear_walkers: Iterable[LinearWalker]) -> pd.DataFrame:
    """One row a walker: ``walker_id, frequency_hz, residual_power`` then the 225 coefficients."""
    rows = list(linear_walkers)
    frame = pd.DataFrame(
        np.array([lw.coefficients.reshape(-1) for lw in rows]).reshape(len(rows), -1),
        columns=list(COEFFICIENT_COLUMNS),
    )
    frame.insert(0, "residual_power", [lw.residual_power for lw in rows])
    frame.insert(0, "frequency_hz", [lw.frequency_hz for lw in rows])
    frame.insert(0, "walker_id", [lw.walker_id for lw in rows])
    return frame


def vectors_from_table(table: pd.DataFrame) -> np.ndarray:
    """Walker vectors (n, 226) from a table made by :func:`linear_table` (or read from its CSV)."""
    missing = [c for c in ("frequency_hz", *COEFFICIENT_COLUMNS) if c not in table.columns]
    if missing:
        raise ValueError(f"The linear-walker table lacks columns {missing[:5]}"
                         f"{' …' if len(missing) > 5 else ''}.")
    coefficients = table[list(COEFFICIENT_COLUMNS)].to_numpy(float).reshape(-1, 5, N_JOINTS, 3)
    return make_vector(coefficients, table["frequency_hz"].to_numpy(float))
