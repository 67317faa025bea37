"""The configuration of a Modbus/TCP rig: connection, register map, units and limits.

A rig configuration (TOML) says where the I/O module is and which register
carries which workbench signal, in which data type, word order, scale and
unit, and within which limits::

    [connection]
    host = "io-module.lab"  # the I/O module or PLC (its address on the lab network)
    port = 502
    device_id = 1           # the Modbus unit id
    timeout = 0.2           # s, per request
    retries = 2             # per request (a retry past the deadline: the sample late)
    watchdog = 5.0          # s: with no write for this long the device turns every heater off

    [sensors.theta_mid_1]   # theta_a and theta_mid_1 .. theta_mid_S
    table = "input"         # input or holding registers
    address = 1             # from 0, as on the wire
    type = "int16"          # int16, uint16, int32, uint32, float32, float64
    word_order = "big"      # of a 32/64-bit value: "big" (high word first) or "little"
    scale = 0.01            # value = scale * raw + offset, in `unit`
    offset = 0.0
    unit = "degC"           # degC or K
    low = -20.0             # plausible range, in `unit`
    high = 100.0
    stale_samples = 300     # optional: the same reading for 300 samples while heating = frozen

    [actuators.Qdot_1]      # Qdot_1 .. Qdot_S, holding registers
    table = "holding"
    address = 0
    type = "int16"
    scale = 0.01
    unit = "%"              # W, mW, kW, or % of full_scale
    full_scale = 40.0       # W at 100 %
    low = -100.0            # the command range, in `unit` (zero inside it)
    high = 100.0

    [enable]                # optional: the coil of the relay that powers the Peltier drivers
    table = "coil"
    address = 0

Units go through the same table as the FMU map files
(:mod:`workbench.core.units`). Everything is checked by :func:`parse` before
any connection; a bad entry is one line naming the key and the file
(:class:`~workbench.plants.drivers.RigConfigError`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ...core import defaults
from ...core.units import PERCENT, UNITS, si_factor, si_offset
from ...plants.drivers import RigConfigError, is_host

__all__ = ["DTYPES", "Register", "SignalMap", "Connection", "ModbusConfig", "parse"]

#: Register data types: (registers, struct code, integer range or None for floats).
DTYPES: dict[str, tuple[int, str, tuple[int, int] | None]] = {
    "int16": (1, "h", (-(2**15), 2**15 - 1)),
    "uint16": (1, "H", (0, 2**16 - 1)),
    "int32": (2, "i", (-(2**31), 2**31 - 1)),
    "uint32": (2, "I", (0, 2**32 - 1)),
    "float32": (2, "f", None),
    "float64": (4, "d", None),
}
_SENSOR_TABLES = ("input", "holding")
_QDOT = re.compile(r"^Qdot_([1-9][0-9]*)$")
_MID = re.compile(r"^theta_mid_([1-9][0-9]*)$")
_TEMPERATURE = UNITS["K"].dims
_POWER = UNITS["W"].dims
_SIGNAL_KEYS = {
    "table",
    "address",
    "type",
    "word_order",
    "scale",
    "offset",
    "unit",
    "full_scale",
    "low",
    "high",
    "stale_samples",
}


@dataclass(frozen=True)
class Register:
    """Where a value lives: table, first address, data type, word order."""

    table: str
    address: int
    dtype: str
    word_order: str = "big"

    @property
    def count(self) -> int:
        """Number of 16-bit registers (1 for a coil)."""
        return 1 if self.table == "coil" else DTYPES[self.dtype][0]

    @property
    def span(self) -> range:
        """The addresses it occupies."""
        return range(self.address, self.address + self.count)


@dataclass(frozen=True)
class SignalMap:
    """One workbench signal and the register that carries it.

    ``value = scale * raw + offset`` in ``unit``; ``si = factor * value + si_offset``
    (W for heat flows, K absolute for temperatures).

    Attributes
    ----------
    name : str
        ``theta_a``, ``theta_mid_<i>`` or ``Qdot_<i>``.
    register : Register
    scale, offset : float
        Raw register value to the value in ``unit``.
    unit : str
        As in :data:`workbench.core.units.UNITS`, or ``%`` of ``full_scale``.
    full_scale : float or None
        W at 100 % (unit ``%`` only).
    low, high : float
        Limits in ``unit``: the command range of an actuator, the plausible
        range of a sensor.
    stale_samples : int
        A sensor whose register reads the same for this many consecutive samples
        while a heater is on is taken as frozen (0: not checked).
    """

    name: str
    register: Register
    scale: float
    offset: float
    unit: str
    full_scale: float | None
    low: float
    high: float
    stale_samples: int = 0

    @property
    def factor(self) -> float:
        """SI per unit (W per %, K per degC)."""
        return si_factor(self.unit, self.full_scale)

    @property
    def si_offset(self) -> float:
        """SI value at zero in ``unit`` (273.15 K for degC)."""
        return si_offset(self.unit)

    def raw_to_si(self, raw: float) -> float:
        """SI value of a decoded register value."""
        return self.factor * (self.scale * raw + self.offset) + self.si_offset

    def from_si(self, si: float) -> float:
        """The value in ``unit`` of an SI value."""
        return (si - self.si_offset) / self.factor

    def si_to_raw(self, si: float) -> float:
        """Register value (before rounding to an integer type) of an SI value."""
        return ((si - self.si_offset) / self.factor - self.offset) / self.scale

    @property
    def low_si(self) -> float:
        """``low`` in SI."""
        return self.factor * self.low + self.si_offset

    @property
    def high_si(self) -> float:
        """``high`` in SI."""
        return self.factor * self.high + self.si_offset

    @property
    def resolution_si(self) -> float:
        """SI value of one raw step (integer types), 0 for floats."""
        return abs(self.factor * self.scale) if DTYPES[self.register.dtype][2] else 0.0


@dataclass(frozen=True)
class Connection:
    """Where the device is and how patiently to talk to it (times in wall seconds)."""

    host: str
    port: int
    device_id: int
    timeout: float
    retries: int
    watchdog: float

    @property
    def patience(self) -> float:
        """Longest a request can take with all its attempts, s: ``(retries + 1) timeout``
        (the watchdog must be longer, a sample's wall time plus this too)."""
        return (self.retries + 1) * self.timeout


@dataclass(frozen=True)
class ModbusConfig:
    """A checked Modbus rig configuration.

    Attributes
    ----------
    connection : Connection
    ambient : SignalMap
        The ambient sensor ``theta_a``.
    sensors : tuple of SignalMap
        ``theta_mid_1 .. theta_mid_S``.
    actuators : tuple of SignalMap
        ``Qdot_1 .. Qdot_S``.
    enable : Register or None
        The coil of the heater power relay.
    source : str
        The file it came from.
    """

    connection: Connection
    ambient: SignalMap
    sensors: tuple[SignalMap, ...]
    actuators: tuple[SignalMap, ...]
    enable: Register | None
    source: str

    @property
    def segments(self) -> int:
        """Number of segments S."""
        return len(self.actuators)


class _Checker:
    """Reads keys of one file, refusing each bad one with its dotted name."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, allowed: str, value: object) -> RigConfigError:
        return RigConfigError(self.source, key, allowed, value)

    def table(self, cfg: Mapping[str, Any], key: str, required: bool = True) -> Mapping[str, Any]:
        if key not in cfg:
            if required:
                raise self.fail(key, "a table (section) of the configuration", None)
            return {}
        value = cfg[key]
        if not isinstance(value, Mapping):
            raise self.fail(key, "a table (section)", value)
        return value

    def keys(self, cfg: Mapping[str, Any], prefix: str, allowed: set[str]) -> None:
        for k in cfg:
            if k not in allowed:
                name = f"{prefix}.{k}" if prefix else str(k)
                raise self.fail(name, "a known key (" + ", ".join(sorted(allowed)) + ")", k)

    def integer(self, cfg: Mapping[str, Any], key: str, name: str, low: int, high: int) -> int:
        if key not in cfg:
            raise self.fail(name, f"given: an integer from {low} to {high}", None)
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
            raise self.fail(name, f"an integer from {low} to {high}", v)
        return int(v)

    def number(
        self,
        cfg: Mapping[str, Any],
        key: str,
        name: str,
        *,
        default: float | None = None,
        positive: bool = False,
        nonzero: bool = False,
        high: float = math.inf,
    ) -> float:
        bounds = (["> 0"] if positive else []) + (["!= 0"] if nonzero else [])
        if math.isfinite(high):
            bounds.append(f"<= {high:g}")
        what = "a finite number" + (" " + " and ".join(bounds) if bounds else "")
        if key not in cfg:
            if default is None:
                raise self.fail(name, f"given: {what}", None)
            return default
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(name, what, v)
        f = float(v)
        if (
            not math.isfinite(f)
            or (positive and not f > 0)
            or (nonzero and f == 0)
            or not f <= high
        ):
            raise self.fail(name, what, v)
        return f

    def choice(
        self,
        cfg: Mapping[str, Any],
        key: str,
        name: str,
        options: tuple[str, ...],
        default: str | None,
    ) -> str:
        allowed = "one of " + ", ".join(repr(o) for o in options)
        if key not in cfg:
            if default is None:
                raise self.fail(name, f"given: {allowed}", None)
            return default
        v = cfg[key]
        if not isinstance(v, str) or v not in options:
            raise self.fail(name, allowed, v)
        return v


def _connection(c: _Checker, cfg: Mapping[str, Any]) -> Connection:
    conn = c.table(cfg, "connection")
    c.keys(conn, "connection", {"host", "port", "device_id", "timeout", "retries", "watchdog"})
    host = conn.get("host")
    if not is_host(host):
        raise c.fail("connection.host", "a host name or IP address", host)
    connection = Connection(
        host=host,
        port=c.integer(conn, "port", "connection.port", 1, 65535),
        device_id=c.integer(conn, "device_id", "connection.device_id", 0, 255),
        timeout=c.number(conn, "timeout", "connection.timeout", positive=True, high=60.0),
        retries=c.integer(conn, "retries", "connection.retries", 0, 10),
        watchdog=c.number(conn, "watchdog", "connection.watchdog", positive=True, high=3600.0),
    )
    if not connection.patience < connection.watchdog:
        # a command retried to its last attempt would find the heaters switched off
        raise c.fail(
            "connection.watchdog",
            f"longer than one request's {connection.retries + 1} attempts of "
            f"connection.timeout {connection.timeout:g} s ({connection.patience:g} s; "
            "lower the timeout or connection.retries)",
            connection.watchdog,
        )
    return connection


def _register(
    c: _Checker, entry: Mapping[str, Any], name: str, tables: tuple[str, ...]
) -> Register:
    table = c.choice(entry, "table", f"{name}.table", tables, None)
    dtype = c.choice(entry, "type", f"{name}.type", tuple(DTYPES), None)
    order = c.choice(entry, "word_order", f"{name}.word_order", ("big", "little"), "big")
    count = DTYPES[dtype][0]
    address = c.integer(entry, "address", f"{name}.address", 0, 65536 - count)
    return Register(table, address, dtype, order)


def _signal(c: _Checker, entry: object, name: str, signal: str, actuator: bool) -> SignalMap:
    if not isinstance(entry, Mapping):
        raise c.fail(name, "a table of register, unit and limits", entry)
    c.keys(entry, name, _SIGNAL_KEYS)
    reg = _register(c, entry, name, ("holding",) if actuator else _SENSOR_TABLES)
    scale = c.number(entry, "scale", f"{name}.scale", default=1.0, nonzero=True)
    offset = c.number(entry, "offset", f"{name}.offset", default=0.0)
    unit = entry.get("unit")
    dims = _POWER if actuator else _TEMPERATURE
    allowed_units = [n for n, u in UNITS.items() if u.dims == dims] + (
        [PERCENT] if actuator else []
    )
    if not isinstance(unit, str) or unit not in allowed_units:
        raise c.fail(f"{name}.unit", "one of " + ", ".join(allowed_units), unit)
    full_scale = None
    if unit == PERCENT:
        full_scale = c.number(entry, "full_scale", f"{name}.full_scale", positive=True)
    elif "full_scale" in entry:
        raise c.fail(f"{name}.full_scale", "given only with unit '%'", entry["full_scale"])
    low = c.number(entry, "low", f"{name}.low")
    high = c.number(entry, "high", f"{name}.high")
    if not low < high:
        raise c.fail(f"{name}.high", f"above low = {low:g}", high)
    stale = 0
    if "stale_samples" in entry:
        if actuator:
            raise c.fail(f"{name}.stale_samples", "given for sensors only", entry["stale_samples"])
        stale = c.integer(entry, "stale_samples", f"{name}.stale_samples", 2, 10**7)
    sig = SignalMap(signal, reg, scale, offset, unit, full_scale, low, high, stale)
    if actuator and not sig.low_si <= 0.0 <= sig.high_si:
        raise c.fail(
            f"{name}.low", "at most zero, with high at least zero (off must be allowed)", low
        )
    ints = DTYPES[reg.dtype][2]
    if ints is not None:
        for key, v in (("low", low), ("high", high)):
            raw = (v - offset) / scale
            if not ints[0] <= round(raw) <= ints[1]:
                raise c.fail(
                    f"{name}.{key}",
                    f"representable in {reg.dtype} (raw {ints[0]} .. {ints[1]} with "
                    f"scale {scale:g} and offset {offset:g}; it is raw {raw:g})",
                    v,
                )
        if actuator and sig.resolution_si > 0.01 * (sig.high_si - sig.low_si):
            raise c.fail(
                f"{name}.scale",
                "fine enough for at least 100 steps over the command range",
                scale,
            )
    return sig


def _numbered(
    c: _Checker, section: Mapping[str, Any], name: str, pattern: re.Pattern[str], what: str
) -> list[tuple[int, str]]:
    found = []
    for k in section:
        m = pattern.match(str(k))
        if m is None:
            continue
        found.append((int(m.group(1)), str(k)))
    found.sort()
    if not found:
        raise c.fail(name, f"a table with {what}_1 .. {what}_S (S >= 1)", list(section))
    if [i for i, _ in found] != list(range(1, len(found) + 1)):
        raise c.fail(name, f"{what}_1 .. {what}_S numbered without gaps", [k for _, k in found])
    if len(found) > defaults.MAX_SEGMENTS:
        raise c.fail(name, f"at most {defaults.MAX_SEGMENTS} segments", len(found))
    return found


def parse(config: Mapping[str, Any], source: str) -> ModbusConfig:
    """Check a parsed configuration file and return its settings.

    Parameters
    ----------
    config : mapping
        The TOML file as parsed.
    source : str
        Its name, for messages.

    Raises
    ------
    RigConfigError
        The first bad key, named with the file.
    """
    c = _Checker(source)
    if not isinstance(config, Mapping):
        raise c.fail("", "a TOML table", type(config).__name__)
    c.keys(config, "", {"connection", "sensors", "actuators", "enable", "rig"})
    rig = c.table(config, "rig", required=False)
    c.keys(rig, "rig", {"name", "description"})
    conn = _connection(c, config)
    sensors = c.table(config, "sensors")
    actuators = c.table(config, "actuators")
    mids = _numbered(c, sensors, "sensors", _MID, "theta_mid")
    heats = _numbered(c, actuators, "actuators", _QDOT, "Qdot")
    for k in sensors:
        if k != "theta_a" and not _MID.match(str(k)):
            raise c.fail(f"sensors.{k}", "theta_a or theta_mid_<i>", k)
    for k in actuators:
        if not _QDOT.match(str(k)):
            raise c.fail(f"actuators.{k}", "Qdot_<i>", k)
    if len(mids) != len(heats):
        raise c.fail(
            "actuators",
            f"one Qdot_<i> per theta_mid_<i> ({len(mids)} sensors theta_mid)",
            f"{len(heats)} actuators",
        )
    if "theta_a" not in sensors:
        raise c.fail(
            "sensors.theta_a", "given: the ambient sensor (temperatures are relative to it)", None
        )
    ambient = _signal(c, sensors["theta_a"], "sensors.theta_a", "theta_a", False)
    mid_maps = tuple(_signal(c, sensors[k], f"sensors.{k}", k, False) for _, k in mids)
    heat_maps = tuple(_signal(c, actuators[k], f"actuators.{k}", k, True) for _, k in heats)
    enable = None
    if "enable" in config:
        en = c.table(config, "enable")
        c.keys(en, "enable", {"table", "address"})
        c.choice(en, "table", "enable.table", ("coil",), None)
        enable = Register("coil", c.integer(en, "address", "enable.address", 0, 65535), "uint16")
    # no two signals share a register of the same table
    used: dict[tuple[str, int], str] = {}
    prefix = {"theta_a": "sensors", **{m.name: "sensors" for m in mid_maps}}
    for m in (ambient, *mid_maps, *heat_maps):
        for a in m.register.span:
            key = (m.register.table, a)
            if key in used:
                raise c.fail(
                    f"{prefix.get(m.name, 'actuators')}.{m.name}.address",
                    f"a register no other signal uses ({m.register.table} {a} is {used[key]}'s)",
                    m.register.address,
                )
            used[key] = m.name
    return ModbusConfig(conn, ambient, mid_maps, heat_maps, enable, source)
