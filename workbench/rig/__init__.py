"""The real rig: driver plugins, the Modbus/TCP driver, the rig emulator.

* :mod:`.driver`: the driver contract and the registry (entry-point group
  ``workbench.drivers``); :func:`build_rig_plant` is what ``make_plant("rig:NAME")`` calls.
* :mod:`.modbus`: the built-in Modbus/TCP driver (pymodbus), its configuration
  (:mod:`.modbus.config`) and plant (:mod:`.modbus.plant`).
* :mod:`.emulator`: a Modbus/TCP server that serves a configuration's register
  map over a simulated rod, with a watchdog and injectable faults.
"""

from ..plants.drivers import (
    GROUP,
    Driver,
    DriverEntry,
    RigConfigError,
    installed_drivers,
    load_driver,
)

__all__ = ["GROUP", "Driver", "DriverEntry", "RigConfigError", "installed_drivers", "load_driver"]
