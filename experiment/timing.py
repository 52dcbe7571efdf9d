"""Frame timing: durations in whole frames, onsets from flip time stamps, dropped frames counted.

A display that waits for the vertical blank makes every flip last one refresh interval; the flips'
time stamps then tell whether a frame was late (a dropped frame). A virtual display (Xvfb) returns
from a flip at once, about 1000 times a second; there :class:`FramePacer` waits on the clock until
each frame's scheduled time, so that 7 s is still 7 s and the frame count still means something.

:func:`choose_pacing` decides from a measurement of the flips which of the two applies. Nothing here
imports PsychoPy: the flip and the clock are passed in, so the logic is tested with fake flips.
"""

from __future__ import annotations

import logging
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

logger = logging.getLogger(__name__)

NO_WAIT_FRACTION = 0.5
"""Flips faster than this fraction of the nominal refresh interval do not wait for the blank."""

MIN_REAL_INTERVAL_S = 0.0015
"""Regular flips slower than this are taken for a real display even if faster than expected."""

RATE_MISMATCH_WARNING = 0.05
"""Warn when the measured refresh rate differs from the settings by more than this fraction."""


@dataclass(frozen=True)
class Pacing:
    """How frames are timed in a session."""

    period_s: float
    pace_to_clock: bool
    measured_interval_s: float

    @property
    def refresh_hz(self) -> float:
        return 1.0 / self.period_s

    def describe(self) -> str:
        how = ("paced to the clock (flips do not wait for the vertical blank)" if self.pace_to_clock
               else "locked to the display's vertical blank")
        return (f"{self.refresh_hz:.2f} Hz frames, {how}; measured flip interval "
                f"{1000 * self.measured_interval_s:.3f} ms")

    def as_dict(self) -> dict:
        return {"refresh_hz": self.refresh_hz, "frame_period_s": self.period_s,
                "pace_to_clock": self.pace_to_clock,
                "measured_flip_interval_s": self.measured_interval_s}


def measure_flip_intervals(flip: Callable[[], float], n_flips: int = 60,
                           n_warmup: int = 10) -> list[float]:
    """Intervals between the time stamps of ``n_flips + 1`` consecutive flips, in seconds."""
    for _ in range(n_warmup):
        flip()
    stamps = [float(flip()) for _ in range(n_flips + 1)]
    return [b - a for a, b in zip(stamps, stamps[1:])]


def flips_wait(intervals: list[float], nominal_hz: float) -> bool:
    """Whether measured flips wait for a vertical blank.

    They do if they take at least half the nominal refresh interval, or if they are regular
    (interquartile range under 20% of the median) and slower than 1.5 ms: a fast real display
    (e.g. 144 Hz with settings of 60 Hz). Flips of a virtual display take a millisecond or so, or
    come irregularly when the machine is busy.
    """
    median = statistics.median(intervals)
    if median >= NO_WAIT_FRACTION / nominal_hz:
        return True
    quartiles = statistics.quantiles(intervals, n=4)
    return median >= MIN_REAL_INTERVAL_S and (quartiles[2] - quartiles[0]) < 0.2 * median


def choose_pacing(intervals: list[float], nominal_hz: float, mode: str = "auto", *,
                  virtual: bool = False) -> Pacing:
    """Frame period and pacing from measured flip intervals.

    Parameters
    ----------
    intervals : list of float
        From :func:`measure_flip_intervals`.
    nominal_hz : float
        The refresh rate of the settings; the frame rate when pacing to the clock.
    mode : {'auto', 'clock', 'vsync'}
        'auto' paces to the clock when the flips do not wait (:func:`flips_wait`), or when the
        display is ``virtual``.
    virtual : bool
        The OpenGL renderer is a software or virtual one (:func:`is_virtual_display`), whose flips
        never wait for a vertical blank. 'auto' then paces to the clock whatever the measurement
        says: on a busy machine a virtual display's flips can take 8 ms or more (Xvfb with a
        dozen processes on two cores), which the measurement alone would take for a 120 Hz
        display that waits, and the frames would then not be paced at all.
    """
    nominal = 1.0 / nominal_hz
    measured = statistics.median(intervals)
    if mode == "clock" or (mode == "auto" and (virtual or not flips_wait(intervals, nominal_hz))):
        return Pacing(nominal, True, measured)
    if abs(measured - nominal) > RATE_MISMATCH_WARNING * nominal:
        logger.warning("The display refreshes at %.2f Hz, but the settings say %.2f Hz "
                       "('monitor.refresh_hz'); frames are timed at the measured rate.",
                       1.0 / measured, nominal_hz)
    return Pacing(measured, False, measured)


VIRTUAL_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer", "svga3d", "virgl",
                     "microsoft basic render", "apple software renderer")
"""Words of OpenGL renderer names of software rendering or virtual GPUs: Xvfb, virtual machines,
remote desktops. Flips there never wait for a vertical blank, and that is expected."""


def is_virtual_display(renderer: str) -> bool:
    """Whether an OpenGL renderer name (``GL_RENDERER``) is a software or virtual one, e.g.
    ``'llvmpipe (LLVM 15.0.6, 256 bits)'`` under Xvfb."""
    name = renderer.lower()
    return any(word in name for word in VIRTUAL_RENDERERS)


def clock_pacing_warning(pacing: Pacing, mode: str, renderer: str) -> str | None:
    """The warning for a real display whose flips do not wait for the vertical blank, or None.

    ``mode`` is the setting ``timing.pacing``: only 'auto' falls back to the clock silently, so only
    then is there something to warn about; on a virtual display (:func:`is_virtual_display`)
    pacing to the clock is expected.
    """
    if mode != "auto" or not pacing.pace_to_clock or is_virtual_display(renderer):
        return None
    return (f"The display's flips do not wait for the vertical blank (a flip takes "
            f"{1000 * pacing.measured_interval_s:.2f} ms; the frame interval is "
            f"{1000 * pacing.period_s:.2f} ms) on a real graphics card ({renderer}): vsync is off. "
            f"Frames are paced to the clock at {pacing.refresh_hz:.2f} Hz, so they are not locked "
            "to the screen's refresh and the walker can tear or judder. Turn on vertical sync in "
            "the graphics driver's settings for a study; to run with clock pacing anyway, set "
            "'timing.pacing' = \"clock\".")


def n_frames_for(duration_s: float, period_s: float) -> int:
    """Whole frames closest to a duration (at least one)."""
    return max(1, int(round(duration_s / period_s)))


class FramePacer:
    """Flips one frame after another and keeps count of frames and dropped frames.

    :meth:`start` flips frame 0 of a sequence (e.g. the stimulus onset); each :meth:`flip` aims at
    the next frame. A flip whose time stamp comes more than half an interval late has landed on a
    later frame: the frames in between count as dropped, and :attr:`index` moves on accordingly.
    :attr:`longest_s` is the longest interval between two flips of the sequence.

    Parameters
    ----------
    flip : callable
        Shows the drawn frame and returns its time stamp (PsychoPy's ``win.flip``).
    pacing : Pacing
    clock : callable
        The clock of the time stamps.
    sleep : callable
        ``time.sleep``, or a fake in tests.
    """

    def __init__(self, flip: Callable[[], float], pacing: Pacing, clock: Callable[[], float],
                 sleep: Callable[[float], None] = time.sleep):
        self._flip = flip
        self.pacing = pacing
        self.period_s = pacing.period_s
        self._clock = clock
        self._sleep = sleep
        self.origin_s = self.last_s = float("nan")
        self.index = 0
        self.n_flips = 0
        self.n_dropped = 0
        self.longest_s = 0.0

    def start(self, not_before_s: float | None = None) -> float:
        """Flip frame 0 of a new sequence (when pacing: not before ``not_before_s``)."""
        if self.pacing.pace_to_clock and not_before_s is not None:
            self.wait_until(not_before_s)
        called = self._clock()
        stamp = float(self._flip())
        # Paced frames are scheduled from the moment the flips are called, so that the flip's own
        # latency (drawing, swapping) shifts onset and offset alike. A first flip that took longer
        # than a flip takes (the machine was busy) has shown frame 0 late: the schedule starts
        # from when it appeared, less a flip's usual latency, so the stall delays the whole
        # display instead of shortening it.
        self.origin_s = (max(called, stamp - self.pacing.measured_interval_s)
                         if self.pacing.pace_to_clock else stamp)
        self.last_s = stamp
        self.index, self.n_flips, self.n_dropped, self.longest_s = 0, 1, 0, 0.0
        return stamp

    def flip(self) -> float:
        """Flip the next frame of the sequence; returns its time stamp."""
        if self.pacing.pace_to_clock:
            self.wait_until(self.origin_s + (self.index + 1) * self.period_s)
        stamp = float(self._flip())
        steps = max(1, int(round((stamp - self.last_s) / self.period_s)))
        self.n_dropped += steps - 1
        self.index += steps
        self.longest_s = max(self.longest_s, stamp - self.last_s)
        self.last_s = stamp
        self.n_flips += 1
        return stamp

    def wait_until(self, target_s: float) -> None:
        """Sleep, then spin for the last millisecond, until the clock reaches ``target_s``."""
        while True:
            remaining = target_s - self._clock()
            if remaining <= 0:
                return
            if remaining > 0.002:
                self._sleep(remaining - 0.001)
            else:
                self._sleep(0)
