"""The plant protocol: the few verbs the trial runner needs from any plant.

The internal models, an FMU driven through fmpy and a rig driver all implement
:class:`Plant`, so the trial runner works with each of them unchanged (the
pattern of bluesky's ``Readable``/``Movable``/``Stoppable``). What only some
plants can do is an optional capability, each its own small protocol that the
runner asks for with ``isinstance``:

:class:`Connectable`
    Built unconnected (building only validates the configuration); the runner
    connects when the run starts, after the design.
:class:`RealTime`
    The plant owns the clock: it paces itself on absolute deadlines and
    returns every sample with its timestamp, lateness and the inputs read back
    (:class:`Sample`). A real rig; an emulator.
:class:`Checkable`
    A dry check of the connection, the signals and their limits that heats
    nothing (``workbench rig check``).
:class:`LinearModelSource`
    A simulated linear plant that can say which discrete model it is
    (:class:`DiscreteModel`), so that a whole trial can be computed at once.
:class:`KeepAlive`
    A device with a watchdog (it switches every heater off when no command has
    come for a while): the runner has it fed from a thread of its own whenever
    the control loop is not writing (:mod:`workbench.runner.keepalive`).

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
  edge (an FMU map, a rig driver). A rig captures the ambient at ``connect``.
* An ``environment`` input (the ambient temperature) is what the simulation
  imposes; a real rig cannot set it and ignores it (its ambient is a sensor,
  :meth:`RealTime.ambient`).
* Limits are part of the plant: every :class:`Signal` has a range ``[low,
  high]`` (SI). An actuator command outside it is refused before it is sent
  (:class:`~workbench.core.errors.ImplausibleValue`, never a silent clip); a sensor
  reading outside it is implausible.
* ``stop(success)`` leaves the plant safe on every way out: every heater to
  zero, then close. It never swallows a failure to switch the heaters off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from .errors import ImplausibleValue

__all__ = [
    "Signal",
    "PlantInfo",
    "Plant",
    "Sample",
    "Connectable",
    "RealTime",
    "Checkable",
    "KeepAlive",
    "check_signals",
    "heat_flow_inputs",
    "midpoint_outputs",
    "DiscreteModel",
    "LinearModelSource",
]

_KINDS = ("actuator", "environment", "sensor")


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
    low, high : float
        Range in SI units (``unit``): for an actuator, the range every command
        is checked against before it is sent; for a sensor, its plausible
        range. Infinite (no limit) by default; ``low <= high``.
    """

    name: str
    unit: str
    kind: Literal["actuator", "environment", "sensor"]
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(
                f"Signal {self.name!r}: kind must be one of {_KINDS}, got {self.kind!r}"
            )
        for attr in ("low", "high"):
            val = getattr(self, attr)
            if isinstance(val, bool) or not isinstance(val, int | float) or math.isnan(val):
                raise ValueError(f"Signal {self.name!r}: {attr} must be a number, got {val!r}")
            object.__setattr__(self, attr, float(val))
        if not self.low <= self.high:
            raise ValueError(
                f"Signal {self.name!r}: low must be <= high, got [{self.low:g}, {self.high:g}]"
            )

    @property
    def limited(self) -> bool:
        """Whether the range is finite on at least one side."""
        return math.isfinite(self.low) or math.isfinite(self.high)

    def contains(self, value: float) -> bool:
        """Whether ``value`` is finite and in ``[low, high]``."""
        return math.isfinite(value) and self.low <= value <= self.high

    def describe_range(self) -> str:
        """The range in words (``[-40, 40] W``)."""
        return f"[{self.low:g}, {self.high:g}] {self.unit}"


def check_signals(
    signals: Sequence[Signal],
    values: np.ndarray,
    plant: str,
    *,
    what: str,
    sample: int | None = None,
) -> None:
    """Raise :class:`ImplausibleValue` for the first value outside its signal's range.

    Parameters
    ----------
    signals : sequence of Signal
        The signals, in the order of ``values``.
    values : ndarray, shape (len(signals),)
        Values in SI units.
    plant : str
        Name of the plant, for the message.
    what : str
        ``command`` or ``reading``, for the message.
    sample : int, optional
        Sample of the trial, for the message.
    """
    v = np.asarray(values, dtype=float)
    for sig, x in zip(signals, v.tolist(), strict=True):
        if not sig.contains(x):
            raise ImplausibleValue(
                plant,
                f"{what} {sig.name} = {x:g} {sig.unit} outside its range {sig.describe_range()}",
                sample,
            )


@dataclass(frozen=True)
class PlantInfo:
    """What a plant is: its name, sample time and signals.

    Parameters
    ----------
    name : str
        Label for run folders and reports (``midr:5``, ``fmu:rod.fmu``, ``rig:lab``).
    sample_time : float
        T_s, s.
    inputs, outputs : tuple of Signal
        In the order ``step`` takes and returns them.
    details : dict
        Anything else worth recording in a run folder (order, file, version).
    simulated : bool
        True for a model (it has a true output; the runner adds synthetic
        measurement noise); False for a measured plant (no true output, no
        synthetic noise: what it returns is the measurement).
    """

    name: str
    sample_time: float
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    details: dict[str, object] = field(default_factory=dict)
    simulated: bool = True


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

    def stop(self, success: bool = True) -> None:
        """Leave the plant safe: every heater to zero, then close. Idempotent.

        ``success`` says whether the run ended normally (a plant may log or
        close differently after a failure). A failure to switch the heaters
        off is raised, after everything else has been tried.
        """
        ...


@dataclass(frozen=True)
class Sample:
    """One sample of a real-time plant (:meth:`RealTime.step_timed`).

    Attributes
    ----------
    outputs : ndarray, shape (q,)
        The sensor readings, K relative to the ambient captured at ``connect``.
    time : float
        When they were read, s on the plant's clock since the start of the trial.
    late : bool
        Whether the deadline ``t0 + k T_s`` of this sample was missed.
    applied : ndarray or None
        The inputs as read back from the hardware (W, K), or None where the
        hardware cannot read them back.
    ambient : float or None
        The ambient sensor read with the others (K relative to the ambient
        captured at ``connect``), or None: the runner then asks
        :meth:`RealTime.ambient`.
    """

    outputs: np.ndarray
    time: float
    late: bool
    applied: np.ndarray | None = None
    ambient: float | None = None


@runtime_checkable
class Connectable(Protocol):
    """A plant built unconnected and connected by the runner when the run starts."""

    def connect(self) -> None:
        """Open the connection (and capture the ambient temperature of the run)."""
        ...


@runtime_checkable
class RealTime(Protocol):
    """A plant that owns the clock: it paces itself on absolute deadlines.

    Sample ``k`` of a trial is taken at ``t0 + k T_s`` on the plant's monotonic
    :class:`~workbench.core.clock.Clock`, where ``t0`` is set by :meth:`reset`; a
    real-time plant never sleeps ``T_s`` between samples.
    """

    def reset(self) -> np.ndarray:
        """Start a trial: restart ``t0`` and return the current outputs (K)."""
        ...

    def step_timed(self, inputs: np.ndarray) -> Sample:
        """Apply ``inputs`` (W, K) at once, wait for the next deadline, read the sensors.

        Call ``k`` of a trial (from 1) writes the inputs computed from the
        reading of sample ``k - 1`` (they hold until the next call: the
        zero-order hold of the model), blocks until ``t0 + k T_s`` and returns
        the reading of sample ``k``. Inputs of kind ``environment`` are ignored
        by a rig.
        """
        ...

    def ambient(self) -> float:
        """The ambient sensor now, K relative to the ambient captured at ``connect``."""
        ...

    def all_off(self) -> np.ndarray:
        """Command zero to every actuator; return the values read back (W, one per actuator).

        Raises
        ------
        CommunicationError
            If zero cannot be commanded or confirmed.
        """
        ...


@runtime_checkable
class Checkable(Protocol):
    """A plant that can check itself without heating (``workbench rig check``)."""

    def check(self) -> dict[str, object]:
        """Read every sensor, check the signal map, units and limits, write zero to
        every actuator and report the round-trip time (s); heat nothing."""
        ...


@runtime_checkable
class KeepAlive(Protocol):
    """A plant whose device has a watchdog that must be fed while the control loop is idle.

    From :meth:`Connectable.connect` until ``stop``, the runner calls
    :meth:`keep_alive` from a thread of its own (:class:`~workbench.runner.keepalive.Feeder`)
    every ``keep_alive_interval / 2`` seconds of wall time whenever the control loop
    of a trial is not driving the plant: before the first sample, between trials,
    during a redesign and during a cool-down (the trial's own commands feed the
    watchdog every T_s; the runner pauses the feeder for them). So the plant's
    own verbs and :meth:`keep_alive` may run at the same time in two threads: the
    plant serialises them itself (a lock around each request).

    :meth:`keep_alive` never commands a heater on: it rewrites the command in
    force only when that is zero (every heater off), and does nothing once the
    plant is stopped. A plant without this capability gets no write between the
    runner's own (its device's watchdog must outlast the longest pause: a redesign,
    the record of a trial).
    """

    #: Longest time the device may go without a write, s of wall time (> 0): well
    #: inside the device's watchdog, and at most about one T_s.
    keep_alive_interval: float

    def keep_alive(self) -> bool:
        """Feed the device's watchdog if nothing has been written for a while.

        Returns
        -------
        bool
            Whether anything was written (False: a recent write fed it already,
            a heater command is in force, or the plant is not connected).

        Raises
        ------
        CommunicationError
            The write failed, or the device's watchdog had already tripped (its
            enable relay found open).
        """
        ...


def heat_flow_inputs(
    segments: int, low: float = -math.inf, high: float = math.inf
) -> tuple[Signal, ...]:
    """The standard inputs: ``Qdot_1 .. Qdot_S`` (W, actuators) and ``theta_a`` (K).

    Parameters
    ----------
    segments : int
        Number of Peltier elements S.
    low, high : float
        Range of every heat flow, W (see :data:`workbench.core.defaults.HEAT_FLOW_LIMIT`).
    """
    return tuple(
        Signal(f"Qdot_{i}", "W", "actuator", low, high) for i in range(1, segments + 1)
    ) + (Signal("theta_a", "K", "environment"),)


def midpoint_outputs(
    segments: int, low: float = -math.inf, high: float = math.inf
) -> tuple[Signal, ...]:
    """The standard outputs: ``theta_mid_1 .. theta_mid_S`` (K).

    Parameters
    ----------
    segments : int
        Number of segments S.
    low, high : float
        Plausible range of every reading, K relative to the initial ambient.
    """
    return tuple(Signal(f"theta_mid_{i}", "K", "sensor", low, high) for i in range(1, segments + 1))


# -- a plant that can say which discrete linear model it is -------------------------------
@dataclass(frozen=True)
class DiscreteModel:
    """The numbers of a discrete linear plant, for a fast whole-trial simulation.

    Parameters
    ----------
    a : ndarray, shape (n, n) or (n,)
        State matrix; a 1-D array is the diagonal of a diagonal state matrix.
    b : ndarray, shape (n, m)
        Input matrix (inputs in the order of :attr:`PlantInfo.inputs`).
    c : ndarray, shape (q, n)
        Output matrix (outputs in the order of :attr:`PlantInfo.outputs`).
    x0 : ndarray, shape (n,)
        State at the start of every trial.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    x0: np.ndarray

    @property
    def diagonal(self) -> bool:
        """Whether :attr:`a` holds only the diagonal of the state matrix."""
        return self.a.ndim == 1

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.a.shape[0]

    def dense_a(self) -> np.ndarray:
        """The state matrix as a dense (n, n) array."""
        return np.diag(self.a) if self.diagonal else self.a


@runtime_checkable
class LinearModelSource(Protocol):
    """A plant that can say which discrete linear model it is (an optional extra verb)."""

    def discrete_model(self) -> DiscreteModel:
        """The model's matrices and the state every trial starts from."""
        ...
