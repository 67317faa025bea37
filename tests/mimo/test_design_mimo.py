"""The 4x4 design: the SDP and the NLP agree, the dense certificate, the decentralised baseline.

Reduced sizes (2 taps, coarse grids) keep the tests short; the full 10-tap design on
1000 frequencies is measured in benchmarks/bench_mimo.py.
"""

import numpy as np
import pytest

from workbench.mimo import (
    MimoDesignProblem,
    MimoDesignSettings,
    certify_mimo,
    decentralised,
    sigma_over,
    solve_mimo,
)


@pytest.fixture(scope="module")
def small(loop4):
    return MimoDesignProblem.from_loop(
        loop4, MimoDesignSettings(method="hinf-bounded", taps=1, grid=24)
    )


@pytest.fixture(scope="module")
def both(small):
    return {b: solve_mimo(small, b) for b in ("cvxpy", "casadi")}


def test_backends_agree_and_certificate(small, both):
    cv, ca = both["cvxpy"], both["casadi"]
    assert cv.success and ca.success
    assert ca.objective == pytest.approx(cv.objective, rel=1e-4)
    # the SDP's dual bound is below both solutions' cost, and close to it
    assert cv.dual_bound is not None and ca.dual_bound is None
    assert cv.dual_bound <= min(cv.objective, ca.objective) + 1e-9
    assert cv.objective - cv.dual_bound < 1e-3 * cv.objective
    for r in (cv, ca):
        assert r.max_abs_L <= 20 * (1 + 1e-6) and r.violation < 1e-6
        assert r.spectral_radius <= r.hinf + 1e-12
        assert r.l.shape == (1, 4, 4)


def test_measures_are_independent_of_the_solver(small, both):
    """hinf is the largest singular value of Q (I - P L) computed from the taps directly."""
    r = both["cvxpy"]
    L = np.einsum("ik,kab->iab", np.exp(1j * np.multiply.outer(small.omega, [1])), r.l)
    E = small.Q[:, None, None] * (np.eye(4) - small.P @ L)
    assert np.linalg.norm(E, ord=2, axis=(1, 2)).max() == pytest.approx(r.hinf, rel=1e-12)


@pytest.fixture(scope="module")
def certificates(small):
    return {b: certify_mimo(small, b, frequencies=2000, initial=12) for b in ("cvxpy", "casadi")}


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_dense_certificate_below_one(both, certificates, backend):
    cert = certificates[backend]
    assert cert.success and cert.converged
    assert cert.hinf < 1 and cert.spectral_radius <= cert.hinf + 1e-12
    # the optimum on the dense grid is at least the coarse grid's
    assert cert.hinf >= both[backend].hinf - 1e-7
    assert cert.max_abs_L <= 20 * (1 + 1e-6)


def test_dense_certificates_agree(certificates):
    cv, ca = certificates["cvxpy"], certificates["casadi"]
    assert ca.hinf == pytest.approx(cv.hinf, rel=1e-4)
    assert cv.lower_bound is not None and cv.lower_bound <= cv.upper_bound + 1e-9


def test_decentralised_baseline_on_the_coupled_plant(small, both):
    dec = decentralised(small)
    # its diagonal entries of Q (I - P L) are each channel's own SISO error: sigma >= them
    assert dec.hinf >= max(dec.hinf_channels) - 1e-9
    assert dec.spectral_radius <= dec.hinf + 1e-12
    # the diagonal L is a feasible point of the MIMO problem, so the MIMO optimum is no worse
    assert both["cvxpy"].hinf <= dec.hinf + 1e-6
    # mirror symmetry of the rod: channels 1 and 4, 2 and 3 get the same SISO design
    assert dec.hinf_channels[0] == pytest.approx(dec.hinf_channels[3], rel=1e-6)
    assert dec.hinf_channels[1] == pytest.approx(dec.hinf_channels[2], rel=1e-6)
    L = small.response(dec.l, small.omega)
    assert np.all(L[:, ~np.eye(4, dtype=bool)] == 0)
    assert sigma_over(L).max() <= 20 * (1 + 1e-6)
