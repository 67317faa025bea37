"""Rig configurations: the shipped one, its units, and bad ones refused before any connection.

Every bad variant is refused with one line that names the key and the file:
by the parser (RigConfigError), by make_plant (OptionError) and by the command
line (exit code 2), and no connection is ever opened: the configurations point
at a listening socket of the test that must have no connection waiting.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from workbench.cli import main
from workbench.core.errors import OptionError
from workbench.plants import make_plant
from workbench.plants.drivers import RigConfigError, read_config
from workbench.rig.modbus.codec import decode, encode
from workbench.rig.modbus.config import parse

SHIPPED = Path(__file__).resolve().parents[2] / "models" / "rig_modbus.toml"


def shipped() -> dict[str, Any]:
    import tomllib

    return tomllib.loads(SHIPPED.read_text())


def write_config(path: Path, cfg: dict[str, Any]) -> Path:
    path.write_text(_dumps(cfg))
    return path


def _dumps(cfg: dict[str, Any]) -> str:
    import json

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, int | float):
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        return "{ " + ", ".join(f"{k} = {scalar(x)}" for k, x in v.items()) + " }"

    lines = [f"{k} = {scalar(v)}" for k, v in cfg.items() if not isinstance(v, dict)]
    for k, v in cfg.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f'"{kk}" = {scalar(vv)}' for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(cfg: dict[str, Any]) -> None:
        *head, last = path.split(".")
        node = cfg
        for k in head:
            node = node[k]
        node[last] = value

    return edit


def _del(path: str) -> Callable[[dict[str, Any]], None]:
    def edit(cfg: dict[str, Any]) -> None:
        *head, last = path.split(".")
        node = cfg
        for k in head:
            node = node[k]
        del node[last]

    return edit


#: (edit, the key the message must name)
BAD: list[tuple[Callable[[dict[str, Any]], None], str]] = [
    (_del("connection"), "connection"),
    (_set("connection", 5), "connection"),
    (_set("connection.port", 0), "connection.port"),
    (_set("connection.port", 70000), "connection.port"),
    (_set("connection.port", "502"), "connection.port"),
    (_set("connection.port", 1.5), "connection.port"),
    (_set("connection.port", True), "connection.port"),
    (_del("connection.port"), "connection.port"),
    (_set("connection.host", ""), "connection.host"),
    (_set("connection.host", 5), "connection.host"),
    (_set("connection.host", "a b"), "connection.host"),
    (_set("connection.host", ".."), "connection.host"),
    (_set("connection.host", "-lab"), "connection.host"),
    (_set("connection.device_id", 256), "connection.device_id"),
    (_set("connection.device_id", -1), "connection.device_id"),
    (_set("connection.timeout", 0), "connection.timeout"),
    (_set("connection.timeout", -1.0), "connection.timeout"),
    (_set("connection.timeout", math.nan), "connection.timeout"),
    (_set("connection.timeout", math.inf), "connection.timeout"),
    (_set("connection.timeout", 100.0), "connection.timeout"),
    (_set("connection.retries", -1), "connection.retries"),
    (_set("connection.retries", 11), "connection.retries"),
    (_set("connection.retries", 1.5), "connection.retries"),
    (_set("connection.watchdog", 0), "connection.watchdog"),
    # not longer than one request's 3 attempts of 0.2 s, or of 2 s
    (_set("connection.watchdog", 0.5), "connection.watchdog"),
    (_set("connection.timeout", 2.0), "connection.watchdog"),
    (_del("connection.watchdog"), "connection.watchdog"),
    (_set("connection.speed", 9600), "connection.speed"),
    (_set("extras", {"a": 1}), "extras"),
    (_del("sensors"), "sensors"),
    (_set("sensors", []), "sensors"),
    (_del("sensors.theta_a"), "sensors.theta_a"),
    (_del("sensors.theta_mid_2"), "sensors"),
    (_del("actuators.Qdot_4"), "actuators"),
    (_del("actuators.Qdot_1"), "actuators"),
    (_set("sensors.theta_mid_0", {}), "sensors.theta_mid_0"),
    (_set("sensors.pressure", {}), "sensors.pressure"),
    (_set("actuators.fan", {}), "actuators.fan"),
    (_set("sensors.theta_a", 5), "sensors.theta_a"),
    (_set("sensors.theta_mid_1.table", "coil"), "sensors.theta_mid_1.table"),
    (_set("actuators.Qdot_1.table", "input"), "actuators.Qdot_1.table"),
    (_set("sensors.theta_mid_1.type", "int8"), "sensors.theta_mid_1.type"),
    (_del("sensors.theta_mid_1.type"), "sensors.theta_mid_1.type"),
    (_set("sensors.theta_mid_1.word_order", "middle"), "sensors.theta_mid_1.word_order"),
    (_set("sensors.theta_mid_1.address", -1), "sensors.theta_mid_1.address"),
    (_set("sensors.theta_mid_1.address", 65536), "sensors.theta_mid_1.address"),
    (_set("sensors.theta_mid_1.address", "1"), "sensors.theta_mid_1.address"),
    (_set("actuators.Qdot_2.address", 0), "actuators.Qdot_2.address"),
    (_set("sensors.theta_mid_2.address", 1), "sensors.theta_mid_2.address"),
    (_set("sensors.theta_mid_1.scale", 0), "sensors.theta_mid_1.scale"),
    (_set("sensors.theta_mid_1.scale", math.nan), "sensors.theta_mid_1.scale"),
    (_set("sensors.theta_mid_1.offset", math.inf), "sensors.theta_mid_1.offset"),
    (_set("sensors.theta_mid_1.unit", "degF"), "sensors.theta_mid_1.unit"),
    (_set("sensors.theta_mid_1.unit", "W"), "sensors.theta_mid_1.unit"),
    (_set("sensors.theta_mid_1.unit", "%"), "sensors.theta_mid_1.unit"),
    (_del("sensors.theta_mid_1.unit"), "sensors.theta_mid_1.unit"),
    (_set("actuators.Qdot_1.unit", "degC"), "actuators.Qdot_1.unit"),
    (_del("actuators.Qdot_1.full_scale"), "actuators.Qdot_1.full_scale"),
    (_set("actuators.Qdot_1.full_scale", -1.0), "actuators.Qdot_1.full_scale"),
    (_set("sensors.theta_mid_1.full_scale", 40.0), "sensors.theta_mid_1.full_scale"),
    (_set("sensors.theta_mid_1.low", 200.0), "sensors.theta_mid_1.high"),
    (_del("sensors.theta_mid_1.low"), "sensors.theta_mid_1.low"),
    (_set("actuators.Qdot_1.low", 10.0), "actuators.Qdot_1.low"),
    (_set("actuators.Qdot_1.scale", 0.001), "actuators.Qdot_1.low"),
    (_set("actuators.Qdot_1.scale", 10.0), "actuators.Qdot_1.scale"),
    (_set("sensors.theta_mid_1.colour", "red"), "sensors.theta_mid_1.colour"),
    (_set("sensors.theta_mid_1.stale_samples", 1), "sensors.theta_mid_1.stale_samples"),
    (_set("actuators.Qdot_1.stale_samples", 10), "actuators.Qdot_1.stale_samples"),
    (_set("enable.table", "holding"), "enable.table"),
    (_set("enable.address", -3), "enable.address"),
    (_set("enable.colour", 1), "enable.colour"),
    (_set("rig.driver", "x"), "rig.driver"),
]


@pytest.fixture
def sentinel() -> Iterator[socket.socket]:
    """A listening socket on 127.0.0.1 that no refused configuration may ever reach."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    s.listen(16)
    s.setblocking(False)
    yield s
    s.close()


def _no_connection(s: socket.socket) -> None:
    try:
        conn, _ = s.accept()
    except BlockingIOError:
        return
    conn.close()
    raise AssertionError("a refused configuration opened a connection")


def test_shipped_config_is_the_papers_rig() -> None:
    cfg = parse(*read_config(SHIPPED))
    assert cfg.segments == 4
    assert [s.name for s in cfg.sensors] == [f"theta_mid_{i}" for i in range(1, 5)]
    assert [a.name for a in cfg.actuators] == [f"Qdot_{i}" for i in range(1, 5)]
    assert cfg.connection.host == "127.0.0.1"
    # found by its bare name in models/, as the emulator's default
    assert parse(*read_config("rig_modbus.toml")).segments == 4


def test_units_go_through_the_fmu_unit_table() -> None:
    cfg = parse(*read_config(SHIPPED))
    mid = cfg.sensors[0]
    # 0.01 degC per count: 2215 counts are 22.15 degC = 295.30 K
    assert mid.raw_to_si(2215) == pytest.approx(295.30, abs=1e-9)
    assert mid.si_to_raw(295.30) == pytest.approx(2215, abs=1e-9)
    heat = cfg.actuators[0]
    # 0.01 % of 40 W per count: 2500 counts are 25 % = 10 W; the range is +-40 W
    assert heat.raw_to_si(2500) == pytest.approx(10.0)
    assert (heat.low_si, heat.high_si) == pytest.approx((-40.0, 40.0))
    assert heat.resolution_si == pytest.approx(0.004)


@pytest.mark.parametrize("dtype", ["int16", "uint16", "int32", "uint32", "float32", "float64"])
@pytest.mark.parametrize("order", ["big", "little"])
def test_codec_round_trip_and_word_order(dtype: str, order: str) -> None:
    from workbench.rig.modbus.config import Register

    reg = Register("holding", 7, dtype, order)
    value = 1234.5 if dtype.startswith("float") else 54321 if dtype.startswith("u") else -4321
    if dtype == "int16":
        value = -4321
    if dtype == "uint16":
        value = 54321
    words = encode(reg, value)
    assert len(words) == reg.count
    assert decode(reg, words) == value
    if reg.count > 1:
        other = Register("holding", 7, dtype, "little" if order == "big" else "big")
        assert encode(other, value) == words[::-1]


@pytest.mark.parametrize("edit, key", BAD, ids=[k for _, k in BAD])
def test_bad_config_refused_naming_key_and_file(
    tmp_path: Path, sentinel: socket.socket, edit: Callable[[dict[str, Any]], None], key: str
) -> None:
    cfg = shipped()
    cfg["connection"]["port"] = sentinel.getsockname()[1]
    edit(cfg)
    path = write_config(tmp_path / "bad.toml", cfg)
    with pytest.raises(RigConfigError) as info:
        parse(*read_config(path))
    msg = str(info.value)
    assert str(path) in msg and key in msg and "\n" not in msg
    with pytest.raises(OptionError):
        make_plant("rig:modbus", rig_config=str(path))
    _no_connection(sentinel)


def test_cli_refuses_bad_configs_with_exit_2_before_connecting(
    tmp_path: Path, sentinel: socket.socket, capsys: pytest.CaptureFixture[str]
) -> None:
    for i, (edit, key) in enumerate(BAD[::4]):
        cfg = shipped()
        cfg["connection"]["port"] = sentinel.getsockname()[1]
        edit(cfg)
        path = write_config(tmp_path / f"bad{i}.toml", cfg)
        for argv in (
            ["rig", "check", "--rig", str(path)],
            ["run", "--plant", "rig:modbus", "--rig", str(path), "--trials", "1"],
        ):
            assert main(argv) == 2
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "--rig" in err and key in err and str(path) in err
    _no_connection(sentinel)


@pytest.mark.parametrize(
    "content, what",
    [
        (None, "existing"),
        (b"[connection\nhost = 1", "valid TOML"),
        (b"\xff\xfe\x00garbage", "UTF-8"),
        (b"a = 1\n" * 300_000, "at most"),
    ],
)
def test_unreadable_files_refused(tmp_path: Path, content: bytes | None, what: str) -> None:
    path = tmp_path / "rig.toml"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RigConfigError, match=what):
        read_config(path)
    with pytest.raises(RigConfigError):
        read_config(tmp_path)  # a folder


@pytest.mark.parametrize(
    "argv",
    [
        ["rig", "check", "--rig", "rig_modbus.toml", "--repeats", "0"],
        ["rig", "check", "--rig", "rig_modbus.toml", "--driver", "nosuchdriver"],
        ["rig", "emulate", "--time-scale", "0"],
        ["rig", "emulate", "--time-scale", "nan"],
        ["rig", "emulate", "--noise", "-1"],
        ["rig", "emulate", "--fault", "garbage"],
        ["rig", "emulate", "--fault", "nan:theta_mid_9@3"],
        ["rig", "emulate", "--fault", "drop:theta_mid_1@3"],
        ["rig", "emulate", "--fault", "freeze@3"],
        ["rig", "emulate", "--fault", "slow@3=-1"],
        ["rig", "emulate", "--fault", "nan:theta_mid_1@3=2"],
        ["rig", "emulate", "--port", "70000"],
        ["rig", "emulate", "--plant", "nosuchplant"],
        ["rig", "emulate", "--plant", "midr:3", "--sample-time", "-1"],
        ["rig", "emulate", "--duration", "0"],
        ["rig", "emulate", "--rig", "/nonexistent/rig.toml"],
    ],
)
def test_bad_options_refused_with_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err


def test_plant_names_and_rig_option_checked_before_anything() -> None:
    with pytest.raises(OptionError, match="rig"):
        make_plant("rig:modbus")  # no configuration
    with pytest.raises(OptionError, match="installed driver"):
        make_plant("rig:nosuchdriver", rig_config=str(SHIPPED))
    with pytest.raises(OptionError, match="rig"):
        make_plant("midr:3", rig_config=str(SHIPPED))
    with pytest.raises(OptionError, match="plant"):
        make_plant("rig:", rig_config=str(SHIPPED))


def test_sample_time_must_be_shorter_than_the_watchdog(make_config) -> None:
    # a request's two attempts of 0.1 s: 0.3 s of the 0.5 s watchdog are left for a sample
    path, _ = make_config(watchdog=0.5, timeout=0.1, retries=1)
    with pytest.raises(OptionError, match="watchdog"):
        make_plant("rig:modbus", sample_time=1.0, rig_config=str(path))
    from workbench.core.clock import ScaledClock

    # at time-scale 10 a 1 s sample is 0.1 s of wall time: inside what the watchdog leaves
    plant = make_plant("rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(10))
    assert plant.describe().simulated is False
    # at 3 a sample (0.33 s) is shorter than the watchdog, but not with a request's
    # attempts after it: a command retried to its last attempt would find the heaters off
    with pytest.raises(OptionError, match=r"less one request's attempts \(0\.5 - 2 x 0\.1 = "):
        make_plant("rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(3))
    make_plant("rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(4))
