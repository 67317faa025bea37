"""Fig. 8 of the paper: ten trials of designs (ii) and (iii) against the PDE reference plant."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.design import DesignProblem, DesignSettings, solve
from workbench.plants import make_plant
from workbench.runner.trials import run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference


@pytest.fixture(scope="module")
def designs(loop):
    out = {}
    for method in ("hinf-bounded", "proposed"):
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        out[method] = (problem.qfilter, solve(problem, "cvxpy").learning_filter)
    return out


def rms_per_trial(loop, designs, method, plant, seed):
    qfilter, learning = designs[method]
    run = run_trials(
        make_plant(plant),
        loop,
        qfilter,
        learning,
        default_reference(),
        DisturbanceSettings(seed=seed),
    )
    return run.metric("rms")


@pytest.mark.parametrize(("plant", "seed"), [("pde", 1), ("pde", 2), ("pde", 3), ("midr:6", 1)])
def test_rms_per_trial_behaves_as_in_fig8(loop, designs, plant, seed):
    ii = rms_per_trial(loop, designs, "hinf-bounded", plant, seed)
    iii = rms_per_trial(loop, designs, "proposed", plant, seed)
    assert ii.size == iii.size == 10
    # (iii): falls over trials 1 to 4, rises at trial 5 (the disturbance enters), falls again
    # (trials 6 and 7; later trials sit near the floor set by the 0.1 K noise)
    assert np.all(np.diff(iii[:4]) < 0)
    assert iii[4] > iii[3]
    assert iii[6] < iii[5] < iii[4]
    assert iii[9] < iii[4] / 2
    assert iii[9] < iii[0] / 5
    # (iii) learns faster than (ii) before the disturbance
    assert np.all(iii[1:4] < ii[1:4])
    # without learning the two designs run the same first trial
    assert iii[0] == pytest.approx(ii[0], rel=1e-12)


def test_the_disturbance_is_what_raises_trial_5(loop, designs):
    qfilter, learning = designs["proposed"]
    run = run_trials(
        make_plant("pde"),
        loop,
        qfilter,
        learning,
        default_reference(),
        DisturbanceSettings(heat_flow=0.0),
    )
    rms = run.metric("rms")
    assert np.all(np.diff(rms[:5]) < 0)  # no rise at trial 5 without the Peltier-3 heat flow
