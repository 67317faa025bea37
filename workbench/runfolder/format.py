"""The record of a run folder: its file names, and what ``trials.h5`` holds per trial.

A trial is one HDF5 group ``trial_<k>`` of ``trials.h5``: one dataset per signal (attributes
``unit`` and ``description``), the trial's numbers as attributes (``<name>`` and
``<name>_unit``), its number (``trial``) and its checksum (``crc32``, :func:`_trial_crc`).
This module writes the attributes, computes the checksum, reads a group back and checks it
(:func:`_scan`); it is private to :mod:`workbench.runfolder`.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..core import fsio
from ..core.jsonio import to_jsonable

__all__: list[str] = []

#: Name prefix of a trial's HDF5 group while it is being written.
_PARTIAL = "partial_trial_"
_LOCK = "lock.json"
_STATUS = "status.json"
_RESERVE = ".reserve"
_TMP = fsio.TMP_SUFFIX
#: Files that mark a folder as a run folder (the first ones a RunStore writes).
_MARKERS = (_LOCK, _STATUS)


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
    the group, it lets a single fsync per trial suffice (see :mod:`workbench.runfolder`, *Durable*).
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


def _json_bytes(obj: object) -> bytes:
    return (json.dumps(to_jsonable(obj), indent=2, default=str) + "\n").encode()


def _read_json(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}
