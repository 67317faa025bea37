"""Watching runs and studies live in a browser: the workbench's scope.

``workbench monitor [RUN_DIR ...] [--root DIR]`` serves a read-only local web
app (aiohttp, server-sent events, plotly.js from the ``plotly`` package: no
network needed) of the run folders and study folders under a root:

* the index: every folder's state (:func:`workbench.runfolder.run_state`),
  plant, law, channels, trials done, last RMS;
* a run's page, live while the run writes: every channel's measured output
  against its reference, the heat flows, the previous trial, RMS per trial
  (figure and table with units), late samples, interlock margins, cool-down
  and time left; a finished run's the same, still;
* a study's page: tasks done of all and the spec's figures as they fill.

The monitor runs in its own process, reads the run folder's files as they
land (:mod:`.reader`: HDF5 in SWMR mode, no file lock, nothing written) and
pushes new samples to every page within a second (:mod:`.live`). It answers
only GET and HEAD, only for folders inside its root (:mod:`.paths`), and binds
to 127.0.0.1 unless told otherwise.

Modules: :mod:`.paths` (which paths a request may name), :mod:`.channels`
(what to plot, from the signals' names and units), :mod:`.reader` (a run
folder as it grows), :mod:`.panels` (margins, late samples, cool-down, time
left), :mod:`.figures` (the Plotly figures), :mod:`.studies` (study folders),
:mod:`.index` (finding folders), :mod:`.live` (pushes), :mod:`.app` (routes),
:mod:`.server` (serving), :mod:`.launch` (``workbench run --monitor``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["MonitorSettings", "serve", "RunReader", "resolve", "PathRefused", "start_for_run"]

if TYPE_CHECKING:
    from .app import MonitorSettings
    from .launch import start_for_run
    from .paths import PathRefused, resolve
    from .reader import RunReader
    from .server import serve

_WHERE = {
    "MonitorSettings": "app",
    "serve": "server",
    "RunReader": "reader",
    "resolve": "paths",
    "PathRefused": "paths",
    "start_for_run": "launch",
}


def __getattr__(name: str) -> Any:
    """The public names, imported when first used (aiohttp only when serving)."""
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
