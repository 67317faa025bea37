"""Progress of a run of trials on the console: per trial, and throttled per sample.

A trial on the rig lasts 20 minutes and a run hours, so the runner reports, at
most every ``interval`` seconds of wall time, where it is: the trial and
sample, the measured temperature against the reference, the heater powers,
the previous trial's RMS error and the time left (extrapolated from the pace
so far, cool-downs included). Every completed trial gets one line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, TextIO

from . import defaults

if TYPE_CHECKING:
    from .cooldown import CooldownStatus
    from .trials import Trial

__all__ = ["RunProgress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``3725`` -> ``1h02m``, ``95`` -> ``1m35s``, ``7.2`` -> ``7s``."""
    if not seconds == seconds or seconds < 0:  # NaN or negative: unknown
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{(s % 3600) // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class RunProgress:
    """Progress lines of a run (stderr by default).

    Parameters
    ----------
    trials : int
        Number of trials of the run K.
    samples : int
        Samples per trial P.
    stream : file, optional
        Where the lines go (``sys.stderr``).
    interval : float
        Shortest wall time between two per-sample lines, s (0: every sample).
    clock : callable
        Wall clock, s (injectable for tests).
    prefix : str
        Start of every line.
    """

    def __init__(
        self,
        trials: int,
        samples: int,
        stream: TextIO | None = None,
        interval: float = defaults.PROGRESS_INTERVAL,
        clock: Callable[[], float] = time.monotonic,
        prefix: str = "  ",
    ) -> None:
        self.trials, self.samples = int(trials), int(samples)
        self.stream = stream
        self.interval = float(interval)
        self.clock = clock
        self.prefix = prefix
        self.previous_rms: float | None = None
        self._last = -float("inf")
        self._start_wall: float | None = None
        self._start_done = 0
        self.lines = 0

    def _write(self, text: str) -> None:
        out = self.stream if self.stream is not None else sys.stderr
        out.write(self.prefix + text + "\n")
        out.flush()
        self.lines += 1

    def _due(self) -> bool:
        now = self.clock()
        if now - self._last >= self.interval:
            self._last = now
            return True
        return False

    def time_left(self, k: int, i: int) -> float:
        """Wall time left, s, from the pace since the first sample seen (NaN if unknown)."""
        done = (k - 1) * self.samples + i
        now = self.clock()
        if self._start_wall is None:
            self._start_wall, self._start_done = now, done
            return float("nan")
        rate = (done - self._start_done) / max(now - self._start_wall, 1e-9)
        if rate <= 0:
            return float("nan")
        return (self.trials * self.samples - done) / rate

    def sample(
        self,
        k: int,
        i: int,
        measured: float,
        reference: float,
        heat: Mapping[str, float],
        late: int = 0,
    ) -> None:
        """Report sample ``i`` of trial ``k`` (throttled).

        Parameters
        ----------
        k, i : int
            Trial (from 1) and sample (from 0).
        measured, reference : float
            Measured temperature and its reference, K.
        heat : mapping of str to float
            Heater powers, W, by name.
        late : int
            Late samples of the trial so far.
        """
        left = self.time_left(k, i + 1)
        if not self._due():
            return
        powers = " ".join(f"{name} {value:+.1f}" for name, value in heat.items())
        prev = "-" if self.previous_rms is None else f"{self.previous_rms:.4f} K"
        self._write(
            f"trial {k}/{self.trials} sample {i + 1}/{self.samples}: y {measured:+.3f} K "
            f"(ref {reference:+.3f} K), {powers} W, previous RMS {prev}"
            + (f", {late} late" if late else "")
            + f", about {format_duration(left)} left"
        )

    def cooldown(self, status: CooldownStatus) -> None:
        """Report a cool-down (throttled)."""
        if self._due():
            self._write(status.line())

    def trial(self, trial: Trial, total: int | None = None) -> None:
        """Report a completed trial (always)."""
        total = self.trials if total is None else total
        m = trial.metrics
        self.previous_rms = float(m["rms"])
        late = int(m.get("late", 0))
        self._write(
            f"trial {trial.k:2d}/{total}: RMS {m['rms']:.4f} K "
            f"(measured {m['rms_measured']:.4f} K), max|u| {m['max_abs_u']:.1f} W"
            + (f", {int(m['saturated'])} saturated" if m["saturated"] else "")
            + (f", {late} late samples" if late else "")
        )
        self._last = self.clock()  # the next sample line comes an interval later
