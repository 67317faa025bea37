"""SIGKILL of the runner: the emulator's watchdog has every heater off within its time.

A ``workbench run`` in a subprocess drives the emulator (started by this test
on 127.0.0.1 port 0); once its heaters are on, the test kills the runner with
SIGKILL, which leaves it no chance to switch anything off. The emulator's
watchdog must then switch every heater off by itself, once no command has come
for ``watchdog`` seconds, and not before: on the wall clock and in lock-step (whose
rod stands still without writes, but whose watchdog counts wall seconds). Every
wait is bounded.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

WATCHDOG = 1.0


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
@pytest.mark.parametrize("lock_step", [False, True], ids=["wall", "lock-step"])
def test_sigkill_of_the_runner_leaves_the_heaters_to_the_watchdog(
    make_config, emulators, rigkit, tmp_path: Path, lock_step: bool
) -> None:
    _, served = make_config(watchdog=WATCHDOG)
    em = emulators(served, plant="pde", time_scale=20.0, lock_step=lock_step)
    path, _ = make_config(port=em.port, watchdog=WATCHDOG)
    ref = tmp_path / "ref.csv"  # a long trial: the runner is killed in the middle of it
    ref.write_text("\n".join(f"{min(k, 20) / 20:.3f}" for k in range(5000)) + "\n")
    argv = [sys.executable, "-m", "workbench.cli", "run", "--plant", "rig:modbus"]
    argv += ["--rig", str(path), "--time-scale", "20", "--trials", "1", "--reference", str(ref)]
    argv += ["--max-missed", "100000", "--out", str(tmp_path / "run")]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        rigkit.wait_for(
            lambda: (
                proc.poll() is not None or (em.state().commands > 10 and np.any(em.state().heaters))
            ),
            240.0,
            "the runner heating",
        )
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        killed = time.monotonic()
        held = em.state()
        assert np.any(held.heaters)  # the runner could not switch off
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        if proc.stderr is not None:
            proc.stderr.close()
    rigkit.wait_for(lambda: em.state().watchdog_trips > 0, WATCHDOG + 10.0, "the watchdog")
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled
    # off once the watchdog time had passed since the last command, and not before it
    waited = st.watchdog_trip_wall - st.last_write_wall
    assert WATCHDOG <= waited <= WATCHDOG + 1.0  # the emulator advances every 10 ms
    assert st.last_write_wall <= killed
    if lock_step:  # no write since the kill: the rod stood still, the watchdog did not
        assert st.time == held.time and st.writes == held.writes
    # the emulator's log says so, and the heater registers read zero on the wire
    assert any("watchdog" in e for e in st.events)
    from pymodbus.client import ModbusTcpClient

    client = ModbusTcpClient("127.0.0.1", port=em.port, timeout=5.0, retries=1)
    try:
        assert client.connect()
        reply = client.read_holding_registers(0, count=4, device_id=served.connection.device_id)
        assert not reply.isError() and list(reply.registers) == [0, 0, 0, 0]
    finally:
        client.close()
