"""What the benchmarks share: the BLAS set-up they run with, and medians of interleaved runs.

Every benchmark prints the BLAS libraries it ran with (threadpoolctl's view: library, version,
threading layer, threads) and runs with one BLAS thread unless ``--threads N`` asks otherwise (the
commands do the same, see :func:`stimuli.cliutils.blas_threads`). Figures are medians of
repetitions that are interleaved, so that a change of load on a shared machine affects every
variant alike, and comparisons are printed as ratios measured in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import time
from collections.abc import Callable

from threadpoolctl import threadpool_info, threadpool_limits


def add_options(parser: argparse.ArgumentParser, repeats: int = 3) -> None:
    """The options every benchmark has: ``--threads`` and ``--repeats``."""
    parser.add_argument("--threads", type=int, default=1,
                        help="BLAS threads (default 1, as the commands; 0: the library's default)")
    parser.add_argument("--repeats", type=int, default=repeats,
                        help=f"interleaved repetitions whose median is reported (default {repeats})")


def blas_threads(threads: int) -> contextlib.AbstractContextManager:
    """``threads`` BLAS threads while the context lasts (0: leave the libraries' default)."""
    if threads <= 0:
        return contextlib.nullcontext()
    return threadpool_limits(limits=threads, user_api="blas")


def blas_configuration() -> str:
    """One line per loaded BLAS or OpenMP library: what threadpoolctl reports."""
    lines = []
    for info in threadpool_info():
        name = info.get("filepath", "?").rsplit("/", 1)[-1]
        lines.append(f"  {info['user_api']}: {info.get('internal_api', '?')} {info.get('version')} "
                     f"({info.get('threading_layer', '?')}, {info.get('architecture', '?')}), "
                     f"{info['num_threads']} thread(s), {name}")
    return "BLAS configuration (threadpoolctl):\n" + "\n".join(lines)


def machine_load() -> str:
    """The load average, which the figures of a shared machine depend on."""
    return (f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())} on "
            f"{os.cpu_count()} cores")


def interleaved(tasks: dict[str, Callable[[], object]], repeats: int,
                clock: Callable[[], float] = time.perf_counter) -> dict[str, float]:
    """Median time (s) of each task, the tasks run in turn ``repeats`` times.

    ``clock`` is wall time by default; ``time.process_time`` gives the CPU time of this process,
    which with one BLAS thread is the time on one core, whatever else the machine runs.
    """
    times: dict[str, list[float]] = {name: [] for name in tasks}
    for _ in range(repeats):
        for name, task in tasks.items():
            start = clock()
            task()
            times[name].append(clock() - start)
    return {name: statistics.median(values) for name, values in times.items()}
