"""The run's writer: a real-time trial's samples go to disk from a thread of their own.

The control loop of a real-time trial never waits on the disk: each complete
sample (and its progress line) is put on a bounded :class:`queue.Queue` at once,
and :class:`SampleWriter`'s thread appends it to the streamed trial through the
:class:`~workbench.runfolder.RunStore` API (``append_samples``: HDF5 in SWMR
mode, flushed after every append) as soon as it gets it. Samples that came while
it wrote are written together in its next append (one per batch), so the writer
keeps up with any rate the disk allows and a SIGKILL loses only what was queued
and not yet appended: on an idle disk the sample of the last sample period.

Never a silent drop:

* a full queue (the disk has not kept up for
  :data:`~workbench.core.defaults.WRITER_QUEUE_SAMPLES` sample periods) is an
  interlock: :meth:`SampleWriter.put` raises
  :class:`~workbench.core.errors.InterlockTripped` ("disk: the writer is N samples
  behind (queue of M full) ..."), and the run takes its safe way out (heaters to
  zero, confirmed) with every sample written so far kept;
* a failed write (a full disk, EIO) is kept by the thread and raised in the
  control thread by the next :meth:`SampleWriter.put` (or
  :meth:`SampleWriter.drain`), the same one-line
  :class:`~workbench.core.errors.RunFailure` the store raises.

:meth:`SampleWriter.drain` waits (bounded) for the queue to be written at the end
of a trial; :meth:`SampleWriter.stop` writes what is queued and joins the thread
(bounded) on every way out of a run. A writer that stays stuck in a write past
its bound is abandoned (a daemon thread that writes nothing more).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from ..core import defaults, interrupt
from ..core.errors import InterlockTripped, RunFailure

if TYPE_CHECKING:
    from ..runfolder import RunStore

__all__ = ["SampleWriter"]

#: One queued sample: trial, sample index, its values (None: a progress line only), the
#: progress line to write once it is on disk (or None).
_Item = tuple[int, int, Mapping[str, float] | None, Callable[[], None] | None]
_STOP = (0, -1, None, None)


class SampleWriter:
    """Samples of real-time trials from the control loop to disk, by a thread.

    Parameters
    ----------
    store : RunStore or None
        Where the samples go (their trial begun with ``begin_trial``); None: the
        writer only writes the progress lines.
    plant : str
        Name of the plant, for the interlock's message.
    size : int, optional
        Samples the queue holds (>= 1); default
        :data:`~workbench.core.defaults.WRITER_QUEUE_SAMPLES`.

    Attributes
    ----------
    queued, written : int
        Samples put so far, and those written (or given up after a failure).
    batches : int
        Appends made (each writes every sample queued when it began).
    """

    def __init__(self, store: RunStore | None, plant: str, size: int | None = None) -> None:
        self.store = store
        self.plant = plant
        self.size = int(defaults.WRITER_QUEUE_SAMPLES if size is None else size)
        if self.size < 1:
            raise ValueError(f"size of the writer's queue must be >= 1 samples, got {self.size}")
        self._queue: queue.Queue[_Item] = queue.Queue(maxsize=self.size)
        self._done = threading.Condition()
        self._error: BaseException | None = None
        self._abandoned = False
        self._quiet = False  # no progress line once the run is stopping
        self._thread: threading.Thread | None = None
        self.queued = 0
        self.written = 0
        self.batches = 0

    # -- the control thread ------------------------------------------------------------------
    def put(
        self,
        k: int,
        i: int,
        values: Mapping[str, float] | None,
        line: Callable[[], None] | None = None,
    ) -> None:
        """Queue sample ``i`` of trial ``k`` (``values`` by signal name, SI units) and its
        progress ``line``; never waits.

        Raises
        ------
        RunFailure
            A write of the thread failed (the store's one-line failure, as raised there).
        InterlockTripped
            The queue is full: the disk has not kept up (sample ``i`` is not queued).
        """
        if self._error is not None:
            raise self._error
        if self._thread is None:
            self._start()
        self.queued += 1
        try:
            self._queue.put_nowait((k, i, values, line))
        except queue.Full:
            self.queued -= 1
            behind = self.queued - self.written
            raise InterlockTripped(
                self.plant,
                f"disk: the writer is {behind} samples behind (queue of {self.size} full): "
                f"the disk cannot keep up with the run (stopped rather than drop samples; "
                f"every sample written so far is kept)",
                i,
            ) from None

    @property
    def behind(self) -> int:
        """Samples queued and not written yet."""
        return self.queued - self.written

    def drain(self, timeout: float | None = None) -> None:
        """Wait until every queued sample is written (at most ``timeout`` s, by default
        :data:`~workbench.core.defaults.WRITER_DRAIN_TIMEOUT`).

        Raises
        ------
        RunFailure
            A write failed, or the writer did not finish in time.
        """
        wait = defaults.WRITER_DRAIN_TIMEOUT if timeout is None else float(timeout)
        end = time.monotonic() + wait
        with self._done:
            while self.written < self.queued and self._error is None:
                left = end - time.monotonic()
                if left <= 0 or (self._thread is not None and not self._thread.is_alive()):
                    break
                self._done.wait(min(left, 0.5))
        if self._error is not None:
            raise self._error
        if self.written < self.queued:
            raise RunFailure(
                f"disk: the writer did not write the last {self.behind} samples within "
                f"{wait:g} s (the disk hangs)"
            )

    def stop(self, timeout: float | None = None) -> bool:
        """Write what is queued and end the thread, waiting at most ``timeout`` s (by default
        :data:`~workbench.core.defaults.WRITER_STOP_TIMEOUT`). Idempotent; raises nothing.

        The samples still queued are written; their progress lines are not (the run's
        own closing lines follow), nor any once an interrupt is recorded.

        Returns
        -------
        bool
            Whether the thread ended in time (if not it is abandoned: whatever it was
            writing may still land, nothing after it).
        """
        thread = self._thread
        if thread is None:
            return True
        wait = defaults.WRITER_STOP_TIMEOUT if timeout is None else float(timeout)
        end = time.monotonic() + wait
        self._quiet = True
        try:
            self._queue.put(_STOP, timeout=max(wait, 0.0))
        except queue.Full:
            pass
        thread.join(max(end - time.monotonic(), 0.0))
        if thread.is_alive():
            self._abandoned = True
            return False
        self._thread = None
        return True

    @property
    def error(self) -> BaseException | None:
        """The failure of a write, or None."""
        return self._error

    # -- the writer's thread -----------------------------------------------------------------
    def _start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="workbench-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        q = self._queue
        while True:
            batch = [q.get()]
            while batch[-1] is not _STOP:  # and whatever came meanwhile: one append
                try:
                    batch.append(q.get_nowait())
                except queue.Empty:
                    break
            stop = batch[-1] is _STOP
            if stop:
                batch.pop()
            if batch and self._error is None and not self._abandoned:
                try:
                    self._write(batch)
                except BaseException as exc:  # noqa: BLE001 - raised in the control thread
                    self._error = exc
            with self._done:
                self.written += len(batch)
                self._done.notify_all()
            if stop or self._abandoned:
                return

    def _write(self, batch: list[_Item]) -> None:
        """One append per trial in ``batch``, then the progress lines of its samples (each
        throttled by the reporter: most write nothing)."""
        lines = []
        columns: dict[str, list[float]] = {}
        trial = None
        for k, _, values, sample_line in batch:
            if values is not None:
                if trial is not None and k != trial:
                    self._append(trial, columns)
                    columns = {}
                trial = k
                for name, value in values.items():
                    columns.setdefault(name, []).append(value)
            if sample_line is not None:
                lines.append(sample_line)
        if trial is not None:
            self._append(trial, columns)
        for line in lines:
            if self._quiet or interrupt.requested():
                break  # the run is stopping: its own lines say so, none comes between them
            line()

    def _append(self, k: int, columns: dict[str, list[float]]) -> None:
        if self.store is not None and columns:
            self.store.append_samples(k, columns)
            self.batches += 1
