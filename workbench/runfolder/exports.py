"""The run's trials for MATLAB: ``trials.mat`` (one K x P matrix per signal, one K-vector
per number, ``trial`` and ``units``), made in memory and written through
:mod:`workbench.core.fsio`."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..core import fsio
from .disk import _refuse_links
from .reader import load_run

__all__ = ["export_run"]


def _save_mat_tmp(
    folder: Path,
    numbers: list[int],
    trials: Sequence[Mapping[str, np.ndarray]],
    metrics: Mapping[int, Mapping[str, float]],
    units: Mapping[str, str],
) -> Path:
    """Write ``trials.mat`` to its temporary name (not fsynced); return that name.

    A K x P matrix per signal, a K-vector per number, ``trial`` and ``units``;
    uncompressed (see :mod:`workbench.runfolder`, *Cost per trial*).
    """
    import scipy.io

    data: dict[str, object] = {}
    for name in trials[0] if trials else ():
        data[name] = np.vstack([t[name] for t in trials])
    names = list(next(iter(metrics.values()), {})) if metrics else []
    for name in names:
        data[name] = np.array([metrics[k][name] for k in numbers])
    data["trial"] = np.array(numbers, dtype=float)
    data["units"] = {n: units.get(n, "") for n in data if n != "trial"}
    # savemat opens a name as it finds it (a link planted there is followed): the file is
    # made in memory and written through fsio (created exclusively, no link followed)
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, data, do_compression=False)  # type: ignore[arg-type]  # a file object: documented
    return fsio.write_tmp(folder / "trials.mat", buffer.getvalue(), sync=False)


def export_run(path: str | os.PathLike[str]) -> Path:
    """Write ``trials.mat`` of a run folder from its ``trials.h5`` (after a SIGKILL, say:
    a run that ends otherwise writes it itself): its intact trials."""
    p = Path(path)
    _refuse_links(p, "run")
    run = load_run(p)
    tmp = _save_mat_tmp(p, run.trial_numbers, run.trials, run.metrics, run.units)
    fsio.fsync_file(tmp)
    os.replace(tmp, p / "trials.mat")
    fsio.fsync_dir(p)
    return p / "trials.mat"
