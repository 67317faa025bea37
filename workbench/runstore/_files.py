"""Small file operations of a run folder: durable and atomic writes (through
:mod:`workbench.fsio`, no link followed), JSON, the names a run folder holds."""

from __future__ import annotations

import json
from pathlib import Path

from .. import fsio
from ..jsonio import to_jsonable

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


def _json_bytes(obj: object) -> bytes:
    return (json.dumps(to_jsonable(obj), indent=2, default=str) + "\n").encode()


def _read_json(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)
