"""Progress of a long computation in steps: one line per step, with the time since the start.

The studies (``studies/*.py``) run for minutes; each step (a design, a case of
trials, a figure) says what it is and when, on stderr, flushed at once, so that
a reader knows it is alive and how far it is::

    [  12.4 s] design (iii) proposed with casadi ipopt: hinf 0.93130, 0.31 s, verified

The time is that of the whole process (its start and imports included, as the
command line counts it: :func:`workbench.progress.elapsed`). The module imports
nothing heavy: a study imports it first, before NumPy and matplotlib.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Steps"]


class Steps:
    """Progress lines ``[  elapsed s] text``.

    Parameters
    ----------
    stream : file, optional
        Where the lines go (``sys.stderr`` at the time of each line by default).
    clock : callable, optional
        Monotonic clock, s (injectable for tests); then the time counts from this
        object's making. Without it, from the start of the process.
    """

    def __init__(
        self, stream: TextIO | None = None, clock: Callable[[], float] | None = None
    ) -> None:
        from .progress import process_start

        self._stream = stream
        self._clock = clock or time.monotonic
        self.start = clock() if clock is not None else process_start()
        self.lines = 0

    def elapsed(self) -> float:
        """Seconds since the start (of the process, or of this object with a ``clock``)."""
        return self._clock() - self.start

    def __call__(self, text: str) -> None:
        """Write one progress line (flushed)."""
        stream = self._stream or sys.stderr
        stream.write(f"[{self.elapsed():7.1f} s] {text}\n")
        stream.flush()
        self.lines += 1
