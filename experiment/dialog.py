"""PsychoPy's start-up dialog for ``experiment run`` without ``--observer``: observer and session.

As a PsychoPy experiment starts, the experimenter types the observer's id and picks the session
("all remaining", or one of the schedule's session numbers) in PsychoPy's dialog
(``psychopy.gui.Dlg``, drawn with Qt). An id that is not in the schedule is asked again with a note
in red; Cancel runs nothing.

The dialog runs in a child process (this module's :func:`main`: a JSON request on stdin, the
answer as JSON on stdout). Qt aborts the whole process when it cannot open its display plugin (on
Linux, when system libraries such as ``libxcb-cursor0`` are missing); in a child, that becomes a
message that says what to install or to give ``--observer``, and the run itself never loses a
window. The child imports this very package, from where the command imported it, with Python's
``-P``: not ``python -m``, which looks in the working folder first, where a lab's own
``experiment.py`` (the name PsychoPy Builder gives a script) would be found instead.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from .extras import install_hint

TITLE = "eigenwalkers: rating session"
ALL_SESSIONS = "all remaining"
ANSWER = "eigenwalkers-dialog-answer: "
"""Marks the answer's line on the child's stdout (PsychoPy may print there too)."""

CHILD = ("import sys; sys.path.append({root!r}); from experiment.dialog import main; "
         "sys.exit(main())")
"""The child's program: this module's :func:`main`, importable from the folder that holds this
package (appended, so it changes nothing for an installed package)."""


class DialogError(ValueError):
    """The dialog could not be shown."""


def ask_observer(observers: list[str], sessions: list[int],
                 session: int | None = None) -> tuple[str, int | None] | None:
    """Ask for the observer and the session in PsychoPy's dialog.

    Parameters
    ----------
    observers : list of str
        The schedule's observer ids (the only ones accepted).
    sessions : list of int
        The schedule's session numbers.
    session : int, optional
        The session chosen at first (default "all remaining").

    Returns
    -------
    (observer, session) or None
        ``session`` is None for "all remaining"; None if the experimenter cancelled.

    Raises
    ------
    DialogError
        If the dialog cannot open (PsychoPy not installed, no usable Qt display plugin, …).
    """
    try:
        import psychopy  # noqa: F401  (the child needs it; its absence is said here)
    except ImportError:
        raise DialogError(
            f"PsychoPy's observer dialog needs PsychoPy, which is not installed. {install_hint()}. "
            "Or give the observer on the command line: --observer ID (and --session K).") from None
    request = json.dumps({"observers": observers, "sessions": sessions, "session": session})
    root = str(Path(__file__).resolve().parents[1])
    result = subprocess.run([sys.executable, "-P", "-c", CHILD.format(root=root)],
                            input=request, capture_output=True, text=True)
    if result.returncode != 0:
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        qt = [line for line in lines if "qt." in line.lower() or "plugin" in line.lower()]
        detail = (qt[:1] or lines[-1:] or [f"exit status {result.returncode}"])[0].strip()
        raise DialogError(
            f"PsychoPy's observer dialog could not open ({detail}). On Linux, Qt needs the "
            "xcb libraries (Debian: apt-get install libxcb-cursor0 libxcb-icccm4 "
            "libxcb-keysyms1). Or give the observer on the command line: --observer ID "
            "(and --session K).")
    answers = [line[len(ANSWER):] for line in result.stdout.splitlines()
               if line.startswith(ANSWER)]
    if not answers:
        raise DialogError("PsychoPy's observer dialog ended without an answer; nothing was run. "
                          "Give the observer on the command line: --observer ID (and --session "
                          "K).")
    answer = json.loads(answers[-1])
    if answer.get("cancelled"):
        return None
    return answer["observer"], answer["session"]


def _show(observers: list[str], sessions: list[int], session: int | None) -> dict:
    from psychopy import gui

    choices = [ALL_SESSIONS, *(str(k) for k in sessions)]
    observer, note = "", None
    session = ALL_SESSIONS if session is None else str(session)
    while True:
        dialog = gui.Dlg(title=TITLE)
        if note:
            dialog.addText(note, color="red")
        dialog.addField("observer", observer, tip="the observer's id in the schedule, e.g. 01",
                        label="Observer *", required=True)
        dialog.addField("session", session, choices=choices,
                        tip="all the observer's remaining sessions, or one of them",
                        label="Session")
        data = dialog.show()
        if not dialog.OK or data is None:
            return {"cancelled": True}
        observer, session = str(data["observer"]).strip(), str(data["session"])
        if observer in observers:
            return {"observer": observer,
                    "session": None if session == ALL_SESSIONS else int(session)}
        shown = ", ".join(observers) if len(observers) <= 8 else \
            f"{observers[0]} … {observers[-1]}"
        note = f"{observer!r} is not an observer of the schedule ({shown})."


def main() -> int:
    request = json.loads(sys.stdin.read())
    answer = _show(request["observers"], request["sessions"], request.get("session"))
    print(ANSWER + json.dumps(answer), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
