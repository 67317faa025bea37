"""Fixtures of the rig tests: configurations written from the shipped one, emulators on loopback.

Every emulator binds to 127.0.0.1 on an ephemeral port, is started and stopped
by the test (the fixture's teardown), and every wait on it is bounded.
"""

from __future__ import annotations

import copy
import math
import time
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from workbench.plants.drivers import read_config
from workbench.rig.emulator import Emulator, Fault
from workbench.rig.modbus.config import ModbusConfig, parse

SHIPPED = Path(__file__).resolve().parents[2] / "models" / "rig_modbus.toml"


def shipped() -> dict[str, Any]:
    """The shipped configuration, parsed (a fresh copy)."""
    return copy.deepcopy(tomllib.loads(SHIPPED.read_text()))


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_scalar(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def dumps(cfg: dict[str, Any]) -> str:
    """TOML of a configuration (top-level scalars, tables of scalars or inline tables)."""
    lines = [f"{k} = {_scalar(v)}" for k, v in cfg.items() if not isinstance(v, dict)]
    for k, v in cfg.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f'"{kk}" = {_scalar(vv)}' for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def write_config(path: Path, cfg: dict[str, Any]) -> Path:
    path.write_text(dumps(cfg))
    return path


@pytest.fixture
def make_config(tmp_path: Path) -> Callable[..., tuple[Path, ModbusConfig]]:
    """``make_config(port=..., watchdog=..., edit=fn)`` -> (file, parsed config)."""
    counter = iter(range(10**6))

    def make(
        port: int = 5020, edit: Callable[[dict[str, Any]], None] | None = None, **conn: Any
    ) -> tuple[Path, ModbusConfig]:
        cfg = shipped()
        cfg["connection"]["port"] = port
        cfg["connection"].update(conn)
        if edit is not None:
            edit(cfg)
        path = write_config(tmp_path / f"rig_{next(counter)}.toml", cfg)
        return path, parse(*read_config(path))

    return make


@pytest.fixture
def emulators() -> Iterator[Callable[..., Emulator]]:
    """``start(config, **options)`` -> a started emulator on 127.0.0.1:0, stopped at teardown."""
    started: list[Emulator] = []

    def start(config: ModbusConfig, faults: tuple[Fault, ...] = (), **options: Any) -> Emulator:
        options.setdefault("plant", "midr:3")
        em = Emulator(config, host="127.0.0.1", port=0, faults=faults, **options)
        started.append(em)
        em.start(timeout=30.0)
        return em

    yield start
    for em in started:
        em.stop(timeout=10.0)


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``predicate`` until true; fail the test after ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"not within {timeout:g} s: {what}")


@pytest.fixture
def rigkit() -> Any:
    """The helpers above, for test modules (conftest cannot be imported under importlib mode)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        SHIPPED=SHIPPED, shipped=shipped, write_config=write_config, wait_for=wait_for, dumps=dumps
    )
