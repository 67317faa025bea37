"""The device's watchdog is fed from connect until stop, however long the runner is busy.

Issue 20: a real rig's watchdog must never trip in a healthy run. The trial's
own commands feed it every T_s; between them the runner's feeder thread
(:mod:`workbench.runner.keepalive`) does: before the first sample, while a trial is
recorded and a redesign computed, through a cool-down. Each test runs against
an emulator (127.0.0.1, port 0) whose watchdog is 2 s (3 s where a trial's own
commands, 2 s apart, must feed it on a loaded machine) and checks what the emulator saw: no
trip, and, while every heater was off with the enable relay closed (between
trials: what only the keep-alive feeds), never more than half the watchdog
without a write (the feeder writes at most a quarter of it apart).

The references are a constant 0.3 K, so that no command of a trial is zero:
the idle stretches the emulator measures are the runner's pauses only.
"""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from workbench.cli import main
from workbench.core.clock import ScaledClock
from workbench.core.errors import CommunicationError, PlantFault
from workbench.core.protocols import KeepAlive
from workbench.plants import make_plant
from workbench.rig.emulator import parse_fault
from workbench.runfolder import load_run
from workbench.runner.cooldown import CooldownSettings
from workbench.runner.interlocks import InterlockSettings
from workbench.runner.keepalive import Feeder

WATCHDOG = 2.0
#: Longest time an idle device may go without a write in a healthy run, s: half the
#: watchdog (the keep-alive interval is at most a quarter of it; the rest is slack for a
#: loaded machine's scheduling).
QUIET = WATCHDOG / 2


def _served(make_config, emulators, scale: float, **conn: Any) -> tuple[Any, Path]:
    """An emulator (midr:3 at ``scale``) of a configuration, and that configuration's file
    pointed at it."""
    _, served = make_config(**conn)
    em = emulators(served, time_scale=scale)
    path, _ = make_config(port=em.port, **conn)
    return em, path


def _reference(path: Path, samples: int) -> Path:
    path.write_text("0.3\n" * samples)
    return path


def test_watchdog_fed_through_a_pause_between_trials(
    make_config, emulators, tmp_path: Path, capsys
) -> None:
    # a watchdog of 3 s at time-scale 0.5: a sample is 2 s of wall time, the 6 s pause 12 s.
    # The keep-alive interval is then 0.75 s (a quarter of the watchdog), so an idle
    # silence over half the watchdog (1.5 s) means the pause was fed by its own zero
    # commands only (every 2 s); a trial's commands, every 2 s, leave 1 s for a late reply
    # and its retry on a loaded machine before the watchdog trips
    watchdog, quiet = 3.0, 1.5
    em, path = _served(make_config, emulators, 0.5, watchdog=watchdog)
    out = tmp_path / "run"
    argv = ["run", "--plant", "rig:modbus", "--rig", str(path), "--time-scale", "0.5"]
    argv += ["--trials", "2", "--reference", str(_reference(tmp_path / "ref.csv", 3))]
    argv += ["--cooldown", "pause", "--cooldown-pause", "6", "--max-missed", "1000"]
    argv += ["--out", str(out), "--json"]
    wall = time.monotonic()
    code = main(argv)
    wall = time.monotonic() - wall
    err = capsys.readouterr().err
    assert code == 0, err[-2000:]
    assert wall >= 12.0  # the pause was real
    st = em.state()
    assert st.watchdog_trips == 0, st.events
    assert 0.0 < st.longest_idle_silence <= quiet, st.longest_idle_silence
    assert st.longest_silence < watchdog  # in the trials: every sample's own command
    assert np.all(st.heaters == 0.0) and not st.enabled  # stopped: relay open
    assert load_run(out).status["status"] == "complete"


class _SlowLaw:
    """The paper's law, with an update that takes ``seconds`` (a redesign); records the
    emulator's heaters while it computes."""

    def __init__(self, law: Any, seconds: float, em: Any) -> None:
        self.law, self.seconds, self.em = law, seconds, em
        self.name, self.needs = law.name, law.needs
        self.heaters_during: list[np.ndarray] = []

    def next_input(self, signals: Any) -> np.ndarray:
        time.sleep(self.seconds / 2)
        self.heaters_during.append(self.em.state().heaters.copy())
        time.sleep(self.seconds / 2)
        return self.law.next_input(signals)

    def describe(self) -> dict[str, object]:
        return self.law.describe()


def test_watchdog_fed_before_the_first_sample_and_during_a_redesign(
    make_config, emulators, tmp_path: Path, monkeypatch
) -> None:
    from workbench.control.innerloop import InnerLoop
    from workbench.control.learning import LearningFilter
    from workbench.control.qfilter import QFilter
    from workbench.laws import ConvergenceWarning, LawContext, PaperLaw
    from workbench.runfolder import RunStore
    from workbench.runner.trials import TrialSettings, run_trials
    from workbench.signals.disturbances import DisturbanceSettings
    from workbench.signals.reference import Reference

    em, path = _served(make_config, emulators, 5.0, watchdog=WATCHDOG)
    plant = make_plant("rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(5))
    # the first trial's file takes 2 s to make (a disk behind another process's writes):
    # between connect and sample 1 nothing of the trial writes to the device meanwhile
    begin = RunStore.begin_trial
    delays = [2.0]

    def slow_begin(self: Any, *args: Any, **kwargs: Any) -> None:
        if delays:
            time.sleep(delays.pop())
        begin(self, *args, **kwargs)

    monkeypatch.setattr(RunStore, "begin_trial", slow_begin)
    loop, qfilter, learning = InnerLoop.paper(), QFilter(), LearningFilter([0.2])
    reference = Reference(np.full(8, 0.3), 1.0, "constant")
    # one tap is not certified to converge on this loop (1.03): forced, the law's
    # convergence is not what this test is about
    with pytest.warns(ConvergenceWarning):
        paper = PaperLaw(LawContext(loop, 8, (-40.0, 40.0), qfilter, learning), {"force": 1})
    law = _SlowLaw(paper, 2.5, em)
    done = run_trials(
        plant, loop, qfilter, learning, reference,
        DisturbanceSettings(from_trial=99, noise_std=0.0),
        TrialSettings(trials=2, u_min=-40.0, u_max=40.0, cooldown=CooldownSettings(mode="none"),
                      interlocks=InterlockSettings(max_missed=1000)),  # pacing: not tested here
        out=tmp_path / "run", law=law,
    )  # fmt: skip
    assert [t.k for t in done.trials] == [1, 2] and not delays
    st = em.state()
    assert st.watchdog_trips == 0, st.events
    assert 0.0 < st.longest_idle_silence <= QUIET, st.longest_idle_silence
    assert plant.keep_alives > 0
    # switched off as soon as the trial ended: nothing on while the next input is computed
    assert law.heaters_during and all(np.all(h == 0.0) for h in law.heaters_during)
    # after stop nothing is sent
    last, writes = st.last_write_wall, st.writes
    time.sleep(4 * plant.keep_alive_interval)
    after = em.state()
    assert after.last_write_wall == last and after.writes == writes


def _plant(make_config, emulators, scale: float = 10.0, **conn: Any) -> tuple[Any, Any]:
    em, path = _served(make_config, emulators, scale, **conn)
    plant = make_plant(
        "rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(scale)
    )
    return em, plant


def test_a_keep_alive_rewrites_zero_only_and_nothing_after_stop(make_config, emulators) -> None:
    # at x2 a keep-alive that comes within a quarter second of the last write finds it
    # "just written" (half the interval): wide enough for a loaded machine between two lines
    em, plant = _plant(make_config, emulators, scale=2.0, watchdog=WATCHDOG)
    assert isinstance(plant, KeepAlive)
    assert plant.keep_alive_interval == pytest.approx(0.5)  # T_s of wall time at x2
    assert not plant.keep_alive()  # not connected: nothing
    plant.connect()
    try:
        time.sleep(plant.keep_alive_interval)
        n = em.state().writes
        assert plant.keep_alive() and em.state().writes == n + 1  # zeros rewritten
        assert not plant.keep_alive()  # just written: nothing to feed yet
        plant.reset()
        plant.step_timed(np.array([5.0, 0.0, 0.0, 0.0, 0.0]))
        time.sleep(plant.keep_alive_interval)
        n = em.state().writes
        assert not plant.keep_alive()  # a heater command in force is never rewritten
        assert em.state().writes == n and em.state().heaters[0] == 5.0
        plant.all_off()
        time.sleep(plant.keep_alive_interval)
        assert plant.keep_alive() and np.all(em.state().heaters == 0.0)
    finally:
        plant.stop()
    n = em.state().writes
    assert not plant.keep_alive() and em.state().writes == n


def test_a_keep_alive_finds_a_tripped_watchdog(make_config, emulators, rigkit) -> None:
    em, plant = _plant(make_config, emulators, watchdog=0.5, timeout=0.1, retries=1)
    plant.connect()
    try:  # nobody feeds it: the emulator opens the relay after 0.5 s
        rigkit.wait_for(lambda: em.state().watchdog_trips > 0, 10.0, "the watchdog")
        with pytest.raises(CommunicationError, match="opened by itself while the heaters"):
            plant.keep_alive()
        assert not em.state().enabled  # the keep-alive did not close it again
    finally:
        plant.stop()


def test_a_keep_alive_that_gets_no_reply_is_tried_again_then_stops_the_run(
    make_config, emulators
) -> None:
    # every reply 1 s late (10 samples at x10): past the 0.2 s timeout of each attempt
    _, served = make_config(watchdog=10.0)
    names = [served.ambient.name, *(s.name for s in served.sensors)]
    em = emulators(served, faults=(parse_fault("slow@1=10", names),), time_scale=10.0)
    path, _ = make_config(port=em.port, watchdog=10.0)
    plant = make_plant("rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(10))
    plant.connect()  # zero over zero: no heater command yet
    try:
        plant.reset()
        with contextlib.suppress(PlantFault):  # command 1: from here every reply is late
            plant.step_timed(np.array([1.0, 0.0, 0.0, 0.0, 0.0]))
        with contextlib.suppress(PlantFault):  # zero commanded, not confirmed
            plant.all_off()
        time.sleep(plant.keep_alive_interval)
        assert not plant.keep_alive() and plant.keep_alive_misses == 1  # tried again later
        deadline = time.monotonic() + 30.0
        with pytest.raises(CommunicationError, match="no keep-alive reached the device for"):
            while time.monotonic() < deadline:
                plant.keep_alive()
        assert plant.keep_alives == 0
    finally:
        with contextlib.suppress(PlantFault):
            plant.stop()


class _Counting:
    """A KeepAlive plant that counts its keep-alives (and fails on demand)."""

    keep_alive_interval = 0.02

    def __init__(self, fail_after: int | None = None) -> None:
        self.calls: list[float] = []
        self.fail_after = fail_after
        self.lock = threading.Lock()

    def keep_alive(self) -> bool:
        with self.lock:
            self.calls.append(time.monotonic())
            if self.fail_after is not None and len(self.calls) > self.fail_after:
                raise CommunicationError("rig:count", "keep-alive refused")
            return True


def test_the_feeder_pauses_stops_and_raises_a_failure_in_the_runner() -> None:
    plant = _Counting()
    feeder = Feeder(plant)
    assert feeder.active and feeder.period == pytest.approx(0.01)
    feeder.start()
    try:
        deadline = time.monotonic() + 10.0
        while len(plant.calls) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(plant.calls) >= 5
        with feeder.paused():
            n = len(plant.calls)
            time.sleep(0.2)
            assert len(plant.calls) == n  # the control loop writes itself
        deadline = time.monotonic() + 10.0
        while len(plant.calls) == n and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(plant.calls) > n  # fed again once the trial is over
    finally:
        feeder.stop()
    n = len(plant.calls)
    time.sleep(0.2)
    assert len(plant.calls) == n  # after stop, nothing
    feeder.check()  # no failure
    failing = Feeder(_Counting(fail_after=2))
    failing.start()
    deadline = time.monotonic() + 10.0
    while failing.failed is None and time.monotonic() < deadline:
        time.sleep(0.01)
    with pytest.raises(CommunicationError, match="keep-alive refused"):
        failing.check()
    failing.stop()


def test_a_plant_without_the_capability_gets_a_feeder_that_does_nothing() -> None:
    feeder = Feeder(object())
    assert not feeder.active
    feeder.start()
    with feeder.paused():
        pass
    feeder.check()
    feeder.stop()
    assert feeder.calls == 0


@pytest.mark.parametrize("interval", [0.0, -1.0, float("nan"), float("inf"), "1", True])
def test_a_bad_keep_alive_interval_is_refused(interval: object) -> None:
    plant = _Counting()
    plant.keep_alive_interval = interval  # type: ignore[assignment]
    with pytest.raises(ValueError, match="keep_alive_interval"):
        Feeder(plant)
