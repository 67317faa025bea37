"""The robust design as the design of a sweep task (``method = "robust"`` in a spec).

A task's robust design is :func:`workbench.sweep.robust.robust_design` of its inner
loop over the default uncertainty (:data:`~workbench.sweep.robust.DEFAULT_UNCERTAINTY`:
alpha, lambda, c_p and rho within +-20 %) around the task's design rod, with design
(iii)'s settings of the task and ``gamma_max`` :data:`~workbench.core.defaults.ROBUST_GAMMA_MAX`,
without its certificate (a sweep's truth rods are its own: ``compute = ["held_out"]``).
For the default rod it is the design of ``workbench design --method robust`` with the
same settings. Registered in the task table (:data:`workbench.sweep.task.DESIGNS`) when
the package is imported, so in every process that runs tasks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..core import defaults
from ..design import DesignSettings
from ..model.rod import PARAMETERS, Rod
from .robust import robust_design
from .task import DESIGNS
from .uncertainty import DEFAULT_UNCERTAINTY, Uncertainty, parse_uncertainty

__all__ = ["robust_task_design", "box_around"]

_DEFAULT: list[Uncertainty] = []  # parsed once per process


def box_around(rod: Rod) -> Uncertainty:
    """The default uncertainty's box, as shares of its nominal rod, around ``rod``.

    For the default rod itself (every parameter and the segments equal) the default
    uncertainty as parsed; for another rod the same shares of its values, without
    held-out draws (those of the default spec are rods around the default rod).
    """
    if not _DEFAULT:
        _DEFAULT.append(parse_uncertainty(DEFAULT_UNCERTAINTY, "default uncertainty"))
    base = _DEFAULT[0]
    if all(getattr(rod, n) == getattr(base.rod, n) for n in (*PARAMETERS, "segments")):
        return base
    nominal = np.array([float(getattr(base.rod, n)) for n in base.names])
    here = np.array([float(getattr(rod, n)) for n in base.names])
    study = dataclasses.replace(base.study, rod=rod, tasks=[], drawn={})
    return Uncertainty(
        "default uncertainty around the task's rod", study, base.names,
        base.low / nominal * here, base.high / nominal * here,
    )  # fmt: skip


def robust_task_design(
    p: Mapping[str, Any], settings: DesignSettings, solver: str | None, loop: Any, rod: Rod
) -> tuple[Any, Any]:
    """The robust design of one task: ``(nominal DesignProblem, scenario DesignResult)``."""
    settings = dataclasses.replace(settings, gamma_max=defaults.ROBUST_GAMMA_MAX)
    made = robust_design(
        box_around(rod), settings, backend=str(p["backend"]), solver=solver, loop=loop,
        certify=False,
    )  # fmt: skip
    return made.problem, made.result


DESIGNS["robust"] = robust_task_design
