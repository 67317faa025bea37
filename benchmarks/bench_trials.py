"""Benchmark: ILC trials as users run them, through a run folder (issue 10).

``workbench simulate`` and ``workbench reproduce`` run the trials with every
trial saved as it completes: the command opens the run folder with its space
probe (:class:`workbench.runfolder.RunStore` with ``reserve``), then
:func:`workbench.runner.trials.run_to_folder` writes config, designs, every trial
(HDF5, fsynced), and at the end metrics and MATLAB file. This benchmark opens
and runs the folder the same way.

The baseline, measured in the same run and interleaved, is the best plain loop
that keeps every trial as durably: the same trials computed in memory (the
lifted whole-trial path, the fastest loop the workbench has), each trial's
signals written to one HDF5 file with h5py as it completes, flushed and fsynced,
and the folder fsynced once after the first trial (the file's name; later
trials change only the file, which its own fsync covers), as a careful user
would write it by hand. Plant ``pde`` (the default of the commands), design
(iii), the paper's disturbances, 1200 samples per trial. What is timed is the
run (from opening the folder to the last file written); making and removing the
temporary folder is not (users keep their run folders).

Targets:

* through a run folder: at most 2x the plain loop (the run folder's lock,
  status, probe, config, metrics and MATLAB file may cost as much as the plain
  save);
* the cost per trial may not grow with the run: per trial, the longer run at
  most 1.3x the shorter (a file rewritten whole after every trial makes it grow
  linearly, the run quadratic).

Run ``python benchmarks/bench_trials.py [--quick]`` (quick: 10 and 40 trials,
7 interleaved repeats; otherwise 20 and 40 trials, 9 repeats). Not more than
40: on ``pde`` design (iii) lets the heat flows grow slowly after trial 20 or
so (max |u| 15 W at trial 20, 45 W at 50) until an interlock stops the run at
the 60 W plausibility limit, near trial 50 to 57.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import h5py
from benchlib import Row, main_for, ratio_row

TARGET_FOLDER = 2.0
TARGET_GROWTH = 1.3


def _interleaved(fns: dict[str, Callable[[Path], object]], repeat: int) -> dict[str, float]:
    """Median wall time of each ``fn(folder)``, run in turn ``repeat`` times, s; each gets
    a new empty temporary folder, made and removed outside the timing."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            tmp = Path(tempfile.mkdtemp(prefix="bench_trials_"))
            try:
                t0 = time.perf_counter()
                fn(tmp)
                times[name].append(time.perf_counter() - t0)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    return {name: statistics.median(ts) for name, ts in times.items()}


def rows(quick: bool = False) -> list[Row]:
    from workbench.control.innerloop import InnerLoop
    from workbench.design import DesignProblem, DesignSettings, solve
    from workbench.plants import make_plant
    from workbench.runfolder import RunStore
    from workbench.runner.trials import TrialSettings, run_bytes, run_to_folder, run_trials
    from workbench.signals.disturbances import DisturbanceSettings
    from workbench.signals.reference import default_reference

    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    learning = solve(problem).learning_filter
    ref = default_reference()
    few, many = (10, 40) if quick else (20, 40)

    def plain(n: int, tmp: Path) -> None:
        fd = os.open(tmp, os.O_RDONLY)
        try:
            with h5py.File(tmp / "trials.h5", "w") as f:

                def save(trial, _total):
                    group = f.create_group(f"trial_{trial.k:03d}")
                    for name, values in trial.signals.items():
                        group.create_dataset(name, data=values)
                    f.flush()
                    os.fsync(f.id.get_vfd_handle())
                    if trial.k == 1:
                        os.fsync(fd)  # the new file's name

                run_trials(
                    make_plant("pde"),
                    loop,
                    problem.qfilter,
                    learning,
                    ref,
                    DisturbanceSettings(),
                    TrialSettings(trials=n),
                    progress=save,
                )
        finally:
            os.close(fd)

    def folder(n: int, tmp: Path) -> None:
        # as ``workbench simulate --out DIR`` opens it: owned and probed before the work
        store = RunStore(tmp / "run", reserve=run_bytes(n, ref.samples))
        run_to_folder(
            store,
            make_plant("pde"),
            loop,
            problem.qfilter,
            learning,
            ref,
            DisturbanceSettings(),
            TrialSettings(trials=n),
            config={"command": "simulate", "design": "proposed", "backend": "cvxpy"},
        )

    _interleaved({"plain": lambda d: plain(2, d), "folder": lambda d: folder(2, d)}, 1)  # warm-up
    t = _interleaved(
        {
            "plain": lambda d: plain(few, d),
            "folder": lambda d: folder(few, d),
            "folder_many": lambda d: folder(many, d),
        },
        repeat=7 if quick else 9,
    )
    per_few, per_many = t["folder"] / few, t["folder_many"] / many
    return [
        ratio_row(
            f"{few} trials through a run folder (plant pde)",
            t["folder"],
            t["plain"],
            TARGET_FOLDER,
            f"plain loop, {few} trials saved to HDF5",
        ),
        ratio_row(
            f"per trial: {many} trials against {few} through a run folder",
            per_many,
            per_few,
            TARGET_GROWTH,
            f"per trial of {few}",
        ),
    ]


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
