"""stop(success) of every internal plant leaves every heater at zero, and is idempotent."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.plants import make_plant


@pytest.mark.parametrize("spec", ["midr:3", "pde", "design"])
@pytest.mark.parametrize("success", [True, False])
def test_stop_puts_every_heater_to_zero(spec, success):
    plant = make_plant(spec)
    info = plant.describe()
    u = np.array([5.0 + i for i in range(len(info.inputs))])
    plant.reset()
    plant.step(u)
    np.testing.assert_array_equal(plant.last_inputs, u)
    plant.stop(success=success)
    held = plant.last_inputs
    for signal, value, given in zip(info.inputs, held, u, strict=True):
        # heaters off; the ambient temperature is the environment's, not switched
        assert value == (0.0 if signal.kind == "actuator" else given), signal.name
    assert any(s.kind == "actuator" for s in info.inputs)
    plant.stop()  # idempotent
    np.testing.assert_array_equal(plant.last_inputs, held)
