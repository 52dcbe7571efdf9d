"""How to install the experiment's extra (PsychoPy) into the Python that is running.

``make demo`` and a plain ``pip install`` leave PsychoPy out; the commands that need a window say
how to add it with :func:`install_command`: ``sys.executable -m pip``, so the command installs into
the environment that printed it whichever ``pip`` is first on the PATH, from the checkout (editable)
when the code runs from one.
"""

from __future__ import annotations

import shlex
import sys

from stimuli.datadir import CHECKOUT_DATA_DIR, is_checkout

INSTALL_NOTE = "about 1 GB, 2-3 minutes"
"""What the extra costs, for the message (PyQt6, pyarrow, ffmpeg, PsychoPy; measured on Python
3.11)."""


def install_command(extra: str = "experiment") -> str:
    """The shell command that installs ``extra`` for this interpreter.

    ``<python> -m pip install -e '<checkout>[experiment]'`` in a source checkout, else
    ``<python> -m pip install 'eigenwalkers[experiment]'``.
    """
    python = shlex.quote(sys.executable)
    if is_checkout():
        return f"{python} -m pip install -e {shlex.quote(f'{CHECKOUT_DATA_DIR.parent}[{extra}]')}"
    return f"{python} -m pip install {shlex.quote(f'eigenwalkers[{extra}]')}"


def install_hint(extra: str = "experiment") -> str:
    """A sentence for messages: 'Install the experiment's extra (PsychoPy; …): <command>.'"""
    return f"Install the experiment's extra (PsychoPy; {INSTALL_NOTE}): {install_command(extra)}"
