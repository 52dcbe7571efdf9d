"""Jobs in forked worker processes: results in order, and errors raised here as the job raised
them, with nothing still running."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time

import pytest

from analysis.workers import (
    MAX_WORKERS,
    WorkerDied,
    WorkerTraceback,
    can_fork,
    default_workers,
    run_jobs,
)
from stimuli.checks import ParameterError

needs_fork = pytest.mark.skipif(not can_fork(), reason="worker processes are forked on Linux only")


def _square(k: int) -> int:
    return k * k


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_come_back_in_order(workers):
    jobs = [lambda k=k: (_square(k), os.getpid()) for k in range(7)]
    done = []
    results = run_jobs(jobs, workers=workers, on_done=lambda index, result: done.append(index))
    assert [value for value, _ in results] == [k * k for k in range(7)]
    assert sorted(done) == list(range(7))
    pids = {pid for _, pid in results}
    if workers == 1 or not can_fork():
        assert pids == {os.getpid()}
    else:
        assert os.getpid() not in pids and 1 <= len(pids) <= workers


def test_default_workers():
    assert 1 <= default_workers() <= MAX_WORKERS
    if can_fork():
        assert default_workers() == min(len(os.sched_getaffinity(0)), MAX_WORKERS)


def _refuse() -> None:
    raise ParameterError("fps", "{The} must be at most 50, but got 60.")


@needs_fork
def test_a_workers_error_is_raised_here_as_it_was(tmp_path):
    """ParameterError's __init__ takes other arguments than its args, which plain pickling
    cannot rebuild; it arrives whole, and the jobs running beside it have finished."""
    def slow():
        time.sleep(0.3)
        (tmp_path / "slow").write_text("done")

    with pytest.raises(ParameterError, match=r"^The 'fps' parameter must be at most 50, but got "
                                             r"60\.$") as caught:
        run_jobs([_refuse, slow, slow, slow], workers=2)
    assert caught.value.parameter == "fps"
    assert caught.value.naming("--fps") == "--fps must be at most 50, but got 60."
    assert isinstance(caught.value.__cause__, WorkerTraceback)
    assert "in _refuse" in str(caught.value.__cause__)
    assert not multiprocessing.active_children()  # no worker left running or writing
    with pytest.raises(KeyError, match="'missing'"):  # a built-in error, pickled plainly
        run_jobs([lambda: {}["missing"], lambda: 1], workers=2)


class _Holding(Exception):
    def __init__(self, message: str):
        super().__init__(message)
        self.lock = threading.Lock()  # cannot be pickled, in any way


@needs_fork
def test_an_error_that_cannot_be_pickled_keeps_its_type_and_message():
    def hold():
        raise _Holding("the lock is held")

    with pytest.raises(RuntimeError, match=r"^_Holding: the lock is held$") as caught:
        run_jobs([hold, lambda: 1], workers=2)
    assert "in hold" in str(caught.value.__cause__)


def test_an_error_in_process_is_the_jobs_own():
    with pytest.raises(ParameterError, match="at most 50") as caught:
        run_jobs([_refuse], workers=1)
    assert caught.value.__cause__ is None


@needs_fork
def test_a_killed_worker_is_said_in_one_line():
    """A worker killed from outside (here by itself) sends back no error of its own: the caller
    is told what happened, not handed concurrent.futures' BrokenProcessPool."""
    import signal

    parent = os.getpid()

    def killed():
        if os.getpid() != parent:  # never this test's own process
            os.kill(os.getpid(), signal.SIGKILL)
        raise AssertionError("ran in the test's process")

    with pytest.raises(WorkerDied, match=r"^a worker process ended before it finished its job "
                                         r"\(after 0 of 2 jobs\): it was killed by a signal"):
        run_jobs([killed, lambda: time.sleep(0.3)], workers=2)
    assert not multiprocessing.active_children()


def _alive(pid: int) -> bool:
    """Running, and not a zombie waiting for its new parent to reap it."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


CHILD = """
import os, sys, time
from pathlib import Path
from analysis.workers import run_jobs
here = Path(sys.argv[1])
def job(k):
    def sleep():
        (here / f"pid-{k}").write_text(str(os.getpid()))
        time.sleep(60)
    return sleep
run_jobs([job(k) for k in range(4)], workers=2)
"""


@needs_fork
def test_workers_die_with_a_killed_parent(tmp_path):
    """A killed command's workers are killed too, rather than go on writing into its output."""
    import signal
    import subprocess
    import sys

    parent = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path)])
    try:
        deadline = time.monotonic() + 60
        # A pid file may be seen before its number is written: wait for both numbers.
        while (len([p for p in tmp_path.glob("pid-*") if p.read_text().strip()]) < 2
               and time.monotonic() < deadline):
            time.sleep(0.1)
        pids = [int(p.read_text()) for p in tmp_path.glob("pid-*") if p.read_text().strip()]
        assert len(pids) == 2 and all(_alive(pid) for pid in pids)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in pids)
