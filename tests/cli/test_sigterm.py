"""SIGTERM in the middle of a long run (a supervisor's ``kill``, ``timeout``)."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import pytest


@pytest.mark.skipif(os.name != "posix", reason="SIGTERM is POSIX")
def test_sigterm_keeps_completed_trials(tmp_path):
    """``kill`` in the middle of a long run: exit 130, status interrupted, trials kept."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "workbench.cli",
            "simulate",
            "--plant",
            "midr:3",
            "--trials",
            "400",
            "--out",
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    status = out / "status.json"
    deadline = time.monotonic() + 120
    done: list[int] = []
    while time.monotonic() < deadline and len(done) < 2:
        time.sleep(0.05)
        try:
            done = json.loads(status.read_text())["trials_completed"]
        except (OSError, ValueError, KeyError):
            pass
    assert len(done) >= 2, "the run did not get going"
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("no exit after SIGTERM: " + proc.communicate()[1][-1500:])
    assert proc.returncode == 143, err  # 128 + SIGTERM, as the shell reports it
    assert "Traceback" not in err and "interrupted (SIGTERM)" in err
    final = json.loads(status.read_text())
    assert final["status"] == "interrupted"
    assert len(final["trials_completed"]) >= 2
    with h5py.File(out / "trials.h5", "r") as f:
        assert len([k for k in f if k.startswith("trial")]) >= len(final["trials_completed"])
