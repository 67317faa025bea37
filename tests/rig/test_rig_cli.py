"""What a rig user meets on the command line (issue 18).

* a closing line after every rig run, however it ends: ``heaters off, confirmed
  at zero`` (complete, Ctrl-C, SIGTERM; a fault: see test_run_faults.py);
* ``--host`` / ``--port`` over the rig file, for ``run`` and ``rig check``: the
  shipped file pointed at an emulator on a free port, recorded in config.json;
* rig files found by name in ``models/`` from any folder, as rod files are;
* ``rig emulate --json``: one JSON object a line.

Every emulator is the test's own, on 127.0.0.1 port 0; every wait is bounded.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.model.rod import models_dir
from workbench.plants.drivers import find_config, read_config
from workbench.rig.modbus.config import parse
from workbench.runfolder import load_run

SHIPPED = models_dir() / "rig_modbus.toml"


def _reference(path: Path, samples: int) -> Path:
    path.write_text("\n".join(f"{0.5 * min(k + 1, 10) / 10:.3f}" for k in range(samples)) + "\n")
    return path


@pytest.fixture
def shipped_emulator(emulators):  # noqa: ANN001, ANN201
    """The shipped register map served on 127.0.0.1, a free port (pde, time-scale 50)."""
    return emulators(parse(*read_config(SHIPPED)), plant="pde", time_scale=50.0)


def test_the_shipped_file_by_name_pointed_at_an_emulator_with_host_and_port(
    shipped_emulator, tmp_path: Path, capsys, monkeypatch
) -> None:
    em = shipped_emulator
    monkeypatch.chdir(tmp_path)  # not the checkout: the file is found in models/
    out = tmp_path / "run"
    argv = ["run", "--plant", "rig:modbus", "--rig", "rig_modbus", "--host", "127.0.0.1"]
    argv += ["--port", str(em.port), "--time-scale", "50", "--trials", "2", "--max-missed"]
    argv += ["1000", "--reference", str(_reference(tmp_path / "ref.csv", 20))]
    argv += ["--cooldown", "none", "--out", str(out), "--json"]
    assert main(argv) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "workbench run: heaters off, confirmed at zero (4 heaters read back 0 W)"
    stored = load_run(out)
    assert stored.config["rig_connection"] == {"host": "127.0.0.1", "port": em.port}
    assert stored.config["plant_details"]["port"] == em.port
    assert stored.config["plant_details"]["host"] == "127.0.0.1"
    assert stored.trial_numbers == [1, 2]
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled and st.commands > 40
    # rig check: the same overrides
    assert main(["rig", "check", "--rig", "rig_modbus.toml", "--port", str(em.port), "--host",
                 "127.0.0.1", "--repeats", "2", "--json"]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert report["device"] == f"127.0.0.1:{em.port} unit 1" and report["heated"] is False


@pytest.mark.parametrize(
    ("extra", "flag"),
    [
        (["--port", "0"], "--port must be an integer from 1 to 65535, got 0"),
        (["--port", "70000"], "--port must be an integer from 1 to 65535"),
        (["--host", ""], "--host must be a host name or IP address"),
        (["--host", "a b"], "--host must be a host name or IP address"),
        (["--host", ".."], "--host must be a host name or IP address"),  # idna fails at connect
        (["--host", "a\x00b"], "--host must be a text without NUL bytes"),  # the parser's
        (["--host", "x" * 300], "--host must be a host name or IP address"),
        (["--rig", "nosuch"], "or the name of one in models/ (rig_modbus)"),
    ],
)
def test_bad_connection_options_are_one_line_exit_2(tmp_path, capsys, extra, flag) -> None:
    argv = ["run", "--plant", "rig:modbus", "--rig", "rig_modbus", *extra]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert not (tmp_path / "run").exists()
    assert main(["rig", "check", "--rig", "rig_modbus", *extra]) == 2
    assert flag in capsys.readouterr().err


def test_host_and_port_only_with_a_rig(tmp_path, capsys) -> None:
    assert main(["run", "--plant", "pde", "--port", "5020", "--out", str(tmp_path / "r")]) == 2
    assert "--port must be given only with --plant rig:NAME" in capsys.readouterr().err


def test_rig_files_are_found_by_name_from_any_folder(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for name in ("rig_modbus", "rig_modbus.toml", "models/rig_modbus.toml"):
        assert find_config(name).resolve() == SHIPPED.resolve(), name
    # a file of the same name here wins, as for rods
    (tmp_path / "rig_modbus.toml").write_text(SHIPPED.read_text())
    assert find_config("rig_modbus.toml").resolve() == (tmp_path / "rig_modbus.toml").resolve()
    assert find_config("rig_modbus").resolve() == (tmp_path / "rig_modbus.toml").resolve()
    assert find_config("nosuch") == Path("nosuch")


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_rig_run_closes_with_the_heaters_confirmed_off(
    shipped_emulator, rigkit, tmp_path: Path, signum, code
) -> None:
    em = shipped_emulator
    argv = [sys.executable, "-m", "workbench.cli", "run", "--plant", "rig:modbus"]
    argv += ["--rig", "rig_modbus", "--host", "127.0.0.1", "--port", str(em.port)]
    argv += ["--time-scale", "20", "--trials", "1", "--max-missed", "100000"]
    argv += ["--reference", str(_reference(tmp_path / "ref.csv", 5000))]
    argv += ["--out", str(tmp_path / "run")]
    with open(tmp_path / "err.txt", "w") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err)
    try:
        rigkit.wait_for(
            lambda: proc.poll() is not None or (em.state().commands > 10),
            240.0,
            "the runner heating",
        )
        assert proc.poll() is None, (tmp_path / "err.txt").read_text()
        proc.send_signal(signum)
        assert proc.wait(timeout=60) == code
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    lines = (tmp_path / "err.txt").read_text().strip().splitlines()
    name = signal.Signals(signum).name
    assert lines[-2] == "workbench run: heaters off, confirmed at zero (4 heaters read back 0 W)"
    assert lines[-1] == f"workbench run: interrupted ({name}); results so far are kept"
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled and st.watchdog_trips == 0


def test_an_interrupt_before_the_rig_is_connected_says_nothing_was_commanded(
    shipped_emulator, rigkit, tmp_path: Path
) -> None:
    em = shipped_emulator
    argv = [sys.executable, "-m", "workbench.cli", "run", "--plant", "rig:modbus"]
    argv += ["--rig", "rig_modbus", "--port", str(em.port), "--host", "127.0.0.1"]
    # a grid of 4000 frequencies: the design's solve takes seconds, however loaded the
    # machine is when the test sees it start
    argv += ["--grid", "4000", "--out", str(tmp_path / "run")]
    with open(tmp_path / "err.txt", "w") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err)
    try:  # the design takes seconds: interrupted there, before the rig is connected
        rigkit.wait_for(
            lambda: (
                "design proposed" in (tmp_path / "err.txt").read_text() or proc.poll() is not None
            ),
            240.0,
            "the design",
        )
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    lines = (tmp_path / "err.txt").read_text().strip().splitlines()
    assert (
        "workbench run: heaters off: the rig was never connected, no heater was commanded"
        in lines[-2:]
    ), lines[-3:]
    assert em.state().commands == 0


def test_emulate_json_is_one_object_a_line(capsys) -> None:
    codes: list[int] = []
    argv = ["rig", "emulate", "--port", "0", "--plant", "midr:3", "--time-scale", "10"]
    argv += ["--duration", "3", "--json"]
    thread = threading.Thread(target=lambda: codes.append(main(argv)), daemon=True)
    thread.start()
    thread.join(timeout=60.0)
    assert not thread.is_alive() and codes == [0]
    lines = capsys.readouterr().out.strip().splitlines()
    events = [json.loads(line) for line in lines]  # every line is JSON
    assert events[0]["event"] == "listening" and events[0]["host"] == "127.0.0.1"
    assert isinstance(events[0]["port"], int) and events[0]["port"] > 0
    assert events[1]["event"] == "serving" and events[1]["heaters"] == 4
    assert events[-1]["event"] == "stopped" and events[-1]["watchdog_trips"] == 0
