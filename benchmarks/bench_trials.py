"""Benchmark: ILC trials as users run them, through a run folder (issue 10).

``workbench simulate`` and ``workbench reproduce`` run the trials with every
trial saved as it completes (:func:`workbench.trials.run_to_folder`: HDF5,
MATLAB, JSON). The baseline, measured in the same run and interleaved, is the
best plain loop that keeps every trial too: the same trials computed in memory
(the lifted whole-trial path, the fastest loop the workbench has), each trial's
signals written to one HDF5 file with h5py as it completes and fsynced, as a
careful user would write it by hand. Plant ``pde`` (the default of the
commands), design (iii), the paper's disturbances, 1200 samples per trial.
Targets:

* through a run folder, 20 trials: at most 2x the plain loop (the run folder's
  locks, status, metrics and MATLAB file may cost as much as the plain save);
* the cost per trial may not grow with the run: per trial, 80 trials at most
  1.3x 20 trials (a file rewritten whole after every trial makes it grow
  linearly, the run quadratic).

Run ``python benchmarks/bench_trials.py [--quick]`` (quick: 10 and 40 trials).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import h5py
from benchlib import Row, interleaved, main_for, ratio_row

TARGET_FOLDER = 2.0
TARGET_GROWTH = 1.3


def rows(quick: bool = False) -> list[Row]:
    from workbench.design import DesignProblem, DesignSettings, solve
    from workbench.disturbances import DisturbanceSettings
    from workbench.innerloop import InnerLoop
    from workbench.plants import make_plant
    from workbench.reference import default_reference
    from workbench.trials import TrialSettings, run_to_folder, run_trials

    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    learning = solve(problem).learning_filter
    ref = default_reference()
    few, many = (10, 40) if quick else (20, 80)

    def plain(n: int) -> None:
        with tempfile.TemporaryDirectory() as tmp, h5py.File(Path(tmp) / "trials.h5", "w") as f:
            fd = os.open(tmp, os.O_RDONLY)

            def save(trial, _total):
                group = f.create_group(f"trial_{trial.k:03d}")
                for name, values in trial.signals.items():
                    group.create_dataset(name, data=values)
                f.flush()
                os.fsync(f.id.get_vfd_handle())
                os.fsync(fd)

            plant = make_plant("pde")
            settings = TrialSettings(trials=n)
            disturbances = DisturbanceSettings()
            run_trials(
                plant, loop, problem.qfilter, learning, ref, disturbances, settings, progress=save
            )
            os.close(fd)

    def folder(n: int) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            run_to_folder(
                Path(tmp) / "run",
                make_plant("pde"),
                loop,
                problem.qfilter,
                learning,
                ref,
                DisturbanceSettings(),
                TrialSettings(trials=n),
            )

    plain(2)  # warm-up: imports, the plant's discretisation
    folder(2)
    t = interleaved(
        {
            "plain": lambda: plain(few),
            "folder": lambda: folder(few),
            "folder_many": lambda: folder(many),
        },
        repeat=1 if quick else 3,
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
