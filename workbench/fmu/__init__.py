"""The rod as a Functional Mock-up Unit: export, validation and the map of a vendor's FMU.

* :mod:`~workbench.fmu.export` builds FMUs of the MIDR model (model exchange
  through CasADi, co-simulation with an exact zero-order-hold layer);
* :mod:`~workbench.fmi.mapping` says which variable of an FMU is which
  workbench signal, in which unit;
* :mod:`~workbench.fmu.validate` checks an FMU with fmpy and against the
  internal model;
* :mod:`~workbench.fmu.casadi_patch` is the one place where CasADi's generated
  files are corrected.

The plant that drives an FMU in the trial loop is :class:`workbench.fmi.plant.FmuPlant`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ..fmi.errors import ExportError, FmuError, FmuRuntimeError

if TYPE_CHECKING:  # pragma: no cover
    from .export import ExportConfig, Interface, export_fmu, load_export_config

#: Imported on first use (CasADi and fmpy are not needed to parse the command line).
_LAZY = ("ExportConfig", "Interface", "export_fmu", "load_export_config")


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'workbench.fmu' has no attribute {name!r}")
    value = getattr(importlib.import_module(".export", __name__), name)
    globals()[name] = value
    return value


__all__ = [
    "ExportConfig",
    "Interface",
    "export_fmu",
    "load_export_config",
    "FmuError",
    "FmuRuntimeError",
    "ExportError",
]
