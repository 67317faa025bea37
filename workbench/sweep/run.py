"""Running a study: this process, a local process pool, or an existing Dask cluster.

Every executor sends the same thing, the task function
:func:`workbench.sweep.task.run_task` with a task's parameters (plain numbers
and strings) and its groups, and gets back plain results; the models are built
and cached by the workers. The main process alone writes the store, one
result at a time as it arrives (with Ctrl-C and SIGTERM deferred while it does),
so the study keeps everything finished when it fails or is interrupted:

* ``workers = 1`` and no scheduler: the tasks run in this process, in order
  (:class:`InProcess`);
* ``workers = N > 1``: N local worker processes (:class:`~workbench.sweep.pool.LocalPool`):
  a dead worker's task is tried again, workers die with this process;
* a scheduler address: :class:`distributed.Client` on an existing Dask cluster
  (:class:`DaskExecutor`; the scheduler retries a dead worker's tasks itself).

At most a bounded number of tasks is in flight at any time. Ctrl-C (or SIGTERM)
is acknowledged at once on the progress stream ("stopping: N tasks running ..."):
no task is started any more, the running ones are waited for at most
:data:`STOP_SECONDS` (a second Ctrl-C: not at all) and then left, and the dataset
and table are written with every finished task. A task that raises is recorded as
failed with its error line and the study goes on.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

from ..core import interrupt
from ..core.errors import OptionError
from ..core.version import __version__
from .cluster import DaskExecutor
from .cluster import connect as _connect
from .folder import (
    DATASET,
    FIGURES,
    SPEC,
    STORE,
    SUMMARY,
    TABLE,
    open_study_folder,
    write_text,
)
from .pool import MAX_ATTEMPTS, Keep, LocalPool, TaskFunction, error_line
from .spec import Study, Task
from .store import TaskStore, build_dataset, missing, write_dataset, write_table
from .task import run_task
from .threads import limit_threads

__all__ = [
    "Outcome",
    "Progress",
    "Executor",
    "InProcess",
    "DaskExecutor",
    "run_study",
    "run_tasks",
    "finish",
    "STORE",
    "DATASET",
    "TABLE",
    "STOP_SECONDS",
]

#: Seconds between snapshots of the dataset while a study runs.
SNAPSHOT_SECONDS = 60.0
#: Longest wait for the tasks running when Ctrl-C (or SIGTERM) arrives, s; then they are left.
STOP_SECONDS = 5.0
#: Failed tasks whose error gets a line of its own on the progress stream (all: table.csv).
SHOWN_FAILURES = 10


@dataclass
class Outcome:
    """What a run of a study did.

    Attributes
    ----------
    total : int
        Tasks of the study (distinct keys).
    skipped : int
        Completed before (``--resume``).
    computed : int
        Completed in this run.
    failed : int
        Failed in this run (recorded with their error).
    interrupted : bool
        Whether Ctrl-C (or SIGTERM) stopped it.
    seconds : float
        Wall time, s.
    executor : str
        ``process``, ``pool:N`` or ``dask:ADDRESS``.
    retried : int
        Tasks tried again because the worker running them died (local pool).
    abandoned : int
        Tasks running when an interrupt came that were left unfinished.
    """

    total: int
    skipped: int
    computed: int
    failed: int
    interrupted: bool
    seconds: float
    executor: str
    retried: int = 0
    abandoned: int = 0


class Progress:
    """Count, rate and time left, on one line of a stream (rewritten on a terminal).

    The line reads ``WHAT: 12/1000 UNIT, ...`` (``sweep: 12/1000 tasks`` by default).
    """

    def __init__(
        self,
        total: int,
        skipped: int,
        stream: TextIO | None = None,
        *,
        what: str = "sweep",
        unit: str = "tasks",
    ) -> None:
        self.total, self.skipped = total, skipped
        self.what, self.unit = what, unit
        self.stream = stream
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self._last = 0.0
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def line(self) -> str:
        """The progress line."""
        elapsed = time.perf_counter() - self.t0
        finished = self.done + self.failed
        rate = finished / elapsed if elapsed > 0 else 0.0
        left = self.total - self.skipped - finished
        eta = left / rate if rate > 0 else float("inf")
        eta_text = "?" if eta == float("inf") else _clock(eta)
        return (
            f"{self.what}: {self.skipped + finished}/{self.total} {self.unit}"
            + (f" ({self.skipped} from before)" if self.skipped else "")
            + (f", {self.failed} failed" if self.failed else "")
            + f", {rate:.2f} {self.unit}/s, {eta_text} left"
        )

    def update(self, ok: bool, force: bool = False) -> None:
        """Count one finished task; print at most twice a second (every 5 s off a terminal)."""
        if ok:
            self.done += 1
        else:
            self.failed += 1
        self.show(force)

    def show(self, force: bool = False) -> None:
        """Print the line if it is time (or ``force``)."""
        if self.stream is None:
            return
        now = time.perf_counter()
        finished = self.done + self.failed == self.total - self.skipped
        if not (force or finished or now - self._last >= (0.5 if self._tty else 5.0)):
            return
        self._last = now
        end = "\n" if not self._tty or finished or force else ""
        self.stream.write(("\r\x1b[K" if self._tty else "") + self.line() + end)
        self.stream.flush()

    def say(self, text: str) -> None:
        """Print ``text`` as a line of its own (at once)."""
        if self.stream is None:
            return
        self.stream.write(("\r\x1b[K" if self._tty else "") + text + "\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# -- executors: each runs tasks and gives every finished one to keep(task, result, error) ----
class Executor(Protocol):
    """What :func:`run_study` needs of a way to run tasks."""

    name: str
    retried: int

    def run(self, keep: Keep) -> None:
        """Run every task; give each finished one to ``keep`` as it arrives."""

    def stop(self) -> int:
        """Start no more tasks; how many are running."""

    def drain(self, keep: Keep, timeout: float) -> None:
        """Keep what the running tasks finish within ``timeout`` s."""

    def abandon(self) -> int:
        """Give up the running tasks; how many there were."""

    def close(self) -> None:
        """Release the workers (killed if tasks are left on them)."""


class InProcess:
    """The tasks, one after the other, in this process (Ctrl-C interrupts the running one).

    Each is run by ``function`` (default :func:`~workbench.sweep.task.run_task`).
    """

    def __init__(self, tasks: list[Task], function: TaskFunction | None = None) -> None:
        self.name = "process"
        self.retried = 0
        self._tasks = tasks
        self._function = function
        self._running = False

    def run(self, keep: Keep) -> None:
        """Run the tasks in order; each result to ``keep`` (Ctrl-C interrupts the running one)."""
        limit_threads()
        fn = run_task if self._function is None else self._function
        for t in self._tasks:
            interrupt.check()
            self._running = True
            try:
                result, error = fn(t.params, t.compute), None
            except Exception as exc:  # a failed task is recorded, the study goes on
                result, error = None, error_line(exc)
            self._running = False
            with interrupt.deferred():
                keep(t, result, error)

    def stop(self) -> int:
        """Start no more; 1 if a task was running (it is interrupted with this process)."""
        return int(self._running)

    def drain(self, keep: Keep, timeout: float) -> None:
        """Nothing to wait for: the running task was interrupted."""
        return None  # the running task was interrupted with this process

    def abandon(self) -> int:
        """Forget the interrupted task; 1 if there was one."""
        left, self._running = int(self._running), False
        return left

    def close(self) -> None:
        """Nothing to release."""
        return None


# -- the study --------------------------------------------------------------------------------
def finish(study: Study, out: Path, store: TaskStore, figures: bool = True) -> dict[str, Any]:
    """Write the dataset, the table, the figures and the summary from the store.

    Returns
    -------
    dict
        Paths written and the summary (see :func:`workbench.sweep.figures.summarise`).
    """
    import json

    from ..core.jsonio import to_jsonable
    from .figures import draw, summarise

    ds = build_dataset(study, store)
    with interrupt.deferred():
        write_dataset(ds, out / DATASET)
        write_table(study, ds, out / TABLE)
    drawn: list[str] = []
    if figures:
        drawn = [str(p) for p in draw(study, ds, out / FIGURES)]
    summary = summarise(study, ds)
    with interrupt.deferred():
        write_text(out, SUMMARY, json.dumps(to_jsonable(summary), indent=1))
    return {
        "dataset": str(out / DATASET),
        "table": str(out / TABLE),
        "figures": drawn,
        "summary": summary,
    }


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _stop(executor: Executor, keep: Keep, meter: Progress, seconds: float) -> int:
    """After Ctrl-C or SIGTERM: say so at once, keep what finishes soon, leave the rest."""
    interrupt.clear()  # acted on here; a second one cuts the wait short
    running = executor.stop()
    done = meter.done + meter.failed + meter.skipped
    if running and executor.name != "process":
        them = "it" if running == 1 else "them"
        wait = f"waiting up to {seconds:g} s for {them} (Ctrl-C again: stop now)"
    else:
        wait, seconds = "the one in this process is left", 0.0
    meter.say(
        f"stopping: {_plural(running, 'task')} running"
        + (f", {wait}" if running else "")
        + f"; {_plural(done, 'finished task')} kept"
    )
    try:
        executor.drain(keep, seconds)
    except KeyboardInterrupt:
        interrupt.clear()
    left = executor.abandon()
    if left:
        them = "it" if left == 1 else "them"
        meter.say(f"stopped: {_plural(left, 'task')} left unfinished (--resume computes {them})")
    return left


def _executor(
    todo: list[Task],
    workers: int,
    client: Any,
    scheduler: str | None,
    on_lost: Callable[[Task, str, int], None],
    function: TaskFunction | None = None,
    prefix: str = "workbench-sweep",
) -> Executor:
    if client is not None:
        return DaskExecutor(todo, client, str(scheduler), function=function, prefix=prefix)
    if workers == 1:
        return InProcess(todo, function)
    return LocalPool(todo, workers, on_lost=on_lost, function=function)


def _check_executor(workers: int, scheduler: str | None) -> None:
    if scheduler is None and (
        isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 512
    ):
        raise OptionError("workers", "an integer in [1, 512]", workers)
    if scheduler is not None and not scheduler.strip():
        raise OptionError("scheduler", "an address such as tcp://HOST:PORT", scheduler)


def run_study(
    study: Study,
    out: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    progress: TextIO | None = sys.stderr,
    on_result: Callable[[Task, bool], None] | None = None,
    stop_seconds: float = STOP_SECONDS,
) -> tuple[Outcome, dict[str, Any]]:
    """Run every task of ``study`` not completed yet; results into the folder ``out``.

    Parameters
    ----------
    study : Study
        The parsed spec.
    out : path-like
        Folder of the study (new, empty, or a study with ``resume``; see
        :func:`workbench.sweep.folder.open_study_folder`): ``lock.json``,
        ``spec.toml``, ``tasks.sqlite``, ``results.nc``, ``table.csv``,
        ``summary.json``, ``figures/``. Held by this process while it runs.
    workers : int
        Local processes (1: this process). Ignored with ``scheduler``. The pool
        spawns fresh interpreters, so a script that calls this with
        ``workers > 1`` needs the usual ``if __name__ == "__main__":`` guard.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``).
    resume : bool
        Go on with a study already in ``out``, skipping its completed tasks.
    progress : text stream, optional
        Where the progress lines go (None: nowhere).
    on_result : callable, optional
        Called as ``on_result(task, ok)`` after each result is stored.
    stop_seconds : float
        Longest wait for the running tasks after Ctrl-C or SIGTERM, s.

    Returns
    -------
    (Outcome, dict)
        What ran, and what :func:`finish` wrote. On Ctrl-C the dataset and
        table are written with what is done and KeyboardInterrupt propagates.
    """
    out = Path(out)
    _check_executor(workers, scheduler)
    client = _connect(scheduler) if scheduler else None  # no folder for a cluster not there
    ended = "failed"
    try:
        lock = open_study_folder(out, resume)
        try:
            store = TaskStore(out / STORE)
            try:
                result = _run(
                    study, out, store, workers, client, scheduler, progress, on_result, stop_seconds
                )
            finally:
                store.close()
            ended = "interrupted" if result[0].interrupted else "complete"
            return result
        except KeyboardInterrupt:
            ended = "interrupted"
            raise
        finally:
            lock.release(ended=ended)
    finally:
        if client is not None:
            client.close()


def _run(
    study: Study,
    out: Path,
    store: TaskStore,
    workers: int,
    client: Any,
    scheduler: str | None,
    progress: TextIO | None,
    on_result: Callable[[Task, bool], None] | None,
    stop_seconds: float,
) -> tuple[Outcome, dict[str, Any]]:
    t0 = time.perf_counter()
    with interrupt.deferred():
        write_text(out, SPEC, study.text)
        store.set_meta("spec", study.text)
        store.set_meta("workbench_version", __version__)
    todo = missing(study, store.done())
    total = len({t.key for t in study.tasks})
    skipped = total - len(todo)
    meter = Progress(total, skipped, progress)
    outcome = Outcome(total, skipped, 0, 0, False, 0.0, "")
    last_snapshot = time.perf_counter()

    def lost(task: Task, reason: str, attempt: int) -> None:
        store.record_lost(task.key, session, reason)
        meter.say(
            f"sweep: the worker running task {study.label(task.index)} died ({reason}); "
            f"trying it again (attempt {attempt + 1} of {MAX_ATTEMPTS})"
        )

    def keep(task: Task, result: dict[str, Any] | None, error: str | None) -> None:
        nonlocal last_snapshot
        store.record(task.key, session, result, error)
        ok = error is None
        outcome.computed += ok
        outcome.failed += not ok
        if not ok and outcome.failed <= SHOWN_FAILURES:
            more = " (further failures: in table.csv)" if outcome.failed == SHOWN_FAILURES else ""
            meter.say(f"sweep: task {study.label(task.index)} failed: {error}{more}")
        meter.update(ok)
        if on_result is not None:
            on_result(task, ok)
        if time.perf_counter() - last_snapshot > SNAPSHOT_SECONDS:
            write_dataset(build_dataset(study, store), out / DATASET)
            last_snapshot = time.perf_counter()

    executor = _executor(todo, workers, client, scheduler, lost)
    outcome.executor = executor.name
    session = store.new_session(executor.name)
    meter.show(force=True)
    if client is not None:
        from .cluster import allocator_note

        note = allocator_note(client)
        if note:
            meter.say(note)
    try:
        executor.run(keep)
    except KeyboardInterrupt:
        outcome.abandoned = _stop(executor, keep, meter, stop_seconds)
        outcome.interrupted = True
        outcome.seconds = time.perf_counter() - t0
        meter.show(force=True)
        interrupt.clear()
        with interrupt.deferred():
            ds = build_dataset(study, store)
            write_dataset(ds, out / DATASET)
            write_table(study, ds, out / TABLE)
        raise
    finally:
        outcome.retried = executor.retried
        executor.close()
    outcome.seconds = time.perf_counter() - t0
    return outcome, finish(study, out, store)


def run_tasks(
    tasks: list[Task],
    *,
    function: TaskFunction | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    progress: TextIO | None = sys.stderr,
    what: str = "sweep",
    unit: str = "tasks",
) -> dict[str, tuple[dict[str, Any] | None, str | None]]:
    """Run ``tasks`` on the executors of a study, without a study folder or a store.

    The same executors as :func:`run_study` (this process, a local pool whose dead
    workers' tasks are tried again, a Dask cluster), the same progress line
    (``WHAT: n/N UNIT, rate, time left``), a failed task recorded with its error line.
    On Ctrl-C (or SIGTERM) the running tasks are given up and KeyboardInterrupt propagates.

    Parameters
    ----------
    tasks : list of Task
        The tasks (distinct keys).
    function : TaskFunction, optional
        What runs a task (default :func:`~workbench.sweep.task.run_task`): a module-level
        function or a picklable object, called as ``function(params, compute)``.
    workers : int
        Local processes (1: this process). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``).
    progress : text stream, optional
        Where the progress lines go (None: nowhere).
    what, unit : str
        Words of the progress line.

    Returns
    -------
    dict
        Task key -> ``(result, None)`` or ``(None, error line)``.
    """
    _check_executor(workers, scheduler)
    client = _connect(scheduler) if scheduler else None
    meter = Progress(len(tasks), 0, progress, what=what, unit=unit)
    got: dict[str, tuple[dict[str, Any] | None, str | None]] = {}

    def keep(task: Task, result: dict[str, Any] | None, error: str | None) -> None:
        got[task.key] = (result, error)
        meter.update(error is None)

    def lost(task: Task, reason: str, attempt: int) -> None:
        meter.say(
            f"{what}: the worker running {task.key} died ({reason}); "
            f"trying it again (attempt {attempt + 1} of {MAX_ATTEMPTS})"
        )

    try:
        executor = _executor(tasks, workers, client, scheduler, lost, function, f"workbench-{what}")
        meter.show(force=True)
        try:
            executor.run(keep)
        except KeyboardInterrupt:
            interrupt.clear()
            executor.stop()
            left = executor.abandon()
            meter.say(f"{what}: stopped, {len(got)} of {len(tasks)} {unit} done, {left} left")
            raise
        finally:
            executor.close()
    finally:
        if client is not None:
            client.close()
    return got
