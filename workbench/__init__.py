"""workbench: model, design ILC for and validate a spatially distributed heating rod.

The package follows the paper of Mandra et al. (``../shared/paper``): the rod
(:mod:`workbench.rod`), its MIDR approximation (:mod:`workbench.midr`), the
exact Laplace-domain reference (:mod:`workbench.exact`), the minimal
realisation and discretization (:mod:`workbench.analysis`), the inner loop
(:mod:`workbench.innerloop`).
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .analysis import DesignModel, design_model
    from .errors import OptionError
    from .innerloop import InnerLoop, InnerLoopSettings
    from .midr import MIDR, MidrModel
    from .rod import PARAMETERS, Rod, load_rod

# Imported on first use (PEP 562): ``import workbench.<module>`` and the command line
# do not pay for CasADi and SciPy until they need them, and a Ctrl-C while they load
# reaches a handler (workbench.cli) instead of printing a traceback.
_LAZY = {
    "DesignModel": "analysis",
    "design_model": "analysis",
    "OptionError": "errors",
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
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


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
