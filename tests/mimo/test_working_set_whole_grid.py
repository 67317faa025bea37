"""The 4x4 SDP by the working set is the SDP on the whole grid: the same optimum, taps that
keep (38) on every grid frequency, and a certificate valid for both.

The working set (:func:`workbench.design.certify_dense` with the problem's grid as its dense
grid, the rules of the 4x4 designs) poses a few dozen of the grid's matrix inequalities; the
whole-grid SDP (:func:`workbench.design.solve`, one cone program to Clarabel) poses all of
them. Both are solved to Clarabel's tolerance, so they agree to that, not bit for bit.
"""

import pytest

from workbench.design import DesignProblem, DesignSettings, certify_dense, sigma_max, solve

GRID = 200


@pytest.fixture(scope="module", params=["proposed", "hinf-bounded"])
def pair(request, loop4):
    problem = DesignProblem.from_loop(
        loop4, DesignSettings(method=request.param, taps=2, grid=GRID, g=5.0)
    )
    whole = solve(problem, "cvxpy")
    ws = certify_dense(problem, "cvxpy", frequencies=GRID)
    return problem, whole, ws


def test_the_working_set_poses_fewer_inequalities(pair):
    _, whole, ws = pair
    assert whole.success and ws.success
    assert ws.working_set < GRID // 2  # not the whole grid in disguise


def test_the_same_optimum_and_taps_feasible_on_the_whole_grid(pair):
    problem, whole, ws = pair
    measured = problem.evaluate(ws.l)  # the working set's taps on every grid frequency
    conv = measured.convergence_at_omega_r if problem.settings.convergence_term else 0.0
    cost = measured.hinf + conv
    assert cost == pytest.approx(whole.objective, rel=1e-7)
    assert ws.objective == pytest.approx(cost, rel=1e-12)  # its dense grid is the grid
    assert measured.violation <= 1e-8
    if problem.settings.bounded:
        assert measured.max_abs_L <= problem.settings.g * (1 + 1e-8)


def test_each_certificate_bounds_the_other_optimum(pair):
    _, whole, ws = pair
    assert ws.lower_bound is not None and whole.dual_bound is not None
    assert ws.lower_bound <= whole.objective + 1e-12
    assert whole.dual_bound <= ws.objective + 1e-12
    assert ws.objective - ws.lower_bound <= 1e-6


def test_the_same_peak_of_the_response(pair):
    """sigma_max(Q (I - P L)) of both designs on the grid: the same peak (the H-infinity
    norm the design minimises), reached by both."""
    problem, whole, ws = pair
    sw = sigma_max(problem.error_map(whole.l, problem.omega))
    ss = sigma_max(problem.error_map(ws.l, problem.omega))
    assert ss.max() == pytest.approx(sw.max(), rel=1e-7)
    assert ws.hinf == pytest.approx(whole.hinf, rel=1e-7)
