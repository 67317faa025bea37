"""Waking up when a run folder changes (inotify), so that the monitor works in the run's
spare time.

A run on a real-time plant takes sample k at its deadline, computes, commands,
and then writes the sample to disk in the time left before the next deadline
(:mod:`workbench.trials`). A monitor that looked at the files on a timer of its
own would now and then do its work (read, encode, send to every page) just as a
deadline falls, and on a busy machine that work competes with the run for a
core. :class:`FolderWatch` wakes the monitor when the run has written (Linux
inotify on the folder, through ``inotify_simple``): its work then falls in the
run's spare time, the time just after a write. After a look it waits at least
``gap`` seconds and then for the next write, so that a run writing fast is
looked at once per ``gap`` and always right after a write; without any write
it looks every ``fallback`` seconds (the clock moves the time left and the
cool-down). Where inotify is not there (another system, a network file system
that sends no events, no watches left) it looks every ``gap`` seconds.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from pathlib import Path
from typing import Any

__all__ = ["FolderWatch"]


class FolderWatch:
    """Events of one folder's files, as an awaitable.

    Parameters
    ----------
    path : Path
        The folder (its files' writes, creations, removals and renames count).
    gap : float
        Least seconds between two looks.
    fallback : float
        Most seconds between two looks.
    """

    def __init__(self, path: Path, gap: float, fallback: float) -> None:
        self.path = Path(path)
        self.gap = gap
        self.fallback = fallback
        self._notify: Any = None
        self._event: asyncio.Event | None = None
        self._last = -float("inf")
        try:
            from inotify_simple import INotify, flags

            notify = INotify()
            mask = (
                flags.MODIFY | flags.CLOSE_WRITE | flags.CREATE | flags.DELETE
                | flags.MOVED_TO | flags.MOVED_FROM
            )  # fmt: skip
            notify.add_watch(str(self.path), mask)
            self._notify = notify
        except (ImportError, OSError):  # no inotify here: a timer
            self._notify = None

    @property
    def notified(self) -> bool:
        """Whether the folder's events wake it (else a timer does)."""
        return self._notify is not None

    def _readable(self) -> None:
        with contextlib.suppress(OSError):
            self._notify.read(timeout=0)  # drain: one wake-up for all that came
        if self._event is not None:
            self._event.set()

    async def next(self) -> None:
        """Return when it is time to look again (see the module notes)."""
        loop = asyncio.get_running_loop()
        if self._notify is None:
            await asyncio.sleep(max(0.0, self._last + self.gap - time.monotonic()))
            self._last = time.monotonic()
            return
        if self._event is None:
            self._event = asyncio.Event()
            loop.add_reader(self._notify.fileno(), self._readable)
        rest = self._last + self.gap - time.monotonic()
        if rest > 0:
            await asyncio.sleep(rest)
        self._event.clear()  # what came during the gap is read by this look's successor
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._event.wait(), self.fallback)
        self._last = time.monotonic()

    def close(self) -> None:
        """Stop watching."""
        if self._notify is not None:
            if self._event is not None:
                with contextlib.suppress(Exception):
                    asyncio.get_running_loop().remove_reader(self._notify.fileno())
            with contextlib.suppress(OSError):
                self._notify.close()
            self._notify = None
            self._event = None
