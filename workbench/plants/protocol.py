"""The plant protocol: the few verbs the trial runner needs from any plant.

The internal models, an FMU driven through fmpy and a rig driver all implement
:class:`Plant`, so the trial runner works with each of them unchanged (the
pattern of bluesky's ``Readable``/``Movable``/``Stoppable``).

Conventions
-----------
* Time is discrete with the plant's sample time ``T_s`` (s): ``step`` holds
  the inputs constant over one sample (zero-order hold) and returns the
  outputs at the end of it.
* Inputs are, in this order, the heat flows ``Qdot_1 .. Qdot_S`` (W) of all
  Peltier elements and the ambient temperature ``theta_a`` (K); outputs are
  the segment-midpoint temperatures ``theta_mid_1 .. theta_mid_S`` (K).
  Temperatures are relative to the initial ambient temperature, as in the
  paper; a plant whose own variables are absolute (degC, say) converts at its
  edge (an FMU map, a rig driver).
* An ``environment`` input (the ambient temperature) is what the simulation
  imposes; a real rig cannot set it and ignores it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

__all__ = ["Signal", "PlantInfo", "Plant", "heat_flow_inputs", "midpoint_outputs"]


@dataclass(frozen=True)
class Signal:
    """One input or output of a plant.

    Parameters
    ----------
    name : str
        Name as the workbench spells it (``Qdot_1``, ``theta_a``, ``theta_mid_2``).
    unit : str
        SI unit (``W``, ``K``).
    kind : {"actuator", "environment", "sensor"}
        What drives or reads it.
    """

    name: str
    unit: str
    kind: Literal["actuator", "environment", "sensor"]


@dataclass(frozen=True)
class PlantInfo:
    """What a plant is: its name, sample time and signals.

    Parameters
    ----------
    name : str
        Label for run folders and reports (``midr:5``, ``fmu:rod.fmu``).
    sample_time : float
        T_s, s.
    inputs, outputs : tuple of Signal
        In the order ``step`` takes and returns them.
    details : dict
        Anything else worth recording in a run folder (order, file, version).
    """

    name: str
    sample_time: float
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    details: dict[str, object] = field(default_factory=dict)


@runtime_checkable
class Plant(Protocol):
    """A plant the trial runner can drive, sample by sample."""

    def describe(self) -> PlantInfo:
        """Name, sample time and signals of the plant."""
        ...

    def reset(self) -> np.ndarray:
        """Bring the plant to the start of a trial; return the outputs there (K)."""
        ...

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Hold ``inputs`` (W, K) for one sample; return the outputs at its end (K)."""
        ...

    def stop(self) -> None:
        """Leave the plant safe: heaters off, files and connections closed. Idempotent."""
        ...


def heat_flow_inputs(segments: int) -> tuple[Signal, ...]:
    """The standard inputs: ``Qdot_1 .. Qdot_S`` (W, actuators) and ``theta_a`` (K)."""
    return tuple(Signal(f"Qdot_{i}", "W", "actuator") for i in range(1, segments + 1)) + (
        Signal("theta_a", "K", "environment"),
    )


def midpoint_outputs(segments: int) -> tuple[Signal, ...]:
    """The standard outputs: ``theta_mid_1 .. theta_mid_S`` (K)."""
    return tuple(Signal(f"theta_mid_{i}", "K", "sensor") for i in range(1, segments + 1))
