"""The plant protocol: signal ranges, the optional capabilities, stop(success)."""

import math

import numpy as np
import pytest

from workbench.core.errors import ImplausibleValue, PlantFault
from workbench.core.protocols import (
    Checkable,
    Connectable,
    Plant,
    PlantInfo,
    RealTime,
    Sample,
    Signal,
    check_signals,
    heat_flow_inputs,
    midpoint_outputs,
)
from workbench.plants import make_plant


def test_signal_range_default_is_unlimited():
    s = Signal("Qdot_1", "W", "actuator")
    assert s.low == -math.inf and s.high == math.inf and not s.limited
    assert s.contains(1e300) and not s.contains(math.nan) and not s.contains(math.inf)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"low": 1.0, "high": -1.0},
        {"low": math.nan},
        {"high": "10"},
        {"low": True},
        {"kind": "heater"},
    ],
)
def test_signal_refuses_bad_ranges(kwargs):
    base = {"name": "Qdot_1", "unit": "W", "kind": "actuator"}
    with pytest.raises(ValueError, match="Qdot_1"):
        Signal(**{**base, **kwargs})


def test_check_signals_names_the_first_offender_and_its_range():
    sigs = heat_flow_inputs(4, -40.0, 40.0)
    assert all(s.low == -40 and s.high == 40 for s in sigs[:4])
    assert sigs[4].name == "theta_a" and not sigs[4].limited
    check_signals(sigs, np.array([40.0, -40.0, 0.0, 1.0, 1e6]), "p", what="command")
    with pytest.raises(ImplausibleValue) as exc:
        check_signals(sigs, np.array([0.0, 41.0, 1e9, 0.0, 0.0]), "p", what="command", sample=7)
    msg = str(exc.value)
    assert "Qdot_2 = 41 W" in msg and "[-40, 40] W" in msg and "sample 7" in msg
    assert isinstance(exc.value, PlantFault) and "\n" not in msg
    with pytest.raises(ImplausibleValue, match="theta_mid_3 = nan"):
        check_signals(midpoint_outputs(4), np.array([0, 0, np.nan, 0]), "p", what="reading")


def test_plant_info_is_simulated_by_default():
    info = PlantInfo("x", 1.0, (), ())
    assert info.simulated is True
    assert PlantInfo("rig:lab", 1.0, (), (), simulated=False).simulated is False


@pytest.mark.parametrize("spec", ["design", "midr:2", "pde"])
def test_internal_plants_take_stop_success_and_no_capability(spec):
    plant = make_plant(spec)
    assert isinstance(plant, Plant)
    assert plant.describe().simulated
    assert not isinstance(plant, RealTime | Connectable | Checkable)
    plant.reset()
    plant.stop(success=False)
    plant.stop(True)
    plant.stop()


class _Fake:
    def connect(self):
        pass

    def reset(self):
        return np.zeros(1)

    def step_timed(self, inputs):
        return Sample(np.zeros(1), 1.0, False, np.asarray(inputs))

    def ambient(self):
        return 0.0

    def all_off(self):
        return np.zeros(1)

    def check(self):
        return {}


def test_capabilities_are_recognised_structurally():
    f = _Fake()
    assert isinstance(f, Connectable) and isinstance(f, RealTime) and isinstance(f, Checkable)
    s = f.step_timed(np.ones(2))
    assert s.applied.tolist() == [1.0, 1.0] and s.late is False and s.time == 1.0
