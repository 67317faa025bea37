"""A rig emulator: the rod served over Modbus/TCP, as the lab's I/O module would.

:class:`Emulator` is a pymodbus server that serves the register map of a rig
configuration (:mod:`workbench.rig.modbus.config`) and advances a simulated
plant (``pde``, ``midr:M`` or ``fmu:PATH``, built by
:func:`workbench.plants.make_plant`), holding the heat flows last written, on
one of two clocks:

wall (the default, as a real I/O module)
    The plant runs in scaled real time. It is advanced in ``substeps`` steps per
    sample, up to the present, on every request and every few milliseconds, so a
    heat flow written between two samples acts from the moment it arrives. A
    scheduling stall of the runner holds the last heat flow for longer, as on
    the rig.
lock-step (``lock_step=True``, ``rig emulate --lock-step``: a rehearsal)
    The plant advances by one sample per heater write and not otherwise: every
    write counts, the zeros of a cool-down and the keep-alive's refreshes too
    (one a command: a write that carries ``Qdot_1``'s register), and stands
    still between writes. The heat flow written for sample k acts over the
    whole of sample k whenever the next request comes, so a run on a loaded
    machine gives the trials its simulation gives (``workbench simulate`` with
    the same settings). A real PLC latches at its own clock: use this to
    rehearse and compare, not to test timing.

Like the hardware it has a *watchdog*, on the wall clock in both modes: with no
heater command for ``connection.watchdog`` wall seconds it switches every heater
off by itself (and the enable relay, if the configuration has one). A runner
that dies (even by SIGKILL) leaves no heater on for longer than that.

Temperatures are absolute on the wire: a sensor reads the lab's ambient
temperature (``ambient``, degC) plus the plant's output, plus Gaussian noise
of standard deviation ``noise`` (K) if asked for.

Faults are injected on demand (:class:`Fault`, ``--fault KIND[:SIGNAL]@K[=VALUE]``),
from the ``K``-th heater command on (every write of ``Qdot_1`` counts, the switch-off
after a trial too, except a zero written while every heater is already at zero: the
refreshes that feed the watchdog between trials, the zeros of a cool-down or of a
driver that connects; ``@0`` from the start):

``drop@K``
    The connection is dropped and the server stops listening (a cable pulled).
``freeze:SENSOR@K``
    The sensor keeps the value it had.
``nan:SENSOR@K``
    The sensor reads NaN (an integer register reads its largest value, the
    broken-wire code of most transmitters).
``range:SENSOR@K[=VALUE]``
    The sensor reads VALUE (in its unit; by default as far above its plausible
    range as the range is wide).
``overtemp@K[=RATE]``
    Every midpoint sensor reads RATE K per plant second hotter (default 0.5 K/s):
    the rod overheats.
``slow@K[=SAMPLES]``
    Every reply comes SAMPLES sample times late (default 2).
``refuse@K``
    Every non-zero heater command is refused (the device is in a fault state;
    it still accepts zero).
``refuse-all@K``
    Every write is refused, zero too: the heaters cannot be switched off
    remotely (the watchdog still switches them off).
"""

from __future__ import annotations

import asyncio
import math
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int, check_range
from .modbus.codec import decode, encode
from .modbus.config import ModbusConfig, SignalMap

__all__ = ["Fault", "FAULT_KINDS", "parse_fault", "Emulator", "EmulatorState"]

#: Fault kinds, and whether they name a sensor.
FAULT_KINDS: dict[str, bool] = {
    "drop": False,
    "freeze": True,
    "nan": True,
    "range": True,
    "overtemp": False,
    "slow": False,
    "refuse": False,
    "refuse-all": False,
}
_FAULT = re.compile(r"^([a-z-]+)(?::([A-Za-z0-9_]+))?@([0-9]+)(?:=(.+))?$")
_FAULT_FORM = (
    "KIND[:SENSOR]@K[=VALUE] with KIND one of " + ", ".join(FAULT_KINDS) + " (K >= 0 an integer)"
)
#: Wall seconds between two advances of the plant when no request comes.
TICK = 0.01
#: Most plant steps per wall second the emulator takes by default (a pde step is ~40 us).
MAX_STEP_RATE = 5000.0
_FC_READ_REGS = {3, 4}
_FC_WRITE_REGS = {6, 16}
_FC_COILS_WRITE = {5, 15}


@dataclass(frozen=True)
class Fault:
    """A fault to inject.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    sample : int
        From the ``sample``-th heater command on (0: from the start).
    signal : str or None
        The sensor, for the kinds that need one.
    value : float or None
        The kind's parameter (see the module docstring), or its default.
    """

    kind: str
    sample: int
    signal: str | None = None
    value: float | None = None


def parse_fault(text: str, sensors: Sequence[str] | None = None) -> Fault:
    """``"nan:theta_mid_2@30"`` -> :class:`Fault`.

    Raises
    ------
    OptionError
        ``fault``, for a malformed text, an unknown kind or sensor, or a bad value.
    """
    m = _FAULT.match(text.strip()) if isinstance(text, str) else None
    if m is None or m.group(1) not in FAULT_KINDS:
        raise OptionError("fault", _FAULT_FORM, text)
    kind, signal, k, value = m.group(1), m.group(2), int(m.group(3)), m.group(4)
    if FAULT_KINDS[kind] != (signal is not None):
        need = "names a sensor (KIND:SENSOR@K)" if FAULT_KINDS[kind] else "names no sensor"
        raise OptionError("fault", f"{_FAULT_FORM}; {kind} {need}", text)
    if signal is not None and sensors is not None and signal not in sensors:
        raise OptionError("fault", f"a fault on one of the sensors {', '.join(sensors)}", text)
    v: float | None = None
    if value is not None:
        if kind in ("drop", "freeze", "nan", "refuse", "refuse-all"):
            raise OptionError("fault", f"{_FAULT_FORM}; {kind} takes no =VALUE", text)
        try:
            v = float(value)
        except ValueError:
            raise OptionError("fault", f"{_FAULT_FORM}; VALUE a number", text) from None
        if not math.isfinite(v) or (kind in ("overtemp", "slow") and not v > 0):
            raise OptionError("fault", f"{_FAULT_FORM}; VALUE finite (> 0 for {kind})", text)
    if k > 10**9:
        raise OptionError("fault", _FAULT_FORM, text)
    return Fault(kind, k, signal, v)


@dataclass
class EmulatorState:
    """What the emulator holds, for tests and the console (a snapshot)."""

    time: float  # plant time, s
    heaters: np.ndarray  # W, as held (zero after the watchdog)
    enabled: bool
    commands: int  # heater commands received (counted on Qdot_1; a zero over zero is not)
    watchdog_trips: int
    last_write_wall: float | None  # time.monotonic() of the last heater command
    watchdog_trip_wall: float | None  # time.monotonic() when the watchdog last switched off
    outputs: np.ndarray  # K relative to the ambient, plant outputs
    events: list[str] = field(default_factory=list)
    #: Heater writes accepted, every one (refreshes of zero included).
    writes: int = 0
    #: Longest wall time between two writes (heater command or enable coil) while the
    #: watchdog was armed (a heater on or the relay closed), s: how well it was fed.
    longest_silence: float = 0.0
    #: The same while every heater was held at zero with the relay closed (between
    #: trials: what only the runner's keep-alive feeds), s.
    longest_idle_silence: float = 0.0


class Emulator:
    """A Modbus/TCP server that emulates the rig of a configuration.

    Parameters
    ----------
    config : ModbusConfig
        The register map, limits and watchdog to serve.
    plant : str
        The plant to advance: ``pde``, ``midr:M`` or ``fmu:PATH`` (``--plant``).
    host : str
        Address to bind to; loopback by default.
    port : int, optional
        Port; the configuration's by default, 0 for an ephemeral one (see :attr:`port`).
    time_scale : float
        Plant seconds per wall second (200: a 1200 s trial in 6 s).
    noise : float
        Standard deviation of the Gaussian sensor noise, K (>= 0).
    seed : int
        Seed of the noise.
    faults : sequence of Fault
        Faults to inject.
    sample_time : float
        The rig's T_s, s (for ``slow``, the plant's resolution and the lock-step).
    substeps : int, optional
        Plant steps per sample, 1 to 1000 (on the wall clock a command acts within
        ``sample_time / substeps``). By default one in lock-step (the plant is stepped
        as a simulation steps it); on the wall clock
        :data:`workbench.core.defaults.EMULATOR_SUBSTEPS`, fewer at high time scales so
        that the plant is stepped at most :data:`MAX_STEP_RATE` times per wall second.
    ambient : float
        The lab's ambient temperature, degC.
    log : callable, optional
        Called with a line for every event (watchdog, faults, connections).
    lock_step : bool
        False (the default): the plant runs on the wall clock, scaled by
        ``time_scale``. True: it advances by one sample (``sample_time`` s of plant
        time) per heater write and stands still between writes, so that a run
        compares exactly with its simulation on a loaded machine (see the module
        docstring). The watchdog counts wall seconds in both modes, and
        ``time_scale`` still converts plant seconds to wall seconds for ``slow``.
    """

    def __init__(
        self,
        config: ModbusConfig,
        *,
        plant: str = "pde",
        host: str = "127.0.0.1",
        port: int | None = None,
        time_scale: float = 1.0,
        noise: float = 0.0,
        seed: int = 1,
        faults: Sequence[Fault] = (),
        sample_time: float = 1.0,
        substeps: int | None = None,
        ambient: float = 22.0,
        log: Callable[[str], None] | None = None,
        lock_step: bool = False,
    ) -> None:
        from ..plants import make_plant

        self.config = config
        if not isinstance(host, str) or not host:
            raise OptionError("host", "an address to bind to", host)
        self.host = host
        self._port = config.connection.port if port is None else check_int("port", port, 0, 65535)
        self.time_scale = check_range("time_scale", time_scale, defaults.MIN_TIME_SCALE, 1e6)
        self.noise = check_range("noise", noise, 0.0, math.inf, high_open=True, unit="K")
        self.sample_time = check_range("sample_time", sample_time, 1e-3, 3600.0, unit="s")
        if not isinstance(lock_step, bool | np.bool_):
            raise OptionError("lock_step", "true or false", lock_step)
        self.lock_step = bool(lock_step)
        if substeps is None and self.lock_step:
            substeps = 1
        elif substeps is None:
            rate = self.time_scale / self.sample_time  # samples per wall second
            substeps = max(1, min(defaults.EMULATOR_SUBSTEPS, int(MAX_STEP_RATE / rate)))
        self.substeps = check_int("substeps", substeps, 1, 1000)
        self.ambient_k = check_range("ambient", ambient, -100.0, 200.0, unit="degC") + 273.15
        names = [config.ambient.name, *(s.name for s in config.sensors)]
        self.faults = tuple(faults)
        for f in self.faults:
            if f.signal is not None and f.signal not in names:
                raise OptionError("fault", f"a fault on one of the sensors {', '.join(names)}", f)
        self._log = log or (lambda line: None)
        self._rng = np.random.default_rng(check_int("seed", seed, 0))
        self._dt = self.sample_time / self.substeps
        self.plant = make_plant(plant, sample_time=self._dt)
        info = self.plant.describe()
        heat = [i for i, s in enumerate(info.inputs) if s.kind == "actuator"]
        if len(heat) != config.segments or len(info.outputs) != config.segments:
            raise OptionError(
                "plant",
                f"a plant with {config.segments} heat flows and midpoint sensors, as "
                f"{config.source} maps",
                plant,
            )
        self._heat_index = np.array(heat)
        self._u = np.zeros(len(info.inputs))
        self._y = np.asarray(self.plant.reset(), dtype=float)
        self._n = 0  # plant steps taken
        self._heaters = np.zeros(config.segments)
        self._enabled = config.enable is None
        self._commands = 0
        self._writes = 0
        self._samples = 0  # heater writes that carry Qdot_1: the lock-step's clock
        self._trips = 0
        self._last_write: float | None = None
        self._longest_silence = 0.0
        self._longest_idle = 0.0
        self._trip_wall: float | None = None
        self._triggered: set[int] = set()
        self._frozen: dict[str, float] = {}
        self._fault_start: dict[int, float] = {}
        self._events: list[str] = []
        self._lock = threading.Lock()
        self._origin = time.monotonic()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: Any = None
        self._ready = threading.Event()
        self._stopping: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._bound_port: int | None = None
        self._dropped = False

    # -- time and plant --------------------------------------------------------------
    def plant_time(self) -> float:
        """Plant time since the emulator was made, s (in lock-step: heater writes x T_s)."""
        if self.lock_step:
            return self._samples * self.sample_time
        return (time.monotonic() - self._origin) * self.time_scale

    def _target(self) -> int:
        """The plant steps that should have been taken by now."""
        if self.lock_step:
            return self._samples * self.substeps
        return int(self.plant_time() / self._dt)

    def _watchdog_expiry(self) -> float:
        """Plant time at which the watchdog switches off (inf if nothing is on, and in
        lock-step, whose plant time is not the watchdog's: :meth:`_watchdog_due`)."""
        if self._last_write is None or not self._armed() or self.lock_step:
            return math.inf
        wall = self._last_write + self.config.connection.watchdog
        return (wall - self._origin) * self.time_scale

    def _watchdog_due(self) -> bool:
        """Whether the watchdog's wall time has run out with something on (either clock)."""
        if self._last_write is None or not self._armed():
            return False
        return time.monotonic() - self._last_write >= self.config.connection.watchdog

    def _enabled_relay(self) -> bool:
        return self.config.enable is not None and self._enabled

    def _fed(self, before: tuple[bool, bool]) -> None:
        """A write that feeds the watchdog came now; ``before``: (a heater was on, the relay
        was closed) until it came."""
        now = time.monotonic()
        on, closed = before
        if self._last_write is not None and (on or closed):
            gap = now - self._last_write
            self._longest_silence = max(self._longest_silence, gap)
            if closed and not on:
                self._longest_idle = max(self._longest_idle, gap)
        self._last_write = now

    def _held(self) -> tuple[bool, bool]:
        """(a heater is on, the enable relay is closed)."""
        return bool(np.any(self._heaters)), self._enabled_relay()

    def _armed(self) -> bool:
        return any(self._held())

    def _advance(self) -> None:
        """Step the plant up to now with the heaters held (the watchdog acting on time:
        at its plant step on the wall clock, once the steps due are taken in lock-step)."""
        target = self._target()
        expiry = self._watchdog_expiry()
        while self._n < target:
            t = self._n * self._dt
            if t >= expiry:
                self._trip()
                expiry = math.inf
            on = self._enabled or self.config.enable is None
            self._u[self._heat_index] = self._heaters if on else 0.0
            self._y = np.asarray(self.plant.step(self._u), dtype=float)
            self._n += 1
        if self._watchdog_due():
            self._trip()

    def _trip(self) -> None:
        self._heaters[:] = 0.0
        if self.config.enable is not None:
            self._enabled = False
        self._trips += 1
        self._trip_wall = time.monotonic()
        waited = self._trip_wall - (self._last_write or self._trip_wall)
        self._event(
            f"watchdog: no heater command for {waited:.2f} s (limit "
            f"{self.config.connection.watchdog:g} s): every heater off"
        )

    def _event(self, line: str) -> None:
        self._events.append(line)
        self._log(line)

    def _active(self, kind: str, signal: str | None = None) -> Fault | None:
        for i, f in enumerate(self.faults):
            if f.kind == kind and f.signal == signal and self._commands >= f.sample:
                if i not in self._triggered:
                    self._triggered.add(i)
                    self._fault_start[i] = self.plant_time()
                    self._event(
                        f"fault {f.kind}{':' + f.signal if f.signal else ''} "
                        f"from heater command {self._commands}"
                    )
                return f
        return None

    # -- values on the wire ------------------------------------------------------------------
    def _sensor_si(self, sig: SignalMap) -> float:
        """The reading of a sensor, K absolute, with noise and faults."""
        if sig.name == "theta_a":
            value = self.ambient_k
        else:
            i = int(sig.name.rsplit("_", 1)[1]) - 1
            value = self.ambient_k + float(self._y[i])
            f = self._active("overtemp")
            if f is not None:
                rate = 0.5 if f.value is None else f.value
                start = self._fault_start[self.faults.index(f)]
                value += rate * max(self.plant_time() - start, 0.0)
        if self.noise:
            value += float(self._rng.normal(0.0, self.noise))
        if self._active("freeze", sig.name) is not None:
            value = self._frozen.setdefault(sig.name, value)
        if self._active("nan", sig.name) is not None:
            value = math.nan
        f = self._active("range", sig.name)
        if f is not None:
            v = f.value if f.value is not None else sig.high + (sig.high - sig.low)
            value = sig.factor * v + sig.si_offset
        return value

    def _fill(self, table: str, start: int, address: int, count: int, regs: list[int]) -> None:
        """Put the current values of the signals in ``[address, address + count)`` in ``regs``."""
        sigs: list[SignalMap] = []
        if table == "input" or table == "holding":
            sigs += [
                s for s in (self.config.ambient, *self.config.sensors) if s.register.table == table
            ]
        if table == "holding":
            sigs += list(self.config.actuators)
        for s in sigs:
            r = s.register
            if r.address + r.count <= address or r.address >= address + count:
                continue
            if s.name.startswith("Qdot_"):
                si = float(self._heaters[int(s.name.split("_")[1]) - 1])
            else:
                si = self._sensor_si(s)
            words = encode(r, s.si_to_raw(si))
            for j, w in enumerate(words):
                k = r.address + j - start
                if 0 <= k < len(regs):
                    regs[k] = w

    def _write(self, address: int, start: int, regs: list[int], values: list[int]):
        """Take a heater command; return an exception code to refuse it."""
        from pymodbus.constants import ExcCodes

        new = self._heaters.copy()
        touched = []
        for i, s in enumerate(self.config.actuators):
            r = s.register
            if r.address + r.count <= address or r.address >= address + len(values):
                continue
            words = encode(r, s.si_to_raw(float(self._heaters[i])))
            for j in range(r.count):
                a = r.address + j - address
                if 0 <= a < len(values):
                    words[j] = int(values[a])
            value = s.scale * decode(r, words) + s.offset  # in the signal's unit
            if not (math.isfinite(value) and s.low <= value <= s.high):
                self._event(
                    f"refused {s.name} = {value:g} {s.unit}: outside [{s.low:g}, {s.high:g}]"
                )
                return ExcCodes.ILLEGAL_VALUE
            new[i] = s.factor * value + s.si_offset
            touched.append(i)
        if not touched:
            return None
        if self._active("refuse-all") is not None:
            return ExcCodes.DEVICE_FAILURE
        if self._active("refuse") is not None and np.any(new[touched] != 0.0):
            return ExcCodes.DEVICE_FAILURE
        before = self._held()
        refresh = not np.any(new) and not before[0]  # zero over zero: feeds, not counted
        self._heaters = new
        self._fed(before)
        self._writes += 1
        self._samples += int(0 in touched)
        if 0 in touched and not refresh:
            self._commands += 1
            for i, f in enumerate(self.faults):
                if f.kind == "drop" and self._commands >= f.sample and i not in self._triggered:
                    self._triggered.add(i)
                    assert self._loop is not None
                    self._loop.call_soon(self._drop)
        return None

    def _drop(self) -> None:
        self._event(f"fault drop at heater command {self._commands}: connection dropped")
        self._dropped = True
        if self._server is not None:
            self._server.close()

    async def _action(self, fc, start, address, count, regs, values):
        """pymodbus's hook on every request (reads fill, writes take commands)."""
        from pymodbus.constants import ExcCodes

        with self._lock:
            if self._dropped:
                return ExcCodes.GATEWAY_NO_RESPONSE
            self._advance()
            slow = self._active("slow")
            result = None
            if fc in _FC_READ_REGS:
                self._fill("input" if fc == 4 else "holding", start, address, count, regs)
            elif fc in _FC_WRITE_REGS and values is not None:
                if any(
                    s.register.table == "holding"
                    and address <= s.register.address < address + len(values)
                    for s in (self.config.ambient, *self.config.sensors)
                ):
                    result = ExcCodes.ILLEGAL_ADDRESS  # a sensor is read-only
                else:
                    result = self._write(address, start, regs, list(values))
            elif fc in (1, 5, 15) and self.config.enable is not None:
                result = self._coil(fc, start, address, count, regs, values)
        if slow is not None and not (fc in (5, 6) and values is None):
            # once per request (a single write's read-back of its own value is not another)
            await asyncio.sleep(
                (2.0 if slow.value is None else slow.value) * self.sample_time / self.time_scale
            )
        return result

    def _coil(self, fc, start, address, count, regs, values):
        from pymodbus.constants import ExcCodes
        from pymodbus.simulator.simutils import SimUtils

        assert self.config.enable is not None
        en = self.config.enable.address
        if fc in _FC_COILS_WRITE and values is not None:
            if address <= en < address + len(values):
                if self._active("refuse-all") is not None:
                    return ExcCodes.DEVICE_FAILURE
                before = self._held()
                self._enabled = bool(values[en - address])
                self._fed(before)
            return None
        offset = address // 16 - start
        bits = SimUtils.registersToBits(regs[offset : offset + count])
        idx = en - 16 * (address // 16)
        if 0 <= idx < len(bits):
            bits[idx] = self._enabled
            regs[offset : offset + count] = SimUtils.bitsToRegisters(bits)
        return None

    # -- serving ---------------------------------------------------------------------
    def _device(self):
        from pymodbus.simulator import DataType, SimData, SimDevice

        def block(table: str) -> list:
            sigs = [
                s
                for s in (self.config.ambient, *self.config.sensors, *self.config.actuators)
                if s.register.table == table
            ]
            out = [
                SimData(s.register.address, count=s.register.count, datatype=DataType.REGISTERS)
                for s in sigs
            ]
            return out or [SimData(0, count=1, datatype=DataType.INVALID)]

        # bit blocks must be BITS; an unused one is a single coil nobody maps
        # (pymodbus serves whole 16-bit groups of bits, so the enable coil's group reads)
        coils = [SimData(0, values=False, datatype=DataType.BITS)]
        if self.config.enable is not None:
            coils = [SimData(self.config.enable.address, values=False, datatype=DataType.BITS)]
        discrete = [SimData(0, values=False, datatype=DataType.BITS)]
        return SimDevice(
            id=self.config.connection.device_id,
            simdata=(coils, discrete, block("holding"), block("input")),
            action=self._action,
        )

    async def _main(self) -> None:
        from pymodbus.server import ModbusTcpServer

        self._stopping = asyncio.Event()
        self._loop = asyncio.get_running_loop()
        try:
            self._server = ModbusTcpServer(self._device(), address=(self.host, self._port))
            await self._server.serve_forever(background=True)
            sock = self._server.transport.sockets[0]
            self._bound_port = int(sock.getsockname()[1])
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            while not self._stopping.is_set():
                with self._lock:
                    self._advance()
                try:
                    await asyncio.wait_for(self._stopping.wait(), TICK)
                except TimeoutError:
                    pass
        finally:
            self._server.close()

    def start(self, timeout: float = 10.0) -> int:
        """Start serving in a background thread; return the port it listens on.

        Raises
        ------
        RunFailure
            If it cannot listen (port taken, address not local) within ``timeout`` s.
        """
        from ..core.errors import RunFailure

        if self._thread is not None:
            raise RuntimeError("the emulator is already started")
        self._thread = threading.Thread(
            target=asyncio.run, args=(self._main(),), daemon=True, name="workbench-rig-emulator"
        )
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RunFailure(f"rig emulator: not listening after {timeout:g} s")
        if self._error is not None:
            exc = self._error
            self.stop()
            raise RunFailure(f"rig emulator: cannot listen on {self.host}:{self._port} ({exc})")
        assert self._bound_port is not None
        return self._bound_port

    @property
    def port(self) -> int:
        """The port it listens on (after :meth:`start`)."""
        if self._bound_port is None:
            raise RuntimeError("the emulator is not started")
        return self._bound_port

    def stop(self, timeout: float = 10.0) -> None:
        """Stop serving and join the thread (bounded by ``timeout`` s). Idempotent."""
        if self._thread is None:
            return
        loop, stopping = self._loop, self._stopping
        if loop is not None and stopping is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(stopping.set)
            except RuntimeError:
                pass
        self._thread.join(timeout)
        self._thread = None

    def state(self) -> EmulatorState:
        """A snapshot of what the emulator holds now (after advancing to now)."""
        with self._lock:
            self._advance()
            return EmulatorState(
                time=self._n * self._dt,
                heaters=self._heaters.copy(),
                enabled=self._enabled,
                commands=self._commands,
                writes=self._writes,
                watchdog_trips=self._trips,
                last_write_wall=self._last_write,
                watchdog_trip_wall=self._trip_wall,
                outputs=self._y.copy(),
                events=list(self._events),
                longest_silence=self._longest_silence,
                longest_idle_silence=self._longest_idle,
            )

    def __enter__(self) -> Emulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _print(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
