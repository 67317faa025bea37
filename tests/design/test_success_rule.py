"""The one success rule: every backend and solver is judged by its taps, not by its status."""

import pytest

from workbench.design import build, installed_solvers
from workbench.design.conic import clarabel_solve as _clarabel

#: An iteration cap per solver, far below what each needs on these problems.
CAPS = {
    ("cvxpy", "CLARABEL"): {"max_iter": 4},
    ("cvxpy", "ECOS"): {"max_iters": 4},
    ("cvxpy", "SCS"): {"max_iters": 40},
    ("casadi", "ipopt"): {"ipopt.max_iter": 4},
    ("casadi", "sqpmethod"): {"max_iter": 2},
}


@pytest.fixture(scope="module")
def small(paper_problem):
    return paper_problem.with_settings(grid=300)


def _cases():
    for (backend, solver), caps in CAPS.items():
        if solver in installed_solvers(backend):
            yield pytest.param(backend, solver, caps, id=f"{backend}-{solver}")


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
@pytest.mark.parametrize(("backend", "solver", "caps"), list(_cases()))
def test_an_iteration_cap_is_never_a_success(small, method, backend, solver, caps):
    res = build(small.with_settings(method=method), backend, solver, caps).solve()
    assert not res.success
    assert res.l is not None  # the point was there to be verified, and it failed
    assert not res.verified.passed and res.verified.reason
    # independent of the rule's own numbers: the point is far from the uncapped optimum
    full = build(small.with_settings(method=method), backend, solver).solve()
    if full.success:
        far = res.objective - full.objective > 1e-6 or res.verified.violation > 1e-6
        assert far


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_direct_clarabel_with_an_iteration_cap_is_not_a_success(small, method):
    problem = small.with_settings(method=method)
    capped = _clarabel(problem, {"max_iter": 4})
    assert capped.status == "MaxIterations" and not capped.success
    assert _clarabel(problem).success


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_a_success_is_feasible_and_certified(small, method, backend):
    """What a success means, checked against the grid and the certificate directly."""
    problem = small.with_settings(method=method)
    res = build(problem, backend).solve()
    assert res.success and res.verified.passed
    ev = problem.evaluate(res.l)
    cost = ev.hinf + (ev.convergence_at_omega_r if method == "proposed" else 0.0)
    assert res.objective == cost == res.verified.objective
    assert ev.hinf <= problem.settings.gamma_max + 1e-6
    if method != "hinf":
        assert ev.max_abs_L <= problem.settings.g * (1 + 1e-6)
    assert res.dual_bound <= cost + 1e-9 and cost - res.dual_bound <= 1e-6


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_every_installed_solver_has_a_cap_above(backend):
    """A solver installed later must get its iteration cap here, not be skipped silently."""
    missing = [s for s in installed_solvers(backend) if (backend, s) not in CAPS]
    assert not missing, f"no iteration-cap case for {backend} solvers {missing}"
