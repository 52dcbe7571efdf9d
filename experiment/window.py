"""The PsychoPy window display: monitor, window, input events, text screens and trials.

Clicks are taken from the window's press *events*, not by polling the button state: a handler for
pyglet's ``on_mouse_press`` is pushed onto ``win.winHandle`` (above PsychoPy's own handlers, which
still run). PsychoPy dispatches the window's events inside every ``win.flip()``, so each press reaches
the handler within a frame, however briefly the button was held; the handler stamps it with the
clock of the flip time stamps and converts its position to degrees. A press is thus an event with a
time: one that began before a trial's onset is recognisably stale and never counts. A press delivered
right after a flip has returned came while that flip waited for the vertical blank, i.e. while the
previous frame was still on the screen; it is stamped just before that flip's time stamp, so that a
press made just before the walker appears stays before its onset (and one made during the last
stimulus frame stays within the display).

The simulated observer clicks through the same path: its clicks are posted with
``win.winHandle.dispatch_event('on_mouse_press', …)``, which pyglet queues and delivers to the same
handler at the next flip.

Escape (also by the same key handler) stops the session after the last finished trial.

Each session keeps a PsychoPy log file next to its data file (``…_beh.log``, appended at every
sitting): PsychoPy's own warnings and a line per trial (onset, frames, dropped frames, rating),
written as each trial ends. A monitor saved in PsychoPy's Monitor Center is used with ``--monitor``
(:mod:`experiment.monitor`); the settings naming a saved monitor without it gets a warning.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np
import psychopy
from psychopy import core, monitors, visual
from psychopy import logging as psychopy_logging
from psychopy.tools.monitorunittools import deg2pix, pix2deg
from pyglet.gl import gl_info
from pyglet.window import key, mouse

from stimuli import __version__
from stimuli.linear import fit_walkers
from stimuli.walkerset import WalkerSet

from .monitor import PROFILE_KEYS, MonitorProfile, read_monitor_profile
from .observer import PlannedClick
from .plan import SessionPlan, TrialPlan
from .responses import Press
from .runner import RunError, SittingPlan, TrialOutcome
from .settings import Settings, hex_to_rgb
from .stimulus import WalkerFigure, walker_height_mm
from .timing import (
    FramePacer,
    choose_pacing,
    clock_pacing_warning,
    is_virtual_display,
    measure_flip_intervals,
)
from .trial import TrialContext, TrialScreen, present_trial

logger = logging.getLogger(__name__)

FONT = "Noto Sans"
FONT_FILE = Path(psychopy.__file__).parent / "assets" / "fonts" / "NotoSans-Regular.ttf"
SIMULATED_READING_S = 0.3
"""How long a simulated observer looks at the instructions and breaks."""


def open_window(settings: Settings, profile: MonitorProfile | None = None):
    """A PsychoPy window in 'deg' units for the monitor of the settings.

    ``profile`` is the Monitor Center profile the settings' monitor came from (``--monitor``), if
    any; a refusal then says to correct the profile rather than the settings file.

    Raises
    ------
    RunError
        In full-screen mode, if the screen's size in pixels is not ``monitor.resolution_px`` (the
        degrees would be wrong).
    """
    m, screen = settings.monitor, settings.screen
    psychopy_logging.console.setLevel(psychopy_logging.ERROR)
    _warn_if_a_saved_profile_differs(settings)
    monitor = monitors.Monitor(m.name, width=m.width_cm, distance=m.distance_cm, autoLog=False)
    monitor.setSizePix(list(m.resolution_px))
    size = list(m.resolution_px if screen.full_screen else screen.window_size_px)
    win = visual.Window(size=size, fullscr=screen.full_screen, screen=screen.index,
                        monitor=monitor, units="deg", color=hex_to_rgb(settings.colours.background),
                        colorSpace="rgb", allowGUI=False, winType="pyglet", waitBlanking=True,
                        checkTiming=False, autoLog=False)
    win.mouseVisible = True
    if screen.full_screen and tuple(int(v) for v in win.size) != tuple(m.resolution_px):
        actual = tuple(int(v) for v in win.size)
        win.close()
        if profile is not None:
            raise RunError(f"The screen is {actual[0]}×{actual[1]} pixels, but the monitor "
                           f"{profile.name!r} of PsychoPy's Monitor Center (--monitor, "
                           f"{profile.path}) says {m.resolution_px[0]}×{m.resolution_px[1]}; "
                           f"correct its size in pixels to {actual[0]}×{actual[1]} in the Monitor "
                           "Center so that degrees of visual angle come out right (or "
                           "'screen.full_screen' = false to run in a window).")
        raise RunError(f"The screen is {actual[0]}×{actual[1]} pixels, but the settings "
                       f"({settings.source}) say 'monitor.resolution_px' = "
                       f"{list(m.resolution_px)}; set it to {list(actual)} so that degrees of "
                       "visual angle come out right (or 'screen.full_screen' = false to run in a "
                       "window).")
    return win


def _warn_if_a_saved_profile_differs(settings: Settings) -> None:
    """The settings' ``monitor.name`` is a saved Monitor Center profile with other values: they are
    not used (the settings' are), so say so."""
    m = settings.monitor
    if m.name not in monitors.getAllMonitors():
        return
    profile = read_monitor_profile(m.name)
    differ = [f"{words} {getattr(m, key)} instead of the profile's {getattr(profile, key)}"
              for key, words, _ in PROFILE_KEYS
              if getattr(profile, key) is not None
              and list(np.atleast_1d(getattr(profile, key))) != list(np.atleast_1d(getattr(m, key)))]
    if differ:
        logger.warning("The settings name the monitor %r, which is saved in PsychoPy's Monitor "
                       "Center, but the window uses the settings' %s. Run with --monitor %s to "
                       "use the saved profile.", m.name, "; ".join(differ), m.name)


class InputEvents:
    """Mouse presses and keys from the window's events (see the module docstring)."""

    def __init__(self, win, clock):
        self.win = win
        self.clock = clock
        self._presses: list[Press] = []
        self._stamp_s: float | None = None  # the stamp of presses delivered after a flip
        self.escape = False
        self.space = False
        self._handlers = {"on_mouse_press": self._on_mouse_press,
                          "on_key_press": self._on_key_press}
        win.winHandle.push_handlers(**self._handlers)

    def _on_mouse_press(self, x, y, button, modifiers):
        if button == mouse.LEFT:
            x_deg, y_deg = self.pyglet_to_deg(x, y)
            time_s = self.clock() if self._stamp_s is None else self._stamp_s
            self._presses.append(Press(float(time_s), x_deg, y_deg))

    def _on_key_press(self, symbol, modifiers):
        if symbol == key.ESCAPE:
            self.escape = True
        elif symbol == key.SPACE:
            self.space = True

    def dispatch_after_flip(self, flip_s: float) -> None:
        """Deliver the events that came while a flip waited; presses among them are stamped just
        before ``flip_s``, the flip's time stamp (see the module docstring)."""
        self._stamp_s = math.nextafter(flip_s, -math.inf)
        try:
            self.win.winHandle.dispatch_events()
        finally:
            self._stamp_s = None

    def take_presses(self) -> list[Press]:
        """The presses since the last call, oldest first."""
        presses, self._presses = self._presses, []
        return presses

    def pyglet_to_deg(self, x: float, y: float) -> tuple[float, float]:
        """Window pixels (pyglet: origin bottom left) to degrees from the centre."""
        width, height = self.win.size
        monitor = self.win.monitor
        return (float(pix2deg(x - width / 2, monitor)), float(pix2deg(y - height / 2, monitor)))

    def deg_to_pyglet(self, x_deg: float, y_deg: float) -> tuple[int, int]:
        """Degrees from the centre to window pixels (pyglet: origin bottom left)."""
        width, height = self.win.size
        monitor = self.win.monitor
        return (int(round(width / 2 + deg2pix(x_deg, monitor))),
                int(round(height / 2 + deg2pix(y_deg, monitor))))

    def inject_press(self, x_deg: float, y_deg: float) -> None:
        """Post a left press and release at (x, y) degrees into the window's event queue."""
        x, y = self.deg_to_pyglet(x_deg, y_deg)
        self.win.winHandle.dispatch_event("on_mouse_press", x, y, mouse.LEFT, 0)
        self.win.winHandle.dispatch_event("on_mouse_release", x, y, mouse.LEFT, 0)

    def remove(self) -> None:
        self.win.winHandle.remove_handlers(**self._handlers)


class WindowDisplay:
    """A :class:`~experiment.runner.Display` in a PsychoPy window.

    Parameters
    ----------
    settings : Settings
    walker_set : WalkerSet
        Linearised here (``stimuli.linear.fit_walkers``) for treadmill walking.
    simulated : bool
        A simulated observer answers (instructions and breaks pass by themselves).
    on_event : callable, optional
        ``on_event(name, info)`` at 'instructions', 'pause', 'blank', 'onset', 'waiting' and
        'finish'; tests use it to click at the right moments.
    win : psychopy.visual.Window, optional
        An open window to use instead of opening one (it is then not closed by :meth:`close`).
    profile : MonitorProfile, optional
        The Monitor Center profile the settings' monitor came from (``--monitor``).
    """

    mode = "window"

    def __init__(self, settings: Settings, walker_set: WalkerSet, *, simulated: bool = False,
                 on_event=None, win=None, profile: MonitorProfile | None = None):
        self.settings = settings
        self.simulated = simulated
        self.on_event = on_event or (lambda name, info: None)
        self.vectors = {lw.walker_id: lw.vector for lw in fit_walkers(walker_set)}
        heights = [walker_height_mm(v) for v in self.vectors.values()]
        self.reference_height_mm = (None if settings.stimulus.scale_each_walker
                                    else sum(heights) / len(heights))
        self._own_window = win is None
        self.win = open_window(settings, profile) if win is None else win
        self.clock = psychopy_logging.defaultClock.getTime
        self.input = InputEvents(self.win, self.clock)
        intervals = measure_flip_intervals(self.win.flip)
        self.renderer = str(gl_info.get_renderer())
        self.pacing = choose_pacing(intervals, settings.monitor.refresh_hz, settings.timing.pacing,
                                    virtual=is_virtual_display(self.renderer))
        logger.info("Display: %s; OpenGL renderer %s", self.pacing.describe(), self.renderer)
        self.pacing_warning = clock_pacing_warning(self.pacing, settings.timing.pacing,
                                                   self.renderer)
        if self.pacing_warning:
            logger.warning(self.pacing_warning)
        self.pacer = FramePacer(self._flip, self.pacing, self.clock)
        self.rushed = bool(settings.timing.rush and core.rush(True))
        if settings.timing.rush and not self.rushed:
            logger.warning("Could not raise the process priority (PsychoPy's core.rush needs the "
                           "permission to); frames may be dropped when the machine is busy.")
        self.screen: TrialScreen | None = None
        self.session: int | None = None
        """The session being run (set by :meth:`begin_session`)."""
        self._message_stim = None
        self.zero_s = 0.0
        self._log = None

    # -- Display protocol ---------------------------------------------------------------------
    def describe(self) -> dict:
        return {"mode": self.mode, **self.pacing.as_dict(), "priority_raised": self.rushed,
                "gl_renderer": self.renderer,
                "virtual_display": is_virtual_display(self.renderer),
                "window_size_px": [int(v) for v in self.win.size],
                "full_screen": bool(self.settings.screen.full_screen)}

    def instructions(self, sitting: SittingPlan) -> bool:
        r = sitting.first.row
        text = (f"{sitting.describe()} Each walker is shown as a few moving dots.\n\n"
                f"Rate how {r.scale.first} or {r.scale.second} each walker looks by clicking one "
                f"of the {self.settings.buttons.n_buttons} buttons at the top: the leftmost means "
                f"most {r.left_label}, the rightmost most {r.right_label}. You can change your "
                f"choice while the walker is shown; after it has gone, the buttons stay until you "
                f"click one.\n\nClick or press the space bar to begin.")
        return self._message("instructions", text, {"session": r.session, "text": text})

    def pause(self, finished: SessionPlan, upcoming: SessionPlan, n_sessions: int) -> bool:
        text = (f"Session {finished.row.session} of {n_sessions} is finished. Take a short "
                f"break.\n\nClick or press the space bar when you are ready for session "
                f"{upcoming.row.session}.")
        return self._message("pause", text, {"session": upcoming.row.session})

    def begin_session(self, plan: SessionPlan, log_path: Path) -> None:
        self.screen = TrialScreen(self.win, self.settings, plan.row.left_label,
                                  plan.row.right_label, FONT, self._font_files())
        self.session = plan.row.session
        self.zero_s = float(self.clock())
        self.end_session()
        self._log = psychopy_logging.LogFile(str(log_path), level=psychopy_logging.EXP,
                                             filemode="a")
        psychopy_logging.exp(f"eigenwalkers {__version__}: {plan.describe()}; "
                             f"{self.pacing.describe()}; sitting clock zero at {self.zero_s:.4f}")
        if self.pacing_warning:
            psychopy_logging.warning(self.pacing_warning)
        psychopy_logging.flush()

    def end_session(self) -> None:
        if self._log is None:
            return
        psychopy_logging.flush()
        psychopy_logging.root.removeTarget(self._log)
        self._log.stream.close()
        self._log = None

    def run_trial(self, plan: SessionPlan, trial: TrialPlan,
                  clicks: list[PlannedClick] | None) -> TrialOutcome | None:
        s = self.settings.stimulus
        figure = WalkerFigure(self.vectors[trial.walker_id], plan.row.viewpoint_deg,
                              s.elevation_deg, s.height_deg, trial.start_phase_rad,
                              self.reference_height_mm)
        context = TrialContext(self.pacer, self.screen, self.input.take_presses,
                               lambda: self.input.escape, self._inject_button, self.clock,
                               self._event)
        outcome = present_trial(context, self.settings, figure, trial.trial, clicks)
        if outcome is None:
            psychopy_logging.exp(f"trial {trial.trial}: Escape, the session stops")
            psychopy_logging.flush()
            return None
        psychopy_logging.data(
            f"trial {trial.trial} walker {trial.walker_id}: onset {outcome.stim_onset_s:.4f}, "
            f"shown {outcome.stim_duration_s:.4f} s, {outcome.n_frames} frames, "
            f"{outcome.n_dropped} dropped, longest frame {1000 * outcome.longest_frame_s:.1f} ms, "
            f"rating {outcome.rating}, "
            f"rt {'none' if outcome.rt_s is None else f'{outcome.rt_s:.4f}'} s")
        psychopy_logging.flush()
        return dataclasses.replace(outcome, stim_onset_s=outcome.stim_onset_s - self.zero_s)

    def finish(self) -> None:
        self._message("finish", "Thank you! All sessions are finished.", {},
                      wait_s=SIMULATED_READING_S if self.simulated else 2.0)

    def close(self) -> None:
        self.end_session()
        if self.rushed:
            core.rush(False)
        self.input.remove()
        if self._own_window:
            self.win.close()

    def screenshot(self, chosen: int | None = None):
        """The trial screen as it is drawn now (buttons and dots), as a PIL image.

        Draws into the back buffer, reads it and clears it again, so the next frame is unaffected;
        call it from an ``on_event`` hook during a trial.
        """
        self.screen.draw(chosen, dots=True)
        image = self.win.getMovieFrame(buffer="back")
        self.win.movieFrames.clear()
        self.win.clearBuffer()
        return image

    def message_screenshot(self):
        """The message being shown (instructions, break), as a PIL image; from an ``on_event``
        hook. Drawn again into the back buffer and read, as :meth:`screenshot` (reading the
        front buffer gives black under Xvfb)."""
        self._message_stim.draw()
        image = self.win.getMovieFrame(buffer="back")
        self.win.movieFrames.clear()
        self.win.clearBuffer()
        return image

    # -- helpers ------------------------------------------------------------------------------
    def _flip(self) -> float:
        """Flip, then deliver the input events that came while the flip waited.

        PsychoPy dispatches the window's events before the buffer swap, and the swap waits for the
        vertical blank: a press made during that wait would reach the handler only at the next
        flip, which after the last frame of a trial is already the next trial (where it is
        stale). Dispatching again once the flip has returned delivers it within the frame it was
        made in, stamped as made before this flip's frame appeared.
        """
        stamp = self.win.flip()
        self.input.dispatch_after_flip(float(stamp))
        return stamp

    def _font_files(self) -> list[str]:
        return [str(FONT_FILE)] if FONT_FILE.exists() else []

    def _event(self, name: str, info: dict) -> None:
        self.on_event(name, {**info, "display": self})

    def _inject_button(self, button: int) -> None:
        self.input.inject_press(*self.screen.row.centre(button))

    def _message(self, name: str, text: str, info: dict, wait_s: float | None = None) -> bool:
        """Show a text until a click or the space bar (or ``wait_s``); False on Escape."""
        stim = visual.TextStim(self.win, text=text, units="deg", height=0.7, wrapWidth=26,
                               color=hex_to_rgb(self.settings.colours.text), colorSpace="rgb",
                               font=FONT, fontFiles=self._font_files(), autoLog=False)
        if wait_s is None and self.simulated:
            wait_s = SIMULATED_READING_S
        self.input.take_presses()
        self.input.space = False
        stim.draw()
        shown = self.pacer.start()
        self._message_stim = stim
        self._event(name, info)
        while True:
            if self.input.escape:
                return False
            if self.input.take_presses() or self.input.space:
                break
            if wait_s is not None and self.pacer.last_s - shown >= wait_s:
                break
            stim.draw()
            self.pacer.flip()
        self.input.space = False
        self.pacer.start()  # a blank frame
        return True
