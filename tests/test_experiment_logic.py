"""The window-free parts of a trial: buttons and presses, frame pacing, the walker figure, the
session plan and the simulated observer."""

from __future__ import annotations

import logging
import math
import re

import numpy as np
import pandas as pd
import pytest

from experiment.formats import Scale, ScheduleRow
from experiment.observer import SimulatedObserver, TraitError, read_traits
from experiment.plan import plan_session
from experiment.responses import ButtonRow, Press, ResponseCollector, trial_finished
from experiment.settings import load_settings, replace_settings
from experiment.stimulus import WalkerFigure, walker_height_mm
from experiment.timing import (
    FramePacer,
    Pacing,
    choose_pacing,
    flips_wait,
    measure_flip_intervals,
    n_frames_for,
)
from stimuli.linear import fit_walker
from stimuli.skeleton import JOINT_INDEX
from stimuli.testing import example_coefficients, example_walker_set
from stimuli.vector import make_vector

ROW = ButtonRow(6, width_deg=3.0, height_deg=1.4, gap_deg=0.5, y_deg=6.0)


# ----------------------------------------------------------------------------------------------
# Buttons and presses

def test_button_centres_are_symmetric_and_evenly_spaced():
    xs = [ROW.centre(k)[0] for k in range(1, 7)]
    assert xs == pytest.approx([-8.75, -5.25, -1.75, 1.75, 5.25, 8.75])
    assert all(ROW.centre(k)[1] == 6.0 for k in range(1, 7))
    with pytest.raises(ValueError, match=r"Button number must lie in \[1, 6\], but got 7"):
        ROW.centre(7)


def test_button_at_hits_buttons_and_misses_gaps():
    for k in range(1, 7):
        x, y = ROW.centre(k)
        assert ROW.button_at(x, y) == k
        assert ROW.button_at(x + 1.49, y + 0.69) == k
    assert ROW.button_at(0.0, 6.0) is None          # the gap between buttons 3 and 4
    assert ROW.button_at(-8.75, 6.8) is None        # above the row
    assert ROW.button_at(0.0, 0.0) is None          # on the walker


def test_collector_rules():
    c = ResponseCollector(ROW)
    assert not c.add(Press(0.5, *ROW.centre(2)))    # before any trial
    c.open(10.0)
    assert not c.add(Press(9.99, *ROW.centre(2)))   # began before onset: stale
    assert c.choice is None and c.n_clicks == 0
    assert not c.add(Press(10.5, 0.0, 0.0))         # not on a button
    assert c.add(Press(11.0, *ROW.centre(2)))
    assert c.choice == 2 and c.rt_s == pytest.approx(1.0)
    assert c.add(Press(12.5, *ROW.centre(5)))       # a later click changes the choice
    assert c.choice == 5 and c.rt_s == pytest.approx(2.5)
    assert not c.add(Press(13.0, *ROW.centre(5)))   # the same button again keeps the rt
    assert c.rt_s == pytest.approx(2.5) and c.n_clicks == 3
    assert c.history == [(1.0, 2), (2.5, 5), (3.0, 5)]
    c.open(20.0)
    assert c.choice is None and c.rt_s is None and c.n_clicks == 0


def test_trial_finished():
    c = ResponseCollector(ROW)
    c.open(0.0)
    assert not trial_finished(c, 6.9, 7.0, math.inf)   # display still on
    assert not trial_finished(c, 8.0, 7.0, math.inf)   # no choice: the buttons stay
    assert trial_finished(c, 10.0, 7.0, 10.0)          # response timeout
    c.add(Press(3.0, *ROW.centre(1)))
    assert not trial_finished(c, 6.9, 7.0, math.inf)   # a choice does not cut the display short
    assert trial_finished(c, 7.0, 7.0, math.inf)


# ----------------------------------------------------------------------------------------------
# Frame pacing with fake flips and a fake clock

class FakeDisplay:
    """A clock and a flip: ``vsync`` flips wait for the next refresh; otherwise they take 0.7 ms.

    ``late`` lists the flip numbers whose drawing overruns by one refresh (a dropped frame)."""

    def __init__(self, refresh_hz=60.0, vsync=True, late=()):
        self.t = 100.0
        self.period = 1.0 / refresh_hz
        self.vsync = vsync
        self.late = set(late)
        self.n = 0

    def clock(self):
        return self.t

    def sleep(self, seconds):
        self.t += max(seconds, 1e-5)

    def flip(self):
        self.n += 1
        if self.vsync:
            extra = self.period if self.n in self.late else 0.0
            self.t = (math.floor(self.t / self.period + 1e-9) + 1) * self.period + extra
        else:
            self.t += 0.0007 + (self.period if self.n in self.late else 0.0)
        return self.t


def _present(display, pacing, n_frames):
    pacer = FramePacer(display.flip, pacing, display.clock, display.sleep)
    onset = pacer.start()
    while pacer.index + 1 < n_frames:
        pacer.flip()
    shown = pacer.n_flips
    offset = pacer.flip()
    return offset - onset, shown, pacer.n_dropped


def test_choose_pacing():
    rng = np.random.default_rng(0)
    virtual = list(0.0009 + 0.0003 * rng.random(60))      # Xvfb: about 1000 flips per second
    fast = choose_pacing(virtual, 60.0)
    assert fast.pace_to_clock and fast.period_s == pytest.approx(1 / 60)
    real = choose_pacing([1 / 59.94] * 60, 60.0)
    assert not real.pace_to_clock and real.refresh_hz == pytest.approx(59.94)
    assert choose_pacing([1 / 60] * 60, 60.0, "clock").pace_to_clock
    assert not choose_pacing(virtual, 60.0, "vsync").pace_to_clock


def test_a_virtual_display_is_paced_to_the_clock_however_slow_its_flips():
    """Xvfb's flips on a busy machine: regular 9 ms flips, which the measurement alone takes for
    a display that waits (and the frames would not be paced at all). Measured with 7 busy
    processes on 2 cores: medians of 2.5 to 8.1 ms."""
    busy = [0.009] * 60
    assert flips_wait(busy, 60.0) and not choose_pacing(busy, 60.0).pace_to_clock
    pacing = choose_pacing(busy, 60.0, virtual=True)
    assert pacing.pace_to_clock and pacing.period_s == pytest.approx(1 / 60)
    assert not choose_pacing(busy, 60.0, "vsync", virtual=True).pace_to_clock  # forced stays


def test_fast_real_and_busy_virtual_displays():
    rng = np.random.default_rng(1)
    assert flips_wait([1 / 144 + 1e-5 * rng.standard_normal() for _ in range(60)], 60.0)
    assert not flips_wait(list(0.001 + 0.004 * rng.random(60)), 60.0)   # busy Xvfb: irregular
    assert not flips_wait([0.0008] * 60, 60.0)


def test_rate_mismatch_is_logged(caplog):
    with caplog.at_level(logging.WARNING, logger="experiment.timing"):
        pacing = choose_pacing([1 / 144] * 60, 60.0)
    assert not pacing.pace_to_clock and pacing.refresh_hz == pytest.approx(144)
    assert "refreshes at 144.00 Hz, but the settings say 60.00 Hz" in caplog.text


def test_measure_flip_intervals():
    display = FakeDisplay(120.0)
    intervals = measure_flip_intervals(display.flip, n_flips=30)
    assert len(intervals) == 30 and intervals == pytest.approx([1 / 120] * 30)


@pytest.mark.parametrize("refresh_hz", [60.0, 120.0, 240.0])
def test_vsync_display_shows_whole_frames(refresh_hz):
    display = FakeDisplay(refresh_hz)
    n = n_frames_for(7.0, 1 / refresh_hz)
    duration, shown, dropped = _present(display, Pacing(1 / refresh_hz, False, 1 / refresh_hz), n)
    assert n == round(7 * refresh_hz)
    assert duration == pytest.approx(7.0, abs=1e-9) and shown == n and dropped == 0


def test_dropped_frames_are_counted_and_the_duration_kept():
    display = FakeDisplay(60.0, late=(10, 200))
    duration, shown, dropped = _present(display, Pacing(1 / 60, False, 1 / 60), 420)
    assert dropped == 2 and shown == 418
    assert duration == pytest.approx(7.0, abs=1e-9)


def test_flips_that_do_not_wait_are_paced_to_the_clock():
    display = FakeDisplay(60.0, vsync=False)
    duration, shown, dropped = _present(display, Pacing(1 / 60, True, 0.0007), 420)
    assert shown == 420 and dropped == 0
    assert abs(duration - 7.0) < 1 / 60
    assert duration == pytest.approx(7.0, abs=0.001)


def test_a_stall_while_pacing_counts_as_dropped():
    display = FakeDisplay(60.0, vsync=False, late=(50,))
    duration, shown, dropped = _present(display, Pacing(1 / 60, True, 0.0007), 420)
    assert dropped == 1 and shown == 419
    assert duration == pytest.approx(7.0, abs=0.001)


def test_a_late_onset_flip_while_pacing_delays_the_display_instead_of_shortening_it():
    """The first flip (the onset) stalls for a frame, as under load: the walker appears late, and
    still lasts its 7 s with none of its frames lost (it was 1 frame short)."""
    display = FakeDisplay(60.0, vsync=False, late=(1,))
    duration, shown, dropped = _present(display, Pacing(1 / 60, True, 0.0007), 420)
    assert shown == 420 and dropped == 0
    assert duration == pytest.approx(7.0, abs=0.001)
    stalled = FakeDisplay(60.0, vsync=False, late=(1,))
    stalled.period = 0.1  # the onset flip takes 100 ms
    duration, shown, dropped = _present(stalled, Pacing(1 / 60, True, 0.0007), 420)
    assert duration == pytest.approx(7.0, abs=0.001) and (shown, dropped) == (420, 0)


# ----------------------------------------------------------------------------------------------
# The walker figure

def _vector(frequency=1.0):
    return make_vector(example_coefficients(), frequency)


def test_figure_is_height_deg_tall_and_centred():
    vector = _vector()
    figure = WalkerFigure(vector, 0.0, 0.0, height_deg=5.0)
    coefficients = example_coefficients()
    cycle = np.array([figure.positions_deg(t) for t in np.linspace(0, 1, 64, endpoint=False)])
    mean_posture = cycle.mean(axis=0)
    head, r_ankle, l_ankle = (JOINT_INDEX[j] for j in ("head", "r_ankle", "l_ankle"))
    height = mean_posture[head, 1] - 0.5 * (mean_posture[r_ankle, 1] + mean_posture[l_ankle, 1])
    assert height == pytest.approx(5.0, abs=1e-9)
    assert mean_posture[head, 1] == pytest.approx(2.5, abs=1e-9)
    assert mean_posture[JOINT_INDEX["pelvis"], 0] == pytest.approx(0.0, abs=1e-9)
    assert walker_height_mm(vector) == pytest.approx(
        coefficients[0, head, 2] - coefficients[0, r_ankle, 2])


def test_figure_loops_seamlessly_and_starts_at_its_phase():
    figure = WalkerFigure(_vector(0.9), 30.0, 0.0, 5.0)
    period = 1 / 0.9
    np.testing.assert_allclose(figure.positions_deg(0.123), figure.positions_deg(0.123 + 3 * period),
                               atol=1e-9)
    shifted = WalkerFigure(_vector(0.9), 30.0, 0.0, 5.0, start_phase_rad=math.pi / 2)
    np.testing.assert_allclose(shifted.positions_deg(0.0), figure.positions_deg(period / 4),
                               atol=1e-9)


def test_figure_uses_the_viewpoint_convention():
    # Profile (90°): walking direction +y appears toward the right of the screen.
    figure = WalkerFigure(_vector(), 90.0, 0.0, 5.0)
    coefficients = example_coefficients()
    r_ankle = JOINT_INDEX["r_ankle"]
    t0 = figure.positions_deg(0.0)[r_ankle, 0]          # right ankle furthest forward at t = 0
    half = figure.positions_deg(0.5)[r_ankle, 0]        # … and furthest back half a cycle later
    assert t0 > half and coefficients[2, r_ankle, 1] > 0
    # Frontal (0°): the walker's right (+x) is on the viewer's left.
    front = WalkerFigure(_vector(), 0.0, 0.0, 5.0).positions_deg(0.0)
    assert front[JOINT_INDEX["r_shoulder"], 0] < 0 < front[JOINT_INDEX["l_shoulder"], 0]


def test_set_scale_keeps_relative_size():
    vector = _vector()
    taller = vector.copy()
    taller[:45] *= 1.1
    figure = WalkerFigure(taller, 0.0, 0.0, 5.0, reference_height_mm=walker_height_mm(vector))
    assert figure.deg_per_mm * walker_height_mm(taller) == pytest.approx(5.5)


# ----------------------------------------------------------------------------------------------
# The session plan

def _row(seed=42, left="happy"):
    scale = Scale("happy", "sad")
    return ScheduleRow("01", scale, left, "sad" if left == "happy" else "happy", 1, 30, seed)


def test_plan_is_a_seeded_permutation():
    ids = [f"w{i:03d}" for i in range(1, 81)]
    plan = plan_session(_row(), ids)
    assert sorted(plan.walker_ids) == ids and plan.walker_ids != ids
    assert [t.trial for t in plan.trials] == list(range(1, 81))
    assert all(0 <= t.start_phase_rad < 2 * math.pi for t in plan.trials)
    assert plan_session(_row(), ids) == plan
    assert plan_session(_row(seed=43), ids).walker_ids != plan.walker_ids
    with pytest.raises(ValueError, match="at least one walker"):
        plan_session(_row(), [])


# ----------------------------------------------------------------------------------------------
# The simulated observer

@pytest.fixture
def traits_set(tmp_path):
    ws = example_walker_set(40, seed=5)
    folder = tmp_path / "set"
    folder.mkdir()
    rng = np.random.default_rng(1)
    pd.DataFrame({"walker_id": ws.ids, "happy": rng.standard_normal(40) * 2 + 1,
                  "nervous": rng.standard_normal(40)}).to_csv(folder / "latent_traits.csv",
                                                              index=False)
    return ws, folder


def test_traits_are_standardised(traits_set):
    ws, folder = traits_set
    z = read_traits(folder, ws.attributes, "latent", Scale("happy", "sad"))
    values = np.array(list(z.values()))
    assert list(z) == ws.ids
    assert values.mean() == pytest.approx(0, abs=1e-12) and values.std() == pytest.approx(1)
    weights = read_traits(folder, ws.attributes, "weight_kg", Scale("happy", "sad"))
    raw = ws.attributes["weight_kg"].to_numpy()
    assert np.corrcoef(list(weights.values()), raw)[0, 1] == pytest.approx(1.0)


@pytest.mark.parametrize("trait, scale, setup, message", [
    ("latent", Scale("happy", "sad"), "remove", "latent_traits.csv not found: the simulated "
                                                "observer's trait 'latent' needs"),
    ("latent", Scale("calm", "angry"), None, "needs the columns 'walker_id' and 'calm' (the "
                                             "first pole of the scale 'calm:angry')"),
    ("latent", Scale("happy", "sad"), "drop", "no row for the walker(s) ['w040']"),
    ("shoe_size", Scale("happy", "sad"), None, "The simulated observer's trait 'shoe_size' "
                                               "('simulated_observer.trait') is neither"),
    ("source", Scale("happy", "sad"), None,
     "column 'source': walker 'w001' has no finite numeric value"),
    ("latent", Scale("happy", "sad"), "constant", "all walkers have the same value"),
    ("latent", Scale("happy", "sad"), "inf", "column 'happy': walker 'w003' has no finite numeric "
                                             "value ('inf')"),
    ("latent", Scale("happy", "sad"), "twice", "latent_traits.csv: the walker 'w002' has two rows"),
    ("latent", Scale("happy", "sad"), "empty", "latent_traits.csv: cannot be read as a CSV file "
                                               "(No columns to parse from file)"),
    ("latent", Scale("happy", "sad"), "binary", "latent_traits.csv: cannot be read as a CSV file "
                                                "('utf-8' codec can't decode"),
    ("latent", Scale("happy", "sad"), "folder", "latent_traits.csv: cannot be read (Is a directory)"),
])
def test_trait_errors(traits_set, trait, scale, setup, message):
    ws, folder = traits_set
    path = folder / "latent_traits.csv"
    if setup == "remove":
        path.unlink()
    elif setup == "inf":
        table = pd.read_csv(path)
        table.loc[2, "happy"] = np.inf
        table.to_csv(path, index=False)
    elif setup == "twice":
        table = pd.read_csv(path)
        pd.concat([table, table.iloc[[1]]]).to_csv(path, index=False)
    elif setup == "empty":
        path.write_bytes(b"")
    elif setup == "binary":
        path.write_bytes(b"walker_id,happy\n\xff\xfe,1\n")
    elif setup == "folder":
        path.unlink()
        path.mkdir()
    elif setup == "drop":
        pd.read_csv(path).iloc[:-1].to_csv(path, index=False)
    elif setup == "constant":
        table = pd.read_csv(path)
        table["happy"] = 1.0
        table.to_csv(path, index=False)
    with pytest.raises(TraitError, match=re.escape(message)):
        read_traits(folder, ws.attributes, trait, scale)


def _observer(traits, **changes):
    settings = load_settings()
    if changes:
        settings = replace_settings(settings, simulated_observer=changes)
    return SimulatedObserver("07", traits, settings.simulated_observer, 6, 7.0)


def test_simulated_ratings_are_oriented_by_the_labels(traits_set):
    ws, folder = traits_set
    traits = read_traits(folder, ws.attributes, "latent", Scale("happy", "sad"))
    observer = _observer(traits)
    for first_on_left in (True, False):
        ratings = {w: observer.clicks(w, first_on_left, seed=3, trial=k)[-1].button
                   for k, w in enumerate(ws.ids)}
        scores = [7 - ratings[w] if first_on_left else ratings[w] for w in ws.ids]
        r = np.corrcoef(scores, [traits[w] for w in ws.ids])[0, 1]
        assert r > 0.7
        assert set(ratings.values()) <= set(range(1, 7))


def test_simulated_observer_without_noise_is_exact(traits_set):
    ws, folder = traits_set
    traits = read_traits(folder, ws.attributes, "latent", Scale("happy", "sad"))
    observer = _observer(traits, noise_sd=0.0, bias_sd=0.0, change_probability=0.0,
                         points_per_sd=1.0)
    for k, w in enumerate(ws.ids):
        expected = min(6, max(1, math.floor(3.5 + traits[w] + 0.5)))
        assert observer.clicks(w, False, seed=1, trial=k)[-1].button == expected
        assert observer.clicks(w, True, seed=1, trial=k)[-1].button == 7 - expected


def test_simulated_answers_depend_only_on_seed_and_trial(traits_set):
    ws, folder = traits_set
    traits = read_traits(folder, ws.attributes, "latent", Scale("happy", "sad"))
    a, b = _observer(traits), _observer(traits)
    assert a.bias == b.bias
    assert a.clicks("w003", True, 9, 4) == b.clicks("w003", True, 9, 4)
    assert a.clicks("w003", True, 9, 4) != a.clicks("w003", True, 9, 5)
    other = SimulatedObserver("08", traits, load_settings().simulated_observer, 6, 7.0)
    assert other.bias != a.bias


def test_reaction_times_and_changes_of_mind(traits_set):
    ws, folder = traits_set
    traits = read_traits(folder, ws.attributes, "latent", Scale("happy", "sad"))
    observer = _observer(traits, change_probability=1.0, rt_min_s=0.4, rt_median_s=1.0)
    plans = [observer.clicks(w, True, 2, k) for k, w in enumerate(ws.ids)]
    for clicks in plans:
        assert clicks[-1].time_s >= 0.4
        if clicks[-1].time_s < 7.0:
            assert len(clicks) == 2 and abs(clicks[0].button - clicks[1].button) == 1
            assert clicks[0].time_s < clicks[1].time_s
    median = np.median([c[-1].time_s for c in plans])
    assert 1.0 < median < 2.0


def test_fitted_example_walker_has_plausible_height():
    ws = example_walker_set(1, seed=2)
    assert 1400 < walker_height_mm(fit_walker(next(iter(ws))).vector) < 1700


# ----------------------------------------------------------------------------------------------
# Frame-timing summary and the clock-pacing warning

def test_frame_timing_summary_counts_and_thresholds():
    from experiment.formats.frametiming import FrameTimingSummary

    clean = FrameTimingSummary.from_trials("vsync", 60.0, [(1, 420, 0, 0.0167), (2, 420, 0, 0.0170)])
    assert (clean.n_frames_planned, clean.n_dropped, clean.worst_trial) == (840, 0, None)
    assert not clean.warrants_warning
    assert clean.describe() == ("Frame timing: 0 of 840 frames dropped (0.00%), longest frame "
                                "17.0 ms, no trial over 5% dropped; 60.00 Hz, locked to the "
                                "vertical blank.")
    # 5 of 420 in one trial and none elsewhere: 0.6% of the session, no trial over 5%.
    mild = FrameTimingSummary.from_trials("clock", 60.0, [(1, 415, 5, 0.1), (2, 420, 0, 0.02)])
    assert mild.worst_trial == 1 and mild.worst_dropped_fraction == pytest.approx(5 / 420)
    assert not mild.warrants_warning
    # 22 of 420 frames (5.2%) in one trial of ten: warned although the session loses 0.5%.
    trials = [(k, 420, 0, 0.017) for k in range(1, 10)] + [(10, 398, 22, 0.2)]
    bad = FrameTimingSummary.from_trials("clock", 60.0, trials)
    assert bad.dropped_fraction == pytest.approx(22 / 4200) and bad.n_trials_over == 1
    assert bad.warrants_warning
    assert bad.describe() == (
        "Warning: frames were dropped: 22 of 4,200 frames dropped (0.52%), longest frame 200.0 "
        "ms, 1 trial(s) over 5% dropped, the worst trial 10 with 5.2%; 60.00 Hz, paced to the "
        "clock. The walker's motion was not smooth in those trials; check the computer's load "
        "and the display settings.")
    # More than 1% of the session, spread thinly: warned too.
    spread = FrameTimingSummary.from_trials("clock", 60.0, [(k, 415, 5, 0.03) for k in range(4)])
    assert spread.n_trials_over == 0 and spread.warrants_warning
    assert bad.to_dict()["n_trials_over"] == 1
    assert FrameTimingSummary.from_dict(bad.to_dict()) == bad
    with pytest.raises(ValueError, match=r"'frame_timing.n_dropped' is '3', not a number"):
        FrameTimingSummary.from_dict({**bad.to_dict(), "n_dropped": "3"})
    with pytest.raises(ValueError, match=r"'frame_timing' has no 'pacing'"):
        FrameTimingSummary.from_dict({k: v for k, v in bad.to_dict().items() if k != "pacing"})
    assert FrameTimingSummary.from_trials("virtual", 60.0, []).dropped_fraction == 0.0


@pytest.mark.parametrize("renderer, virtual", [
    ("llvmpipe (LLVM 15.0.6, 256 bits)", True),
    ("softpipe", True),
    ("SVGA3D; build: RELEASE;  LLVM;", True),
    ("virgl (Mesa 23)", True),
    ("NVIDIA GeForce RTX 3060/PCIe/SSE2", False),
    ("AMD Radeon RX 6600 (radeonsi, navi23, LLVM 15.0.6, DRM 3.49)", False),
    ("Mesa Intel(R) UHD Graphics 630 (CFL GT2)", False),
])
def test_virtual_displays_are_recognised_by_their_renderer(renderer, virtual):
    from experiment.timing import clock_pacing_warning, is_virtual_display

    assert is_virtual_display(renderer) is virtual
    clock = Pacing(1 / 60, True, 0.0008)
    warning = clock_pacing_warning(clock, "auto", renderer)
    assert (warning is None) is virtual
    if not virtual:
        assert warning.startswith("The display's flips do not wait for the vertical blank (a "
                                  "flip takes 0.80 ms; the frame interval is 16.67 ms) on a real "
                                  f"graphics card ({renderer}): vsync is off.")
        assert warning.endswith("set 'timing.pacing' = \"clock\".")
    # Locked to the blank, or clock pacing asked for: nothing to warn about.
    assert clock_pacing_warning(Pacing(1 / 60, False, 1 / 60), "auto", renderer) is None
    assert clock_pacing_warning(clock, "clock", renderer) is None
