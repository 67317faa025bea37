"""The CasADi backend reports what its taps achieve, never a point that breaks (38)."""

import pytest

from workbench.design import solve


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_objective_is_never_below_the_certificate(paper_problem, method):
    res = solve(paper_problem.with_settings(method=method), "casadi")
    assert res.success
    assert res.objective >= res.dual_bound - 1e-12
    assert res.objective - res.dual_bound < 1e-5


@pytest.mark.parametrize("g", [1e-5, 1e-3, 0.5])
def test_a_tiny_bound_on_L_is_kept(paper_problem, g):
    """|L| <= g holds to a relative 1e-6 however small g is (the bound is posed relative to g)."""
    res = solve(paper_problem.with_settings(method="hinf-bounded", g=g), "casadi")
    assert res.success
    assert res.max_abs_L <= g * (1 + 1e-6)
    ref = solve(paper_problem.with_settings(method="hinf-bounded", g=g), "cvxpy")
    assert res.hinf == pytest.approx(ref.hinf, abs=1e-6)


def test_an_uncertified_point_is_not_a_success(paper_problem):
    """At g = 1e-9 IPOPT stops on its scaled tolerance (6 iterations, "Solve_Succeeded") with
    multipliers that certify nothing: the one success rule refuses it, and says why, although
    the point itself keeps |L| <= g and its cost is cvxpy's certified optimum."""
    problem = paper_problem.with_settings(method="hinf-bounded", g=1e-9)
    res = solve(problem, "casadi")
    ref = solve(problem, "cvxpy")
    assert ref.success and ref.verified.gap < 1e-6
    assert res.max_abs_L <= 1e-9 * (1 + 1e-6)
    assert res.objective == pytest.approx(ref.objective, abs=1e-6)
    if not res.success:
        assert "certificate" in res.verified.reason
        assert res.verified.gap > res.verified.tolerance
    else:  # a solver that gets there one day must come with a certificate
        assert res.verified.gap <= res.verified.tolerance
