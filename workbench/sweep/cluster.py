"""Dask workers for studies: the allocator setting the tasks need, a local cluster that has it.

Dask's nanny starts every worker process with ``MALLOC_TRIM_THRESHOLD_=65536``
(its ``distributed.nanny.pre-spawn-environ``), so that freed memory goes back to
the system at once. Setting that variable at all turns off glibc's dynamic
thresholds: every array above 128 kB is then a fresh memory mapping, zeroed page
by page on first touch, and a study's tasks make many (1e5 complex frequencies
are 1.6 MB). Measured on design-and-margin tasks of ``studies/robustness.toml``
(one worker process, the design cached): 25 ms and no page fault per task with
glibc's defaults, 48 ms and 5100 page faults with the variable set (the code
before the margin was made faster: 0.19 s against 1.0 s, 190k page faults).

The fix is Dask's own: ``distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_``
set to None (null in YAML) before the nanny starts, so that the worker process
has glibc's defaults. :func:`local_cluster` starts its workers so;
:data:`WORKER_CONFIG_YAML` is the file a user puts into ``~/.config/dask/`` (or
the folder ``DASK_CONFIG`` names) on every machine that runs ``dask worker``
(the ``DASK_DISTRIBUTED__...`` environment variables cannot say it: Dask lowers
the case of the name). :func:`allocator_note` tells, when a study connects to a
cluster, how many of its workers run with the variable set.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

__all__ = [
    "TRIM_VARIABLE",
    "WORKER_CONFIG",
    "WORKER_CONFIG_YAML",
    "local_cluster",
    "worker_trim_threshold",
    "allocator_note",
]

#: The glibc variable Dask's nanny sets in its workers.
TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"

#: Dask configuration under which a nanny starts its worker with glibc's allocator defaults.
WORKER_CONFIG: dict[str, Any] = {f"distributed.nanny.pre-spawn-environ.{TRIM_VARIABLE}": None}

#: The same as a Dask configuration file (``~/.config/dask/workbench.yaml``).
WORKER_CONFIG_YAML = f"""\
distributed:
  nanny:
    pre-spawn-environ:
      {TRIM_VARIABLE}: null   # glibc's dynamic thresholds (workbench studies)
"""


@contextlib.contextmanager
def local_cluster(workers: int = 1, threads: int = 1) -> Iterator[Any]:
    """A Dask ``LocalCluster`` on 127.0.0.1 whose workers have glibc's allocator defaults.

    Worker processes (one nanny each), the scheduler on an ephemeral port, no
    dashboard; closed on leaving the block. A ``MALLOC_TRIM_THRESHOLD_`` in this
    process's own environment is still passed on (it is the user's).

    Parameters
    ----------
    workers : int
        Worker processes.
    threads : int
        Threads per worker (1: one task at a time per process, as the local pool).

    Yields
    ------
    distributed.LocalCluster
    """
    import dask
    from distributed import LocalCluster

    with dask.config.set(WORKER_CONFIG):  # read by each nanny as it is made
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=threads,
            processes=True,
            protocol="tcp",
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address=None,
        )
    try:
        yield cluster
    finally:
        cluster.close()


def worker_trim_threshold() -> str | None:
    """``MALLOC_TRIM_THRESHOLD_`` of this process (run on each worker), None if not set."""
    return os.environ.get(TRIM_VARIABLE)


def allocator_note(client: Any) -> str | None:
    """One line when workers of ``client``'s cluster run with the trim threshold set, else None."""
    try:
        found = client.run(worker_trim_threshold, on_error="return")
    except Exception:  # noqa: BLE001 - a check, never a reason to stop a study
        return None
    values = [v for v in found.values() if isinstance(v, str)]
    if not values:
        return None
    return (
        f"sweep: {len(values)} of {len(found)} Dask workers run with "
        f"{TRIM_VARIABLE}={values[0]} (Dask's nanny sets it), which makes these tasks about "
        f"2x slower; start them with {WORKER_CONFIG} in their Dask configuration (README)"
    )
