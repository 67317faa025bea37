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
    cvx = solve(problem, "cvxpy", "CLARABEL")
    # with cvxpy's settings (Clarabel equilibrates), the very same numbers
    same = _clarabel(problem, {"equilibrate_enable": True})
    assert same.success and cvx.success
    solver_values = same.verified.solver_objective, cvx.verified.solver_objective
    assert solver_values[0] == pytest.approx(solver_values[1], abs=1e-8)
    assert same.objective == pytest.approx(cvx.objective, abs=1e-7)  # measured from the taps
    assert same.dual_bound == pytest.approx(cvx.dual_bound, abs=1e-8)
    # without equilibration (the default here): the same optimum, each bracket holding it
    direct = _clarabel(problem)
    assert direct.success
    # a rigorous bound on the optimum; taps that overstep |L| <= g by the solver's tolerance
    # (within the success rule's) may cost less than the optimum, by no more than that
    assert direct.dual_bound <= direct.objective + max(direct.violation, 1e-12)
    assert direct.dual_bound <= cvx.objective + 1e-12 and cvx.dual_bound <= direct.objective
    assert direct.objective == pytest.approx(cvx.objective, abs=1e-7)


@pytest.mark.parametrize("method", ["hinf-bounded", "proposed"])
def test_a_working_set_without_some_rows_still_bounds_the_whole_grid(paper_problem, method):
    """Leaving out rows (the bound where |L| is far from g) keeps the dual bound a bound on the
    optimum with every row, from a plain solve with every row."""
    from workbench.design.certify import _clarabel_raw

    problem = paper_problem.with_settings(method=method, grid=400)
    full = solve(problem, "cvxpy")
    k = problem.omega.size
    keep_l = problem.omega > problem.qfilter.cutoff_rad_per_sample  # |L| near g: high band
    raw = _clarabel_raw(problem, rows=(np.ones(k, bool), keep_l))
    part = raw.assemble()
    assert raw.w is not None and np.all(raw.w[:, ~keep_l] == 0)
    assert part.dual_bound <= full.objective + 1e-9
    # the rows left out are inactive here: the same optimum, verified on the whole grid
    assert part.success and part.objective == pytest.approx(full.objective, abs=1e-6)
    # a row the taps need, left out, is seen: without the residual rows the cost is higher
    loose = _clarabel_raw(problem, rows=(problem.omega > 1.0, np.ones(k, bool))).assemble()
    assert not loose.success or loose.dual_bound <= full.objective + 1e-9


def test_direct_rounds_give_the_bracket_of_rounds_through_cvxpy(paper_problem):
    """Split rows and Clarabel direct, or both rows everywhere through cvxpy: one optimum."""
    problem = paper_problem.with_settings(method="proposed")
    fast = certify_dense(problem, frequencies=4001, initial=32)
    slow = certify_dense(problem, frequencies=4001, initial=32, direct=False)
    assert fast.success and slow.success and slow.result.backend == "cvxpy"
    assert fast.lower_bound <= slow.upper_bound + 1e-12
    assert slow.lower_bound <= fast.upper_bound + 1e-12
    assert max(fast.gap, slow.gap) < 1e-6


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
    from workbench.design.certify import GAP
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
        # the exchange ended on the bracket's width, or with nothing violated beyond tol
        assert cert.gap <= GAP * max(1.0, cert.upper_bound) or cert.violation <= 1e-9


@pytest.mark.parametrize(("order", "cutoff_hz"), [(1, 0.02), (2, 0.02), (5, 0.02), (8, 0.4)])
def test_dense_q_equals_the_filter_response(order, cutoff_hz):
    """The closed-form Butterworth gain is the sections' response (scipy's design) to rounding."""
    from workbench.design.certify import _q_dense
    from workbench.qfilter import QFilter

    qfilter = QFilter(order, cutoff_hz, 1.0)
    omega = np.linspace(0.0, np.pi, 5001)
    expected = qfilter.response(omega)
    got = _q_dense(qfilter, omega)
    assert np.abs(got - expected).max() <= 1e-12 * max(1.0, expected.max())
    assert got[0] == pytest.approx(1.0, abs=1e-15)
    wc = qfilter.cutoff_rad_per_sample  # -6 dB at the cutoff for the forward-backward filter
    assert _q_dense(qfilter, np.array([wc]))[0] == pytest.approx(0.5, abs=1e-14)


def test_modal_pwy_equals_the_state_space_resolvent():
    from workbench.innerloop import InnerLoop

    loop = InnerLoop.paper()
    omega = np.linspace(0.0, np.pi, 97) / loop.model.sample_time
    q = np.exp(1j * omega * loop.model.sample_time)
    direct = np.asarray(loop.Pwy_system(q), complex).reshape(-1)
    assert np.allclose(loop.Pwy(omega), direct, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_the_certificate_carries_the_success_rule_on_the_dense_grid(method):
    """``verified`` of a certificate: its numbers measured again here, on the whole grid."""
    from workbench.design import DesignProblem, DesignSettings
    from workbench.innerloop import InnerLoop

    problem = DesignProblem.from_loop(InnerLoop.paper(), DesignSettings(method=method))
    cert = certify_dense(problem)
    ver = cert.verified
    assert cert.success and ver.passed and ver.reason == ""
    omega = np.linspace(0.0, np.pi, cert.frequencies)
    P = np.asarray(problem.pwy(omega)).ravel()
    Q = problem.qfilter.response(omega)
    L = np.exp(1j * omega) * np.polyval(cert.l[::-1], np.exp(1j * omega))
    hinf = np.abs(Q * (1 - P * L)).max()
    cost = hinf + (cert.upper_bound - cert.hinf)  # the convergence term does not depend on it
    assert ver.objective == pytest.approx(cost, rel=1e-9)
    assert ver.dual_bound == cert.lower_bound <= ver.objective
    assert 0 <= ver.gap <= ver.tolerance * max(1.0, ver.objective)
    if method != "hinf":
        assert np.abs(L).max() <= problem.settings.g * (1 + 1e-12)
    assert ver.violation <= ver.tolerance


def test_a_certificate_cut_short_says_why(paper_problem):
    cert = certify_dense(paper_problem.with_settings(method="hinf-bounded"), max_rounds=1)
    assert not cert.verified.passed and "did not settle" in cert.verified.reason
