"""Which folder may take a run, and how a run folder stands by its status.

:func:`check_out_folder` and :func:`prepare_run_dir` accept a new, an empty or a run folder
(refusing other files, links, a live owner, an earlier run), :func:`new_run_dir` makes a
new one with a time stamp; :func:`_recorded_state` reads a folder's state from its status
and its owner, without reading its trials.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import h5py

from ..core.errors import OptionError
from .disk import _refuse_links, _why
from .format import _LOCK, _MARKERS, _RESERVE, _STATUS, _TMP, _read_json
from .lock import _describe_owner, _owner_alive

__all__ = ["check_out_folder", "new_run_dir", "prepare_run_dir"]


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
    not read (:func:`workbench.runfolder.run_state` checks them too)."""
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
