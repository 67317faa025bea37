"""A full disk (or a read-only one) mid-run: one line naming the folder and the free space,
exit 1, the completed trials intact and readable, the status final; a run refused by the
space check takes back what it made.

Two ways: an injected failure of the disk allocation the store makes before HDF5 writes
(no privilege needed), and a real small file system (a tmpfs, mounted when the tests run
as root; skipped with the reason otherwise).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.runfolder import RunStore, load_run

TIMEOUT = 240.0  # s: the longest any command of these tests may take


def _no_traceback(err: str) -> None:
    assert "Traceback" not in err and "Exception ignored" not in err, err[-3000:]


def _last_line(err: str) -> str:
    return err.strip().splitlines()[-1]


# -- injected: the allocation before a trial's write fails ---------------------------------------
_INJECT = """
import ctypes, errno, sys
import workbench.runfolder.disk as store
calls = []
def fallocate(fd, mode, offset, length):
    calls.append(1)
    if len(calls) > {after}:
        ctypes.set_errno(errno.{code})
        return -1
    return 0
store._fallocate[:] = [fallocate]
from workbench.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("code", ["ENOSPC", "EROFS"])
def test_an_injected_write_failure_ends_the_run_in_one_line(tmp_path, code):
    """The disk refuses the room for trial 4 (simulate writes each trial whole): exit 1, one
    line with the folder and why (and the free space for a full disk); trials 1-3 intact and
    readable, the status ``failed`` with the reason, the exports written, no reserve left."""
    run = tmp_path / "run"
    script = textwrap.dedent(_INJECT.format(after=3, code=code))
    done = subprocess.run(
        [sys.executable, "-c", script, "simulate", "--plant", "midr:3", "--trials", "20",
         "--max-heat-flow", "inf", "--out", str(run)],
        capture_output=True, text=True, timeout=TIMEOUT,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr[-3000:]
    _no_traceback(done.stderr)
    line = _last_line(done.stderr)
    why = os.strerror(getattr(errno, code))
    assert f"run folder {run}: cannot write trial 4 to trials.h5: {why}" in line
    if code == "ENOSPC":
        assert "MB free)" in line
    stored = load_run(run)
    assert stored.state == "failed" and stored.trial_numbers == [1, 2, 3] and not stored.damaged
    assert why in stored.status["message"]
    assert json.loads((run / "metrics.json").read_text())["trials"] == [1, 2, 3]
    assert (run / "trials.mat").is_file() and not (run / ".reserve").exists()
    assert all(np.isfinite(t["u"]).all() and t["u"].size == 1200 for t in stored.trials)


def test_a_failed_allocation_mid_stream_is_one_line_too(tmp_path):
    """A streamed trial (``run --time-scale``): the room for its next samples is refused."""
    run = tmp_path / "run"
    script = textwrap.dedent(_INJECT.format(after=5, code="ENOSPC"))
    done = subprocess.run(
        [sys.executable, "-c", script, "run", "--plant", "midr:3", "--time-scale", "1000",
         "--max-missed", "1000000", "--trials", "3", "--out", str(run)],
        capture_output=True, text=True, timeout=TIMEOUT,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr[-3000:]
    _no_traceback(done.stderr)
    line = _last_line(done.stderr)
    assert f"run folder {run}: cannot write trial" in line and "(streamed)" in line, line
    assert "No space left on device" in line and "MB free)" in line
    stored = load_run(run)
    assert stored.state == "failed" and "No space left" in stored.status["message"]
    assert not stored.damaged and not (run / ".reserve").exists()
    assert (run / "metrics.json").is_file()


# -- a refused run takes back what it made ------------------------------------------------------
def test_a_run_refused_by_the_space_check_removes_what_it_made(tmp_path, monkeypatch, capsys):
    from workbench.cli import main

    real = os.statvfs
    small = type("S", (), {"f_bavail": 10, "f_frsize": 4096, "f_flag": 0})()

    def statvfs(path):
        return small if os.path.abspath(path).startswith(str(tmp_path)) else real(path)

    monkeypatch.setattr(os, "statvfs", statvfs)
    # a new folder (and its parents): all removed
    with pytest.raises(OptionError, match="MB free, the run needs about"):
        RunStore(tmp_path / "a" / "b" / "run", reserve=10**9)
    assert not (tmp_path / "a").exists()
    # a folder that was there, empty: it stays, empty
    (tmp_path / "mine").mkdir()
    with pytest.raises(OptionError, match="MB free"):
        RunStore(tmp_path / "mine", reserve=10**9)
    assert list((tmp_path / "mine").iterdir()) == []
    # the command line, with --out and without (a folder under runs/ it makes itself)
    monkeypatch.chdir(tmp_path)
    for out in (["--out", str(tmp_path / "new" / "run")], []):
        assert main(["simulate", "--plant", "design", *out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err and "MB free" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


# -- a real small disk --------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    """A 64 MB tmpfs of its own (root only), unmounted afterwards."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "disk"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(mnt)],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def fill(disk: Path, leave: int = 0) -> None:
    """Take the free space of ``disk`` but ``leave`` bytes (blocks allocated, not written)."""
    with contextlib.suppress(FileNotFoundError):
        (disk / "filler").unlink()
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        os.posix_fallocate(fd, 0, max(free - leave, 4096))
    finally:
        os.close(fd)


def _workbench(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait(proc: subprocess.Popen, until) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        if until():
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended early ({proc.returncode}): {proc.communicate()[1][-2000:]}")
        time.sleep(0.01)
    proc.kill()
    proc.communicate(timeout=TIMEOUT)
    pytest.fail("the run did not get there in time")


def _trials_listed(run: Path) -> int:
    try:
        return len(json.loads((run / "status.json").read_text())["trials_completed"])
    except (OSError, ValueError, KeyError):
        return 0


@pytest.mark.slow
def test_a_disk_that_fills_up_during_simulate(small_disk):
    """``simulate`` on a 64 MB tmpfs, the disk filled up but for a few trials while it is
    resumed: one line (it was a segfault after pages of h5py tracebacks), exit 1, the
    trials intact, the status failed; with room again the run goes on to the end."""
    run = small_disk / "R"
    first = _workbench("simulate", "--plant", "midr:3", "--trials", "200",
                       "--max-heat-flow", "inf", "--out", str(run))  # fmt: skip
    _wait(first, lambda: _trials_listed(run) >= 3)
    first.send_signal(signal.SIGTERM)
    first.communicate(timeout=TIMEOUT)
    assert first.returncode == 143
    before = load_run(run).trial_numbers
    assert before == list(range(1, len(before) + 1))
    fill(small_disk, leave=256 * 1024 + 4 * 130_000)  # the reserve and some 4 trials
    resumed = _workbench("simulate", "--resume", str(run), "--max-heat-flow", "inf")
    err = resumed.communicate(timeout=TIMEOUT)[1]
    assert resumed.returncode == 1, err[-3000:]
    _no_traceback(err)
    line = _last_line(err)
    assert f"run folder {run}: cannot write trial" in line and "No space left on device" in line
    assert "MB free)" in line
    stored = load_run(run)
    assert stored.state == "failed" and not stored.damaged and not stored.problems
    n = len(stored.trial_numbers)
    assert stored.trial_numbers == list(range(1, n + 1)) and n > len(before)
    assert "No space left on device" in stored.status["message"]
    assert not (run / ".reserve").exists()
    (small_disk / "filler").unlink()
    again = _workbench("simulate", "--resume", str(run), "--max-heat-flow", "inf")
    err = again.communicate(timeout=TIMEOUT)[1]
    assert again.returncode == 0, err[-3000:]
    assert load_run(run).trial_numbers == list(range(1, 201))


@pytest.mark.slow
def test_a_disk_that_fills_up_during_a_streamed_run(small_disk):
    """``run --time-scale`` streams sample by sample: the disk filled up mid-trial gives one
    line naming the folder and the free space (it was "internal error ... please report it")."""
    run = small_disk / "S"
    proc = _workbench("run", "--plant", "midr:3", "--time-scale", "100", "--max-missed",
                      "1000000", "--trials", "3", "--out", str(run))  # fmt: skip
    _wait(proc, lambda: (run / "trial_001.partial.h5").exists())
    time.sleep(0.5)
    fill(small_disk)
    err = proc.communicate(timeout=TIMEOUT)[1]
    assert proc.returncode == 1, err[-3000:]
    _no_traceback(err)
    line = _last_line(err)
    assert f"run folder {run}: cannot write trial 1 (streamed): No space left on device" in line
    assert "MB free)" in line
    stored = load_run(run)
    assert stored.state == "failed" and "No space left" in stored.status["message"]
    assert "trial 1 was cut after" in stored.status["message"]
    assert not (run / ".reserve").exists()


def test_a_run_refused_on_a_small_disk_leaves_nothing(small_disk, capsys):
    """The space check on a disk too small for the run: exit 2, one line, and the folders
    the run made are gone (the lock file of the refused run stayed behind)."""
    fill(small_disk, leave=2 * 1024 * 1024)
    out = small_disk / "a" / "run"
    done = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "simulate", "--plant", "design", "--trials",
         "200", "--out", str(out)], capture_output=True, text=True, timeout=TIMEOUT,
    )  # fmt: skip
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "--out must be a writable folder with free space" in done.stderr
    assert "MB free, the run needs about" in done.stderr
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]
