"""The rig behind a Modbus/TCP I/O module, as a plant (pymodbus's sync client).

:class:`ModbusRigPlant` implements :class:`~workbench.core.protocols.Plant`
and the capabilities ``Connectable``, ``RealTime``, ``Checkable`` and ``KeepAlive``:

* Built unconnected: building it checks the configuration against the sample
  time (a sample and one request's every attempt must be shorter than the
  watchdog); :meth:`connect` opens the
  connection, reads the sensors, captures the ambient temperature that the
  outputs are relative to, and commands every heater to zero (confirmed).
* :meth:`step_timed`: call ``k`` of a trial writes the heat flows at once
  (each checked against its range first: :class:`~workbench.core.errors.ImplausibleValue`,
  never a clip), waits for the absolute deadline ``t0 + k T_s`` on the
  plant's clock (:class:`~workbench.core.clock.Pacer`), reads every sensor and the
  heat flows back, and checks every reading against its plausible range.
* A failed request is retried (reconnecting if the connection was lost) at
  most ``retries`` times, each waiting at most ``timeout`` for its reply (a
  retry past the sample's deadline makes the sample late: the runner's
  missed-deadline interlock counts it); then
  :class:`~workbench.core.errors.PlantTimeout` (no reply in time) or
  :class:`~workbench.core.errors.CommunicationError` (connection lost, request refused).
* With an enable relay configured, every sample also checks that it is still
  closed (a device whose watchdog tripped opens it: the heaters would do nothing
  while their registers still hold the commands).
* :meth:`keep_alive` (the runner's feeder thread, whenever the control loop
  is not writing) rewrites the zero heater command and the enable coil when
  nothing has been written for half of :attr:`~ModbusRigPlant.keep_alive_interval`,
  after checking that the enable relay is still closed; it never rewrites a
  non-zero command (a control loop that stops writing must let the watchdog
  switch off). Every request of the plant holds one lock, so a keep-alive and
  the loop's requests never interleave on the connection.
* :meth:`stop` commands zero to every heater and confirms it by reading it
  back (and opens the enable relay), then closes; a failure to switch off is
  raised after everything has been tried, never swallowed. Nothing is sent
  after it (a keep-alive then does nothing).
"""

from __future__ import annotations

import logging
import math
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...core import defaults
from ...core.clock import Clock, Pacer
from ...core.errors import (
    CommunicationError,
    ImplausibleValue,
    OptionError,
    PlantTimeout,
    WorkbenchError,
)
from ...core.protocols import PlantInfo, Sample, Signal
from .codec import decode, encode
from .config import ModbusConfig, SignalMap

__all__ = ["ModbusRigPlant", "read_plan"]

# pymodbus logs every failed connect at ERROR; the plant turns failures into its
# own one-line errors, so keep pymodbus from printing through logging's last resort.
logging.getLogger("pymodbus").addHandler(logging.NullHandler())

#: Most registers one read request may carry (Modbus: 125).
MAX_READ = 125
#: Most registers one write request may carry (Modbus: 123).
MAX_WRITE = 123


def read_plan(signals: Sequence[SignalMap]) -> list[tuple[str, int, int]]:
    """Contiguous runs of registers to read: (table, first address, count).

    Signals in adjacent registers of one table are read in one request (up to
    :data:`MAX_READ` registers); a gap starts a new request, so no unmapped
    address is ever asked for.
    """
    spans = sorted((s.register.table, s.register.address, s.register.count) for s in signals)
    plan: list[list[Any]] = []
    for table, address, count in spans:
        if (
            plan
            and plan[-1][0] == table
            and plan[-1][1] + plan[-1][2] == address
            and (plan[-1][2] + count <= MAX_READ)
        ):
            plan[-1][2] += count
        else:
            plan.append([table, address, count])
    return [(t, a, c) for t, a, c in plan]


class _Refused(WorkbenchError):
    """The device answered with a Modbus exception code."""

    def __init__(self, code: int) -> None:
        self.code = code


_CODES = {
    1: "illegal function",
    2: "illegal address",
    3: "illegal value",
    4: "device failure",
    5: "acknowledge",
    6: "device busy",
    10: "gateway path unavailable",
    11: "gateway target did not respond",
}


class ModbusRigPlant:
    """A rig reached over Modbus/TCP.

    Parameters
    ----------
    config : ModbusConfig
        The checked configuration.
    sample_time : float
        T_s, s on ``clock``.
    clock : Clock
        What the plant paces itself on (wall time; a ScaledClock for an emulator).
    name : str
        Label, ``rig:modbus`` by default.
    client_factory : callable, optional
        Makes the pymodbus client (tests, the benchmark); ``ModbusTcpClient`` by default.

    Raises
    ------
    OptionError
        ``sample_time``, if a sample (in wall time) and one request's every attempt
        (``(retries + 1) timeout``) are not shorter than the watchdog together.
    """

    def __init__(
        self,
        config: ModbusConfig,
        *,
        sample_time: float,
        clock: Clock,
        name: str = "rig:modbus",
        client_factory: Callable[..., Any] | None = None,
    ) -> None:
        self.config = config
        self.clock = clock
        self.name = name
        self.sample_time = float(sample_time)
        scale = float(getattr(clock, "scale", 1.0))
        self._wall_per_plant = 1.0 / scale if scale > 0 else 1.0
        wall_ts = self.sample_time * self._wall_per_plant
        self._wall_sample = wall_ts
        conn = config.connection
        if not wall_ts + conn.patience < conn.watchdog:
            # a sample whose heater command is retried to its last attempt must still
            # come before the device's watchdog switches the heaters off
            raise OptionError(
                "sample_time",
                f"shorter than the watchdog of {config.source} less one request's "
                f"attempts ({conn.watchdog:g} - {conn.retries + 1} x {conn.timeout:g} = "
                f"{conn.watchdog - conn.patience:g} s of wall time; a sample is {wall_ts:g} s)",
                sample_time,
            )
        self._factory = client_factory
        self._client: Any = None
        self._connected = False
        self._heaters_unconfirmed = False  # a command may be on that was not confirmed off
        self._ambient_k: float | None = None
        self._pacer = Pacer(clock, self.sample_time)
        self._k = 0
        self._sensor_plan = read_plan([config.ambient, *config.sensors])
        self._actuator_plan = read_plan(list(config.actuators))
        self._last_rtt: float | None = None
        self._stale: dict[str, tuple[tuple[int, ...], int]] = {}  # sensor -> (words, repeats)
        self._words: dict[tuple[str, int], int] = {}
        self._lock = threading.RLock()  # every request: the loop's and the keep-alive's
        self._command = np.zeros(config.segments)  # the heater command last sent (W)
        self._last_write: float | None = None  # time.monotonic() of the last heater write
        self.keep_alives = 0  # keep-alives that wrote to the device
        self.keep_alive_misses = 0  # keep-alives whose request failed (tried again)
        watchdog = config.connection.watchdog
        self.keep_alive_interval = min(
            max(wall_ts, defaults.KEEP_ALIVE_MIN_INTERVAL),
            watchdog / defaults.KEEP_ALIVE_PER_WATCHDOG,
        )
        """Longest time without a write to the device, s of wall time: one T_s (but not
        below :data:`~workbench.defaults.KEEP_ALIVE_MIN_INTERVAL`), and at most a
        :data:`~workbench.defaults.KEEP_ALIVE_PER_WATCHDOG`-th of the watchdog."""

    # -- description --------------------------------------------------------------
    def describe(self) -> PlantInfo:
        """Name, sample time, signals with their ranges (SI), register map in ``details``.

        The outputs' plausible ranges are relative to the ambient captured at
        :meth:`connect` (unbounded before).
        """
        c = self.config
        inputs = tuple(
            Signal(a.name, "W", "actuator", min(a.low_si, a.high_si), max(a.low_si, a.high_si))
            for a in c.actuators
        ) + (Signal("theta_a", "K", "environment"),)
        ref = self._ambient_k
        outputs = tuple(
            Signal(
                s.name,
                "K",
                "sensor",
                (min(s.low_si, s.high_si) - ref) if ref is not None else -math.inf,
                (max(s.low_si, s.high_si) - ref) if ref is not None else math.inf,
            )
            for s in c.sensors
        )
        details: dict[str, object] = {
            "driver": "modbus",
            "config": c.source,
            "host": c.connection.host,
            "port": c.connection.port,
            "device_id": c.connection.device_id,
            "watchdog_s": c.connection.watchdog,
            "timeout_s": c.connection.timeout,
            "retries": c.connection.retries,
            "ambient_at_connect_K": ref,
            "registers": {
                s.name: f"{s.register.table} {s.register.address} {s.register.dtype} "
                f"x{s.scale:g}{s.offset:+g} {s.unit}"
                for s in (c.ambient, *c.sensors, *c.actuators)
            },
        }
        return PlantInfo(self.name, self.sample_time, inputs, outputs, details, simulated=False)

    # -- requests with retries -------------------------------------------------------------
    def _new_client(self) -> Any:
        from pymodbus.client import ModbusTcpClient

        conn = self.config.connection
        factory = self._factory or ModbusTcpClient
        return factory(conn.host, port=conn.port, timeout=conn.timeout, retries=0)

    def _request(self, what: str, call: Callable[[Any], Any], deadline: float | None) -> Any:
        """Run one request with the configured retries; ``deadline`` (plant clock): the
        sample's, None outside a trial.

        Each attempt waits at most ``timeout`` (wall seconds) for its reply; a
        lost connection is reopened. Every retry is made, even past the deadline:
        a reply (or a retry) after it makes the sample late, which the runner's
        missed-deadline interlock counts and bounds, rather than ending the run at
        the first reply that one stall of the machine delayed past the timeout
        (at an emulator's time-scale a sample can be shorter than the timeout).
        """
        from pymodbus.exceptions import ConnectionException, ModbusException

        conn = self.config.connection
        attempts = conn.retries + 1
        last: str = "no attempt"
        timed_out = False
        tries = 0
        for _ in range(attempts):
            timeout = conn.timeout
            if self._client is None:
                self._client = self._new_client()
            client = self._client
            tries += 1
            client.comm_params.timeout_connect = timeout
            transaction = getattr(client, "transaction", None)
            if transaction is not None:  # pymodbus keeps a copy of the parameters there
                transaction.comm_params.timeout_connect = timeout
            if not client.connected and not client.connect():
                last, timed_out = f"cannot connect to {conn.host}:{conn.port}", False
                client.close()
                continue
            try:
                reply = call(client)
            except ConnectionException as exc:
                last, timed_out = f"connection lost ({_short(exc)})", False
                client.close()
                continue
            except ModbusException as exc:
                # pymodbus's sync client: no (complete) reply within the timeout
                last, timed_out = f"no reply within {timeout:.3g} s ({_short(exc)})", True
                client.close()  # a late reply must not be taken for the next one's
                continue
            except OSError as exc:
                last, timed_out = f"connection lost ({_short(exc)})", False
                client.close()
                continue
            if reply.isError():
                code = int(getattr(reply, "exception_code", 0) or 0)
                if code == 6:  # device busy: worth another try
                    last, timed_out = "device busy", False
                    continue
                raise CommunicationError(
                    self.name,
                    f"the device refused {what} (Modbus exception {code}: "
                    f"{_CODES.get(code, 'unknown')})",
                    self._sample(),
                )
            return reply
        late = deadline is not None and self.clock.now() >= deadline
        within = " (past the sample's deadline)" if late else ""
        cls = PlantTimeout if timed_out else CommunicationError
        raise cls(
            self.name,
            f"{what} failed after {tries} attempt{'s' if tries != 1 else ''}{within}: {last}",
            self._sample(),
        )

    def _sample(self) -> int | None:
        return self._k if self._k > 0 else None

    def _read_registers(self, deadline: float | None) -> dict[tuple[str, int], int]:
        dev = self.config.connection.device_id
        words: dict[tuple[str, int], int] = {}
        for table, address, count in self._sensor_plan + self._actuator_plan:
            if table == "input":

                def call(c: Any, a: int = address, n: int = count) -> Any:
                    return c.read_input_registers(a, count=n, device_id=dev)
            else:

                def call(c: Any, a: int = address, n: int = count) -> Any:
                    return c.read_holding_registers(a, count=n, device_id=dev)

            reply = self._request(
                f"the read of {table} registers {address}..{address + count - 1}", call, deadline
            )
            regs = list(reply.registers)
            if len(regs) < count:
                raise CommunicationError(
                    self.name,
                    f"short reply: {len(regs)} of {count} {table} registers",
                    self._sample(),
                )
            for j in range(count):
                words[(table, address + j)] = int(regs[j])
        return words

    def _check_stale(self, heating: bool) -> None:
        """A sensor whose registers read the same for ``stale_samples`` heated samples is frozen."""
        for s in (self.config.ambient, *self.config.sensors):
            if not s.stale_samples:
                continue
            r = s.register
            words = tuple(self._words[(r.table, a)] for a in r.span)
            prev, n = self._stale.get(s.name, ((), 0))
            n = n + 1 if words == prev else 1
            if not heating:
                n = min(n, 1)  # a rod left alone may well hold its temperature
            self._stale[s.name] = (words, n)
            if n >= s.stale_samples:
                raise ImplausibleValue(
                    self.name,
                    f"sensor {s.name} frozen: the same reading for {n} samples while heating "
                    f"(stale_samples = {s.stale_samples} in {self.config.source})",
                    self._sample(),
                )

    @staticmethod
    def _value(sig: SignalMap, words: dict[tuple[str, int], int]) -> float:
        r = sig.register
        return sig.raw_to_si(decode(r, [words[(r.table, a)] for a in r.span]))

    def _read_all(self, deadline: float | None) -> tuple[float, np.ndarray, np.ndarray]:
        """(ambient K absolute, sensors K absolute, heat flows read back W), each checked."""
        words = self._read_registers(deadline)
        self._words = words
        c = self.config
        amb = self._value(c.ambient, words)
        mids = np.array([self._value(s, words) for s in c.sensors])
        heat = np.array([self._value(a, words) for a in c.actuators])
        for sig, v in zip((c.ambient, *c.sensors), (amb, *mids.tolist()), strict=True):
            lo, hi = sorted((sig.low, sig.high))
            shown = sig.from_si(v)
            if not (math.isfinite(v) and lo <= shown <= hi):
                raise ImplausibleValue(
                    self.name,
                    f"sensor {sig.name} reads {shown:g} {sig.unit}, outside its plausible range "
                    f"[{lo:g}, {hi:g}] {sig.unit} ({c.source})",
                    self._sample(),
                )
        return amb, mids, heat

    def _write_heaters(self, q: np.ndarray, deadline: float | None) -> None:
        dev = self.config.connection.device_id
        self._command = np.array(q, dtype=float)
        self._heaters_unconfirmed = True  # until all_off reads zero back
        words: dict[int, int] = {}
        for a, v in zip(self.config.actuators, q.tolist(), strict=True):
            for j, w in enumerate(encode(a.register, a.si_to_raw(v))):
                words[a.register.address + j] = w
        for _, address, count in self._actuator_plan:
            for start in range(address, address + count, MAX_WRITE):
                n = min(MAX_WRITE, address + count - start)
                values = [words[start + j] for j in range(n)]

                def call(c: Any, s: int = start, vals: list[int] = values) -> Any:
                    return c.write_registers(s, vals, device_id=dev)

                self._request(
                    f"the heater command (holding registers {start}..{start + n - 1})",
                    call,
                    deadline,
                )
        self._last_write = time.monotonic()

    def _write_enable(self, on: bool, deadline: float | None) -> None:
        en = self.config.enable
        if en is None:
            return
        dev = self.config.connection.device_id

        def call(c: Any) -> Any:
            return c.write_coil(en.address, on, device_id=dev)

        self._request(
            f"the {'closing' if on else 'opening'} of the enable relay (coil {en.address})",
            call,
            deadline,
        )

    def _read_enable(self, deadline: float | None = None) -> bool | None:
        en = self.config.enable
        if en is None:
            return None
        dev = self.config.connection.device_id
        reply = self._request(
            f"the read of the enable relay (coil {en.address})",
            lambda c: c.read_coils(en.address, count=1, device_id=dev),
            deadline,
        )
        return bool(reply.bits[0])

    def _check_enabled(self, deadline: float | None) -> None:
        """The enable relay must still be closed: open, the heaters do nothing (a watchdog)."""
        if self.config.enable is not None and self._read_enable(deadline) is False:
            raise CommunicationError(
                self.name,
                f"the enable relay (coil {self.config.enable.address}) opened by itself: the "
                f"heaters are unpowered (the device's watchdog of "
                f"{self.config.connection.watchdog:g} s tripped?)",
                self._sample(),
            )

    def _check_command(self, inputs: np.ndarray) -> np.ndarray:
        u = np.asarray(inputs, dtype=float).reshape(-1)
        S = self.config.segments
        if u.shape[0] not in (S, S + 1):
            raise ValueError(
                f"{self.name}: expected {S + 1} inputs (Qdot_1..Qdot_{S}, theta_a), "
                f"got {u.shape[0]}"
            )
        q = u[:S]
        for a, v in zip(self.config.actuators, q.tolist(), strict=True):
            lo, hi = sorted((a.low_si, a.high_si))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ImplausibleValue(
                    self.name,
                    f"command {a.name} = {v:g} W outside its range [{lo:g}, {hi:g}] W "
                    f"({self.config.source})",
                    self._sample(),
                )
        return q

    def _require(self) -> None:
        if not self._connected:
            raise CommunicationError(self.name, "not connected (connect() first)")

    # -- Connectable ---------------------------------------------------------------
    def connect(self) -> None:
        """Connect, capture the ambient temperature, command every heater to zero (confirmed)."""
        with self._lock:
            if self._connected:
                return
            try:
                amb, _, _ = self._read_all(None)
                self._ambient_k = amb
                self._connected = True
                self.all_off()
                self._write_enable(True, None)
            except BaseException:
                self._connected = False
                self._close_client()
                raise

    # -- RealTime ----------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Start a trial: t0 is now; return the outputs (K relative to the ambient at connect)."""
        with self._lock:
            self._require()
            self._pacer.start()
            self._k = 0
            self._stale.clear()
            _, mids, _ = self._read_all(None)
            return mids - float(self._ambient_k)  # type: ignore[arg-type]

    def step_timed(self, inputs: np.ndarray) -> Sample:
        """Write the heat flows at once, wait for ``t0 + k T_s``, read the sensors."""
        self._require()
        q = self._check_command(inputs)
        self._k += 1
        deadline = self._pacer.deadline(self._k)
        with self._lock:  # not held while waiting: a keep-alive may come in between
            self._require()
            self._write_heaters(q, deadline)
        elapsed, late = self._pacer.wait(self._k)
        end = self._pacer.deadline(self._k + 1)  # the reads may take until the next sample
        t_read = self.clock.now()
        with self._lock:
            self._require()
            amb, mids, heat = self._read_all(end)
            self._check_enabled(end)
        self._check_stale(bool(np.any(q != 0.0)))
        ref = float(self._ambient_k)  # type: ignore[arg-type]
        return Sample(
            outputs=mids - ref,
            time=t_read - self._pacer.t0,
            late=late,
            applied=np.append(heat, amb - ref),
            ambient=amb - ref,
        )

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """:meth:`step_timed`'s outputs (the Plant protocol)."""
        return self.step_timed(inputs).outputs

    def ambient(self) -> float:
        """The ambient sensor now, K relative to the ambient captured at connect."""
        with self._lock:
            self._require()
            amb, _, _ = self._read_all(None)
            return amb - float(self._ambient_k)  # type: ignore[arg-type]

    def all_off(self) -> np.ndarray:
        """Command zero to every heater and confirm it by reading back; return the read-back (W).

        A value within half a register step of zero is zero (returned as 0.0).

        Raises
        ------
        CommunicationError
            If zero cannot be commanded or confirmed.
        """
        S = self.config.segments
        try:
            with self._lock:
                self._write_heaters(np.zeros(S), None)
                words = self._read_registers(None)
        except (CommunicationError, PlantTimeout) as exc:
            inner = _inner(exc, self.name)  # a switch-off is at no sample
            raise CommunicationError(self.name, f"heaters not confirmed off: {inner}") from None
        back = np.array([self._value(a, words) for a in self.config.actuators])
        on = [
            f"{a.name} reads {v:g} W"
            for a, v in zip(self.config.actuators, back.tolist(), strict=True)
            if not (math.isfinite(v) and abs(v) <= 0.5 * a.resolution_si + 1e-12)
        ]
        if on:
            raise CommunicationError(self.name, f"heaters not confirmed off: {', '.join(on)}")
        self._heaters_unconfirmed = False
        return np.zeros(S)

    # -- Plant ---------------------------------------------------------------------------
    def stop(self, success: bool = True) -> None:
        """Every heater to zero (confirmed), the enable relay open, the connection closed.

        Idempotent. A failure to switch off is raised after the rest has been
        tried; a second call tries again (reconnecting).
        """
        with self._lock:  # a keep-alive in flight ends first; none is sent after
            if not self._connected and not self._heaters_unconfirmed:
                self._close_client()
                return
            error: BaseException | None = None
            try:
                self.all_off()
            except BaseException as exc:  # noqa: BLE001 - re-raised below, after the rest
                error = exc
            try:
                self._write_enable(False, None)
            except BaseException as exc:  # noqa: BLE001
                error = error or exc
            self._connected = False
            self._close_client()
        if error is not None:
            raise error

    # -- KeepAlive -------------------------------------------------------------------------
    def keep_alive(self) -> bool:
        """Feed the device's watchdog: rewrite the zero heater command and the enable coil.

        Called by the runner's feeder thread (:class:`~workbench.runner.keepalive.Feeder`)
        while the control loop is not writing. Writes only when connected, when
        the command in force is zero (every heater off: a non-zero command is
        never rewritten, the control loop must send it every sample) and when
        nothing was written for half of :attr:`keep_alive_interval`; checks
        first that the enable relay is still closed.

        Returns
        -------
        bool
            Whether it wrote.

        A request that fails (after its retries) is tried again at the next
        keep-alive, until the device has gone half its watchdog without a write.

        Raises
        ------
        CommunicationError
            The enable relay was found open (the device's watchdog tripped), or no
            keep-alive reached the device for half its watchdog.
        """
        if not self._lock.acquire(timeout=self.keep_alive_interval):
            return False  # the loop is at the device right now: that feeds it
        try:
            if not self._connected or np.any(self._command != 0.0):
                return False
            last = self._last_write
            if last is not None and time.monotonic() - last < 0.5 * self.keep_alive_interval:
                return False
            try:
                closed = self._read_enable(None)
                if closed is not False:
                    unconfirmed = self._heaters_unconfirmed
                    try:  # zero over zero turns nothing on: the confirmation stands
                        self._write_heaters(self._command, None)
                    finally:
                        self._heaters_unconfirmed = unconfirmed
                    self._write_enable(True, None)
            except (CommunicationError, PlantTimeout) as exc:
                return self._keep_alive_missed(exc)
            if closed is False:
                en = self.config.enable
                raise CommunicationError(
                    self.name,
                    f"the enable relay (coil {en.address if en else '?'}) opened by itself "
                    f"while the heaters were off: the device's watchdog of "
                    f"{self.config.connection.watchdog:g} s tripped although it was fed every "
                    f"{self.keep_alive_interval:.3g} s or less",
                )
            self.keep_alives += 1
            return True
        finally:
            self._lock.release()

    def _keep_alive_missed(self, exc: BaseException) -> bool:
        """A keep-alive whose request failed: tried again at the next one, unless the
        device has gone half its watchdog without a write (then the run must stop)."""
        watchdog = self.config.connection.watchdog
        quiet = time.monotonic() - (self._last_write or 0.0)
        inner = _inner(exc, self.name)
        if quiet < 0.5 * watchdog:
            self.keep_alive_misses += 1
            return False
        raise CommunicationError(
            self.name,
            f"no keep-alive reached the device for {quiet:.2g} s (half its watchdog of "
            f"{watchdog:g} s) while the heaters were off: {inner}",
        ) from None

    def _close_client(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            finally:
                self._client = None

    # -- Checkable ------------------------------------------------------------------------
    def check(self, repeats: int = 20) -> dict[str, object]:
        """Read every sensor, check the map, write zero to every heater; heat nothing.

        Connects for the check if not connected (and closes again). The round
        trip is one sample's requests: the heater write (of zeros) and the reads.

        Returns
        -------
        dict
            ``sensors`` (value in its unit, plausible range), ``actuators`` (read-back, W,
            range), ``enable``, ``round_trip_s`` (median and max over ``repeats``), ``requests``
            per sample, ``ambient_K``.
        """
        with self._lock:
            return self._check(repeats)

    def _check(self, repeats: int) -> dict[str, object]:
        was = self._connected
        self.connect()
        try:
            amb, mids, heat = self._read_all(None)
            c = self.config
            sensors = {}
            for sig, v in zip((c.ambient, *c.sensors), (amb, *mids.tolist()), strict=True):
                sensors[sig.name] = {
                    "value": sig.from_si(v),
                    "unit": sig.unit,
                    "kelvin": v,
                    "range": [sig.low, sig.high],
                    "register": f"{sig.register.table} {sig.register.address} "
                    f"({sig.register.dtype})",
                }
            times = []
            zeros = np.zeros(c.segments)
            for _ in range(max(int(repeats), 1)):
                t = time.perf_counter()
                self._write_heaters(zeros, None)
                self._read_all(None)
                times.append(time.perf_counter() - t)
            back = self.all_off()
            actuators = {
                a.name: {
                    "read_back_W": float(v),
                    "range_W": sorted([a.low_si, a.high_si]),
                    "register": f"{a.register.table} {a.register.address} ({a.register.dtype})",
                    "unit": a.unit,
                }
                for a, v in zip(c.actuators, back.tolist(), strict=True)
            }
            return {
                "config": c.source,
                "device": f"{c.connection.host}:{c.connection.port} unit {c.connection.device_id}",
                "ambient_K": amb,
                "sensors": sensors,
                "actuators": actuators,
                "enable": self._read_enable(),
                "requests_per_sample": 1 + len(self._sensor_plan) + len(self._actuator_plan),
                "round_trip_s": {"median": statistics.median(times), "max": max(times)},
                "heated": False,
                "read_back_before_W": heat.tolist(),
            }
        finally:
            if not was:
                self.stop()


def _inner(exc: BaseException, plant: str) -> str:
    """The message of a plant fault without the plant's name and the sample it names."""
    text = " ".join(str(exc).split()).removeprefix(f"{plant}: ")
    return text.removesuffix(f" at sample {getattr(exc, 'sample', None)}")


def _short(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200]
