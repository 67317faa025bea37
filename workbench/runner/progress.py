"""Progress on the console: the command line's stderr, and a run of trials on it.

The console (:class:`Console`): while a command runs, ``sys.stderr`` is the
channel of its progress lines, which ``--quiet`` silences; :func:`notice` is
for what is always said (an error, an interrupt, a warning), and an interrupt's
"stopping ..." is held open on its line until the command has stopped, so that
it ends as one line. :func:`elapsed` is the wall time since the process
started (the interpreter's start and the imports included), for every "in N s".

A run of trials (:class:`RunProgress`): a trial on the rig lasts 20 minutes and
a run hours, so the runner reports, at most every ``interval`` seconds of wall
time, where it is: the trial and sample, the measured temperature against the
reference, the heater powers, the previous trial's RMS error and the time left
(extrapolated from the pace so far, cool-downs included). Every completed trial
gets one line.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any, TextIO

from ..core import defaults

if TYPE_CHECKING:
    from .cooldown import CooldownStatus
    from .records import Trial

__all__ = [
    "RunProgress",
    "format_duration",
    "process_start",
    "elapsed",
    "Console",
    "console",
    "notice",
]


def _started_at() -> float:
    """The process's start on the :func:`time.monotonic` clock, s.

    From ``/proc/self/stat`` (the kernel's start time of the process, in clock
    ticks since boot, against ``CLOCK_BOOTTIME``): the interpreter's own start
    and every import count. Where that is missing, the moment this module was
    first imported.
    """
    try:
        with open("/proc/self/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()
        ticks = int(fields[19])  # field 22 of proc(5); fields[0] is field 3 (the state)
        since = time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return _IMPORTED
    if not 0 <= since < 10 * 365 * 86400:  # a clock that cannot be trusted
        return _IMPORTED
    return time.monotonic() - since


_IMPORTED = time.monotonic()
_START: float | None = None


def process_start() -> float:
    """When this process started, on the :func:`time.monotonic` clock, s (cached)."""
    global _START
    if _START is None:
        _START = _started_at()
    return _START


def elapsed() -> float:
    """Wall time since this process started, s: what a user's stopwatch says."""
    return time.monotonic() - process_start()


def _label(line: str) -> str:
    """The speaker of a line: ``workbench simulate:`` of ``workbench simulate: error: ...``."""
    head, sep, _ = line.partition(": ")
    return head + ":" if sep else ""


class Console:
    """``sys.stderr`` while a command runs: its progress channel.

    Whatever the command and its libraries write to ``sys.stderr`` is progress:
    passed through, or dropped with ``quiet``. :meth:`notice` writes a line that
    is always shown (an error, an interrupt). :meth:`hold` writes a line and keeps
    it open ("workbench run: starting ...", "interrupted (SIGINT), stopping ..."):
    a held line, a notice or :meth:`complete` of the same speaker (the words up to
    the first ": ") go on on it, so that a command that starts and is refused, or is
    interrupted and stops, says so on one line; any other output first ends it.
    Attributes other than ``write`` and ``flush`` are those of the stream it wraps.

    Parameters
    ----------
    stream : file
        The real stderr.
    quiet : bool
        Drop progress (``--quiet``); notices and held lines are still written.
    """

    def __init__(self, stream: TextIO, quiet: bool = False) -> None:
        self.stream = stream
        self.quiet = bool(quiet)
        self._held = ""  # the speaker of the open held line ("" when none is open)
        self._line_start = True  # the last character written ended a line

    def _put(self, text: str) -> None:
        if not text:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except RuntimeError:  # reentered: a signal handler's line while the stream wrote
            with contextlib.suppress(Exception):
                os.write(self.stream.fileno(), text.encode(errors="replace"))
        except (OSError, ValueError):  # stderr closed or full: the exit code says it
            return
        self._line_start = text.endswith("\n")

    def _go_on(self, line: str) -> str:
        """The part of ``line`` to write: the rest after its speaker if the held line is
        its speaker's, else all of it on a line of its own."""
        speaker = _label(line)
        if self._held and speaker == self._held:
            return " " + line[len(speaker) :].strip()
        self._held = ""
        return line if self._line_start else "\n" + line

    def write(self, text: str) -> int:
        """Progress: written (after ending a held line), or dropped when quiet."""
        if self.quiet or not text:
            return len(text)
        self.release()
        self._put(text)
        return len(text)

    def flush(self) -> None:
        """Flush the stream (a closed or full stderr is no error of the command)."""
        with contextlib.suppress(OSError, ValueError):
            self.stream.flush()

    def notice(self, line: str) -> None:
        """Write ``line``, quiet or not: on the held line of its speaker, or on its own."""
        text = self._go_on(line.rstrip("\n"))
        self._held = ""
        self._put(text + "\n")

    def hold(self, line: str) -> None:
        """Write ``line`` (quiet or not) and keep the line open for its speaker."""
        text = self._go_on(line.rstrip("\n"))
        self._put(text)
        self._held = _label(line) or line

    def complete(self, tail: str) -> bool:
        """End the held line with ``tail``; False (nothing written) if none is open."""
        if not self._held:
            return False
        self._held = ""
        self._put((" " + tail.strip() if tail.strip() else "") + "\n")
        return True

    def release(self) -> None:
        """End a held line (output of another kind follows: the command's result)."""
        if self._held:
            self._held = ""
            self._put("\n")

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


class _Results:
    """``sys.stdout`` while a command runs: a held line on stderr ends before a result."""

    def __init__(self, stream: TextIO, console: Console) -> None:
        self.stream, self.console = stream, console

    def write(self, text: str) -> int:
        if text:
            self.console.release()
        return self.stream.write(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


@contextlib.contextmanager
def console(quiet: bool = False) -> Iterator[Console]:
    """``sys.stderr`` as a :class:`Console` within the block (the one of the command line),
    and ``sys.stdout`` such that a line held on it ends before the command's results."""
    previous, out = sys.stderr, sys.stdout
    current = previous if isinstance(previous, Console) else Console(previous, quiet)
    sys.stderr = current  # type: ignore[assignment]
    if not isinstance(out, _Results):
        sys.stdout = _Results(out, current)  # type: ignore[assignment]
    try:
        yield current
    finally:
        sys.stderr, sys.stdout = previous, out


def notice(line: str) -> None:
    """A line that is always shown (an error, a warning, a safety message), even with
    ``--quiet``: on the command line's console, or on plain stderr elsewhere."""
    out = sys.stderr
    if isinstance(out, Console):
        out.notice(line)
        return
    with contextlib.suppress(OSError, ValueError):
        out.write(line.rstrip("\n") + "\n")
        out.flush()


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
        self.previous_rms: Any = None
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
        measured, reference = _each(measured, "+.3f"), _each(reference, "+.3f")  # type: ignore[assignment]
        prev = "-" if self.previous_rms is None else f"{_each(self.previous_rms, '.4f')} K"
        self._write(
            f"trial {k}/{self.trials} sample {i + 1}/{self.samples}: y {measured} K "
            f"(ref {reference} K), {powers} W, previous RMS {prev}"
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
        rms = m["rms"]
        self.previous_rms = float(rms) if _scalar(rms) else rms
        late = int(m.get("late", 0))
        sat = m["saturated"]
        saturated = int(sat if _scalar(sat) else sum(sat))
        self._write(
            f"trial {trial.k:2d}/{total}: RMS {_each(m['rms'], '.4f')} K "
            f"(measured {_each(m['rms_measured'], '.4f')} K), "
            f"max|u| {_each(m['max_abs_u'], '.1f')} W"
            + (f", {saturated} saturated" if saturated else "")
            + (f", {late} late samples" if late else "")
        )
        self._last = self.clock()  # the next sample line comes an interval later


def _each(value: object, fmt: str) -> str:
    """A number as ``fmt``; the values of several channels joined by ``/``."""
    if _scalar(value):
        return format(float(value), fmt)  # type: ignore[arg-type]
    return "/".join(format(float(x), fmt) for x in value)  # type: ignore[attr-defined]


def _scalar(value: object) -> bool:
    """A number or a 0-d array (not the values of several channels)."""
    return isinstance(value, int | float) or getattr(value, "ndim", 1) == 0
