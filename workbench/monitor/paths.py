"""Which folders a request may name: only those inside the monitor's root.

Every page and data endpoint of the monitor names a folder by its path relative
to the root, as it appears in the URL (``/run/alpha/run-1``). :func:`resolve`
turns that into a folder, and refuses (:class:`PathRefused`) anything that
could reach outside the root or that is not an ordinary name:

* an absolute path, an empty segment (``a//b``), ``.`` or ``..`` anywhere (also
  where ``..`` would stay inside the root: a name either is a folder's own
  name or it is refused);
* a backslash, a NUL byte, a control character, or a ``%`` (the router has
  decoded the percent-encoding once; a ``%`` left is an encoding of an
  encoding, ``%252e%252e``, which no run folder's name holds);
* a symbolic link anywhere on the way whose target lies outside the root
  (the real path, every link followed, must be inside the real root).

The monitor only reads; the real path that :func:`resolve` returns is what it
opens, so that a link swapped after the check still cannot lead it out, short
of a race that needs write access to the root.

Inside a run or study folder no file is read through a link: the workbench never
makes one there (its run store refuses a folder that holds one), so a folder that
holds a link (:func:`linked_entry`) is shown as refused and none of its files is
read, and JSON files are opened with ``O_NOFOLLOW`` (:func:`read_json`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..core import fsio
from ..core.errors import WorkbenchError

__all__ = ["PathRefused", "resolve", "relative", "is_inside", "linked_entry", "read_json"]

#: Most bytes of a run folder's JSON file that the monitor reads.
JSON_BYTES = 1 << 20


class PathRefused(WorkbenchError, ValueError):
    """A request named a path outside the root, or not a plain relative name."""


def _check_name(rel: str) -> list[str]:
    if not rel:
        return []
    if rel.startswith("/") or rel.startswith("~"):
        raise PathRefused(f"{rel!r} is not a name relative to the root")
    bad = [c for c in rel if c in "\\%\0" or ord(c) < 32 or ord(c) == 127]
    if bad:
        raise PathRefused(f"{rel!r} holds {bad[0]!r}, which no run folder's name does")
    parts = rel.split("/")
    if any(p in ("", ".", "..") for p in parts):
        raise PathRefused(f"{rel!r} has an empty, '.' or '..' segment")
    return parts


def is_inside(root: Path, path: Path) -> bool:
    """Whether the real path of ``path`` is the real ``root`` or below it."""
    base = Path(os.path.realpath(root))
    target = Path(os.path.realpath(path))
    return target == base or base in target.parents


def resolve(root: Path, rel: str) -> Path:
    """The real path of the folder ``rel`` (relative, ``/``-separated) inside ``root``.

    Parameters
    ----------
    root : Path
        The monitor's root folder.
    rel : str
        The folder's path relative to the root, as decoded from the URL ("" for the root).

    Returns
    -------
    Path
        Its real path (every link followed), inside the real root.

    Raises
    ------
    PathRefused
        For a name that is not a plain relative name, or that leads outside the root.
    """
    parts = _check_name(rel)
    base = Path(os.path.realpath(root))
    if not parts:
        return base
    try:
        fsio.inside(base, "/".join(parts))
    except ValueError:
        raise PathRefused(f"{rel!r} leads outside the root") from None
    return Path(os.path.realpath(base.joinpath(*parts)))


def relative(root: Path, path: Path) -> str:
    """The ``/``-separated name of ``path`` relative to ``root`` (both real paths)."""
    rel = Path(os.path.realpath(path)).relative_to(Path(os.path.realpath(root)))
    return rel.as_posix() if str(rel) != "." else ""


def linked_entry(folder: Path) -> str:
    """The name of an entry of ``folder`` that is a symbolic link or not a regular file or
    folder, "" if there is none (a folder the workbench wrote holds no such entry)."""
    try:
        fsio.refuse_links(Path(folder))
    except fsio.LinkRefused as exc:
        return exc.path.name
    except OSError:
        return ""  # a folder gone or unreadable: each reader says so in its own words
    return ""


def refused_because(folder: Path, name: str) -> str:
    """The one line that says why the folder's files are not read."""
    return f"{name} in {Path(folder).name} is a symbolic link: no file of this folder is read"


def read_json(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``, read without following a link; None if it is missing,
    a link, torn, larger than :data:`JSON_BYTES` or not an object."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        with os.fdopen(fd, "rb") as f:
            text = f.read(JSON_BYTES + 1)
    except OSError:
        return None
    if len(text) > JSON_BYTES:
        return None
    try:
        doc = json.loads(text)
    except (ValueError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None
