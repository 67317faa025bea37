"""The owner of a run folder: its lock (:class:`FolderLock`), its record, whether it lives.

A folder is written by one process at a time: :class:`FolderLock` holds ``lock.json`` under
``flock`` (released by the operating system however the process dies) and writes the owner's
record into it (PID, host, start time, boot id). A reader tells a live owner from a dead one
by that record (same host: the process and its start time) or, for another host, by the
heartbeat of ``status.json``.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import sys
import time
from collections.abc import Mapping
from pathlib import Path

from ..core import defaults, fsio
from ..core.errors import OptionError
from .disk import _refuse_links, _why
from .format import _LOCK, _STATUS, _json_bytes, _read_json

__all__ = ["FolderLock"]


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state, start time in clock ticks since boot) of a process, None if unknown."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    rest = text[text.rfind(")") + 2 :].split()
    try:
        return rest[0], int(rest[19])
    except (IndexError, ValueError):
        return None


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def _owner_record(kind: str) -> dict[str, object]:
    pid = os.getpid()
    stat = _proc_stat(pid)
    return {
        "pid": pid,
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "start_ticks": stat[1] if stat else None,
        "boot_id": _boot_id(),
        "kind": kind,
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv else "",
    }


def _process_alive(owner: Mapping[str, object]) -> bool | None:
    """Whether the owner process lives (same host), None if it cannot be told from here."""
    if owner.get("host") != socket.gethostname() or owner.get("boot_id") != _boot_id():
        return None
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, another user's
    stat = _proc_stat(pid)
    if stat is None:
        return True  # no /proc: trust kill(0)
    state, ticks = stat
    if state in ("Z", "X"):
        return False  # killed, not yet reaped
    return owner.get("start_ticks") in (None, ticks)  # a new process with a reused PID


def _owner_alive(owner: Mapping[str, object], heartbeat: object) -> bool:
    if not owner or owner.get("ended"):
        return False
    alive = _process_alive(owner)
    if alive is not None:
        return alive
    if not isinstance(heartbeat, int | float):
        return False
    return time.time() - float(heartbeat) < defaults.RUN_STALE_AFTER


def _describe_owner(owner: Mapping[str, object]) -> str:
    if not owner:
        return "in use by another run"
    return (
        f"in use by PID {owner.get('pid')} on host {owner.get('host')} since {owner.get('started')}"
    )


class FolderLock:
    """Exclusive ownership of a folder by this process (``lock.json`` under ``flock``).

    The operating system releases the lock when the process dies (SIGKILL
    included), so a lock is never stuck; the owner's PID, host and start time are
    written into the file for readers and for the message a second run gets.

    Parameters
    ----------
    folder : Path
        An existing folder.
    kind : str
        What owns it (``run``, ``reproduce``).

    Raises
    ------
    OptionError
        ``out``, if another live process owns the folder.

    Attributes
    ----------
    previous : dict
        The record of the owner before this one (a dead run), empty if none.
    """

    def __init__(self, folder: Path, kind: str = "run") -> None:
        self.folder = folder
        self.path = folder / _LOCK
        try:
            try:
                fd = fsio.open_nofollow(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL)
                self.created = True  # by this lock: a refused run takes it back (remove)
            except FileExistsError:
                fd = fsio.open_nofollow(self.path, os.O_RDWR)
                self.created = False
        except fsio.LinkRefused:
            _refuse_links(folder, "out")  # names the link
            raise
        except OSError as exc:
            raise OptionError("out", "a writable folder", f"{folder} ({_why(exc)})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            owner = _read_json(self.path)
            # the owner writes its record just after taking the lock: wait for it (bounded)
            for _ in range(20):
                if owner:
                    break
                time.sleep(0.05)
                owner = _read_json(self.path)
            raise OptionError(
                "out",
                "a folder that no other run is writing to",
                f"{folder} ({_describe_owner(owner)})",
            ) from None
        self._fd: int | None = fd
        self.previous = _read_json(self.path)
        status = _read_json(folder / _STATUS)
        if (
            self.previous
            and not self.previous.get("ended")
            and _process_alive(self.previous) is None
            and _owner_alive(self.previous, status.get("heartbeat"))
        ):  # another host, whose lock this file system may not share
            self.release()
            raise OptionError(
                "out",
                "a folder that no other run is writing to",
                f"{folder} ({_describe_owner(self.previous)}, heartbeat "
                f"{time.time() - float(status['heartbeat']):.0f} s ago)",
            )
        self.record = _owner_record(kind)
        try:
            self._write(self.record)
        except OSError as exc:
            self.release()
            raise OptionError("out", "a writable folder", f"{folder} ({_why(exc)})") from None

    def _write(self, record: Mapping[str, object]) -> None:
        # Not fsynced: the record tells readers (and a later run) who owns the folder while
        # that owner lives, and the OS keeps it across the owner's death however it dies;
        # after a crash of the machine every owner is dead (its boot id is gone), whatever
        # the record says. The ownership itself is the flock, not the file's contents.
        assert self._fd is not None
        data = _json_bytes(record)
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, data, 0)

    @property
    def held(self) -> bool:
        """Whether this object still holds the lock."""
        return self._fd is not None

    def release(self, ended: str | None = None, remove: bool = False) -> None:
        """Give the folder up (idempotent); ``ended`` is recorded as how the owner ended.
        ``remove`` (a refused run takes back what it made): remove ``lock.json`` if this
        lock made it, while the lock is still held, or else put the previous owner's
        record back."""
        if self._fd is None:
            return
        if remove and self.created:
            with contextlib.suppress(OSError):
                self.path.unlink()
        elif remove and self.previous:
            with contextlib.suppress(OSError):
                self._write(self.previous)
        elif ended is not None:
            with contextlib.suppress(OSError):
                self._write({**self.record, "ended": ended})
        with contextlib.suppress(OSError):
            os.close(self._fd)  # releases the flock
        self._fd = None
