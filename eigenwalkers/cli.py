"""``eigenwalkers COMMAND …``: the sub-commands of ``python -m stimuli``, ``python -m experiment``
and ``python -m analysis`` under one name.

Each sub-command keeps its flags; only the analysis's ``run`` is called ``analyse`` here, because
``eigenwalkers run`` runs observers. The dispatcher finds the sub-command's package in
:data:`COMMANDS`, imports that package's command line alone and hands it the arguments, so
``eigenwalkers fit`` imports neither PsychoPy nor the analysis.

An installed console script does not put the working folder first on ``sys.path`` (``python -m``
does), so a lab's own ``experiment.py`` or ``analysis.py`` beside the data cannot shadow it.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from stimuli.cliutils import VERBOSE_HELP

PROG = "eigenwalkers"

COMMANDS: dict[str, str] = {
    "fit": "stimuli",
    "render": "stimuli",
    "viewer": "stimuli",
    "import": "stimuli",
    "merge": "stimuli",
    "attributes": "stimuli",
    "make-default": "stimuli",
    "schedule": "experiment",
    "run": "experiment",
    "settings": "experiment",
    "export-bids": "experiment",
    "export-online": "experiment",
    "import-online": "experiment",
    "analyse": "analysis",
    "predict": "analysis",
}
"""Each sub-command of ``eigenwalkers`` and the package whose command line runs it."""

GROUPS = {
    "stimuli": "walker sets, the eigenwalker model and pictures (python -m stimuli)",
    "experiment": "the rating experiment (python -m experiment)",
    "analysis": "analysis of the ratings (python -m analysis)",
}


def package_commands(package: str) -> dict[str, str]:
    """The sub-commands of ``python -m <package>`` and their one-line help, in their order."""
    parser = importlib.import_module(f"{package}.cli").build_parser()
    for action in parser._actions:  # argparse keeps the sub-command list only privately
        if isinstance(action, argparse._SubParsersAction):
            return {choice.dest: choice.help for choice in action._choices_actions}
    return {}


def _top_level_parser() -> argparse.ArgumentParser:
    """The parser for ``eigenwalkers`` without a known sub-command: help, version, errors."""
    from stimuli import __version__

    lines = []
    for package, title in GROUPS.items():
        lines.append(f"{title}:")
        for name, summary in package_commands(package).items():
            if name in COMMANDS:
                lines.append(f"  {name:<14}{summary}")
    lines.append(f"\n'{PROG} COMMAND --help' shows a command's options.")
    parser = argparse.ArgumentParser(
        prog=PROG, usage="%(prog)s [-h] [--version] [-v] COMMAND [ARGUMENTS …]",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog="\n".join(lines),
        description="Psychophysics rating studies of human gait, analysed with Troje's "
                    "eigenwalker method.")
    parser.add_argument("--version", action="version", version=f"eigenwalkers {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help=VERBOSE_HELP)
    parser.add_argument("command", metavar="COMMAND", choices=COMMANDS,
                        help="one of the commands below, followed by its arguments")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``eigenwalkers``; returns the exit status.

    The first argument that is not an option names the sub-command; the options before it
    (``-v``) go to that sub-command's package, as after it.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    position = next((i for i, arg in enumerate(argv) if not arg.startswith("-")), len(argv))
    leading = argv[:position]
    if position == len(argv) or argv[position] not in COMMANDS or any(
            arg in ("-h", "--help", "--version") for arg in leading):
        _top_level_parser().parse_args(argv[:position + 1])  # prints help or error, exits
        return 2
    package = COMMANDS[argv[position]]
    return importlib.import_module(f"{package}.cli").main(argv, prog=PROG)
