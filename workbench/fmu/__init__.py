"""The rod as a Functional Mock-up Unit: export, validation and the map of a vendor's FMU.

* :mod:`~workbench.fmu.export` builds FMUs of the MIDR model (model exchange
  through CasADi, co-simulation with an exact zero-order-hold layer);
* :mod:`~workbench.fmu.mapping` says which variable of an FMU is which
  workbench signal, in which unit;
* :mod:`~workbench.fmu.validate` checks an FMU with fmpy and against the
  internal model;
* :mod:`~workbench.fmu.casadi_patch` is the one place where CasADi's generated
  files are corrected;
* :mod:`~workbench.fmu.archive` opens an FMU file safely (member names, size
  limits, the FMI schema) and extracts it;
* :mod:`~workbench.fmu.driver` runs one FMU instance in process, following
  FMI's rules on what may be called after an error;
* :mod:`~workbench.fmu.child` is the child process that runs an FMU the
  workbench did not export, so that its crash or hang cannot take the run down.

The plant that drives an FMU in the trial loop is :class:`workbench.plants.fmu.FmuPlant`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import ExportError, FmuError, FmuRuntimeError

if TYPE_CHECKING:  # pragma: no cover
    from .export import ExportConfig, Interface, export_fmu, load_export_config

_EXPORT = ("ExportConfig", "Interface", "export_fmu", "load_export_config")


def __getattr__(name: str) -> Any:
    """The exporter's names, imported on first use: it loads CasADi, which the child
    process of an isolated FMU (:mod:`workbench.fmu.child`) does not need."""
    if name in _EXPORT:
        return getattr(importlib.import_module(".export", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ExportConfig",
    "Interface",
    "export_fmu",
    "load_export_config",
    "FmuError",
    "FmuRuntimeError",
    "ExportError",
]
