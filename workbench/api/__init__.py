"""The Python API of the workbench: every command of the command line as a call.

``import workbench as wb`` gives these calls at the top (``wb.design(...)``). Each
returns a :class:`Result`: a read-only mapping whose ``to_dict()`` is
exactly what the command's ``--json`` prints (the command line builds its JSON from
it), with ``plot()`` for the figures of the report, a table in a notebook
(``_repr_html_``) and ``to_xarray()`` where the data is labelled. A bad argument
raises :class:`~workbench.core.errors.OptionError` (a ``ValueError``) with the
command line's one-line message; a failure of the work raises
:class:`~workbench.core.errors.RunFailure`.

====================  =====================================
call                  command
====================  =====================================
:func:`model`         ``workbench model``
:func:`loop`          ``workbench loop``
:func:`design`        ``workbench design``, ``mimo design``
:func:`simulate`      ``workbench simulate``
:func:`run`           ``workbench run``
:func:`reproduce`     ``workbench reproduce``
:func:`sweep`         ``workbench sweep``
:func:`fmu_export`    ``workbench fmu export``
:func:`fmu_validate`  ``workbench fmu validate``
:func:`rig_check`     ``workbench rig check``
:func:`rig_drivers`   ``workbench rig drivers``
:func:`rig_emulate`   ``workbench rig emulate`` (a running server)
:func:`monitor`       ``workbench monitor`` (a running server)
:func:`salvage`       ``workbench salvage``
:func:`mimo_model`    ``workbench mimo model``
:func:`load_run`      reading a run folder
====================  =====================================

At the top of the package the tool calls are also the steps of their packages:
``wb.fmu.export(...)``, ``wb.fmu.validate(...)``, ``wb.rig.check(...)`` and
``wb.rig.drivers()`` (:mod:`workbench._calls`).
"""

from __future__ import annotations

from ..core.errors import OptionError, RunFailure
from .common import Picture
from .designs import DesignOutcome, design
from .models import LoopResult, ModelResult, loop, model
from .result import Result
from .runs import Run, load_run
from .studies import Reproduction, Study, reproduce, sweep
from .tools import (
    EmulatorSession,
    MonitorSession,
    ToolResult,
    fmu,
    fmu_export,
    fmu_validate,
    mimo_model,
    monitor,
    rig,
    rig_check,
    rig_drivers,
    rig_emulate,
    salvage,
)
from .trials import TrialsResult, run, simulate

__all__ = [
    "model",
    "loop",
    "design",
    "simulate",
    "run",
    "reproduce",
    "sweep",
    "fmu_export",
    "fmu_validate",
    "rig_check",
    "rig_drivers",
    "rig_emulate",
    "monitor",
    "salvage",
    "mimo_model",
    "load_run",
    "fmu",
    "rig",
    "Result",
    "ModelResult",
    "LoopResult",
    "DesignOutcome",
    "TrialsResult",
    "Reproduction",
    "Study",
    "EmulatorSession",
    "MonitorSession",
    "ToolResult",
    "Run",
    "Picture",
    "OptionError",
    "RunFailure",
]
