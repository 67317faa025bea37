"""Salvage: the good trials of a damaged run folder copied into a new one that resumes.

The damaged folder is only read. The new one gets the config, the designs and the intact
trials 1..j before the first damaged (or missing) one, written as :class:`RunStore` writes
trials, and the status ``interrupted`` (``workbench salvage``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import OptionError
from .disk import _refuse_links
from .folder import _is_run_folder
from .format import _LOCK, _read_json
from .lock import _describe_owner
from .reader import StoredRun, load_run
from .writer import RunStore

__all__ = ["salvage_run", "Salvage"]


@dataclass(frozen=True)
class Salvage:
    """What :func:`salvage_run` copied and what it left out.

    Attributes
    ----------
    source, path : Path
        The damaged run folder (left as it was) and the new one.
    kept : list of int
        The trials copied: the intact trials 1, 2, ..., j before the first one that is
        damaged or missing, bit for bit (their CRC-32 checks in the new folder).
    left_out : dict of int to str
        Every other trial of the source, with why (damaged, or after a damaged one).
    notes : tuple of str
        What else was not copied (a streamed trial cut short, an unreadable file).
    status : str
        The new folder's status: ``interrupted`` (it can be resumed), or ``complete`` for
        an intact complete run copied whole.
    """

    source: Path
    path: Path
    kept: list[int]
    left_out: dict[int, str]
    notes: tuple[str, ...]
    status: str

    @property
    def left_out_runs(self) -> list[tuple[str, str]]:
        """:attr:`left_out` as (``trial 3`` or ``trials 4-9``, why), runs of one reason
        together."""
        return grouped(self.left_out)

    @property
    def command(self) -> str:
        """The command that continues the new folder ("" if it cannot be resumed)."""
        config = _read_json(self.path / "config.json")
        command = config.get("command")
        if self.status == "complete" or command not in ("simulate", "run", "mimo simulate"):
            return ""
        return f"workbench {command} --resume {self.path}"


def _choose(stored: StoredRun) -> tuple[list[int], dict[int, str]]:
    """(kept, left out with why): the intact trials 1..j before the first gap, the rest."""
    numbers = sorted(set(stored.trial_numbers) | set(stored.damaged))
    kept: list[int] = []
    left: dict[int, str] = {}
    gap: str | None = None  # why the run of intact trials from 1 ended
    for k in numbers:
        if k in stored.damaged:
            torn = " (cut while the run wrote it)" if k == stored.torn else ""
            left[k] = f"{stored.damaged[k]}{torn}"
            gap = gap or f"after the damaged trial {k}"
        elif gap is None and k == len(kept) + 1:
            kept.append(k)
        else:
            gap = gap or f"after the missing trial {len(kept) + 1}"
            left[k] = f"intact, but {gap} (computed again when resumed)"
    return kept, left


def grouped(left: dict[int, str]) -> list[tuple[str, str]]:
    """``left_out`` as (``trial 3`` or ``trials 4-9``, why), runs of one reason together."""
    runs: list[list] = []
    for k, why in sorted(left.items()):
        if runs and runs[-1][2] == why and runs[-1][1] == k - 1:
            runs[-1][1] = k
        else:
            runs.append([k, k, why])
    return [(f"trial {a}" if a == b else f"trials {a}-{b}", why) for a, b, why in runs]


def _notes(stored: StoredRun) -> list[str]:
    notes = list(stored.problems)
    for cut in sorted(stored.path.glob("trial_*.partial.h5")):
        notes.append(f"{cut.name}: a streamed trial cut short, not copied (resumed, it runs again)")
    for name in ("config.json", "designs.json"):
        if os.path.lexists(stored.path / name) and not getattr(stored, name.split(".")[0]):
            notes.append(f"{name} cannot be read: not copied")
    if not stored.config:
        notes.append("without config.json the new folder cannot be resumed")
    return notes


def salvage_run(source: str | os.PathLike[str], out: str | os.PathLike[str]) -> Salvage:
    """Copy the good trials of the run folder ``source`` into the new run folder ``out``.

    ``source`` is only read, never changed. ``out`` gets its ``config.json`` and
    ``designs.json`` and the intact trials 1, 2, ..., j before the first damaged (or
    missing) one, written as :class:`RunStore` writes trials (each checks against its
    CRC-32), with ``metrics.json`` and ``trials.mat``, and the status ``interrupted``: a
    ``--resume`` of ``out`` continues from trial j + 1 as the run would have (the trials
    of a simulated plant are computed again exactly). What is left out, and why, is in
    the result and in ``out``'s status message.

    Parameters
    ----------
    source : path-like
        A run folder that no live run writes (a damaged one, typically).
    out : path-like
        A new or empty folder.

    Returns
    -------
    Salvage
        What was kept and what was left out.

    Raises
    ------
    OptionError
        ``run``: ``source`` is not a run folder, holds a symbolic link or is being
        written by a live run; ``out``: as :class:`RunStore` refuses a folder (not new or
        empty, links, no space), or the same folder as ``source``.
    """
    src = Path(source)
    if not src.is_dir() or not (_is_run_folder(src) or os.path.lexists(src / "trials.h5")):
        raise OptionError("run", "an existing run folder", str(source))
    _refuse_links(src, "run")
    target = Path(os.path.abspath(os.fspath(out)))
    here = Path(os.path.abspath(src))
    if target == here or here in target.parents:
        raise OptionError("out", f"a new folder outside the run folder {source}", str(out))
    stored = load_run(src)
    if stored.state == "running":
        owner = stored.status.get("owner") or _read_json(src / _LOCK)
        raise OptionError(
            "run", "a run folder that no run is writing to", f"{src} ({_describe_owner(owner)})"
        )
    kept, left = _choose(stored)
    notes = _notes(stored)
    index = {k: i for i, k in enumerate(stored.trial_numbers)}
    size = sum(a.nbytes for k in kept for a in stored.trials[index[k]].values())
    store = RunStore(out, reserve=2 * size + (1 << 20))  # trials.h5 and trials.mat
    try:
        if stored.config:
            store.write_config(stored.config)
        if stored.designs:
            store.write_designs(stored.designs)
        for k in kept:
            i = index[k]
            store.write_trial(k, stored.trials[i], stored.metrics[k], stored.descriptions)
    except BaseException as exc:
        store.close("failed", f"salvage of {src} failed: {type(exc).__name__}: {exc}")
        raise
    whole = not left and not notes and stored.state == "complete"
    status = "complete" if whole else "interrupted"
    message = f"salvaged from {src}: " + (f"trials 1-{kept[-1]} kept" if kept else "no trial kept")
    if left:
        message += "; left out: " + "; ".join(f"{k}: {why}" for k, why in grouped(left))
    if notes:
        message += "; " + "; ".join(notes)
    store.close(status, message)
    return Salvage(src, store.path, kept, left, tuple(notes), status)
