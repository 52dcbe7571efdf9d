"""``run --screenshot DIR``: pictures of a session's window as the observer sees it.

A simulated observer passes the instruction screen in under a second and the trials in seconds,
so a screenshot taken from outside (``xwd``, a screen grabber) usually catches a blank frame. The
window saves its own instead, from inside the frame loop: the instruction screen of each sitting
and the first walker frame of each chosen trial, each drawn again into the back buffer and read
before the next flip (:meth:`experiment.window.WindowDisplay.message_screenshot`,
:meth:`~experiment.window.WindowDisplay.screenshot`; the front buffer reads black under Xvfb), as
PNG files named after the session::

    DIR/sub-01_ses-1_instructions.png
    DIR/sub-01_ses-1_trial-001.png

DIR must be a new or empty folder; nothing in it is ever replaced.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from pathlib import Path

from stimuli.files import write_new

logger = logging.getLogger(__name__)


def check_screenshot_dir(path: Path | str) -> Path:
    """Refuse a folder that is a file or holds files; make it (and say nothing else).

    Raises
    ------
    FileExistsError
    """
    folder = Path(path)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        what = "is not empty" if folder.is_dir() else "is a file"
        raise FileExistsError(f"--screenshot {folder} {what}; screenshots go into a new or empty "
                              "folder.")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def screenshot_hook(folder: Path | str, observer: str, trials: Iterable[int],
                    saved: list[Path] | None = None) -> Callable[[str, dict], None]:
    """The window's ``on_event`` hook that saves the screenshots (module docstring).

    Parameters
    ----------
    folder : path-like
        Where the PNG files go (:func:`check_screenshot_dir`).
    observer : str
    trials : iterable of int
        The trial numbers to save, in every session.
    saved : list, optional
        Receives the path of each file saved.
    """
    folder, chosen = Path(folder), set(trials)
    saved = [] if saved is None else saved

    def save(image, name: str) -> None:
        path = folder / name
        write_new(path, lambda partial: image.save(partial, format="PNG"))
        saved.append(path)
        logger.info("Screenshot %s", path)

    def on_event(name: str, info: dict) -> None:
        display = info["display"]
        if name == "instructions":
            save(display.message_screenshot(), f"sub-{observer}_ses-{info['session']}_instructions.png")
        elif name == "onset" and info["trial"] in chosen:
            save(display.screenshot(),
                 f"sub-{observer}_ses-{display.session}_trial-{info['trial']:03d}.png")

    return on_event
