"""A simulated plant run in (scaled) real time: the dry run of a rig run.

:class:`PacedPlant` wraps any plant into a
:class:`~workbench.core.protocols.RealTime` one that paces itself on the
absolute deadlines of a clock (:class:`~workbench.core.clock.Pacer`). ``workbench
run --plant pde --time-scale 100`` runs the trials as on the rig (real-time
pacing, per-sample streaming into the run folder, progress, interlocks,
``--resume``), on a model: a dry run before the hardware. The numbers are those
of the per-sample simulation; the plant stays *simulated* (noise is added by
the runner, the record has the true output).
"""

from __future__ import annotations

import numpy as np

from ..core.clock import Clock, Pacer
from ..core.protocols import Plant, PlantInfo, Sample

__all__ = ["PacedPlant"]


class PacedPlant:
    """A plant that takes sample ``k`` of a trial at ``t0 + k T_s`` of ``clock``.

    Parameters
    ----------
    plant : Plant
        The simulated plant.
    clock : Clock
        The clock to pace on (:class:`~workbench.core.clock.ScaledClock` for a dry run).
    """

    def __init__(self, plant: Plant, clock: Clock) -> None:
        self.plant = plant
        self.clock = clock
        info = plant.describe()
        self._info = PlantInfo(
            info.name,
            info.sample_time,
            info.inputs,
            info.outputs,
            {**info.details, "paced": repr(clock)},
            info.simulated,
        )
        self._pacer = Pacer(clock, info.sample_time)
        self._k = 0
        self._theta_a = [i for i, s in enumerate(info.inputs) if s.kind == "environment"]
        self._actuators = [i for i, s in enumerate(info.inputs) if s.kind == "actuator"]
        self._last = np.zeros(len(info.inputs))

    def describe(self) -> PlantInfo:
        """The wrapped plant's description (details name the clock)."""
        return self._info

    def reset(self) -> np.ndarray:
        """Start a trial: reset the model and restart ``t0``."""
        y = self.plant.reset()
        self._pacer.start()
        self._k = 0
        return y

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """:meth:`step_timed`, outputs only."""
        return self.step_timed(inputs).outputs

    def step_timed(self, inputs: np.ndarray) -> Sample:
        """Apply ``inputs``, wait for the next deadline, return the outputs there."""
        u = np.array(inputs, dtype=float)
        y = self.plant.step(u)
        self._last = u
        self._k += 1
        t, late = self._pacer.wait(self._k)
        amb = float(u[self._theta_a[0]]) if self._theta_a else 0.0
        return Sample(np.asarray(y, float), t, late, u.copy(), amb)

    def ambient(self) -> float:
        """The ambient input last applied, K."""
        return float(self._last[self._theta_a[0]]) if self._theta_a else 0.0

    def all_off(self) -> np.ndarray:
        """Every heater input to zero; the zeros read back."""
        self._last[self._actuators] = 0.0
        return self._last[self._actuators].copy()

    def stop(self, success: bool = True) -> None:
        """Stop the wrapped plant."""
        self.plant.stop(success)
