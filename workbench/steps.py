"""Progress of a long computation in steps: one line per step, with the time since its start.

The studies (``studies/*.py``) run for minutes; each step (a design, a case of
trials, a figure) says what it is and when, on stderr, flushed at once, so that
a reader knows it is alive and how far it is::

    [  12.4 s] design (iii) proposed with casadi ipopt: hinf 0.93130, 0.31 s, verified

The module imports nothing heavy: a study imports it first, before NumPy and
matplotlib, so that its first line comes before the imports' seconds.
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
    clock : callable
        Monotonic clock, s (injectable for tests).
    """

    def __init__(
        self, stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._stream = stream
        self._clock = clock
        self.start = clock()
        self.lines = 0

    def elapsed(self) -> float:
        """Seconds since this object was made."""
        return self._clock() - self.start

    def __call__(self, text: str) -> None:
        """Write one progress line (flushed)."""
        stream = self._stream or sys.stderr
        stream.write(f"[{self.elapsed():7.1f} s] {text}\n")
        stream.flush()
        self.lines += 1
