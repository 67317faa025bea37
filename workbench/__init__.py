"""workbench: model, design ILC for and validate a spatially distributed heating rod.

``import workbench as wb`` gives the Python API (:mod:`workbench.api`): ``wb.model``,
``wb.loop``, ``wb.design``, ``wb.simulate``, ``wb.run``, ``wb.reproduce``, ``wb.sweep``,
``wb.fmu_export``, ``wb.fmu_validate``, ``wb.rig_check``, ``wb.load_run`` and the rest,
each the call behind a command of the command line, its result's ``to_dict()`` what the
command's ``--json`` prints.

The package follows the paper of Mandra et al. (``../shared/paper``): the rod
(:mod:`workbench.model.rod`), its MIDR approximation (:mod:`workbench.model.midr`), the
exact Laplace-domain reference (:mod:`workbench.model.exact`), the minimal
realisation and discretization (:mod:`workbench.model.analysis`), the inner loop
(:mod:`workbench.control.innerloop`).

The names below are imported on first use (PEP 562), so that ``import
workbench`` and every command pay only for the modules they need.
"""

from __future__ import annotations

from .core import startup as _startup  # noqa: F401  first: the command line's signals (see there)

# isort: split
import importlib
import sys
from typing import TYPE_CHECKING, Any

from . import _aliases, _calls
from .core.errors import OptionError
from .core.version import __version__

_aliases.install()  # the module paths before the layer packages (workbench._aliases)
_calls.install(sys.modules[__name__])  # wb.model(...) and the package workbench.model

if TYPE_CHECKING:  # pragma: no cover
    from . import api
    from .control.innerloop import InnerLoop, InnerLoopSettings
    from .model.analysis import DesignModel, design_model
    from .model.midr import MIDR, MidrModel
    from .model.rod import PARAMETERS, Rod, load_rod

#: Where each public name lives.
_LAZY = {
    "DesignModel": "model.analysis",
    "design_model": "model.analysis",
    "InnerLoop": "control.innerloop",
    "InnerLoopSettings": "control.innerloop",
    "MIDR": "model.midr",
    "MidrModel": "model.midr",
    "PARAMETERS": "model.rod",
    "Rod": "model.rod",
    "load_rod": "model.rod",
}
#: The calls of the Python API (:mod:`workbench.api`), imported on first use.
_API = (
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
)
_LAZY.update(dict.fromkeys(_API, "api"))


def __getattr__(name: str) -> Any:
    if name == "api":
        return importlib.import_module(".api", __name__)
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | {"api"})


__all__ = [
    "__version__",
    "OptionError",
    "MIDR",
    "MidrModel",
    "Rod",
    "PARAMETERS",
    "load_rod",
    "DesignModel",
    "design_model",
    "InnerLoop",
    "InnerLoopSettings",
    "api",
    *_API,
]
