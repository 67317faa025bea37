"""Running a study: this process, a local process pool, or an existing Dask cluster.

Every executor sends the same thing, the task function
:func:`workbench.sweep.task.run_task` with a task's parameters (plain numbers
and strings) and its groups, and gets back plain results; the models are built
and cached by the workers. The main process alone writes the store, one
result at a time as it arrives, so the study keeps everything finished when
it fails or is interrupted:

* ``workers = 1`` and no scheduler: the tasks run in this process, in order;
* ``workers = N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` of N
  fresh (spawned) processes, each limited to one BLAS thread, ignoring SIGINT
  (Ctrl-C reaches the whole process group; only this process decides);
* a scheduler address: :class:`distributed.Client` on an existing Dask cluster.

At most a bounded number of tasks is in flight at any time, so Ctrl-C
cancels the rest at once; the tasks already running are waited for and kept
(a second Ctrl-C abandons them). A task that raises is recorded as failed with
its error line and the study goes on.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from .. import __version__, interrupt
from ..errors import OptionError, RunFailure
from .spec import Study, Task
from .store import TaskStore, build_dataset, missing, write_dataset, write_table
from .task import limit_threads, run_task

__all__ = ["Outcome", "Progress", "run_study", "finish", "STORE", "DATASET", "TABLE"]

STORE = "tasks.sqlite"
DATASET = "results.nc"
TABLE = "table.csv"
#: Seconds between snapshots of the dataset while a study runs.
SNAPSHOT_SECONDS = 60.0
#: Longest wait for the tasks running when Ctrl-C arrives, s.
DRAIN_SECONDS = 120.0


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
    """

    total: int
    skipped: int
    computed: int
    failed: int
    interrupted: bool
    seconds: float
    executor: str


class Progress:
    """Count, rate and time left, on one line of a stream (rewritten on a terminal)."""

    def __init__(self, total: int, skipped: int, stream: TextIO | None = None) -> None:
        self.total, self.skipped = total, skipped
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
            f"sweep: {self.skipped + finished}/{self.total} tasks"
            + (f" ({self.skipped} from before)" if self.skipped else "")
            + (f", {self.failed} failed" if self.failed else "")
            + f", {rate:.2f} tasks/s, {eta_text} left"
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


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _error_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "no message"
    return f"{type(exc).__name__}: {text}"[:500]


# -- executors: each yields (task, result or None, error or None) as tasks finish ---------------
Outcomes = Generator[tuple[Task, dict[str, Any] | None, str | None], None, None]


def _in_process(tasks: list[Task]) -> Outcomes:
    limit_threads()
    for t in tasks:
        interrupt.check()
        try:
            result = run_task(t.params, t.compute)
        except Exception as exc:  # a failed task is recorded, the study goes on
            yield t, None, _error_line(exc)
        else:
            yield t, result, None


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_threads()


def _window(workers: int) -> int:
    return max(4 * workers, 8)


def _pool(tasks: list[Task], workers: int) -> Outcomes:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    ex = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init)
    queue = iter(tasks)
    running: dict[Any, Task] = {}

    def fill() -> None:
        while len(running) < _window(workers):
            t = next(queue, None)
            if t is None:
                return
            running[ex.submit(run_task, t.params, t.compute)] = t

    def harvest(futures: Any) -> Outcomes:
        for f in futures:
            t = running.pop(f)
            exc = f.exception()
            if exc is None:
                yield t, f.result(), None
            else:
                if isinstance(exc, KeyboardInterrupt | SystemExit):
                    raise RunFailure(f"a worker of the pool stopped: {_error_line(exc)}")
                yield t, None, _error_line(exc)

    try:
        fill()
        while running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            yield from harvest(done)
            fill()
    except KeyboardInterrupt:
        # keep what is running: cancel the rest, wait (bounded) for the ones started
        for f in list(running):
            if f.cancel():
                running.pop(f)
        try:
            done, _ = wait(list(running), timeout=DRAIN_SECONDS)
            yield from harvest([f for f in done if not f.cancelled()])
        except KeyboardInterrupt:  # a second Ctrl-C: leave them
            pass
        raise
    finally:
        ex.shutdown(wait=False, cancel_futures=True)


def _connect(address: str) -> Any:
    """A :class:`distributed.Client` of the scheduler at ``address``, or RunFailure."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - installed with the workbench
        raise OptionError("scheduler", "usable with dask.distributed installed", address) from None
    try:
        return Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise RunFailure(f"no Dask scheduler at {address}: {_error_line(exc)}") from None


def _dask(tasks: list[Task], address: str, client: Any = None) -> Outcomes:
    from distributed import as_completed

    own = client is None
    client = _connect(address) if own else client
    try:
        threads = sum(client.nthreads().values()) or 1
        queue = iter(tasks)
        running: dict[Any, Task] = {}
        futures: dict[Any, Any] = {}
        ac = as_completed(loop=client.loop)

        def fill() -> None:
            while len(running) < _window(threads):
                t = next(queue, None)
                if t is None:
                    return
                f = client.submit(
                    run_task, t.params, t.compute, key=f"workbench-sweep-{t.key}", pure=False
                )
                running[f.key] = t
                futures[f.key] = f
                ac.add(f)

        fill()
        try:
            for f in ac:
                t = running.pop(f.key)
                futures.pop(f.key, None)
                if f.status == "error":
                    yield t, None, _error_line(f.exception())
                elif f.status == "cancelled":
                    yield t, None, "CancelledError: the cluster cancelled the task"
                else:
                    yield t, f.result(), None
                f.release()
                fill()
        except BaseException:
            if futures:
                client.cancel(list(futures.values()))
            raise
    finally:
        if own:
            client.close()


# -- the study --------------------------------------------------------------------------------
def _prepare(out: Path, resume: bool) -> None:
    if (out / STORE).exists() and not resume:
        raise OptionError("out", "a folder without a study in it (or give --resume)", str(out))
    if out.exists() and not out.is_dir():
        raise OptionError("out", "a folder", str(out))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a folder that can be made", f"{out}: {exc.strerror}") from None


def finish(study: Study, out: Path, store: TaskStore, figures: bool = True) -> dict[str, Any]:
    """Write the dataset, the table, the figures and the summary from the store.

    Returns
    -------
    dict
        Paths written and the summary (see :func:`workbench.sweep.figures.summarise`).
    """
    from .figures import draw, summarise

    ds = build_dataset(study, store)
    with interrupt.deferred():
        write_dataset(ds, out / DATASET)
        write_table(study, ds, out / TABLE)
    drawn: list[str] = []
    if figures:
        drawn = [str(p) for p in draw(study, ds, out / "figures")]
    summary = summarise(study, ds)
    with interrupt.deferred():
        import json

        from ..jsonio import to_jsonable

        tmp = out / "summary.json.part"
        tmp.write_text(json.dumps(to_jsonable(summary), indent=1))
        os.replace(tmp, out / "summary.json")
    return {
        "dataset": str(out / DATASET),
        "table": str(out / TABLE),
        "figures": drawn,
        "summary": summary,
    }


def run_study(
    study: Study,
    out: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    progress: TextIO | None = sys.stderr,
    on_result: Callable[[Task, bool], None] | None = None,
) -> tuple[Outcome, dict[str, Any]]:
    """Run every task of ``study`` not completed yet; results into the folder ``out``.

    Parameters
    ----------
    study : Study
        The parsed spec.
    out : path-like
        Folder of the study: ``spec.toml``, ``tasks.sqlite``, ``results.nc``,
        ``table.csv``, ``summary.json``, ``figures/``.
    workers : int
        Local processes (1: this process). Ignored with ``scheduler``. The pool
        spawns fresh interpreters, so a script that calls this with
        ``workers > 1`` needs the usual ``if __name__ == "__main__":`` guard.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``).
    resume : bool
        Go on with a study already in ``out``, skipping its completed tasks.
    progress : text stream, optional
        Where the progress line goes (None: nowhere).
    on_result : callable, optional
        Called as ``on_result(task, ok)`` after each result is stored.

    Returns
    -------
    (Outcome, dict)
        What ran, and what :func:`finish` wrote. On Ctrl-C the dataset and
        table are written with what is done and KeyboardInterrupt propagates.
    """
    out = Path(out)
    if scheduler is None and (
        isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 512
    ):
        raise OptionError("workers", "an integer in [1, 512]", workers)
    if scheduler is not None and not scheduler.strip():
        raise OptionError("scheduler", "an address such as tcp://HOST:PORT", scheduler)
    client = _connect(scheduler) if scheduler else None  # no folder for a cluster not there
    try:
        _prepare(out, resume)
    except BaseException:
        if client is not None:
            client.close()
        raise
    store = TaskStore(out / STORE)
    t0 = time.perf_counter()
    try:
        with interrupt.deferred():
            (out / "spec.toml").write_text(study.text)
            store.set_meta("spec", study.text)
            store.set_meta("workbench_version", __version__)
        done = store.done()
        todo = missing(study, done)
        total = len({t.key for t in study.tasks})
        skipped = total - len(todo)
        executor = (
            f"dask:{scheduler}" if scheduler else ("process" if workers == 1 else f"pool:{workers}")
        )
        session = store.new_session(executor)
        meter = Progress(total, skipped, progress)
        meter.show(force=True)
        outcome = Outcome(total, skipped, 0, 0, False, 0.0, executor)
        if scheduler:
            stream = _dask(todo, str(scheduler), client)
        elif workers == 1:
            stream = _in_process(todo)
        else:
            stream = _pool(todo, workers)
        last_snapshot = time.perf_counter()

        def keep(task: Task, result: dict[str, Any] | None, error: str | None) -> None:
            with interrupt.deferred():
                store.record(task.key, session, result, error)
            ok = error is None
            outcome.computed += ok
            outcome.failed += not ok
            meter.update(ok)
            if on_result is not None:
                on_result(task, ok)

        try:
            for task, result, error in stream:
                keep(task, result, error)
                if time.perf_counter() - last_snapshot > SNAPSHOT_SECONDS:
                    with interrupt.deferred():
                        write_dataset(build_dataset(study, store), out / DATASET)
                    last_snapshot = time.perf_counter()
        except KeyboardInterrupt:
            # interrupted here rather than inside the executor: let it keep its running tasks
            try:
                item = stream.throw(KeyboardInterrupt())
                while True:
                    keep(*item)
                    item = next(stream)
            except (KeyboardInterrupt, StopIteration):
                pass
            outcome.interrupted = True
            outcome.seconds = time.perf_counter() - t0
            meter.show(force=True)
            with interrupt.deferred():
                ds = build_dataset(study, store)
                write_dataset(ds, out / DATASET)
                write_table(study, ds, out / TABLE)
            raise
        outcome.seconds = time.perf_counter() - t0
        written = finish(study, out, store)
        return outcome, written
    finally:
        store.close()
        if client is not None:
            client.close()
