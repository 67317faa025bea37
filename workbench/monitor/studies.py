"""Study folders (``workbench sweep``) as they fill, read without writing into them.

A study folder holds ``spec.toml`` (the spec, written first) and
``tasks.sqlite`` (one row per finished task, :class:`workbench.sweep.TaskStore`,
SQLite in WAL mode), and at the end ``results.nc``, ``table.csv``,
``summary.json`` and ``figures/``. The monitor reads the store with a
read-only connection (``mode=ro``) while the study's own connection is open
(its write-ahead log and index are there; a reader takes SQLite's shared read
lock in the index, as every reader does, and never blocks the writer), and as
an immutable file (``immutable=1``: no file made or changed) once the study
has closed it. The spec's figures are drawn from that store as it fills, by
the sweep's own figure code (:func:`workbench.sweep.figures.draw`, the
figures the study writes at its end), into a temporary folder of the monitor,
never into the study's.

A study is ``running`` while another process holds a lock on its store (the
kernel's table of POSIX locks, ``/proc/locks``), ``complete`` when every task
is done or failed and ``summary.json`` is written, ``dead`` when its log is left
without a holder (a study killed outright), ``interrupted`` otherwise.
"""

from __future__ import annotations

import json
import os
import sqlite3
import tempfile
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Any

from .paths import linked_entry, refused_because

__all__ = ["is_study_folder", "StudyReader", "store_holders"]

STORE = "tasks.sqlite"
SPEC = "spec.toml"


#: The owner lock of a study folder, and the kind of owner it records for a study.
LOCK, STUDY_KIND = "lock.json", "sweep"


def lock_kind(path: Path) -> str:
    """The kind of owner ``path/lock.json`` records (``run``, ``sweep``...), "" if none."""
    try:
        with open(path / LOCK, "rb", opener=_nofollow) as f:
            doc = json.loads(f.read(65536))
    except (OSError, ValueError, UnicodeDecodeError):
        return ""
    kind = doc.get("kind") if isinstance(doc, dict) else None
    return kind if isinstance(kind, str) else ""


def _nofollow(name: str, flags: int) -> int:
    return os.open(name, flags | os.O_NOFOLLOW)


def is_study_folder(path: Path) -> bool:
    """Whether ``path`` is a study folder: it holds a task store, a spec and results, or
    the owner lock of a study (written first, before the spec)."""
    return (
        (path / STORE).is_file()
        or ((path / SPEC).is_file() and (path / "results.nc").is_file())
        or lock_kind(path) == STUDY_KIND
    )


def store_holders(path: Path) -> set[int]:
    """PIDs other than this one holding a POSIX lock on ``path`` or its ``-shm`` index."""
    inodes: set[tuple[int, int]] = set()
    for p in (path, path.with_name(path.name + "-shm")):
        try:
            st = os.stat(p)
        except OSError:
            continue
        inodes.add((st.st_dev, st.st_ino))
    if not inodes:
        return set()
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return set()
    pids: set[int] = set()
    for line in lines:
        parts = line.split()
        # "1: POSIX  ADVISORY  READ 1234 08:01:5678 128 128" (a blocked waiter starts "->")
        if len(parts) < 6 or parts[1] not in ("POSIX", "OFDLCK"):
            continue
        try:
            pid = int(parts[4])
            major, minor, ino = parts[5].split(":")
            dev = os.makedev(int(major, 16), int(minor, 16))
        except ValueError:
            continue
        if (dev, int(ino)) in inodes and pid != os.getpid():
            pids.add(pid)
    return pids


class _ReadOnlyStore:
    """The part of :class:`workbench.sweep.TaskStore` that :func:`build_dataset` reads."""

    def __init__(self, rows: dict[str, tuple[str, dict[str, Any] | None, str | None]]) -> None:
        self._rows = rows

    def results(self) -> dict[str, tuple[str, dict[str, Any] | None, str | None]]:
        return self._rows


def _connect(path: Path) -> sqlite3.Connection:
    """A read-only connection that makes and changes no file in the study folder."""
    live = path.with_name(path.name + "-wal").exists()
    flags = "mode=ro" if live else "mode=ro&immutable=1"
    uri = f"file:{urllib.parse.quote(str(path))}?{flags}"
    return sqlite3.connect(uri, uri=True, timeout=2.0)


class StudyReader:
    """One study folder, read as it fills.

    Parameters
    ----------
    path : Path
        The study folder (its real path).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._spec_text: str | None = None
        self._study: Any = None
        self._spec_error = ""
        self._rows: dict[str, tuple[str, dict[str, Any] | None, str | None]] = {}
        self._figures: dict[tuple[int, int], bytes] = {}

    def _load_spec(self) -> None:
        linked = linked_entry(self.path)
        if linked:
            self._spec_text, self._study = None, None
            self._spec_error = refused_because(self.path, linked)
            return
        try:
            text = (self.path / SPEC).read_text()
        except OSError as exc:
            self._spec_error = f"spec.toml cannot be read ({exc.strerror or exc})"
            return
        if text == self._spec_text:
            return
        from ..sweep import parse_spec

        self._spec_text = text
        try:
            self._study = parse_spec(text, str(self.path / SPEC))
            self._spec_error = ""
        except Exception as exc:  # noqa: BLE001 - a spec this version cannot read: said
            self._study = None
            self._spec_error = f"spec.toml: {exc}"

    def _read_rows(self) -> str:
        store = self.path / STORE
        if linked_entry(self.path):
            self._rows = {}
            return ""  # said by _load_spec
        if not store.is_file():
            return "no tasks.sqlite yet"
        try:
            db = _connect(store)
            try:
                rows = db.execute("SELECT key, status, result, error FROM results").fetchall()
            finally:
                db.close()
        except sqlite3.Error as exc:
            return f"tasks.sqlite cannot be read ({exc})"
        out: dict[str, tuple[str, dict[str, Any] | None, str | None]] = {}
        for key, status, text, error in rows:
            try:
                result = None if text is None else json.loads(text)
            except ValueError:
                result = None
            out[str(key)] = (str(status), result, error)
        self._rows = out
        return ""

    def summary(self) -> dict[str, Any]:
        """Name, state, tasks done, failed and in all, and the figures of the spec."""
        with self._lock:
            self._load_spec()
            error = self._read_rows()
            study = self._study
            done = sum(1 for s, _, _ in self._rows.values() if s == "done")
            failed = sum(1 for s, _, _ in self._rows.values() if s == "failed")
            total = len({t.key for t in study.tasks}) if study is not None else None
            store = self.path / STORE
            if store_holders(store):
                state = "running"
            elif (
                total is not None
                and done + failed >= total
                and (self.path / "summary.json").is_file()
            ):
                state = "complete"
            elif store.with_name(store.name + "-wal").exists():
                state = "dead"
            else:
                state = "interrupted"
            figures = [] if study is None else [
                {"n": n, "kind": f.get("kind"), "title": f.get("title") or f.get("value", "")}
                for n, f in enumerate(study.figures)
            ]  # fmt: skip
            return {
                "kind": "study",
                "name": study.name if study is not None else self.path.name,
                "description": getattr(study, "description", "") or "",
                "state": state,
                "tasks_done": done,
                "tasks_failed": failed,
                "tasks_total": total,
                "figures": figures,
                "error": "; ".join(e for e in (self._spec_error, error) if e),
                "updated": time.time(),
            }

    def figure(self, n: int) -> bytes | None:
        """PNG of the spec's figure ``n`` drawn from the tasks finished so far (None if the
        spec has no such figure or nothing can be drawn yet)."""
        with self._lock:
            self._load_spec()
            self._read_rows()
            study = self._study
            if study is None or not 0 <= n < len(study.figures):
                return None
            done = len(self._rows)
            cached = self._figures.get((n, done))
            if cached is not None:
                return cached
            png = self._draw(study, n)
            if png is not None:
                self._figures = {k: v for k, v in self._figures.items() if k[0] != n}
                self._figures[(n, done)] = png
            return png

    def _draw(self, study: Any, n: int) -> bytes | None:
        import dataclasses

        from ..sweep.figures import draw
        from ..sweep.store import build_dataset

        try:
            ds = build_dataset(study, _ReadOnlyStore(dict(self._rows)))  # type: ignore[arg-type]
            one = dataclasses.replace(study, figures=[{**study.figures[n], "file": "figure.png"}])
            with tempfile.TemporaryDirectory(prefix="workbench-monitor-") as tmp:
                paths = draw(one, ds, Path(tmp))
                return paths[0].read_bytes() if paths else None
        except Exception:  # noqa: BLE001 - too few tasks to draw this kind yet: no figure
            return None
