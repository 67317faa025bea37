"""The CasADi backend reports what its taps achieve, never a point that breaks (38)."""

import pytest

from workbench.design import solve


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_objective_is_never_below_the_certificate(paper_problem, method):
    res = solve(paper_problem.with_settings(method=method), "casadi")
    assert res.success
    assert res.objective >= res.dual_bound - 1e-12
    assert res.objective - res.dual_bound < 1e-5


@pytest.mark.parametrize("g", [1e-9, 1e-3, 0.5])
def test_a_tiny_bound_on_L_is_kept(paper_problem, g):
    """|L| <= g holds to a relative 1e-6 however small g is (the bound is posed relative to g)."""
    res = solve(paper_problem.with_settings(method="hinf-bounded", g=g), "casadi")
    assert res.success
    assert res.max_abs_L <= g * (1 + 1e-6)
    ref = solve(paper_problem.with_settings(method="hinf-bounded", g=g), "cvxpy")
    assert res.hinf == pytest.approx(ref.hinf, abs=1e-6)
