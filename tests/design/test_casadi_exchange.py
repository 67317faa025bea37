"""The CasADi NLP on a working set of the grid against the NLP on the whole grid."""

import numpy as np
import pytest

from workbench.design import build
from workbench.design.casadi_backend import EXCHANGE_TOL, CasadiDesign


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_working_set_reaches_the_whole_grid_optimum(paper_problem, method):
    problem = paper_problem.with_settings(method=method)
    fast = CasadiDesign(problem).solve()
    whole = CasadiDesign(problem, exchange=False).solve()
    assert fast.success and whole.success
    assert fast.objective == pytest.approx(whole.objective, abs=1e-7)
    assert fast.hinf == pytest.approx(whole.hinf, abs=1e-7)
    # feasible on every grid frequency to the solver's accuracy, not just on the working set ...
    assert fast.violation < 2 * whole.violation + EXCHANGE_TOL
    # ... and certified on the whole grid by multipliers that vanish off the working set: below
    # the cost of the taps measured on the whole grid, and close to it
    measured = whole.hinf + (whole.convergence_at_omega_r if method == "proposed" else 0.0)
    assert fast.dual_bound <= measured + 1e-9
    assert measured - fast.dual_bound < 1e-6


def test_warm_started_sweep_equals_fresh_solves(paper_problem):
    problem = paper_problem.with_settings(method="hinf-bounded")
    design = build(problem, "casadi")
    design.solve()
    for g in (8.0, 12.0, 25.0):
        swept = design.solve(g=g)
        fresh = CasadiDesign(problem.with_settings(g=g), warm_start=False).solve()
        assert swept.success and swept.max_abs_L <= g + 1e-6
        assert swept.objective == pytest.approx(fresh.objective, abs=1e-6)
        assert np.max(np.abs(swept.l - fresh.l)) < 1e-3 * np.max(np.abs(fresh.l))


def test_warm_started_omega_r_sweep_equals_fresh_solves(paper_problem):
    design = build(paper_problem, "casadi")
    design.solve()
    for omega_r in (0.02, 0.1):
        swept = design.solve(omega_r=omega_r)
        fresh = CasadiDesign(paper_problem.with_settings(omega_r=omega_r)).solve()
        assert swept.objective == pytest.approx(fresh.objective, abs=1e-6)
