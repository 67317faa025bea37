"""Run folders: everything a run produced, saved as it goes, owned by one run.

A run folder holds

``config.json``
    What was run: plant, settings, disturbances, reference, seed, versions.
``designs.json``
    The ILC designs used (learning-filter coefficients and their figures).
``trials.h5``
    HDF5, one group ``trial_001``, ``trial_002``, ... per completed trial with
    one dataset per signal (attributes ``unit`` and ``description``), the
    trial's numbers as attributes (``<name>`` and ``<name>_unit``), its number
    (``trial``) and its checksum (``crc32``, see :func:`~workbench.runfolder.format._trial_crc`).
``trial_<k>.partial.h5``
    While trial k is streamed sample by sample (:meth:`RunStore.begin_trial`):
    its samples so far (HDF5 in SWMR mode, flushed after every sample, so that
    it stays readable whatever kills the run). It becomes group ``trial_<k>`` of
    ``trials.h5`` when the trial is complete and is then removed.
``trials.mat``
    The same signals for MATLAB (:func:`scipy.io.savemat`): one K x P matrix
    per signal (row k is trial k), one K-vector per number, and ``units``.
``metrics.json``
    Per-trial numbers.
``status.json``
    ``running``, ``complete``, ``interrupted`` or ``failed``, the trials done,
    the reason, the owner and a heartbeat (see below).
``lock.json``
    The owner: PID, host, start time. Held (``flock``) while the run lives.

Guarantees
----------
*One owner.* A run folder is written by one run at a time: opening it takes
an exclusive lock on ``lock.json`` that the operating system releases when the
process dies, however it dies. A second run into the same folder is refused
with an :class:`~workbench.core.errors.OptionError` (``out``) naming the owner; a
lock left by a dead process is recognised and taken over.

*A dead run can be told from a live one.* While the folder is open a thread
rewrites ``status.json`` every :data:`~workbench.core.defaults.RUN_HEARTBEAT`
seconds (``heartbeat``, Unix time), and when a trial ends or begins (at most
every :data:`~workbench.core.defaults.RUN_STATUS_INTERVAL` s: the trials done).
:func:`run_state` (and :attr:`StoredRun.state`) say ``dead`` for a folder whose status is
``running`` but whose owner process is gone (same host: the PID and its start
time; another host: a heartbeat older than :data:`~workbench.core.defaults.RUN_STALE_AFTER`).

*Durable, at one fsync per trial.* ``trials.h5`` is the record of the run: a
trial is complete when its group ``trial_<k>`` is in the file and its CRC-32
(attribute ``crc32``, over its signals and numbers) checks; :func:`load_run` and
:meth:`RunStore.resume` read exactly those trials. A trial is written under a
temporary group name, renamed, flushed and fsynced (and, for the first trial, the
folder fsynced) before :meth:`RunStore.write_trial` returns, so a trial the run
has reported is on disk, whatever happens next. The checksum is what makes one
fsync enough: a power loss in the middle of a trial's write can leave its name on
disk without its data, and such a group does not check (:meth:`RunStore.resume`
drops it if it is the last trial and was never reported, refuses the folder otherwise:
see *Damage*). ``metrics.json``,
``trials.mat`` and the final ``status.json`` are written to temporary names,
fsynced together and renamed into place (the status last), and the folder fsynced
once. A new ``config.json`` or ``designs.json`` is renamed into place and fsynced
by a thread while the run builds its engine; the first trial's commit waits for
that fsync before it fsyncs the folder (an existing one is fsynced before it is
replaced). ``status.json``
while the run goes (the trials so far, the heartbeat) is advisory, for readers:
replaced atomically (a temporary file renamed) but not fsynced, since nothing
is lost if a crash of the machine leaves an older one. ``lock.json`` is not
fsynced either: it only needs to outlive the process, not the machine (after a
reboot every owner is dead). Leftover temporary files of a dead run are removed
when the folder is opened again.

*Cost per trial independent of the trials before it.* A trial appends one group
to ``trials.h5``, which stays open while the run lives (opening and closing it
around each trial doubled the save of a trial, 3.8 ms against 1.9 ms measured
here); ``metrics.json`` and ``trials.mat`` are written when the
run ends, on every way out (complete, error, Ctrl-C, SIGTERM:
:meth:`RunStore.close`), from the trials the store holds (no read-back).
``trials.mat`` is not compressed: zlib saves about a third of its size at some
fourteen times the time (for ten trials of 1200 samples 0.85 MB against 1.25 MB,
58 ms against 4 ms), more than the whole save of the trials; ``trials.h5`` holds
the same data. After a SIGKILL, ``trials.h5`` holds every completed trial and
:meth:`RunStore.resume` (or :func:`export_run`) writes the others again.

*Readers do not stop the run.* ``trials.h5`` is opened without HDF5's file lock (by the
run and by :func:`load_run`): a user who has it open in another program while the run
goes on would otherwise make the run's next write fail. (Within the process that runs,
open it with ``locking=False`` too, as :func:`load_run` does: HDF5 refuses a second
open of a file with another locking flag.)

*Damage is reported, never deleted.* A trial group that does not check is never
skipped silently: :func:`load_run` names it with why (:attr:`StoredRun.damaged`) and
says ``damaged`` (as does :func:`run_state`), unless it is the torn last trial of a run
that died writing it (one ``status.json`` never listed: every trial it lists was
fsynced before, so its damage came later), :attr:`StoredRun.torn`, the only damage
:meth:`RunStore.resume` drops. Any other damage makes :meth:`RunStore.resume` refuse the
folder, untouched, with the way out: :func:`salvage_run` (``workbench salvage``) copies
the config, the designs and the intact trials 1..j before the first damaged one into a
new folder that resumes.

*No link followed.* Every file of a run folder is created or replaced through
:mod:`workbench.core.fsio` (exclusively, under a temporary name in the folder, renamed over);
``trials.h5`` and a streamed trial's file are created by HDF5's exclusive mode (which no
link passes) and an existing ``trials.h5`` is opened only if it is a regular file, the one
HDF5 opened; ``trials.mat`` is made in memory and written through :mod:`workbench.core.fsio`.
A folder that is a link or holds one is refused (``out``, ``run``) by a new run,
:meth:`RunStore.resume` and :func:`salvage_run`.

*Space first.* Opening a folder checks the free space against the run's size and
makes a small reserve file (a probe: its first block written, the rest allocated
on the disk, so that a full disk or a read-only folder is found before any work;
:meth:`RunStore.probe`) that is given back when the run ends, so that the final
status can still be written on a disk that filled up. The disk room a trial (or a
streamed trial's next samples) takes is allocated before HDF5 writes it
(``fallocate``): HDF5 does not survive a failed write (its next flush crashes the
process), so a disk that fills up mid-run is a :class:`~workbench.core.errors.RunFailure`
naming the folder and the free space, the trials before intact. A new run refused by
these checks removes what it made (its folders, its lock file), nothing else.

Modules
-------
:mod:`~workbench.runfolder.writer`
    :class:`RunStore`, the writer (its streamed trials in :mod:`~workbench.runfolder.stream`).
:mod:`~workbench.runfolder.reader`
    :func:`load_run`, :func:`run_state`, :class:`StoredRun`: reading back, damage reported.
:mod:`~workbench.runfolder.salvage`
    :func:`salvage_run`: the good trials of a damaged folder into a new one.
:mod:`~workbench.runfolder.exports`
    :func:`export_run`: ``trials.mat``.
:mod:`~workbench.runfolder.lock`
    :class:`FolderLock`: the owner, its record, whether it lives.
:mod:`~workbench.runfolder.folder`
    :func:`check_out_folder`, :func:`prepare_run_dir`, :func:`new_run_dir`.
:mod:`~workbench.runfolder.format`, :mod:`~workbench.runfolder.disk`
    The record's names, attributes and checksums; HDF5 files without links, room before
    HDF5 writes, failed writes in one line.
"""

from __future__ import annotations

from .exports import export_run
from .folder import check_out_folder, new_run_dir, prepare_run_dir
from .lock import FolderLock
from .reader import StoredRun, load_run, run_state
from .salvage import Salvage, salvage_run
from .writer import RunStore

__all__ = [
    "RunStore",
    "StoredRun",
    "load_run",
    "new_run_dir",
    "prepare_run_dir",
    "run_state",
    "export_run",
    "FolderLock",
    "check_out_folder",
    "salvage_run",
    "Salvage",
]
