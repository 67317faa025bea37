"""What a run folder holds, read back: the trials of ``trials.h5`` (their checksums),
:class:`StoredRun`, :func:`load_run`, and the MATLAB export."""

from __future__ import annotations

import os
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..errors import OptionError
from ._files import _STATUS, _TMP, _fsync_dir, _fsync_file, _read_json
from ._owner import run_state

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
    the group, it lets a single fsync per trial suffice (see the module's *Durable*).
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


def _read_group(g: h5py.Group) -> tuple[int, dict[str, np.ndarray], dict[str, float], dict]:
    """(k, signals, numbers, units) of a trial's group; ValueError if it does not check.

    A group without ``crc32`` (written before the checksum was) is taken as it is.
    """
    k = int(g.attrs["trial"])
    signals = {name: g[name][()] for name in g}
    units = {name: str(g[name].attrs.get("unit", "")) for name in g}
    raw = {n: v for n, v in g.attrs.items() if n not in _NOT_METRICS and not n.endswith("_unit")}
    metrics = {n: float(v) for n, v in raw.items()}
    for name in raw:
        units[name] = str(g.attrs.get(f"{name}_unit", ""))
    crc = g.attrs.get("crc32")
    if crc is not None and int(crc) != _trial_crc(signals, metrics):
        raise ValueError(f"trial {k} does not match its checksum")
    return k, signals, metrics, units


def _complete_groups(f: h5py.File) -> Iterator[tuple[str, tuple]]:
    """(name, _read_group) of every complete, intact trial in ``trials.h5``, in order."""
    for key in sorted(f, key=lambda name: (len(name), name)):  # trial_999 before trial_1000
        if not key.startswith("trial_"):
            continue
        try:
            yield key, _read_group(f[key])
        except (KeyError, ValueError, OSError, RuntimeError, TypeError):
            continue  # torn by a kill or power loss mid-write: not a complete trial


def _save_mat_tmp(
    folder: Path,
    numbers: list[int],
    trials: Sequence[Mapping[str, np.ndarray]],
    metrics: Mapping[int, Mapping[str, float]],
    units: Mapping[str, str],
) -> Path:
    """Write ``trials.mat`` to its temporary name (not fsynced); return that name.

    A K x P matrix per signal, a K-vector per number, ``trial`` and ``units``;
    uncompressed (see the module's *Cost per trial*).
    """
    import scipy.io

    data: dict[str, object] = {}
    for name in trials[0] if trials else ():
        data[name] = np.vstack([t[name] for t in trials])
    names = list(next(iter(metrics.values()), {})) if metrics else []
    for name in names:
        data[name] = np.array([metrics[k][name] for k in numbers])
    data["trial"] = np.array(numbers, dtype=float)
    data["units"] = {n: units.get(n, "") for n in data if n != "trial"}
    tmp = folder / ("trials.mat" + _TMP)
    scipy.io.savemat(tmp, data, do_compression=False)
    return tmp


def export_run(path: str | os.PathLike[str]) -> Path:
    """Write ``trials.mat`` of a run folder from its ``trials.h5`` (after a SIGKILL, say:
    a run that ends otherwise writes it itself)."""
    p = Path(path)
    run = load_run(p)
    tmp = _save_mat_tmp(p, run.trial_numbers, run.trials, run.metrics, run.units)
    _fsync_file(tmp)
    os.replace(tmp, p / "trials.mat")
    _fsync_dir(p)
    return p / "trials.mat"


@dataclass(frozen=True)
class StoredRun:
    """A run folder as read back.

    Attributes
    ----------
    path : Path
        The folder.
    config, designs, status : dict
        The JSON files (empty if missing).
    trial_numbers : list of int
        The completed trials, in order.
    trials : list of dict
        Per trial, signal name -> ndarray.
    metrics : dict of int to dict
        Per trial, number name -> value.
    units : dict of str to str
        Unit of every signal and number.
    state : str
        :func:`run_state` when it was read: ``running``, ``dead``, ``complete``,
        ``interrupted``, ``failed`` or ``none``.
    """

    path: Path
    config: dict
    designs: dict
    status: dict
    trial_numbers: list[int]
    trials: list[dict[str, np.ndarray]]
    metrics: dict[int, dict[str, float]]
    units: dict[str, str]
    state: str = field(default="none")

    @property
    def signal_names(self) -> list[str]:
        """Names of the signals of a trial."""
        return list(self.trials[0]) if self.trials else []

    @property
    def metric_names(self) -> list[str]:
        """Names of the numbers of a trial."""
        first = next(iter(self.metrics.values()), {})
        return list(first)


def load_run(path: str | os.PathLike[str], trials: list[int] | None = None) -> StoredRun:
    """Read a run folder (what :class:`RunStore` wrote, complete or not, live or dead).

    Only complete trials are read: the groups ``trial_<k>`` of ``trials.h5``
    (the record of the run) that check against their CRC-32; a trial whose
    writing was cut short (a partial group, or one torn by a kill or a power
    loss) is left out. ``status.json``'s list of trials is not needed: it is
    advisory, and may lag behind ``trials.h5`` after a crash of the machine.

    Parameters
    ----------
    path : path-like
        The run folder.
    trials : list of int, optional
        Read only these trials (of the complete ones).

    Raises
    ------
    OptionError
        ``run``, if the folder does not exist.
    """
    p = Path(path)
    if not p.is_dir():
        raise OptionError("run", "an existing run folder", str(path))
    numbers: list[int] = []
    out_trials: list[dict[str, np.ndarray]] = []
    metrics: dict[int, dict[str, float]] = {}
    units: dict[str, str] = {}
    if (p / "trials.h5").is_file():
        with h5py.File(p / "trials.h5", "r", locking=False) as f:
            for _, (k, signals, numbers_k, units_k) in _complete_groups(f):
                if trials is not None and k not in trials:
                    continue
                numbers.append(k)
                out_trials.append(signals)
                metrics[k] = numbers_k
                units.update(units_k)
    return StoredRun(
        p,
        _read_json(p / "config.json"),
        _read_json(p / "designs.json"),
        _read_json(p / _STATUS),
        numbers,
        out_trials,
        metrics,
        units,
        run_state(p),
    )
