"""The child process that runs an FMU's native code apart from the workbench.

:class:`workbench.fmi.plant.FmuPlant` starts ``python -m workbench.fmi.child
RFD WFD PARENT`` for an FMU that the workbench did not export itself. The child
loads the binary from the folder the parent extracted (and owns), and answers
the parent's requests over two pipes, one frame per request:

=========  ==================================  ===================================
request    payload                             reply
=========  ==================================  ===================================
``I``      pickled settings (from the parent)  ``K``, or ``E`` + JSON error
``R``      pickled start values                ``Y`` + outputs (float64)
``S``      inputs (float64, FMU units)         ``Y`` + outputs (float64)
``Q``      ``1`` or ``0`` (success)            ``K``: heaters zero, FMU freed
=========  ==================================  ===================================

A frame is a 4-byte little-endian length and the payload. The parent never
unpickles what the child sends (replies are raw floats or JSON), so native code
that writes garbage into the pipe gets a clear error, not code execution.

A segfault, abort or hang of the native code takes only this process down: the
parent sees the pipe close (or its per-request timeout expire), names the
signal or exit code, and kills the child. The child ignores Ctrl-C (the parent
decides when to stop it), writes no core file, and dies with its parent
(``PR_SET_PDEATHSIG`` on Linux), so no FMU process outlives the workbench.
Child processes need POSIX pipes (``pass_fds``): Linux and macOS.
"""

from __future__ import annotations

import json
import os
import pickle
import select
import signal
import struct
import sys
import time
from collections.abc import Callable

from ..core.errors import WorkbenchError

__all__ = ["Channel", "ChannelClosed", "ChannelTimeout", "MAX_FRAME", "main"]

#: Largest frame either side accepts, bytes (a garbled length is refused, not allocated).
MAX_FRAME = 1 << 20
_HEADER = struct.Struct("<I")


class ChannelClosed(WorkbenchError):
    """The other end closed its pipe (it died, or exited)."""


class ChannelTimeout(WorkbenchError):
    """No complete frame arrived in time."""


class ChannelGarbled(WorkbenchError):
    """A frame longer than :data:`MAX_FRAME`: the other end wrote something else."""


class Channel:
    """Length-prefixed frames over a pair of pipe file descriptors."""

    def __init__(self, rfd: int, wfd: int) -> None:
        self.rfd = rfd
        self.wfd = wfd
        self._buf = bytearray()
        self._poll = select.poll()
        self._poll.register(rfd, select.POLLIN)

    def send(self, payload: bytes) -> None:
        """Write one frame (raises ``BrokenPipeError`` if the reader is gone)."""
        data = memoryview(_HEADER.pack(len(payload)) + payload)
        while data:
            n = os.write(self.wfd, data)
            data = data[n:]

    def _frame(self) -> bytes | None:
        buf = self._buf
        if len(buf) < 4:
            return None
        (n,) = _HEADER.unpack_from(buf)
        if n > MAX_FRAME:
            raise ChannelGarbled(f"a frame of {n} bytes")
        if len(buf) < 4 + n:
            return None
        data = bytes(buf[4 : 4 + n])
        del buf[: 4 + n]
        return data

    def recv(
        self,
        timeout: float | None = None,
        poll: Callable[[], None] | None = None,
        slice_s: float = 0.2,
    ) -> bytes:
        """The next frame.

        Parameters
        ----------
        timeout : float, optional
            s; None waits for ever (the child's side).
        poll : callable, optional
            Called between waits of at most ``slice_s`` s (checks for interrupts);
            Ctrl-C and SIGTERM handlers that raise interrupt the wait at once.

        Raises
        ------
        ChannelClosed, ChannelTimeout, ChannelGarbled
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            frame = self._frame()
            if frame is not None:
                return frame
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ChannelTimeout
                ready = self._poll.poll(1000.0 * min(left, slice_s))
                if poll is not None:
                    poll()
                if not ready:
                    continue
            chunk = os.read(self.rfd, 65536)
            if not chunk:
                raise ChannelClosed
            self._buf += chunk


def _die_with_parent(parent: int) -> None:
    """Ask Linux to kill this process when its parent dies; exit if it already has."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the pipe EOF remains
            pass
    if os.getppid() != parent:
        os._exit(0)


def _error(exc: BaseException) -> bytes:
    from .errors import FmuError, FmuRuntimeError

    fmu = getattr(exc, "fmu", None)
    text = str(exc)
    if fmu and text.startswith(f"{fmu}: "):
        text = text[len(fmu) + 2 :]
    kind = "fmu" if isinstance(exc, FmuError) else "runtime"
    if not isinstance(exc, FmuError | FmuRuntimeError):
        text = f"{type(exc).__name__}: {text}"
    doc = {
        "kind": kind,
        "message": text,
        "variable": getattr(exc, "variable", None),
        "time": getattr(exc, "time", None),
    }
    return b"E" + json.dumps(doc).encode()


def main(argv: list[str] | None = None) -> int:
    """Serve one FMU instance for the parent (see the module docstring)."""
    args = sys.argv[1:] if argv is None else argv
    rfd, wfd, parent = (int(a) for a in args[:3])
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    try:  # a crash of third-party code is reported, not dumped (core files of a sandbox)
        import resource

        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    chan = Channel(rfd, wfd)
    try:
        frame = chan.recv()
        settings = pickle.loads(frame[1:])  # noqa: S301 - written by the parent
    except ChannelClosed:
        return 0
    try:
        import numpy as np

        from .driver import make_driver

        drv = make_driver(**settings)
    except BaseException as exc:  # noqa: BLE001 - every failure goes back as one line
        chan.send(_error(exc))
        return 1
    chan.send(b"K")
    while True:
        try:
            frame = chan.recv()
        except ChannelClosed:  # the parent went away: free what can be freed
            drv.close(None)
            return 0
        op, payload = frame[:1], frame[1:]
        try:
            if op == b"S":
                drv.u[:] = np.frombuffer(payload, dtype=np.float64)
                y = drv.step(settings["sample_time"])
                chan.send(b"Y" + y.tobytes())
            elif op == b"R":
                y = drv.start(pickle.loads(payload))  # noqa: S301 - from the parent
                chan.send(b"Y" + y.tobytes())
            elif op == b"Q":
                zero = np.frombuffer(payload, dtype=np.float64) if payload else None
                drv.close(zero)
                chan.send(b"K")
                return 0
            else:
                chan.send(_error(RuntimeError(f"unknown request {op!r}")))
        except Exception as exc:  # noqa: BLE001 - FMU failures go back as one line
            chan.send(_error(exc))
            if op == b"Q":
                return 1


if __name__ == "__main__":
    raise SystemExit(main())
