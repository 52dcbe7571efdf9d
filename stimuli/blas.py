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
import sys

_controller = None
_modules_seen = -1


def one_blas_thread() -> contextlib.AbstractContextManager:
    """A context in which the loaded BLAS libraries (numpy's, scipy's) run one thread.

    Finding the loaded libraries takes threadpoolctl a few milliseconds, more than a small fit, so
    the controller is kept and made again only when modules were imported since (a module can load
    another BLAS, e.g. scipy.linalg's).

    Returns
    -------
    contextlib.AbstractContextManager
        threadpoolctl's limit, restored on exit.
    """
    global _controller, _modules_seen
    if _controller is None or len(sys.modules) != _modules_seen:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
        _modules_seen = len(sys.modules)
    return _controller.limit(limits=1, user_api="blas")
