"""The index: the run folders and study folders under the root, one line each.

A run folder is a folder with ``status.json`` or ``lock.json`` (what
:class:`workbench.runfolder.RunStore` writes first); a study folder is what
:func:`~workbench.monitor.studies.is_study_folder` says. The root is searched
to :data:`~workbench.core.defaults.MONITOR_DEPTH` levels, following no link that
leads out of it and not into a run or study folder's own subfolders. Each
line: the state (:func:`workbench.runfolder.run_state`, shown as it comes: a
state this version does not know is shown too), plant, law, channels, trials
done of all, the last trial's RMS and the link. A run's line reads
``status.json``, ``config.json`` and the attributes of the last trial's group
of ``trials.h5`` (no signal data), again only when one of those files changed.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..core import defaults
from .channels import layout
from .paths import is_inside, linked_entry, read_json, refused_because, relative
from .reader import config_value
from .studies import StudyReader, is_study_folder

__all__ = ["is_run_folder", "find_folders", "Index", "run_summary"]


def is_run_folder(path: Path) -> bool:
    """Whether ``path`` is a run folder (a study's owner lock does not make one)."""
    if (path / "status.json").is_file():
        return True
    return (path / "lock.json").is_file() and not is_study_folder(path)


def find_folders(root: Path, depth: int = defaults.MONITOR_DEPTH, limit: int = 2000) -> list[Path]:
    """Run and study folders under ``root`` (real paths, sorted), at most ``limit``."""
    base = Path(os.path.realpath(root))
    found: list[Path] = []
    level = [base]
    for _ in range(depth + 1):
        nxt: list[Path] = []
        for folder in level:
            if folder != base and (is_run_folder(folder) or is_study_folder(folder)):
                found.append(folder)
                continue
            try:
                entries = sorted(os.scandir(folder), key=lambda e: e.name)
            except OSError:
                continue
            for e in entries:
                if e.name.startswith(".") or not e.is_dir():
                    continue
                p = Path(e.path)
                if e.is_symlink() and not is_inside(base, p):
                    continue
                nxt.append(Path(os.path.realpath(p)))
        level = nxt
        if len(found) >= limit:
            break
    return sorted(set(found))[:limit]


def _json(path: Path) -> dict[str, Any]:
    return read_json(path) or {}


def _last_trial(path: Path, status: dict[str, Any]) -> tuple[dict[str, Any], int]:
    """(numbers with units, channels) of the last complete trial (attributes only)."""
    h5 = path / "trials.h5"
    if not h5.is_file():
        return {}, 0
    import h5py

    done = status.get("trials_completed")
    try:
        with h5py.File(h5, "r", locking=False) as f:
            keys = [k for k in f if k.startswith("trial_")]
            if isinstance(done, list) and done:
                wanted = f"trial_{int(done[-1]):03d}"
                keys = [wanted] if wanted in f else keys
            if not keys:
                return {}, 0
            g = f[max(keys, key=lambda k: (len(k), k))]
            attrs = {n: g.attrs[n] for n in g.attrs}
            shapes = {n: g[n].shape for n in g}
            units = {n: str(g[n].attrs.get("unit", "")) for n in g}
    except (OSError, KeyError, ValueError, RuntimeError, TypeError):
        return {}, 0
    numbers = {
        n: (float(v), str(attrs.get(f"{n}_unit", "")))
        for n, v in attrs.items()
        if not n.endswith("_unit") and n not in ("trial", "crc32")
    }
    return numbers, layout(shapes, units).channels


def _signature(path: Path, names: tuple[str, ...]) -> tuple:
    out: list[tuple[int, int, int] | None] = []
    for n in names:
        try:
            st = os.stat(path / n)
            out.append((st.st_ino, st.st_size, st.st_mtime_ns))
        except OSError:
            out.append(None)
    return tuple(out)


def _last_rms(numbers: dict[str, tuple[float, str]]) -> dict[str, Any] | None:
    for name in ("rms", "rms_total", "rms_max"):
        if name in numbers:
            value, unit = numbers[name]
            return {"name": name, "value": value, "unit": unit}
    per = {n: v for n, v in numbers.items() if n.startswith("rms_") and n[4:].isdigit()}
    if per:
        name = max(per, key=lambda n: per[n][0])
        return {"name": name, "value": per[name][0], "unit": per[name][1]}
    return None


def run_summary(path: Path) -> dict[str, Any]:
    """The index line of one run folder (plain JSON values)."""
    from ..runfolder import run_state

    linked = linked_entry(path)
    if linked:
        return {"kind": "run", "state": "refused", "message": refused_because(path, linked)}
    status = _json(path / "status.json")
    config = _json(path / "config.json")
    numbers, channels = _last_trial(path, status)
    if not channels:
        outputs = config_value(config, "channels", "outputs")
        channels = len(outputs) if isinstance(outputs, list) else (1 if config else 0)
    law = config_value(config, "law", "name")
    if law is None and config:
        law = "paper (MIMO)" if config.get("kind") == "mimo" else "paper"
    done = status.get("trials_completed")
    owner = status["owner"] if isinstance(status.get("owner"), dict) else {}
    return {
        "kind": "run",
        "state": run_state(path),
        "message": str(status.get("message", "") or ""),
        "plant": config.get("plant"),
        "law": law,
        "design": config.get("design"),
        "channels": channels,
        "trials_done": len(done) if isinstance(done, list) else 0,
        "trials_total": config_value(config, "trials", "trials"),
        "trial_in_progress": status.get("trial_in_progress"),
        "last_rms": _last_rms(numbers),
        "started": owner.get("started"),
        "command": owner.get("command"),
    }


class Index:
    """The index of a root, cached per folder and refreshed by :meth:`scan`.

    Parameters
    ----------
    root : Path
        The root (its real path).
    only : list of Path, optional
        Show these folders (the command line's RUN_DIR ...) instead of searching.
    """

    def __init__(self, root: Path, only: list[Path] | None = None) -> None:
        self.root = Path(os.path.realpath(root))
        self.only = [Path(os.path.realpath(p)) for p in only or []]
        self._cache: dict[Path, tuple[tuple, dict[str, Any]]] = {}
        self._studies: dict[Path, StudyReader] = {}

    def study(self, path: Path) -> StudyReader:
        """The (cached) reader of a study folder."""
        reader = self._studies.get(path)
        if reader is None:
            reader = self._studies[path] = StudyReader(path)
        return reader

    def scan(self) -> list[dict[str, Any]]:
        """Every folder's line, sorted by path."""
        folders = self.only or find_folders(self.root)
        lines = []
        for folder in folders:
            rel = relative(self.root, folder)
            if is_run_folder(folder):
                sig = _signature(folder, ("status.json", "config.json", "trials.h5"))
                cached = self._cache.get(folder)
                if cached is None or cached[0] != sig or cached[1]["state"] == "running":
                    cached = (sig, run_summary(folder))
                    self._cache[folder] = cached
                line = {**cached[1], "path": rel, "url": f"/run/{rel}"}
            elif is_study_folder(folder):
                line = {**self.study(folder).summary(), "path": rel, "url": f"/study/{rel}"}
            else:
                continue
            lines.append(line)
        return lines
