"""The API's calls under the names of the packages they share a name with.

``wb.model(...)``, ``wb.design(...)``, ``wb.sweep(...)``, ``wb.monitor(...)`` and
``wb.reproduce(...)`` are
calls of :mod:`workbench.api`, and ``wb.fmu.export(...)``, ``wb.fmu.validate(...)``,
``wb.rig.check(...)`` too; yet ``workbench.model``, ``workbench.design``,
``workbench.sweep``, ``workbench.monitor``, ``workbench.fmu`` and ``workbench.rig`` are
layer packages (and
``workbench.reproduce`` an old import path), which Python sets as attributes of
``workbench`` when they are imported. The package's module class therefore carries a
property for each such name: it gives a :class:`Call`, which is the API call when called
and the package for every attribute (``wb.model.rod`` is :mod:`workbench.model.rod`), so
that both uses keep working. Imports (``import workbench.model.rod``, ``from
workbench.design import DesignSettings``) go through ``sys.modules`` and are untouched.
"""

from __future__ import annotations

import importlib
import types
from typing import Any

__all__ = ["Call", "Steps", "install"]


def _api(name: str) -> Any:
    return getattr(importlib.import_module("workbench.api"), name)


class Call:
    """The API call ``workbench.api.<function>`` that is also the module ``module``.

    Calling it calls the function; every attribute is the module's (imported on first
    use), but for ``__doc__`` and ``__wrapped__`` (the function's, for ``help()`` and
    :func:`inspect.signature`).
    """

    __slots__ = ("_function", "_module")

    def __init__(self, function: str, module: str) -> None:
        object.__setattr__(self, "_function", function)
        object.__setattr__(self, "_module", module)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return _api(self._function)(*args, **kwargs)

    @property
    def __wrapped__(self) -> Any:
        return _api(self._function)

    @property
    def __doc__(self) -> str | None:  # type: ignore[override]
        return _api(self._function).__doc__

    def _target(self) -> types.ModuleType:
        return importlib.import_module(self._module)

    def __getattr__(self, name: str) -> Any:
        try:
            return getattr(self._target(), name)
        except ModuleNotFoundError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._target(), name, value)

    def __delattr__(self, name: str) -> None:
        delattr(self._target(), name)

    def __dir__(self) -> list[str]:
        try:
            return dir(self._target())
        except ModuleNotFoundError:
            return []

    def __repr__(self) -> str:
        return f"<workbench.api.{self._function}, also the module {self._module}>"


class Steps(Call):
    """A package whose steps are API calls (``wb.fmu.export``): not callable itself."""

    __slots__ = ("_steps",)

    def __init__(self, module: str, steps: dict[str, Call | str]) -> None:
        super().__init__("", module)
        object.__setattr__(self, "_steps", steps)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError(f"{self._module} is not a call; its steps are {', '.join(self._steps)}")

    @property
    def __wrapped__(self) -> Any:
        raise AttributeError("__wrapped__")

    @property
    def __doc__(self) -> str | None:  # type: ignore[override]
        return self._target().__doc__

    def __getattr__(self, name: str) -> Any:
        step = self._steps.get(name)
        if isinstance(step, str):
            return _api(step)
        if step is not None:
            return step
        return super().__getattr__(name)

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self._steps))

    def __repr__(self) -> str:
        return f"<the package {self._module}, with the calls {', '.join(self._steps)}>"


#: The names that are both a call and a package (or an old module path).
SHARED: dict[str, Call] = {
    "model": Call("model", "workbench.model"),
    "design": Call("design", "workbench.design"),
    "sweep": Call("sweep", "workbench.sweep"),
    "reproduce": Call("reproduce", "workbench.reproduce"),
    "monitor": Call("monitor", "workbench.monitor"),
    "fmu": Steps(
        "workbench.fmu",
        {
            "export": Call("fmu_export", "workbench.fmu.export"),
            "validate": Call("fmu_validate", "workbench.fmu.validate"),
        },
    ),
    "rig": Steps(
        "workbench.rig", {"check": "rig_check", "drivers": "rig_drivers", "emulate": "rig_emulate"}
    ),
}


def _shared(name: str) -> property:
    call = SHARED[name]

    def get(module: types.ModuleType) -> Call:
        return call

    def put(module: types.ModuleType, value: Any) -> None:
        """The import system setting the submodule: it is in ``sys.modules`` already."""

    return property(get, put, doc=f"workbench.api call and package {name}")


def install(module: types.ModuleType) -> None:
    """Give ``module`` (the package ``workbench``) the shared names as properties."""
    namespace = {name: _shared(name) for name in SHARED}
    module.__class__ = type("WorkbenchPackage", (types.ModuleType,), namespace)
