"""The writer of a run folder: :class:`RunStore`, its only writer while the run lives.

It takes the folder (the owner lock, the space check and the reserve), writes the setup
files, appends each trial to ``trials.h5`` (one fsync per trial, room allocated before HDF5
writes), streams trials sample by sample (:mod:`workbench.runfolder.stream`), keeps
``status.json`` and its heartbeat, resumes a folder whose owner is dead, and writes the
exports and the final status on every way out (see the package's guarantees).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

import h5py
import numpy as np

from ..core import defaults, fsio, interrupt
from ..core.errors import OptionError, RunFailure
from ..core.jsonio import to_jsonable
from .disk import (
    _ROOM_MARGIN,
    _ROOM_PER_SIGNAL,
    _make_room,
    _open_h5,
    _refuse_links,
    _why,
    _write_failure,
    _write_reserve,
)
from .exports import _save_mat_tmp
from .folder import (
    _clean_leftovers,
    _completed_trials,
    _is_run_folder,
    _missing_folders,
    _recorded_state,
    _remove_folders,
    new_run_dir,
    prepare_run_dir,
)
from .format import _PARTIAL, _RESERVE, _STATUS, _TMP, _json_bytes, _set_attrs, _trial_crc
from .lock import FolderLock
from .reader import StoredRun, load_run
from .stream import _StreamedTrials

__all__ = ["RunStore"]


class RunStore(_StreamedTrials):
    """Writes one run folder as the run goes; the folder's only writer while it is open.

    Parameters
    ----------
    path : path-like
        The folder; made if missing. It must be new, empty, or a run folder
        without completed trials whose owner is dead.
    reserve : int, optional
        Bytes that must be free in the folder (see :meth:`probe`).

    Raises
    ------
    OptionError
        ``out``, if ``path`` is empty, a file, a folder of other files, holds a
        run, is owned by a live run, is read-only or its disk is full.
    """

    def __init__(self, path: str | os.PathLike[str], reserve: int = 0) -> None:
        made = _missing_folders(path)
        self.path = prepare_run_dir(path)
        try:
            lock = FolderLock(self.path, "run")
        except BaseException:
            _remove_folders(made)  # refused: nothing of this run stays behind
            raise
        try:
            if _completed_trials(self.path) or _recorded_state(self.path) == "complete":
                # a run that ended while we waited for the folder
                raise OptionError("out", "a folder without an earlier run in it", str(path))
            self._open(lock, clean=True, reserve=reserve)
            self._set_status("running", now=True)  # marks the folder as a run folder at once
        except BaseException:
            self._give_up(lock, take_back=made)
            raise

    @classmethod
    def in_new_folder(
        cls, base: str | os.PathLike[str], prefix: str = "run", reserve: int = 0
    ) -> RunStore:
        """A store on a new folder ``base/<prefix>-YYYYmmdd-HHMMSS[-n]``
        (:func:`new_run_dir`); if the store refuses it (the space check, say), the folder
        is removed again, with ``base`` and its parents if this call made them.

        Raises
        ------
        OptionError
            ``out``, as :class:`RunStore` does.
        """
        made = _missing_folders(base)
        path = new_run_dir(base, prefix)
        try:
            return cls(path, reserve=reserve)
        except BaseException:
            _remove_folders([*made, path])
            raise

    def _give_up(self, lock: FolderLock, take_back: list[Path] | None) -> None:
        """Undo an open that failed: stop the status thread, and give the folder up. With
        ``take_back`` (a new run refused), remove what this open made: the reserve,
        ``lock.json`` if the lock made it, and the folders it made (``take_back``)."""
        stop = getattr(self, "_stop_beat", None)
        if stop is not None:
            stop.set()
            self._status_changed.set()
        if take_back is None:
            lock.release(remove=True)  # the folder as it was: the previous owner's record
            return
        for name in (_RESERVE, _STATUS + _TMP):
            with contextlib.suppress(OSError):
                (self.path / name).unlink()
        lock.release(ended="refused", remove=True)
        _remove_folders(take_back)

    def _open(self, lock: FolderLock, clean: bool, reserve: int = 0) -> None:
        """Set the store up on a folder whose lock is held; the caller gives the lock up
        (:meth:`_give_up`) if this raises."""
        self._lock = lock
        self._trials: list[int] = []
        self._metrics: dict[int, dict[str, float]] = {}
        self._descriptions: dict[str, tuple[str, str]] = {}
        self._status_lock = threading.Lock()
        self._status: dict[str, object] = {"status": "running", "message": ""}
        self._streams: dict[int, h5py.File] = {}
        self._stream_sets: dict[int, dict[str, h5py.Dataset]] = {}  # the streams' datasets
        self._signals: dict[int, Mapping[str, np.ndarray]] = {}  # for trials.mat at the end
        self._h5: h5py.File | None = None  # trials.h5, open from the first trial to the end
        self._dir_synced = False  # whether the folder was fsynced since a file was renamed in
        self._syncing: list[threading.Thread] = []  # fsyncs under way (_sync_later)
        self._sync_errors: list[tuple[Path, OSError]] = []
        self._closed = False
        self.completed: StoredRun | None = None
        try:
            if clean:
                _clean_leftovers(self.path)
            self.probe(reserve)
        except OSError as exc:
            raise OptionError(
                "out", "a writable folder with free space", f"{self.path} ({_why(exc)})"
            ) from None
        self._stop_beat = threading.Event()
        self._status_changed = threading.Event()
        self._beat = threading.Thread(target=self._heartbeat, name="runstore-status")
        self._beat.daemon = True
        self._beat.start()

    # -- take-over -------------------------------------------------------------------------
    @classmethod
    def resume(cls, path: str | os.PathLike[str]) -> RunStore:
        """Take over a run folder whose owner is dead (or that ended interrupted or failed).

        A trial that was being written when the run stopped is dropped (its
        partial group, its streamed file, or its group torn by a kill or a power
        loss: the last trial, never reported complete); the trials completed before
        are kept and the folder goes on as a running run of this process. A folder
        with any other damaged trial is refused and left as it is (see
        :meth:`StoredRun.require_intact`: ``workbench salvage`` copies its good trials
        into a new folder that can be resumed).

        Returns
        -------
        RunStore
            The store; its attribute ``completed`` (:class:`StoredRun`) holds
            what was completed (config, designs, every completed trial's signals
            and numbers), so that the caller can restore the learning state.
            New trials continue the numbering after the last completed one.

        Raises
        ------
        OptionError
            ``run``, if the folder is not a run folder, holds a symbolic link, its owner
            lives, the run is complete or a trial in it is damaged.
        """
        p = Path(path)
        if not p.is_dir() or not _is_run_folder(p):
            raise OptionError("run", "an existing run folder", str(path))
        _refuse_links(p, "run")
        if _recorded_state(p) == "complete":
            raise OptionError("run", "a run folder that did not complete", f"{path} (complete)")
        lock = FolderLock(p, "run")
        self = cls.__new__(cls)
        self.path = p
        try:
            stored = load_run(p)  # under the lock: no one else writes it now
            stored.require_intact("run")  # refused before anything in it is touched
            self._open(lock, clean=True)
            with interrupt.deferred():
                self._drop_unfinished(stored.torn)
            self.completed = stored
            self._trials = list(stored.trial_numbers)
            self._metrics = dict(stored.metrics)
            self._signals = dict(zip(stored.trial_numbers, stored.trials, strict=True))
            self._descriptions = dict(stored.descriptions)
            self._set_status(
                "running", f"resumed after {len(self._trials)} complete trials", now=True
            )
        except BaseException:
            self._give_up(lock, take_back=None)
            raise
        return self

    def _drop_unfinished(self, torn: int | None) -> None:
        """Remove what the run that died was writing: partial groups of trials.h5 and the
        torn last trial ``torn`` (its streamed file went with the leftovers)."""
        if not os.path.lexists(self.h5_path):
            return
        doomed = {f"trial_{torn:03d}", f"trial_{torn}"} if torn is not None else set()
        with self._io("trials.h5 (dropping the trial the run was writing)"):
            f = _open_h5(self.h5_path, locking=False)
            try:
                for key in list(f):
                    if key.startswith(_PARTIAL) or key in doomed:
                        del f[key]
            finally:
                f.close()
            fsio.fsync_file(self.h5_path)

    # -- files -----------------------------------------------------------------------------
    @property
    def h5_path(self) -> Path:
        """The HDF5 file of the trials."""
        return self.path / "trials.h5"

    @property
    def mat_path(self) -> Path:
        """The MATLAB export."""
        return self.path / "trials.mat"

    @property
    def trials_completed(self) -> list[int]:
        """The trials written so far, in order."""
        return list(self._trials)

    @contextlib.contextmanager
    def _io(self, what: str) -> Iterator[None]:
        """Turn a failing write (an OSError, or h5py's RuntimeError) into a one-line
        :class:`RunFailure` naming the folder, what and why (and the free space, for a
        full disk)."""
        try:
            yield
        except (OSError, RuntimeError) as exc:
            raise RunFailure(_write_failure(self.path, what, exc)) from None

    def probe(self, nbytes: int) -> None:
        """Check that ``nbytes`` can be written into the folder (before the work starts).

        The free space must hold ``nbytes`` (``statvfs``), and the reserve file
        (:data:`~workbench.core.defaults.RUN_RESERVE_BYTES`) is made: a first block written, which
        a read-only folder or a full disk refuses, then the rest allocated on the disk
        (``posix_fallocate``: real blocks at once, so a full disk is found now and the
        reserve cannot be taken by others) without writing it or waiting for the disk (no
        fsync: an allocation needs none to hold, and a crash ends the run anyway). Where
        there is no ``posix_fallocate`` the whole reserve is written and fsynced.

        Raises
        ------
        OptionError
            ``out``, if the file system has less free space or refuses the write.
        """
        try:
            st = os.statvfs(self.path)
            free = st.f_bavail * st.f_frsize
            if free < nbytes:
                raise OSError(
                    errno.ENOSPC,
                    f"{free / 1e6:.1f} MB free, the run needs about {nbytes / 1e6:.1f} MB",
                )
            _write_reserve(self.path / _RESERVE, defaults.RUN_RESERVE_BYTES)
        except OSError as exc:
            raise OptionError(
                "out", "a writable folder with free space", f"{self.path} ({_why(exc)})"
            ) from None

    def _free_reserve(self) -> None:
        with contextlib.suppress(OSError):
            (self.path / _RESERVE).unlink()

    def write_config(self, config: Mapping[str, object]) -> None:
        """Save the run's configuration (``config.json``): durable by the time the next
        trial is complete (the folder's fsync is the one of that trial, or of the end)."""
        self._write_setup("config.json", config)

    def write_designs(self, designs: Mapping[str, object]) -> None:
        """Save the designs (``designs.json``): name -> coefficients and figures; durable
        as ``config.json`` is."""
        self._write_setup("designs.json", designs)

    def _write_setup(self, name: str, doc: Mapping[str, object]) -> None:
        """A setup file, durable before the next trial counts (or the run ends).

        A new file is written, renamed into place (readers see it whole at once) and
        fsynced by a thread while the run builds its engine and runs its first trial:
        the trial's commit waits for that fsync before it fsyncs the folder, so the file
        is on disk before any trial is reported, and its fsync costs the run no time. A
        crash before that loses a setup file of a run without trials, which the next run
        takes as a new folder. A file that exists is replaced the careful way (fsync,
        then rename), so that a crash never leaves less than its previous version.
        """
        path = self.path / name
        with self._io(name), interrupt.deferred():
            data = _json_bytes(doc)
            if path.exists():
                fsio.replace_file(path, data, sync=True, sync_dir=False)
            else:
                os.replace(fsio.write_tmp(path, data, sync=False), path)
                self._sync_later(path)
            self._dir_synced = False

    def _sync_later(self, path: Path) -> None:
        """fsync ``path`` in a thread (os.fsync lets the others run); :meth:`_synced` waits."""

        def work() -> None:
            try:
                fsio.fsync_file(path)
            except OSError as exc:
                self._sync_errors.append((path, exc))

        thread = threading.Thread(target=work, name="runstore-fsync", daemon=True)
        thread.start()
        self._syncing.append(thread)

    def _synced(self) -> None:
        """Wait for the fsyncs begun by :meth:`_sync_later`.

        Raises
        ------
        RunFailure
            Naming the first file whose fsync failed.
        """
        for thread in self._syncing:
            thread.join()
        self._syncing.clear()
        if self._sync_errors:
            path, exc = self._sync_errors[0]
            self._sync_errors.clear()
            name = path.name.removesuffix(_TMP)
            raise RunFailure(_write_failure(self.path, name, exc))

    # -- whole trials ------------------------------------------------------------------------
    def write_trial(
        self,
        k: int,
        signals: Mapping[str, np.ndarray],
        metrics: Mapping[str, float],
        descriptions: Mapping[str, tuple[str, str]] | None = None,
    ) -> None:
        """Append trial ``k``: its signals and numbers; on disk (fsynced) when this returns.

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
        # other errors; the interrupt is raised once the trial is on disk
        # (workbench.core.interrupt).
        with interrupt.deferred(), self._io(f"trial {k} to trials.h5"):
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
        # copied: held until the end for trials.mat, whatever the caller does with its own
        # (peak memory as before, when the export read trials.h5 back; 10 us a trial)
        arrays = {name: np.array(value, dtype=float) for name, value in signals.items()}
        f = self._trials_file()
        # the disk blocks this trial takes, allocated before HDF5 writes (_make_room): a
        # full disk is this one-line failure, not HDF5's crash
        data = sum(a.nbytes for a in arrays.values())
        _make_room(f.id.get_vfd_handle(), data + _ROOM_PER_SIGNAL * len(arrays) + _ROOM_MARGIN)
        # written under a temporary name and renamed when complete: a write that stops
        # half-way (error, Ctrl-C) leaves no group that looks like a complete trial
        final, partial = f"trial_{k:03d}", f"{_PARTIAL}{k:03d}"
        if partial in f:
            del f[partial]
        if final in f:
            raise RunFailure(f"run folder {self.path}: trial {k} is already written")
        g = f.create_group(partial)
        for name, values in arrays.items():
            ds = g.create_dataset(name, data=values)
            unit, meaning = desc.get(name, ("", ""))
            _set_attrs(ds, (("unit", unit), ("description", meaning)))
        numbers: list[tuple[str, object]] = [("trial", k)]
        for name, number in metrics.items():
            numbers += [(name, number), (f"{name}_unit", desc.get(name, ("", ""))[0])]
        numbers.append(("crc32", np.int64(_trial_crc(arrays, metrics))))
        _set_attrs(g, numbers)
        f.move(partial, final)
        try:
            # the one fsync of the trial (the checksum makes a second one, between the data
            # and the rename, unneeded); the first trial's also makes the folder durable:
            # trials.h5's own name, and config.json and designs.json renamed before it
            f.flush()
            os.fsync(f.id.get_vfd_handle())
            self._synced()  # config.json and designs.json, fsynced meanwhile
            if not self._dir_synced:
                fsio.fsync_dir(self.path)
                self._dir_synced = True
        except BaseException:
            with contextlib.suppress(Exception):
                f.move(final, partial)  # not on disk for sure: not complete
            raise
        self._trials.append(k)
        self._metrics[k] = {n: float(v) for n, v in metrics.items()}
        self._signals[k] = arrays  # for trials.mat at the end
        self._set_status("running")  # for readers (written by the status thread)

    def _trials_file(self) -> h5py.File:
        """``trials.h5``, opened once (at the first trial) and kept open until the end."""
        if self._h5 is None:
            f = _open_h5(self.h5_path, locking=False)  # no link followed
            if "format" not in f.attrs:
                f.attrs["format"] = "workbench run, one group per trial"
                f.attrs["temperatures"] = "relative to the initial ambient temperature"
                self._dir_synced = False  # a new file: its name goes to disk with the folder
            self._h5 = f
        return self._h5

    def _close_trials_file(self) -> None:
        f, self._h5 = self._h5, None
        if f is not None:
            with contextlib.suppress(Exception):
                f.close()

    # -- the end ----------------------------------------------------------------------------
    def close(self, status: str = "complete", message: str = "") -> None:
        """Record how the run ended (``complete``, ``interrupted`` or ``failed``), write
        ``metrics.json`` and ``trials.mat``, and give the folder up. Idempotent."""
        if self._closed:
            return
        with interrupt.deferred():
            self._closed = True
            self._stop_beat.set()
            self._status_changed.set()
            self._free_reserve()  # room for the last files on a full disk
            for k in list(self._streams):
                f = self._streams.pop(k)
                samples = 0
                with contextlib.suppress(Exception):
                    samples = max((f[name].shape[0] for name in f), default=0)
                with contextlib.suppress(Exception):
                    f.close()  # the partial file stays for inspection; resume drops it
                message = (message + "; " if message else "") + (
                    f"trial {k} was cut after {samples} samples, kept in "
                    f"{self._stream_path(k).name} (not a complete trial: resume runs it again)"
                )
            self._stream_sets.clear()
            self._close_trials_file()  # every trial in it was flushed and fsynced already
            error: BaseException | None = None
            unrecorded: RunFailure | None = None
            try:
                exports = self._write_exports()
                # the exports and the status fsynced together, renamed (the status last),
                # the folder fsynced once: one wait for the disk, not four
                self._set_status(status, message, heartbeat=False, durable=True, then=exports)
            except (OSError, RunFailure) as exc:
                error = exc  # the exports are not (known to be) on disk
                if status == "complete":
                    status = "failed"
                message = (message + "; " if message else "") + f"exports not written: {exc}"
                try:  # the reason, on its own
                    self._set_status(status, message, heartbeat=False, durable=True)
                except RunFailure as again:  # a read-only or full disk: say how it ended too
                    unrecorded = RunFailure(f"{again} (the run ended {status}: {message})")
            self._lock.release(ended=status)
        self._beat.join(timeout=5.0)  # it has nothing left to write; do not leave it running
        if unrecorded is not None:
            raise unrecorded
        if error is not None and status != "failed":
            raise error if isinstance(error, RunFailure) else RunFailure(str(error))

    def discard(self) -> None:
        """Close and remove the folder: for a run that produced nothing (before its first trial)."""
        self.close("failed", "discarded")
        if self._trials:
            return
        for x in self.path.iterdir():
            with contextlib.suppress(OSError):
                x.unlink()
        with contextlib.suppress(OSError):
            self.path.rmdir()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, typ: object, exc: BaseException | None, tb: object) -> None:
        if isinstance(exc, KeyboardInterrupt):
            self.close("interrupted", f"after {len(self._trials)} complete trials")
        elif exc is not None:
            self.close("failed", f"{type(exc).__name__}: {exc}")
        else:
            self.close("complete")

    # -- internals ------------------------------------------------------------------------
    def _write_exports(self) -> list[tuple[Path, Path]]:
        """``metrics.json`` and ``trials.mat``, from the trials held, written to their
        temporary names and their fsyncs begun (threads); returns (temporary, final) names:
        :meth:`_set_status` renames them once they are on disk, before the final status."""
        self._synced()  # config.json and designs.json of a run that ends before its first trial
        done: list[tuple[Path, Path]] = []
        with self._io("metrics.json"):
            doc = {"trials": self._trials, "metrics": {str(t): m for t, m in self._metrics.items()}}
            path = self.path / "metrics.json"
            done.append((fsio.write_tmp(path, _json_bytes(doc), sync=False), path))
            self._sync_later(done[-1][0])
        if self._trials:
            with self._io("trials.mat"):
                trials = [self._signals[k] for k in self._trials]
                units = {n: u for n, (u, _) in self._descriptions.items()}  # "" if not given
                tmp = _save_mat_tmp(self.path, self._trials, trials, self._metrics, units)
                done.append((tmp, self.path / "trials.mat"))
                self._sync_later(tmp)
        return done

    def _heartbeat(self) -> None:
        """The status writer (a thread): ``status.json`` when it changed (a trial completed
        or began), at most every :data:`~workbench.core.defaults.RUN_STATUS_INTERVAL` s, and every
        :data:`~workbench.core.defaults.RUN_HEARTBEAT` s anyway with a new heartbeat.

        The run's own thread only updates the record in memory, so that a trial never
        waits for the file system on status.json: a file created and renamed over the old
        one takes milliseconds under I/O load from other programs, fsync or not (measured
        here: 2 to 4 ms at load 5, more than the save of a trial into trials.h5 costs).
        Rewriting it after every trial of a fast simulation, even from this thread, slowed
        the trials by as much (the file system's journal is shared), hence the interval:
        the changes of an interval are written together."""
        last = -float("inf")
        while True:
            changed = self._status_changed.wait(defaults.RUN_HEARTBEAT)
            if self._stop_beat.is_set():
                return
            early = last + defaults.RUN_STATUS_INTERVAL - time.monotonic()
            if changed and early > 0 and self._stop_beat.wait(early):
                return  # close() writes the final status
            self._status_changed.clear()
            with contextlib.suppress(Exception):  # a full disk: the reader sees an old status
                self._set_status(None, now=True)
            last = time.monotonic()

    def _set_status(
        self,
        status: str | None,
        message: str | None = None,
        *,
        heartbeat: bool = True,
        trial_in_progress: int | None = None,
        now: bool = False,
        durable: bool = False,
        then: list[tuple[Path, Path]] | None = None,
    ) -> None:
        """Update the status and have ``status.json`` rewritten: by the status thread
        (:meth:`_heartbeat`), or here and now (``now``), or here and durably with the folder
        fsynced (``durable``: the final status). While the run goes the file is advisory
        (trials.h5 is the record, the heartbeat matters only while the owner lives): it is
        replaced atomically (a reader never sees half a file) but not fsynced. ``status``
        None: only a new heartbeat; nothing once the run has ended. ``then`` (with
        ``durable``): (temporary, final) names of files whose fsync has begun
        (:meth:`_sync_later`), renamed into place before the status, once all are on disk
        (a RunFailure naming the file if one of those fsyncs failed)."""
        with self._status_lock:
            if status is None and self._closed and not durable:
                return  # a heartbeat that lost the race with close(): the final status stays
            if status is not None:
                self._status["status"] = status
                self._status["message"] = message or ""
                self._status["trial_in_progress"] = trial_in_progress
            if not (now or durable):
                self._status_changed.set()
                return
            doc = {
                **self._status,
                "trials_completed": list(self._trials),
                "owner": self._lock.record,
                "heartbeat": time.time() if heartbeat else None,
                "heartbeat_interval": defaults.RUN_HEARTBEAT,
            }
            try:
                data = json.dumps(to_jsonable(doc), default=str).encode() + b"\n"  # compact
                if durable:
                    tmp = fsio.write_tmp(self.path / _STATUS, data, sync=False)
                    self._sync_later(tmp)
                    try:
                        self._synced()  # RunFailure naming the file
                    except RunFailure:
                        with contextlib.suppress(OSError):
                            tmp.unlink()
                        raise
                    for src, dst in then or ():
                        os.replace(src, dst)
                    os.replace(tmp, self.path / _STATUS)
                    fsio.fsync_dir(self.path)
                    self._dir_synced = True
                else:
                    fsio.replace_file(self.path / _STATUS, data, sync=False)
            except OSError as exc:
                raise RunFailure(_write_failure(self.path, "status.json", exc)) from None
