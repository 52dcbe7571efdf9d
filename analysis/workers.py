"""Independent jobs run in forked worker processes, with their errors raised as in one process.

:func:`run_jobs` runs callables without arguments (the analysis's figures: each draws its files)
in :func:`default_workers` processes forked from this one, so they share what this process has
loaded and computed without copying it, and hands back their results in order. An error in a job
is raised here, with its type, message and attributes (also for exception classes that the standard
pickling cannot rebuild, such as :class:`stimuli.checks.ParameterError`), after the jobs already
running have finished and the others are cancelled, so that nothing is still being written when the
caller cleans up; and a worker dies with the process that forked it (killed, say), rather than go
on writing. With one worker, or where processes cannot be forked (not Linux), the jobs run
here, one after the other.
"""

from __future__ import annotations

import ctypes
import io
import logging
import multiprocessing
import os
import pickle
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

logger = logging.getLogger(__name__)

MAX_WORKERS = 4
"""The most worker processes :func:`default_workers` proposes (the figures of an analysis are
about 30 jobs, of which the 5 animations take most of the time)."""


def can_fork() -> bool:
    """Whether worker processes are forked (Linux): elsewhere the jobs run in this process."""
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def default_workers() -> int:
    """The cores this process may run on, at most :data:`MAX_WORKERS`; 1 where processes cannot be
    forked."""
    if not can_fork():
        return 1
    return max(1, min(len(os.sched_getaffinity(0)), MAX_WORKERS))


def _rebuilt(kind: type, args: tuple, state: dict) -> BaseException:
    error = kind.__new__(kind)
    error.args = args
    error.__dict__.update(state)
    return error


class _ErrorPickler(pickle.Pickler):
    """Pickles an exception as its class, args and attributes, without calling its ``__init__``
    again when it is unpickled (which fails for classes whose ``__init__`` takes other arguments
    than their ``args``)."""

    def reducer_override(self, obj):
        if isinstance(obj, BaseException):
            return _rebuilt, (type(obj), obj.args, dict(getattr(obj, "__dict__", {})))
        return NotImplemented


class _Failure:
    """A job's exception, pickled so that it is rebuilt in the parent as it was, and the worker's
    traceback."""

    def __init__(self, error: BaseException):
        self.traceback = "".join(traceback.format_exception(error))
        try:
            plain = pickle.dumps(error)
            rebuilt = pickle.loads(plain)
            same = type(rebuilt) is type(error) and str(rebuilt) == str(error)
        except Exception:  # noqa: BLE001 - any failure to round-trip means the other way
            same = False
        if same:
            self.pickled = plain
            return
        buffer = io.BytesIO()
        try:
            _ErrorPickler(buffer).dump(error)
        except Exception:  # noqa: BLE001 - an attribute that cannot pickle: keep type and text
            self.pickled = pickle.dumps(RuntimeError(f"{type(error).__name__}: {error}"))
        else:
            self.pickled = buffer.getvalue()

    def error(self) -> BaseException:
        return pickle.loads(self.pickled)


class WorkerDied(RuntimeError):
    """A worker process ended before it finished its job: killed by a signal (by hand, or by the
    kernel when memory ran out), so no error of the job's own could be sent back."""


class WorkerTraceback(Exception):
    """Where a job's error was raised in its worker process: the ``__cause__`` of the error that
    :func:`run_jobs` raises (as :mod:`concurrent.futures` does), so a traceback shows it."""

    def __str__(self) -> str:
        return f"\n\n(in the worker process)\n{self.args[0]}"


_JOBS: Sequence[Callable[[], Any]] = ()


def _die_with(parent: int) -> None:
    """Have the kernel kill this worker when the process that forked it dies (Linux's
    ``PR_SET_PDEATHSIG``): a worker of a killed command must not go on writing into the output
    that the next run cleans up."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # no prctl: the worker ends when its job queue is gone
        return
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


_PR_SET_PDEATHSIG = 1


def _install(jobs: Sequence[Callable[[], Any]], parent: int) -> None:
    global _JOBS
    _die_with(parent)
    _JOBS = jobs  # inherited by the fork, not pickled


def _run(index: int) -> tuple[bool, Any]:
    try:
        return True, _JOBS[index]()
    except BaseException as error:  # noqa: BLE001 - every error goes back to the parent
        return False, _Failure(error)


def run_jobs(jobs: Sequence[Callable[[], Any]], *, workers: int | None = None,
             on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
    """Run every job and return their results, in the order of ``jobs``.

    Parameters
    ----------
    jobs : sequence of callables without arguments
        Started in this order (put the longest first); each job's result must pickle.
    workers : int, optional
        Worker processes (default :func:`default_workers`); with 1, or where processes cannot be
        forked, the jobs run in this process.
    on_done : callable, optional
        Called here with a job's index and result as each job finishes.

    Raises
    ------
    BaseException
        The first error of a job to fail, as the job raised it (its ``__cause__`` a
        :class:`WorkerTraceback`, from a worker).
    WorkerDied
        A worker process was killed before it finished its job.
    """
    workers = default_workers() if workers is None else workers
    results: list[Any] = [None] * len(jobs)
    if workers <= 1 or len(jobs) <= 1 or not can_fork():
        for index, job in enumerate(jobs):
            results[index] = job()
            if on_done is not None:
                on_done(index, results[index])
        return results
    pool = ProcessPoolExecutor(min(workers, len(jobs)), initializer=_install,
                               initargs=(jobs, os.getpid()),
                               mp_context=multiprocessing.get_context("fork"))
    finished = 0
    try:
        futures = {pool.submit(_run, index): index for index in range(len(jobs))}
        for future in as_completed(futures):
            try:
                done, value = future.result()
            except BrokenProcessPool as error:
                raise WorkerDied(
                    f"a worker process ended before it finished its job (after {finished} of "
                    f"{len(jobs)} jobs): it was killed by a signal, from another process or by "
                    "the system when memory ran out"
                ) from error
            finished += 1
            if not done:
                raise value.error() from WorkerTraceback(value.traceback)
            results[futures[future]] = value
            if on_done is not None:
                on_done(futures[future], value)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # nothing still writing once this returns
        raise
    pool.shutdown(wait=True)
    return results
