"""Every error of the workbench crosses a process boundary intact (a process pool or a Dask
worker sends a failed task's exception back to the parent by pickling it)."""

from __future__ import annotations

import pickle

import pytest

from workbench.core.errors import (
    CommunicationError,
    ConfigError,
    InterlockTripped,
    OptionError,
    PlantCrashed,
    RunFailure,
)
from workbench.fmi.errors import ConfigFileError, FmuError, FmuRuntimeError
from workbench.plants.drivers import RigConfigError


@pytest.mark.parametrize(
    "exc",
    [
        OptionError("order", "an integer from 1 to 30", 31),
        ConfigError("rod.toml", "density", "a number in [1, 1e5]", 1e308),
        RunFailure("the design failed"),
        CommunicationError("rig:modbus", "connection lost", 17),
        InterlockTripped("rig:modbus", "theta_mid_1 above 40 K"),
        PlantCrashed("fmu:x.fmu", "SIGSEGV"),
        FmuError("x.fmu", "no binary", "Qdot_1"),
        FmuRuntimeError("x.fmu", "doStep failed", "Qdot_1", 3.0),
        ConfigFileError("m.toml", "inputs.Qdot_1.unit", "a string", [1, 2]),
        RigConfigError("rig.toml", "connection.port", "an integer from 1 to 65535", 0),
    ],
    ids=lambda e: type(e).__name__,
)
def test_errors_pickle_with_their_message_and_fields(exc):
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is type(exc)
    assert str(back) == str(exc)
    assert vars(back) == vars(exc)
