"""Studies on Dask: the executor, the allocator setting the workers need, a local cluster.

:class:`DaskExecutor` runs a study's tasks on an existing cluster through a
``distributed.Client`` (:func:`connect`), in batches when they are short.

Dask's nanny starts every worker process with ``MALLOC_TRIM_THRESHOLD_=65536``
(its ``distributed.nanny.pre-spawn-environ``), so that freed memory goes back to
the system at once. Setting that variable at all turns off glibc's dynamic
thresholds: every array above 128 kB is then a fresh memory mapping, zeroed page
by page on first touch, and a study's tasks make many (1e5 complex frequencies
are 1.6 MB). Measured on design-and-margin tasks of ``studies/robustness.toml``
(one process, the design cached, load about 15 on 2 cores): 25 ms of CPU and no
page fault per task with glibc's defaults, 48 ms and 5100 page faults with the
variable set (the dense margin of before: 0.19 s against 1.0 s, 190k page faults).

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

import collections
import contextlib
import itertools
import os
import statistics
import time
from collections.abc import Iterator
from typing import Any

from ..core import interrupt
from ..core.errors import OptionError, RunFailure
from .pool import Keep, TaskFunction, error_line
from .spec import Task
from .task import run_task

__all__ = [
    "TRIM_VARIABLE",
    "WORKER_CONFIG",
    "WORKER_CONFIG_YAML",
    "BATCH_SECONDS",
    "MOST_BATCHED",
    "local_cluster",
    "worker_trim_threshold",
    "allocator_note",
    "connect",
    "run_batch",
    "DaskExecutor",
]

#: The glibc variable Dask's nanny sets in its workers.
TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"

#: Dask configuration under which a nanny starts its worker with glibc's allocator defaults.
WORKER_CONFIG: dict[str, Any] = {f"distributed.nanny.pre-spawn-environ.{TRIM_VARIABLE}": None}

#: Work in one Dask task, s: short tasks of a study go to Dask several at a time.
BATCH_SECONDS = 0.5
#: Most tasks of a study in one Dask task.
MOST_BATCHED = 64
#: Seconds between two questions to the scheduler about the threads of its cluster.
WINDOW_SECONDS = 5.0

#: The same as a Dask configuration file (``~/.config/dask/workbench.yaml``).
WORKER_CONFIG_YAML = f"""\
distributed:
  nanny:
    pre-spawn-environ:
      {TRIM_VARIABLE}: null   # glibc's dynamic thresholds (workbench studies)
"""


@contextlib.contextmanager
def local_cluster(
    workers: int = 1, threads: int = 1, *, processes: bool = True, glibc_defaults: bool = True
) -> Iterator[Any]:
    """A Dask ``LocalCluster`` on 127.0.0.1 whose workers have glibc's allocator defaults.

    The scheduler on an ephemeral port, no dashboard; closed on leaving the block,
    and this process's environment left as it was (a nanny writes its variables
    into the process that runs it). A ``MALLOC_TRIM_THRESHOLD_`` in this process's
    own environment is still passed on (it is the user's).

    Parameters
    ----------
    workers : int
        Workers.
    threads : int
        Threads per worker (1: one task at a time per process, as the local pool).
    processes : bool
        Worker processes, each started by a nanny (else threads of this process).
    glibc_defaults : bool
        Start the workers without Dask's ``MALLOC_TRIM_THRESHOLD_`` (False: with it,
        as Dask does; for comparison).

    Yields
    ------
    distributed.LocalCluster
    """
    import dask
    from distributed import LocalCluster

    saved = dict(os.environ)
    with dask.config.set(WORKER_CONFIG if glibc_defaults else {}):  # read by each nanny made
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=threads,
            processes=processes,
            protocol="tcp",
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address=None,
            # the scheduler's HTTP server (no dashboard) defaults to port 8787: with it in
            # use elsewhere it warns and moves; on a free port of its own from the start
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        )
    try:
        yield cluster
    finally:
        cluster.close()
        for name in set(os.environ) | set(saved):
            if os.environ.get(name) != saved.get(name):
                if name in saved:
                    os.environ[name] = saved[name]
                else:
                    del os.environ[name]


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


# -- running a study's tasks on a cluster -----------------------------------------------------
def connect(address: str) -> Any:
    """A :class:`distributed.Client` of the scheduler at ``address``, or RunFailure."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - installed with the workbench
        raise OptionError("scheduler", "usable with dask.distributed installed", address) from None
    try:
        return Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise RunFailure(f"no Dask scheduler at {address}: {error_line(exc)}") from None


def run_batch(
    batch: list[tuple[dict[str, Any], tuple[str, ...]]], function: TaskFunction | None = None
) -> list[tuple[Any, Any]]:
    """Tasks of a study one after the other (one Dask task): ``(result, None)`` or
    ``(None, error line)`` for each, as the local executors record them; each task run
    by ``function`` (default :func:`~workbench.sweep.task.run_task`)."""
    fn = run_task if function is None else function
    out: list[tuple[Any, Any]] = []
    for params, compute in batch:
        try:
            out.append((fn(params, compute), None))
        except Exception as exc:  # a failed task is recorded, the batch goes on
            out.append((None, error_line(exc)))
    return out


def _window(threads: int) -> int:
    return max(4 * threads, 8)


class DaskExecutor:
    """The tasks on a Dask cluster through ``client``: a window of Dask tasks in flight.

    A Dask task costs its scheduler, worker and client a few milliseconds (tens on a
    loaded machine) whatever it computes, as much as a design-and-margin task of the
    robustness study. So short tasks go to Dask in batches: as results come in, the
    batch grows to about :data:`BATCH_SECONDS` of work (at most
    :data:`MOST_BATCHED` tasks), and each task of a batch is recorded on its own (its
    result or its error) when the batch returns. The scheduler retries a batch whose
    worker died, and a task's result depends on its parameters only, so a batch gives
    the bits its tasks give one by one. A batch that fails as a whole (its worker
    died every time the scheduler tried it) is run again a task at a time, so that
    only the task that kills its worker is recorded as failed.

    ``function`` is what runs a task (default :func:`~workbench.sweep.task.run_task`);
    ``prefix`` begins the Dask keys of its batches.
    """

    def __init__(
        self,
        tasks: list[Task],
        client: Any,
        address: str,
        *,
        function: TaskFunction | None = None,
        prefix: str = "workbench-sweep",
    ) -> None:
        self.name = f"dask:{address}"
        self._function, self._prefix = function, prefix
        self.retried = 0
        self._client = client
        self._todo = iter(tasks)
        self._flight: dict[str, tuple[Any, list[Task]]] = {}
        self._stopped = False
        self._ac: Any = None
        self._window = (0, -float("inf"))  # (Dask tasks in flight, when the cluster was asked)
        self._seconds: collections.deque[float] = collections.deque(maxlen=32)
        self._batch = 1
        self._alone: collections.deque[Task] = collections.deque()  # of batches that failed

    def _size(self) -> int:
        """Dask tasks to keep in flight: from the cluster's threads, asked every few seconds."""
        size, asked = self._window
        now = time.monotonic()
        if now - asked > WINDOW_SECONDS:  # not a round trip to the scheduler per task
            size = _window(sum(self._client.nthreads().values()) or 1)
            self._window = (size, now)
        return size

    def _fill(self) -> None:
        window = self._size()
        while not self._stopped and len(self._flight) < window:
            if self._alone:
                batch = [self._alone.popleft()]
            else:
                batch = list(itertools.islice(self._todo, self._batch))
            if not batch:
                return
            key = f"{self._prefix}-{batch[0].key}" + (f"-{len(batch)}" if len(batch) > 1 else "")
            extra = () if self._function is None else (self._function,)
            f = self._client.submit(
                run_batch, [(t.params, t.compute) for t in batch], *extra, key=key, pure=False
            )
            self._flight[f.key] = (f, batch)
            self._ac.add(f)

    def _take(self, f: Any, keep: Keep, gathered: Any = None) -> None:
        """Keep the tasks of the finished ``f``; its result ``gathered`` already, or fetched."""
        entry = self._flight.get(f.key)
        if entry is None:
            return
        batch = entry[1]
        done: list[tuple[Any, Any]]
        if f.status == "error" and len(batch) > 1:
            # not a task's error (those are in its result): its worker kept dying. Each
            # task goes again on its own, so that only the one that kills it fails.
            del self._flight[f.key]
            self._alone.extend(batch)
            f.release()
            return
        if f.status == "error":
            done = [(None, error_line(f.exception()))] * len(batch)
        elif f.status == "cancelled":
            done = [(None, "CancelledError: the cluster cancelled the task")] * len(batch)
        else:
            done = f.result() if gathered is None else gathered
        with interrupt.deferred():
            del self._flight[f.key]
            for t, (result, error) in zip(batch, done, strict=True):
                keep(t, result, error)
        f.release()
        self._seconds.extend(float(r["seconds"]) for r, _ in done if r is not None)
        if self._seconds:
            typical = max(statistics.median(self._seconds), 1e-6)
            self._batch = max(1, min(MOST_BATCHED, int(BATCH_SECONDS / typical)))

    def run(self, keep: Keep) -> None:
        """Submit a window of batches, keep each as it completes, submit the next."""
        from distributed import as_completed

        # results gathered by the client's event loop as they finish, not one by one here
        self._ac = as_completed(loop=self._client.loop, with_results=True, raise_errors=False)
        self._fill()
        for f, gathered in self._ac:
            self._take(f, keep, gathered if f.status == "finished" else None)
            self._fill()

    def stop(self) -> int:
        """Submit no more; the number of tasks in flight."""
        self._stopped = True
        return sum(len(batch) for _, batch in self._flight.values())

    def drain(self, keep: Keep, timeout: float) -> None:
        """Keep what the tasks in flight finish within ``timeout`` s."""
        from distributed import wait

        deadline = time.monotonic() + timeout
        while self._flight:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            try:
                done, _ = wait(
                    [f for f, _ in self._flight.values()],
                    timeout=left,
                    return_when="FIRST_COMPLETED",
                )
            except TimeoutError:
                return
            for f in done:
                self._take(f, keep)

    def abandon(self) -> int:
        """Cancel the tasks in flight; how many there were."""
        left = sum(len(batch) for _, batch in self._flight.values())
        if self._flight:
            self._client.cancel([f for f, _ in self._flight.values()])
            self._flight.clear()
        return left

    def close(self) -> None:
        """Cancel what is left in flight (the client is closed by its owner)."""
        self.abandon()
