"""What a run folder holds, read back: the trials of ``trials.h5`` (their checksums),
:class:`StoredRun`, :func:`load_run`, and the MATLAB export."""

from __future__ import annotations

import io
import os
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..errors import OptionError
from ._files import _STATUS, _fsync_dir, _fsync_file, _read_json, _refuse_links, _write_tmp
from ._owner import _recorded_state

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


def _listed_complete(status: Mapping[str, object]) -> set[int]:
    """The trials that status.json lists as complete (each was on disk when it was listed)."""
    listed = status.get("trials_completed")
    if not isinstance(listed, list):
        return set()
    return {int(k) for k in listed if isinstance(k, int | float) and not isinstance(k, bool)}


def _torn(scan: _Scan, status: Mapping[str, object]) -> int | None:
    """The trial that a kill or a power loss tore while the run wrote it, if any: only the
    last trial in the file can be, and only if the run never reported it (every trial
    status.json lists was fsynced before it was listed, so its damage came later)."""
    last = scan.last
    if last in scan.damaged and last not in _listed_complete(status):
        return last
    return None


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
    # savemat opens a name as it finds it (a link planted there is followed): the file is
    # made in memory and written through fsio (created exclusively, no link followed)
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, data, do_compression=False)  # type: ignore[arg-type]  # a file object: documented
    return _write_tmp(folder / "trials.mat", buffer.getvalue(), sync=False)


def export_run(path: str | os.PathLike[str]) -> Path:
    """Write ``trials.mat`` of a run folder from its ``trials.h5`` (after a SIGKILL, say:
    a run that ends otherwise writes it itself): its intact trials."""
    p = Path(path)
    _refuse_links(p, "run")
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
        ``interrupted``, ``failed``, ``damaged`` or ``none``.
    damaged : dict of int to str
        Trials in ``trials.h5`` that are not read because they do not check (their
        CRC-32, or HDF5 cannot read them): trial number -> why. Never silently left out.
    torn : int or None
        The one of ``damaged`` that is the last trial, cut while the run wrote it (a kill
        or a power loss; the run never reported it): the only damage :meth:`RunStore.resume`
        drops. Any other damaged trial makes the state ``damaged``.
    problems : tuple of str
        What is wrong beyond single trials (``trials.h5`` cannot be opened, a group that
        is not a trial's name).
    descriptions : dict of str to (str, str)
        Unit and meaning of every signal and number.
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
    damaged: dict[int, str] = field(default_factory=dict)
    torn: int | None = None
    problems: tuple[str, ...] = ()
    descriptions: dict[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def damage(self) -> str:
        """The damage in one line ("" if none): each damaged trial (the torn last one
        apart) and each problem, with why."""
        parts = [f"trial {k} {why}" for k, why in sorted(self.damaged.items()) if k != self.torn]
        return "; ".join(parts + list(self.problems))

    def require_intact(self, option: str = "run") -> None:
        """Refuse to go on with a damaged folder (a torn last trial apart, which
        :meth:`RunStore.resume` drops): nothing in it is deleted, and the message says how
        to salvage its good trials into a new folder.

        Raises
        ------
        OptionError
            ``option``, naming the damaged trials and why.
        """
        if self.damage and self.state != "running":  # a live run: its owner refuses
            raise OptionError(
                option,
                "a run folder without damaged trials",
                f"{self.path} ({self.damage}; nothing was deleted: workbench salvage "
                f"{self.path} --out NEW_DIR copies the good trials into a new run folder "
                "to resume)",
            )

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

    Only intact trials are read: the groups ``trial_<k>`` of ``trials.h5`` (the record of
    the run) that check against their CRC-32. None is left out silently: a trial that does
    not check is named in :attr:`StoredRun.damaged` with why, and the state is ``damaged``
    unless it is a torn last trial (:attr:`StoredRun.torn`: its writing cut short by a kill
    or a power loss, which :meth:`RunStore.resume` drops). ``status.json``'s list of trials
    is not needed for reading (it is advisory, and may lag behind ``trials.h5`` after a
    crash of the machine); it tells a torn last trial from one damaged after it was done.

    Parameters
    ----------
    path : path-like
        The run folder.
    trials : list of int, optional
        Read only these trials (of the intact ones); every trial is checked.

    Raises
    ------
    OptionError
        ``run``, if the folder does not exist.
    """
    p = Path(path)
    if not p.is_dir():
        raise OptionError("run", "an existing run folder", str(path))
    status = _read_json(p / _STATUS)
    scan = _read_trials(p, trials)
    descriptions: dict[str, tuple[str, str]] = {}
    for _, _, _, described in scan.good:
        descriptions.update(described)
    units = {name: unit for name, (unit, _) in descriptions.items()}
    torn = _torn(scan, status)
    recorded = _recorded_state(p)
    damaged = bool(scan.problems or set(scan.damaged) - {torn})
    return StoredRun(
        p,
        _read_json(p / "config.json"),
        _read_json(p / "designs.json"),
        status,
        [k for k, *_ in scan.good],
        [signals for _, signals, _, _ in scan.good],
        {k: metrics for k, _, metrics, _ in scan.good},
        units,
        "damaged" if damaged and recorded != "running" else recorded,
        dict(scan.damaged),
        torn,
        tuple(scan.problems),
        descriptions,
    )


def _read_trials(p: Path, only: Iterable[int] | None = None) -> _Scan:
    """:func:`_scan` of the folder's ``trials.h5`` (empty if there is none), a file that
    cannot be opened as a problem."""
    path = p / "trials.h5"
    if not os.path.lexists(path):
        return _Scan()
    try:
        with h5py.File(path, "r", locking=False) as f:
            return _scan(f, only)
    except Exception as exc:  # noqa: BLE001 - whatever HDF5 raises for a damaged file
        why = " ".join(str(exc).split()) or type(exc).__name__
        return _Scan(problems=[f"trials.h5 cannot be read ({why})"])


def run_state(path: str | os.PathLike[str]) -> str:
    """How a run folder stands: ``running`` (its owner lives), ``dead`` (it does not,
    though the status says running), ``damaged`` (a trial in ``trials.h5`` does not
    check, a torn last trial apart: see :func:`load_run`), or its recorded ``complete``,
    ``interrupted``, ``failed``; ``none`` for a folder without a status.

    Every trial of a run that is not running is read to check it (the cost of reading
    the folder); the status of a live run is taken as it is."""
    p = Path(path)
    recorded = _recorded_state(p)
    if recorded == "running":
        return recorded
    scan = _read_trials(p)
    if scan.problems or set(scan.damaged) - {_torn(scan, _read_json(p / _STATUS))}:
        return "damaged"
    return recorded
