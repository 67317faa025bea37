"""The BLAS threading policy of the workbench's own computations.

OpenBLAS starts one thread per core. The workbench's matrices are mid-size
(a few to a few hundred states, design grids of a few thousand points), where
a second thread costs more in hand-over than it computes, and on a loaded
2-core machine its spinning threads slow everything else down: measured by
``benchmarks/bench_threads.py`` (MIDR(12) on 16 segments, a design, the dense
certification, trials), one thread is as fast or faster for every workload,
up to several times faster under load. So the policy is
:data:`workbench.core.defaults.BLAS_THREADS` threads (1), applied with threadpoolctl.

:func:`apply` sets it for the whole process (every command does so before its
work): on the BLAS libraries loaded already through threadpoolctl, and for
those that load later (python-control's Slycot, the solvers' libraries) through
``OPENBLAS_NUM_THREADS``, which OpenBLAS reads when it loads. A user's own
``OPENBLAS_NUM_THREADS`` or ``OMP_NUM_THREADS`` wins. :func:`limited` is the
same policy as a context manager for library use.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from . import defaults

__all__ = ["policy_threads", "apply", "limited", "blas_threads"]

#: Variables by which a user chooses the threads of a process himself; they win.
USER_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")


def policy_threads() -> int | None:
    """Threads the policy asks for: :data:`workbench.core.defaults.BLAS_THREADS`.

    ``None`` when the user set ``OPENBLAS_NUM_THREADS`` or ``OMP_NUM_THREADS``:
    then the libraries keep what he chose.
    """
    if any(os.environ.get(v, "").strip() for v in USER_VARIABLES) and not _applied:
        return None
    return int(defaults.BLAS_THREADS)


_applied = False  # set once apply() has written OPENBLAS_NUM_THREADS itself


def apply() -> int | None:
    """Apply the policy to this process; return the threads set (None: the user's own).

    Imports numpy and scipy.linalg (their BLAS libraries must be loaded to be
    limited; every command uses both).
    """
    n = policy_threads()
    if n is None:
        return None
    global _applied
    os.environ["OPENBLAS_NUM_THREADS"] = str(n)  # for libraries that load later
    _applied = True
    import numpy  # noqa: F401  (loads numpy's OpenBLAS)
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n, user_api="blas")
    return n


@contextlib.contextmanager
def limited(threads: int | None = None) -> Iterator[None]:
    """Run a block with ``threads`` BLAS threads (default: the policy's), then restore."""
    from threadpoolctl import threadpool_limits

    n = policy_threads() if threads is None else threads
    if n is None:
        yield
        return
    with threadpool_limits(limits=n, user_api="blas"):
        yield


def blas_threads() -> dict[str, int]:
    """Threads of every loaded BLAS library, by file name (what threadpoolctl reports)."""
    from threadpoolctl import threadpool_info

    return {
        os.path.basename(i["filepath"]): int(i["num_threads"])
        for i in threadpool_info()
        if i.get("user_api") == "blas"
    }
