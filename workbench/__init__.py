"""workbench: model, design ILC for and validate a spatially distributed heating rod.

The package follows the paper of Mandra et al. (``../shared/paper``): the rod
(:mod:`workbench.rod`), its MIDR approximation (:mod:`workbench.midr`), the
exact Laplace-domain reference (:mod:`workbench.exact`), the minimal
realisation and discretization (:mod:`workbench.analysis`), the inner loop
(:mod:`workbench.innerloop`).

The names below are imported on first use (PEP 562), so that ``import
workbench`` and every command pay only for the modules they need.
"""

from __future__ import annotations

from . import _startup  # noqa: F401  first: the command line's signals (see there)

# isort: split
import importlib
from typing import TYPE_CHECKING, Any

from .errors import OptionError

if TYPE_CHECKING:  # pragma: no cover
    from .analysis import DesignModel, design_model
    from .innerloop import InnerLoop, InnerLoopSettings
    from .midr import MIDR, MidrModel
    from .rod import PARAMETERS, Rod, load_rod

#: Where each public name lives.
_LAZY = {
    "DesignModel": "analysis",
    "design_model": "analysis",
    "InnerLoop": "innerloop",
    "InnerLoopSettings": "innerloop",
    "MIDR": "midr",
    "MidrModel": "midr",
    "PARAMETERS": "rod",
    "Rod": "rod",
    "load_rod": "rod",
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
__version__ = "0.1.0"
