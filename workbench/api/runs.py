"""``wb.load_run``: a run folder read back, as a table, figures and an xarray Dataset."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from .common import RMS_FIGURE, Picture, picture, plot_doc
from .result import Result

__all__ = ["load_run", "Run", "rms_figure"]


def rms_figure(
    rms: Any, rms_measured: Any, design: str | None, path: str | Path | None, **labels: Any
) -> Picture:
    """Fig. 8 of the report for one run: RMS of the error per trial (K), true and measured."""
    from ..report.html import figure_rms

    tag = "ii" if design == "hinf-bounded" else "iii"
    values = np.asarray(rms, float)
    measured = np.asarray(rms_measured, float)
    if values.ndim > 1:  # several channels: the largest per trial
        values, measured = values.max(axis=1), measured.max(axis=1)

    def draw(target: Path) -> Path:
        return figure_rms(
            {tag: values},
            {tag: measured},
            target,
            float(labels.get("threshold", defaults.RMS_THRESHOLD)),
            str(labels.get("plant", "?")),
            int(labels.get("from_trial", defaults.DISTURBANCE_FROM_TRIAL)),
            float(labels.get("noise_std", defaults.NOISE_STD)),
            bool(labels.get("simulated", True)),
        )

    return picture(draw, path, "fig8_rms.png")


class Run(Result):
    """A run folder as read back (:func:`workbench.runfolder.load_run`).

    The document holds the folder, its state, the completed trials and per trial
    the numbers of the run (RMS error K, largest heat flow W, ...).

    Attributes
    ----------
    stored : StoredRun
        What was read: the signals of every trial (ndarray), the JSON files, the units.
    """

    command = "load_run"
    stored: Any

    def to_xarray(self) -> Any:
        """The trials as an :class:`xarray.Dataset`.

        Every signal is a variable over (``trial``, ``time``), time in s from the start
        of a trial, with its unit and meaning as attributes; every number of a trial is a
        variable over ``trial``.

        Returns
        -------
        xarray.Dataset
            The run; ``attrs`` hold the folder, the plant and the state.
        """
        import xarray as xr

        run = self.stored
        ts = float(run.config.get("sample_time", defaults.SAMPLE_TIME))
        trials = np.asarray(run.trial_numbers, int)
        data: dict[str, Any] = {}
        time = None
        for name in run.signal_names:
            if name == "time":  # the time of a trial's samples: the coordinate
                time = np.asarray(run.trials[0][name], float)
                continue
            values = np.stack([np.asarray(t[name]) for t in run.trials])
            dims = ("trial", "time") + tuple(f"{name}_dim{i}" for i in range(values.ndim - 2))
            unit, meaning = run.descriptions.get(name, (run.units.get(name, ""), ""))
            data[name] = xr.Variable(dims, values, {"units": unit, "long_name": meaning})
        for name in run.metric_names:
            values = np.array([np.asarray(run.metrics[k][name], float) for k in trials])
            dims = ("trial",) + tuple(f"{name}_dim{i}" for i in range(values.ndim - 1))
            unit, meaning = run.descriptions.get(name, (run.units.get(name, ""), ""))
            data[name] = xr.Variable(dims, values, {"units": unit, "long_name": meaning})
        if time is None:
            samples = max(
                (v.shape[1] for v in data.values() if v.dims[:2] == ("trial", "time")), default=0
            )
            time = np.arange(samples) * ts
        coords = {"trial": trials, "time": ("time", time, {"units": "s"})}
        attrs = {"run_dir": str(run.path), "state": run.state,
                 "plant": str(run.config.get("plant", ""))}  # fmt: skip
        return xr.Dataset(data, coords=coords, attrs=attrs)

    @plot_doc(RMS_FIGURE)
    def plot(self, path: str | Path | None = None) -> Picture:
        run = self.stored
        cfg, dist = run.config, run.config.get("disturbances", {})
        rows = [run.metrics[k] for k in run.trial_numbers]
        return rms_figure(
            [r["rms"] for r in rows],
            [r["rms_measured"] for r in rows],
            cfg.get("design"),
            path,
            threshold=cfg.get("trials", {}).get("threshold", defaults.RMS_THRESHOLD),
            plant=cfg.get("plant", "?"),
            from_trial=dist.get("from_trial", defaults.DISTURBANCE_FROM_TRIAL),
            noise_std=dist.get("noise_std", defaults.NOISE_STD),
            simulated=bool(cfg.get("plant_details", {}).get("simulated", True)),
        )


def load_run(folder: str | os.PathLike[str]) -> Run:
    """Read a run folder of ``workbench simulate``, ``run`` or ``mimo simulate``.

    Parameters
    ----------
    folder : str or path-like
        The run folder (``config.json``, ``trials.h5``, ...), complete or not, live or
        dead; damaged trials are named, never left out silently.

    Returns
    -------
    Run
        Its ``to_dict()``: the folder, state, trials and the numbers of each trial;
        ``to_xarray()`` the signals; ``stored`` the :class:`~workbench.runfolder.StoredRun`.

    Raises
    ------
    OptionError
        ``run``, if the folder does not exist.
    """
    from ..runfolder import load_run as read

    stored = read(folder)
    doc = {
        "run_dir": str(stored.path),
        "state": stored.state,
        "command": stored.config.get("command"),
        "plant": stored.config.get("plant"),
        "trials": list(stored.trial_numbers),
        "damaged": {str(k): why for k, why in stored.damaged.items()},
        "metrics": {str(k): stored.metrics[k] for k in stored.trial_numbers},
        "units": {n: stored.units.get(n, "") for n in stored.metric_names},
    }
    return Run(doc, stored=stored)
