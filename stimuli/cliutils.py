"""What the three command lines share (``python -m stimuli``, ``experiment``, ``analysis``).

Argument types that refuse bad numbers with the same shape of message, the logging set-up, and the
error boundary that turns an expected error into one line on stderr and a non-zero exit status; the
boundary also runs every command with one BLAS thread (:func:`blas_threads`).
Light on purpose: it imports nothing but the standard library (and :mod:`stimuli.checks`), so the
no-window experiment stays fast.

Library functions name their parameters in messages (``rate_out``, ``panel_px``); a user typed flags
(``--rate``, ``--size``). The error boundary translates: a :class:`~stimuli.checks.ParameterError`
is reported with the flag of the sub-command whose destination is the parameter's name (``--fps`` for
``fps``), or that declares the parameter with :func:`parameter` (``--rate`` for ``rate_out``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from collections.abc import Callable

from .blas import one_blas_thread
from .checks import ParameterError

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                         "BLIS_NUM_THREADS")
"""Environment variables that set the BLAS threads; a command leaves the BLAS as they say."""


class CommandError(Exception):
    """A command cannot run as asked; its message is printed without a traceback."""


VERBOSE_HELP = "more log messages (-vv for debugging)"


class _CommandParser(argparse.ArgumentParser):
    """A sub-command's parser: it takes ``-v`` too (counted into ``verbose_after``)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.add_argument("-v", "--verbose", action="count", default=0, dest="verbose_after",
                          help=VERBOSE_HELP)


class _TopParser(argparse.ArgumentParser):
    """The top-level parser: ``-v`` before and after the sub-command add up in ``verbose``."""

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        namespace.verbose += vars(namespace).pop("verbose_after", 0)
        return namespace, extras


def command_parser(prog: str, description: str, version: str
                   ) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """The top-level parser of a package's command line (``--version``, ``-v``) and its
    sub-command group.

    ``-v`` is accepted before and after the sub-command (``prog -v fit …`` and ``prog fit … -v``);
    the counts add up in ``args.verbose``.
    """
    parser = _TopParser(prog=prog, description=description)
    parser.set_defaults(parser=parser,  # for the error boundary's flag names (flag_for)
                        prog=prog)  # how the command was called, e.g. for a record of it
    parser.add_argument("--version", action="version", version=f"eigenwalkers {version}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help=VERBOSE_HELP)
    return parser, parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                         parser_class=_CommandParser)


def parameter(action: argparse.Action, *names: str) -> argparse.Action:
    """Declare that a flag gives the library parameters ``names`` (whose names differ from its
    destination), so that an error about one of them names the flag; returns ``action``.

    Example: ``parameter(imp.add_argument("--rate", type=float), "rate_out")``.
    """
    action.parameters = names
    return action


def flag_for(parser: argparse.ArgumentParser, command: str | None, name: str) -> str | None:
    """The flag of ``command`` (or of the top-level parser) that gives the parameter ``name``: one
    that declares it (:func:`parameter`), else one whose destination is ``name``; None if none."""
    parsers = [parser]
    for action in parser._actions:  # argparse keeps its actions here; there is no public accessor
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            parsers.insert(0, action.choices[command])
    for matches in (lambda a: name in getattr(a, "parameters", ()), lambda a: a.dest == name):
        for candidate in parsers:
            for action in candidate._actions:
                if matches(action):
                    if action.option_strings:
                        return max(action.option_strings, key=len)
                    return action.metavar or action.dest.upper()
    return None


def whole_number(low: int = 0, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number in [low, high]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low or (high is not None and value > high):
            allowed = f"≥ {low}" if high is None else f"from {low} to {high}"
            raise argparse.ArgumentTypeError(f"expected a whole number {allowed}, got {value}")
        return value
    return parse


seed = whole_number(0, 2**32 - 1)
"""An argparse type for random seeds: 0 … 2³² − 1 (what numpy's generators take)."""


def probability(text: str) -> float:
    """An argparse type: a probability strictly between 0 and 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability in (0, 1), got {text!r}") from None
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected a probability in (0, 1), got {value:g}")
    return value


def components(text: str) -> int | float:
    """An argparse type: ``15`` keeps 15 eigenwalkers, ``0.8`` enough for 80% of the variance."""
    message = (f"expected a whole number ≥ 1 (e.g. 15) or a fraction of variance in (0, 1) "
               f"(e.g. 0.8), got {text!r}")
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(message) from None
    if "." not in text and value.is_integer() and value >= 1:
        return int(value)
    if 0 < value < 1:
        return value
    raise argparse.ArgumentTypeError(message)


def setup_logging(verbosity: int) -> None:
    """Log to stderr: warnings by default, info with -v, debug with -vv."""
    level = logging.WARNING - 10 * min(verbosity, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)


def describe_error(err: BaseException, args: argparse.Namespace | None = None) -> str:
    """The message of an error; for an OSError, the file and the problem without the errno; for a
    :class:`~stimuli.checks.ParameterError`, with the parameter's flag when ``args`` (of a parser
    made by :func:`command_parser`) has one for it."""
    parser = getattr(args, "parser", None)
    if isinstance(err, ParameterError) and parser is not None:
        flag = flag_for(parser, getattr(args, "command", None), err.parameter)
        return err.naming(flag) if flag else str(err)
    if isinstance(err, OSError) and err.filename is not None and err.strerror:
        where = f"{err.filename} -> {err.filename2}" if err.filename2 is not None else err.filename
        return f"{where}: {err.strerror}"
    return str(err)


def blas_threads() -> contextlib.AbstractContextManager:
    """One BLAS thread while the context lasts, unless one of :data:`BLAS_THREAD_VARIABLES` is set.

    The commands' linear algebra is many small solves (5 × 5 normal equations, mixed-model blocks,
    permutations of 80 × 15 scores). OpenBLAS's default of one thread a core makes each of them
    wake and spin its worker threads, which on a shared or busy machine costs far more than the
    solve (``analysis run`` took 5.7× as long with two threads on two cores as with one). The
    limit reaches the BLAS libraries loaded when it is set (numpy's and scipy's are, once a
    command's modules are imported), through threadpoolctl.
    """
    if any(os.environ.get(name) for name in BLAS_THREAD_VARIABLES):
        return contextlib.nullcontext()
    return one_blas_thread()


def run_command(args: argparse.Namespace, expected: tuple[type[BaseException], ...], *,
                interrupted: str = "interrupted.") -> int:
    """Run ``args.func(args)`` with one BLAS thread (:func:`blas_threads`); an expected error (or
    any OSError) becomes ``error: …`` on stderr (:func:`describe_error`: a parameter error names
    its flag).

    With ``-vv`` (``args.verbose >= 2``) errors are raised with their traceback, for debugging.
    Ctrl-C prints ``interrupted`` and exits with status 130.
    """
    try:
        with blas_threads():
            return args.func(args)
    except (CommandError, ValueError, OSError, *expected) as err:
        if args.verbose >= 2:
            raise
        print(f"error: {describe_error(err, args)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.verbose >= 2:
            raise
        print(interrupted, file=sys.stderr)
        return 130
