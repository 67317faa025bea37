"""One BLAS thread in every process that runs a study's tasks (once per process).

N workers then use N cores and no more, and sums are formed in the same order in
every process, so that a task's result does not depend on where it ran.
"""

from __future__ import annotations

__all__ = ["limit_threads"]

_limited = False


def limit_threads() -> None:
    """Limit BLAS and OpenMP to one thread in this process (once; threadpoolctl)."""
    global _limited
    if _limited:
        return
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    threadpool_limits(limits=1)
    _limited = True
