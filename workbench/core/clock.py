"""Clocks and pacing on absolute deadlines, for plants that run in real time.

A real-time plant (:class:`~workbench.core.protocols.RealTime`) takes sample
``k`` of a trial at the absolute deadline ``t0 + k T_s`` of a monotonic clock,
never by sleeping ``T_s`` after the previous sample: the time spent reading,
writing and computing then never accumulates into drift, and a sample that
comes too late is seen as late (:class:`Pacer`).

The clock is injectable so that tests and emulators run on other time:

:class:`MonotonicClock`
    Wall time (:func:`time.monotonic`), for the rig.
:class:`ScaledClock`
    Plant time running ``scale`` times faster than wall time (an emulator at
    time-scale 200 runs a 20-minute trial in 6 s).
:class:`VirtualClock`
    Time that advances only when someone sleeps (or :meth:`VirtualClock.advance`):
    tests of pacing, deadlines and cool-down that take no wall time.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol, runtime_checkable

from . import defaults
from .errors import check_positive, check_range

__all__ = ["Clock", "MonotonicClock", "ScaledClock", "VirtualClock", "Pacer"]

#: Longest single wall-clock sleep, s: a long wait is cut into pieces of this size
#: so that the process stays responsive (and a signal handler runs promptly).
_MAX_NAP = 0.25


@runtime_checkable
class Clock(Protocol):
    """A monotonic clock a plant paces itself on."""

    def now(self) -> float:
        """Monotonic time, s (the origin is arbitrary)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return once ``now() >= t`` (at once if it already is)."""
        ...


class MonotonicClock:
    """Wall time from :func:`time.monotonic`, s."""

    def now(self) -> float:
        """Monotonic wall time, s."""
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        """Sleep until ``time.monotonic() >= t``."""
        while True:
            left = t - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(left, _MAX_NAP))

    def __repr__(self) -> str:
        return "MonotonicClock()"


class ScaledClock:
    """Plant time that runs ``scale`` times faster than wall time.

    One plant second lasts ``1 / scale`` wall seconds; ``now()`` starts at 0
    when the clock is made.

    Parameters
    ----------
    scale : float
        Plant seconds per wall second (> 0; 1 is wall time, 200 runs a
        1200 s trial in 6 s of wall time).
    """

    def __init__(self, scale: float) -> None:
        self.scale = check_positive("time_scale", scale)
        self._origin = time.monotonic()

    def now(self) -> float:
        """Plant time since the clock was made, s."""
        return (time.monotonic() - self._origin) * self.scale

    def sleep_until(self, t: float) -> None:
        """Sleep (in wall time) until the plant time reaches ``t``."""
        while True:
            left = t - self.now()
            if left <= 0:
                return
            time.sleep(min(left / self.scale, _MAX_NAP))

    def __repr__(self) -> str:
        return f"ScaledClock({self.scale:g})"


class VirtualClock:
    """Time that passes only when someone sleeps: tests take no wall time.

    ``sleep_until(t)`` moves the time to ``t`` at once. :meth:`advance` lets a
    test (or a fake plant) spend time, to make a sample late. Thread-safe.

    Parameters
    ----------
    start : float
        Initial time, s.
    """

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        """The virtual time, s."""
        with self._lock:
            return self._t

    def sleep_until(self, t: float) -> None:
        """Move the time forward to ``t`` (never back)."""
        with self._lock:
            self._t = max(self._t, float(t))

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds (>= 0) pass."""
        if not dt >= 0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        with self._lock:
            self._t += float(dt)

    def __repr__(self) -> str:
        return f"VirtualClock(t={self.now():g})"


class Pacer:
    """Samples on the absolute deadlines ``t0 + k T_s`` of a clock.

    Parameters
    ----------
    clock : Clock
        The clock to pace on.
    sample_time : float
        T_s, s on that clock (> 0).
    tolerance : float, optional
        How far past its deadline (s) a sample may be taken and still count as
        on time; by default :data:`workbench.core.defaults.LATE_TOLERANCE` times ``T_s``.

    Examples
    --------
    >>> pacer = Pacer(VirtualClock(), 1.0)
    >>> pacer.start()
    >>> pacer.wait(3)
    (3.0, False)
    """

    def __init__(self, clock: Clock, sample_time: float, tolerance: float | None = None) -> None:
        self.clock = clock
        self.sample_time = check_positive("sample_time", sample_time, "s")
        if tolerance is None:
            tolerance = defaults.LATE_TOLERANCE * self.sample_time
        self.tolerance = check_range("tolerance", tolerance, 0, math.inf, high_open=True, unit="s")
        self._t0: float | None = None

    @property
    def t0(self) -> float:
        """The time of sample 0 (s on the clock); :meth:`start` sets it."""
        if self._t0 is None:
            raise RuntimeError("Pacer.start() has not been called")
        return self._t0

    def start(self) -> None:
        """Make now the time of sample 0."""
        self._t0 = self.clock.now()

    def deadline(self, k: int) -> float:
        """The absolute deadline of sample ``k``, s on the clock."""
        return self.t0 + k * self.sample_time

    def wait(self, k: int) -> tuple[float, bool]:
        """Sleep until the deadline of sample ``k``.

        Returns
        -------
        elapsed : float
            Time since ``t0`` when it returned, s.
        late : bool
            Whether the deadline had already passed by more than the tolerance
            (the sample is then taken at once, not skipped).
        """
        deadline = self.deadline(k)
        self.clock.sleep_until(deadline)
        now = self.clock.now()
        return now - self.t0, now > deadline + self.tolerance
