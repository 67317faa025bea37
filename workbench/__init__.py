"""workbench: model, design ILC for and validate a spatially distributed heating rod.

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
from typing import TYPE_CHECKING, Any

from . import _aliases
from .core.errors import OptionError
from .core.version import __version__

_aliases.install()  # the module paths before the layer packages (workbench._aliases)

if TYPE_CHECKING:  # pragma: no cover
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


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
]
