"""Run folders: everything a run produced, saved as it goes.

A run folder holds

``config.json``
    What was run: plant, settings, disturbances, reference, seed, versions.
``designs.json``
    The ILC designs used (learning-filter coefficients and their figures).
``trials.h5``
    HDF5, one group ``trial_001``, ``trial_002``, ... per completed trial with
    one dataset per signal (attributes ``unit`` and ``description``) and the
    trial's numbers as attributes (``<name>`` and ``<name>_unit``).
``trials.mat``
    The same signals for MATLAB (:func:`scipy.io.savemat`): one K x P matrix
    per signal (row k is trial k), one K-vector per number, and ``units``.
``metrics.json``
    Per-trial numbers, updated after every trial.
``status.json``
    ``running``, ``complete``, ``interrupted`` or ``failed`` and the trials done.

Every file is rewritten or appended as soon as a trial is complete (the .mat
and .json files are written to a temporary name and renamed), so a run that
stops with an error or Ctrl-C keeps every completed trial readable.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import scipy.io

from . import interrupt
from .errors import OptionError
from .jsonio import to_jsonable

__all__ = ["RunStore", "StoredRun", "load_run", "new_run_dir", "prepare_run_dir"]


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
    raise OptionError("out", "a folder in which a new run folder can be made", str(base))


def prepare_run_dir(path: str | os.PathLike[str]) -> Path:
    """Make the run folder ``path`` (if missing) and check that it can take a new run.

    Raises
    ------
    OptionError
        ``out``, if ``path`` is a file, already holds ``trials.h5`` or cannot be made.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OptionError("out", "a folder", str(path))
    if (p / "trials.h5").exists():
        raise OptionError("out", "a folder without an earlier run in it", str(path))
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a folder that can be made", f"{path} ({exc})") from None
    return p


#: Name prefix of a trial's HDF5 group while it is being written.
_PARTIAL = "partial_trial_"


def _write_json(path: Path, obj: object) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with interrupt.deferred():
        tmp.write_text(json.dumps(to_jsonable(obj), indent=2, default=str) + "\n")
        os.replace(tmp, path)


class RunStore:
    """Writes one run folder as the run goes.

    Parameters
    ----------
    path : path-like
        The folder; made if missing. A folder that already holds a run is refused.

    Raises
    ------
    OptionError
        ``out``, if ``path`` is a file or already holds ``trials.h5``.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = prepare_run_dir(path)
        self._trials: list[int] = []
        self._metrics: dict[int, dict[str, float]] = {}
        self._descriptions: dict[str, tuple[str, str]] = {}
        self._set_status("running")

    # -- files ------------------------------------------------------------------
    @property
    def h5_path(self) -> Path:
        """The HDF5 file of the trials."""
        return self.path / "trials.h5"

    @property
    def mat_path(self) -> Path:
        """The MATLAB export."""
        return self.path / "trials.mat"

    def write_config(self, config: Mapping[str, object]) -> None:
        """Save the run's configuration (``config.json``)."""
        _write_json(self.path / "config.json", config)

    def write_designs(self, designs: Mapping[str, object]) -> None:
        """Save the designs (``designs.json``): name -> coefficients and figures."""
        _write_json(self.path / "designs.json", designs)

    def write_trial(
        self,
        k: int,
        signals: Mapping[str, np.ndarray],
        metrics: Mapping[str, float],
        descriptions: Mapping[str, tuple[str, str]] | None = None,
    ) -> None:
        """Append trial ``k``: its signals and numbers, then refresh the exports.

        Parameters
        ----------
        k : int
            Trial number (from 1).
        signals : mapping of str to ndarray
            The trial's signals, each of shape (P,).
        metrics : mapping of str to float
            The trial's numbers.
        descriptions : mapping of str to (unit, meaning), optional
            Unit and meaning of each signal and number, stored as attributes.
        """
        # No Ctrl-C or SIGTERM inside: h5py turns one that lands in its callbacks into
        # other errors; the interrupt is raised once the trial is on disk (workbench.interrupt).
        with interrupt.deferred():
            self._write_trial(k, signals, metrics, descriptions)

    def _write_trial(
        self,
        k: int,
        signals: Mapping[str, np.ndarray],
        metrics: Mapping[str, float],
        descriptions: Mapping[str, tuple[str, str]] | None,
    ) -> None:
        self._descriptions.update(descriptions or {})
        desc = self._descriptions
        with h5py.File(self.h5_path, "a") as f:
            if "format" not in f.attrs:
                f.attrs["format"] = "workbench run, one group per trial"
                f.attrs["temperatures"] = "relative to the initial ambient temperature"
            # written under a temporary name and renamed when complete: a write that stops
            # half-way (error, Ctrl-C) leaves no group that looks like a complete trial
            final, partial = f"trial_{k:03d}", f"{_PARTIAL}{k:03d}"
            if partial in f:
                del f[partial]
            g = f.create_group(partial)
            g.attrs["trial"] = k
            for name, value in signals.items():
                ds = g.create_dataset(name, data=np.asarray(value, float))
                unit, meaning = desc.get(name, ("", ""))
                ds.attrs["unit"] = unit
                ds.attrs["description"] = meaning
            for name, metric in metrics.items():
                g.attrs[name] = metric
                g.attrs[f"{name}_unit"] = desc.get(name, ("", ""))[0]
            f.move(partial, final)
        self._trials.append(k)
        self._metrics[k] = {n: float(v) for n, v in metrics.items()}
        self._set_status("running")  # lists trial k: load_run reads only listed trials
        _write_json(
            self.path / "metrics.json",
            {"trials": self._trials, "metrics": {str(t): m for t, m in self._metrics.items()}},
        )
        self._export_mat()

    def close(self, status: str = "complete", message: str = "") -> None:
        """Record how the run ended: ``complete``, ``interrupted`` or ``failed``."""
        self._set_status(status, message)

    # -- internals ------------------------------------------------------------
    def _set_status(self, status: str, message: str = "") -> None:
        _write_json(
            self.path / "status.json",
            {"status": status, "trials_completed": list(self._trials), "message": message},
        )

    def _export_mat(self) -> None:
        run = load_run(self.path)
        data: dict[str, object] = {}
        for name in run.signal_names:
            data[name] = np.vstack([t[name] for t in run.trials])
        for name in run.metric_names:
            data[name] = np.array([run.metrics[k][name] for k in run.trial_numbers])
        data["trial"] = np.array(run.trial_numbers, dtype=float)
        data["units"] = {n: u for n, u in run.units.items() if n in data}
        tmp = self.path / "trials.tmp.mat"
        scipy.io.savemat(tmp, data, do_compression=True)
        os.replace(tmp, self.mat_path)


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
    """

    path: Path
    config: dict
    designs: dict
    status: dict
    trial_numbers: list[int]
    trials: list[dict[str, np.ndarray]]
    metrics: dict[int, dict[str, float]]
    units: dict[str, str]

    @property
    def signal_names(self) -> list[str]:
        """Names of the signals of a trial."""
        return list(self.trials[0]) if self.trials else []

    @property
    def metric_names(self) -> list[str]:
        """Names of the numbers of a trial."""
        first = next(iter(self.metrics.values()), {})
        return list(first)


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def load_run(path: str | os.PathLike[str]) -> StoredRun:
    """Read a run folder (what :class:`RunStore` wrote, complete or not).

    Only complete trials are read: the groups ``trial_<k>`` of ``trials.h5``
    whose k ``status.json`` lists (all of them if there is no status file); a
    trial whose writing was cut short is left out.

    Raises
    ------
    OptionError
        ``run``, if the folder does not exist.
    """
    p = Path(path)
    if not p.is_dir():
        raise OptionError("run", "an existing run folder", str(path))
    numbers: list[int] = []
    trials: list[dict[str, np.ndarray]] = []
    metrics: dict[int, dict[str, float]] = {}
    units: dict[str, str] = {}
    status = _read_json(p / "status.json")
    listed = status.get("trials_completed")
    if (p / "trials.h5").is_file():
        with h5py.File(p / "trials.h5", "r") as f:
            for key in sorted(f):
                if not key.startswith("trial_"):
                    continue
                g = f[key]
                k = int(g.attrs["trial"])
                if listed is not None and k not in listed:
                    continue
                numbers.append(k)
                trials.append({name: g[name][()] for name in g})
                for name in g:
                    units[name] = str(g[name].attrs.get("unit", ""))
                m = {}
                for name, value in g.attrs.items():
                    if name == "trial" or name.endswith("_unit"):
                        continue
                    m[name] = float(value)
                    units[name] = str(g.attrs.get(f"{name}_unit", ""))
                metrics[k] = m
    return StoredRun(
        p,
        _read_json(p / "config.json"),
        _read_json(p / "designs.json"),
        status,
        numbers,
        trials,
        metrics,
        units,
    )
