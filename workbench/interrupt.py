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
  interrupt that a library swallowed still ends the run there.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["install", "restore", "request", "requested", "clear", "check", "deferred"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_flag = threading.Event()
_depth = 0  # nesting of deferred() blocks in the main thread


def request() -> None:
    """Record an interrupt (as a signal handler does)."""
    _flag.set()


def requested() -> bool:
    """Whether an interrupt was recorded since the last :func:`clear`."""
    return _flag.is_set()


def clear() -> None:
    """Forget a recorded interrupt (at the start of a run)."""
    _flag.clear()


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if an interrupt was recorded: call at safe points."""
    if _flag.is_set():
        raise KeyboardInterrupt


def _raising(signum: int, frame: object) -> None:
    request()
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
    previous = {}
    if _depth == 0:
        previous = {s: signal.signal(s, lambda signum, frame: request()) for s in _SIGNALS}
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            restore(previous)  # type: ignore[arg-type]
    if _depth == 0:
        check()
