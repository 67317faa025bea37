"""The paths a call writes, checked before any work: one clear refusal, never a traceback.

:func:`check_output_file` and :func:`check_output_folder` are what every command's
output options (``--out``, ``--export``, ``--mat``) and the API's ``out=`` use.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Sequence
from pathlib import Path

from ..core.errors import OptionError

__all__ = ["check_output_file", "check_output_folder", "words"]


def words(items: Sequence[str]) -> str:
    """``a``, ``a or b``, ``a, b or c``: a list in words."""
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _first_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (``.`` for a relative path)."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _refuse_controls(option: str, text: str) -> None:
    """A name to write holds no control character (a tab, an escape, ``\\x01``)."""
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise OptionError(option, "a name without control characters", text)


def check_output_file(text: str, suffixes: Sequence[str] = (), option: str = "out") -> Path:
    """The file ``text`` names, checked as one this command may write; else OptionError.

    Parameters
    ----------
    text : str
        The path as given.
    suffixes : sequence of str
        Endings the name must have (``.mat``), any case; none: any name.
    option : str
        The option, for the message (the command line names it by its flag).

    Returns
    -------
    Path
        The file, never with a suffix added.
    """
    ending = f" ending in {words(list(suffixes))}" if suffixes else ""
    if not text.strip():
        raise OptionError(option, f"a file name{ending}", text)
    _refuse_controls(option, text)
    path = Path(text)
    limit = _name_max(Path("."))
    if any(len(os.fsencode(part)) > limit for part in path.parts if part != os.sep):
        raise OptionError(option, f"a path whose names are at most {limit} bytes", text)
    if text.endswith(("/", os.sep)) or path.name in ("", ".", "..") or path.is_dir():
        raise OptionError(option, f"a file name{ending}, not a folder", text)
    if suffixes and not path.name.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise OptionError(option, f"a file name{ending}", text)
    folder = path.parent
    if not folder.is_dir():
        raise OptionError(
            option, f"a file in a folder that exists (there is no folder {str(folder)!r})", text
        )
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OptionError(option, f"a file that can be written ({exc.strerror})", text) from None
    if mode is not None and not stat.S_ISREG(mode):
        raise OptionError(option, "a regular file (not a device, pipe or socket)", text)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OptionError(option, "a file in a folder you may write to", text)
    return path


def check_output_folder(text: str, option: str = "out") -> Path:
    """The folder ``text`` names, checked as one this command may make or write into.

    A folder that does not exist is made with its missing parents, so only what
    can never work is refused: an empty name, a name too long, an existing file,
    or a path through a file. Whether an existing folder's contents may be used
    is the command's to say (a run folder, a study).
    """
    if not text.strip():
        raise OptionError(option, "a folder name (not empty)", text)
    _refuse_controls(option, text)
    path = Path(text)
    existing = _first_existing(path)
    limit = _name_max(existing if existing.is_dir() else Path("."))
    if any(len(os.fsencode(part)) > limit for part in path.parts if part != os.sep):
        raise OptionError(option, f"a folder path whose names are at most {limit} bytes", text)
    if not existing.is_dir():
        raise OptionError(option, f"a folder that can be made ({str(existing)!r} is a file)", text)
    if existing != path and not os.access(existing, os.W_OK | os.X_OK):
        raise OptionError(option, f"a folder that can be made (in {str(existing)!r})", text)
    return path
