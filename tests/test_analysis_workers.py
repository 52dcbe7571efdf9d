"""Jobs in forked worker processes: results in order, and errors raised here as the job raised
them, with nothing still running."""

from __future__ import annotations

import multiprocessing
import os
import time

import pytest

from analysis.workers import (
    MAX_WORKERS,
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


def test_an_error_in_process_is_the_jobs_own():
    with pytest.raises(ParameterError, match="at most 50") as caught:
        run_jobs([_refuse], workers=1)
    assert caught.value.__cause__ is None
