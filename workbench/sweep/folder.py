"""The study folder: which folder may take a study, its owner, and its files.

A study folder holds ``lock.json`` (its owner, :class:`workbench.runfolder.FolderLock`:
the same ``flock`` as a run folder, released by the operating system however the
owner dies), ``tasks.sqlite`` (:class:`~workbench.sweep.store.TaskStore`),
``spec.toml``, ``results.nc``, ``table.csv``, ``summary.json`` and ``figures/``.

:func:`open_study_folder` takes a folder that is new or empty (made if missing), or a
study folder with ``resume``; a folder holding anything else is refused, so that a
study never replaces a user's ``table.csv``. A second process on the same study is
refused while the first lives, with the owner's PID in the message. Study folders
often sit in a shared ``runs/`` folder, so a folder whose entries are symbolic links
is refused, and every file is written through :mod:`workbench.core.fsio` (a new file under
an exclusive temporary name, renamed over the old one; no link followed).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..core import fsio
from ..core.errors import OptionError
from ..runfolder import FolderLock

__all__ = [
    "LOCK",
    "STORE",
    "SPEC",
    "DATASET",
    "TABLE",
    "SUMMARY",
    "FIGURES",
    "open_study_folder",
    "write_text",
]

LOCK = "lock.json"
STORE = "tasks.sqlite"
SPEC = "spec.toml"
DATASET = "results.nc"
TABLE = "table.csv"
SUMMARY = "summary.json"
FIGURES = "figures"
#: What the owner lock records as the kind of owner.
KIND = "sweep"


def _refuse(allowed: str, value: object) -> OptionError:
    return OptionError("out", allowed, value)


def _leftover_lock(out: Path) -> bool:
    """Whether ``out/lock.json`` is the lock of a study that died before its store."""
    path = out / LOCK
    if fsio.is_link(path):
        return False
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("kind") == KIND


def _check_contents(out: Path, resume: bool) -> bool:
    """Refuse ``out`` unless it may take the study; whether it holds one already."""
    try:
        names = sorted(os.listdir(out))
    except FileNotFoundError:
        return False
    except NotADirectoryError:
        raise _refuse("a folder", str(out)) from None
    except OSError as exc:
        raise _refuse("a readable folder", f"{out} ({exc.strerror})") from None
    if STORE in names:
        if not resume:
            raise _refuse(
                "a folder without a study in it (or give --resume to go on with it)", str(out)
            )
        return True
    if not names or (names == [LOCK] and _leftover_lock(out)):
        return False
    shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
    raise _refuse("a new or empty folder, or a study folder", f"{out} (it holds {shown})")


def _check_links(out: Path) -> None:
    try:
        fsio.refuse_links(out)
        if (out / FIGURES).is_dir():
            fsio.refuse_links(out / FIGURES)
    except fsio.LinkRefused as exc:
        raise _refuse(
            "a study folder without symbolic links in it", f"{exc.path} is a link or not a file"
        ) from None


def open_study_folder(out: Path, resume: bool) -> FolderLock:
    """Check ``out``, make it if missing, and take its owner lock.

    Parameters
    ----------
    out : Path
        The study folder.
    resume : bool
        Whether a study already in ``out`` may be continued.

    Returns
    -------
    FolderLock
        Held; release it when the study ends (``release(ended=...)``).

    Raises
    ------
    OptionError
        ``out``: not a folder, a folder that is neither new, empty nor a study (or a
        study without ``resume``), one with a symbolic link in it, one that cannot be
        made, or one that another live process is writing to (named by its PID).
    """
    if not os.fspath(out).strip():
        raise _refuse("a folder name (not empty)", os.fspath(out))
    if fsio.is_link(out):
        raise _refuse("a folder (not a symbolic link to one)", str(out))
    if out.exists() and not out.is_dir():
        raise _refuse("a folder", str(out))
    _check_contents(out, resume)
    _check_links(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _refuse("a folder that can be made", f"{out} ({exc.strerror})") from None
    try:
        lock = FolderLock(out, KIND)
    except OptionError as exc:
        raise _refuse("a study folder that no other process is writing to", exc.value) from None
    assert lock.path.name == LOCK
    try:  # again, as the owner: another process may have changed it before we held it
        _check_contents(out, resume)
        _check_links(out)
    except BaseException:
        lock.release()
        raise
    return lock


def write_text(out: Path, name: str, text: str) -> Path:
    """Replace the file ``out/name`` with ``text`` (UTF-8) without following a link."""
    path = fsio.inside(out, name)
    fsio.replace_file(path, text.encode())
    return path
