"""Run folders: one owner, a heartbeat, durable writes, streamed trials, resume, space."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io

from workbench.core import defaults
from workbench.core.errors import OptionError, RunFailure
from workbench.runfolder import RunStore, load_run, run_state

SIGNALS = {"y": ("K", "output"), "u": ("W", "heat flow")}


def _signals(p=50, k=1):
    return {"y": np.arange(p) * 0.01 * k, "u": np.ones(p) * k}


def _owner_process(folder: Path, body: str) -> subprocess.Popen:
    """A Python process that runs ``body`` with ``store`` open on ``folder``, says ready, waits."""
    code = (
        textwrap.dedent(
            f"""
        import sys, time
        import numpy as np
        from workbench.runstore import RunStore
        store = RunStore({str(folder)!r})
        """
        )
        + textwrap.dedent(body)
        + "\nprint('ready', flush=True)\ntime.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    line = proc.stdout.readline()  # bounded: the process sleeps at most 120 s
    if line.strip() != "ready":
        proc.kill()
        pytest.fail("owner process did not start: " + proc.communicate()[1][-2000:])
    return proc


def _kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)  # reaps it and closes the pipes


# -- ownership ---------------------------------------------------------------------------------
def test_a_live_owner_refuses_a_second_run_and_a_dead_one_is_recognised(tmp_path):
    run = tmp_path / "run"
    proc = _owner_process(
        run,
        """
        store.write_trial(1, {"y": np.zeros(5)}, {"rms": 1.0})
        store.begin_trial(2, {"y": ("K", "out")})
        for i in range(7):
            store.append_sample(2, {"y": float(i)})
        """,
    )
    try:
        assert run_state(run) == "running"
        with pytest.raises(OptionError, match=rf"no other run.*PID {proc.pid} on host"):
            RunStore(run)
        with pytest.raises(OptionError, match=rf"no other run.*PID {proc.pid}"):
            RunStore.resume(run)
        status = json.loads((run / "status.json").read_text())
        assert status["owner"]["pid"] == proc.pid and status["heartbeat"] > 0
    finally:
        _kill(proc)
    # SIGKILL: the status still says running, a reader sees a dead run
    assert json.loads((run / "status.json").read_text())["status"] == "running"
    assert run_state(run) == "dead" and load_run(run).state == "dead"
    # the streamed samples of the cut trial survive the kill
    with h5py.File(run / "trial_002.partial.h5", "r", libver="latest", swmr=True) as f:
        assert f["y"][()].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    # a new run is not let in over the completed trial; resume takes the folder
    with pytest.raises(OptionError, match="without an earlier run"):
        RunStore(run)
    store = RunStore.resume(run)
    assert store.completed.trial_numbers == [1]
    assert store.completed.metrics[1] == {"rms": 1.0}
    assert not (run / "trial_002.partial.h5").exists()  # the partial trial is dropped
    assert run_state(run) == "running"
    store.write_trial(2, {"y": np.ones(5)}, {"rms": 0.5})
    store.close("complete")
    back = load_run(run)
    assert back.trial_numbers == [1, 2] and back.state == "complete"
    assert json.loads((run / "lock.json").read_text())["ended"] == "complete"


def test_every_reported_trial_survives_a_sigkill_with_trials_h5_open(tmp_path):
    """The store keeps trials.h5 open from the first trial to the end: a SIGKILL between
    trials leaves a file that reads back every trial reported, intact (CRC-32), and that a
    resumed run goes on writing."""
    run = tmp_path / "run"
    proc = _owner_process(
        run,
        """
        store.write_config({"seed": 5})
        for k in (1, 2, 3):
            store.write_trial(k, {"y": np.arange(50) * 0.01 * k, "u": np.ones(50) * k},
                              {"rms": 1.0 / k}, {"y": ("K", "output"), "u": ("W", "heat")})
        """,
    )
    _kill(proc)
    back = load_run(run)
    assert back.state == "dead" and back.config == {"seed": 5}
    assert back.trial_numbers == [1, 2, 3] and back.metrics[3] == {"rms": 1.0 / 3}
    for k in (1, 2, 3):
        assert np.array_equal(back.trials[k - 1]["u"], _signals(k=k)["u"])
    store = RunStore.resume(run)
    store.write_trial(4, _signals(k=4), {"rms": 0.25}, SIGNALS)
    store.close()
    assert load_run(run).trial_numbers == [1, 2, 3, 4]
    assert scipy.io.loadmat(run / "trials.mat")["y"].shape == (4, 50)


def test_a_run_killed_before_its_first_trial_leaves_a_folder_a_new_run_can_take(tmp_path):
    run = tmp_path / "run"
    proc = _owner_process(run, "store.write_config({'seed': 1})")
    _kill(proc)
    (run / "status.json.tmp").write_text("half")  # as a kill during a write leaves it
    store = RunStore(run)
    assert not (run / "status.json.tmp").exists()  # leftovers of the dead owner removed
    assert json.loads((run / "lock.json").read_text())["pid"] == os.getpid()
    store.write_config({"seed": 2})
    store.close()
    assert load_run(run).config == {"seed": 2}


def test_a_lock_file_of_a_dead_process_is_taken_over(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    (run / "lock.json").write_text(json.dumps({"pid": int(dead.stdout), "host": "x"}))
    (run / "status.json").write_text(json.dumps({"status": "running", "trials_completed": []}))
    assert run_state(run) == "dead"
    store = RunStore(run)
    store.close()


def test_two_reproduce_into_one_folder(tmp_path, capsys):
    from workbench.cli import main

    out = tmp_path / "rep"
    out.mkdir()
    code = "import sys, time; from pathlib import Path; from workbench.runfolder import FolderLock;"
    code += f"lock = FolderLock(Path({str(out)!r}), 'reproduce'); print('ready', flush=True);"
    code += "time.sleep(120)"
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert main(["reproduce", "--plant", "design", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"PID {proc.pid}" in err and "--out" in err
        assert sorted(p.name for p in out.iterdir()) == ["lock.json"]  # no work was done
    finally:
        _kill(proc)


def test_two_simulate_runs_into_one_out(tmp_path):
    """Two simulate commands at once: one is refused with one line, the other's run is whole."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "workbench.cli", "simulate", "--plant", "design",
           "--trials", "10", "--out", str(out)]  # fmt: skip
    procs = {
        seed: subprocess.Popen(
            [*cmd, "--seed", str(seed)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )  # fmt: skip
        for seed in (1, 7)
    }
    done = {seed: (p, *p.communicate(timeout=300)) for seed, p in procs.items()}
    codes = sorted(p.returncode for p, _, _ in done.values())
    assert codes == [0, 2], {s: e[-800:] for s, (_, _, e) in done.items()}
    (winner,) = [s for s, (p, _, _) in done.items() if p.returncode == 0]
    loser_err = next(e for p, _, e in done.values() if p.returncode == 2)
    assert loser_err.count("\n") == 1 and "Traceback" not in loser_err and "--out" in loser_err
    assert f"PID {procs[winner].pid}" in loser_err or "earlier run" in loser_err
    run = load_run(out)
    assert run.state == "complete" and run.trial_numbers == list(range(1, 11))
    assert run.config["seed"] == winner  # config.json and the trials are the winner's
    with h5py.File(out / "trials.h5") as f:
        assert sorted(f) == [f"trial_{k:03d}" for k in range(1, 11)]  # no stray group


# -- refusing folders that are not run folders ---------------------------------------------------
def test_a_folder_of_other_files_and_an_empty_name_are_refused(tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "config.json").write_text('{"my": "own"}')
    with pytest.raises(OptionError, match="out must be a new or empty folder.*config.json"):
        RunStore(mine)
    assert (mine / "config.json").read_text() == '{"my": "own"}'
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OptionError, match="out must be a folder name"):
        RunStore("")


def test_simulate_refuses_empty_out_and_a_foreign_folder(tmp_path, capsys, monkeypatch):
    from workbench.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("x")
    for out in ("", "mine"):
        assert main(["simulate", "--plant", "design", "--out", out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


# -- heartbeat, durability -----------------------------------------------------------------------
def test_the_heartbeat_moves_while_the_run_lives(tmp_path, monkeypatch):
    monkeypatch.setattr(defaults, "RUN_HEARTBEAT", 0.02)
    store = RunStore(tmp_path / "run")
    first = json.loads((store.path / "status.json").read_text())["heartbeat"]
    deadline = time.monotonic() + 10
    beat = first
    while time.monotonic() < deadline and beat == first:
        time.sleep(0.02)
        beat = json.loads((store.path / "status.json").read_text())["heartbeat"]
    assert beat > first
    store.close()
    assert json.loads((store.path / "status.json").read_text())["heartbeat"] is None


def test_every_write_is_durable_before_it_counts(tmp_path, monkeypatch):
    """A trial is fsynced into trials.h5 before write_trial returns (and before status.json
    lists it); config.json and the exports are fsynced before their rename and the folder
    after it (config.json's with the first trial, the exports' with the final status)."""
    store = RunStore(tmp_path / "run")
    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        return real_fsync(fd)

    def replace(a, b):
        events.append(("replace", str(b)))
        return real_replace(a, b)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    folder = ("fsync", str(store.path))
    config, status = str(store.path / "config.json"), str(store.path / "status.json")
    store.write_config({"seed": 1})
    store.write_trial(1, _signals(), {"rms": 1.0}, SIGNALS)
    # a new setup file: renamed (whole for readers at once), fsynced by a thread while the
    # run goes on, and on disk before the first trial's commit fsyncs the folder
    i = events.index(("replace", config))
    f = events.index(("fsync", config))
    h5 = events.index(("fsync", str(store.h5_path)))  # trial 1 on disk ...
    d = events.index(folder)  # ... and the names of config.json and trials.h5
    assert i < f < d and h5 < d
    deadline = time.monotonic() + 10  # status.json is rewritten by the store's thread
    while ("replace", status) not in events and time.monotonic() < deadline:
        time.sleep(0.01)
    assert events.index(("replace", status)) > h5  # listed only once it is on disk
    # a setup file that exists: fsynced under its temporary name before it replaces the old
    store.write_config({"seed": 2})
    j = events.index(("replace", config), i + 1)
    assert ("fsync", config + ".tmp") in events[i + 1 : j]
    n = len(events)
    store.write_trial(2, _signals(k=2), {"rms": 0.5}, SIGNALS)
    assert ("fsync", str(store.h5_path)) in events[n:]
    n = len(events)
    store.close()
    end = events[n:]
    for name in ("metrics.json", "trials.mat", "status.json"):
        path = str(store.path / name)
        j = end.index(("replace", path))
        assert ("fsync", path + ".tmp") in end[:j], name
        assert folder in end[j + 1 :], name
    assert load_run(store.path).trial_numbers == [1, 2]


def test_trials_h5_is_the_record_and_a_torn_last_trial_does_not_count(tmp_path):
    """status.json is advisory (not fsynced while the run goes): a crash of the machine may
    leave it behind trials.h5, whose trials count. A power loss mid-write may leave the last
    trial's name on disk without its data: its CRC-32 does not check, it is reported as torn
    (not read, the state not damaged), and resume drops it. Damage to any other trial is
    refused, never dropped (tests/trials/test_damage.py)."""
    store = RunStore(tmp_path / "run")
    for k in (1, 2, 3):
        store.write_trial(k, _signals(k=k), {"rms": 1.0 / k}, SIGNALS)
    store.close("interrupted", "after 3 complete trials")
    status = json.loads((store.path / "status.json").read_text())
    (store.path / "status.json").write_text(json.dumps({**status, "trials_completed": [1]}))
    assert load_run(store.path).trial_numbers == [1, 2, 3]  # the older status lags
    # as a power loss while trial 3 was written leaves it: not yet reported, data torn
    (store.path / "status.json").write_text(json.dumps({**status, "trials_completed": [1, 2]}))
    with h5py.File(store.h5_path, "a") as f:
        f["trial_003/y"][10:20] = 0.0  # data blocks that never reached the disk
    run = load_run(store.path)
    assert run.trial_numbers == [1, 2] and list(run.metrics) == [1, 2]
    assert run.torn == 3 and list(run.damaged) == [3] and "checksum" in run.damaged[3]
    assert run.state == "interrupted" and run.damage == "" and run_state(store.path) == run.state
    again = RunStore.resume(store.path)
    assert again.completed.trial_numbers == [1, 2]
    with h5py.File(store.h5_path, "r", locking=False) as f:
        assert sorted(f) == ["trial_001", "trial_002"]  # the torn group is gone
    again.write_trial(3, _signals(k=3), {"rms": 0.5}, SIGNALS)
    again.close()
    run = load_run(store.path)
    assert run.trial_numbers == [1, 2, 3] and run.metrics[3] == {"rms": 0.5}
    assert run.damaged == {} and run.state == "complete"
    assert np.array_equal(run.trials[2]["y"], _signals(k=3)["y"])
    assert scipy.io.loadmat(store.mat_path)["y"].shape == (3, 50)


def test_streamed_trial_equals_a_whole_trial(tmp_path):
    a, b = RunStore(tmp_path / "a"), RunStore(tmp_path / "b")
    sig = _signals(40)
    a.write_trial(1, sig, {"rms": 0.25}, {**SIGNALS, "rms": ("K", "RMS")})
    b.begin_trial(1, {**SIGNALS, "rms": ("K", "RMS")})
    b.append_samples(1, {"y": sig["y"][:10], "u": sig["u"][:10]})
    for i in range(10, 40):
        b.append_sample(1, {"y": sig["y"][i], "u": sig["u"][i]})
    assert load_run(b.path).trial_numbers == []  # not complete yet
    b.end_trial(1, {"rms": 0.25})
    assert not list(b.path.glob("*.partial.h5"))
    for s in (a, b):
        s.close()
    ra, rb = load_run(a.path), load_run(b.path)
    assert rb.trial_numbers == [1] and rb.metrics == ra.metrics and rb.units == ra.units
    for name in sig:
        assert np.array_equal(ra.trials[0][name], rb.trials[0][name])
    with RunStore(tmp_path / "c") as c, pytest.raises(ValueError, match="not described"):
        c.begin_trial(1, SIGNALS)
        c.append_samples(1, {"nope": 1.0})


def test_resume_after_an_interrupt_continues_the_numbering(tmp_path):
    store = RunStore(tmp_path / "run")
    store.write_config({"seed": 3})
    for k in (1, 2):
        store.write_trial(k, _signals(k=k), {"rms": 1.0 / k}, SIGNALS)
    store.close("interrupted", "after 2 complete trials")
    again = RunStore.resume(tmp_path / "run")
    assert again.completed.config == {"seed": 3}
    assert again.completed.trial_numbers == [1, 2]
    assert np.array_equal(again.completed.trials[1]["u"], _signals(k=2)["u"])
    again.write_trial(3, _signals(k=3), {"rms": 1.0 / 3})
    again.close()
    run = load_run(tmp_path / "run")
    assert run.trial_numbers == [1, 2, 3] and run.units["u"] == "W"
    mat = scipy.io.loadmat(tmp_path / "run" / "trials.mat")
    assert mat["u"].shape == (3, 50)
    with pytest.raises(OptionError, match="did not complete"):
        RunStore.resume(tmp_path / "run")


# -- cost per trial --------------------------------------------------------------------------------
def _bytes_written() -> int:
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("wchar:"):
            return int(line.split()[1])
    raise AssertionError("no wchar")


@pytest.mark.skipif(not Path("/proc/self/io").exists(), reason="needs /proc/self/io")
def test_the_cost_of_a_trial_does_not_grow_with_the_trials_before_it(tmp_path, monkeypatch):
    """200 trials: the bytes written and the files replaced per trial stay constant."""
    monkeypatch.setattr(defaults, "RUN_HEARTBEAT", 3600.0)  # no heartbeat writes in between
    monkeypatch.setattr(os, "fsync", lambda fd: None)  # durability is tested on its own
    store = RunStore(tmp_path / "run")
    replaced: list[str] = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (replaced.append(str(b)), real(a, b))[1])
    mine = str(store.path)
    rng = np.random.default_rng(0)
    sig = {f"s{i}": rng.random(400) for i in range(8)}
    cost, files = [], []
    status = str(store.path / "status.json")
    for k in range(1, 201):
        before, n = _bytes_written(), len(replaced)
        store.write_trial(k, sig, {"rms": 0.1, "max_abs_u": 2.0})
        cost.append(_bytes_written() - before)
        files.append(sum(r.startswith(mine) and r != status for r in replaced[n:]))
    # status.json only (rewritten by the store's status thread, as often as it can keep
    # up), never trials.mat or metrics.json
    assert set(files) == {0}
    early, late = np.median(cost[5:25]), np.median(cost[180:200])
    data = 8 * 400 * 8  # bytes of one trial's signals
    assert early < 1.5 * data, early
    # what grows is the trial list of status.json and HDF5's table of group names (tens of
    # bytes per earlier trial); an export of the whole run would add a trial's data each time
    per_earlier_trial = (late - early) / (190 - 15)
    assert per_earlier_trial < 0.005 * data, (early, late)
    store.close()
    assert load_run(store.path).trial_numbers == list(range(1, 201))
    assert scipy.io.loadmat(store.mat_path)["s3"].shape == (200, 400)


# -- space: a full disk or a read-only folder, before the work and during it -------------------
def test_a_full_or_read_only_out_is_refused_before_the_design(tmp_path, capsys, monkeypatch):
    import workbench.design
    from workbench.cli import main

    designs = []
    monkeypatch.setattr(workbench.design, "solve", lambda *a, **k: designs.append(1))
    real_write = os.write

    for err_no in (errno.ENOSPC, errno.EROFS):

        def write(fd, data, err_no=err_no):
            if os.readlink(f"/proc/self/fd/{fd}").startswith(str(tmp_path)):
                raise OSError(err_no, os.strerror(err_no))
            return real_write(fd, data)

        monkeypatch.setattr(os, "write", write)
        out = tmp_path / f"run{err_no}"
        assert main(["simulate", "--plant", "design", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err and os.strerror(err_no) in err
    monkeypatch.setattr(os, "write", real_write)
    assert designs == []
    # free space below what the run needs
    monkeypatch.setattr(
        os, "statvfs", lambda p: type("S", (), {"f_bavail": 10, "f_frsize": 4096})()
    )
    store_out = tmp_path / "small"
    with pytest.raises(OptionError, match="MB free, the run needs about"):
        RunStore(store_out, reserve=10**9)


def test_a_disk_that_fills_up_mid_run_fails_it_with_the_reason(tmp_path, capsys, monkeypatch):
    import workbench.runfolder as rs
    from workbench.cli import main

    real = rs.RunStore._write_trial

    def write_trial(self, k, *args):
        if k == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, k, *args)

    monkeypatch.setattr(rs.RunStore, "_write_trial", write_trial)
    out = tmp_path / "run"
    code = main(["simulate", "--plant", "design", "--trials", "4", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert "No space left on device" in last and str(out) in last
    run = load_run(out)
    assert run.status["status"] == "failed" and "No space left" in run.status["message"]
    assert run.trial_numbers == [1] and run.state == "failed"
    assert (out / "trials.mat").exists()  # exported on the way out


def test_exports_that_cannot_be_written_leave_status_failed_with_the_reason(tmp_path, monkeypatch):
    """metrics.json, trials.mat and the final status are fsynced together at the end: an
    export that cannot be written (or fsynced) leaves none renamed into place, the status
    ``failed`` with the reason, and every trial in trials.h5 (export_run writes them later)."""
    import scipy.io as sio

    from workbench.runfolder import export_run

    for where in ("write", "fsync"):
        store = RunStore(tmp_path / where)
        for k in (1, 2):
            store.write_trial(k, _signals(k=k), {"rms": 1.0 / k}, SIGNALS)
        if where == "write":
            monkeypatch.setattr(
                sio, "savemat", lambda *a, **k: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full"))
            )
        else:

            def fsync(fd, real=os.fsync):
                if os.readlink(f"/proc/self/fd/{fd}").endswith("trials.mat.tmp"):
                    raise OSError(errno.EIO, "I/O error")
                return real(fd)

            monkeypatch.setattr(os, "fsync", fsync)
        store.close("complete")
        monkeypatch.undo()
        status = json.loads((store.path / "status.json").read_text())
        assert status["status"] == "failed", where
        assert "exports not written" in status["message"] and "trials.mat" in status["message"]
        assert (
            not (store.path / "trials.mat").exists() and not (store.path / "metrics.json").exists()
        )
        assert load_run(store.path).trial_numbers == [1, 2]
        export_run(store.path)
        assert scipy.io.loadmat(store.path / "trials.mat")["u"].shape == (2, 50)


def test_a_write_error_is_a_run_failure_naming_the_folder(tmp_path, monkeypatch):
    store = RunStore(tmp_path / "run")
    monkeypatch.setattr(
        h5py, "File", lambda *a, **k: (_ for _ in ()).throw(OSError(errno.EIO, "I/O error"))
    )
    with pytest.raises(RunFailure, match=r"run folder .*run: cannot write trial 1.*I/O error"):
        store.write_trial(1, _signals(), {"rms": 1.0})
    monkeypatch.undo()
    store.close("failed", "I/O")


def test_reproduce_refuses_an_empty_name_and_a_foreign_folder(tmp_path, capsys, monkeypatch):
    from workbench.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "config.json").write_text("{}")
    for out in ("", "mine"):
        assert main(["reproduce", "--plant", "design", "--out", out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["config.json"]


def test_a_reader_holding_trials_h5_open_does_not_stop_the_run(tmp_path):
    """HDF5's file lock made the run's next write fail while someone looked at the file."""
    store = RunStore(tmp_path / "run")
    store.write_trial(1, _signals(), {"rms": 1.0})
    code = f"import h5py, time; f = h5py.File({str(store.h5_path)!r}, 'r'); print('open', "
    code += "flush=True); time.sleep(60)"
    reader = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert reader.stdout.readline().strip() == "open"
        store.write_trial(2, _signals(k=2), {"rms": 0.5})
        assert load_run(store.path).trial_numbers == [1, 2]
    finally:
        _kill(reader)
    store.close()
