"""The trials of one channel given as the 1x1 case (a one-column reference, L of (s, 1, 1)
taps) are the paper's trials: the one runner takes both forms.

The one-channel loop and design of the one pipeline against the recorded single-channel
figures, and its 4x4 design against the recorded MIMO optimum: tests/mimo/test_one_pipeline.py
(and tests/design/test_forms.py, tests/test_innerloop.py).
"""

import numpy as np

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.mimo import (
    FirMatrix,
    MimoReference,
    MimoTrialSettings,
    run_mimo_trials,
)
from workbench.plants import make_plant
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference


def test_trial_rms_to_1e6(loop1):
    """Ten trials of design (iii) on the PDE: the 1x1 form through the one runner, to 1e-6."""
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
    np.testing.assert_allclose(mimo.metric("rms"), siso.metric("rms"), rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        mimo.metric("rms_measured"), siso.metric("rms_measured"), rtol=0, atol=1e-6
    )
