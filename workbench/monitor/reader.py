"""Reading a run folder as it grows, without writing or locking anything in it.

A :class:`RunReader` follows one run folder (:mod:`workbench.runfolder`) and,
on each :meth:`~RunReader.poll`, takes in what landed since the last one:

* the streamed trial ``trial_<k>.partial.h5`` (HDF5 in SWMR mode, flushed by
  the run after every sample): opened as an SWMR reader, each dataset
  refreshed and only its new rows read. A file that appears is opened, one
  that is replaced (a resumed run starts the trial anew) is reopened, one that
  is removed (the trial is complete and now a group of ``trials.h5``) is let go;
* ``trials.h5``, the record of the run: read again when its size or time
  changed and has stayed so for one poll (the run writes a trial's group in a
  few milliseconds), through :func:`workbench.runfolder.load_run`, which keeps
  only the trials whose CRC-32 checks;
* ``status.json`` and ``config.json`` (small JSON files replaced atomically)
  and :func:`workbench.runfolder.run_state`.

Every file is opened read-only without HDF5's file locking (``locking=False``),
so the run never waits for the monitor; anything torn, damaged or missing is
reported in :attr:`RunReader.error` and tried again at the next poll, never
raised. Of the complete trials the reader keeps every trial's numbers and the
signals of the last two (the page shows the current and the previous trial).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .channels import Layout, Series, layout
from .paths import linked_entry, read_json, refused_because

__all__ = ["TrialData", "RunReader", "Update", "config_value"]

_STREAM = re.compile(r"^trial_(\d+)\.partial\.h5$")
#: Complete trials whose signals are kept (the current and the previous one).
KEEP_SIGNALS = 2
#: Seconds between two reads of status.json and config.json (the run rewrites its status
#: every 2 s, and within 0.25 s of a trial's end).
STATUS_EVERY = 0.5


@dataclass
class TrialData:
    """One trial as read: complete (from ``trials.h5``) or streamed so far.

    Attributes
    ----------
    k : int
        The trial's number.
    signals : dict of str to ndarray
        The signals of the layout (streamed: the samples so far); empty for an
        old complete trial whose signals were let go.
    units : dict of str to str
        Unit of every signal and number.
    metrics : dict of str to float
        The trial's numbers (empty while it is streamed).
    complete : bool
        Whether it is a complete trial of ``trials.h5``.
    """

    k: int
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    complete: bool = False

    @property
    def samples(self) -> int:
        """Samples held: the shortest of the signals (0 if none)."""
        return min((len(v) for v in self.signals.values()), default=0)


@dataclass
class Update:
    """What one poll found.

    Attributes
    ----------
    samples : tuple or None
        ``(k, start, signals)``: new samples ``start..`` of the streamed trial ``k``.
    reload : bool
        The trials or the streamed trial changed in a way that needs the whole
        page again (a trial completed, a new one began, a file was replaced).
    status : bool
        The status (state, trials done, message) changed.
    """

    samples: tuple[int, int, dict[str, np.ndarray]] | None = None
    reload: bool = False
    status: bool = False

    def __bool__(self) -> bool:
        return self.samples is not None or self.reload or self.status


def config_value(config: dict[str, Any], *keys: str, default: Any = None) -> Any:
    """``config[k1][k2]...``, or ``default`` where a key is missing or not a mapping."""
    cur: Any = config
    for key in keys:
        if not isinstance(cur, dict) or key not in cur:
            return default
        cur = cur[key]
    return cur


def _signature(path: Path) -> tuple[int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_size, st.st_mtime_ns)


def _column(values: np.ndarray, s: Series) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if s.column is not None:
        return arr[:, s.column] if arr.ndim == 2 and arr.shape[1] > s.column else np.empty(0)
    return arr if arr.ndim == 1 else np.empty(0)


class _Buffer:
    """A growing 1-D float array (capacity doubled as it fills)."""

    def __init__(self) -> None:
        self._data = np.empty(256)
        self.size = 0

    def extend(self, values: np.ndarray) -> None:
        need = self.size + len(values)
        if need > len(self._data):
            grown = np.empty(max(need, 2 * len(self._data)))
            grown[: self.size] = self._data[: self.size]
            self._data = grown
        self._data[self.size : need] = values
        self.size = need

    @property
    def values(self) -> np.ndarray:
        return self._data[: self.size]


class _Stream:
    """An SWMR reader of one streamed trial file."""

    def __init__(self, path: Path, k: int) -> None:
        import h5py

        self.path = path
        self.k = k
        self.inode = os.stat(path).st_ino
        self.file = h5py.File(path, "r", libver="latest", swmr=True, locking=False)
        shapes = {n: self.file[n].shape for n in self.file}
        units = {n: str(self.file[n].attrs.get("unit", "")) for n in self.file}
        self.layout: Layout = layout(shapes, units)
        self.units = units
        self.n = 0
        self._held: dict[str, _Buffer] = {}

    @property
    def data(self) -> TrialData:
        """The samples so far."""
        return TrialData(self.k, {n: b.values for n, b in self._held.items()}, self.units)

    def read(self) -> tuple[int, dict[str, np.ndarray], bool] | None:
        """Refresh and read the new rows: (start, new rows, whether the set of streamed
        signals changed), or None if no complete sample came."""
        lengths: dict[str, int] = {}
        for s in self.layout.series:
            ds = self.file[s.source]
            ds.refresh()
            lengths[s.name] = int(ds.shape[0])
        streamed = [s for s in self.layout.series if lengths[s.name] > 0]
        n = min((lengths[s.name] for s in streamed), default=0)
        have = self.n
        if n <= have:
            return None
        new: dict[str, np.ndarray] = {}
        changed = False
        for s in streamed:
            held = self._held.get(s.name)
            if held is None:  # a signal streamed from now on: read from its start
                held = self._held[s.name] = _Buffer()
                changed = changed or have > 0
            values = _column(self.file[s.source][held.size : n], s)
            held.extend(values)
            new[s.name] = held.values[have:n]
        self.n = n
        return have, new, changed

    def close(self) -> None:
        try:
            self.file.close()
        except Exception:  # noqa: BLE001 - a torn file closes as it can
            pass


class RunReader:
    """Follows one run folder; see the module notes.

    Parameters
    ----------
    path : Path
        The run folder (its real path).
    clock : callable
        Wall clock, s since the epoch (injectable for tests).
    """

    def __init__(self, path: Path, clock: Any = time.time) -> None:
        self.path = Path(path)
        self.clock = clock
        self.config: dict[str, Any] = {}
        self.status: dict[str, Any] = {}
        self.state = "none"
        self.trials: dict[int, TrialData] = {}
        self.layout = Layout()
        self.stream: _Stream | None = None
        self.error = ""
        self._h5_damage = ""  # what load_run said it could not read in trials.h5
        self.version = 0
        #: Wall time at which trial k's group was on disk (trials.h5's time then), s.
        self.completed_at: dict[int, float] = {}
        #: Wall time at which trial k began (estimated from its first samples seen), s.
        self.started_at: dict[int, float] = {}
        self._h5_seen: tuple[int, int, int] | None = None
        self._h5_pending: tuple[int, int, int] | None = None
        self._config_sig: tuple[int, int, int] | None = None
        self._status_text = ""
        self._json_read = -math.inf

    # -- what the page needs ---------------------------------------------------------------
    @property
    def live(self) -> TrialData | None:
        """The streamed trial in progress, if any (not yet complete)."""
        if self.stream is None or self.stream.k in self.trials:
            return None
        return self.stream.data

    @property
    def current(self) -> TrialData | None:
        """The trial in progress, else the last complete one."""
        live = self.live
        if live is not None:
            return live
        return self.trials[max(self.trials)] if self.trials else None

    @property
    def current_layout(self) -> Layout:
        """What the signals of :attr:`current` are."""
        if self.live is not None and self.stream is not None:
            return self.stream.layout
        return self.layout

    @property
    def previous(self) -> TrialData | None:
        """The complete trial before :attr:`current`."""
        cur = self.current
        if cur is None:
            return None
        before = [k for k in self.trials if k < cur.k]
        return self.trials[max(before)] if before else None

    @property
    def time_scale(self) -> float:
        """Plant seconds per wall second (1 if the run is not paced faster)."""
        scale = config_value(self.config, "time_scale")
        try:
            scale = float(scale)
        except (TypeError, ValueError):
            return 1.0
        return scale if math.isfinite(scale) and scale > 0 else 1.0

    @property
    def sample_time(self) -> float:
        """T_s of the run, s."""
        try:
            ts = float(config_value(self.config, "sample_time", default=1.0))
        except (TypeError, ValueError):
            return 1.0
        return ts if math.isfinite(ts) and ts > 0 else 1.0

    # -- polling -----------------------------------------------------------------------------
    def poll(self) -> Update:
        """Take in what landed since the last poll (never raises for the run's files)."""
        update = Update()
        linked = linked_entry(self.path)
        if linked:  # planted after the run wrote it: what was read stays, nothing more is
            self._drop_stream()
            self.error = refused_because(self.path, linked)
            if self.state != "refused":
                self.state, update.status = "refused", True
            return update
        errors: list[str] = []
        self._poll_json(update)
        try:
            self._poll_trials(update)
        except Exception as exc:  # noqa: BLE001 - a damaged trials.h5: said, tried again
            errors.append(f"trials.h5 cannot be read ({type(exc).__name__}: {exc})")
        if self._h5_damage:  # load_run read what it could and said what it could not
            errors.append(f"trials.h5: {self._h5_damage}")
        try:
            self._poll_stream(update)
        except Exception as exc:  # noqa: BLE001 - a torn streamed file: tried again
            errors.append(f"the streamed trial cannot be read ({type(exc).__name__}: {exc})")
            self._drop_stream()
        self.error = "; ".join(errors)
        if update.reload:
            self.version += 1
        return update

    def close(self) -> None:
        """Let go of the streamed file."""
        self._drop_stream()

    def _poll_json(self, update: Update) -> None:
        now = time.monotonic()
        if now - self._json_read < STATUS_EVERY:
            return
        self._json_read = now
        sig = _signature(self.path / "config.json")
        if sig != self._config_sig:
            doc = read_json(self.path / "config.json")
            if doc is not None:
                self._config_sig = sig
                if doc != self.config:
                    self.config = doc
                    update.reload = True
        from ..runfolder import run_state

        status = read_json(self.path / "status.json")
        state = run_state(self.path)
        if status is not None:
            text = json.dumps(
                {k: v for k, v in status.items() if k not in ("heartbeat",)}, sort_keys=True
            )
            if text != self._status_text:
                self._status_text = text
                self.status = status
                update.status = True
        if state != self.state:
            self.state = state
            update.status = True

    def _poll_trials(self, update: Update) -> None:
        h5 = self.path / "trials.h5"
        sig = _signature(h5)
        if sig is None or sig == self._h5_seen:
            self._h5_pending = None
            return
        if sig != self._h5_pending:
            self._h5_pending = sig  # read once it has stayed the same for one poll
            return
        from ..runfolder import load_run

        run = load_run(self.path)
        self._h5_seen, self._h5_pending = sig, None
        self._h5_damage = run.damage
        numbers = set(run.trial_numbers)
        if numbers == set(self.trials):
            return
        on_disk = sig[2] / 1e9
        for k in numbers - set(self.trials):
            self.completed_at.setdefault(k, on_disk)
        for k in set(self.trials) - numbers:
            self.trials.pop(k)  # a resumed run dropped a torn trial
        for k, signals in zip(run.trial_numbers, run.trials, strict=True):
            units = {n: run.units.get(n, "") for n in signals}
            units.update({n: run.units.get(n, "") for n in run.metrics[k]})
            shapes = {n: np.shape(v) for n, v in signals.items()}
            self.layout = layout(shapes, units)
            self.trials[k] = TrialData(k, self._keep(signals), units, run.metrics[k], True)
        for k in sorted(self.trials)[:-KEEP_SIGNALS]:
            self.trials[k].signals = {}
        update.reload = True

    def _keep(self, signals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The layout's signals of a complete trial (each a 1-D array)."""
        out: dict[str, np.ndarray] = {}
        for s in self.layout.series:
            if s.source in signals:
                out[s.name] = _column(signals[s.source], s)
        return out

    def _stream_path(self) -> tuple[int, Path] | None:
        """The newest streamed trial's file that is not a complete trial yet."""
        found: list[tuple[int, Path]] = []
        try:
            names = os.listdir(self.path)
        except OSError:
            return None
        for name in names:
            m = _STREAM.match(name)
            if m and int(m[1]) not in self.trials:
                found.append((int(m[1]), self.path / name))
        return max(found) if found else None

    def _poll_stream(self, update: Update) -> None:
        found = self._stream_path()
        s = self.stream
        if s is not None:
            gone = found is None or found[0] != s.k
            replaced = False
            if not gone:
                try:
                    replaced = os.stat(s.path).st_ino != s.inode
                except OSError:
                    gone = True
            if s.k in self.trials:  # complete: trials.h5 holds it now
                self._drop_stream()
                s = None
            elif replaced or (gone and found is not None):
                self._drop_stream()  # a new trial, or the same trial begun anew
                update.reload = True
                s = None
            elif gone:
                return  # removed, not yet in trials.h5 as we read it: keep what we have
        if s is None:
            if found is None:
                return
            self.stream = s = _Stream(found[1], found[0])
            update.reload = True
        got = s.read()
        if got is None:
            return
        start, new, changed = got
        update.reload = update.reload or changed
        if s.k not in self.started_at and "time" in new and len(new["time"]):
            t = float(new["time"][-1])
            self.started_at[s.k] = self.clock() - (t if math.isfinite(t) else 0) / self.time_scale
        update.samples = (s.k, start, new)

    def _drop_stream(self) -> None:
        if self.stream is not None:
            self.stream.close()
            self.stream = None
