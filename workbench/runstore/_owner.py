"""Owners of run folders: the lock (``lock.json`` under ``flock``), live or dead owners,
and which folders a run may take."""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import h5py

from .. import defaults, fsio
from ..errors import OptionError
from ._files import (
    _LOCK,
    _MARKERS,
    _RESERVE,
    _STATUS,
    _TMP,
    _json_bytes,
    _read_json,
    _refuse_links,
    _why,
)


# -- owners ---------------------------------------------------------------------------------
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


def _is_run_folder(p: Path) -> bool:
    return any((p / m).exists() for m in _MARKERS)


def _check_out_path(path: str | os.PathLike[str]) -> Path:
    text = os.fspath(path)
    if not str(text).strip():
        raise OptionError("out", "a folder name (not empty)", text)
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise OptionError("out", "a folder", str(text))
    if os.path.lexists(p):
        _refuse_links(p, "out")
    return p


def _missing_folders(path: str | os.PathLike[str]) -> list[Path]:
    """``path`` and those of its parents that do not exist, outermost first: what making
    it makes (and a refused run removes again)."""
    missing: list[Path] = []
    p = Path(os.path.abspath(os.fspath(path)))
    while not os.path.lexists(p) and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing[::-1]


def _remove_folders(made: list[Path]) -> None:
    """Remove the folders of :func:`_missing_folders` again, innermost first, if empty."""
    for folder in reversed(made):
        try:
            folder.rmdir()
        except OSError:
            return  # not empty (not only ours), or gone


def check_out_folder(path: str | os.PathLike[str], what: str = "a run folder") -> Path:
    """An output folder that may be written: new, empty, or one of ours; made if missing.

    Raises
    ------
    OptionError
        ``out``, if ``path`` is empty, a file, a folder holding other files, or cannot be made.
    """
    p = _check_out_path(path)
    if p.is_dir() and any(p.iterdir()) and not _is_run_folder(p):
        names = sorted(x.name for x in p.iterdir())
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise OptionError("out", f"a new or empty folder, or {what}", f"{path} (it holds {shown})")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a folder that can be made", f"{path} ({_why(exc)})") from None
    return p


def new_run_dir(base: str | os.PathLike[str], prefix: str = "run") -> Path:
    """A new, empty folder ``base/<prefix>-YYYYmmdd-HHMMSS[-n]``."""
    base = Path(base)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1000):
        path = base / (f"{prefix}-{stamp}" + (f"-{n}" if n else ""))
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            continue
        except OSError as exc:
            raise OptionError("out", "a folder that can be made", f"{path} ({_why(exc)})") from None
    raise OptionError("out", "a folder in which a new run folder can be made", str(base))


def prepare_run_dir(path: str | os.PathLike[str]) -> Path:
    """Make the run folder ``path`` (if missing) and check that it can take a new run.

    An existing folder is accepted if it is empty, or if it is a run folder with
    no completed trial whose owner is dead (a run killed before its first trial).

    Raises
    ------
    OptionError
        ``out``, if ``path`` is empty, a file, a folder of other files, holds an
        earlier run, is owned by a live run or cannot be made.
    """
    p = _check_out_path(path)
    if p.is_dir() and any(p.iterdir()):
        check_out_folder(p)
        state = _recorded_state(p)
        if state == "running":
            owner = _read_json(p / _LOCK)
            raise OptionError(
                "out",
                "a folder that no other run is writing to",
                f"{path} ({_describe_owner(owner)})",
            )
        if _completed_trials(p):
            raise OptionError(
                "out",
                "a folder without an earlier run in it",
                f"{path} ({state}, {len(_completed_trials(p))} trials"
                + ("" if state == "complete" else "; resume it or choose another folder")
                + ")",
            )
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a folder that can be made", f"{path} ({_why(exc)})") from None
    return p


def _completed_trials(p: Path) -> list[int]:
    listed = _read_json(p / _STATUS).get("trials_completed")
    if isinstance(listed, list) and listed:
        return [int(k) for k in listed]
    if not (p / "trials.h5").is_file():
        return []
    try:
        with h5py.File(p / "trials.h5", "r", locking=False) as f:
            return sorted(int(f[k].attrs["trial"]) for k in f if k.startswith("trial_"))
    except (OSError, KeyError, ValueError):
        return [0]  # unreadable: treat as holding a run


def _recorded_state(path: str | os.PathLike[str]) -> str:
    """How a run folder stands by its status: ``running`` (its owner lives), ``dead`` (it
    does not, though the status says running), or its recorded ``complete``,
    ``interrupted``, ``failed``; ``none`` for a folder without a status. Its trials are
    not read (:func:`workbench.runstore.run_state` checks them too)."""
    p = Path(path)
    status = _read_json(p / _STATUS)
    recorded = status.get("status")
    if not isinstance(recorded, str):
        return "none"
    if recorded != "running":
        return recorded
    owner = status.get("owner") or _read_json(p / _LOCK)
    return "running" if _owner_alive(owner, status.get("heartbeat")) else "dead"


def _clean_leftovers(p: Path) -> None:
    """Remove the temporary files a dead owner left (we own the folder now)."""
    for x in p.iterdir():
        if x.name.endswith(_TMP) or x.name.endswith(".partial.h5") or x.name == _RESERVE:
            with contextlib.suppress(OSError):
                x.unlink()
