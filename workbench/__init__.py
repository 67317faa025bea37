"""workbench: model, design ILC for and validate a spatially distributed heating rod.

The package follows the paper of Mandra et al. (``../shared/paper``): the rod
(:mod:`workbench.rod`), its MIDR approximation (:mod:`workbench.midr`), the
exact Laplace-domain reference (:mod:`workbench.exact`), the minimal
realisation and discretization (:mod:`workbench.analysis`), the inner loop
(:mod:`workbench.innerloop`).
"""

from .analysis import DesignModel, design_model
from .errors import OptionError
from .innerloop import InnerLoop, InnerLoopSettings
from .midr import MIDR, MidrModel
from .rod import PARAMETERS, Rod, load_rod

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
