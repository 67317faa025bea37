"""Files written into folders that other people can write to: no link is ever followed.

Run folders and study folders often sit in a shared ``runs/`` folder. A name planted there
as a symbolic link (``lock.json -> ~/.bashrc``) must not make the workbench truncate or
overwrite the link's target. Every file the workbench creates or replaces in such a folder
goes through this module:

- a new file is created with ``O_CREAT | O_EXCL | O_NOFOLLOW`` under a temporary name in
  the folder itself and renamed over the final name (a rename replaces a link, never its
  target), so a reader sees the old or the new file, never half of one;
- a file that is opened in place (a lock file) is opened with ``O_NOFOLLOW``;
- :func:`refuse_links` checks the names a folder is expected to hold before it is used.

The module is a foundation: it imports nothing of the workbench but its errors.
"""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Iterable
from pathlib import Path

from .errors import WorkbenchError

__all__ = [
    "TMP_SUFFIX",
    "LinkRefused",
    "fsync_dir",
    "fsync_file",
    "write_tmp",
    "replace_file",
    "open_nofollow",
    "refuse_links",
    "is_link",
    "inside",
]

#: Suffix of the temporary name a file is written under before it is renamed into place.
TMP_SUFFIX = ".tmp"

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


class LinkRefused(WorkbenchError, OSError):
    """A name in a folder the workbench writes is a symbolic link (or not a regular file)."""

    def __init__(self, path: Path) -> None:
        super().__init__(f"{path} is a symbolic link or not a regular file")
        self.path = path

    def __reduce__(self) -> tuple[type, tuple[Path]]:
        return (type(self), (self.path,))


def is_link(path: Path) -> bool:
    """Whether ``path`` exists as a symbolic link (not followed)."""
    try:
        return stat.S_ISLNK(os.lstat(path).st_mode)
    except FileNotFoundError:
        return False


def _refuse_non_regular(path: Path) -> None:
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if not stat.S_ISREG(mode):
        raise LinkRefused(path)


def open_nofollow(path: Path, flags: int, mode: int = 0o644) -> int:
    """``os.open`` that refuses a symbolic link (``O_NOFOLLOW``) and anything but a regular
    file at ``path``; returns the descriptor."""
    _refuse_non_regular(path)
    try:
        fd = os.open(path, flags | _NOFOLLOW | _CLOEXEC, mode)
    except OSError as exc:
        if exc.errno == getattr(os, "ELOOP", 40):
            raise LinkRefused(path) from None
        raise
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise LinkRefused(path)
    except BaseException:
        os.close(fd)
        raise
    return fd


def fsync_dir(folder: Path) -> None:
    """fsync a folder (makes the renames into it durable)."""
    fd = os.open(folder, os.O_RDONLY | _CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_file(path: Path) -> None:
    """fsync an existing regular file (not through a link)."""
    fd = open_nofollow(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_tmp(path: Path, data: bytes, sync: bool) -> Path:
    """Write ``data`` to a new file at ``path``'s temporary name (``<name>.tmp`` in the same
    folder), created exclusively and without following links; fsynced if ``sync``. A stale
    temporary file (of a run that died) is removed first; a link there is removed, not
    followed. Returns the temporary name, for the caller to rename into place."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)  # removes a link itself, never its target
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644)
    except FileExistsError:
        raise LinkRefused(tmp) from None  # made again between the unlink and the open
    try:
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
        if sync:
            os.fsync(fd)
    except BaseException:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    os.close(fd)
    return tmp


def replace_file(path: Path, data: bytes, *, sync: bool = True, sync_dir: bool = True) -> None:
    """Replace ``path`` with ``data`` atomically: a temporary file in the same folder, renamed
    over ``path`` (a link at ``path`` is replaced, its target untouched). With ``sync`` the
    data is fsynced before the rename and, with ``sync_dir``, the folder after it (durable);
    without ``sync`` only atomic, for advisory files."""
    tmp = write_tmp(path, data, sync=sync)
    try:
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    if sync and sync_dir:
        fsync_dir(path.parent)


def refuse_links(folder: Path, names: Iterable[str] | None = None) -> None:
    """Raise :class:`LinkRefused` if ``folder`` itself, or any of ``names`` in it (every entry
    if ``names`` is None), is a symbolic link or, for a name, not a regular file or folder."""
    if is_link(folder):
        raise LinkRefused(folder)
    if names is None:
        try:
            names = [x.name for x in folder.iterdir()]
        except FileNotFoundError:
            return
    for name in names:
        p = folder / name
        try:
            mode = os.lstat(p).st_mode
        except FileNotFoundError:
            continue
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            raise LinkRefused(p)


def inside(root: Path, relative: str | os.PathLike[str]) -> Path:
    """``root / relative``, refused (ValueError) unless it stays inside ``root``: no absolute
    path, no ``..`` that climbs out, no link on the way that points out of ``root``."""
    rel = Path(relative)
    if rel.is_absolute() or not str(relative).strip():
        raise ValueError(f"{relative!r} is not a relative name inside {root}")
    base = Path(os.path.realpath(root))
    target = Path(os.path.realpath(base / rel))
    if target != base and base not in target.parents:
        raise ValueError(f"{relative!r} leaves the folder {root}")
    return root / rel
