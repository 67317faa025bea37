"""Learning laws on the 4x4 problem (issue 19): the one runner, every channel at once.

Norm-optimal learning on the model it is built for (midr:3: the full MIDR(3) model, whose
input-output map is the design model's minimal realisation) with no noise, no disturbance
and no limits: the tracking error of the whole trial never grows from one trial to the next
(the law's guarantee, ``||e_{k+1}|| <= ||e_k||``), and it falls on every channel. Laws
without an m-channel form refuse several channels with one OptionError naming the law.
"""

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.control.qfilter import QFilter
from workbench.core.errors import OptionError
from workbench.laws import LawContext, make_law
from workbench.laws._model import TrialModel
from workbench.plants import make_plant
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_mimo_reference

P = 200


@pytest.fixture(scope="module")
def loop4():
    return InnerLoop.paper_mimo()


def test_lifted_model_of_4_channels_is_the_block_toeplitz_of_its_markov_parameters(loop4):
    model = TrialModel(loop4, 30)
    rng = np.random.default_rng(1)
    v, e = rng.standard_normal((30, 4)), rng.standard_normal((30, 4))
    g = model.matrix("y")
    np.testing.assert_allclose(model.apply(v), (g @ v.ravel()).reshape(30, 4), atol=1e-12)
    np.testing.assert_allclose(model.adjoint(e), (g.T @ e.ravel()).reshape(30, 4), atol=1e-12)
    # against a simulation of the closed loop w -> y (the loop's own state space)
    x, y = np.zeros(model.a.shape[0]), np.empty((30, 4))
    for i in range(30):
        y[i] = model.c[:4] @ x
        x = model.a @ x + model.b @ v[i]
    np.testing.assert_allclose(model.apply(v), y, atol=1e-10)


def _trials(loop, law, trials):
    """``trials`` 4x4 trials of ``law`` on midr:3: no noise, no disturbance, and no limits
    of the runner (a law that keeps limits keeps them alone)."""
    return run_trials(
        make_plant("midr:3"),
        loop,
        QFilter(),
        None,
        default_mimo_reference(samples=P),
        DisturbanceSettings.none(),
        TrialSettings(trials=trials, u_min=None, u_max=None),
        law=law,
    )


def test_norm_optimal_falls_monotonically_on_every_channel(loop4):
    law = make_law("norm-optimal", LawContext(loop4, P, (-np.inf, np.inf), None, None), {})
    run = _trials(loop4, law, 6)
    total = run.metric("rms_total")
    rms = run.metric("rms")
    print("norm-optimal 4x4 RMS per channel, trial 1 and 6:", rms[0], rms[-1])
    assert rms.shape == (6, 4)
    assert np.all(np.diff(total) <= 1e-12 * total[0]), total
    assert np.all(rms[-1] < rms[0] / 3), rms[[0, -1]]


def test_constrained_never_leaves_its_limits_on_any_channel(loop4):
    """Limits of +-3 W that the paper's law would cross on the 4x4 reference (its first
    trial already asks for more): the QP keeps every heater inside on every later trial."""
    law = make_law("constrained", LawContext(loop4, P, (-3.0, 3.0), None, None), {})
    run = _trials(loop4, law, 5)
    demand = np.stack([t.signals["u_demand"] for t in run.trials])  # (K, P, 4)
    lo, hi = law.lo, law.hi
    print("constrained 4x4: largest |u| per trial", np.abs(demand).max(axis=(1, 2)))
    assert np.abs(demand[0]).max() > hi  # trial 1 (v = 0) is outside: the test can fail
    tol = 1e-6 * max(1.0, hi)
    assert np.all(demand[1:] <= hi + tol) and np.all(demand[1:] >= lo - tol)


@pytest.mark.parametrize("name", ["data-driven", "gradient"])
def test_a_law_without_a_4x4_form_refuses_in_one_line(loop4, name):
    with pytest.raises(OptionError, match=f"the 4x4 form of {name} is not done yet"):
        make_law(name, LawContext(loop4, P, (-20.0, 20.0), QFilter(), None), {})
