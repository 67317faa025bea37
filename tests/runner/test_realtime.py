"""The runner on real-time plants: pacing, the record, cool-down, and every way out safe."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest

from workbench.core.clock import VirtualClock
from workbench.core.errors import (
    CommunicationError,
    ImplausibleValue,
    InterlockTripped,
    OptionError,
    RunFailure,
)
from workbench.plants import make_plant
from workbench.plants.paced import PacedPlant
from workbench.runfolder import load_run
from workbench.runner.cooldown import CooldownSettings
from workbench.runner.interlocks import InterlockSettings
from workbench.runner.progress import RunProgress
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference

QUICK_COOL = CooldownSettings(tolerance=0.5, hold=5.0, timeout=5000.0)


def run_rig(rig, loop, qfilter, learning, reference, out=None, trials=3, **settings):
    settings.setdefault("cooldown", QUICK_COOL)
    return run_trials(
        rig,
        loop,
        qfilter,
        learning,
        reference,
        DisturbanceSettings(from_trial=2, noise_std=0.1),
        TrialSettings(trials=trials, **settings),
        out=out,
    )


def assert_safe(rig, success):
    """Every heater commanded to zero and confirmed, then stopped."""
    assert rig.all_offs >= 1
    assert np.all(rig.heaters == 0.0)
    assert np.all(rig.writes[-1][2] == 0.0)
    assert rig.stopped is success


def test_a_rig_run_records_time_read_back_and_no_synthetic_noise(
    tmp_path, fakerig, loop, qfilter, learning, reference
):
    clock = VirtualClock(1000.0)
    rig = fakerig.FakeRig(clock)
    run = run_rig(rig, loop, qfilter, learning, reference, out=tmp_path / "run")
    assert rig.connects == 1
    assert_safe(rig, True)
    stored = load_run(tmp_path / "run")
    assert stored.status["status"] == "complete" and stored.trial_numbers == [1, 2, 3]
    assert stored.config["plant_simulated"] is False and stored.config["noise_added"] is False
    for t, trial in zip(stored.trials, run.trials, strict=True):
        p = reference.samples
        # paced on absolute deadlines: the reading of sample i at exactly i T_s
        assert np.array_equal(t["time"], np.arange(p) * 1.0)
        assert not t["late"].any()
        # no true output, no noise: the measurement is what the rig read
        assert "y" not in t and "noise" not in t and "e" not in t
        assert np.array_equal(t["e_measured"], t["reference"] - t["y_measured"])
        assert trial.metrics["rms"] == trial.metrics["rms_measured"]
        # the inputs read back are those that were sent
        assert np.array_equal(t["applied_Qdot_1"], t["u"])
        assert np.array_equal(t["applied_Qdot_3"], t["disturbance_heat_flow"])
        assert not t["applied_Qdot_2"].any() and not t["applied_Qdot_4"].any()
        assert np.array_equal(t["theta_a"], np.zeros(p))  # the ambient sensor
    # what the rig received is what the record says
    sent = np.array([w[2][0] for w in rig.writes if w[0] == 1][:300])
    assert np.array_equal(sent, stored.trials[0]["u"])


def test_late_samples_are_recorded_and_too_many_in_a_row_trip(
    tmp_path, fakerig, loop, qfilter, learning, reference
):
    rig = fakerig.FakeRig(VirtualClock(), faults={(1, 50): "late"})
    stored = run_rig(rig, loop, qfilter, learning, reference, trials=1)
    late = stored.trials[0].signals["late"]
    # 3 s lost before the reading of sample 50: samples 50 and 51 are late, 52 is on time
    assert late[50] == late[51] == 1 and late.sum() == 2 and stored.trials[0].metrics["late"] == 2
    t = stored.trials[0].signals["time"]
    assert t[50] == t[51] == t[52] == 52.0 and t[53] == 53.0  # deadlines stay absolute
    # work longer than T_s on every sample: three missed deadlines in a row stop the run
    rig = fakerig.FakeRig(VirtualClock(), work=1.5)
    with pytest.raises(InterlockTripped, match="3 deadlines missed in a row") as exc:
        run_rig(rig, loop, qfilter, learning, reference, out=tmp_path / "late")
    assert exc.value.sample == 3
    assert_safe(rig, False)
    assert "deadlines missed" in load_run(tmp_path / "late").status["message"]


@pytest.mark.parametrize(
    ("fault", "error", "match"),
    [
        ("nan", ImplausibleValue, "reading theta_mid_2 = nan"),
        ("hot", InterlockTripped, "theta_mid_1 = 80.000 K"),
        ("comm", CommunicationError, "connection lost"),
    ],
)
def test_a_fault_in_trial_2_ends_the_run_safe_with_trial_1_kept(
    tmp_path, fakerig, loop, qfilter, learning, reference, fault, error, match
):
    rig = fakerig.FakeRig(VirtualClock(), faults={(2, 100): fault})
    out = tmp_path / fault
    with pytest.raises(error, match=match) as exc:
        run_rig(rig, loop, qfilter, learning, reference, out=out)
    assert "\n" not in str(exc.value)
    assert_safe(rig, False)
    stored = load_run(out)
    assert stored.trial_numbers == [1] and stored.status["status"] == "failed"
    assert match.split(" = ")[0] in stored.status["message"]
    assert stored.trials[0]["u"].size == reference.samples


def test_a_frozen_sensor_is_found(fakerig, loop, qfilter, learning, reference):
    rig = fakerig.FakeRig(VirtualClock(), faults={(1, 30): "freeze"})
    with pytest.raises(ImplausibleValue, match="theta_mid_4 frozen"):
        run_rig(
            rig, loop, qfilter, learning, reference,
            interlocks=InterlockSettings(frozen_samples=40, frozen_delta=0.3),
        )  # fmt: skip
    assert_safe(rig, False)


def test_ctrl_c_inside_a_plant_call_ends_safe_and_interrupted(
    tmp_path, fakerig, loop, qfilter, learning, reference
):
    rig = fakerig.FakeRig(VirtualClock(), faults={(2, 10): "interrupt"})
    with pytest.raises(KeyboardInterrupt):
        run_rig(rig, loop, qfilter, learning, reference, out=tmp_path / "int")
    assert_safe(rig, False)
    stored = load_run(tmp_path / "int")
    assert stored.status["status"] == "interrupted" and stored.trial_numbers == [1]


def test_heaters_that_cannot_be_confirmed_off_are_an_error_not_swallowed(
    tmp_path, fakerig, loop, qfilter, learning, reference
):
    rig = fakerig.FakeRig(VirtualClock(), all_off_fails=True)
    with pytest.raises(CommunicationError, match="write of zero refused"):
        run_rig(rig, loop, qfilter, learning, reference, out=tmp_path / "off", trials=1)
    stored = load_run(tmp_path / "off")
    assert stored.status["status"] == "failed" and stored.trial_numbers == [1]
    assert rig.stopped is False  # stop was still called, told the run failed
    # after another failure, both reasons are kept
    rig = fakerig.FakeRig(VirtualClock(), all_off_fails=True, faults={(1, 5): "comm"})
    with pytest.raises(CommunicationError, match="write of zero refused"):
        run_rig(rig, loop, qfilter, learning, reference, out=tmp_path / "both", trials=1)
    msg = load_run(tmp_path / "both").status["message"]
    assert "connection lost" in msg and "switching off failed" in msg


def test_connected_only_when_the_run_starts(fakerig, loop, qfilter, learning, reference):
    rig = fakerig.FakeRig(VirtualClock())
    with pytest.raises(OptionError, match="reference"):
        run_rig(rig, loop, qfilter, learning, default_reference(300, 2.0))
    assert rig.connects == 0 and rig.stopped is False


def test_cooldown_waits_until_every_sensor_is_back(fakerig, loop, qfilter, learning, reference):
    clock = VirtualClock()
    rig = fakerig.FakeRig(clock)
    cool = CooldownSettings(tolerance=0.05, hold=30.0, timeout=1e5)
    starts = []
    orig = rig.reset

    def reset():
        y = orig()
        starts.append((clock.now(), y.copy()))
        return y

    rig.reset = reset
    run_rig(rig, loop, qfilter, learning, reference, trials=2, cooldown=cool)
    # resets: trial 1, cool-down, trial 2; trial 2 starts within the tolerance of ambient
    assert len(starts) == 3
    assert np.max(np.abs(starts[2][1])) <= 0.05
    assert np.max(np.abs(starts[1][1])) > 0.5  # warm when the cool-down began
    cooled = starts[2][0] - starts[1][0]
    assert cooled >= 30.0
    # a fixed pause instead
    rig = fakerig.FakeRig(clock)
    t0 = clock.now()
    run_rig(rig, loop, qfilter, learning, reference, trials=2,
            cooldown=CooldownSettings(mode="pause", pause=120.0))  # fmt: skip
    assert clock.now() - t0 == pytest.approx(2 * 300 + 120.0)  # two trials and the pause


def test_cooldown_settles_through_sensor_noise_by_its_moving_average(
    fakerig, loop, qfilter, learning, reference
):
    # 0.1 K of noise on every sensor and on the ambient, as on the rig: the raw difference
    # (std 0.14 K) leaves the default 0.2 K band within seconds, its 30 s mean does not
    clock = VirtualClock()
    rig = fakerig.FakeRig(clock, noise=0.1, seed=4)
    t0 = clock.now()
    run_rig(rig, loop, qfilter, learning, reference, trials=2, cooldown=CooldownSettings())
    # two trials of 300 s and a cool-down of at least the window plus the hold
    assert clock.now() - t0 >= 2 * 300 + 30.0 + 60.0
    assert clock.now() - t0 < 2 * 300 + 3600.0
    # the same noise with the raw readings never holds the band for 60 s
    rig = fakerig.FakeRig(VirtualClock(), noise=0.1, seed=4)
    with pytest.raises(RunFailure, match="did not settle"):
        run_rig(rig, loop, qfilter, learning, reference, trials=2,
                cooldown=CooldownSettings(average=0.0, timeout=1200.0))  # fmt: skip
    assert_safe(rig, False)


def test_a_cooldown_that_does_not_settle_stops_the_run(
    tmp_path, fakerig, loop, qfilter, learning, reference
):
    rig = fakerig.FakeRig(VirtualClock())
    cool = CooldownSettings(tolerance=0.001, hold=10.0, timeout=60.0)
    with pytest.raises(RunFailure, match=r"cool-down after trial 1 did not settle: theta_mid_\d"):
        run_rig(rig, loop, qfilter, learning, reference, out=tmp_path / "c", cooldown=cool)
    assert_safe(rig, False)
    assert load_run(tmp_path / "c").trial_numbers == [1]


@pytest.mark.parametrize("spec", ["midr:3", "pde"])
def test_a_paced_simulated_plant_gives_the_simulated_trials(
    spec, loop, qfilter, learning, reference
):
    dist = DisturbanceSettings(from_trial=2)
    plain = run_trials(make_plant(spec), loop, qfilter, learning, reference, dist,
                       TrialSettings(trials=3))  # fmt: skip
    paced = PacedPlant(make_plant(spec), VirtualClock())
    timed = run_trials(paced, loop, qfilter, learning, reference, dist, TrialSettings(trials=3))
    for a, b in zip(plain.trials, timed.trials, strict=True):
        assert b.metrics["rms"] == pytest.approx(a.metrics["rms"], rel=1e-9, abs=1e-12)
        assert np.allclose(a.signals["y"], b.signals["y"], atol=1e-10)
        assert np.array_equal(b.signals["noise"], a.signals["noise"])  # still simulated: noise
        assert np.array_equal(b.signals["time"], np.arange(reference.samples) * 1.0)


def test_progress_lines_are_throttled_and_say_where_the_run_is(
    fakerig, loop, qfilter, learning, reference
):
    wall = [0.0]

    def clock():
        wall[0] += 0.01  # 10 ms of wall time per call
        return wall[0]

    buf = io.StringIO()
    rep = RunProgress(2, reference.samples, stream=buf, interval=1.0, clock=clock)
    run_trials(fakerig.FakeRig(VirtualClock()), loop, qfilter, learning, reference, None,
               TrialSettings(trials=2, cooldown=QUICK_COOL), reporter=rep)  # fmt: skip
    lines = buf.getvalue().splitlines()
    sample_lines = [ln for ln in lines if "sample" in ln]
    assert any("cool-down after trial 1" in ln for ln in lines)
    trial_lines = [ln for ln in lines if ln.strip().startswith("trial  ")]
    assert len(trial_lines) == 2
    # throttled: far fewer lines than samples, yet some in every trial
    assert 5 < len(sample_lines) < 2 * reference.samples / 20
    first = sample_lines[1]
    for part in ("trial 1/2 sample", "y ", "(ref ", "Qdot_1", "Qdot_3", "previous RMS -", "left"):
        assert part in first
    second = [ln for ln in sample_lines if "trial 2/2" in ln]
    assert second and all(re.search(r"previous RMS \d+\.\d{4} K", ln) for ln in second)
