"""The import paths of the flat layout before the layer packages, kept working.

Until the workbench grouped its modules into packages by layer (issue 19), ``workbench.runstore``,
``workbench.trials``, ``workbench.innerloop`` and the like were modules at the top of the
package, and scripts, notebooks and the README use those paths. A finder at the end of
``sys.meta_path`` maps each old name to the module's new home when (and only when) it is
imported, so ``import workbench.runstore`` and ``from workbench.trials import run_trials`` give
the same module objects as ``workbench.runfolder`` and ``workbench.runner.trials``, and
the command line's lazy imports stay lazy.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from types import ModuleType

__all__ = ["MOVED", "install"]

#: old module name -> where it lives now
MOVED = {
    "workbench.errors": "workbench.core.errors",
    "workbench.defaults": "workbench.core.defaults",
    "workbench.threads": "workbench.core.threads",
    "workbench.interrupt": "workbench.core.interrupt",
    "workbench.jsonio": "workbench.core.jsonio",
    "workbench.fsio": "workbench.core.fsio",
    "workbench.fmu.units": "workbench.core.units",
    "workbench.clock": "workbench.core.clock",
    "workbench.plants.protocol": "workbench.core.protocols",
    "workbench.rod": "workbench.model.rod",
    "workbench.bernstein": "workbench.model.bernstein",
    "workbench.midr": "workbench.model.midr",
    "workbench.exact": "workbench.model.exact",
    "workbench.sweep.truth": "workbench.model.truth",
    "workbench.reference": "workbench.signals.reference",
    "workbench.disturbances": "workbench.signals.disturbances",
    "workbench.lti": "workbench.systems.lti",
    "workbench.minreal": "workbench.systems.minreal",
    "workbench.analysis": "workbench.model.analysis",
    "workbench.innerloop": "workbench.control.innerloop",
    "workbench.qfilter": "workbench.control.qfilter",
    "workbench.learning": "workbench.control.learning",
    "workbench.lifted": "workbench.control.lifted",
    "workbench.rig.driver": "workbench.plants.drivers",
    "workbench.fmu.archive": "workbench.fmi.archive",
    "workbench.fmu.driver": "workbench.fmi.driver",
    "workbench.fmu.child": "workbench.fmi.child",
    "workbench.fmu.mapping": "workbench.fmi.mapping",
    "workbench.fmu.errors": "workbench.fmi.errors",
    "workbench.plants.fmu": "workbench.fmi.plant",
    "workbench.runstore": "workbench.runfolder",
    "workbench.trials": "workbench.runner.trials",
    "workbench.persample": "workbench.runner.persample",
    "workbench.interlocks": "workbench.runner.interlocks",
    "workbench.cooldown": "workbench.runner.cooldown",
    "workbench.progress": "workbench.runner.progress",
    "workbench.reproduce": "workbench.report.reproduce",
    "workbench.verdicts": "workbench.report.verdicts",
    "workbench.figstyle": "workbench.core.figstyle",
    "workbench.steps": "workbench.runner.steps",
    "workbench.keepalive": "workbench.runner.keepalive",
}


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old module name and hands out the module at its new home."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def __init__(self) -> None:
        self._specs: dict[str, importlib.machinery.ModuleSpec | None] = {}

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(MOVED[spec.name])
        self._specs[module.__name__] = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run (the module ran at its new home); the import system has just set
        the module's ``__spec__`` to the old name's: give it back its own, so that its
        relative imports resolve from where it lives."""
        module.__spec__ = self._specs.pop(module.__name__, module.__spec__)


def install() -> None:
    """Put the finder at the end of ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
