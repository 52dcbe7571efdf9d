"""The least-squares fit of the second-order Fourier model to many recordings at once.

For one recording, with Y the n × m mean-free coordinates and, at gait frequency ω (rad/s), the
design X(ω) = [1, sin ωt, cos ωt, sin 2ωt, cos 2ωt] (n × 5), the fit leaves the residual sum of
squares

    RSS(ω) = ‖Y‖² − tr(Bᵀ β),    A = XᵀX,  B = XᵀY,  β = A⁻¹B.

The least-squares ω minimises it. With X′ = ∂X/∂ω = t ⊙ [0, cos ωt, −sin ωt, 2 cos 2ωt, −2 sin 2ωt]
and X″ = ∂²X/∂ω², its derivatives are closed-form::

    A′ = X′ᵀX + XᵀX′,   A″ = X″ᵀX + 2X′ᵀX′ + XᵀX″,   B′ = X′ᵀY,   B″ = X″ᵀY,   E = B′ − A′β
    RSS′ = −2 tr(B′ᵀβ) + tr(βᵀA′β)
    RSS″ = −2 tr(B″ᵀβ) − 2 tr(EᵀA⁻¹E) + tr(βᵀA″β)

and Newton's method, ω ← ω − RSS′/RSS″, converges quadratically from a start in the minimum's lobe.
RSS does not depend on the time origin (a shift of t rotates each sin/cos pair, which spans the same
plane), so these sums use t minus the recording's mean time t̄, which keeps them well scaled.

1. **Start.** The highest peak of the summed power spectra of the m coordinates in the band: each
   recording (interpolated onto its median step if the sampling is uneven) is averaged in blocks of
   q samples down to about :data:`SPECTRUM_OVERSAMPLING` × the top of the band, Hann-windowed and
   zero-padded; the block average's gain, |sin(π f q δt) / (q sin(π f δt))|², is divided out, and a
   parabola through the log power at the peak bin and its neighbours places the peak between bins.
   The spectrum only has to find the right lobe: Newton's method then finds its minimum.
2. **Candidates.** The peak and half of it (in case the vertical bounce at 2ω dominates), each
   refined within one spectral bin (1/duration) of its start; in a recording of under four cycles
   those bins would overlap, and the peak's ends below at 0.75 × the peak, the half's above at it
   (:data:`SPLIT`). The half candidate wins only if its
   RSS is below 0.8 × the peak's (and the difference is above round-off): with no power at 2ω both
   explain the same motion, and then the peak is the fundamental. The half candidate is not refined
   at all when the spectrum's power at twice the peak is over 10× its power at half the peak
   (:data:`HALF_SCREEN`): a fit at half the peak misses the motion at twice it and gains that at
   half, so its RSS is then above the peak's. Nor is it refined further once its quadratic model's
   minimum, RSS − RSS′²/(2 RSS″), is above twice the peak's current RSS. In a recording of under
   three cycles the bin is wide enough to hold more than one local minimum of RSS, and there each
   candidate starts instead from the best of RSS on a grid of 16 points per bin, and is searched
   within one grid step of it.
3. **Newton.** The error left after a step s is e ≈ K s²/b, with b = 1/duration the bin and K
   below about 2 for walking (measured from 2 to 40 cycles); a candidate has converged when
   4 s²/b ≤ 10⁻¹⁰ ω (:data:`NEWTON_TOLERANCE`), usually after two steps. A candidate whose
   residual is not convex at an iterate, or whose step would leave the bin, is refined by a
   bounded Brent search instead (rare: a recording of little more than one cycle).
4. **Coefficients.** At the converged ω the last iteration's sums are carried to the final step δ by
   their Taylor series (B(ω + δ) ≈ B + δB′ + δ²B″/2, likewise A), which is exact to about
   (δ t_max)³; then β = A⁻¹B (the normal equations; A is a well-conditioned 5 × 5 matrix once a
   cycle is recorded) and RSS as above. The coefficients for the recording's own time axis follow
   by rotating each sin/cos pair by k ω t̄, and p0 gains the coordinates' means.

Every sum over frames is a batched matrix product over all recordings of a batch, padded to the
longest (padding frames have weight 0).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields

import numpy as np
import scipy.fft
from scipy.optimize import minimize_scalar

logger = logging.getLogger(__name__)

HALF_FREQUENCY_GAIN = 0.8
"""The half-frequency candidate wins only with an RSS below this fraction of the peak's."""
ROUND_OFF = 1e-10
"""RSS differences below this fraction of ‖Y‖² are round-off."""
NEWTON_STEPS = 12
NEWTON_TOLERANCE = 1e-10
"""Relative error of ω that Newton's method leaves (see step 3 of the module)."""
NEWTON_CONVERGENCE = 4.0
"""Bound on K in e ≈ K s² / bin, the error e left after a Newton step s (measured: K < 2.2)."""
SPLIT = 0.75
"""In a recording of under four cycles, the peak's bin ends below at this fraction of the peak
and the half candidate's above (the two bins would overlap)."""
GRID_CYCLES = 3.0
"""Candidates of recordings shorter than this many cycles start from a grid search of their bin."""
GRID_PER_BIN = 16
"""Grid points per spectral bin of that search."""
HALF_SCREEN = 10.0
"""The half candidate is not refined when the power at twice the peak exceeds this many times the
power at half of it (see step 2 of the module)."""
SPECTRUM_OVERSAMPLING = 4.0
"""The spectrum is computed at a rate of at least this many times the top of the band."""
SPECTRUM_PADDING = 2
"""Zero padding of the spectrum's FFT (then a parabola places the peak between bins)."""


@dataclass
class Recordings:
    """Recordings padded to a common length: ``mask`` is 1 on real frames, 0 on padding.

    ``spectrum_input`` holds each recording averaged in blocks of ``q`` samples and Hann-windowed,
    (N, m, L), when :func:`pack` was given the band's top frequency.
    """

    centred_time: np.ndarray  # (N, n) time minus the recording's mean time t̄, 0 on padding
    mean_time: np.ndarray  # (N,) t̄
    mask: np.ndarray  # (N, n)
    values: np.ndarray  # (N, n, m) mean-free coordinates, 0 on padding
    means: np.ndarray  # (N, m)
    n_frames: np.ndarray  # (N,)
    duration: np.ndarray  # (N,) last minus first time
    step: np.ndarray  # (N,) the median sampling interval
    total: np.ndarray  # (N,) ‖Y‖²
    spectrum_input: np.ndarray | None = None  # (N, m, n_fft), zero-padded
    q: np.ndarray | None = None

    def rows(self, index: np.ndarray) -> Recordings:
        """The batch of some of the recordings."""
        return Recordings(*(None if getattr(self, f.name) is None else getattr(self, f.name)[index]
                            for f in fields(self)))


def pack(times: list[np.ndarray], values: list[np.ndarray], *,
         spectrum_top_hz: float | None = None) -> Recordings:
    """Recordings (times (n_i,), values (n_i, m), each n_i ≥ 2) as one padded batch.

    With ``spectrum_top_hz`` the input of the spectral peak search (step 1 of the module) is made
    too, while each recording is at hand.
    """
    size, n, m = len(times), max(t.shape[0] for t in times), values[0].shape[1]
    # (np.empty, the padding zeroed below: a batch of long recordings is tens of MB, and zeroing
    # it all first costs as much as the copy)
    out = Recordings(np.zeros((size, n)), np.zeros(size), np.zeros((size, n)),
                     np.empty((size, n, m)), np.zeros((size, m)),
                     np.array([t.shape[0] for t in times]), np.zeros(size), np.zeros(size),
                     np.zeros(size))
    out.mask[:] = np.arange(n)[None, :] < out.n_frames[:, None]
    even = []
    for i, t in enumerate(times):  # the sampling first: the spectrum's length depends on it
        k = t.shape[0]
        out.mean_time[i] = t.mean()
        np.subtract(t, out.mean_time[i], out=out.centred_time[i, :k])
        out.duration[i] = t[-1] - t[0]
        steps = np.diff(t)
        out.step[i] = out.duration[i] / (k - 1)
        even.append(bool(np.abs(steps - out.step[i]).max() <= 1e-3 * out.step[i]))
        if not even[-1]:
            out.step[i] = float(np.median(steps))
    if spectrum_top_hz is not None:
        # the averaging block q and the number of blocks of each recording, on its median step
        samples = [k if ok else int(d / dt + 0.5) + 1
                   for k, ok, d, dt in zip(out.n_frames, even, out.duration, out.step)]
        block = [max(1, int(1.0 / (dt * SPECTRUM_OVERSAMPLING * spectrum_top_hz)))
                 for dt in out.step]
        out.q = np.array([1 if g // b < 8 else b for g, b in zip(samples, block)])
        blocks = [g // b for g, b in zip(samples, out.q)]
        out.spectrum_input = np.empty((size, m, 1 << int(math.ceil(math.log2(
            SPECTRUM_PADDING * max(blocks))))))  # (the padding zeroed row by row, as the values)
        windows = {length: np.hanning(length) for length in set(blocks)}
    for i, v in enumerate(values):
        k = int(out.n_frames[i])
        out.values[i, k:] = 0.0
        y = out.values[i, :k]
        if not v.flags["C_CONTIGUOUS"]:
            # a C-ordered copy first, so that the sums below do not depend on v's layout (a
            # C-ordered v is summed where it is, which gives the bits of its copy)
            y[:] = v
            v = y
        out.means[i] = np.ones(k) @ v / k
        np.subtract(v, out.means[i], out=y)
        out.total[i] = np.einsum("km,km->", y, y)
        if spectrum_top_hz is not None:
            t = times[i]
            if not even[i]:  # linear interpolation onto the median step
                grid = t[0] + out.step[i] * np.arange(int(out.duration[i] / out.step[i] + 0.5) + 1)
                y = np.column_stack([np.interp(grid, t, col) for col in y.T])
            q, length = int(out.q[i]), blocks[i]
            averaged = np.einsum("lqm->lm", y[: length * q].reshape(length, q, m)) if q > 1 else y
            np.multiply(averaged.T, windows[length] / q, out=out.spectrum_input[i, :, :length])
            out.spectrum_input[i, :, length:] = 0.0
    return out


def spectral_peaks(rec: Recordings, band_hz: tuple[float, float]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The highest peak (Hz) of each recording's summed power spectrum in the band (step 1), and
    whether its half is worth refining (step 2)."""
    low, high = band_hz
    dt = rec.step * rec.q
    n_fft = rec.spectrum_input.shape[2]
    spectrum = scipy.fft.rfft(rec.spectrum_input, axis=2)
    power = np.einsum("nmk,nmk->nk", spectrum.real, spectrum.real)
    power += np.einsum("nmk,nmk->nk", spectrum.imag, spectrum.imag)
    freqs = np.arange(power.shape[1])[None, :] / (n_fft * dt)[:, None]
    x, q = np.pi * freqs * rec.step[:, None], rec.q[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.where(q > 1, np.sin(q * x) / (q * np.sin(x)), 1.0)
    full = power / np.maximum(gain * gain, 1e-12)
    power = np.where((freqs >= low) & (freqs <= high), full, -np.inf)
    rows = np.arange(power.shape[0])
    best = np.argmax(power, axis=1)
    peaks = freqs[rows, best]
    peaks[~np.isfinite(power[rows, best])] = 0.5 * (low + high)
    # (np.minimum and np.maximum rather than np.clip, which costs 40 µs on a small integer array)
    left, mid, right = (power[rows, np.minimum(np.maximum(best + d, 0), power.shape[1] - 1)]
                        for d in (-1, 0, 1))
    ok = (best > 0) & (best < power.shape[1] - 1) & (left > 0) & (right > 0) & np.isfinite(
        left + right)
    with np.errstate(invalid="ignore", divide="ignore"):
        la, lb, lc = (np.log(np.where(ok, v, 1.0)) for v in (left, mid, right))
        curve = la - 2 * lb + lc
        offset = np.where(ok & (curve < 0), 0.5 * (la - lc) / np.where(curve < 0, curve, -1.0), 0)
    peaks = peaks + np.minimum(np.maximum(offset, -0.5), 0.5) / (n_fft * dt)

    def at(f: np.ndarray) -> np.ndarray:
        k = np.minimum(np.maximum(np.rint(f * n_fft * dt).astype(int), 0), full.shape[1] - 1)
        return full[rows, k]

    return peaks, ~(at(2 * peaks) > HALF_SCREEN * at(peaks / 2))


@dataclass
class _Sums:
    """A, A′, A″ (P, 5, 5) and B, B′, B″ (P, 5, m) at some ω (see the module docstring)."""

    a: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    b: np.ndarray
    b1: np.ndarray
    b2: np.ndarray

    def at(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A and B carried to ω + δ by their second-order Taylor series."""
        d = delta[:, None, None]
        return (self.a + d * self.a1 + 0.5 * d * d * self.a2,
                self.b + d * self.b1 + 0.5 * d * d * self.b2)


_DERIVATIVE_ORDER = np.array([1, 0, 3, 2])
"""X′'s columns 1–4 are t·[cos ωt, −sin ωt, 2 cos 2ωt, −2 sin 2ωt]: the rows t·[s1, c1, s2, c2]
that :func:`_sums` computes, in this order, times :data:`_DERIVATIVE_SCALE`."""
_DERIVATIVE_SCALE = np.array([1.0, -1.0, 2.0, -2.0])
_SECOND_SCALE = np.array([-1.0, -1.0, -4.0, -4.0])
"""X″'s columns 1–4 are t²·[s1, c1, s2, c2] times these."""


def _sums(rec: Recordings, rows: np.ndarray, omega: np.ndarray) -> _Sums:
    """The sums of the recordings ``rows`` (P,) at the frequencies ``omega`` (P,), rad/s.

    The 13 rows multiplied into the sums are [1, s1, c1, s2, c2], t·[s1, c1, s2, c2] and
    t²·[s1, c1, s2, c2] (s1 = sin ωt, …); the signs and factors of 2 and 4 that make X′ and X″ of
    them are applied to the small products instead, which is exact (powers of two). Every sum runs
    over the batch's whole padded length (padding has weight 0), whichever recordings are
    evaluated, so a recording's sums have the same bits in every step.
    """
    size, n, m = rows.size, rec.values.shape[1], rec.values.shape[2]
    everything = size == rec.values.shape[0]
    t = rec.centred_time if everything else rec.centred_time[rows]
    basis = np.empty((size, 13, n))
    basis[:, 0] = rec.mask if everything else rec.mask[rows]
    s1, c1, s2, c2 = (basis[:, k] for k in range(1, 5))
    phase = omega[:, None] * t
    np.sin(phase, out=s1)
    np.cos(phase, out=c1)
    s1 *= basis[:, 0]
    c1 *= basis[:, 0]
    np.multiply(2 * s1, c1, out=s2)
    np.subtract(c1 * c1, s1 * s1, out=c2)
    np.multiply(basis[:, 1:5], t[:, None, :], out=basis[:, 5:9])
    np.multiply(basis[:, 1:5], (t * t)[:, None, :], out=basis[:, 9:13])
    order, scale, second = _DERIVATIVE_ORDER, _DERIVATIVE_SCALE, _SECOND_SCALE
    with_x = basis[:, :5] @ basis.transpose(0, 2, 1)  # (P, 5, 13)
    first = basis[:, 5:9] @ basis[:, 5:9].transpose(0, 2, 1)  # (P, 4, 4), unscaled
    projected = np.empty((size, 13, m))
    for p, i in enumerate(rows):  # (not rec.values[rows]: a copy of the batch)
        np.matmul(basis[p], rec.values[i], out=projected[p])
    a = with_x[:, :, :5]
    a1 = np.zeros_like(a)
    a1[:, :, 1:] = with_x[:, :, 5:9][:, :, order] * scale
    a1 += a1.transpose(0, 2, 1)
    a2 = np.zeros_like(a)
    a2[:, :, 1:] = with_x[:, :, 9:13] * second
    a2 += a2.transpose(0, 2, 1)
    a2[:, 1:, 1:] += 2 * (first[:, order][:, :, order] * np.outer(scale, scale))
    b1, b2 = np.zeros_like(projected[:, :5]), np.zeros_like(projected[:, :5])
    b1[:, 1:] = projected[:, 5:9][:, order] * scale[:, None]
    b2[:, 1:] = projected[:, 9:13] * second[:, None]
    return _Sums(a, a1, a2, projected[:, :5], b1, b2)


def _trace(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("pkm,pkm->p", x, y)


def _rss_derivatives(sums: _Sums, total: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RSS, RSS′ and RSS″ (in ω) from the sums (see the module docstring)."""
    beta = np.linalg.solve(sums.a, sums.b)
    e = sums.b1 - sums.a1 @ beta
    rss = total - _trace(sums.b, beta)
    slope = -2 * _trace(sums.b1, beta) + _trace(beta, sums.a1 @ beta)
    curvature = (-2 * _trace(sums.b2, beta) - 2 * _trace(e, np.linalg.solve(sums.a, e))
                 + _trace(beta, sums.a2 @ beta))
    return rss, slope, curvature


def _brent(rec: Recordings, i: int, low: float, high: float) -> float:
    """Bounded Brent search of RSS over [low, high] Hz for recording i: Newton's fallback."""
    k = int(rec.n_frames[i])
    t, y = rec.centred_time[i, :k], rec.values[i, :k]

    def rss(f: float) -> float:
        phase = 2 * math.pi * f * t
        design = np.column_stack([np.ones_like(t), np.sin(phase), np.cos(phase),
                                  np.sin(2 * phase), np.cos(2 * phase)])
        q, _ = np.linalg.qr(design)
        projected = q.T @ y
        return float(rec.total[i] - np.sum(projected * projected))

    result = minimize_scalar(rss, bounds=(low, high), method="bounded",
                             options={"xatol": 1e-7 * 0.5 * (low + high)})
    return float(result.x)


SUMS = ("a", "a1", "a2", "b", "b1", "b2")


@dataclass
class _Newton:
    """The state of Newton's method for N recordings × 2 candidates."""

    f: np.ndarray  # (N, 2) current frequency, Hz
    rss: np.ndarray  # (N, 2) RSS at the last iterate (inf: not refined)
    evaluated_at: np.ndarray  # (N, 2) the frequency of the last iterate, Hz (nan: none)
    sums: _Sums  # at the last iterate, each array (N, 2, 5, ·)
    active: np.ndarray  # (N, 2)
    failed: np.ndarray  # (N, 2)
    floor: np.ndarray  # (N, 2) the minimum of the quadratic model at the last iterate


def _newton_step(rec: Recordings, state: _Newton, rows: np.ndarray, c: int, low: np.ndarray,
                 high: np.ndarray, tolerance: np.ndarray) -> None:
    """One Newton step of candidate c of the recordings ``rows``."""
    sums = _sums(rec, rows, 2 * math.pi * state.f[rows, c])
    rss, slope, curvature = _rss_derivatives(sums, rec.total[rows])
    for name in SUMS:
        getattr(state.sums, name)[rows, c] = getattr(sums, name)
    state.rss[rows, c] = rss
    state.evaluated_at[rows, c] = state.f[rows, c]
    convex = curvature > 0
    safe = np.where(convex, curvature, 1.0)
    state.floor[rows, c] = np.where(convex, rss - slope ** 2 / (2 * safe), -np.inf)
    old = state.f[rows, c]
    moved = np.minimum(np.maximum(old - np.where(convex, slope / safe, 0.0) / (2 * math.pi), low),
                       high)
    done = convex & ((moved - old) ** 2 <= tolerance * old)
    failed = ~convex | (~done & ((moved == low) | (moved == high)))  # not convex, or pinned
    state.failed[rows, c] |= failed
    state.f[rows, c] = np.where(failed, old, moved)
    state.active[rows, c] = ~failed & ~done


def _refine(rec: Recordings, start: np.ndarray, low: np.ndarray, high: np.ndarray,
            use: np.ndarray) -> _Newton:
    """Steps 2 and 3 of the module for candidates ``start`` (N, 2) within [low, high] Hz."""
    size, m = rec.values.shape[0], rec.values.shape[2]
    state = _Newton(start.astype(float).copy(), np.full(start.shape, np.inf),
                    np.full(start.shape, np.nan),
                    _Sums(*(np.zeros((size, 2, 5, 5 if name.startswith("a") else m))
                            for name in SUMS)),
                    use.copy(), np.zeros(start.shape, dtype=bool), np.full(start.shape, -np.inf))
    tolerance = NEWTON_TOLERANCE / (NEWTON_CONVERGENCE * rec.duration)  # s² ≤ this × f
    for _ in range(NEWTON_STEPS):
        if not state.active.any():
            break
        for c in (0, 1):
            rows = np.flatnonzero(state.active[:, c])
            if rows.size:
                _newton_step(rec, state, rows, c, low[rows, c], high[rows, c], tolerance[rows])
        # The half candidate wins only below 0.8 × the peak's RSS. Its RSS cannot fall much below
        # the minimum of its quadratic model; when that is above twice the peak's current RSS
        # (which only falls), it cannot win and is refined no further.
        hopeless = state.active[:, 1] & (state.floor[:, 1] > 2 * state.rss[:, 0])
        state.active[hopeless, 1] = False
        state.rss[hopeless, 1] = np.inf
    state.failed |= state.active
    for i, c in zip(*np.nonzero(state.failed)):
        logger.debug("Recording %d: Newton's method left its bin; bounded Brent search instead.", i)
        state.f[i, c] = _brent(rec, int(i), low[i, c], high[i, c])
        state.evaluated_at[i, c] = np.nan
        state.rss[i, c] = _solve(rec.rows(np.array([i])), state.f[i : i + 1, c])[1][0]
    return state


def _rotate(coefficients: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Re-express coefficients (N, 5, m) for t′ = t − φ/ω, each sin/cos pair k rotated by kφ."""
    out = coefficients.copy()
    for k, (s, c) in ((1, (1, 2)), (2, (3, 4))):
        cos_k, sin_k = np.cos(k * phi)[:, None], np.sin(k * phi)[:, None]
        a, b = coefficients[:, s], coefficients[:, c]
        out[:, s] = a * cos_k - b * sin_k
        out[:, c] = a * sin_k + b * cos_k
    return out


def _solve(rec: Recordings, frequency: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """β for centred time (N, 5, m) and RSS (N,) at the given frequencies (Hz)."""
    sums = _sums(rec, np.arange(frequency.size), 2 * math.pi * frequency)
    beta = np.linalg.solve(sums.a, sums.b)
    return beta, rec.total - _trace(sums.b, beta)


def _finish(rec: Recordings, frequency: np.ndarray, beta: np.ndarray, rss: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients for the recordings' own time (p0 with the means) and residual powers."""
    coefficients = _rotate(beta, -2 * math.pi * frequency * rec.mean_time)
    coefficients[:, 0] += rec.means
    return coefficients, np.maximum(rss, 0.0) / rec.total


def fit_given(rec: Recordings, frequency: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients (N, 5, m) and residual powers (N,) at given frequencies (Hz)."""
    return _finish(rec, frequency, *_solve(rec, frequency))


def _rss_grid(rec: Recordings, i: int, freqs: np.ndarray) -> np.ndarray:
    """RSS of recording i at each of the frequencies (Hz)."""
    k = int(rec.n_frames[i])
    phase = 2 * math.pi * freqs[:, None] * rec.centred_time[i, :k][None, :]
    rows = np.stack([np.ones_like(phase), np.sin(phase), np.cos(phase), np.sin(2 * phase),
                     np.cos(2 * phase)], axis=1)  # (G, 5, k)
    b = rows @ rec.values[i, :k]
    return rec.total[i] - _trace(b, np.linalg.solve(rows @ rows.transpose(0, 2, 1), b))


def _grid_start(rec: Recordings, start: np.ndarray, low: np.ndarray, high: np.ndarray,
                use: np.ndarray) -> None:
    """For recordings of under :data:`GRID_CYCLES` cycles, start (and bracket) each candidate at
    the best of a grid of RSS values over its bin, in place (step 2 of the module)."""
    for i, c in zip(*np.nonzero(use & (rec.duration[:, None] * start < GRID_CYCLES))):
        step = 1.0 / (GRID_PER_BIN * rec.duration[i])
        grid = np.linspace(low[i, c], high[i, c],
                           int(math.ceil((high[i, c] - low[i, c]) / step)) + 1)
        rss = _rss_grid(rec, int(i), grid)
        # of points that fit equally well (to round-off), the one nearest the spectral peak
        tied = rss <= rss.min() + ROUND_OFF * rec.total[i]
        best = int(np.argmin(np.where(tied, np.abs(grid - start[i, c]), np.inf)))
        start[i, c] = grid[best]
        low[i, c], high[i, c] = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]


def fit_estimated(rec: Recordings, band_hz: tuple[float, float]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares frequencies (N,), coefficients (N, 5, m) and residual powers (N,).

    ``rec`` must have been packed with ``spectrum_top_hz = band_hz[1]``.
    """
    low = band_hz[0]
    peak, worth = spectral_peaks(rec, band_hz)
    start = np.column_stack([peak, peak / 2])
    use = np.column_stack([np.ones(peak.size, dtype=bool), (start[:, 1] >= low * 0.999) & worth])
    width = (1.0 / rec.duration)[:, None]
    lower, upper = np.maximum(start - width, low / 2), start + width
    # in a short recording the bins of the two candidates overlap: each keeps to its side
    lower[:, 0] = np.maximum(lower[:, 0], SPLIT * peak)
    upper[:, 1] = np.minimum(upper[:, 1], SPLIT * peak)
    _grid_start(rec, start, lower, upper, use)
    state = _refine(rec, start, lower, upper, use)
    better = use[:, 1] & (state.rss[:, 1] < HALF_FREQUENCY_GAIN * state.rss[:, 0]
                          - ROUND_OFF * rec.total)
    chosen = better.astype(int)
    rows = np.arange(peak.size)
    frequency = state.f[rows, chosen]
    beta = np.zeros((peak.size, 5, rec.values.shape[2]))
    rss = np.zeros(peak.size)
    base = state.evaluated_at[rows, chosen]
    taylor = np.flatnonzero(np.isfinite(base))
    if taylor.size:
        sums = _Sums(*(getattr(state.sums, name)[taylor, chosen[taylor]] for name in SUMS))
        a, b = sums.at(2 * math.pi * (frequency[taylor] - base[taylor]))
        beta[taylor] = np.linalg.solve(a, b)
        rss[taylor] = rec.total[taylor] - _trace(b, beta[taylor])
    direct = np.flatnonzero(~np.isfinite(base))
    if direct.size:
        beta[direct], rss[direct] = _solve(rec.rows(direct), frequency[direct])
    return (frequency, *_finish(rec, frequency, beta, rss))
