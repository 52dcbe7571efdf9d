"""The batched linearisation against the first version's (tests/linear_reference.py, a bounded
Brent search per walker): the same ω to 1e-7 relative and the same coefficients to 1e-4 mm."""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from linear_reference import reference_coefficients, reference_frequency, residual_ss

from stimuli import fourierfit
from stimuli.importers import import_walk
from stimuli.linear import estimate_frequency, fit_walker, fit_walkers
from stimuli.testing import example_coefficients, make_recording, random_coefficients
from stimuli.walkerset import Walker, read_walker_set, write_walker_set

CMU = Path(__file__).parent / "data" / "cmu"
RTOL_OMEGA = 1e-7
ATOL_MM = 1e-4


def _assert_as_reference(walkers: list[Walker]) -> None:
    """ω to 1e-7 relative of the reference's; the coefficients to 1e-4 mm of the reference's with its
    search run to convergence (at its own tolerance, 1e-7 of ω, the search error alone moves them by
    up to about 2e-4 mm); and at the same ω the coefficients to 1e-7 mm."""
    fitted = fit_walkers(walkers, align=False)
    for walker, lw in zip(walkers, fitted):
        want = reference_frequency(walker.time_s, walker.positions)
        assert lw.frequency_hz == pytest.approx(want, rel=RTOL_OMEGA), walker.walker_id
        converged = reference_frequency(walker.time_s, walker.positions, xatol=1e-11)
        coefficients, power = reference_coefficients(walker.time_s, walker.positions, converged)
        np.testing.assert_allclose(lw.coefficients, coefficients, rtol=0, atol=ATOL_MM,
                                   err_msg=walker.walker_id)
        assert lw.residual_power == pytest.approx(power, rel=1e-6, abs=1e-12)
        same = fit_walker(walker, frequency_hz=want, align=False)
        coefficients, _ = reference_coefficients(walker.time_s, walker.positions, want)
        np.testing.assert_allclose(same.coefficients, coefficients, rtol=0, atol=1e-7)


def _planted(rng: np.random.Generator, n: int, *, bounce: bool = False,
             cycles: tuple[float, ...] = (2, 2.5, 3, 5, 10)) -> list[Walker]:
    walkers = []
    for i in range(n):
        c = random_coefficients(rng)
        if bounce:  # the vertical bounce at 2ω dominates the spectrum
            c[1:3] *= 0.05
            c[4, :, 2] = -150.0
        walkers.append(make_recording(
            c, rng.uniform(0.6, 1.6), float(rng.choice(cycles)),
            rate_hz=float(rng.choice([60, 100, 120, 240])), start_phase=rng.uniform(0, 2 * np.pi),
            noise_mm=float(rng.choice([0.5, 1.0, 5.0])), rng=rng, walker_id=f"w{i:03d}"))
    return walkers


def test_planted_walkers_are_fitted_as_the_reference_does():
    _assert_as_reference(_planted(np.random.default_rng(11), 60))


def test_long_walks_are_fitted_as_the_reference_does():
    _assert_as_reference(_planted(np.random.default_rng(17), 10, cycles=(20, 40)))


def test_the_half_frequency_rule_is_the_reference_rule():
    _assert_as_reference(_planted(np.random.default_rng(12), 20, bounce=True))


def test_uneven_sampling_is_fitted_as_the_reference_does():
    rng = np.random.default_rng(13)
    walkers = []
    for i, walker in enumerate(_planted(rng, 8)):
        keep = np.sort(rng.choice(walker.n_frames, size=walker.n_frames * 3 // 4, replace=False))
        walkers.append(Walker(f"u{i}", walker.time_s[keep], walker.positions[keep]))
    _assert_as_reference(walkers)


def test_cmu_walks_are_fitted_as_the_reference_does():
    walks = [("bvh", CMU / "02_01.bvh"), ("bvh", CMU / "08_02.bvh"), ("amc", CMU / "35_01.amc")]
    walkers = [import_walk(fmt, path)[0] for fmt, path in walks]
    _assert_as_reference(walkers)
    for walker in walkers:  # the importers' own estimate on the raw walk is the new one too
        assert estimate_frequency(walker.time_s, walker.positions) == pytest.approx(
            reference_frequency(walker.time_s, walker.positions), rel=RTOL_OMEGA)


@pytest.mark.slow
def test_the_default_population_is_fitted_as_the_reference_does(default_set):
    _assert_as_reference(list(default_set))


def test_a_noiseless_walk_without_second_harmonic_keeps_its_fundamental():
    """Both candidates fit such a walk perfectly; the peak (the planted frequency) is kept, where
    the first version's choice depended on round-off."""
    c = example_coefficients()
    c[3:] = 0.0
    for frequency, cycles in ((0.85, 2.0), (1.3, 10.0), (1.5, 20.0)):
        walker = make_recording(c, frequency, cycles, start_phase=1.0)
        assert fit_walker(walker).frequency_hz == pytest.approx(frequency, rel=1e-9)


def test_short_walks_get_the_lower_residual():
    """Under two cycles the bin searched is wide and the first version's Brent search sometimes
    ended in a worse local minimum; the new estimate's residual is never larger."""
    rng = np.random.default_rng(14)
    better = 0
    for _ in range(30):
        walker = make_recording(random_coefficients(rng), rng.uniform(0.6, 1.6),
                                rng.uniform(1.2, 1.9), start_phase=rng.uniform(0, 2 * np.pi),
                                noise_mm=1.0, rng=rng)
        values = walker.positions.reshape(walker.n_frames, -1)
        ours = estimate_frequency(walker.time_s, values)
        theirs = reference_frequency(walker.time_s, values)
        rss_ours = residual_ss(walker.time_s, values, 2 * math.pi * ours)
        rss_theirs = residual_ss(walker.time_s, values, 2 * math.pi * theirs)
        assert rss_ours <= rss_theirs * (1 + 1e-9)
        better += rss_ours < rss_theirs * (1 - 1e-3)
    assert better > 0  # the case exists among these walks


def test_chunks_give_the_same_fit():
    walkers = _planted(np.random.default_rng(15), 23)
    whole = fit_walkers(walkers, chunk_size=64)
    for size in (1, 5):
        part = fit_walkers(walkers, chunk_size=size)
        assert [lw.walker_id for lw in part] == [w.walker_id for w in walkers]
        np.testing.assert_allclose([lw.frequency_hz for lw in part],
                                   [lw.frequency_hz for lw in whole], rtol=1e-10)
        np.testing.assert_allclose(np.array([lw.coefficients for lw in part]),
                                   np.array([lw.coefficients for lw in whole]), atol=1e-8)
    one = fit_walker(walkers[3])
    assert one.frequency_hz == pytest.approx(whole[3].frequency_hz, rel=1e-10)


def test_a_set_read_lazily_is_fitted_like_one_in_memory(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    lazy = read_walker_set(folder, lazy=True)
    eager = read_walker_set(folder)
    a, b = fit_walkers(lazy, chunk_size=3), fit_walkers(eager)
    np.testing.assert_allclose([x.vector for x in a], [x.vector for x in b], rtol=1e-10, atol=1e-9)


def test_a_bad_walker_is_named_wherever_it_is(small_set):
    walkers = list(small_set)
    walkers.insert(5, Walker("still", np.arange(240) / 120, np.full((240, 15, 3), 100.0)))
    with pytest.raises(ValueError, match="Walker 'still' does not move"):
        fit_walkers(walkers, chunk_size=4)
    short = make_recording(example_coefficients(), 1.0, 0.6, walker_id="short")
    with pytest.raises(ValueError, match=r"Walker 'short': the recording .* holds 0\.\d+ gait"):
        fit_walkers([*walkers[:5], short])


def test_few_cycles_are_summarised_once(caplog):
    rng = np.random.default_rng(16)
    short = [make_recording(random_coefficients(rng), 1.0, 1.5, noise_mm=1.0, rng=rng,
                            walker_id=f"s{i}") for i in range(7)]
    whole = [make_recording(random_coefficients(rng), 1.0, 2.0, noise_mm=1.0, rng=rng,
                            walker_id=f"t{i}") for i in range(5)]
    with caplog.at_level(logging.WARNING, logger="stimuli.linear"):
        fit_walkers(short + whole, chunk_size=4)
    records = [r for r in caplog.records if "gait cycles" in r.getMessage()]
    assert len(records) == 1
    message = records[0].getMessage()
    assert message.startswith("7 of 12 walkers ('s0', 's1', 's2', 's3', 's4' and 2 more)")
    assert "1.50" in message and "fewer than 2" in message
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="stimuli.linear"):
        fit_walkers(whole)  # two whole cycles, the importers' minimum, are not warned about
    assert not caplog.records


def test_cycle_counts_are_rounded_down_in_the_messages(caplog):
    """A walk just under a threshold is never shown as holding it: 1.948 cycles are warned about
    as '1.94' (under the 1.95 warned below), 0.998 refused as '0.99' (under the 1 needed)."""
    few = make_recording(example_coefficients(), 1.0, 1.948, rate_hz=1000, walker_id="few")
    with caplog.at_level(logging.WARNING, logger="stimuli.linear"):
        fitted = fit_walker(few)
    assert 1.945 < fitted.n_cycles < 1.95
    message = next(r.getMessage() for r in caplog.records if "gait cycles" in r.getMessage())
    assert message.startswith("Walker 'few': only 1.94 gait cycles;"), message
    short = make_recording(example_coefficients(), 1.0, 0.998, rate_hz=1000, walker_id="short")
    with pytest.raises(ValueError, match=r"holds 0\.99 gait cycles at 1\.000 Hz; at least 1 is "
                                         r"needed"):
        fit_walker(short)


def test_the_fit_does_not_depend_on_memory_layout_or_blas_threads(small_set):
    """Bit for bit: a trajectory read from a file is column-ordered, a copy row-ordered; the
    space's checksum hashes the fitted numbers' bytes."""
    from threadpoolctl import threadpool_limits

    walkers = list(small_set)
    fortran = []  # as pandas gives them: column by column
    for w in walkers:
        table = np.asfortranarray(np.column_stack([w.time_s, w.positions.reshape(w.n_frames, -1)]))
        fortran.append(Walker(w.walker_id, table[:, 0], table[:, 1:].reshape(-1, 15, 3)))
    assert not fortran[0].positions.reshape(fortran[0].n_frames, -1).flags["C_CONTIGUOUS"]
    want = np.array([lw.vector for lw in fit_walkers(walkers)])
    np.testing.assert_array_equal(np.array([lw.vector for lw in fit_walkers(fortran)]), want)
    with threadpool_limits(limits=2, user_api="blas"):
        np.testing.assert_array_equal(np.array([lw.vector for lw in fit_walkers(walkers)]), want)


def test_the_first_newton_step_on_blocks_of_frames_changes_nothing_but_the_cost(monkeypatch):
    """The first Newton step on sums over blocks of 4 frames (step 3 of stimuli.fourierfit) gives
    the estimates of all frames' steps to rounding level, with fewer steps on all frames."""
    rng = np.random.default_rng(21)
    walkers = [make_recording(random_coefficients(rng), rng.uniform(0.8, 1.1), 10,
                              start_phase=rng.uniform(0, 2 * np.pi), noise_mm=1.0, rng=rng)
               for _ in range(40)]
    rec = fourierfit.pack([w.time_s for w in walkers],
                          [w.positions.reshape(w.n_frames, -1) for w in walkers],
                          spectrum_top_hz=3.0)
    assert rec.block_values is not None and rec.block_values.shape[1] == rec.values.shape[1] // 4
    frames = []
    sums = fourierfit._sums

    def counted(r, rows, omega):
        frames.append(rows.size * r.values.shape[1])
        return sums(r, rows, omega)

    monkeypatch.setattr(fourierfit, "_sums", counted)
    blocks = fourierfit.fit_estimated(rec, (0.4, 3.0))
    with_blocks, frames[:] = sum(frames), []
    every = fourierfit.fit_estimated(replace(rec, block_values=None), (0.4, 3.0))
    np.testing.assert_allclose(blocks[0], every[0], rtol=1e-10)
    np.testing.assert_allclose(blocks[1], every[1], rtol=0, atol=1e-6)
    assert with_blocks <= 0.75 * sum(frames)
