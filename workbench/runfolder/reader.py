"""A run folder read back: :func:`load_run`, :func:`run_state`, and the damage they report.

Only intact trials are read (those whose CRC-32 checks); a trial that does not check is
named with why, never skipped silently, and the torn last trial of a run that died writing
it is told from damage that came later (see the package's *Damage is reported*).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..core.errors import OptionError
from .folder import _recorded_state
from .format import _STATUS, _read_json, _Scan, _scan

__all__ = ["StoredRun", "load_run", "run_state"]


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
