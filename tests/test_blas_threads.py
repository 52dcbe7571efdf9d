"""The commands run with one BLAS thread unless the user chose the BLAS threads."""

from __future__ import annotations

import argparse

import numpy  # noqa: F401  (its BLAS is loaded before the limit is set, as in the commands)
import pytest
from threadpoolctl import threadpool_info

from stimuli.cliutils import BLAS_THREAD_VARIABLES, run_command


def _blas_threads_inside(monkeypatch, env: dict[str, str]) -> list[int]:
    """The BLAS threads seen by a command run while two threads are set (however the test runs)."""
    from threadpoolctl import threadpool_limits

    for name in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    seen = []

    def func(args):
        seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        return 0

    with threadpool_limits(limits=2, user_api="blas"):
        assert run_command(argparse.Namespace(func=func, verbose=0), ()) == 0
    return seen


def test_a_command_runs_with_one_blas_thread(monkeypatch):
    seen = _blas_threads_inside(monkeypatch, {})
    assert seen and all(n == 1 for n in seen)


@pytest.mark.parametrize("name", BLAS_THREAD_VARIABLES)
def test_the_users_blas_threads_are_left_alone(monkeypatch, name):
    seen = _blas_threads_inside(monkeypatch, {name: "2"})
    assert seen and all(n == 2 for n in seen)


def test_a_space_is_fitted_to_the_same_bits_with_any_blas_threads():
    """A space's checksum hashes its arrays' bytes: a script (default threads) and a command (one
    thread) fitting the same walkers must get the same one."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    from stimuli.linear import fit_walkers
    from stimuli.space import EigenwalkerSpace
    from stimuli.testing import example_walker_set

    vectors = np.array([w.vector for w in fit_walkers(example_walker_set(80, seed=3))])
    checksums = set()
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            checksums.add(EigenwalkerSpace(n_components=15).fit(vectors).checksum())
    assert len(checksums) == 1
