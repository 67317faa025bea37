"""An interlock or plausibility stop names the trial and the sample (issue 18).

For every kind of plant (the design model and MIDR on the lifted whole-trial
engine, MIDR, the PDE, a paced plant and a measured rig on the per-sample one),
a stop in trial 2 says ``in trial 2 at sample i`` at the end of its one line, in
the exception, in ``status.json`` and on the command line; a stop in a
cool-down names the cool-down and the trial it follows.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from workbench.core.clock import VirtualClock
from workbench.core.errors import ImplausibleValue, InterlockTripped, PlantFault
from workbench.plants import make_plant
from workbench.plants.paced import PacedPlant
from workbench.runfolder import load_run
from workbench.runner.cooldown import CooldownSettings
from workbench.runner.interlocks import InterlockSettings
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import Reference

#: Samples of a trial; the step of the second trial's input comes at STEP.
P, STEP = 40, 5


class StepLaw:
    """Trial 2's input ``v`` is ``height`` K from sample STEP on (trial 1's is zero)."""

    name = "step"
    needs = ("v",)

    def __init__(self, height: float) -> None:
        self.height = height

    def next_input(self, signals):  # noqa: ANN001, ANN201
        v = np.zeros(np.asarray(signals["v"]).size)
        v[STEP:] = self.height
        return v

    def describe(self) -> dict[str, object]:
        return {"name": self.name, "params": {"height": self.height}}


def _run(plant, loop, qfilter, learning, out=None, height=1e3, samples=P, **settings):  # noqa: ANN001, ANN202
    return run_trials(
        plant, loop, qfilter, learning, Reference(np.full(samples, 0.3), 1.0, "constant"),
        DisturbanceSettings(from_trial=99, noise_std=0.0, ambient_rise=0.0),
        TrialSettings(trials=3, **settings), out=out, law=StepLaw(height),
    )  # fmt: skip


def _plants(fakerig):  # noqa: ANN001, ANN202
    return {
        "design-lifted": (lambda: make_plant("design"), True),
        "midr-lifted": (lambda: make_plant("midr:3"), True),
        "midr-per-sample": (lambda: make_plant("midr:3"), False),
        "pde": (lambda: make_plant("pde"), True),
        "paced": (lambda: PacedPlant(make_plant("midr:3"), VirtualClock()), True),
        "rig": (lambda: fakerig.FakeRig(VirtualClock()), True),
    }


KINDS = ["design-lifted", "midr-lifted", "midr-per-sample", "pde", "paced", "rig"]


@pytest.mark.parametrize("kind", KINDS)
def test_a_command_stop_names_the_trial_and_the_sample(
    tmp_path, fakerig, loop, qfilter, learning, kind
):
    make, fast = _plants(fakerig)[kind]
    out = tmp_path / "run"
    cool = CooldownSettings(mode="none")
    with pytest.raises(ImplausibleValue) as exc:
        _run(make(), loop, qfilter, learning, out, fast=fast, cooldown=cool)
    msg = str(exc.value)
    # 1000 K more of w from sample STEP on asks for thousands of W at once: not sent
    assert "command Qdot_1 = " in msg and "nothing was sent" in msg
    assert msg.endswith(f" in trial 2 at sample {STEP}"), msg
    assert exc.value.sample == STEP and exc.value.where == "trial 2"  # type: ignore[attr-defined]
    assert "\n" not in msg
    status = load_run(out).status
    assert status["status"] == "failed" and status["trials_completed"] == [1]
    assert f"in trial 2 at sample {STEP}" in status["message"]


def test_a_temperature_stop_is_named_alike_on_both_engines(loop, qfilter, learning):
    # 10 K more of w from sample STEP on: the midpoint passes 2 K some samples later
    found = []
    for fast in (True, False):
        with pytest.raises(InterlockTripped) as exc:
            _run(make_plant("midr:3"), loop, qfilter, learning, height=10.0, samples=600,
                 fast=fast, interlocks=InterlockSettings(max_temperature=2.0))  # fmt: skip
        found.append(exc.value)
    m = [re.search(r" in trial 2 at sample (\d+)$", str(e)) for e in found]
    assert m[0] is not None and m[1] is not None, [str(e) for e in found]
    assert int(m[0].group(1)) == int(m[1].group(1)) == found[0].sample > STEP
    assert "--max-temperature" in str(found[0])


@pytest.mark.parametrize(("fault", "error"), [("hot", InterlockTripped), ("nan", ImplausibleValue)])
def test_a_reading_stop_on_a_rig_names_the_trial_and_the_sample(
    fakerig, loop, qfilter, learning, fault, error
):
    rig = fakerig.FakeRig(VirtualClock(), faults={(2, 7): fault})
    with pytest.raises(error) as exc:
        _run(rig, loop, qfilter, learning, height=0.0, cooldown=CooldownSettings(mode="none"))
    assert str(exc.value).endswith(" in trial 2 at sample 7"), str(exc.value)


def test_a_stop_in_a_cool_down_names_it_and_the_trial_it_follows(fakerig, loop, qfilter, learning):
    # the fake rig counts a cool-down as one more reset: its "trial" 2 is the cool-down
    rig = fakerig.FakeRig(VirtualClock(), faults={(2, 3): "hot"})
    cool = CooldownSettings(mode="pause", pause=20.0)
    with pytest.raises(InterlockTripped) as exc:
        _run(rig, loop, qfilter, learning, height=0.0, cooldown=cool)
    assert str(exc.value).endswith(" in the cool-down after trial 1 at sample 3"), str(exc.value)


def test_a_plant_fault_is_named_once(fakerig, loop, qfilter, learning):
    rig = fakerig.FakeRig(VirtualClock(), faults={(2, 4): "comm"})
    with pytest.raises(PlantFault) as exc:
        _run(rig, loop, qfilter, learning, height=0.0, cooldown=CooldownSettings(mode="none"))
    assert str(exc.value) == "rig:fake: connection lost in trial 2 at sample 4"


def test_cli_an_interlock_stop_names_the_trial(tmp_path, capsys):
    from workbench.cli import main

    # trial 1 has no disturbance; the 50 W of trial 2 heat a midpoint past 5 K
    argv = ["simulate", "--plant", "design", "--trials", "2", "--disturbance-from-trial", "2"]
    argv += ["--disturbance-heat-flow", "50", "--max-temperature", "5", "--noise", "0"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("workbench simulate: error: design: theta_mid_2 = "), last
    assert re.search(r"\(--max-temperature\) in trial 2 at sample \d+$", last), last
