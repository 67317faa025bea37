"""Fixtures of the monitor tests: monitors on loopback, run folders written by RunStore.

Every process a test starts (a monitor, an emulator, a run) is started by the
fixture or test and stopped at its teardown; every wait on one is bounded.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from workbench.runfolder import RunStore

#: Unit and meaning of the signals of the hand-made streamed trials (as a rig run names them).
DESCRIPTIONS = {
    "time": ("s", "time of the reading"),
    "reference": ("K", "reference"),
    "y_measured": ("K", "measured temperature"),
    "u": ("W", "applied heat flow"),
    "applied_Qdot_1": ("W", "Qdot_1 as read back"),
    "applied_Qdot_2": ("W", "Qdot_2 as read back"),
    "theta_a": ("K", "ambient sensor"),
    "late": ("1", "1 where the sample missed its deadline"),
    "rms": ("K", "RMS of the measured error"),
    "rms_measured": ("K", "RMS of the measured error"),
}

CONFIG = {
    "command": "run",
    "plant": "rig:test",
    "plant_simulated": False,
    "plant_realtime": True,
    "time_scale": 20.0,
    "sample_time": 1.0,
    "reference": {"source": "test", "samples": 40},
    "trials": {
        "trials": 3,
        "threshold": 0.1,
        "u_min": None,
        "u_max": None,
        "interlocks": {
            "max_heat_flow": 60.0,
            "temperature_min": -60.0,
            "temperature_max": 150.0,
            "max_temperature": 40.0,
            "max_rate": 1.0,
            "rate_window": 10.0,
            "max_missed": 3,
            "frozen_samples": 0,
            "frozen_delta": 0.5,
        },
        "cooldown": {
            "mode": "pause",
            "tolerance": 0.2,
            "hold": 60.0,
            "timeout": 3600.0,
            "pause": 100.0,
            "average": 30.0,
        },
    },
    "law": {"name": "paper", "params": {}},
}


def trial_samples(k: int, n: int = 40) -> dict[str, np.ndarray]:
    """The samples of hand-made trial ``k`` (distinct per trial, exact to compare)."""
    i = np.arange(n, dtype=float)
    ref = np.minimum(i / 10, 1.0) * 0.5
    return {
        "time": i + 0.01 * k,
        "reference": ref,
        "y_measured": ref * (1 - 0.5 / k) + 0.001 * i,
        "u": 2.0 * np.sin(i / 7) + k,
        "applied_Qdot_1": 2.0 * np.sin(i / 7) + k,
        "applied_Qdot_2": np.zeros(n),
        "theta_a": 0.01 * i / n,
        "late": (i % 13 == 5).astype(float),
    }


def metrics_of(samples: dict[str, np.ndarray]) -> dict[str, float]:
    e = samples["reference"] - samples["y_measured"]
    rms = float(np.sqrt(np.mean(e**2)))
    return {"rms": rms, "rms_measured": rms, "late": float(samples["late"].sum())}


@pytest.fixture
def store(tmp_path: Path) -> Iterator[RunStore]:
    """A run folder ``tmp_path/runs/run-1`` held open by a RunStore (closed at teardown)."""
    s = RunStore(tmp_path / "runs" / "run-1")
    s.write_config(CONFIG)
    yield s
    s.close("complete")


def _read_url(proc: subprocess.Popen[str], timeout: float) -> list[str]:
    """Lines the monitor printed up to and including its URL lines (a thread reads them)."""
    import queue
    import threading

    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.put(line.rstrip("\n"))
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    got: list[str] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            line = lines.get(timeout=0.5 if got else max(0.1, end - time.monotonic()))
        except queue.Empty:
            if got:
                break  # the URL lines come together
            continue
        if line is None:
            break
        got.append(line)
    if not any("http://" in line for line in got):
        proc.kill()
        err = proc.stderr.read() if proc.stderr is not None else ""
        raise AssertionError(f"the monitor printed no URL within {timeout:g} s: {got!r} {err!r}")
    return got


class Monitor(SimpleNamespace):
    """A monitor process: ``url`` (of the index), ``port``, ``lines`` printed, ``proc``."""

    def get(self, path: str, **kw: Any) -> Any:
        import httpx

        return httpx.get(self.url.rstrip("/") + path, timeout=30.0, **kw)


@pytest.fixture
def monitors() -> Iterator[Callable[..., Monitor]]:
    """``start(*args)`` -> a started ``workbench monitor --port 0 ARGS``, stopped at teardown."""
    started: list[subprocess.Popen[str]] = []

    def start(*args: str, timeout: float = 60.0) -> Monitor:
        cmd = [sys.executable, "-m", "workbench.cli", "monitor", "--port", "0", *args]
        proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        started.append(proc)
        lines = _read_url(proc, timeout)
        url = re.search(r"http://\S+", lines[0])
        assert url is not None, lines
        port = int(url[0].rsplit(":", 1)[1].split("/")[0])
        return Monitor(url=url[0], port=port, lines=lines, proc=proc)

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        for pipe in (proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()


def wait_for(predicate: Callable[[], Any], timeout: float, what: str, every: float = 0.1) -> Any:
    """Poll ``predicate`` until it returns something true; fail after ``timeout`` s."""
    end = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"not within {timeout:g} s: {what}")
        time.sleep(every)


@pytest.fixture
def kit() -> SimpleNamespace:
    """The helpers above, for test modules (conftest is not importable in importlib mode)."""
    return SimpleNamespace(
        DESCRIPTIONS=DESCRIPTIONS,
        CONFIG=CONFIG,
        trial_samples=trial_samples,
        metrics_of=metrics_of,
        wait_for=wait_for,
    )
