"""Streamed trials: a trial whose samples come one by one, saved as they come.

While trial k is streamed its samples go to ``trial_<k>.partial.h5`` (HDF5 in SWMR mode,
flushed after every append, so it stays readable whatever kills the run); when the trial is
complete it becomes group ``trial_<k>`` of ``trials.h5`` exactly as a whole trial is written,
and the file is removed. :class:`_StreamedTrials` holds these methods of
:class:`~workbench.runfolder.writer.RunStore`; it is private to :mod:`workbench.runfolder`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from ..core import interrupt
from .disk import _ROOM_MARGIN, _ROOM_PER_SIGNAL, _make_room, _open_h5

__all__: list[str] = []


class _StreamedTrials:
    """The streamed trials of a :class:`~workbench.runfolder.writer.RunStore` (a base class
    of it: the store's state and its writes are the store's)."""

    if TYPE_CHECKING:  # what the store provides
        path: Path
        _trials: list[int]
        _streams: dict[int, h5py.File]
        _stream_sets: dict[int, dict[str, h5py.Dataset]]
        _descriptions: dict[str, tuple[str, str]]
        _io: Callable[[str], contextlib.AbstractContextManager[None]]
        _set_status: Callable[..., None]
        _write_trial: Callable[..., None]

    def _stream_path(self, k: int) -> Path:
        return self.path / f"trial_{k:03d}.partial.h5"

    def begin_trial(self, k: int, descriptions: Mapping[str, tuple[str, str]]) -> None:
        """Start trial ``k``, whose samples come one by one (:meth:`append_samples`).

        Parameters
        ----------
        k : int
            Trial number (from 1), after the last completed one.
        descriptions : mapping of str to (unit, meaning)
            Every signal of the trial (the names :meth:`append_samples` takes)
            and every number :meth:`end_trial` will get, with unit and meaning.
        """
        if k in self._trials:
            raise ValueError(f"trial {k} is already complete in {self.path}")
        if not descriptions:
            raise ValueError("begin_trial needs the descriptions of the trial's signals")
        with interrupt.deferred(), self._io(f"trial {k} (streamed)"):
            self._discard_stream(k)
            self._descriptions.update(descriptions)
            # a new file (its old name removed, a link planted there too), made exclusively
            f = _open_h5(self._stream_path(k), libver="latest", locking=False)
            self._streams[k] = f
            _make_room(f.id.get_vfd_handle(), _ROOM_MARGIN + _ROOM_PER_SIGNAL * len(descriptions))
            f.attrs["trial"] = k
            sets = self._stream_sets[k] = {}
            for name, (unit, meaning) in descriptions.items():
                ds = f.create_dataset(
                    name, shape=(0,), maxshape=(None,), chunks=(256,), dtype=float
                )
                ds.attrs["unit"] = unit
                ds.attrs["description"] = meaning
                sets[name] = ds
            f.swmr_mode = True  # from here every flush leaves a readable file
        self._set_status("running", trial_in_progress=k)

    def _discard_stream(self, k: int) -> None:
        self._stream_sets.pop(k, None)
        f = self._streams.pop(k, None)
        if f is not None:
            with contextlib.suppress(Exception):
                f.close()
        with contextlib.suppress(FileNotFoundError):
            self._stream_path(k).unlink()

    def append_samples(self, k: int, arrays: Mapping[str, object]) -> None:
        """Append samples to the streamed trial ``k`` and flush them to disk.

        Parameters
        ----------
        k : int
            The trial begun with :meth:`begin_trial`.
        arrays : mapping of str to float or array_like
            Some of the trial's signals, each a number (one sample) or a 1-D
            array; all of the same length. Signals not given keep their length
            (a signal recorded at another rate may lag behind).
        """
        f = self._streams.get(k)
        sets = self._stream_sets.get(k)
        if f is None or sets is None:
            raise ValueError(f"trial {k} was not begun (begin_trial) in {self.path}")
        cols = {n: np.atleast_1d(np.asarray(v, float)) for n, v in arrays.items()}
        unknown = [n for n in cols if n not in sets]
        if unknown:
            raise ValueError(f"signals {unknown} were not described in begin_trial({k}, ...)")
        sizes = {c.shape for c in cols.values()}
        if len(sizes) > 1 or any(len(s) != 1 for s in sizes):
            raise ValueError("append_samples needs 1-D arrays of one length")
        with interrupt.deferred(), self._io(f"trial {k} (streamed)"):
            room = sum(col.nbytes + _ROOM_PER_SIGNAL for col in cols.values()) + _ROOM_MARGIN
            _make_room(f.id.get_vfd_handle(), room)
            for name, col in cols.items():
                _extend(sets[name], col)

    def append_sample(self, k: int, values: Mapping[str, float]) -> None:
        """Append one sample (signal name -> value) to the streamed trial ``k``."""
        self.append_samples(k, values)

    def end_trial(self, k: int, metrics: Mapping[str, float]) -> None:
        """Make the streamed trial ``k`` complete: one group of ``trials.h5``, atomically.

        Its signals (as streamed) and ``metrics`` become group ``trial_<k>``
        exactly as :meth:`write_trial` writes it; the streamed file is removed.
        """
        f = self._streams.pop(k, None)
        self._stream_sets.pop(k, None)
        if f is None:
            raise ValueError(f"trial {k} was not begun (begin_trial) in {self.path}")
        with interrupt.deferred(), self._io(f"trial {k} to trials.h5"):
            # the numbers' descriptions made (empty) datasets too: they are attributes
            signals = {n: f[n][()] for n in f if not (n in metrics and f[n].shape == (0,))}
            f.close()
            self._write_trial(k, signals, metrics, None)
            self._stream_path(k).unlink()


def _extend(ds: h5py.Dataset, col: np.ndarray) -> None:
    """Append ``col`` (1-D float) to the extensible 1-D dataset ``ds`` and flush it.

    By h5py's low-level calls on a dataset opened once, at ``begin_trial``: looking a
    dataset up by name in an SWMR file took some 2 ms each (40 ms for the 18 signals of a
    sample, measured here), and the high-level resize and slicing 3x the CPU of these; a
    real-time run's writer pays this every sample.
    """
    dsid = ds.id
    n = dsid.shape[0]
    dsid.set_extent((n + col.size,))
    space = dsid.get_space()
    space.select_hyperslab((n,), (col.size,))
    memory = h5py.h5s.create_simple((col.size,))
    dsid.write(memory, space, np.ascontiguousarray(col, dtype=np.float64))
    dsid.flush()
