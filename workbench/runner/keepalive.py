"""The device's watchdog fed whenever the control loop is not writing: a thread of the runner.

A rig's I/O module switches every heater off by itself when no command has
come for its watchdog time, so that a runner that dies (or hangs) leaves
nothing on. In a healthy run that watchdog must never trip, however loaded
the machine. A trial's own commands feed it every T_s; nothing else would
between :meth:`~workbench.core.protocols.Connectable.connect` and the first
sample, while a finished trial is recorded and the next input computed (a
learning law's update or a data-driven redesign can take seconds), or in a
cool-down whose samples come late.

:class:`Feeder` calls the plant's
:meth:`~workbench.core.protocols.KeepAlive.keep_alive` from a daemon thread
every half ``keep_alive_interval`` (wall time), from :meth:`Feeder.start`
(right after connect) until :meth:`Feeder.stop` (before the plant is
stopped), except inside :meth:`Feeder.paused`: a trial, whose control loop
writes every sample itself and whose timing a keep-alive waiting for the link
must not disturb. The plant serialises a keep-alive with its own requests and
never commands a heater on in one (its contract).

A plant without the capability gets a feeder that does nothing: its device's
watchdog must outlast the longest pause between the runner's own writes.

A keep-alive that fails (the link is gone, or the device's watchdog tripped
anyway) stops the feeding; :meth:`Feeder.check`, called by the runner between
trials, raises it there, in the runner's thread: it is never swallowed.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from ..core.protocols import KeepAlive

__all__ = ["Feeder", "STOP_WAIT"]

#: Longest wait of :meth:`Feeder.stop` for a keep-alive in flight, s (a plant's own
#: request timeouts bound it; this bounds a third-party plant that hangs).
STOP_WAIT = 10.0


class Feeder:
    """Feeds a :class:`~workbench.core.protocols.KeepAlive` plant from a thread of its own.

    Parameters
    ----------
    plant : object
        The plant; one without the ``KeepAlive`` capability is never called
        (:attr:`active` is False and every method does nothing).

    Attributes
    ----------
    active : bool
        Whether the plant has the capability.
    period : float
        Wall seconds between two keep-alives: half the plant's ``keep_alive_interval``.
    calls, writes : int
        Keep-alives made, and those that wrote to the device.

    Raises
    ------
    ValueError
        For a ``keep_alive_interval`` that is not a finite number > 0.
    """

    def __init__(self, plant: object) -> None:
        self.plant = plant
        self.active = isinstance(plant, KeepAlive)
        self.period = math.inf
        if self.active:
            interval = getattr(plant, "keep_alive_interval", None)
            if (
                isinstance(interval, bool)
                or not isinstance(interval, int | float)
                or not (0.0 < float(interval) < math.inf)
            ):
                raise ValueError(
                    f"keep_alive_interval of the plant must be a finite number > 0 (s), "
                    f"got {interval!r}"
                )
            self.period = 0.5 * float(interval)
        self.calls = 0
        self.writes = 0
        self._gate = threading.Lock()  # one keep-alive at a time; pause waits for it
        self._halt = threading.Event()
        self._paused = 0
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start feeding (once the plant is connected). Does nothing twice."""
        if not self.active or self._thread is not None or self._halt.is_set():
            return
        self._thread = threading.Thread(target=self._run, name="workbench-keep-alive", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._halt.wait(self.period):
            with self._gate:
                if self._halt.is_set():
                    return
                if self._paused:
                    continue
                try:
                    wrote = self.plant.keep_alive()  # type: ignore[attr-defined]
                except BaseException as exc:  # noqa: BLE001 - raised by check() in the runner
                    self._error = exc
                    return
                self.calls += 1
                self.writes += 1 if wrote else 0

    @contextmanager
    def paused(self) -> Iterator[None]:
        """A block in which the control loop writes itself (a trial): no keep-alive.

        Entering waits for a keep-alive in flight to finish (the plant's lock
        would make the loop's first request wait for it otherwise).
        """
        with self._gate:
            self._paused += 1
        try:
            yield
        finally:
            with self._gate:
                self._paused -= 1

    def check(self) -> None:
        """Raise the failure of a keep-alive, if one failed (in the caller's thread).

        Raises
        ------
        BaseException
            What the plant's ``keep_alive`` raised (a ``CommunicationError``).
        """
        if self._error is not None:
            raise self._error

    @property
    def failed(self) -> BaseException | None:
        """The failure of a keep-alive, or None."""
        return self._error

    def stop(self, timeout: float = STOP_WAIT) -> None:
        """Stop feeding; once it returns, no keep-alive is sent. Idempotent.

        Waits (at most ``timeout`` s) for a keep-alive in flight; a plant that
        implements the capability also refuses one once it is stopped.
        """
        self._halt.set()
        if self._gate.acquire(timeout=timeout):
            self._gate.release()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)
