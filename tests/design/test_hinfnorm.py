"""The H-infinity norm over all frequencies against an analytic case, dense grids and AB13DD."""

import numpy as np
import pytest

from workbench.design import DesignProblem, DesignSettings, certify_dense, solve
from workbench.design.hinfnorm import RTOL, causal_realisation, hinf_exact
from workbench.qfilter import QFilter

#: A one-step delay P = 1/z (one state at the origin) and L = l_1 z + l_2 z^2: 1 - P L = 1 - l_1
#: - l_2 z, and with a first-order Butterworth Q = 1 / (1 + x / t_c^2), x = tan^2(w / 2).
DELAY = (np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)))
TAPS = np.array([0.5, 0.45])
CUTOFF = 0.2  # Hz at T_s = 1 s


def analytic_peak():
    """``max_w Q |1 - l_1 - l_2 e^{jw}|`` from the roots of a cubic in x = tan^2(w / 2)."""
    a = (1 - TAPS[0]) ** 2 + TAPS[1] ** 2  # |E|^2 = a - b cos w
    b = 2 * (1 - TAPS[0]) * TAPS[1]
    tc2 = np.tan(np.pi * CUTOFF) ** 2
    num = np.poly1d([a + b, a - b])  # |E|^2 (1 + x), cos w = (1 - x) / (1 + x)
    den = np.poly1d([1, tc2]) ** 2 * np.poly1d([1, 1])  # (F^2 / tc^4)^-1 numerator side

    def f2(x):
        return tc2**2 * num(x) / den(x)

    stationary = (num.deriv() * den - num * den.deriv()).roots
    xs = [0.0] + [r.real for r in stationary if abs(r.imag) < 1e-12 and r.real >= 0]
    x = max(xs, key=f2)
    return float(np.sqrt(f2(x))), float(2 * np.arctan(np.sqrt(x)))


def test_first_order_case_has_the_analytic_peak():
    peak, where = analytic_peak()
    assert 0.5 < where < 2.5  # an interior peak, not at an end of [0, pi]
    res = hinf_exact(DELAY, QFilter(1, CUTOFF), TAPS)
    assert res.converged
    assert peak <= res.value <= peak * (1 + 2 * RTOL)
    assert res.attained <= peak * (1 + 1e-12)
    assert res.frequency == pytest.approx(where, abs=1e-4)
    # the state-space route (AB13DD on the causal realisation) agrees on this easy case
    assert res.state_space == pytest.approx(peak, rel=1e-9)


def test_causal_realisation_has_the_magnitude_of_the_non_causal_function(paper_problem):
    """|G(e^{jw})| of the state-space system equals |Q (1 - P_wy L)| computed directly."""
    problem = paper_problem.with_settings(method="hinf-bounded")
    res = solve(problem)
    a, b, c, d = causal_realisation(problem.pwy_ss, problem.qfilter.sos, res.l)
    w = np.random.default_rng(5).uniform(0.0, np.pi, 40)
    z = np.exp(1j * w)
    g = np.array([(c @ np.linalg.solve(zk * np.eye(a.shape[0]) - a, b))[0, 0] for zk in z])
    g += d[0, 0]
    direct = problem.qfilter.response(w) * np.abs(
        1 - problem.pwy(w) * res.learning_filter.response(w)
    )
    assert np.abs(np.abs(g) - direct).max() < 1e-10


def test_pwy_state_space_is_the_same_pwy(paper_problem):
    a, b, c = paper_problem.pwy_ss
    w = np.linspace(0.0, np.pi, 17)
    ss = [(c @ np.linalg.solve(np.exp(1j * x) * np.eye(a.shape[0]) - a, b))[0, 0] for x in w]
    assert np.allclose(ss, paper_problem.pwy(w), rtol=1e-10, atol=1e-14)


@pytest.fixture(scope="module")
def designs(paper_problem):
    """Designs (i), (ii), (iii) with both backends on the paper's 1000-point grid."""
    out = {}
    for method in ("hinf", "hinf-bounded", "proposed"):
        problem = paper_problem.with_settings(method=method)
        for backend in ("cvxpy", "casadi"):
            out[method, backend] = problem, solve(problem, backend)
    return out


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_exact_norm_against_a_200000_point_grid(designs, method, backend):
    """Equal to the maximum over 200,000 frequencies within 1e-7 relative, never below it.

    Design (i)'s peak is sharp: a grid point 7.85e-6 rad/sample (half the spacing) from it
    is 1.6e-7 below; the paper's designs land 5.4e-6 away, 8e-8 below."""
    problem, res = designs[method, backend]
    assert res.success
    dense = problem.on_frequencies(np.linspace(0.0, np.pi, 200_000)).evaluate(res.l).hinf
    assert res.hinf <= res.hinf_exact  # the 1000-point grid too
    assert dense <= res.hinf_exact
    assert (res.hinf_exact - dense) / res.hinf_exact < 1e-7


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_ab13dd_on_the_realisation_agrees(designs, method):
    """Two independent routes. AB13DD's symplectic pencil is accurate for (ii) and (iii); for
    (i), taps of 1e7 leave it off by about 2e-4 (why the verified bound is the one reported)."""
    _, res = designs[method, "cvxpy"]
    exact = res.exact
    rel = 1e-3 if method == "hinf" else 1e-8
    assert exact.state_space == pytest.approx(exact.value, rel=rel)
    assert exact.state_space <= exact.value


def test_dense_certificate_brackets_the_all_frequency_cost(paper_problem):
    problem = paper_problem.with_settings(method="proposed")
    cert = certify_dense(problem, frequencies=20_001)
    assert cert.success
    assert cert.hinf <= cert.hinf_exact <= cert.hinf * (1 + 1e-6)
    assert cert.lower_bound <= cert.upper_bound <= cert.upper_bound_exact
    assert cert.upper_bound_exact - cert.lower_bound < 2e-6


def test_no_state_space_no_exact_norm(delay_problem):
    res = solve(delay_problem)
    assert res.success and res.hinf_exact is None and res.as_dict()["hinf_exact"] is None
    ss = DesignProblem(delay_problem.pwy, delay_problem.settings, pwy_ss=DELAY)
    res = solve(ss)
    assert res.hinf_exact >= res.hinf


def test_bad_state_space_refused(delay_problem):
    with pytest.raises(ValueError, match="pwy_ss"):
        DesignProblem(
            delay_problem.pwy, DesignSettings(), pwy_ss=(np.eye(2), np.ones(3), np.ones(2))
        )


def test_design_i_is_accurate_where_its_taps_are_1e7(designs):
    """The split form of P L keeps the accuracy the 1e7 taps of design (i) would cancel: its
    value at the peak equals a 40-digit evaluation of Q |1 - P L| from the taps themselves."""
    import mpmath as mp  # in the test extra: a missing one is a failure, not a skip

    problem, res = designs["hinf", "cvxpy"]
    assert np.abs(res.l).max() > 1e6
    exact = res.exact
    with mp.workdps(40):  # mpmath's precision is global: restored on leaving
        a, b, c = (mp.matrix(m.tolist()) for m in problem.pwy_ss)
        z = mp.exp(1j * mp.mpf(exact.frequency))
        p = (c * mp.lu_solve(z * mp.eye(a.rows) - a, b))[0]
        big_l = sum(mp.mpf(float(lk)) * z ** (k + 1) for k, lk in enumerate(res.l))
        h = 1
        for sec in problem.qfilter.sos:
            num = sum(mp.mpf(float(sec[i])) * z ** (-i) for i in range(3))
            h *= num / sum(mp.mpf(float(sec[3 + i])) * z ** (-i) for i in range(3))
        reference = float(abs(h) ** 2 * abs(1 - p * big_l))
    assert exact.attained == pytest.approx(reference, rel=1e-10)
    assert reference <= exact.value


def test_an_unstable_pwy_has_no_finite_norm(delay_problem):
    unstable = (np.array([[1.5]]), np.ones((1, 1)), np.ones((1, 1)))
    problem = DesignProblem(delay_problem.pwy, delay_problem.settings, pwy_ss=unstable)
    assert problem.hinf_exact(np.ones(delay_problem.taps)) is None
