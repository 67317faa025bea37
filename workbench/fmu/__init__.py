"""The rod as a Functional Mock-up Unit: export, and validation of any FMU against the model.

* :mod:`~workbench.fmu.export` builds FMUs of the MIDR model (model exchange
  through CasADi, co-simulation with an exact zero-order-hold layer) from
  :mod:`~workbench.fmu.settings` (what to export), :mod:`~workbench.fmu.recipe`
  (the TOML recipe), :mod:`~workbench.fmu.model` (the model in the FMU's
  variables), :mod:`~workbench.fmu.me` and :mod:`~workbench.fmu.cs` (the two
  routes), :mod:`~workbench.fmu.description` (their XML),
  :mod:`~workbench.fmu.compiler` and :mod:`~workbench.fmu.pack` (the archive);
* :mod:`~workbench.fmu.casadi_patch` is the one place where CasADi's generated
  files are corrected;
* :mod:`~workbench.fmu.validate` checks an FMU (the workbench's or a vendor's)
  with fmpy and against the internal model. It uses nothing of the export side;
  it sits on this layer because its reference is a plant of
  :func:`workbench.plants.make_plant`, above the FMU runner.

Running an FMU needs none of this package: :mod:`workbench.fmi` (archive, driver,
child process, the map of a vendor's FMU, and :class:`~workbench.fmi.plant.FmuPlant`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ..fmi.errors import ExportError, FmuError, FmuRuntimeError

if TYPE_CHECKING:  # pragma: no cover
    from .export import export_fmu
    from .recipe import load_export_config
    from .settings import ExportConfig, Interface

#: Imported on first use (CasADi and fmpy are not needed to parse the command line):
#: name -> its module.
_LAZY = {
    "ExportConfig": ".settings",
    "Interface": ".settings",
    "export_fmu": ".export",
    "load_export_config": ".recipe",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'workbench.fmu' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name], __name__), name)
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
