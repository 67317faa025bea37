"""The MIMO code with one channel is the paper's SISO case: today's numbers to 1e-6."""

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.mimo import (
    FirMatrix,
    MimoDesignProblem,
    MimoDesignSettings,
    MimoReference,
    MimoTrialSettings,
    certify_mimo,
    run_mimo_trials,
)
from workbench.plants import make_plant
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference

#: Today's SISO numbers (workbench design / reproduce): N, designs (ii) and (iii).
N_PAPER = 4.8575
HINF_II, HINF_III = 0.869427, 0.931301


def test_inner_loop_gives_todays_N_and_P_wy(loop1):
    siso = InnerLoop.paper()
    assert loop1.N.shape == (1, 1)
    assert loop1.N[0, 0] == pytest.approx(siso.N, abs=1e-9)
    assert loop1.N[0, 0] == pytest.approx(N_PAPER, abs=5e-5)
    w = np.linspace(0, np.pi, 50)
    np.testing.assert_allclose(loop1.Pwy(w, squeeze=False)[:, 0, 0], siso.Pwy(w), atol=1e-12)
    assert loop1.spectral_radius == pytest.approx(siso.spectral_radius, abs=1e-12)


@pytest.mark.parametrize(
    ("method", "hinf", "backend"),
    [
        ("hinf-bounded", HINF_II, "casadi"),
        ("proposed", HINF_III, "casadi"),
        ("proposed", HINF_III, "cvxpy"),  # the SDP's certificate too (the slower backend)
    ],
)
def test_designs_ii_iii_to_1e6(loop1, method, hinf, backend):
    """The SDP/NLP with m = 1, on the paper's 1000-point grid (working set), is (38)."""
    problem = MimoDesignProblem.from_loop(loop1, MimoDesignSettings(method=method, g=20.0))
    cert = certify_mimo(problem, backend, frequencies=1000)
    assert cert.success
    ev = problem.evaluate(cert.l)
    siso = solve(DesignProblem.paper(DesignSettings(method=method)))
    assert ev.hinf == pytest.approx(siso.hinf, abs=1e-6)
    assert ev.hinf == pytest.approx(hinf, abs=1e-6)
    assert ev.max_abs_L <= 20 + 1e-6
    if backend == "cvxpy":  # the certificate brackets the optimum
        assert cert.lower_bound <= cert.upper_bound + 1e-9
        assert cert.upper_bound - cert.lower_bound < 1e-4


def test_trial_rms_to_1e6(loop1):
    """Ten trials of design (iii) on the PDE: the MIMO runner with one channel, to 1e-6."""
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    res = solve(problem)
    ref = default_reference()
    siso = run_trials(
        make_plant("pde"),
        loop,
        problem.qfilter,
        res.learning_filter,
        ref,
        DisturbanceSettings(),
        TrialSettings(),
    )
    fir = FirMatrix(res.l[:, None, None], tuple(range(1, res.l.size + 1)))
    mimo = run_mimo_trials(
        make_plant("pde"),
        loop1,
        problem.qfilter,
        fir,
        MimoReference(ref.values[:, None], ref.sample_time, "default"),
        DisturbanceSettings(),
        MimoTrialSettings(),
    )
    np.testing.assert_allclose(mimo.metric("rms")[:, 0], siso.metric("rms"), rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        mimo.metric("rms_measured")[:, 0], siso.metric("rms_measured"), rtol=0, atol=1e-6
    )
