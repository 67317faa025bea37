"""Interrupts that land at safe points: Ctrl-C and SIGTERM during a long run.

Python raises :class:`KeyboardInterrupt` wherever the program is when a signal
arrives. Inside a library callback (h5py's attribute iteration, a destructor)
it can be turned into another exception or swallowed, and a half-written
file or a run that goes on is the result. So the workbench

* records every Ctrl-C and SIGTERM (:func:`requested`), then raises
  :class:`KeyboardInterrupt` as usual (:func:`install`, used by the command line);
* defers both inside :func:`deferred` blocks (file writes), raising after the
  block instead;
* checks the record at safe points (:func:`check`, between trials), so an
  interrupt that a library swallowed still ends the run there;
* says at once that it heard one (:func:`announcing`: the command line's
  "interrupted (SIGINT), stopping ..."), whatever the code it lands in does next;
* keeps an interrupt that lands in a destructor or a callback, where Python can
  only print it and drop it, out of the user's view (:func:`unraisable_hook`):
  it is recorded and acted on at the next safe point.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "install",
    "restore",
    "request",
    "requested",
    "clear",
    "reset",
    "check",
    "deferred",
    "last_signal",
    "exit_code",
    "announcing",
    "unraisable_hook",
]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_flag = threading.Event()
_depth = 0  # nesting of deferred() blocks in the main thread
_last = signal.SIGINT  # the signal recorded last
_announce: Callable[[signal.Signals], None] | None = None  # told of each new interrupt


def request(signum: int = signal.SIGINT) -> None:
    """Record an interrupt (as a signal handler does), by ``signum``.

    An interrupt that is not yet on record is announced (:func:`announcing`).
    """
    global _last
    _last = signal.Signals(signum)
    fresh = not _flag.is_set()
    _flag.set()
    if fresh and _announce is not None:
        try:
            _announce(_last)
        except Exception:  # a message must never stop the interrupt itself
            pass


@contextmanager
def announcing(callback: Callable[[signal.Signals], None]) -> Iterator[None]:
    """Within the block, ``callback(signal)`` is called at once for each new interrupt.

    The command line acknowledges Ctrl-C and SIGTERM with it the moment they
    land (in the signal handler, before the code that was running unwinds),
    so that a run that takes its time to stop safely is not silent meanwhile.
    """
    global _announce
    previous, _announce = _announce, callback
    try:
        yield
    finally:
        _announce = previous


def unraisable_hook(previous: Callable[[Any], object]) -> Callable[[Any], object]:
    """A :data:`sys.unraisablehook` that drops a :class:`KeyboardInterrupt` silently.

    Python cannot raise an exception out of a destructor, a weakref callback or
    a library's C callback; it prints a traceback and drops it. An interrupt
    there is on record already (:func:`request`), and the next safe point acts
    on it (:func:`check`); the traceback would only hide that. Anything else
    goes to ``previous``.
    """

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            if not _flag.is_set():  # a bare KeyboardInterrupt: as Ctrl-C
                request(signal.SIGINT)
            return
        previous(unraisable)

    return hook


def requested() -> bool:
    """Whether an interrupt was recorded since the last :func:`clear`."""
    return _flag.is_set()


def clear() -> None:
    """Forget a recorded interrupt (once it has been acted on)."""
    _flag.clear()


def reset() -> None:
    """Forget a recorded interrupt and its signal: the state of a fresh process.

    :func:`clear` keeps the signal, so that the exit code of an interrupt still in
    flight is right; a new command starts from here, so that a bare
    :class:`KeyboardInterrupt` in it reads as Ctrl-C, not as an earlier SIGTERM.
    """
    global _last
    _flag.clear()
    _last = signal.SIGINT


def last_signal() -> signal.Signals:
    """The signal of the last recorded interrupt (SIGINT if none was)."""
    return _last


def exit_code() -> int:
    """The shell's exit code of the last interrupt: 130 for Ctrl-C, 143 for SIGTERM."""
    return 128 + int(_last)


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if an interrupt was recorded: call at safe points.

    The record is consumed: the interrupt is now an exception in flight, and a
    library user who catches it starts the next run with a clean slate.
    """
    if _flag.is_set():
        _flag.clear()
        raise KeyboardInterrupt


def _raising(signum: int, frame: object) -> None:
    request(signum)
    if _depth == 0:
        raise KeyboardInterrupt


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def install() -> dict[int, object]:
    """Handle SIGINT and SIGTERM as recorded interrupts; return the previous handlers.

    A no-op (empty dict) outside the main thread, where Python allows no handlers.
    """
    if not _in_main_thread():
        return {}
    return {s: signal.signal(s, _raising) for s in _SIGNALS}


def restore(previous: dict[int, object]) -> None:
    """Put back the handlers :func:`install` returned."""
    for s, handler in previous.items():
        signal.signal(s, handler)  # type: ignore[arg-type]


@contextmanager
def deferred() -> Iterator[None]:
    """A block that no Ctrl-C or SIGTERM interrupts; one that arrived is raised after it."""
    global _depth
    if not _in_main_thread():
        yield
        return
    previous: dict[int, object] = {}
    if _depth == 0:
        previous = {s: signal.signal(s, lambda signum, frame: request(signum)) for s in _SIGNALS}
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            restore(previous)  # type: ignore[arg-type]
    if _depth == 0:
        check()
