"""Rig drivers: plugins found through the entry-point group ``workbench.drivers``.

A rig is one more plant (``--plant rig:NAME --rig CONFIG.toml``), reached
through a *driver* that anyone can add without editing the workbench: a Python
package declares one entry point in the group :data:`GROUP`, naming a class
that implements :class:`Driver`::

    # pyproject.toml of the package "acme-rig"
    [project.entry-points."workbench.drivers"]
    acme = "acme_rig:AcmeDriver"

and ``--plant rig:acme`` finds it once the package is installed. The
workbench's own Modbus/TCP driver (:mod:`workbench.rig.modbus`) is registered
the same way, in the workbench's ``pyproject.toml``.

The driver contract is small:

* ``name``, ``version``: what ``workbench rig drivers`` lists.
* ``validate(config, source)``: the rig configuration (the parsed TOML file,
  a mapping) to the driver's frozen settings; anything wrong is refused here,
  before any connection, with a :class:`RigConfigError` that names the key
  and the file.
* ``plant(settings, *, sample_time, clock)``: an *unconnected* plant
  implementing :class:`~workbench.core.protocols.Plant` and the capabilities
  ``Connectable``, ``RealTime`` and ``Checkable``. Building it connects to
  nothing; the runner connects when the run starts.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol, TypeGuard, runtime_checkable

from ..core.errors import OptionError

__all__ = [
    "GROUP",
    "Driver",
    "DriverEntry",
    "RigConfigError",
    "installed_drivers",
    "load_driver",
    "read_config",
    "find_config",
    "is_host",
    "build_rig_plant",
]

#: The entry-point group drivers register in.
GROUP = "workbench.drivers"

#: Largest rig configuration file read, bytes (a configuration is a few kB).
MAX_CONFIG_BYTES = 1_000_000


class RigConfigError(OptionError):
    """A rig configuration refused before any connection: one line naming the key and file.

    Parameters
    ----------
    source : str
        The configuration file.
    key : str
        The key, dotted (``sensors.theta_mid_2.address``); empty for the file as a whole.
    allowed : str
        What the key must be, in words.
    value : object
        What it was.
    """

    def __init__(self, source: str, key: str, allowed: str, value: object) -> None:
        self.source = source
        self.key = key
        super().__init__("rig", allowed, value)
        where = f"{source}: {key}" if key else source
        self.args = (f"{where} must be {allowed}, got {value!r}",)

    def __str__(self) -> str:
        return str(self.args[0])

    def as_flag(self) -> str:
        """The message, after ``--rig`` (the option that named the file)."""
        return f"--rig {self}"


@runtime_checkable
class Driver(Protocol):
    """What a rig driver provides (the class an entry point of :data:`GROUP` names)."""

    name: str
    version: str

    def validate(self, config: Mapping[str, Any], source: str) -> object:
        """The driver's frozen settings from a parsed configuration; raises RigConfigError."""
        ...

    def plant(self, settings: Any, *, sample_time: float, clock: Any) -> Any:
        """An unconnected plant (Plant, Connectable, RealTime, Checkable) for ``settings``."""
        ...


@dataclass(frozen=True)
class DriverEntry:
    """One installed driver, as its entry point declares it.

    Attributes
    ----------
    name : str
        The name after ``rig:``.
    target : str
        ``module:Class`` of the entry point.
    package : str
        The distribution that declares it (``workbench``, ``acme-rig``).
    package_version : str
        That distribution's version.
    """

    name: str
    target: str
    package: str
    package_version: str
    entry_point: metadata.EntryPoint

    def load(self) -> Driver:
        """Import the driver class and make an instance of it.

        Raises
        ------
        OptionError
            ``plant``, if it cannot be imported or made, or does not implement Driver.
        """
        spec = f"rig:{self.name}"
        try:
            cls = self.entry_point.load()
            driver = cls()
        except Exception as exc:  # a third-party package: any failure is its own
            raise OptionError(
                "plant",
                f"rig:NAME with a driver that loads (entry point {self.target} of "
                f"{self.package}: {type(exc).__name__}: {_one_line(exc)})",
                spec,
            ) from None
        if not isinstance(driver, Driver):
            raise OptionError(
                "plant",
                f"rig:NAME with a driver that has name, version, validate and plant "
                f"({self.target} of {self.package} does not)",
                spec,
            )
        return driver


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:300]


def installed_drivers() -> list[DriverEntry]:
    """Every entry point of :data:`GROUP`, sorted by name (nothing is imported)."""
    out = []
    for ep in metadata.entry_points(group=GROUP):
        dist = ep.dist
        out.append(
            DriverEntry(
                name=ep.name,
                target=ep.value,
                package=dist.metadata["Name"] if dist is not None else "?",
                package_version=dist.version if dist is not None else "?",
                entry_point=ep,
            )
        )
    return sorted(out, key=lambda d: (d.name, d.package))


def load_driver(name: str) -> Driver:
    """The driver registered as ``name``.

    Raises
    ------
    OptionError
        ``plant``, for a name no installed package registers, one that two
        packages register, or a driver that does not load.
    """
    spec = f"rig:{name}"
    found = [d for d in installed_drivers() if d.name == name]
    if not found:
        names = ", ".join(sorted({d.name for d in installed_drivers()})) or "none"
        raise OptionError("plant", f"rig:NAME with an installed driver ({names})", spec)
    if len(found) > 1:
        pkgs = ", ".join(f"{d.package} ({d.target})" for d in found)
        raise OptionError(
            "plant", f"rig:NAME registered by one package only (it is by {pkgs})", spec
        )
    return found[0].load()


def is_host(text: object) -> TypeGuard[str]:
    """Whether ``text`` is an IP address or a host name a resolver takes.

    A name is at most 253 characters of labels of 1 to 63 (letters, digits,
    hyphens, not at either end; an internationalised name in its IDNA form),
    separated by dots, with an optional trailing dot: ``..``, blanks or a
    NUL are refused here rather than by the socket layer at connect.
    """
    import ipaddress
    import re

    if not isinstance(text, str) or not text:
        return False
    try:
        ipaddress.ip_address(text)
        return True
    except ValueError:
        pass
    try:
        name = text.encode("idna").decode("ascii")
    except UnicodeError:
        return False
    labels = name.removesuffix(".").split(".")
    label = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?")
    return len(name) <= 253 and all(label.fullmatch(part) for part in labels)


def _shipped_configs() -> list[str]:
    """The names of the rig configurations in ``models/`` (``rig_*.toml``, no suffix)."""
    from ..model.rod import models_dir

    try:
        return sorted(p.stem for p in models_dir().glob("rig*.toml") if p.is_file())
    except OSError:
        return []


def find_config(path: str | Path) -> Path:
    """The rig configuration file ``path`` names, found as rod files are.

    ``path`` is a file (relative to the current folder, or absolute), else a file
    of ``models/`` (:func:`workbench.rod.models_dir`) by its name, with or without
    ``.toml``: ``rig_modbus``, ``rig_modbus.toml`` and ``models/rig_modbus.toml``
    all name the shipped one, from any folder. Returns ``path`` itself when none
    exists (:func:`read_config` refuses it).
    """
    from ..model.rod import models_dir

    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    names = [p] if p.suffix == ".toml" else [p, p.with_name(p.name + ".toml")]
    if len(p.parts) > 1 and p.parts[0] == "models":  # the checkout's spelling, anywhere
        names += [Path(*n.parts[1:]) for n in names]
    for name in names:
        for candidate in (name, models_dir() / name):
            if candidate.is_file():
                return candidate
    return p


def read_config(path: str | Path) -> tuple[dict[str, Any], str]:
    """Parse a rig configuration file (TOML).

    Parameters
    ----------
    path : str or Path
        A file, or the name of one in ``models/`` (:func:`find_config`).

    Returns
    -------
    config : dict
        The parsed file.
    source : str
        The file name, for messages.

    Raises
    ------
    RigConfigError
        For a missing, unreadable, oversized or malformed file.
    """
    p = find_config(path)
    source = str(path)
    try:
        size = p.stat().st_size
        if not p.is_file():
            raise OSError
    except OSError:
        shipped = ", ".join(_shipped_configs()) or "none"
        raise RigConfigError(
            source,
            "",
            f"an existing rig configuration file (TOML) or the name of one in models/ ({shipped})",
            source,
        ) from None
    if size > MAX_CONFIG_BYTES:
        raise RigConfigError(
            source, "", f"a TOML file of at most {MAX_CONFIG_BYTES} bytes", f"{size} bytes"
        )
    try:
        text = p.read_bytes().decode("utf-8")
        return tomllib.loads(text), source
    except UnicodeDecodeError:
        raise RigConfigError(source, "", "UTF-8 text", "undecodable bytes") from None
    except tomllib.TOMLDecodeError as exc:
        raise RigConfigError(source, "", "valid TOML", _one_line(exc)) from None
    except OSError as exc:
        raise RigConfigError(source, "", "a readable file", _one_line(exc)) from None


def build_rig_plant(
    name: str,
    config_path: str | Path | None,
    *,
    sample_time: float,
    clock: Any = None,
    connection: Mapping[str, object] | None = None,
) -> Any:
    """The unconnected plant of driver ``name`` for a configuration file.

    Everything is validated (driver, file, keys, sample time against the
    configuration); nothing is connected.

    Parameters
    ----------
    name : str
        Driver name (the ``NAME`` of ``rig:NAME``).
    config_path : str or Path
        The rig configuration (``--rig``).
    sample_time : float
        T_s, s on the plant's clock.
    clock : Clock, optional
        The clock the plant paces itself on; wall time by default.
    connection : mapping, optional
        Entries that replace those of the configuration's ``[connection]`` table
        before it is validated (``workbench run --host H --port P``: the same
        file pointed at an emulator on another port). Refused for a
        configuration without that table.

    Raises
    ------
    OptionError
        For an unknown driver, a missing ``--rig``, a bad configuration
        (:class:`RigConfigError`), or ``connection`` with a configuration that
        has no ``[connection]`` table (named by its first key).
    """
    from ..core.errors import check_positive

    if not isinstance(sample_time, int | float) or not math.isfinite(sample_time):
        raise OptionError("sample_time", "a finite number > 0 (in s)", sample_time)
    check_positive("sample_time", sample_time, "s")
    if config_path is None:
        raise OptionError("rig", f"given with --plant rig:{name} (its configuration, TOML)", None)
    driver = load_driver(name)
    config, source = read_config(config_path)
    if connection:
        table = config.get("connection")
        if not isinstance(table, dict):
            key = next(iter(connection))
            raise OptionError(
                key,
                f"given only for a rig configuration with a [connection] table ({source} has none)",
                connection[key],
            )
        config = {**config, "connection": {**table, **dict(connection)}}
    settings = driver.validate(config, source)
    if clock is None:
        from ..core.clock import MonotonicClock

        clock = MonotonicClock()
    return driver.plant(settings, sample_time=float(sample_time), clock=clock)
