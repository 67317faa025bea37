"""End to end: ``workbench simulate --plant fmu:...`` with an FMU that segfaults, and with one
that hangs and is ended by SIGTERM. The workbench prints one line, keeps the completed
trials, records the status, and leaves no FMU process or folder behind.

Both runs are started at once (each designs its ILC first, which takes seconds).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SAMPLES = 20  # a short reference: each trial is 20 steps of the FMU


def _start(fmu: Path, folder: Path, fault_at: int) -> subprocess.Popen[str]:
    folder.mkdir()
    (folder / "tmp").mkdir()
    (folder / "ref.csv").write_text("\n".join(f"{0.1 * k:.1f}" for k in range(SAMPLES)) + "\n")
    env = {
        **os.environ,
        "WB_FAULT_AT": str(fault_at),
        "WB_FMU_LOG": str(folder / "calls.log"),
        "TMPDIR": str(folder / "tmp"),
    }
    args = [
        sys.executable, "-m", "workbench.cli", "simulate", "--plant", f"fmu:{fmu}",
        "--reference", str(folder / "ref.csv"), "--trials", "5", "--out", str(folder / "run"),
        # the faulty FMU is no rod: its commands leave a Peltier element's range, and the
        # interlock would end the run before the fault under test
        "--max-heat-flow", "inf",
    ]  # fmt: skip
    return subprocess.Popen(
        args, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )


def _child_pids(folder: Path) -> list[int]:
    """FMU child processes whose extracted folder is under ``folder``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
                cwd = os.readlink(entry / "cwd")
            except OSError:
                continue
            if "workbench.fmi.child" in cmd and cwd.startswith(str(folder)):
                pids.append(int(entry.name))
    return pids


@pytest.fixture(scope="module")
def runs(faulty, tmp_path_factory):
    base = tmp_path_factory.mktemp("crash_cli")
    segv = _start(faulty("segv"), base / "segv", 2 * SAMPLES + 5)
    hang = _start(faulty("hang"), base / "hang", 1 * SAMPLES + 3)
    log = base / "hang" / "calls.log"
    children = []
    try:
        for _ in range(1200):  # bounded: 120 s for the design and the first trial
            if log.exists() and "fault 3 in fmi2DoStep" in log.read_text():
                break
            if hang.poll() is not None:
                break
            time.sleep(0.1)
        children = _child_pids(base / "hang")
        hang.send_signal(signal.SIGTERM)
        out = {
            "segv": (segv.wait(timeout=300), segv.stderr.read()),
            "hang": (hang.wait(timeout=60), hang.stderr.read()),
        }
    finally:
        for proc in (segv, hang):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            proc.stdout.close()
            proc.stderr.close()
    return base, out, children


def _status(folder: Path) -> dict:
    return json.loads((folder / "run" / "status.json").read_text())


def test_a_segfault_of_the_fmu_is_one_line_exit_1_and_the_trials_are_kept(runs):
    base, out, _ = runs
    code, err = out["segv"]
    assert code == 1, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith(
        "workbench simulate: error: fmu:segv.fmu: its native code died during a step"
    )
    assert "SIGSEGV" in last and last.endswith(f"at sample {5 - 1}")
    status = _status(base / "segv")
    assert status["status"] == "failed" and "SIGSEGV" in status["message"]
    assert status["trials_completed"] == [1, 2]
    import h5py

    with h5py.File(base / "segv" / "run" / "trials.h5") as h5:
        assert len(h5.keys()) >= 2
    assert list((base / "segv" / "tmp").iterdir()) == []


def test_a_hung_fmu_does_not_ignore_sigterm(runs):
    base, out, children = runs
    code, err = out["hang"]
    assert children, "the hung FMU ran in a child process"
    assert code in (130, 143), err  # 143 once SIGTERM has its own code
    assert "Traceback" not in err
    status = _status(base / "hang")
    assert status["status"] == "interrupted" and status["trials_completed"] == [1]
    for pid in children:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1][0]
        except OSError:
            state = "gone"
        assert state in ("gone", "Z"), pid
    assert list((base / "hang" / "tmp").iterdir()) == []
