"""Run folders: everything a run produced, saved as it goes, owned by one run.

A run folder holds

``config.json``
    What was run: plant, settings, disturbances, reference, seed, versions.
``designs.json``
    The ILC designs used (learning-filter coefficients and their figures).
``trials.h5``
    HDF5, one group ``trial_001``, ``trial_002``, ... per completed trial with
    one dataset per signal (attributes ``unit`` and ``description``), the
    trial's numbers as attributes (``<name>`` and ``<name>_unit``), its number
    (``trial``) and its checksum (``crc32``, see :func:`_trial_crc`).
``trial_<k>.partial.h5``
    While trial k is streamed sample by sample (:meth:`RunStore.begin_trial`):
    its samples so far (HDF5 in SWMR mode, flushed after every sample, so that
    it stays readable whatever kills the run). It becomes group ``trial_<k>`` of
    ``trials.h5`` when the trial is complete and is then removed.
``trials.mat``
    The same signals for MATLAB (:func:`scipy.io.savemat`): one K x P matrix
    per signal (row k is trial k), one K-vector per number, and ``units``.
``metrics.json``
    Per-trial numbers.
``status.json``
    ``running``, ``complete``, ``interrupted`` or ``failed``, the trials done,
    the reason, the owner and a heartbeat (see below).
``lock.json``
    The owner: PID, host, start time. Held (``flock``) while the run lives.

Guarantees
----------
*One owner.* A run folder is written by one run at a time: opening it takes
an exclusive lock on ``lock.json`` that the operating system releases when the
process dies, however it dies. A second run into the same folder is refused
with an :class:`~workbench.errors.OptionError` (``out``) naming the owner; a
lock left by a dead process is recognised and taken over.

*A dead run can be told from a live one.* While the folder is open a thread
rewrites ``status.json`` every :data:`~workbench.defaults.RUN_HEARTBEAT`
seconds (``heartbeat``, Unix time), and when a trial ends or begins (at most
every :data:`~workbench.defaults.RUN_STATUS_INTERVAL` s: the trials done). :func:`run_state` (and
:attr:`StoredRun.state`) say ``dead`` for a folder whose status is
``running`` but whose owner process is gone (same host: the PID and its start
time; another host: a heartbeat older than :data:`~workbench.defaults.RUN_STALE_AFTER`).

*Durable, at one fsync per trial.* ``trials.h5`` is the record of the run: a
trial is complete when its group ``trial_<k>`` is in the file and its CRC-32
(attribute ``crc32``, over its signals and numbers) checks; :func:`load_run` and
:meth:`RunStore.resume` read exactly those trials. A trial is written under a
temporary group name, renamed, flushed and fsynced (and, for the first trial, the
folder fsynced) before :meth:`RunStore.write_trial` returns, so a trial the run
has reported is on disk, whatever happens next. The checksum is what makes one
fsync enough: a power loss in the middle of a trial's write can leave its name on
disk without its data, and such a group does not check (:meth:`RunStore.resume`
drops it if it is the last trial and was never reported, refuses the folder otherwise:
see *Damage*). ``metrics.json``,
``trials.mat`` and the final ``status.json`` are written to temporary names,
fsynced together and renamed into place (the status last), and the folder fsynced
once. A new ``config.json`` or ``designs.json`` is renamed into place and fsynced
by a thread while the run builds its engine; the first trial's commit waits for
that fsync before it fsyncs the folder (an existing one is fsynced before it is
replaced). ``status.json``
while the run goes (the trials so far, the heartbeat) is advisory, for readers:
replaced atomically (a temporary file renamed) but not fsynced, since nothing
is lost if a crash of the machine leaves an older one. ``lock.json`` is not
fsynced either: it only needs to outlive the process, not the machine (after a
reboot every owner is dead). Leftover temporary files of a dead run are removed
when the folder is opened again.

*Cost per trial independent of the trials before it.* A trial appends one group
to ``trials.h5``, which stays open while the run lives (opening and closing it
around each trial doubled the save of a trial, 3.8 ms against 1.9 ms measured
here); ``metrics.json`` and ``trials.mat`` are written when the
run ends, on every way out (complete, error, Ctrl-C, SIGTERM:
:meth:`RunStore.close`), from the trials the store holds (no read-back).
``trials.mat`` is not compressed: zlib saves about a third of its size at some
fourteen times the time (for ten trials of 1200 samples 0.85 MB against 1.25 MB,
58 ms against 4 ms), more than the whole save of the trials; ``trials.h5`` holds
the same data. After a SIGKILL, ``trials.h5`` holds every completed trial and
:meth:`RunStore.resume` (or :func:`export_run`) writes the others again.

*Readers do not stop the run.* ``trials.h5`` is opened without HDF5's file lock (by the
run and by :func:`load_run`): a user who has it open in another program while the run
goes on would otherwise make the run's next write fail. (Within the process that runs,
open it with ``locking=False`` too, as :func:`load_run` does: HDF5 refuses a second
open of a file with another locking flag.)

*Damage is reported, never deleted.* A trial group that does not check is never
skipped silently: :func:`load_run` names it with why (:attr:`StoredRun.damaged`) and
says ``damaged`` (as does :func:`run_state`), unless it is the torn last trial of a run
that died writing it (one ``status.json`` never listed: every trial it lists was
fsynced before, so its damage came later), :attr:`StoredRun.torn`, the only damage
:meth:`RunStore.resume` drops. Any other damage makes :meth:`RunStore.resume` refuse the
folder, untouched, with the way out: :func:`salvage_run` (``workbench salvage``) copies
the config, the designs and the intact trials 1..j before the first damaged one into a
new folder that resumes.

*No link followed.* Every file of a run folder is created or replaced through
:mod:`workbench.fsio` (exclusively, under a temporary name in the folder, renamed over);
``trials.h5`` and a streamed trial's file are created by HDF5's exclusive mode (which no
link passes) and an existing ``trials.h5`` is opened only if it is a regular file, the one
HDF5 opened; ``trials.mat`` is made in memory and written through :mod:`workbench.fsio`.
A folder that is a link or holds one is refused (``out``, ``run``) by a new run,
:meth:`RunStore.resume` and :func:`salvage_run`.

*Space first.* Opening a folder checks the free space against the run's size and
makes a small reserve file (a probe: its first block written, the rest allocated
on the disk, so that a full disk or a read-only folder is found before any work;
:meth:`RunStore.probe`) that is given back when the run ends, so that the final
status can still be written on a disk that filled up. The disk room a trial (or a
streamed trial's next samples) takes is allocated before HDF5 writes it
(``fallocate``): HDF5 does not survive a failed write (its next flush crashes the
process), so a disk that fills up mid-run is a :class:`~workbench.errors.RunFailure`
naming the folder and the free space, the trials before intact. A new run refused by
these checks removes what it made (its folders, its lock file), nothing else.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import io
import json
import os
import re
import socket
import stat
import sys
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from . import defaults, fsio, interrupt
from .errors import OptionError, RunFailure
from .jsonio import to_jsonable

__all__ = [
    "RunStore",
    "StoredRun",
    "load_run",
    "new_run_dir",
    "prepare_run_dir",
    "run_state",
    "export_run",
    "FolderLock",
    "check_out_folder",
    "salvage_run",
    "Salvage",
]

#: Name prefix of a trial's HDF5 group while it is being written.


_PARTIAL = "partial_trial_"
_LOCK = "lock.json"
_STATUS = "status.json"
_RESERVE = ".reserve"
_TMP = fsio.TMP_SUFFIX
#: Files that mark a folder as a run folder (the first ones a RunStore writes).
_MARKERS = (_LOCK, _STATUS)


# -- small durable file operations (no link followed: workbench.fsio) --------------------
_fsync_dir = fsio.fsync_dir
_fsync_file = fsio.fsync_file
_write_tmp = fsio.write_tmp


def _durable_write(path: Path, data: bytes, sync_dir: bool = True) -> None:
    """Write ``data`` to ``path`` atomically and durably: temporary file, fsync, rename, and
    (``sync_dir``) fsync of the folder; without it the caller fsyncs the folder later, once
    for several files (the rename is durable only then)."""
    fsio.replace_file(path, data, sync=True, sync_dir=sync_dir)


def _atomic_write(path: Path, data: bytes) -> None:
    """Replace ``path`` atomically (a reader sees the old or the new file), not durably: for
    advisory files (the running status, the heartbeat) that a crash of the machine may
    leave one version behind without losing anything."""
    fsio.replace_file(path, data, sync=False)


# -- HDF5 attributes and checksums ----------------------------------------------------------
_H5_STR = h5py.string_dtype()  # variable-length UTF-8, what h5py's ``attrs[name] = str`` stores
_H5_STR_TYPE = h5py.h5t.py_create(_H5_STR, logical=True)
_H5_SCALAR = h5py.h5s.create(h5py.h5s.SCALAR)


def _set_attrs(obj: h5py.HLObject, items: Iterable[tuple[str, object]]) -> None:
    """Give a new HDF5 object scalar attributes (str or number), as ``obj.attrs[name] = value``
    would, through h5py's low-level API: its ``attrs`` mapping costs about 60 us an attribute,
    and a trial has some 40 of them (a unit and a meaning per signal), more than the trial's
    data takes to write. Anything but a str or a scalar number goes through ``attrs``."""
    for name, value in items:
        key = name.encode()
        if isinstance(value, str):
            attr = h5py.h5a.create(obj.id, key, _H5_STR_TYPE, _H5_SCALAR)
            attr.write(np.array(value, dtype=_H5_STR))
            continue
        arr = np.asarray(value)
        if arr.ndim or arr.dtype.kind not in "biuf":
            obj.attrs[name] = value
            continue
        attr = h5py.h5a.create(obj.id, key, h5py.h5t.py_create(arr.dtype), _H5_SCALAR)
        attr.write(np.ascontiguousarray(arr))


def _trial_crc(signals: Mapping[str, np.ndarray], metrics: Mapping[str, object]) -> int:
    """CRC-32 of a trial as stored: every signal's name and float64 values, every number's
    name and value (as float64), in the order of their names.

    It marks a group of ``trials.h5`` as complete and intact: written in the same flush as
    the group, it lets a single fsync per trial suffice (see the module's *Durable*).
    """
    crc = 0
    for name in sorted(signals):
        crc = zlib.crc32(name.encode(), crc)
        crc = zlib.crc32(np.ascontiguousarray(signals[name], dtype="<f8").tobytes(), crc)
    for name in sorted(metrics):
        crc = zlib.crc32(name.encode(), crc)
        crc = zlib.crc32(np.float64(metrics[name]).tobytes(), crc)  # type: ignore[arg-type]
    return crc


#: Attributes of a trial's group that are not numbers of the trial.
_NOT_METRICS = ("trial", "crc32")


def _read_group(
    g: h5py.Group,
) -> tuple[int, dict[str, np.ndarray], dict[str, float], dict[str, tuple[str, str]]]:
    """(k, signals, numbers, descriptions) of a trial's group; ValueError if it does not
    check. The descriptions are (unit, meaning) of every signal and number.

    A group without ``crc32`` (written before the checksum was) is taken as it is.
    """
    k = int(g.attrs["trial"])
    signals = {name: g[name][()] for name in g}
    descriptions = {
        name: (str(g[name].attrs.get("unit", "")), str(g[name].attrs.get("description", "")))
        for name in g
    }
    raw = {n: v for n, v in g.attrs.items() if n not in _NOT_METRICS and not n.endswith("_unit")}
    metrics = {n: float(v) for n, v in raw.items()}
    for name in raw:
        descriptions[name] = (str(g.attrs.get(f"{name}_unit", "")), "")
    crc = g.attrs.get("crc32")
    if crc is not None and int(crc) != _trial_crc(signals, metrics):
        raise ValueError("does not match its checksum (CRC-32): its data or numbers changed")
    return k, signals, metrics, descriptions


def _trial_number(key: str) -> int | None:
    """k of a group named ``trial_<k>``, None for any other name."""
    digits = key.removeprefix("trial_")
    return int(digits) if key.startswith("trial_") and digits.isdigit() else None


@dataclass
class _Scan:
    """What the trial groups of ``trials.h5`` hold: the intact trials (in order), the
    damaged ones (k -> why), and what is wrong with the file beyond single trials."""

    good: list[tuple[int, dict[str, np.ndarray], dict[str, float], dict]] = field(
        default_factory=list
    )
    damaged: dict[int, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def last(self) -> int:
        """The highest trial number in the file, intact or not (0 if none)."""
        return max([k for k, *_ in self.good] + list(self.damaged), default=0)


def _scan(f: h5py.File, only: Iterable[int] | None = None) -> _Scan:
    """Read and check every trial group of ``trials.h5`` (``only``: read only these of the
    intact ones; every group is checked). A group being written (``partial_trial_<k>``) is
    no trial and not looked at."""
    scan = _Scan()
    wanted = None if only is None else set(only)
    keys = [key for key in f if key.startswith("trial_")]
    for key in sorted(keys, key=lambda name: (len(name), name)):  # trial_999 before trial_1000
        number = _trial_number(key)
        if number is None:
            scan.problems.append(f"a group {key!r} that is not a trial's name")
            continue
        try:
            k, signals, metrics, descriptions = _read_group(f[key])
        except ValueError as exc:
            scan.damaged[number] = " ".join(str(exc).split())
            continue
        except Exception as exc:  # noqa: BLE001 - whatever a damaged HDF5 group raises
            why = " ".join(str(exc).split()) or type(exc).__name__
            scan.damaged[number] = f"cannot be read ({why})"
            continue
        if k != number:
            scan.damaged[number] = f"is marked as trial {k}"
            continue
        if wanted is None or k in wanted:
            scan.good.append((k, signals, metrics, descriptions))
    return scan


def _listed_complete(status: Mapping[str, object]) -> set[int]:
    """The trials that status.json lists as complete (each was on disk when it was listed)."""
    listed = status.get("trials_completed")
    if not isinstance(listed, list):
        return set()
    return {int(k) for k in listed if isinstance(k, int | float) and not isinstance(k, bool)}


def _torn(scan: _Scan, status: Mapping[str, object]) -> int | None:
    """The trial that a kill or a power loss tore while the run wrote it, if any: only the
    last trial in the file can be, and only if the run never reported it (every trial
    status.json lists was fsynced before it was listed, so its damage came later)."""
    last = scan.last
    if last in scan.damaged and last not in _listed_complete(status):
        return last
    return None


def _json_bytes(obj: object) -> bytes:
    return (json.dumps(to_jsonable(obj), indent=2, default=str) + "\n").encode()


def _read_json(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _why(exc: BaseException) -> str:
    """A failed write in a few words: the OS's reason (also inside h5py's long message)."""
    oserror = _os_error(exc)
    if oserror is not None:
        return oserror.strerror or str(oserror)
    return " ".join(str(exc).split("(")[0].split()) or type(exc).__name__  # h5py's first words


_H5_ERRNO = re.compile(r"errno = (\d+)")


def _os_error(exc: BaseException) -> OSError | None:
    """The operating system's error of a failed write: ``exc`` itself, or the one h5py names
    in its long text (HDF5 reports ``errno = 28`` there, also in a RuntimeError); None if
    there is none."""
    if isinstance(exc, OSError) and exc.errno is not None and "errno =" not in str(exc):
        return exc
    found = _H5_ERRNO.search(str(exc))
    code = int(found.group(1)) if found else getattr(exc, "errno", None)
    if isinstance(code, int):
        return OSError(code, os.strerror(code))
    return exc if isinstance(exc, OSError) else None


def _free_space(folder: Path) -> str:
    """The free space of ``folder``'s file system in words (``0.2 MB free``), "" if unknown."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return ""
    return f"{st.f_bavail * st.f_frsize / 1e6:.1f} MB free"


def _write_failure(folder: Path, what: str, exc: BaseException) -> str:
    """One line for a write that failed: the folder, what, why, and for a full disk (or
    quota) the free space."""
    line = f"run folder {folder}: cannot write {what}: {_why(exc)}"
    oserror = _os_error(exc)
    if oserror is not None and oserror.errno in (errno.ENOSPC, errno.EDQUOT):
        free = _free_space(folder)
        line += f" ({free})" if free else ""
    return line


def _refuse_links(folder: Path, option: str) -> None:
    """Refuse (:class:`~workbench.errors.OptionError` ``option``) a run folder that is a
    symbolic link or holds one (or anything but regular files and folders): a link
    planted there would make a write land on its target."""
    try:
        fsio.refuse_links(folder)
    except fsio.LinkRefused as exc:
        what = (
            "the folder is a symbolic link"
            if exc.path == folder
            else f"{exc.path.name} in it is a symbolic link or not a regular file"
        )
        raise OptionError(
            option, "a run folder without symbolic links", f"{folder} ({what}; nothing was written)"
        ) from None


def _write_reserve(path: Path, nbytes: int) -> None:
    """The reserve file ``path``: a first block written (refused by a read-only or full disk),
    then ``nbytes`` allocated on the disk (written and fsynced where nothing allocates)."""
    fd = fsio.open_nofollow(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        block = b"\0" * min(nbytes, 1 << 16)
        fallocate = getattr(os, "posix_fallocate", None)
        if fallocate is not None:
            os.write(fd, block[:4096])  # the probe: refused by a read-only or full disk
            try:
                fallocate(fd, 0, nbytes)
                return
            except OSError as exc:
                if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                    raise  # a full disk, a quota
        left = nbytes
        while left > 0:
            left -= os.write(fd, block[: min(left, len(block))])
        os.fsync(fd)
    finally:
        os.close(fd)


# -- HDF5 files: no link followed, room made before HDF5 writes -----------------------------
def _open_h5(path: Path, **kwargs: Any) -> h5py.File:
    """An HDF5 file of the run folder opened for writing, never through a link.

    A new file is created with HDF5's mode ``x`` (``O_CREAT | O_EXCL``: a name that exists,
    a planted link included, is refused, never followed); an existing one must be a
    regular file (``lstat``), and the file HDF5 opened must be that file (its device and
    inode), so that a link swapped in between is refused too.

    Raises
    ------
    fsio.LinkRefused
        If ``path`` is a link or not a regular file.
    """
    try:
        before = os.lstat(path)
    except FileNotFoundError:
        try:
            return h5py.File(path, "x", **kwargs)
        except FileExistsError:  # made in between: a link, or not ours
            raise fsio.LinkRefused(path) from None
    if not stat.S_ISREG(before.st_mode):
        raise fsio.LinkRefused(path)
    f = h5py.File(path, "a", **kwargs)
    opened = os.fstat(f.id.get_vfd_handle())
    if (opened.st_dev, opened.st_ino) != (before.st_dev, before.st_ino):
        f.close()
        raise fsio.LinkRefused(path)
    return f


_FALLOC_FL_KEEP_SIZE = 1  # linux/falloc.h
_fallocate: list[Callable[[int, int, int, int], int] | None] = []


def _keep_size_fallocate() -> Callable[[int, int, int, int], int] | None:
    """The C library's ``fallocate`` (Linux), None where there is none."""
    if not _fallocate:
        fn = None
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            fn = libc.fallocate
            fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
            fn.restype = ctypes.c_int
        _fallocate.append(fn)
    return _fallocate[0]


def _make_room(fd: int, nbytes: int) -> None:
    """Allocate disk blocks for the next ``nbytes`` written past the end of the open file
    ``fd``, its size unchanged (``fallocate`` with ``FALLOC_FL_KEEP_SIZE``), before HDF5
    writes them.

    HDF5 does not survive a write that fails: with a full disk its next flush or close
    crashes the process (a segfault, measured with h5py 3.16 and HDF5 2.0) after pages
    of tracebacks, so a full disk must be found before HDF5 writes, never by HDF5. Where
    the file system cannot allocate ahead (no ``fallocate``), the free space (and a
    read-only mount) is checked instead; that leaves a race with other writers of the
    disk, the allocation does not.

    Raises
    ------
    OSError
        ``ENOSPC`` (or ``EDQUOT``, ``EROFS``, ...) if the room cannot be had.
    """
    fallocate = _keep_size_fallocate()
    if fallocate is not None:
        end = os.fstat(fd).st_size
        if fallocate(fd, _FALLOC_FL_KEEP_SIZE, end, nbytes) == 0:
            return
        code = ctypes.get_errno()
        if code not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            raise OSError(code, os.strerror(code))
    st = os.fstatvfs(fd)
    if st.f_flag & os.ST_RDONLY:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))
    if st.f_bavail * st.f_frsize < nbytes:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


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


#: Disk room allocated ahead of HDF5's writes (:func:`_make_room`), bytes: per
#: signal (its object header, attributes, a new chunk) and per write (groups, indexes).
_ROOM_PER_SIGNAL = 4096
_ROOM_MARGIN = 64 * 1024


class RunStore:
    """Writes one run folder as the run goes; the folder's only writer while it is open.

    Parameters
    ----------
    path : path-like
        The folder; made if missing. It must be new, empty, or a run folder
        without completed trials whose owner is dead.
    reserve : int, optional
        Bytes that must be free in the folder (see :meth:`probe`).

    Raises
    ------
    OptionError
        ``out``, if ``path`` is empty, a file, a folder of other files, holds a
        run, is owned by a live run, is read-only or its disk is full.
    """

    def __init__(self, path: str | os.PathLike[str], reserve: int = 0) -> None:
        made = _missing_folders(path)
        self.path = prepare_run_dir(path)
        try:
            lock = FolderLock(self.path, "run")
        except BaseException:
            _remove_folders(made)  # refused: nothing of this run stays behind
            raise
        try:
            if _completed_trials(self.path) or _recorded_state(self.path) == "complete":
                # a run that ended while we waited for the folder
                raise OptionError("out", "a folder without an earlier run in it", str(path))
            self._open(lock, clean=True, reserve=reserve)
            self._set_status("running", now=True)  # marks the folder as a run folder at once
        except BaseException:
            self._give_up(lock, take_back=made)
            raise

    @classmethod
    def in_new_folder(
        cls, base: str | os.PathLike[str], prefix: str = "run", reserve: int = 0
    ) -> RunStore:
        """A store on a new folder ``base/<prefix>-YYYYmmdd-HHMMSS[-n]``
        (:func:`new_run_dir`); if the store refuses it (the space check, say), the folder
        is removed again, with ``base`` and its parents if this call made them.

        Raises
        ------
        OptionError
            ``out``, as :class:`RunStore` does.
        """
        made = _missing_folders(base)
        path = new_run_dir(base, prefix)
        try:
            return cls(path, reserve=reserve)
        except BaseException:
            _remove_folders([*made, path])
            raise

    def _give_up(self, lock: FolderLock, take_back: list[Path] | None) -> None:
        """Undo an open that failed: stop the status thread, and give the folder up. With
        ``take_back`` (a new run refused), remove what this open made: the reserve,
        ``lock.json`` if the lock made it, and the folders it made (``take_back``)."""
        stop = getattr(self, "_stop_beat", None)
        if stop is not None:
            stop.set()
            self._status_changed.set()
        if take_back is None:
            lock.release(remove=True)  # the folder as it was: the previous owner's record
            return
        for name in (_RESERVE, _STATUS + _TMP):
            with contextlib.suppress(OSError):
                (self.path / name).unlink()
        lock.release(ended="refused", remove=True)
        _remove_folders(take_back)

    def _open(self, lock: FolderLock, clean: bool, reserve: int = 0) -> None:
        """Set the store up on a folder whose lock is held; the caller gives the lock up
        (:meth:`_give_up`) if this raises."""
        self._lock = lock
        self._trials: list[int] = []
        self._metrics: dict[int, dict[str, float]] = {}
        self._descriptions: dict[str, tuple[str, str]] = {}
        self._status_lock = threading.Lock()
        self._status: dict[str, object] = {"status": "running", "message": ""}
        self._streams: dict[int, h5py.File] = {}
        self._signals: dict[int, Mapping[str, np.ndarray]] = {}  # for trials.mat at the end
        self._h5: h5py.File | None = None  # trials.h5, open from the first trial to the end
        self._dir_synced = False  # whether the folder was fsynced since a file was renamed in
        self._syncing: list[threading.Thread] = []  # fsyncs under way (_sync_later)
        self._sync_errors: list[tuple[Path, OSError]] = []
        self._closed = False
        self.completed: StoredRun | None = None
        try:
            if clean:
                _clean_leftovers(self.path)
            self.probe(reserve)
        except OSError as exc:
            raise OptionError(
                "out", "a writable folder with free space", f"{self.path} ({_why(exc)})"
            ) from None
        self._stop_beat = threading.Event()
        self._status_changed = threading.Event()
        self._beat = threading.Thread(target=self._heartbeat, name="runstore-status")
        self._beat.daemon = True
        self._beat.start()

    # -- take-over -------------------------------------------------------------------------
    @classmethod
    def resume(cls, path: str | os.PathLike[str]) -> RunStore:
        """Take over a run folder whose owner is dead (or that ended interrupted or failed).

        A trial that was being written when the run stopped is dropped (its
        partial group, its streamed file, or its group torn by a kill or a power
        loss: the last trial, never reported complete); the trials completed before
        are kept and the folder goes on as a running run of this process. A folder
        with any other damaged trial is refused and left as it is (see
        :meth:`StoredRun.require_intact`: ``workbench salvage`` copies its good trials
        into a new folder that can be resumed).

        Returns
        -------
        RunStore
            The store; its attribute ``completed`` (:class:`StoredRun`) holds
            what was completed (config, designs, every completed trial's signals
            and numbers), so that the caller can restore the learning state.
            New trials continue the numbering after the last completed one.

        Raises
        ------
        OptionError
            ``run``, if the folder is not a run folder, holds a symbolic link, its owner
            lives, the run is complete or a trial in it is damaged.
        """
        p = Path(path)
        if not p.is_dir() or not _is_run_folder(p):
            raise OptionError("run", "an existing run folder", str(path))
        _refuse_links(p, "run")
        if _recorded_state(p) == "complete":
            raise OptionError("run", "a run folder that did not complete", f"{path} (complete)")
        lock = FolderLock(p, "run")
        self = cls.__new__(cls)
        self.path = p
        try:
            stored = load_run(p)  # under the lock: no one else writes it now
            stored.require_intact("run")  # refused before anything in it is touched
            self._open(lock, clean=True)
            with interrupt.deferred():
                self._drop_unfinished(stored.torn)
            self.completed = stored
            self._trials = list(stored.trial_numbers)
            self._metrics = dict(stored.metrics)
            self._signals = dict(zip(stored.trial_numbers, stored.trials, strict=True))
            self._descriptions = dict(stored.descriptions)
            self._set_status(
                "running", f"resumed after {len(self._trials)} complete trials", now=True
            )
        except BaseException:
            self._give_up(lock, take_back=None)
            raise
        return self

    def _drop_unfinished(self, torn: int | None) -> None:
        """Remove what the run that died was writing: partial groups of trials.h5 and the
        torn last trial ``torn`` (its streamed file went with the leftovers)."""
        if not os.path.lexists(self.h5_path):
            return
        doomed = {f"trial_{torn:03d}", f"trial_{torn}"} if torn is not None else set()
        with self._io("trials.h5 (dropping the trial the run was writing)"):
            f = _open_h5(self.h5_path, locking=False)
            try:
                for key in list(f):
                    if key.startswith(_PARTIAL) or key in doomed:
                        del f[key]
            finally:
                f.close()
            _fsync_file(self.h5_path)

    # -- files -----------------------------------------------------------------------------
    @property
    def h5_path(self) -> Path:
        """The HDF5 file of the trials."""
        return self.path / "trials.h5"

    @property
    def mat_path(self) -> Path:
        """The MATLAB export."""
        return self.path / "trials.mat"

    @property
    def trials_completed(self) -> list[int]:
        """The trials written so far, in order."""
        return list(self._trials)

    @contextlib.contextmanager
    def _io(self, what: str) -> Iterator[None]:
        """Turn a failing write (an OSError, or h5py's RuntimeError) into a one-line
        :class:`RunFailure` naming the folder, what and why (and the free space, for a
        full disk)."""
        try:
            yield
        except (OSError, RuntimeError) as exc:
            raise RunFailure(_write_failure(self.path, what, exc)) from None

    def probe(self, nbytes: int) -> None:
        """Check that ``nbytes`` can be written into the folder (before the work starts).

        The free space must hold ``nbytes`` (``statvfs``), and the reserve file
        (:data:`~workbench.defaults.RUN_RESERVE_BYTES`) is made: a first block written, which
        a read-only folder or a full disk refuses, then the rest allocated on the disk
        (``posix_fallocate``: real blocks at once, so a full disk is found now and the
        reserve cannot be taken by others) without writing it or waiting for the disk (no
        fsync: an allocation needs none to hold, and a crash ends the run anyway). Where
        there is no ``posix_fallocate`` the whole reserve is written and fsynced.

        Raises
        ------
        OptionError
            ``out``, if the file system has less free space or refuses the write.
        """
        try:
            st = os.statvfs(self.path)
            free = st.f_bavail * st.f_frsize
            if free < nbytes:
                raise OSError(
                    errno.ENOSPC,
                    f"{free / 1e6:.1f} MB free, the run needs about {nbytes / 1e6:.1f} MB",
                )
            _write_reserve(self.path / _RESERVE, defaults.RUN_RESERVE_BYTES)
        except OSError as exc:
            raise OptionError(
                "out", "a writable folder with free space", f"{self.path} ({_why(exc)})"
            ) from None

    def _free_reserve(self) -> None:
        with contextlib.suppress(OSError):
            (self.path / _RESERVE).unlink()

    def write_config(self, config: Mapping[str, object]) -> None:
        """Save the run's configuration (``config.json``): durable by the time the next
        trial is complete (the folder's fsync is the one of that trial, or of the end)."""
        self._write_setup("config.json", config)

    def write_designs(self, designs: Mapping[str, object]) -> None:
        """Save the designs (``designs.json``): name -> coefficients and figures; durable
        as ``config.json`` is."""
        self._write_setup("designs.json", designs)

    def _write_setup(self, name: str, doc: Mapping[str, object]) -> None:
        """A setup file, durable before the next trial counts (or the run ends).

        A new file is written, renamed into place (readers see it whole at once) and
        fsynced by a thread while the run builds its engine and runs its first trial:
        the trial's commit waits for that fsync before it fsyncs the folder, so the file
        is on disk before any trial is reported, and its fsync costs the run no time. A
        crash before that loses a setup file of a run without trials, which the next run
        takes as a new folder. A file that exists is replaced the careful way (fsync,
        then rename), so that a crash never leaves less than its previous version.
        """
        path = self.path / name
        with self._io(name), interrupt.deferred():
            data = _json_bytes(doc)
            if path.exists():
                _durable_write(path, data, sync_dir=False)
            else:
                os.replace(_write_tmp(path, data, sync=False), path)
                self._sync_later(path)
            self._dir_synced = False

    def _sync_later(self, path: Path) -> None:
        """fsync ``path`` in a thread (os.fsync lets the others run); :meth:`_synced` waits."""

        def work() -> None:
            try:
                _fsync_file(path)
            except OSError as exc:
                self._sync_errors.append((path, exc))

        thread = threading.Thread(target=work, name="runstore-fsync", daemon=True)
        thread.start()
        self._syncing.append(thread)

    def _synced(self) -> None:
        """Wait for the fsyncs begun by :meth:`_sync_later`.

        Raises
        ------
        RunFailure
            Naming the first file whose fsync failed.
        """
        for thread in self._syncing:
            thread.join()
        self._syncing.clear()
        if self._sync_errors:
            path, exc = self._sync_errors[0]
            self._sync_errors.clear()
            name = path.name.removesuffix(_TMP)
            raise RunFailure(_write_failure(self.path, name, exc))

    # -- whole trials ------------------------------------------------------------------------
    def write_trial(
        self,
        k: int,
        signals: Mapping[str, np.ndarray],
        metrics: Mapping[str, float],
        descriptions: Mapping[str, tuple[str, str]] | None = None,
    ) -> None:
        """Append trial ``k``: its signals and numbers; on disk (fsynced) when this returns.

        Parameters
        ----------
        k : int
            Trial number (from 1).
        signals : mapping of str to ndarray
            The trial's signals, each of shape (P,).
        metrics : mapping of str to float
            The trial's numbers.
        descriptions : mapping of str to (unit, meaning), optional
            Unit and meaning of each signal and number, stored as attributes.
        """
        # No Ctrl-C or SIGTERM inside: h5py turns one that lands in its callbacks into
        # other errors; the interrupt is raised once the trial is on disk (workbench.interrupt).
        with interrupt.deferred(), self._io(f"trial {k} to trials.h5"):
            self._write_trial(k, signals, metrics, descriptions)

    def _write_trial(
        self,
        k: int,
        signals: Mapping[str, np.ndarray],
        metrics: Mapping[str, float],
        descriptions: Mapping[str, tuple[str, str]] | None,
    ) -> None:
        self._descriptions.update(descriptions or {})
        desc = self._descriptions
        # copied: held until the end for trials.mat, whatever the caller does with its own
        # (peak memory as before, when the export read trials.h5 back; 10 us a trial)
        arrays = {name: np.array(value, dtype=float) for name, value in signals.items()}
        f = self._trials_file()
        # the disk blocks this trial takes, allocated before HDF5 writes (_make_room): a
        # full disk is this one-line failure, not HDF5's crash
        data = sum(a.nbytes for a in arrays.values())
        _make_room(f.id.get_vfd_handle(), data + _ROOM_PER_SIGNAL * len(arrays) + _ROOM_MARGIN)
        # written under a temporary name and renamed when complete: a write that stops
        # half-way (error, Ctrl-C) leaves no group that looks like a complete trial
        final, partial = f"trial_{k:03d}", f"{_PARTIAL}{k:03d}"
        if partial in f:
            del f[partial]
        if final in f:
            raise RunFailure(f"run folder {self.path}: trial {k} is already written")
        g = f.create_group(partial)
        for name, values in arrays.items():
            ds = g.create_dataset(name, data=values)
            unit, meaning = desc.get(name, ("", ""))
            _set_attrs(ds, (("unit", unit), ("description", meaning)))
        numbers: list[tuple[str, object]] = [("trial", k)]
        for name, number in metrics.items():
            numbers += [(name, number), (f"{name}_unit", desc.get(name, ("", ""))[0])]
        numbers.append(("crc32", np.int64(_trial_crc(arrays, metrics))))
        _set_attrs(g, numbers)
        f.move(partial, final)
        try:
            # the one fsync of the trial (the checksum makes a second one, between the data
            # and the rename, unneeded); the first trial's also makes the folder durable:
            # trials.h5's own name, and config.json and designs.json renamed before it
            f.flush()
            os.fsync(f.id.get_vfd_handle())
            self._synced()  # config.json and designs.json, fsynced meanwhile
            if not self._dir_synced:
                _fsync_dir(self.path)
                self._dir_synced = True
        except BaseException:
            with contextlib.suppress(Exception):
                f.move(final, partial)  # not on disk for sure: not complete
            raise
        self._trials.append(k)
        self._metrics[k] = {n: float(v) for n, v in metrics.items()}
        self._signals[k] = arrays  # for trials.mat at the end
        self._set_status("running")  # for readers (written by the status thread)

    def _trials_file(self) -> h5py.File:
        """``trials.h5``, opened once (at the first trial) and kept open until the end."""
        if self._h5 is None:
            f = _open_h5(self.h5_path, locking=False)  # no link followed
            if "format" not in f.attrs:
                f.attrs["format"] = "workbench run, one group per trial"
                f.attrs["temperatures"] = "relative to the initial ambient temperature"
                self._dir_synced = False  # a new file: its name goes to disk with the folder
            self._h5 = f
        return self._h5

    def _close_trials_file(self) -> None:
        f, self._h5 = self._h5, None
        if f is not None:
            with contextlib.suppress(Exception):
                f.close()

    # -- streamed trials ---------------------------------------------------------------------
    def _stream_path(self, k: int) -> Path:
        return self.path / f"trial_{k:03d}.partial.h5"

    def begin_trial(self, k: int, descriptions: Mapping[str, tuple[str, str]]) -> None:
        """Start trial ``k``, whose samples come one by one (:meth:`append_samples`).

        Parameters
        ----------
        k : int
            Trial number (from 1), after the last completed one.
        descriptions : mapping of str to (unit, meaning)
            Every signal of the trial (the names :meth:`append_samples` takes)
            and every number :meth:`end_trial` will get, with unit and meaning.
        """
        if k in self._trials:
            raise ValueError(f"trial {k} is already complete in {self.path}")
        if not descriptions:
            raise ValueError("begin_trial needs the descriptions of the trial's signals")
        with interrupt.deferred(), self._io(f"trial {k} (streamed)"):
            self._discard_stream(k)
            self._descriptions.update(descriptions)
            # a new file (its old name removed, a link planted there too), made exclusively
            f = _open_h5(self._stream_path(k), libver="latest", locking=False)
            self._streams[k] = f
            _make_room(f.id.get_vfd_handle(), _ROOM_MARGIN + _ROOM_PER_SIGNAL * len(descriptions))
            f.attrs["trial"] = k
            for name, (unit, meaning) in descriptions.items():
                ds = f.create_dataset(
                    name, shape=(0,), maxshape=(None,), chunks=(256,), dtype=float
                )
                ds.attrs["unit"] = unit
                ds.attrs["description"] = meaning
            f.swmr_mode = True  # from here every flush leaves a readable file
        self._set_status("running", trial_in_progress=k)

    def _discard_stream(self, k: int) -> None:
        f = self._streams.pop(k, None)
        if f is not None:
            with contextlib.suppress(Exception):
                f.close()
        with contextlib.suppress(FileNotFoundError):
            self._stream_path(k).unlink()

    def append_samples(self, k: int, arrays: Mapping[str, object]) -> None:
        """Append samples to the streamed trial ``k`` and flush them to disk.

        Parameters
        ----------
        k : int
            The trial begun with :meth:`begin_trial`.
        arrays : mapping of str to float or array_like
            Some of the trial's signals, each a number (one sample) or a 1-D
            array; all of the same length. Signals not given keep their length
            (a signal recorded at another rate may lag behind).
        """
        f = self._streams.get(k)
        if f is None:
            raise ValueError(f"trial {k} was not begun (begin_trial) in {self.path}")
        cols = {n: np.atleast_1d(np.asarray(v, float)) for n, v in arrays.items()}
        unknown = [n for n in cols if n not in f]
        if unknown:
            raise ValueError(f"signals {unknown} were not described in begin_trial({k}, ...)")
        sizes = {c.shape for c in cols.values()}
        if len(sizes) > 1 or any(len(s) != 1 for s in sizes):
            raise ValueError("append_samples needs 1-D arrays of one length")
        with interrupt.deferred(), self._io(f"trial {k} (streamed)"):
            room = sum(col.nbytes + _ROOM_PER_SIGNAL for col in cols.values()) + _ROOM_MARGIN
            _make_room(f.id.get_vfd_handle(), room)
            for name, col in cols.items():
                ds = f[name]
                n = ds.shape[0]
                ds.resize((n + col.size,))
                ds[n:] = col
                ds.flush()

    def append_sample(self, k: int, values: Mapping[str, float]) -> None:
        """Append one sample (signal name -> value) to the streamed trial ``k``."""
        self.append_samples(k, values)

    def end_trial(self, k: int, metrics: Mapping[str, float]) -> None:
        """Make the streamed trial ``k`` complete: one group of ``trials.h5``, atomically.

        Its signals (as streamed) and ``metrics`` become group ``trial_<k>``
        exactly as :meth:`write_trial` writes it; the streamed file is removed.
        """
        f = self._streams.pop(k, None)
        if f is None:
            raise ValueError(f"trial {k} was not begun (begin_trial) in {self.path}")
        with interrupt.deferred(), self._io(f"trial {k} to trials.h5"):
            # the numbers' descriptions made (empty) datasets too: they are attributes
            signals = {n: f[n][()] for n in f if not (n in metrics and f[n].shape == (0,))}
            f.close()
            self._write_trial(k, signals, metrics, None)
            self._stream_path(k).unlink()

    # -- the end ----------------------------------------------------------------------------
    def close(self, status: str = "complete", message: str = "") -> None:
        """Record how the run ended (``complete``, ``interrupted`` or ``failed``), write
        ``metrics.json`` and ``trials.mat``, and give the folder up. Idempotent."""
        if self._closed:
            return
        with interrupt.deferred():
            self._closed = True
            self._stop_beat.set()
            self._status_changed.set()
            self._free_reserve()  # room for the last files on a full disk
            for k in list(self._streams):
                f = self._streams.pop(k)
                samples = 0
                with contextlib.suppress(Exception):
                    samples = max((f[name].shape[0] for name in f), default=0)
                with contextlib.suppress(Exception):
                    f.close()  # the partial file stays for inspection; resume drops it
                message = (message + "; " if message else "") + (
                    f"trial {k} was cut after {samples} samples, kept in "
                    f"{self._stream_path(k).name} (not a complete trial: resume runs it again)"
                )
            self._close_trials_file()  # every trial in it was flushed and fsynced already
            error: BaseException | None = None
            unrecorded: RunFailure | None = None
            try:
                exports = self._write_exports()
                # the exports and the status fsynced together, renamed (the status last),
                # the folder fsynced once: one wait for the disk, not four
                self._set_status(status, message, heartbeat=False, durable=True, then=exports)
            except (OSError, RunFailure) as exc:
                error = exc  # the exports are not (known to be) on disk
                if status == "complete":
                    status = "failed"
                message = (message + "; " if message else "") + f"exports not written: {exc}"
                try:  # the reason, on its own
                    self._set_status(status, message, heartbeat=False, durable=True)
                except RunFailure as again:  # a read-only or full disk: say how it ended too
                    unrecorded = RunFailure(f"{again} (the run ended {status}: {message})")
            self._lock.release(ended=status)
        self._beat.join(timeout=5.0)  # it has nothing left to write; do not leave it running
        if unrecorded is not None:
            raise unrecorded
        if error is not None and status != "failed":
            raise error if isinstance(error, RunFailure) else RunFailure(str(error))

    def discard(self) -> None:
        """Close and remove the folder: for a run that produced nothing (before its first trial)."""
        self.close("failed", "discarded")
        if self._trials:
            return
        for x in self.path.iterdir():
            with contextlib.suppress(OSError):
                x.unlink()
        with contextlib.suppress(OSError):
            self.path.rmdir()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, typ: object, exc: BaseException | None, tb: object) -> None:
        if isinstance(exc, KeyboardInterrupt):
            self.close("interrupted", f"after {len(self._trials)} complete trials")
        elif exc is not None:
            self.close("failed", f"{type(exc).__name__}: {exc}")
        else:
            self.close("complete")

    # -- internals ------------------------------------------------------------------------
    def _write_exports(self) -> list[tuple[Path, Path]]:
        """``metrics.json`` and ``trials.mat``, from the trials held, written to their
        temporary names and their fsyncs begun (threads); returns (temporary, final) names:
        :meth:`_set_status` renames them once they are on disk, before the final status."""
        self._synced()  # config.json and designs.json of a run that ends before its first trial
        done: list[tuple[Path, Path]] = []
        with self._io("metrics.json"):
            doc = {"trials": self._trials, "metrics": {str(t): m for t, m in self._metrics.items()}}
            path = self.path / "metrics.json"
            done.append((_write_tmp(path, _json_bytes(doc), sync=False), path))
            self._sync_later(done[-1][0])
        if self._trials:
            with self._io("trials.mat"):
                trials = [self._signals[k] for k in self._trials]
                units = {n: u for n, (u, _) in self._descriptions.items()}  # "" if not given
                tmp = _save_mat_tmp(self.path, self._trials, trials, self._metrics, units)
                done.append((tmp, self.path / "trials.mat"))
                self._sync_later(tmp)
        return done

    def _heartbeat(self) -> None:
        """The status writer (a thread): ``status.json`` when it changed (a trial completed
        or began), at most every :data:`~workbench.defaults.RUN_STATUS_INTERVAL` s, and every
        :data:`~workbench.defaults.RUN_HEARTBEAT` s anyway with a new heartbeat.

        The run's own thread only updates the record in memory, so that a trial never
        waits for the file system on status.json: a file created and renamed over the old
        one takes milliseconds under I/O load from other programs, fsync or not (measured
        here: 2 to 4 ms at load 5, more than the save of a trial into trials.h5 costs).
        Rewriting it after every trial of a fast simulation, even from this thread, slowed
        the trials by as much (the file system's journal is shared), hence the interval:
        the changes of an interval are written together."""
        last = -float("inf")
        while True:
            changed = self._status_changed.wait(defaults.RUN_HEARTBEAT)
            if self._stop_beat.is_set():
                return
            early = last + defaults.RUN_STATUS_INTERVAL - time.monotonic()
            if changed and early > 0 and self._stop_beat.wait(early):
                return  # close() writes the final status
            self._status_changed.clear()
            with contextlib.suppress(Exception):  # a full disk: the reader sees an old status
                self._set_status(None, now=True)
            last = time.monotonic()

    def _set_status(
        self,
        status: str | None,
        message: str | None = None,
        *,
        heartbeat: bool = True,
        trial_in_progress: int | None = None,
        now: bool = False,
        durable: bool = False,
        then: list[tuple[Path, Path]] | None = None,
    ) -> None:
        """Update the status and have ``status.json`` rewritten: by the status thread
        (:meth:`_heartbeat`), or here and now (``now``), or here and durably with the folder
        fsynced (``durable``: the final status). While the run goes the file is advisory
        (trials.h5 is the record, the heartbeat matters only while the owner lives): it is
        replaced atomically (a reader never sees half a file) but not fsynced. ``status``
        None: only a new heartbeat; nothing once the run has ended. ``then`` (with
        ``durable``): (temporary, final) names of files whose fsync has begun
        (:meth:`_sync_later`), renamed into place before the status, once all are on disk
        (a RunFailure naming the file if one of those fsyncs failed)."""
        with self._status_lock:
            if status is None and self._closed and not durable:
                return  # a heartbeat that lost the race with close(): the final status stays
            if status is not None:
                self._status["status"] = status
                self._status["message"] = message or ""
                self._status["trial_in_progress"] = trial_in_progress
            if not (now or durable):
                self._status_changed.set()
                return
            doc = {
                **self._status,
                "trials_completed": list(self._trials),
                "owner": self._lock.record,
                "heartbeat": time.time() if heartbeat else None,
                "heartbeat_interval": defaults.RUN_HEARTBEAT,
            }
            try:
                data = json.dumps(to_jsonable(doc), default=str).encode() + b"\n"  # compact
                if durable:
                    tmp = _write_tmp(self.path / _STATUS, data, sync=False)
                    self._sync_later(tmp)
                    try:
                        self._synced()  # RunFailure naming the file
                    except RunFailure:
                        with contextlib.suppress(OSError):
                            tmp.unlink()
                        raise
                    for src, dst in then or ():
                        os.replace(src, dst)
                    os.replace(tmp, self.path / _STATUS)
                    _fsync_dir(self.path)
                    self._dir_synced = True
                else:
                    _atomic_write(self.path / _STATUS, data)
            except OSError as exc:
                raise RunFailure(_write_failure(self.path, "status.json", exc)) from None


def _save_mat_tmp(
    folder: Path,
    numbers: list[int],
    trials: Sequence[Mapping[str, np.ndarray]],
    metrics: Mapping[int, Mapping[str, float]],
    units: Mapping[str, str],
) -> Path:
    """Write ``trials.mat`` to its temporary name (not fsynced); return that name.

    A K x P matrix per signal, a K-vector per number, ``trial`` and ``units``;
    uncompressed (see the module's *Cost per trial*).
    """
    import scipy.io

    data: dict[str, object] = {}
    for name in trials[0] if trials else ():
        data[name] = np.vstack([t[name] for t in trials])
    names = list(next(iter(metrics.values()), {})) if metrics else []
    for name in names:
        data[name] = np.array([metrics[k][name] for k in numbers])
    data["trial"] = np.array(numbers, dtype=float)
    data["units"] = {n: units.get(n, "") for n in data if n != "trial"}
    # savemat opens a name as it finds it (a link planted there is followed): the file is
    # made in memory and written through fsio (created exclusively, no link followed)
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, data, do_compression=False)  # type: ignore[arg-type]  # a file object: documented
    return _write_tmp(folder / "trials.mat", buffer.getvalue(), sync=False)


def export_run(path: str | os.PathLike[str]) -> Path:
    """Write ``trials.mat`` of a run folder from its ``trials.h5`` (after a SIGKILL, say:
    a run that ends otherwise writes it itself): its intact trials."""
    p = Path(path)
    _refuse_links(p, "run")
    run = load_run(p)
    tmp = _save_mat_tmp(p, run.trial_numbers, run.trials, run.metrics, run.units)
    _fsync_file(tmp)
    os.replace(tmp, p / "trials.mat")
    _fsync_dir(p)
    return p / "trials.mat"


@dataclass(frozen=True)
class StoredRun:
    """A run folder as read back.

    Attributes
    ----------
    path : Path
        The folder.
    config, designs, status : dict
        The JSON files (empty if missing).
    trial_numbers : list of int
        The completed trials, in order.
    trials : list of dict
        Per trial, signal name -> ndarray.
    metrics : dict of int to dict
        Per trial, number name -> value.
    units : dict of str to str
        Unit of every signal and number.
    state : str
        :func:`run_state` when it was read: ``running``, ``dead``, ``complete``,
        ``interrupted``, ``failed``, ``damaged`` or ``none``.
    damaged : dict of int to str
        Trials in ``trials.h5`` that are not read because they do not check (their
        CRC-32, or HDF5 cannot read them): trial number -> why. Never silently left out.
    torn : int or None
        The one of ``damaged`` that is the last trial, cut while the run wrote it (a kill
        or a power loss; the run never reported it): the only damage :meth:`RunStore.resume`
        drops. Any other damaged trial makes the state ``damaged``.
    problems : tuple of str
        What is wrong beyond single trials (``trials.h5`` cannot be opened, a group that
        is not a trial's name).
    descriptions : dict of str to (str, str)
        Unit and meaning of every signal and number.
    """

    path: Path
    config: dict
    designs: dict
    status: dict
    trial_numbers: list[int]
    trials: list[dict[str, np.ndarray]]
    metrics: dict[int, dict[str, float]]
    units: dict[str, str]
    state: str = field(default="none")
    damaged: dict[int, str] = field(default_factory=dict)
    torn: int | None = None
    problems: tuple[str, ...] = ()
    descriptions: dict[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def damage(self) -> str:
        """The damage in one line ("" if none): each damaged trial (the torn last one
        apart) and each problem, with why."""
        parts = [f"trial {k} {why}" for k, why in sorted(self.damaged.items()) if k != self.torn]
        return "; ".join(parts + list(self.problems))

    def require_intact(self, option: str = "run") -> None:
        """Refuse to go on with a damaged folder (a torn last trial apart, which
        :meth:`RunStore.resume` drops): nothing in it is deleted, and the message says how
        to salvage its good trials into a new folder.

        Raises
        ------
        OptionError
            ``option``, naming the damaged trials and why.
        """
        if self.damage and self.state != "running":  # a live run: its owner refuses
            raise OptionError(
                option,
                "a run folder without damaged trials",
                f"{self.path} ({self.damage}; nothing was deleted: workbench salvage "
                f"{self.path} --out NEW_DIR copies the good trials into a new run folder "
                "to resume)",
            )

    @property
    def signal_names(self) -> list[str]:
        """Names of the signals of a trial."""
        return list(self.trials[0]) if self.trials else []

    @property
    def metric_names(self) -> list[str]:
        """Names of the numbers of a trial."""
        first = next(iter(self.metrics.values()), {})
        return list(first)


def load_run(path: str | os.PathLike[str], trials: list[int] | None = None) -> StoredRun:
    """Read a run folder (what :class:`RunStore` wrote, complete or not, live or dead).

    Only intact trials are read: the groups ``trial_<k>`` of ``trials.h5`` (the record of
    the run) that check against their CRC-32. None is left out silently: a trial that does
    not check is named in :attr:`StoredRun.damaged` with why, and the state is ``damaged``
    unless it is a torn last trial (:attr:`StoredRun.torn`: its writing cut short by a kill
    or a power loss, which :meth:`RunStore.resume` drops). ``status.json``'s list of trials
    is not needed for reading (it is advisory, and may lag behind ``trials.h5`` after a
    crash of the machine); it tells a torn last trial from one damaged after it was done.

    Parameters
    ----------
    path : path-like
        The run folder.
    trials : list of int, optional
        Read only these trials (of the intact ones); every trial is checked.

    Raises
    ------
    OptionError
        ``run``, if the folder does not exist.
    """
    p = Path(path)
    if not p.is_dir():
        raise OptionError("run", "an existing run folder", str(path))
    status = _read_json(p / _STATUS)
    scan = _read_trials(p, trials)
    descriptions: dict[str, tuple[str, str]] = {}
    for _, _, _, described in scan.good:
        descriptions.update(described)
    units = {name: unit for name, (unit, _) in descriptions.items()}
    torn = _torn(scan, status)
    recorded = _recorded_state(p)
    damaged = bool(scan.problems or set(scan.damaged) - {torn})
    return StoredRun(
        p,
        _read_json(p / "config.json"),
        _read_json(p / "designs.json"),
        status,
        [k for k, *_ in scan.good],
        [signals for _, signals, _, _ in scan.good],
        {k: metrics for k, _, metrics, _ in scan.good},
        units,
        "damaged" if damaged and recorded != "running" else recorded,
        dict(scan.damaged),
        torn,
        tuple(scan.problems),
        descriptions,
    )


def _read_trials(p: Path, only: Iterable[int] | None = None) -> _Scan:
    """:func:`_scan` of the folder's ``trials.h5`` (empty if there is none), a file that
    cannot be opened as a problem."""
    path = p / "trials.h5"
    if not os.path.lexists(path):
        return _Scan()
    try:
        with h5py.File(path, "r", locking=False) as f:
            return _scan(f, only)
    except Exception as exc:  # noqa: BLE001 - whatever HDF5 raises for a damaged file
        why = " ".join(str(exc).split()) or type(exc).__name__
        return _Scan(problems=[f"trials.h5 cannot be read ({why})"])


def run_state(path: str | os.PathLike[str]) -> str:
    """How a run folder stands: ``running`` (its owner lives), ``dead`` (it does not,
    though the status says running), ``damaged`` (a trial in ``trials.h5`` does not
    check, a torn last trial apart: see :func:`load_run`), or its recorded ``complete``,
    ``interrupted``, ``failed``; ``none`` for a folder without a status.

    Every trial of a run that is not running is read to check it (the cost of reading
    the folder); the status of a live run is taken as it is."""
    p = Path(path)
    recorded = _recorded_state(p)
    if recorded == "running":
        return recorded
    scan = _read_trials(p)
    if scan.problems or set(scan.damaged) - {_torn(scan, _read_json(p / _STATUS))}:
        return "damaged"
    return recorded


# -- salvage: the good trials of a damaged folder into a new one -----------------------------
@dataclass(frozen=True)
class Salvage:
    """What :func:`salvage_run` copied and what it left out.

    Attributes
    ----------
    source, path : Path
        The damaged run folder (left as it was) and the new one.
    kept : list of int
        The trials copied: the intact trials 1, 2, ..., j before the first one that is
        damaged or missing, bit for bit (their CRC-32 checks in the new folder).
    left_out : dict of int to str
        Every other trial of the source, with why (damaged, or after a damaged one).
    notes : tuple of str
        What else was not copied (a streamed trial cut short, an unreadable file).
    status : str
        The new folder's status: ``interrupted`` (it can be resumed), or ``complete`` for
        an intact complete run copied whole.
    """

    source: Path
    path: Path
    kept: list[int]
    left_out: dict[int, str]
    notes: tuple[str, ...]
    status: str

    @property
    def left_out_runs(self) -> list[tuple[str, str]]:
        """:attr:`left_out` as (``trial 3`` or ``trials 4-9``, why), runs of one reason
        together."""
        return grouped(self.left_out)

    @property
    def command(self) -> str:
        """The command that continues the new folder ("" if it cannot be resumed)."""
        config = _read_json(self.path / "config.json")
        command = config.get("command")
        if self.status == "complete" or command not in ("simulate", "run", "mimo simulate"):
            return ""
        return f"workbench {command} --resume {self.path}"


def _choose(stored: StoredRun) -> tuple[list[int], dict[int, str]]:
    """(kept, left out with why): the intact trials 1..j before the first gap, the rest."""
    numbers = sorted(set(stored.trial_numbers) | set(stored.damaged))
    kept: list[int] = []
    left: dict[int, str] = {}
    gap: str | None = None  # why the run of intact trials from 1 ended
    for k in numbers:
        if k in stored.damaged:
            torn = " (cut while the run wrote it)" if k == stored.torn else ""
            left[k] = f"{stored.damaged[k]}{torn}"
            gap = gap or f"after the damaged trial {k}"
        elif gap is None and k == len(kept) + 1:
            kept.append(k)
        else:
            gap = gap or f"after the missing trial {len(kept) + 1}"
            left[k] = f"intact, but {gap} (computed again when resumed)"
    return kept, left


def grouped(left: dict[int, str]) -> list[tuple[str, str]]:
    """``left_out`` as (``trial 3`` or ``trials 4-9``, why), runs of one reason together."""
    runs: list[list] = []
    for k, why in sorted(left.items()):
        if runs and runs[-1][2] == why and runs[-1][1] == k - 1:
            runs[-1][1] = k
        else:
            runs.append([k, k, why])
    return [(f"trial {a}" if a == b else f"trials {a}-{b}", why) for a, b, why in runs]


def _notes(stored: StoredRun) -> list[str]:
    notes = list(stored.problems)
    for cut in sorted(stored.path.glob("trial_*.partial.h5")):
        notes.append(f"{cut.name}: a streamed trial cut short, not copied (resumed, it runs again)")
    for name in ("config.json", "designs.json"):
        if os.path.lexists(stored.path / name) and not getattr(stored, name.split(".")[0]):
            notes.append(f"{name} cannot be read: not copied")
    if not stored.config:
        notes.append("without config.json the new folder cannot be resumed")
    return notes


def salvage_run(source: str | os.PathLike[str], out: str | os.PathLike[str]) -> Salvage:
    """Copy the good trials of the run folder ``source`` into the new run folder ``out``.

    ``source`` is only read, never changed. ``out`` gets its ``config.json`` and
    ``designs.json`` and the intact trials 1, 2, ..., j before the first damaged (or
    missing) one, written as :class:`RunStore` writes trials (each checks against its
    CRC-32), with ``metrics.json`` and ``trials.mat``, and the status ``interrupted``: a
    ``--resume`` of ``out`` continues from trial j + 1 as the run would have (the trials
    of a simulated plant are computed again exactly). What is left out, and why, is in
    the result and in ``out``'s status message.

    Parameters
    ----------
    source : path-like
        A run folder that no live run writes (a damaged one, typically).
    out : path-like
        A new or empty folder.

    Returns
    -------
    Salvage
        What was kept and what was left out.

    Raises
    ------
    OptionError
        ``run``: ``source`` is not a run folder, holds a symbolic link or is being
        written by a live run; ``out``: as :class:`RunStore` refuses a folder (not new or
        empty, links, no space), or the same folder as ``source``.
    """
    src = Path(source)
    if not src.is_dir() or not (_is_run_folder(src) or os.path.lexists(src / "trials.h5")):
        raise OptionError("run", "an existing run folder", str(source))
    _refuse_links(src, "run")
    target = Path(os.path.abspath(os.fspath(out)))
    here = Path(os.path.abspath(src))
    if target == here or here in target.parents:
        raise OptionError("out", f"a new folder outside the run folder {source}", str(out))
    stored = load_run(src)
    if stored.state == "running":
        owner = stored.status.get("owner") or _read_json(src / _LOCK)
        raise OptionError(
            "run", "a run folder that no run is writing to", f"{src} ({_describe_owner(owner)})"
        )
    kept, left = _choose(stored)
    notes = _notes(stored)
    index = {k: i for i, k in enumerate(stored.trial_numbers)}
    size = sum(a.nbytes for k in kept for a in stored.trials[index[k]].values())
    store = RunStore(out, reserve=2 * size + (1 << 20))  # trials.h5 and trials.mat
    try:
        if stored.config:
            store.write_config(stored.config)
        if stored.designs:
            store.write_designs(stored.designs)
        for k in kept:
            i = index[k]
            store.write_trial(k, stored.trials[i], stored.metrics[k], stored.descriptions)
    except BaseException as exc:
        store.close("failed", f"salvage of {src} failed: {type(exc).__name__}: {exc}")
        raise
    whole = not left and not notes and stored.state == "complete"
    status = "complete" if whole else "interrupted"
    message = f"salvaged from {src}: " + (f"trials 1-{kept[-1]} kept" if kept else "no trial kept")
    if left:
        message += "; left out: " + "; ".join(f"{k}: {why}" for k, why in grouped(left))
    if notes:
        message += "; " + "; ".join(notes)
    store.close(status, message)
    return Salvage(src, store.path, kept, left, tuple(notes), status)
