"""Driver plugins: a third-party package registers a rig with one entry point.

The test writes a tiny driver package (``acme-rig``, driver ``acme``) into
tmp_path with its own ``.dist-info`` (METADATA and entry_points.txt, as pip
writes them), puts it on the ``PYTHONPATH`` of a subprocess, and runs the
unchanged workbench there: ``workbench rig drivers`` lists it, and ``workbench
run --plant rig:acme`` runs trials on it. The driver's plant logs what it was
asked to do, so the test sees that it really ran, and that every heater was
switched off at the end.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

DRIVER = '''
"""A third-party rig driver: a lumped thermal rig simulated in the driver itself."""
import json, math
import numpy as np
from workbench.clock import Pacer
from workbench.errors import CommunicationError
from workbench.plants.protocol import PlantInfo, Sample, Signal
from workbench.rig.driver import RigConfigError


class AcmeDriver:
    name = "acme"
    version = "1.2.3"

    def validate(self, config, source):
        gain = config.get("gain")
        if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not gain > 0:
            raise RigConfigError(source, "gain", "a number > 0 (K/W)", gain)
        log = config.get("log")
        if not isinstance(log, str):
            raise RigConfigError(source, "log", "a file name", log)
        return {"gain": float(gain), "log": log}

    def plant(self, settings, *, sample_time, clock):
        return AcmePlant(settings, sample_time, clock)


class AcmePlant:
    def __init__(self, settings, sample_time, clock):
        self.s, self.ts, self.clock = settings, sample_time, clock
        self.pacer = Pacer(clock, sample_time)
        self.x = np.zeros(4)
        self.q = np.zeros(4)
        self.k = 0
        self.connected = False
        self.events = []

    def _log(self, *event):
        self.events.append(list(event))
        with open(self.s["log"], "w") as fh:
            json.dump(self.events, fh)

    def describe(self):
        inputs = tuple(Signal(f"Qdot_{i}", "W", "actuator", -60.0, 60.0) for i in range(1, 5))
        inputs += (Signal("theta_a", "K", "environment"),)
        outputs = tuple(Signal(f"theta_mid_{i}", "K", "sensor") for i in range(1, 5))
        return PlantInfo("rig:acme", self.ts, inputs, outputs, {"driver": "acme"}, simulated=False)

    def connect(self):
        self.connected = True
        self._log("connect")

    def reset(self):
        self.pacer.start()
        self.k = 0
        self._log("reset")
        return self.x.copy()

    def step_timed(self, inputs):
        if not self.connected:
            raise CommunicationError("rig:acme", "not connected")
        self.q = np.asarray(inputs, dtype=float)[:4].copy()
        self.k += 1
        a = math.exp(-self.ts / 200.0)
        self.x = a * self.x + (1 - a) * self.s["gain"] * self.q
        elapsed, late = self.pacer.wait(self.k)
        if self.k == 1:
            self._log("step", self.q.tolist())
        return Sample(self.x.copy(), elapsed, late, np.append(self.q, 0.0), 0.0)

    def step(self, inputs):
        return self.step_timed(inputs).outputs

    def ambient(self):
        return 0.0

    def all_off(self):
        self.q = np.zeros(4)
        self._log("all_off")
        return self.q.copy()

    def stop(self, success=True):
        if self.connected:
            self.all_off()
            self._log("stop", bool(success), self.q.tolist())
        self.connected = False

    def check(self):
        return {"heated": False}
'''


@pytest.fixture
def acme_site(tmp_path: Path) -> Path:
    """A folder holding the package acme_rig and its dist-info, as an install would leave it."""
    site = tmp_path / "site"
    (site / "acme_rig").mkdir(parents=True)
    (site / "acme_rig" / "__init__.py").write_text(textwrap.dedent(DRIVER))
    info = site / "acme_rig-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: acme-rig\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text("[workbench.drivers]\nacme = acme_rig:AcmeDriver\n")
    (info / "RECORD").write_text("")
    return site


def _workbench(site: Path, *args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run(
        [sys.executable, "-m", "workbench.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_third_party_driver_listed_with_its_version(
    acme_site: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    import importlib.util

    from workbench.cli import main

    # nothing of the workbench knows the driver: it is not importable without the site
    assert importlib.util.find_spec("acme_rig") is None
    monkeypatch.syspath_prepend(str(acme_site))  # what installing the package does
    assert main(["rig", "drivers", "--json"]) == 0
    drivers = {d["name"]: d for d in json.loads(capsys.readouterr().out)["drivers"]}
    assert drivers["acme"]["version"] == "1.2.3" and drivers["acme"]["package"] == "acme-rig"
    assert drivers["acme"]["ok"] and drivers["modbus"]["ok"]  # the built-in one, the same way
    assert drivers["modbus"]["package"] == "workbench"


def test_third_party_driver_found_and_run_without_changing_the_workbench(
    acme_site: Path, tmp_path: Path
) -> None:
    # a fresh process, as a user would start it: only PYTHONPATH knows the package

    log = tmp_path / "acme.log"
    cfg = tmp_path / "acme.toml"
    cfg.write_text(f'gain = 0.05\nlog = "{log}"\n')
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{0.5 * min(k, 20) / 20:.4f}" for k in range(40)) + "\n")
    out = tmp_path / "run"
    run = _workbench(
        acme_site,
        "run",
        "--plant",
        "rig:acme",
        "--rig",
        str(cfg),
        "--trials",
        "2",
        "--reference",
        str(ref),
        "--cooldown",
        "none",
        "--time-scale",
        "100",
        "--max-missed",
        "1000",  # pacing on a loaded machine is not what this test is about
        "--out",
        str(out),
        "--json",
    )
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert len(result["rms"]) == 2
    events = json.loads(log.read_text())
    kinds = [e[0] for e in events]
    assert kinds[0] == "connect" and kinds.count("reset") >= 2 and "step" in kinds
    assert events[-1][0] == "stop" and events[-1][2] == [0.0, 0.0, 0.0, 0.0]


def test_third_party_driver_refuses_its_bad_config_with_exit_2(
    acme_site: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    from workbench.cli import main

    monkeypatch.syspath_prepend(str(acme_site))  # in this process: the same discovery
    cfg = tmp_path / "acme.toml"
    cfg.write_text('gain = -1\nlog = "x"\n')
    assert main(["run", "--plant", "rig:acme", "--rig", str(cfg), "--trials", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gain" in err and str(cfg) in err


def test_broken_and_duplicate_drivers_are_named(
    acme_site: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    from workbench.cli import main

    broken = acme_site / "broken_rig-0.1.dist-info"
    broken.mkdir()
    (broken / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-rig\nVersion: 0.1\n")
    (broken / "entry_points.txt").write_text(
        "[workbench.drivers]\nbroken = no_such_module:Driver\nacme = acme_rig:AcmeDriver\n"
    )
    monkeypatch.syspath_prepend(str(acme_site))
    assert main(["rig", "drivers"]) == 0
    out = capsys.readouterr().out
    assert "broken" in out and "BROKEN" in out and "no_such_module" in out
    assert main(["rig", "check", "--driver", "acme", "--rig", "x.toml"]) == 2
    assert "registered by one package only" in capsys.readouterr().err
