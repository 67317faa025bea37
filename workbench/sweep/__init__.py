"""Studies at scale: parameter sweeps and Monte Carlo robustness from one declarative spec.

A study is a TOML spec (:mod:`.spec`) that names what to vary (grids, ranges and
seeded random draws over the parameters of :mod:`.params`) and what to compute
for each point (:mod:`.outputs`: model facts, the design, the convergence margin
on the truth plant of :mod:`.truth`, trials). :func:`run_study` runs its tasks
(:func:`.task.run_task`) in this process, on a local process pool or on a Dask
cluster (:mod:`.run`), writes each result as it arrives (:mod:`.store`), and
builds one labelled xarray dataset, a CSV table, figures and a summary
(:mod:`.figures`).

Examples
--------
>>> from workbench.sweep import load_spec, run_study  # doctest: +SKIP
>>> outcome, written = run_study(load_spec("studies/robustness.toml"), "out", workers=2)
"""

from __future__ import annotations

from . import robusttask  # noqa: F401  (registers the tasks' robust design)
from .run import Outcome, finish, run_study
from .spec import Study, Task, load_spec, parse_spec, task_key
from .store import TaskStore, build_dataset
from .task import run_task

__all__ = [
    "Outcome",
    "Study",
    "Task",
    "TaskStore",
    "build_dataset",
    "finish",
    "load_spec",
    "parse_spec",
    "run_study",
    "run_task",
    "task_key",
]
