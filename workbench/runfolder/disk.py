"""The disk under a run folder: no link followed, room made before HDF5 writes, the
reserve, and a failed write said in one line.

Files are created and replaced through :mod:`workbench.core.fsio`; this module adds what
HDF5 needs on top (its files opened only as the regular file that was checked, disk blocks
allocated before it writes: it does not survive a failed write) and the words for a write
that failed (the folder, what, why, the free space). It is private to
:mod:`workbench.runfolder`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py

from ..core import fsio
from ..core.errors import OptionError

__all__: list[str] = []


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
    """Refuse (:class:`~workbench.core.errors.OptionError` ``option``) a run folder that is a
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


#: Disk room allocated ahead of HDF5's writes (:func:`_make_room`), bytes: per
#: signal (its object header, attributes, a new chunk) and per write (groups, indexes).
_ROOM_PER_SIGNAL = 4096
_ROOM_MARGIN = 64 * 1024
