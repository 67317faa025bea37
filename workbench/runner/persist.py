"""A run's persistence: trials into the run folder as they come, and resume.

:class:`Sink` writes a trial whole (a simulated plant) or streams it sample by
sample (a real-time plant, by the writer thread of :mod:`workbench.runner.writer`)
through the :class:`~workbench.runfolder.RunStore` API; :func:`reopen` and
:func:`take_over` continue an interrupted run folder with the result of an
uninterrupted run; :func:`limit_work` and :func:`run_bytes`
size a run before it starts.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..core import defaults
from ..core.errors import OptionError
from .records import SIGNALS, Trial
from .writer import SampleWriter

if TYPE_CHECKING:
    from ..runfolder import RunStore, StoredRun

__all__ = ["Sink", "limit_work", "run_bytes", "reopen", "take_over", "RESUME_KEYS"]


class Sink:
    """Where a trial goes: streamed sample by sample by a writer thread, or written whole.

    A real-time plant's samples are streamed into the run folder through the
    RunStore streaming API: ``begin_trial`` when the trial begins and
    ``end_trial`` once it is complete (in the runner's thread, between trials), and
    every sample in between by a :class:`~workbench.runner.writer.SampleWriter`
    (``append_samples`` from its thread, fed by a bounded queue), so that the
    control loop itself never waits on the disk; its progress lines go the same
    way (and without a store too). A full queue is an interlock, a failed write
    the store's one-line failure, both raised in the control thread by
    :meth:`sample`. A simulated plant's trial is written whole once complete
    (``write_trial``).

    Parameters
    ----------
    store : RunStore or None
        The run folder's store (None: nothing is saved).
    descriptions : dict
        Unit and meaning of every signal and number of a trial.
    stream : bool
        A real-time plant: samples (and progress lines) by the writer thread.
    plant : str
        Name of the plant (for the interlock's message).
    """

    def __init__(
        self,
        store: RunStore | None,
        descriptions: dict[str, tuple[str, str]],
        stream: bool,
        plant: str = "",
    ) -> None:
        self.store = store
        self.descriptions = descriptions
        self.stream = bool(stream and store is not None)
        self.writer = SampleWriter(store if self.stream else None, plant) if stream else None

    def begin(self, k: int) -> None:
        """Start trial ``k`` (streamed: its group is made in the run folder now)."""
        if self.stream:
            self.store.begin_trial(k, self.descriptions)  # type: ignore[union-attr]

    def sample(
        self,
        k: int,
        i: int,
        values: Mapping[str, float],
        line: Callable[[], None] | None = None,
    ) -> None:
        """Queue sample ``i`` of trial ``k`` (``values`` by signal name, SI units) and its
        progress ``line`` for the writer; never waits for the disk.

        Raises
        ------
        InterlockTripped
            The writer's queue is full (the disk cannot keep up).
        RunFailure
            A write of the writer failed.
        """
        if self.writer is not None:
            self.writer.put(k, i, values if self.stream else None, line)

    def end(self, trial: Trial) -> None:
        """Close the trial: its samples written (bounded wait) and the streamed trial
        completed, or the trial written whole."""
        if self.writer is not None:
            self.writer.drain()
        if self.store is None:
            return
        if self.stream:
            self.store.end_trial(trial.k, trial.flat()[1])
        else:
            signals, metrics = trial.flat()
            self.store.write_trial(trial.k, signals, metrics, self.descriptions)

    def close(self) -> bool:
        """Have the writer write what is queued and stop (bounded wait); raises nothing.
        Returns whether it stopped in time."""
        return self.writer.stop() if self.writer is not None else True


def limit_work(trials: int, samples: int, channels: int = 1) -> None:
    """Refuse a run too large for memory before it starts.

    Raises
    ------
    OptionError
        ``trials``, if ``trials * samples * channels`` exceeds
        :data:`~workbench.core.defaults.MAX_RUN_SAMPLES`.
    """
    if trials * samples * channels > defaults.MAX_RUN_SAMPLES:
        most = max(1, defaults.MAX_RUN_SAMPLES // max(samples * channels, 1))
        if channels == 1:
            said = f"samples (trials x samples <= {defaults.MAX_RUN_SAMPLES}"
        else:
            said = (
                f"samples of {channels} channels (trials x samples x channels <= "
                f"{defaults.MAX_RUN_SAMPLES}"
            )
        raise OptionError(
            "trials",
            f"at most {most} for a reference of {samples} {said}, the signals a run keeps "
            "in memory)",
            trials,
        )


def run_bytes(trials: int, samples: int, channels: int = 1) -> int:
    """About the bytes a run folder takes: every signal in trials.h5 and trials.mat."""
    return int(2 * 8 * len(SIGNALS) * trials * samples * channels + (1 << 20))


def reopen(
    path: str | os.PathLike[str], run_config: Mapping[str, object], r: np.ndarray
) -> tuple[RunStore, list[Trial]]:
    """Take an interrupted run folder over; return its store and its complete trials.

    ``r`` is this run's reference, (P,) or (P, m).

    Raises
    ------
    OptionError
        ``resume``: not a run folder (of as many channels), a complete run,
        trials not 1..j, or settings that differ from this run's.
    """
    m = 1 if r.ndim == 1 else r.shape[1]
    kind = run_config.get("kind")
    try:
        stored_kind = json.loads((Path(path) / "config.json").read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        stored_kind = None
    if kind == "mimo" and stored_kind != "mimo":
        raise OptionError("resume", "a run folder of MIMO trials", str(path))

    def same(first: Mapping[str, np.ndarray]) -> bool:
        if m == 1:
            return "reference" in first and np.array_equal(first["reference"], r)
        return all(
            f"reference_{j + 1}" in first and np.array_equal(first[f"reference_{j + 1}"], r[:, j])
            for j in range(m)
        )

    store, stored = take_over(path, run_config, same)
    trials = [
        Trial.unflat(k, sig, stored.metrics[k], m)
        for k, sig in zip(stored.trial_numbers, stored.trials, strict=True)
    ]
    return store, trials


def take_over(
    path: str | os.PathLike[str],
    run_config: Mapping[str, object],
    same_reference: Callable[[Mapping[str, np.ndarray]], bool],
) -> tuple[RunStore, StoredRun]:
    """Check that the run folder ``path`` can be resumed as this run; take it over.

    ``same_reference`` says whether the signals of the folder's first trial have
    this run's reference. Used by the SISO and the MIMO runs.

    Returns
    -------
    RunStore, StoredRun
        The store (now this process's) and what the folder had completed.

    Raises
    ------
    OptionError
        ``resume``: not a run folder, a damaged trial in it (a torn last one apart), a
        complete run, trials not 1..j, another reference, settings that differ from
        ``run_config``, a symbolic link in it, or a live owner.
    """
    from ..runfolder import RunStore, load_run

    folder = Path(path)
    if not (folder / "config.json").is_file():
        raise OptionError("resume", "a run folder (with config.json)", str(path))
    stored = load_run(folder)
    stored.require_intact("resume")  # a damaged trial: refused, nothing deleted
    if stored.status.get("status") == "complete":
        raise OptionError("resume", "a run folder of a run that did not complete", str(path))
    same_run(stored.config, run_config, str(path))
    if stored.trial_numbers != list(range(1, len(stored.trial_numbers) + 1)):
        raise OptionError("resume", "a run folder whose complete trials are 1, 2, ...", str(path))
    if stored.trial_numbers and not same_reference(stored.trials[0]):
        raise OptionError("resume", "a run folder with the same reference", str(path))
    try:  # take the folder over: its owner must be dead; a partial trial is dropped
        store = RunStore.resume(folder)
    except OptionError as exc:
        raise OptionError("resume", exc.allowed, exc.value) from None
    completed = store.completed
    return store, (completed if completed is not None else stored)


#: Entries of config.json that must match for a run to be resumed.
RESUME_KEYS = (
    "plant",
    "trials",
    "disturbances",
    "reference",
    "sample_time",
    "qfilter",
    "learning_filter",
    "inner_loop",
    "channels",
)


def same_run(old: Mapping[str, object], new: Mapping[str, object], path: str) -> None:
    from ..core.jsonio import to_jsonable

    def norm(x: object) -> object:
        return json.loads(json.dumps(to_jsonable(x), default=str))

    for key in RESUME_KEYS:
        a, b = norm(old.get(key)), norm(new.get(key))
        if key == "trials" and isinstance(a, dict) and isinstance(b, dict):
            # safety settings and the choice of path may change when a run is resumed
            for free in ("interlocks", "cooldown", "fast"):
                a.pop(free, None)
                b.pop(free, None)
        if not close_to(a, b):
            raise OptionError(
                "resume", f"a run folder with the same settings ({key} differs)", path
            )


def close_to(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(close_to(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(close_to(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return a == b or abs(a - b) <= 1e-9 * max(abs(a), abs(b))
    return a == b
