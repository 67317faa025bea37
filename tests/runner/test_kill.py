"""Kills mid-run: heaters zeroed and confirmed, folder readable; resume gives the same run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from workbench.core.clock import VirtualClock
from workbench.core.errors import OptionError
from workbench.plants import make_plant
from workbench.plants.paced import PacedPlant
from workbench.runfolder import load_run
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference

HERE = Path(__file__).parent
TIMEOUT = 90.0  # s: the longest any wait on the child may take


def start(mode, out, log, scale, trials):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    with open(Path(out).with_suffix(".stderr"), "w") as err:
        return subprocess.Popen(
            [
                sys.executable,
                str(HERE / "killable.py"),
                mode,
                str(out),
                str(log),
                str(scale),
                str(trials),
            ],  # fmt: skip
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )


def stderr_of(out):
    return Path(out).with_suffix(".stderr").read_text()


def wait_for(proc, out, done):
    """Wait (bounded) until the run has completed ``done`` trials."""
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the run ended early ({proc.returncode}): {stderr_of(out)}")
        try:
            status = json.loads((out / "status.json").read_text())
        except (OSError, ValueError):
            status = {}
        if len(status.get("trials_completed", [])) >= done:
            return
        time.sleep(0.02)
    proc.kill()
    pytest.fail("the run did not get there in time")


def finish(proc):
    try:
        return proc.wait(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)
        pytest.fail("the run did not end after the signal")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_run_leaves_the_heaters_off_and_the_folder_readable(tmp_path, sig):
    out, log = tmp_path / "run", tmp_path / "hardware.json"
    proc = start("rig", out, log, 400, 10)
    wait_for(proc, out, 1)
    time.sleep(0.3)  # in the cool-down or in trial 2
    proc.send_signal(sig)
    assert finish(proc) == 130
    hw = json.loads(log.read_text())
    assert hw["heaters"] == [0.0, 0.0, 0.0, 0.0]  # the last write to the hardware: zero
    assert hw["all_off"] >= 2  # after trial 1 and on the way out, confirmed by reading back
    assert hw["stopped"] is False
    stored = load_run(out)
    assert stored.status["status"] == "interrupted"
    assert stored.trial_numbers[0] == 1 and len(stored.trial_numbers) < 10
    assert stored.trials[0]["u"].size == 300 and np.isfinite(stored.trials[0]["u"]).all()


def uninterrupted(loop, qfilter, learning, trials):
    plant = PacedPlant(make_plant("midr:3"), VirtualClock())
    return run_trials(
        plant, loop, qfilter, learning, default_reference(300),
        DisturbanceSettings(from_trial=2), TrialSettings(trials=trials),
    )  # fmt: skip


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_resume_after_a_kill_gives_the_uninterrupted_run(tmp_path, loop, qfilter, learning, sig):
    trials = 10  # 0.3 s of wall time each: trials left to cut on a loaded machine
    out = tmp_path / "run"
    proc = start("sim", out, tmp_path / "unused.json", 1000, trials)
    wait_for(proc, out, 2)
    time.sleep(0.1)  # inside trial 3, streamed sample by sample
    proc.send_signal(sig)
    code = finish(proc)
    assert code == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    before = load_run(out)
    assert 2 <= len(before.trial_numbers) < trials
    resumed = run_trials(
        PacedPlant(make_plant("midr:3"), VirtualClock()), loop, qfilter, learning,
        default_reference(300), DisturbanceSettings(from_trial=2), TrialSettings(trials=trials),
        resume=out,
    )  # fmt: skip
    whole = uninterrupted(loop, qfilter, learning, trials)
    # the same run: the noise of trial k and the learning state do not depend on the kill
    assert resumed.metric("rms").tolist() == whole.metric("rms").tolist()
    after = load_run(out)
    assert after.status["status"] == "complete"
    assert after.trial_numbers == list(range(1, trials + 1))
    for k in range(trials):
        assert np.array_equal(after.trials[k]["v"], whole.trials[k].signals["v"])
        assert np.array_equal(after.trials[k]["y_measured"], whole.trials[k].signals["y_measured"])


def test_resume_refuses_other_settings_and_complete_runs(tmp_path, loop, qfilter, learning):
    out = tmp_path / "run"
    plant = PacedPlant(make_plant("midr:3"), VirtualClock())
    run_trials(plant, loop, qfilter, learning, default_reference(300), None,
               TrialSettings(trials=2), out=out)  # fmt: skip
    with pytest.raises(OptionError, match="resume must be a run folder of a run that did not"):
        run_trials(PacedPlant(make_plant("midr:3"), VirtualClock()), loop, qfilter, learning,
                   default_reference(300), None, TrialSettings(trials=2), resume=out)  # fmt: skip
    status = json.loads((out / "status.json").read_text())
    status["status"] = "interrupted"  # as if it had been
    (out / "status.json").write_text(json.dumps(status))
    with pytest.raises(OptionError, match=r"same settings \(disturbances differs\)"):
        run_trials(PacedPlant(make_plant("midr:3"), VirtualClock()), loop, qfilter, learning,
                   default_reference(300), DisturbanceSettings(seed=7), TrialSettings(trials=2),
                   resume=out)  # fmt: skip
    with pytest.raises(OptionError, match=r"same settings \(plant differs\)"):
        run_trials(make_plant("midr:4"), loop, qfilter, learning, default_reference(300), None,
                   TrialSettings(trials=2), resume=out)  # fmt: skip
    with pytest.raises(OptionError, match="resume must be a run folder"):
        run_trials(make_plant("midr:3"), loop, qfilter, learning, default_reference(300), None,
                   TrialSettings(trials=2), resume=tmp_path / "nothing")  # fmt: skip


def _streamed(partial: Path) -> int:
    """Samples of the streamed trial file ``partial`` readable now (0 while it is not)."""
    import h5py

    try:  # as the monitor reads it: SWMR, no lock taken
        with h5py.File(partial, "r", libver="latest", swmr=True, locking=False) as f:
            return int(f["y_measured"].shape[0])
    except (OSError, KeyError):
        return 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_stream_leaves_a_final_status_and_the_exports(tmp_path, sig):
    """``workbench run`` on a paced simulated plant streams trial 2 sample by sample when the
    signal comes: the status is final (``interrupted``, naming the cut trial), metrics.json
    and trials.mat hold trial 1, the reserve is given back, the cut trial's samples stay
    readable in its streamed file; a resume drops that file and runs trial 2 again."""
    import scipy.io

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "workbench.cli", "run", "--plant", "midr:3", "--time-scale",
           "400", "--max-missed", "1000000", "--trials", "3", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    partial = out / "trial_002.partial.h5"
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and proc.poll() is None:
        if _streamed(partial) >= 10:  # some samples of trial 2 on disk, however loaded
            break
        time.sleep(0.02)
    proc.send_signal(sig)
    try:
        err = proc.communicate(timeout=TIMEOUT)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("the run did not end after the signal")
    assert proc.returncode == 128 + sig, err[-2000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1].endswith(
        "results so far are kept"
    )
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "interrupted" and status["trials_completed"] == [1]
    assert "trial 2 was cut after" in status["message"] and status["heartbeat"] is None
    assert json.loads((out / "metrics.json").read_text())["trials"] == [1]
    mat = scipy.io.loadmat(out / "trials.mat")
    assert mat["u"].shape == (1, 1200) and mat["trial"].ravel().tolist() == [1.0]
    assert not (out / ".reserve").exists() and not list(out.glob("*.tmp"))
    import h5py

    with h5py.File(partial, "r", libver="latest", swmr=True) as f:
        cut = f["y_measured"].shape[0]
        assert 0 < cut < 1200 and np.isfinite(f["y_measured"][()]).all()
    assert f"cut after {cut} samples" in status["message"]
    stored = load_run(out)
    assert stored.state == "interrupted" and stored.trial_numbers == [1] and not stored.damaged
    if sig != signal.SIGTERM:
        return
    again = subprocess.run([sys.executable, "-m", "workbench.cli", "run", "--resume", str(out),
                            "--max-missed", "1000000"],  # safety settings are not kept
                           capture_output=True, text=True, timeout=TIMEOUT)  # fmt: skip
    assert again.returncode == 0, again.stderr[-2000:]
    done = load_run(out)
    assert done.state == "complete" and done.trial_numbers == [1, 2, 3]
    assert not partial.exists()
