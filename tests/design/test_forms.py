"""One problem, two forms: the paper's channel posed in the m-channel form is the SOCP.

The one-channel problem is posed as an SOCP (the fast path); the same problem
in the m-channel form is an SDP on the 2 x 2 real embedding. Both give the
paper's designs (ii) and (iii) on its 1000-point grid, with both backends (the
property the MIMO copy's special-case test pinned, now on the one code path).
"""

import numpy as np
import pytest

from workbench.control.learning import LearningFilter
from workbench.design import DesignProblem, DesignSettings, certify_dense, solve

#: Today's figures of the paper's designs (ii) and (iii) (workbench design / reproduce).
HINF_II, HINF_III = 0.869427, 0.931301


@pytest.fixture(scope="module")
def loop():
    from workbench.control.innerloop import InnerLoop

    return InnerLoop.paper()


@pytest.mark.parametrize(
    ("method", "hinf", "backend"),
    [
        ("hinf-bounded", HINF_II, "casadi"),
        ("proposed", HINF_III, "casadi"),
        ("proposed", HINF_III, "cvxpy"),
    ],
)
def test_the_matrix_form_gives_the_paper_designs_to_1e6(loop, method, hinf, backend):
    settings = DesignSettings(method=method)
    matrix = DesignProblem.from_loop(loop, settings, scalar=False)
    socp = DesignProblem.from_loop(loop, settings)
    assert not matrix.scalar and socp.scalar and matrix.m == socp.m == 1
    cert = certify_dense(matrix, backend, frequencies=1000)  # the working set on the grid
    assert cert.success and np.shape(cert.l) == (10, 1, 1)
    ev = matrix.evaluate(cert.l)
    ref = solve(socp)
    assert ev.hinf == pytest.approx(ref.hinf, abs=1e-6)
    assert ev.hinf == pytest.approx(hinf, abs=1e-6)
    # the same taps measured by the SOCP form: one problem
    same = socp.evaluate(np.ravel(cert.l))
    assert same.hinf == pytest.approx(ev.hinf, rel=1e-12)
    assert same.max_abs_L == pytest.approx(ev.max_abs_L, rel=1e-12) and ev.max_abs_L <= 20 + 1e-6
    assert cert.lower_bound <= ref.objective + 1e-9 and ref.dual_bound <= cert.upper_bound + 1e-9


def test_the_matrix_form_has_the_socp_maps_and_norms(loop):
    settings = DesignSettings(method="hinf-bounded", grid=300)
    matrix = DesignProblem.from_loop(loop, settings, scalar=False)
    socp = DesignProblem.from_loop(loop, settings)
    taps = solve(socp).l
    w = np.linspace(0.0, np.pi, 301)
    np.testing.assert_allclose(matrix.error_map(taps, w), socp.error_map(taps, w), atol=1e-13)
    one = LearningFilter(taps)
    as_matrix = matrix.learning_filter(taps)
    e = np.random.default_rng(1).standard_normal(200)
    np.testing.assert_allclose(as_matrix.apply(e[:, None])[:, 0], one.apply(e), atol=1e-13)
    # the all-frequency norm of the m-channel method (AB13DD refined) and of the verified
    # one-channel branch and bound agree
    exact_m, exact_1 = matrix.hinf_exact(taps), socp.hinf_exact(taps)
    assert exact_m.value == pytest.approx(exact_1.value, rel=1e-8)
