"""Progress of ``analysis run`` on stderr: its stages as they happen, so that it is never silent for
long.

:func:`progress_lines` shows, while it lasts, the informational messages of the ``analysis`` and
``stimuli`` loggers (what ``-v`` shows: walkers read, sessions read, the space, each viewpoint
model, …) as lines with the seconds since the start, plus the stages the command names itself
(:meth:`Progress.stage`) and the figures as they are written (:meth:`Progress.figure`, at most one
line every :data:`FIGURE_EVERY_S` seconds, naming how many are done). With ``-v`` the log shows all
of this already, so the lines are left out. Warnings are logged as before.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time
from collections.abc import Iterator
from pathlib import Path

LOGGERS = ("analysis", "stimuli")
"""Whose informational messages are progress."""
QUIET = ("analysis.figures", "stimuli.render", "analysis.output")
"""Loggers whose 'Wrote …' messages are folded into :meth:`Progress.figure`'s counts."""
FIGURE_EVERY_S = 2.0
"""Seconds between two lines about the figures."""


class Progress(logging.Handler):
    """Lines ``[  2.1 s] message`` on stderr (looked up at each line, so a captured stderr gets
    them). Use :func:`progress_lines`."""

    def __init__(self, *, enabled: bool = True, clock=time.perf_counter) -> None:
        super().__init__(logging.INFO)
        self.enabled = enabled
        self.clock = clock
        self.started = clock()
        self.n_figures = 0
        self._last_figure_line = self.started
        self._pending: Path | None = None

    def line(self, text: str) -> None:
        """Print one progress line (when enabled)."""
        if self.enabled:
            print(f"[{self.clock() - self.started:6.1f} s] {text}", file=sys.stderr, flush=True)

    def stage(self, text: str) -> None:
        """A stage of the command begins (or ends): one line."""
        self.flush_figures()
        self.line(text)

    def figure(self, path: Path) -> None:
        """A figure (or animation) was written: counted, and a line at most every
        :data:`FIGURE_EVERY_S` seconds."""
        self.n_figures += 1
        self._pending = Path(path)
        if self.clock() - self._last_figure_line >= FIGURE_EVERY_S:
            self.flush_figures()

    def flush_figures(self) -> None:
        """The line about the figures not yet shown, if any."""
        if self._pending is None:
            return
        self.line(f"figures: {self.n_figures} written (the last {self._pending.name})")
        self._pending = None
        self._last_figure_line = self.clock()

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno >= logging.WARNING or record.name.startswith(QUIET):
            return  # warnings go to the log's own handler; files written are counted
        try:
            self.stage(record.getMessage())
        except Exception:  # noqa: BLE001 - logging's own convention
            self.handleError(record)


@contextlib.contextmanager
def progress_lines(enabled: bool = True) -> Iterator[Progress]:
    """Progress lines on stderr while the context lasts (see the module); ``enabled=False`` (as
    with ``-v``) makes every method a no-op, the log then shows the same."""
    progress = Progress(enabled=enabled)
    if not enabled:
        yield progress
        return
    loggers = [logging.getLogger(name) for name in LOGGERS]
    shown = {logger.name: logger.getEffectiveLevel() for logger in loggers}
    saved = [(logger, logger.level) for logger in loggers]

    def as_before(record: logging.LogRecord) -> bool:
        """Whether the log's own handlers would have had the record without the progress."""
        top = record.name.split(".", 1)[0]
        return record.levelno >= shown.get(top, logging.NOTSET)

    handlers = logging.getLogger().handlers[:]
    for handler in handlers:
        handler.addFilter(as_before)
    for logger in loggers:
        logger.setLevel(min(logging.INFO, logger.getEffectiveLevel()))
        logger.addHandler(progress)
    try:
        yield progress
        progress.flush_figures()
    finally:
        for logger, level in saved:
            logger.removeHandler(progress)
            logger.setLevel(level)
        for handler in handlers:
            handler.removeFilter(as_before)
