"""The paper's designs (Section V) with both backends: cvxpy SOCP and CasADi NLP."""

import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.design import build, installed_solvers, solve

#: The cheap solvers of each backend (SCS, a first-order method, runs in the study only).
SOLVERS = [("cvxpy", "CLARABEL"), ("cvxpy", "ECOS"), ("casadi", "ipopt")]


@pytest.fixture(scope="module")
def results(paper_problem):
    out = {}
    for method in ("hinf", "hinf-bounded", "proposed"):
        problem = paper_problem.with_settings(method=method)
        for backend, solver in SOLVERS:
            if solver in installed_solvers(backend):
                out[method, backend, solver] = solve(problem, backend, solver)
    return out


def _of(results, method):
    return {key[1:]: r for key, r in results.items() if key[0] == method}


def test_every_solve_succeeds_with_the_same_result_type(results):
    assert results and all(r.success and r.violation < 1e-6 for r in results.values())
    assert {type(r) for r in results.values()} == {type(next(iter(results.values())))}


def test_design_ii_hinf_0869_with_L_bounded_by_20(results):
    rs = _of(results, "hinf-bounded")
    for r in rs.values():
        assert r.hinf == pytest.approx(0.869, abs=5e-4)
        assert r.max_abs_L <= 20 + 1e-6
    assert abs(rs["cvxpy", "CLARABEL"].hinf - rs["casadi", "ipopt"].hinf) < 1e-4


def test_design_iii_hinf_0931_converges_at_zero(results):
    rs = _of(results, "proposed")
    for r in rs.values():
        assert r.hinf == pytest.approx(0.931, abs=5e-4)
        assert r.convergence_at_omega_r < 1e-3
        assert r.max_abs_L <= 20 + 1e-6
    assert abs(rs["cvxpy", "CLARABEL"].hinf - rs["casadi", "ipopt"].hinf) < 1e-4
    assert abs(rs["cvxpy", "CLARABEL"].objective - rs["casadi", "ipopt"].objective) < 1e-4


def test_design_i_beats_the_papers_0093_and_is_certified(results):
    rs = _of(results, "hinf")
    values = [r.hinf for r in rs.values()]
    assert max(values) <= 0.093
    assert max(values) - min(values) < 1e-3
    for r in rs.values():
        # the certificate: a lower bound on the optimum, within 1e-6 of what was found
        assert r.dual_bound <= r.hinf + 1e-9
        assert r.hinf - r.dual_bound < 1e-6
    # the optimal taps are huge, which is why the problem is posed in other coordinates
    assert np.max(np.abs(rs["cvxpy", "CLARABEL"].l)) > 1e5


@pytest.mark.parametrize("method", ["hinf-bounded", "proposed"])
def test_certificates_bound_every_backend(results, method):
    rs = _of(results, method)
    best = min(r.objective for r in rs.values() if r.backend == "cvxpy")
    for r in rs.values():
        assert r.dual_bound <= best + 1e-8
        assert best - r.dual_bound < 1e-6


def test_result_as_dict_is_plain_json(results):
    doc = next(iter(results.values())).as_dict()
    assert isinstance(doc["l"], list) and len(doc["l"]) == 10
    assert all(isinstance(doc[k], float) for k in ("hinf", "objective", "dual_bound"))


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_resolve_for_other_g_matches_a_fresh_build(paper_problem, backend):
    problem = paper_problem.with_settings(method="hinf-bounded")
    design = build(problem, backend)
    swept = design.solve(g=10.0)
    fresh = solve(problem.with_settings(g=10.0), backend)
    assert swept.g == 10.0 and swept.max_abs_L <= 10 + 1e-6
    assert swept.hinf == pytest.approx(fresh.hinf, abs=1e-6)
    # a looser bound can only help
    assert swept.hinf > design.solve(g=20.0).hinf


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_resolve_for_other_omega_r(paper_problem, backend):
    design = build(paper_problem, backend)
    r = design.solve(omega_r=0.05)
    fresh = solve(paper_problem.with_settings(omega_r=0.05), backend)
    assert r.omega_r == 0.05 and r.objective == pytest.approx(fresh.objective, abs=1e-6)
    # the cost is gamma plus the term at omega_r, measured again from the taps
    assert r.objective == pytest.approx(r.hinf + r.convergence_at_omega_r, abs=1e-6)


@pytest.mark.parametrize(("backend", "bad"), [("cvxpy", "NOPE"), ("casadi", "nope")])
def test_unknown_solver_refused_naming_the_installed_ones(paper_problem, backend, bad):
    with pytest.raises(OptionError) as err:
        solve(paper_problem, backend, bad)
    assert err.value.option == "solver"
    for name in installed_solvers(backend):
        assert name in str(err.value)


def test_unknown_backend_refused(paper_problem):
    with pytest.raises(OptionError, match="backend"):
        solve(paper_problem, "matlab")


def test_resolve_values_are_validated(paper_problem):
    design = build(paper_problem, "cvxpy")
    with pytest.raises(OptionError, match="omega_r"):
        design.solve(omega_r=4.0)
    with pytest.raises(OptionError, match="g"):
        design.solve(g=0.0)
