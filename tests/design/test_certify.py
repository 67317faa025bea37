"""Working-set certification on a dense grid against a plain solve on that grid."""

import numpy as np
import pytest

from workbench.design import solve
from workbench.design.certify import certify_dense
from workbench.errors import OptionError


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_bracket_contains_the_plain_optimum_on_the_same_dense_grid(paper_problem, method):
    problem = paper_problem.with_settings(method=method)
    dense = 4001
    cert = certify_dense(problem, frequencies=dense, initial=32)
    plain = solve(problem.on_frequencies(np.linspace(0.0, np.pi, dense)))
    assert cert.success and cert.working_set < dense / 4
    # both bracket the same optimum: [dual bound, cost of the taps] of each must overlap
    assert cert.lower_bound <= plain.objective + 1e-9
    assert plain.dual_bound <= cert.upper_bound + 1e-9
    assert cert.gap < 1e-6
    if problem.settings.bounded:
        assert cert.max_abs_L <= problem.settings.g + 1e-12  # scaled into the bound


def test_dense_optimum_is_above_the_1000_point_one(paper_problem):
    # more constraints can only raise the optimum: the paper's grid under-estimates (29)
    problem = paper_problem.with_settings(method="hinf-bounded")
    cert = certify_dense(problem, frequencies=20_000)
    assert cert.lower_bound >= solve(problem).objective - 1e-8


def test_casadi_backend_certifies_too(paper_problem):
    cert = certify_dense(paper_problem, backend="casadi", frequencies=4001, initial=32)
    assert cert.success and cert.gap < 1e-6 and cert.result.backend == "casadi"


def test_bad_options_refused(paper_problem):
    with pytest.raises(OptionError, match="frequencies"):
        certify_dense(paper_problem, frequencies=1)


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_direct_clarabel_solves_the_cvxpy_socp(paper_problem, method):
    from workbench.design.certify import _clarabel

    problem = paper_problem.with_settings(method=method)
    direct, cvx = _clarabel(problem), solve(problem, "cvxpy", "CLARABEL")
    assert direct.success and cvx.success
    solver_values = direct.verified.solver_objective, cvx.verified.solver_objective
    assert solver_values[0] == pytest.approx(solver_values[1], abs=1e-8)
    assert direct.objective == pytest.approx(cvx.objective, abs=1e-7)  # measured from the taps
    assert direct.dual_bound == pytest.approx(cvx.dual_bound, abs=1e-8)
    assert direct.dual_bound <= direct.objective + 1e-9


def test_direct_rounds_give_the_bracket_of_rounds_through_cvxpy(paper_problem):
    problem = paper_problem.with_settings(method="proposed")
    fast = certify_dense(problem, frequencies=4001, initial=32)
    slow = certify_dense(problem, frequencies=4001, initial=32, direct=False)
    assert fast.rounds == slow.rounds and fast.working_set == slow.working_set
    assert fast.lower_bound == pytest.approx(slow.lower_bound, abs=1e-9)
    assert fast.upper_bound == pytest.approx(slow.upper_bound, abs=1e-9)


def test_horner_response_equals_the_basis_matrix(paper_problem):
    from workbench.design.certify import _response

    omega = np.linspace(0.0, np.pi, 257)
    taps = np.random.default_rng(3).normal(size=paper_problem.taps)
    expected = paper_problem.basis(omega) @ taps
    assert np.max(np.abs(_response(np.exp(1j * omega), taps) - expected)) < 1e-12


def test_a_working_set_that_runs_out_of_rounds_is_not_a_success(paper_problem):
    from workbench.design.certify import certify_dense

    cert = certify_dense(paper_problem.with_settings(method="hinf-bounded"), max_rounds=1)
    assert not cert.converged and not cert.success
    assert cert.lower_bound is not None  # the bracket stays valid


def test_fft_response_on_the_uniform_grid_equals_horner():
    from workbench.design.certify import FFT_TAPS, _response, _response_uniform

    rng = np.random.default_rng(7)
    unit = np.exp(1j * np.linspace(0.0, np.pi, 100_000))
    for taps in (rng.standard_normal(FFT_TAPS + 5), rng.standard_normal(200), np.ones(3)):
        exact = _response(unit, taps)
        assert np.max(np.abs(_response_uniform(unit, taps) - exact)) <= 1e-12 * np.abs(taps).sum()


def test_coarse_search_ends_only_on_a_whole_dense_measurement():
    """The bracket holds on every dense frequency, whatever the coarse rounds skipped."""
    from workbench.design import DesignProblem, DesignSettings, certify_dense
    from workbench.innerloop import InnerLoop

    loop = InnerLoop.paper()
    for method in ("hinf", "hinf-bounded"):
        cert = certify_dense(DesignProblem.from_loop(loop, DesignSettings(method=method)))
        assert cert.success and cert.converged
        omega = np.linspace(0.0, np.pi, cert.frequencies)
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        P = np.asarray(problem.pwy(omega)).ravel()
        Q = problem.qfilter.response(omega)
        L = np.exp(1j * omega) * np.polyval(cert.l[::-1], np.exp(1j * omega))
        assert np.abs(Q * (1 - P * L)).max() == pytest.approx(cert.hinf, rel=1e-9)
        assert cert.lower_bound <= cert.hinf + 1e-9 and cert.hinf <= cert.upper_bound + 1e-12
        assert cert.violation <= 1e-9 * 10


@pytest.mark.parametrize("order", [1, 2, 5])
def test_dense_q_equals_the_filter_response(order):
    from workbench.design.certify import _q_uniform
    from workbench.qfilter import QFilter

    qfilter = QFilter(order, 0.02, 1.0)
    omega = np.linspace(0.0, np.pi, 5001)
    expected = qfilter.response(omega)
    got = _q_uniform(qfilter, np.exp(1j * omega))
    assert np.abs(got - expected).max() <= 1e-12 * max(1.0, expected.max())


def test_modal_pwy_equals_the_state_space_resolvent():
    from workbench.innerloop import InnerLoop

    loop = InnerLoop.paper()
    omega = np.linspace(0.0, np.pi, 97) / loop.model.sample_time
    q = np.exp(1j * omega * loop.model.sample_time)
    direct = np.asarray(loop.Pwy_system(q), complex).reshape(-1)
    assert np.allclose(loop.Pwy(omega), direct, rtol=1e-9, atol=1e-12)
