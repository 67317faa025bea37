"""The control loop never waits on the disk: samples go to disk by the writer's thread.

A slow disk (a RunStore whose ``append_samples`` sleeps, injected here) is absorbed by
the writer's queue while the control loop keeps its deadlines (counted by the runner's
own ``late`` and ``time`` records), and everything is written in the end. A disk that
cannot keep up (an ``append_samples`` that blocks) is an interlock with one line naming
the queue: the run ends the safe way (heaters commanded to zero and confirmed), every
sample written so far readable. The writer thread is joined on every way out.

Every wait is bounded; no assertion depends on how fast the machine is, only on counts
with bounds generous against the throttle (10 sample periods per write).
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from workbench.core import defaults
from workbench.core.clock import ScaledClock, VirtualClock
from workbench.core.errors import InterlockTripped, RunFailure
from workbench.runfolder import RunStore, load_run
from workbench.runner.cooldown import CooldownSettings
from workbench.runner.interlocks import InterlockSettings
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference

QUICK_COOL = CooldownSettings(tolerance=0.5, hold=5.0, timeout=5000.0)
#: Longest any wait of these tests may take, s.
BOUND = 60.0
#: How long a hung disk hangs at most, s (the run must not wait for it).
HANG = 30.0
#: Plant seconds per wall second of the paced runs: T_s = 1 s is 50 ms of wall time.
SCALE = 20.0
#: Wall seconds every throttled append sleeps: 10 sample periods.
THROTTLE = 10 / SCALE


class SlowStore(RunStore):
    """A run folder on a slow disk: every append of samples sleeps ``delay`` s first."""

    delay = THROTTLE

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.appends: list[int] = []  # samples in each append

    def append_samples(self, k, arrays):  # type: ignore[no-untyped-def]
        time.sleep(self.delay)
        super().append_samples(k, arrays)
        self.appends.append(len(next(iter(arrays.values()))))


class StuckStore(RunStore):
    """A disk that hangs in trial 2: its appends after the first ``good`` ones block (until
    released by the test, or HANG s once)."""

    good = 3

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.appended = 0  # samples on disk
        self.calls = 0
        self.release = threading.Event()

    def append_samples(self, k, arrays):  # type: ignore[no-untyped-def]
        if k == 2:
            self.calls += 1
            if self.calls > self.good and not self.release.wait(HANG):
                self.release.set()  # hung once: a loop that waited on it goes on
        super().append_samples(k, arrays)
        if k == 2:
            self.appended += len(next(iter(arrays.values())))


def _run(rig, loop, qfilter, learning, reference, out, trials=1, **kw):  # type: ignore[no-untyped-def]
    return run_trials(
        rig, loop, qfilter, learning, reference,
        DisturbanceSettings(from_trial=2, noise_std=0.1),
        TrialSettings(trials=trials, cooldown=QUICK_COOL,
                      interlocks=InterlockSettings(max_missed=1_000_000)),
        out=out, **kw,
    )  # fmt: skip


def _writers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "workbench-writer"]


def _assert_safe(rig, success):  # type: ignore[no-untyped-def]
    """Every heater commanded to zero and confirmed, then stopped."""
    assert rig.all_offs >= 1
    assert np.all(rig.heaters == 0.0) and np.all(rig.writes[-1][2] == 0.0)
    assert rig.stopped is success


# -- a slow disk: the queue absorbs it -----------------------------------------------------------
def test_a_slow_disk_does_not_make_the_loop_late(tmp_path, fakerig, loop, qfilter, learning):
    """Each append sleeps 10 sample periods: with the writer's queue the loop keeps its
    deadlines (on main, flushing in the loop's spare time, about 9 in 10 samples are late
    and the lateness grows by each stall); every sample is written in the end."""
    p = 100  # 5 s of wall time at time-scale 20
    rig = fakerig.FakeRig(ScaledClock(SCALE))
    store = SlowStore(tmp_path / "run")
    run = _run(rig, loop, qfilter, learning, default_reference(p), store)
    trial = run.trials[0]
    late = trial.signals["late"]
    lateness = trial.signals["time"] - np.arange(p) * 1.0  # plant s past each deadline
    # the runner's own records: a loop that waits for the disk is half a stall late or more
    # after every stall (some 40 % of its samples); on a loaded machine a few samples late,
    # by far less
    stalled = int(np.count_nonzero(lateness > 0.5 * THROTTLE * SCALE))
    said = f"{int(late.sum())} late, {stalled} by half a stall or more, of {p}"
    assert stalled <= p // 10, said
    assert np.median(lateness) < 0.5, said
    # the delay was real and the queue absorbed it: samples written in batches
    assert sum(store.appends) == p and max(store.appends) >= 2
    assert len(store.appends) * THROTTLE >= 0.5 * p / SCALE  # the writer slept that long
    # everything on disk, as computed
    stored = load_run(tmp_path / "run")
    assert stored.state == "complete" and stored.trial_numbers == [1]
    for name in ("y_measured", "u", "late", "time", "runner_time"):
        assert np.array_equal(stored.trials[0][name], trial.signals[name]), name
    assert not _writers()
    _assert_safe(rig, True)


# -- a disk that cannot keep up: an interlock ----------------------------------------------------
def test_a_disk_that_cannot_keep_up_ends_the_run_safe(
    tmp_path, monkeypatch, fakerig, loop, qfilter, learning
):
    """Trial 2's appends hang: the queue of 100 fills, the run ends on the interlock naming
    it (never a silent drop), heaters zero and confirmed, trial 1 and every sample of trial 2
    written before the hang readable; the writer is given up after its bounded wait."""
    monkeypatch.setattr(defaults, "WRITER_QUEUE_SAMPLES", 100, raising=False)  # (not on main)
    monkeypatch.setattr(defaults, "WRITER_STOP_TIMEOUT", 1.0, raising=False)  # (not on main)
    rig = fakerig.FakeRig(ScaledClock(100.0))  # 10 ms of wall time per sample: 1 s queued
    store = StuckStore(tmp_path / "run")
    t0 = time.monotonic()
    try:
        with pytest.raises(InterlockTripped) as caught:
            _run(rig, loop, qfilter, learning, default_reference(300), store, trials=2)
        took = time.monotonic() - t0
        on_disk = store.appended
    finally:
        store.release.set()  # the hung write goes on (and writes nothing after it)
    line = str(caught.value)
    assert "\n" not in line
    behind = re.search(r"disk: the writer is (\d+) samples behind \(queue of 100 full\)", line)
    assert behind and int(behind[1]) >= 101, line  # 100 queued, and those of the hung write
    assert line.startswith("rig:fake: ") and " in trial 2 at sample " in line
    assert took < HANG  # not stuck with the disk
    _assert_safe(rig, False)
    stored = load_run(tmp_path / "run")
    assert stored.state == "failed" and behind[0] in stored.status["message"]
    assert stored.trial_numbers == [1] and not stored.damaged
    assert stored.trials[0]["u"].size == 300
    # trial 2: what was appended before the hang, in its streamed file
    assert f"trial 2 was cut after {on_disk} samples" in stored.status["message"]
    with h5py.File(tmp_path / "run" / "trial_002.partial.h5", "r", swmr=True) as f:
        y = f["y_measured"][()]
    assert 0 < y.size == on_disk and np.isfinite(y).all()
    for t in _writers():  # the abandoned writer ends once its write returns
        t.join(BOUND)
    assert not _writers()


def test_a_failed_write_is_raised_in_the_control_thread(
    tmp_path, monkeypatch, fakerig, loop, qfilter, learning
):
    """A write of the writer that fails (a disk error) ends the run with that error, as a
    write from the loop did; the heaters are switched off and confirmed."""
    real = RunStore.append_samples
    calls = []

    def failing(self, k, arrays):  # type: ignore[no-untyped-def]
        calls.append(k)
        if len(calls) > 0:  # the disk fails from the first append of trial 1 on
            raise RunFailure(f"run folder {self.path}: cannot write trial {k} (streamed): EIO")
        real(self, k, arrays)

    monkeypatch.setattr(RunStore, "append_samples", failing)
    rig = fakerig.FakeRig(VirtualClock())
    with pytest.raises(RunFailure, match=r"cannot write trial 1 \(streamed\): EIO"):
        _run(rig, loop, qfilter, learning, default_reference(300), tmp_path / "run")
    _assert_safe(rig, False)
    stored = load_run(tmp_path / "run")
    assert stored.state == "failed" and "EIO" in stored.status["message"]
    assert not _writers()


def test_the_writer_writes_a_sample_as_soon_as_it_has_it(
    tmp_path, fakerig, loop, qfilter, learning
):
    """Before the command of sample i, samples 0 .. i-1 reach the disk without anything
    more coming: a SIGKILL then loses at most the sample of the last period. (A writer
    that waited for a batch or a timer would leave the plant waiting here: bounded.)"""

    class Counting(RunStore):
        rows = 0

        def append_samples(self, k, arrays):  # type: ignore[no-untyped-def]
            super().append_samples(k, arrays)
            self.rows += len(next(iter(arrays.values())))

    store = Counting(tmp_path / "run")
    rig = fakerig.FakeRig(VirtualClock())
    step = rig.step_timed
    waited = []

    def step_timed(inputs):  # type: ignore[no-untyped-def]
        end = time.monotonic() + 10.0
        while store.rows < rig.k and time.monotonic() < end:
            time.sleep(0.0005)
        if store.rows < rig.k:
            raise AssertionError(f"{store.rows} samples on disk before the command of {rig.k}")
        waited.append(rig.k)
        return step(inputs)

    rig.step_timed = step_timed
    _run(rig, loop, qfilter, learning, default_reference(60), store)
    assert waited == list(range(60))


# -- every way out joins the writer --------------------------------------------------------------
def test_the_writer_is_joined_after_ctrl_c_and_after_a_fault(
    tmp_path, fakerig, loop, qfilter, learning
):
    for k, fault in enumerate(("interrupt", "comm")):
        rig = fakerig.FakeRig(VirtualClock(), faults={(1, 40): fault})
        error = KeyboardInterrupt if fault == "interrupt" else RunFailure
        with pytest.raises(error):
            _run(rig, loop, qfilter, learning, default_reference(100), tmp_path / f"r{k}")
        assert not _writers()
        _assert_safe(rig, False)
        with h5py.File(tmp_path / f"r{k}" / "trial_001.partial.h5", "r", swmr=True) as f:
            assert f["u"].shape == (39,)  # every sample before the fault: written


def test_the_queue_size_is_checked():
    from workbench.runner.writer import SampleWriter

    with pytest.raises(ValueError, match="queue must be >= 1"):
        SampleWriter(None, "rig", size=0)
    w = SampleWriter(None, "rig", size=1)
    assert w.stop() and w.behind == 0  # never started: nothing to join


# -- the command line on the emulated rig ---------------------------------------------------------
def test_workbench_run_on_a_disk_that_cannot_keep_up_exits_1_in_one_line(
    tmp_path, monkeypatch, capsys
):
    """``workbench run --plant rig:modbus`` against the emulator (time-scale 50), trial 2's
    appends hang: exit 1, the closing line says the heaters are off and confirmed, then one
    error line naming the writer's queue; the emulator's heaters are at zero, trial 1 and the
    samples of trial 2 written before the hang are readable."""
    from workbench.cli import main
    from workbench.plants.drivers import read_config
    from workbench.rig.emulator import Emulator
    from workbench.rig.modbus.config import parse

    shipped = (Path(__file__).resolve().parents[2] / "models" / "rig_modbus.toml").read_text()

    def config(port: int) -> Path:
        path = tmp_path / f"rig_{port}.toml"
        path.write_text(shipped.replace("port = 5020", f"port = {port}"))
        return path

    em = Emulator(parse(*read_config(config(5020))), host="127.0.0.1", port=0, plant="pde",
                  time_scale=50.0)  # fmt: skip
    em.start(timeout=30.0)
    real = RunStore.append_samples
    release = threading.Event()
    calls = []

    def hangs(self, k, arrays):  # type: ignore[no-untyped-def]
        if k == 2:
            calls.append(1)
            if len(calls) > 2 and not release.wait(HANG):
                release.set()
        real(self, k, arrays)

    monkeypatch.setattr(RunStore, "append_samples", hangs)
    # a queue of 100 samples is 2 s of wall time at x50: no stall of a loaded machine's
    # disk fills it in trial 1; trial 2's hang does, within its 150 samples
    monkeypatch.setattr(defaults, "WRITER_QUEUE_SAMPLES", 100, raising=False)  # (not on main)
    monkeypatch.setattr(defaults, "WRITER_STOP_TIMEOUT", 1.0, raising=False)  # (not on main)
    samples = 150
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{0.5 * min(k + 1, 10) / 10:.3f}" for k in range(samples)) + "\n")
    out = tmp_path / "run"
    argv = ["run", "--plant", "rig:modbus", "--rig", str(config(em.port)), "--time-scale", "50"]
    argv += ["--trials", "3", "--reference", str(ref), "--cooldown", "none"]
    argv += ["--max-missed", "1000", "--out", str(out)]
    try:
        capsys.readouterr()
        code = main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        heaters = em.state().heaters
    finally:
        release.set()
        em.stop(timeout=10.0)
    assert code == 1, err[-3:]
    errors = [line for line in err if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1 and err[-1] == errors[0], err[-3:]
    assert re.search(
        r"^workbench run: error: rig:modbus: disk: the writer is \d+ samples behind "
        r"\(queue of 100 full\).* in trial 2 at sample \d+$", errors[0]
    ), errors[0]  # fmt: skip
    assert err[-2].startswith("workbench run: heaters off, confirmed at zero"), err[-2]
    assert not np.any(heaters)
    stored = load_run(out)
    assert stored.state == "failed" and stored.trial_numbers == [1] and not stored.damaged
    assert stored.trials[0]["y_measured"].size == samples
    with h5py.File(out / "trial_002.partial.h5", "r", swmr=True) as f:
        cut = f["y_measured"].shape[0]
    assert 0 < cut < samples and f"cut after {cut} samples" in stored.status["message"]
