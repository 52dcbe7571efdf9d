"""One BLAS thread for the small linear algebra of fits and commands.

OpenBLAS runs one thread a core by default. For this project's many small products and solves
(batched 5 × 5 normal equations, 80 × 226 SVDs, mixed-model blocks) the threads only spin and wait:
``analysis run`` took 5.7× as long with two threads on two cores as with one. And a sum split over
threads is added in another order, so the last bits of a result depend on the thread count: a
space's checksum, which hashes the bytes of its arrays, would differ between a command (one thread)
and the same fit in a script with the default. Fits therefore run their BLAS work in one thread,
whatever the caller's setting.
"""

from __future__ import annotations

import contextlib


def one_blas_thread() -> contextlib.AbstractContextManager:
    """A context in which the loaded BLAS libraries (numpy's, scipy's) run one thread.

    Returns
    -------
    contextlib.AbstractContextManager
        threadpoolctl's limit, restored on exit.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")
