"""The local process pool of a study: workers that die with it, tasks that outlive a worker.

Each of the N workers is a :class:`concurrent.futures.ProcessPoolExecutor` of one
fresh (spawned) process with at most :data:`DEPTH` tasks given to it at a time, so
the pool always knows which task a worker is running: the oldest one given to it
and not finished. When a worker dies (killed, out of memory, a crash in native
code), the executor reports ``BrokenProcessPool`` for every task given to it; then

* the task it was running is tried again on a new worker, up to
  :data:`MAX_ATTEMPTS` times in all; after that it is recorded as failed with the
  worker's exit reason (``killed by signal SIGKILL``), and the study goes on;
* the tasks queued behind it were not started: they go back to the queue as they are;
* a new worker takes the dead one's place.

A task's result depends on its parameters only (:mod:`workbench.sweep.task`), so a
retried task gives the bits an undisturbed run gives.

Workers die with the process that started them: each asks the kernel for SIGKILL
when its parent ends (``prctl(PR_SET_PDEATHSIG)``; elsewhere a watchdog thread
that ends the worker when its parent is gone), so a sweep killed outright
(SIGKILL, a crash) leaves no worker running, and with them gone multiprocessing's
resource tracker ends too. Workers ignore SIGINT: Ctrl-C reaches the whole
process group, and only the parent decides (see :meth:`LocalPool.stop`).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from ..core import interrupt
from ..core.errors import RunFailure
from .spec import Task
from .task import run_task
from .threads import limit_threads

__all__ = [
    "LocalPool",
    "Keep",
    "TaskFunction",
    "MAX_ATTEMPTS",
    "DEPTH",
    "die_with_parent",
    "worker_init",
    "error_line",
    "exit_reason",
]

#: Attempts at a task whose worker died, in all, before it is recorded as failed.
MAX_ATTEMPTS = 3
#: Tasks given to one worker at a time (the one it runs and the next, so it never waits).
DEPTH = 2
#: Seconds between two looks at the parent by the watchdog (where prctl is missing).
WATCH_SECONDS = 0.5
#: Longest wait for the exit status of a worker whose death the pool has seen, s.
EXIT_SECONDS = 10.0
_PR_SET_PDEATHSIG = 1

#: ``keep(task, result, error)``: record one finished task (result or error line).
Keep = Callable[[Task, dict[str, Any] | None, str | None], None]

#: ``function(params, compute) -> result``: what a worker runs for one task (default
#: :func:`workbench.sweep.task.run_task`); a module-level function or a picklable object.
TaskFunction = Callable[[dict[str, Any], tuple[str, ...]], dict[str, Any]]


def error_line(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line (at most 500 characters)."""
    text = " ".join(str(exc).split()) or "no message"
    return f"{type(exc).__name__}: {text}"[:500]


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_SECONDS)
    os._exit(1)


def die_with_parent(parent: int) -> str:
    """Make this process end when its parent ``parent`` (a PID) does; how it is done.

    On Linux the kernel sends SIGKILL to this process when the parent ends
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes); a parent that ended before
    the call is caught by comparing ``os.getppid()`` after it. Elsewhere a daemon
    thread looks at the parent every :data:`WATCH_SECONDS` and ends the process.

    Returns
    -------
    str
        ``prctl`` or ``watchdog``.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        prctl = None
    if prctl is not None and prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
        if os.getppid() != parent:
            os._exit(1)  # the parent ended before the kernel was told
        return "prctl"
    threading.Thread(target=_watch, args=(parent,), name="parent-watch", daemon=True).start()
    return "watchdog"


def worker_init(parent: int) -> None:
    """Initializer of a pool worker: ignore SIGINT, die with ``parent``, one BLAS thread."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)
    limit_threads()


def exit_reason(process: Any) -> str:
    """How a worker process ended, in words (``process 123 killed by signal SIGKILL``)."""
    if process is None:
        return "its exit status is unknown"
    code = process.exitcode
    deadline = time.monotonic() + EXIT_SECONDS
    while code is None and time.monotonic() < deadline:
        # Its pipe closed as it died and the kernel has not reported it yet, or the
        # executor's own thread reaped it first (our waitpid then fails) and has not yet
        # stored the status: wait (bounded), letting that thread run.
        with contextlib.suppress(Exception):
            process.join(0.05)
        code = process.exitcode
        if code is None:
            time.sleep(0.01)
    if code is None:
        return f"process {process.pid} stopped answering"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        return f"process {process.pid} killed by signal {name}"
    return f"process {process.pid} exited with status {code}"


@dataclass
class _Worker:
    """One worker: a one-process executor and the tasks given to it, oldest first."""

    executor: ProcessPoolExecutor
    given: list[tuple[Future, Task]] = field(default_factory=list)
    process: Any = None  # its multiprocessing.Process, once started
    function: TaskFunction | None = None  # None: run_task (looked up when submitted)

    def submit(self, task: Task) -> None:
        fn = run_task if self.function is None else self.function
        self.given.append((self.executor.submit(fn, task.params, task.compute), task))
        if self.process is None:  # spawned by the first submit; kept for its exit code
            procs = getattr(self.executor, "_processes", None) or {}
            self.process = next(iter(procs.values()), None)

    def kill(self) -> None:
        if self.process is not None and self.process.is_alive():
            with contextlib.suppress(OSError):
                self.process.kill()
        self.executor.shutdown(wait=False, cancel_futures=True)


class LocalPool:
    """N local worker processes running the tasks of a study (see the module notes).

    Parameters
    ----------
    tasks : list of Task
        The tasks, in order.
    workers : int
        Worker processes.
    on_lost : callable, optional
        ``on_lost(task, reason, attempt)`` when a task's worker died and the task
        is tried again (``attempt``: the attempt that was lost, from 1).
    max_attempts : int
        Attempts at a task whose worker dies, in all.
    function : TaskFunction, optional
        What a worker runs for a task (default :func:`~workbench.sweep.task.run_task`).
    """

    def __init__(
        self,
        tasks: list[Task],
        workers: int,
        *,
        on_lost: Callable[[Task, str, int], None] | None = None,
        max_attempts: int = MAX_ATTEMPTS,
        function: TaskFunction | None = None,
    ) -> None:
        self.name = f"pool:{workers}"
        self._function = function
        self._todo = collections.deque(tasks)
        self._ctx = multiprocessing.get_context("spawn")
        self._parent = os.getpid()
        self._workers = [self._new() for _ in range(workers)]
        self._attempts: collections.Counter[str] = collections.Counter()
        self._on_lost = on_lost
        self._max = max_attempts
        self._stopped = False
        self._waiting: set[Future] = set()
        self._deaths = 0  # worker deaths since the last task that finished
        self.retried = 0

    def _new(self) -> _Worker:
        return _Worker(
            ProcessPoolExecutor(
                1, mp_context=self._ctx, initializer=worker_init, initargs=(self._parent,)
            ),
            function=self._function,
        )

    def _fill(self) -> None:
        if self._stopped:
            return
        for n in range(len(self._workers)):
            while len(self._workers[n].given) < DEPTH and self._todo:
                w, t = self._workers[n], self._todo.popleft()
                try:
                    w.submit(t)
                except BrokenProcessPool:  # it died: what it was given is harvested as lost
                    self._todo.appendleft(t)
                    if w.given:
                        break
                    w.kill()  # it died idle: nothing to try again
                    self._count_death(exit_reason(w.process))
                    self._workers[n] = self._new()

    def _harvest(self, keep: Keep) -> None:
        """Keep every finished task in order; replace the workers that died."""
        for n, w in enumerate(self._workers):
            while w.given and w.given[0][0].done():
                f, t = w.given[0]
                exc = f.exception()
                if isinstance(exc, BrokenProcessPool):
                    self._dead(n, w, keep)
                    break
                with interrupt.deferred():  # recorded and taken off together
                    w.given.pop(0)
                    self._waiting.discard(f)
                    keep(
                        t,
                        f.result() if exc is None else None,
                        None if exc is None else error_line(exc),
                    )
                self._deaths = 0

    def _dead(self, n: int, w: _Worker, keep: Keep) -> None:
        """Worker ``n`` died: its running task is tried again (or failed), the rest requeued."""
        reason = exit_reason(w.process)
        (_, victim), *rest = w.given
        w.given = []
        w.kill()
        if self._stopped:  # stopping: what it ran is left, like every running task
            self._workers[n] = self._new()
            return
        self._attempts[victim.key] += 1
        attempt = self._attempts[victim.key]
        again = [t for _, t in rest]
        if attempt >= self._max:
            with interrupt.deferred():
                keep(
                    victim,
                    None,
                    f"WorkerDied: the worker running it died {attempt} time"
                    + ("s" if attempt != 1 else "")
                    + f" (last: {reason})",
                )
        else:
            again.insert(0, victim)
            self.retried += 1
            if self._on_lost is not None:
                self._on_lost(victim, reason, attempt)
        self._todo.extendleft(reversed(again))
        self._count_death(reason)
        self._workers[n] = self._new()

    def _count_death(self, reason: str) -> None:
        self._deaths += 1
        if self._deaths > self._max * len(self._workers):
            raise RunFailure(
                f"the workers of the pool keep dying before they finish a task (last: {reason})"
            )

    def run(self, keep: Keep) -> None:
        """Run every task; each result goes to ``keep`` as it arrives (in this thread)."""
        self._fill()
        while any(w.given for w in self._workers):
            wait([f for w in self._workers for f, _ in w.given], return_when=FIRST_COMPLETED)
            self._harvest(keep)
            self._fill()

    def stop(self) -> int:
        """Give no more tasks; the number of tasks running now (:meth:`drain` waits for them)."""
        self._stopped = True
        self._waiting = {w.given[0][0] for w in self._workers if w.given}
        return len(self._waiting)

    def drain(self, keep: Keep, timeout: float) -> None:
        """Keep what the tasks running at :meth:`stop` finish within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            self._harvest(keep)
            self._waiting = {f for f in self._waiting if not f.done()}
            left = deadline - time.monotonic()
            if not self._waiting or left <= 0:
                return
            wait(list(self._waiting), timeout=left, return_when=FIRST_COMPLETED)

    def abandon(self) -> int:
        """Kill the workers; the number of tasks they were running (not kept)."""
        left = sum(1 for w in self._workers if w.given and not w.given[0][0].done())
        for w in self._workers:
            w.kill()
            w.given = []
        return left

    def close(self) -> None:
        """End the workers (at once if tasks are left, else as they finish)."""
        for w in self._workers:
            if w.given:
                w.kill()
            else:
                w.executor.shutdown(wait=True)
        self._workers = []
