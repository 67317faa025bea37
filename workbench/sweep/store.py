"""Where a study's results live: a task store written as tasks finish, and the dataset.

``tasks.sqlite`` (SQLite, the standard library's engine, in WAL mode) holds one
row per completed or failed task, keyed by the task's hash
(:func:`workbench.sweep.spec.task_key`), written in its own transaction the
moment the result arrives, so a crash or Ctrl-C loses at most the tasks still
running. A second table logs every result received, which is how a resumed
study shows that no task was computed twice. Values are JSON (floats written
with ``repr``, so they come back to the last bit).

From the store, :func:`build_dataset` assembles the labelled dataset: one
dimension per swept axis (coordinates: the values, with units), ``sample`` for
Monte Carlo draws (the drawn values as variables along it), an extra dimension
for array outputs (trials, taps, zeros); units, the meaning and whether a value
is deterministic on each variable; the spec, the rod and the workbench version
in the attributes. It is written as NetCDF-4 (``results.nc``, h5netcdf) that
any NetCDF reader opens without the workbench, and as a CSV table, one row per
task.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sqlite3
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..core import fsio
from ..core.version import __version__
from .outputs import BOOKKEEPING, EXTRA_DIMS, MODEL_OMEGA, OUTPUTS
from .params import PARAMS
from .spec import Study

__all__ = ["TaskStore", "build_dataset", "write_dataset", "write_table", "STATUS", "db_files"]

#: Codes of the ``task_status`` variable.
STATUS = {"missing": 0, "done": 1, "failed": 2}
#: Outputs stored under another name by earlier versions: old name -> name.
_RENAMED = {"status": "solver_status"}


def db_files(name: str) -> tuple[str, ...]:
    """The files SQLite keeps for the database ``name`` (the database, its log and index)."""
    return (name, name + "-wal", name + "-shm", name + "-journal")


class TaskStore:
    """The results of a study's tasks, one SQLite row each.

    Parameters
    ----------
    path : path-like
        The database file (made if missing).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        # SQLite opens its files by name: none of them may be a link, and the database
        # is created here, as a regular file that no link stands for
        fsio.refuse_links(self.path.parent, db_files(self.path.name))
        os.close(fsio.open_nofollow(self.path, os.O_RDWR | os.O_CREAT))
        self._db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")  # durable against a crash of the process
        self._db.executescript(
            """
            CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT);
            CREATE TABLE IF NOT EXISTS results (
                key TEXT PRIMARY KEY, status TEXT NOT NULL, result TEXT, error TEXT,
                seconds REAL, session INTEGER, finished REAL);
            CREATE TABLE IF NOT EXISTS computations (
                id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL, session INTEGER,
                status TEXT);
            CREATE TABLE IF NOT EXISTS sessions (
                session INTEGER PRIMARY KEY AUTOINCREMENT, started REAL, executor TEXT);
            CREATE TABLE IF NOT EXISTS lost (
                id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL, session INTEGER,
                reason TEXT, at REAL);
            """
        )

    def close(self) -> None:
        """Close the database, leaving it as one file.

        The journal is switched back from WAL first, so that a reader that opens the
        closed study (the monitor, read-only) finds no WAL header and makes no ``-wal``
        or ``-shm`` file in the folder. When a reader holds it at that moment the switch
        is skipped: SQLite then removes the side files with the last connection.
        """
        try:
            self._db.execute("PRAGMA busy_timeout=200")
            self._db.execute("PRAGMA journal_mode=DELETE")
        except sqlite3.Error:
            pass  # a reader at this instant: the database stays in WAL mode, still whole
        self._db.close()

    def new_session(self, executor: str) -> int:
        """Start a session (one invocation of the study); its number."""
        cur = self._db.execute(
            "INSERT INTO sessions (started, executor) VALUES (?, ?)", (time.time(), executor)
        )
        return int(cur.lastrowid or 0)

    def set_meta(self, name: str, value: str) -> None:
        """Store a named text (the spec, the version)."""
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (name, value))

    def meta(self, name: str) -> str | None:
        """A named text, or None."""
        row = self._db.execute("SELECT value FROM meta WHERE name = ?", (name,)).fetchone()
        return None if row is None else str(row[0])

    def done(self) -> set[str]:
        """Keys of the completed tasks."""
        return {r[0] for r in self._db.execute("SELECT key FROM results WHERE status = 'done'")}

    def record(
        self,
        key: str,
        session: int,
        result: dict[str, Any] | None = None,
        error: str | None = None,
    ) -> None:
        """Record one finished task: its result, or the error it failed with."""
        status = "done" if error is None else "failed"
        seconds = None if result is None else result.get("seconds")
        text = None if result is None else json.dumps(result, allow_nan=True)
        with self._db:
            self._db.execute("BEGIN")
            self._db.execute(
                "INSERT OR REPLACE INTO results VALUES (?, ?, ?, ?, ?, ?, ?)",
                (key, status, text, error, seconds, session, time.time()),
            )
            self._db.execute(
                "INSERT INTO computations (key, session, status) VALUES (?, ?, ?)",
                (key, session, status),
            )

    def record_lost(self, key: str, session: int, reason: str) -> None:
        """Record an attempt at a task lost with its worker (the task is tried again)."""
        self._db.execute(
            "INSERT INTO lost (key, session, reason, at) VALUES (?, ?, ?, ?)",
            (key, session, reason, time.time()),
        )

    def lost(self) -> list[tuple[str, int, str]]:
        """Every attempt lost with its worker, in order: (key, session, reason)."""
        return list(self._db.execute("SELECT key, session, reason FROM lost ORDER BY id"))

    def results(self) -> dict[str, tuple[str, dict[str, Any] | None, str | None]]:
        """Every recorded task: key -> (status, result or None, error or None)."""
        out: dict[str, tuple[str, dict[str, Any] | None, str | None]] = {}
        for key, status, text, error in self._db.execute(
            "SELECT key, status, result, error FROM results"
        ):
            result = None if text is None else json.loads(text)
            for old, new in _RENAMED.items():
                if result is not None and old in result and new not in result:
                    result[new] = result.pop(old)
            out[key] = (status, result, error)
        return out

    def computations(self) -> list[tuple[str, int, str]]:
        """Every result received, in order: (key, session, status)."""
        return list(self._db.execute("SELECT key, session, status FROM computations ORDER BY id"))


def _fill(kind: str) -> Any:
    return "" if kind == "str" else math.nan


def _collect(study: Study, store: TaskStore) -> tuple[Any, ...]:
    """Per task of the grid: (scalar outputs, array outputs by index, status, error, wall
    time in s, task key) from what the store holds."""
    records = store.results()
    shape = study.shape
    names = study.outputs
    scalars: dict[str, np.ndarray] = {}
    arrays: dict[str, dict[tuple[int, ...], list[float]]] = {}
    for name in names:
        o = OUTPUTS[name]
        if o.dim is None:
            dtype = object if o.kind == "str" else float
            scalars[name] = np.full(shape, _fill(o.kind), dtype=dtype)
        else:
            arrays[name] = {}
    status = np.zeros(shape, dtype=np.int8)
    error = np.full(shape, "", dtype=object)
    seconds = np.full(shape, math.nan)
    key_var = np.full(shape, "", dtype=object)
    for task in study.tasks:
        idx = task.index
        key_var[idx] = task.key
        rec = records.get(task.key)
        if rec is None:
            continue
        st, result, err = rec
        status[idx] = STATUS[st]
        if err:
            error[idx] = err
        if result is None:
            continue
        seconds[idx] = float(result.get("seconds", math.nan))
        for name in names:
            if name not in result:
                continue
            v = result[name]
            if name in scalars:
                scalars[name][idx] = v if OUTPUTS[name].kind == "str" else float(v)
            else:
                arrays[name][idx] = list(v)
    return scalars, arrays, status, error, seconds, key_var


def _parameters(study: Study) -> tuple[dict[str, Any], dict[str, Any]]:
    """(variables, coordinates) of the spec's axes and Monte Carlo draws."""
    variables: dict[str, Any] = {}
    coords: dict[str, Any] = {}
    for axis in study.axes:
        p = PARAMS[axis.name]
        values = np.array(axis.values, dtype=object if p.kind == "str" else None)
        coords[axis.name] = (axis.name, values, {"units": p.unit, "long_name": p.meaning})
    if study.draws:
        coords["sample"] = (
            "sample",
            np.arange(study.samples),
            {"long_name": "Monte Carlo sample", "units": "1"},
        )
        for d in study.draws:
            p = PARAMS[d.name]
            variables[d.name] = (
                "sample",
                study.drawn[d.name],
                {
                    "units": p.unit,
                    "long_name": p.meaning,
                    "distribution": d.dist,
                    "distribution_parameters": json.dumps([d.a, d.b]),
                },
            )
    return variables, coords


def _bookkeeping(dims: Any, status: Any, error: Any, seconds: Any, key_var: Any) -> dict[str, Any]:
    """The variables of each task's bookkeeping (:data:`BOOKKEEPING`)."""
    return {
        "task_status": (
            dims,
            status,
            {
                "long_name": "status of the task (not of a solver: see solver_status)",
                "flag_values": "0 1 2",
                "flag_meanings": "missing done failed",
            },
        ),
        "error": (dims, error, {"long_name": "error of a failed task"}),
        "seconds": (
            dims,
            seconds,
            {"units": "s", "long_name": "wall time of the task", "deterministic": 0},
        ),
        "task_key": (dims, key_var, {"long_name": "hash of parameters and version"}),
    }


def _attributes(study: Study, status: Any) -> dict[str, Any]:
    """The dataset's global attributes: the spec, the rod, fixed parameters, counts."""
    fixed = (
        {
            k: {"value": v, "unit": PARAMS[k].unit}
            for k, v in study.tasks[0].params.items()
            if k not in study.dims and k not in study.drawn
        }
        if study.tasks
        else {}
    )
    return {
        "title": study.name,
        "description": study.description,
        "source": study.source,
        "spec": study.text,
        "workbench_version": __version__,
        "rod": json.dumps(study.rod.describe()),
        "parameters": json.dumps(fixed),
        "compute": " ".join(study.compute),
        "tasks": len(study.tasks),
        "tasks_done": int((status == 1).sum()),
        "tasks_failed": int((status == 2).sum()),
        "Conventions": "CF-1.10",
    }


def build_dataset(study: Study, store: TaskStore):  # noqa: ANN201 - xarray.Dataset
    """The study's labelled dataset from what the store holds (missing tasks: NaN, task_status 0).

    Every output is a variable of its own name; the task's bookkeeping (its status,
    error, time and key) are variables of names no output has (:data:`BOOKKEEPING`).

    Parameters
    ----------
    study : Study
        The parsed spec.
    store : TaskStore
        Its task store.

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

    scalars, arrays, status, error, seconds, key_var = _collect(study, store)
    dims, shape, names = study.dims, study.shape, study.outputs
    variables, coords = _parameters(study)
    for name in names:
        o = OUTPUTS[name]
        attrs = {"units": o.unit, "long_name": o.meaning, "deterministic": int(o.deterministic)}
        if o.kind == "bool":
            attrs["flag_values"] = "0 1"
            attrs["flag_meanings"] = "false true"
        if o.kind == "int":
            attrs["comment"] = "an integer; NaN where not computed"
        if name in scalars:
            variables[name] = (dims, scalars[name], attrs)
            continue
        # one length per extra dimension, the longest of every output along it
        width = max(
            (len(v) for n in arrays if OUTPUTS[n].dim == o.dim for v in arrays[n].values()),
            default=0,
        )
        if o.dim == "model_frequency":
            width = MODEL_OMEGA.size
        data = np.full((*shape, width), math.nan)
        for idx, v in arrays[name].items():
            data[idx][: len(v)] = v
        variables[name] = ((*dims, o.dim), data, attrs)
    for extra in sorted({str(OUTPUTS[n].dim) for n in arrays}):
        size = next(variables[n][1].shape[-1] for n in arrays if OUTPUTS[n].dim == extra)
        if extra == "model_frequency":
            values = MODEL_OMEGA
            attrs = {"units": "rad/s", "long_name": EXTRA_DIMS[extra]}
        else:
            start = 1 if extra in ("trial", "tap") else 0
            values = np.arange(start, start + size)
            attrs = {"units": "1", "long_name": EXTRA_DIMS[extra]}
        coords[extra] = (extra, values, attrs)
    bookkeeping = _bookkeeping(dims, status, error, seconds, key_var)
    assert tuple(bookkeeping) == BOOKKEEPING
    clash = (set(variables) | set(coords)) & set(bookkeeping)
    if clash:  # pragma: no cover - outputs and parameters are named apart (tested)
        raise RuntimeError(f"variables named twice in the dataset: {sorted(clash)}")
    variables.update(bookkeeping)
    return xr.Dataset(variables, coords=coords, attrs=_attributes(study, status))


def write_dataset(ds: Any, path: str | os.PathLike[str]) -> Path:
    """Write the dataset as NetCDF-4 (h5netcdf), atomically (a reader never sees half a
    file) and without following a link (:func:`workbench.core.fsio.replace_file`)."""
    path = Path(path)
    buf = io.BytesIO()
    ds.to_netcdf(buf, engine="h5netcdf")
    fsio.replace_file(path, buf.getvalue())
    return path


def write_table(study: Study, ds: Any, path: str | os.PathLike[str]) -> Path:
    """One CSV row per task: coordinates, drawn values, scalar outputs (each under its own
    name), the task's status, error and key; written like :func:`write_dataset`."""
    path = Path(path)
    scalar = [n for n in ds.data_vars if ds[n].dims == study.dims and n not in ("task_key",)]
    drawn = list(study.drawn)
    header = [*study.dims, *drawn, *[n for n in scalar if n not in drawn], "task_key"]
    if len(set(header)) != len(header):  # pragma: no cover - names are apart (tested)
        raise RuntimeError(f"columns named twice in the table: {header}")
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(header)
    for task in study.tasks:
        row: list[Any] = []
        for d, i in zip(study.dims, task.index, strict=True):
            row.append(ds[d].values[i])
        for name in drawn:
            row.append(repr(float(ds[name].values[task.index[-1]])))
        for name in header[len(study.dims) + len(drawn) : -1]:
            v = ds[name].values[task.index]
            row.append(repr(float(v)) if isinstance(v, float | np.floating) else v)
        row.append(task.key)
        w.writerow(row)
    fsio.replace_file(path, fh.getvalue().encode())
    return path


def missing(study: Study, done: Iterable[str]) -> list[Any]:
    """The tasks of ``study`` whose key is not in ``done``, one per distinct key."""
    done = set(done)
    seen: set[str] = set()
    out = []
    for t in study.tasks:
        if t.key in done or t.key in seen:
            continue
        seen.add(t.key)
        out.append(t)
    return out
