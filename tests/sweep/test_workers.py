"""Workers of the local pool: a dead worker's task is tried again (same results), a sweep
killed outright leaves no process behind, and Ctrl-C is acknowledged and prompt (issues 17, 18)."""

from __future__ import annotations

import collections
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workbench.sweep import TaskStore, parse_spec, run_study
from workbench.sweep.run import STORE

from .test_run import _assert_same, _open
from .test_run import _done as _rows

STOP_SECONDS = 5.0  # workbench.sweep.run.STOP_SECONDS (checked below)

pytestmark = pytest.mark.skipif(
    not os.path.isdir("/proc") or os.name != "posix", reason="POSIX signals and /proc"
)

SPEC = """
[study]
name = "workers"
compute = ["design", "margin"]

[fixed]
grid = 300
frequencies = 20000

[grid]
g = { start = 5, stop = 40, num = 12 }
"""


def _session(sid: int) -> list[tuple[int, str]]:
    """(PID, command) of every live (not zombie) process of session ``sid``."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            text = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        rest = text[text.rfind(")") + 2 :].split()
        if int(rest[3]) == sid and rest[0] not in ("Z", "X"):
            out.append((int(entry), cmd.strip()))
    return out


def _wait_gone(sid: int, seconds: float) -> list[tuple[int, str]]:
    end = time.monotonic() + seconds
    left = _session(sid)
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = _session(sid)
    return left


def _start(spec: Path, out: Path, workers: int = 2) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "workbench.cli", "sweep", str(spec), "--out", str(out)]
    return subprocess.Popen(
        [*cmd, "--workers", str(workers)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own session: every process it starts can be found
    )


def _wait_rows(proc: subprocess.Popen, db: Path, rows: int, seconds: float = 300) -> None:
    end = time.monotonic() + seconds
    while _rows(db) < rows and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None and _rows(db) >= rows, proc.communicate()


def _reap(proc: subprocess.Popen) -> None:
    """End the child's whole session (its workers too, even if it died before them)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(10)
    for stream in (proc.stdin, proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def test_a_worker_killed_mid_sweep_has_its_task_retried_with_the_same_results(tmp_path):
    serial = tmp_path / "serial"
    run_study(parse_spec(SPEC, "w.toml"), serial, progress=None)
    killed: list[int] = []

    def kill_one(task, ok):
        if not killed:  # after the first result: both workers hold tasks
            worker = multiprocessing.active_children()[0]
            killed.append(worker.pid)
            os.kill(worker.pid, signal.SIGKILL)

    pooled = tmp_path / "pooled"
    outcome, _ = run_study(
        parse_spec(SPEC, "w.toml"), pooled, workers=2, progress=None, on_result=kill_one
    )
    assert killed
    assert outcome.computed == 12 and outcome.failed == 0 and outcome.retried == 1
    store = TaskStore(pooled / STORE)
    try:
        lost = store.lost()
        counts = collections.Counter(key for key, _, _ in store.computations())
    finally:
        store.close()
    assert len(lost) == 1 and f"process {killed[0]} killed by signal SIGKILL" in lost[0][2]
    assert set(counts.values()) == {1} and len(counts) == 12  # each result stored once
    _assert_same(_open(serial), _open(pooled))  # to the last bit


def test_a_task_whose_worker_keeps_dying_fails_with_the_exit_reason():
    from workbench.sweep.pool import LocalPool

    study = parse_spec(SPEC, "w.toml")
    pool = LocalPool(study.tasks[:4], 1, max_attempts=1)
    kept: dict[str, str | None] = {}

    def keep(task, result, error):
        kept[task.key] = error
        if len(kept) == 1:
            os.kill(multiprocessing.active_children()[0].pid, signal.SIGKILL)

    try:
        pool.run(keep)
    finally:
        pool.close()
    errors = [kept[t.key] for t in study.tasks[:4]]
    assert errors[0] is None  # the first finished before the kill
    failed = [e for e in errors if e is not None]
    assert len(failed) == 1, errors  # the one that was running; the one queued behind it ran
    assert failed[0].startswith("WorkerDied: the worker running it died 1 time (last")
    assert "killed by signal SIGKILL" in failed[0]
    assert len(kept) == 4


def test_a_worker_dies_with_its_parent():
    """An intermediate process starts a child that asks to die with it, then is SIGKILLed."""
    from workbench.sweep.pool import die_with_parent

    code = (
        "import os, sys, time\n"
        "from workbench.sweep.pool import die_with_parent\n"
        "pid = os.fork()\n"
        "if pid == 0:\n"
        "    die_with_parent(os.getppid())\n"
        "    time.sleep(120)\n"
        "    os._exit(0)\n"
        "print(pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        child = int(proc.stdout.readline())
        time.sleep(0.5)
        assert any(pid == child for pid, _ in _session(proc.pid))
        proc.kill()
        proc.wait(10)
        assert _wait_gone(proc.pid, 5.0) == []
    finally:
        _reap(proc)
    assert die_with_parent(os.getppid()) == "prctl"  # the kernel's way on Linux


def test_sigkill_of_a_sweep_leaves_no_process_behind(tmp_path):
    spec = tmp_path / "w.toml"
    spec.write_text(SPEC.replace("num = 12", "num = 40"))
    out = tmp_path / "out"
    proc = _start(spec, out)
    try:
        _wait_rows(proc, out / STORE, 2)
        before = _session(proc.pid)
        assert len(before) >= 3, before  # the sweep, its two workers (and the resource tracker)
        proc.kill()
        proc.wait(10)
        left = _wait_gone(proc.pid, 5.0)
        assert left == [], f"alive 5 s after SIGKILL of the sweep: {left}"
    finally:
        _reap(proc)
    assert _rows(out / STORE) >= 2  # what was stored is there


SLOW = """
[study]
name = "slow"
compute = ["design"]

[grid]
segments = [32]
order = [2, 30, 29]   # the first in seconds; the others (929 and 961 states) take minutes
"""


def test_ctrl_c_is_acknowledged_at_once_and_the_sweep_ends_promptly(tmp_path):
    from workbench.sweep import run

    assert getattr(run, "STOP_SECONDS", STOP_SECONDS) == STOP_SECONDS
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW)
    out = tmp_path / "out"
    proc = _start(spec, out)
    try:
        _wait_rows(proc, out / STORE, 1, seconds=600)
        stored = _rows(out / STORE)
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=STOP_SECONDS + 115)
        elapsed = time.monotonic() - t0
        left = _wait_gone(proc.pid, 5.0)
    finally:
        _reap(proc)
    assert proc.returncode == 130, err
    assert " failed: " not in err, err  # the slow tasks ran, not refused at once
    lines = err.strip().splitlines()
    stopping = [n for n, line in enumerate(lines) if line.startswith("stopping: ")]
    assert stopping, err
    assert "task" in lines[stopping[0]] and "running" in lines[stopping[0]]
    assert f"waiting up to {STOP_SECONDS:g} s" in lines[stopping[0]]
    assert any(line.startswith("stopped: ") and "--resume" in line for line in lines), err
    assert lines[-1] == "workbench sweep: interrupted (SIGINT); results so far are kept"
    assert "Traceback" not in err
    assert elapsed < STOP_SECONDS + 25, elapsed  # not the minutes the running tasks need
    assert left == []  # the abandoned workers are gone
    assert _rows(out / STORE) >= stored  # every finished task kept
    ds = _open(out)
    assert int((ds["task_status"].values > 0).sum()) == _rows(out / STORE)
