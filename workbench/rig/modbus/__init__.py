"""The built-in Modbus/TCP rig driver (pymodbus), registered as ``rig:modbus``.

:class:`ModbusDriver` is the class the entry point ``modbus`` of the group
``workbench.drivers`` names (in the workbench's own ``pyproject.toml``):
:meth:`~ModbusDriver.validate` checks a configuration
(:mod:`.config`), :meth:`~ModbusDriver.plant` builds the unconnected
:class:`~.plant.ModbusRigPlant`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["ModbusDriver"]


class ModbusDriver:
    """The Modbus/TCP driver: a rig behind an I/O module or PLC."""

    name = "modbus"

    @property
    def version(self) -> str:
        """The workbench's version with pymodbus's (``0.1.0 (pymodbus 3.16.1)``)."""
        import pymodbus

        from ...core.version import __version__

        return f"{__version__} (pymodbus {pymodbus.__version__})"

    def validate(self, config: Mapping[str, Any], source: str) -> Any:
        """The checked configuration (:class:`~.config.ModbusConfig`); refused with one line."""
        from .config import parse

        return parse(config, source)

    def plant(self, settings: Any, *, sample_time: float, clock: Any) -> Any:
        """The unconnected :class:`~.plant.ModbusRigPlant`."""
        from .plant import ModbusRigPlant

        return ModbusRigPlant(settings, sample_time=sample_time, clock=clock)
