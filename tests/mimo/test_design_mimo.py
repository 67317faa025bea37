"""The 4x4 design: the SDP and the NLP agree, the dense certificate, the decentralised baseline.

Reduced sizes (2 taps, coarse grids) keep the tests short; the full 10-tap design on
1000 frequencies is measured in benchmarks/bench_mimo.py.
"""

import numpy as np
import pytest

from workbench.design import (
    DesignProblem,
    DesignSettings,
    certify_dense,
    decentralised,
    sigma_max,
    solve,
)

#: The 4x4 designs' bound on sigma_max(L) (workbench.core.defaults.MIMO_DESIGN_G).
G = 5.0


@pytest.fixture(scope="module")
def small(loop4):
    return DesignProblem.from_loop(
        loop4, DesignSettings(method="hinf-bounded", taps=1, grid=24, g=G)
    )


@pytest.fixture(scope="module")
def both(small):
    return {b: solve(small, b) for b in ("cvxpy", "casadi")}


def test_backends_agree_and_certificate(small, both):
    cv, ca = both["cvxpy"], both["casadi"]
    assert cv.success and ca.success
    assert ca.objective == pytest.approx(cv.objective, rel=1e-4)
    # each backend's certified lower bound is below both solutions' cost, and close to it
    for r in (cv, ca):
        assert r.dual_bound is not None
        assert r.dual_bound <= min(cv.objective, ca.objective) + 1e-12
        assert r.objective - r.dual_bound < 1e-6 * r.objective
        assert r.verified.passed, r.verified.reason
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
    return {b: certify_dense(small, b, frequencies=2000, initial=12) for b in ("cvxpy", "casadi")}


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
    assert sigma_max(L).max() <= 20 * (1 + 1e-6)


@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_direct_cone_program_is_the_cvxpy_sdp(loop4, method):
    """The SDP handed to Clarabel directly and the cvxpy formulation: one optimum."""
    p = DesignProblem.from_loop(loop4, DesignSettings(method=method, taps=2, grid=20, g=G))
    direct, ref = solve(p, "cvxpy"), solve(p, "cvxpy", direct=False)
    assert direct.backend == "clarabel" and ref.backend == "cvxpy"
    assert direct.objective == pytest.approx(ref.objective, rel=1e-6)
    for r in (direct, ref):  # each bound is below both optima
        assert r.dual_bound <= min(direct.objective, ref.objective) + 1e-12


def test_nlp_dual_bound_is_a_bound_of_the_sdp(loop4):
    """The bound built from IPOPT's multipliers is below the SDP's optimum (weak duality)."""
    p = DesignProblem.from_loop(loop4, DesignSettings(method="proposed", taps=1, grid=16, g=G))
    sdp, nlp = solve(p, "cvxpy"), solve(p, "casadi")
    assert nlp.dual_bound is not None and sdp.dual_bound is not None
    assert nlp.dual_bound <= sdp.objective + 1e-12
    assert sdp.objective - nlp.dual_bound < 1e-6


def test_causal_realisation_has_the_gain_of_the_error(small, both):
    """sigma_max of the causal state-space G equals that of Q (I - P L) (independent: P's modes)."""
    from workbench.design.hinfnorm import causal_realisation

    taps = both["cvxpy"].l
    A, B, C, D = causal_realisation(small.pwy_ss, small.qfilter.sos, taps, small.powers)
    w = np.array([0.0, 1e-3, 0.05, 0.4, 1.7, 3.1])
    z = np.exp(1j * w)
    G = np.stack([C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, B) + D for zi in z])
    assert sigma_max(G) == pytest.approx(sigma_max(small.error_map(taps, w)), rel=1e-10)


def test_hinf_exact_against_a_dense_grid(small, both):
    """The supremum over all frequencies: at least every grid value, within 1e-7 of 2e5 points."""
    taps = both["cvxpy"].l
    norm = small.hinf_exact(taps)
    grid = sigma_max(small.error_map(taps, np.linspace(0, np.pi, 200_001))).max()
    assert norm.value >= grid * (1 - 1e-12)
    assert norm.value <= grid * (1 + 1e-7)
    assert norm.state_space == pytest.approx(norm.attained, rel=1e-8)  # AB13DD and the peak


def test_hinf_exact_with_lag_taps(loop4):
    """Powers below 1 (lag taps) enter the causal realisation too."""
    p = DesignProblem.from_loop(
        loop4, DesignSettings(method="hinf-bounded", taps=2, lag_taps=2, grid=16, g=G)
    )
    rng = np.random.default_rng(3)
    taps = 0.3 * rng.standard_normal((4, 4, 4))
    norm = p.hinf_exact(taps)
    grid = sigma_max(p.error_map(taps, np.linspace(0, np.pi, 200_001))).max()
    assert grid * (1 - 1e-12) <= norm.value <= grid * (1 + 1e-7)


def test_decentralised_on_the_dense_grid(small):
    dec = decentralised(small, frequencies=20_000)
    d = dec.dense
    # the supremum over all frequencies is at least the value at every point of either grid
    assert d.hinf_exact >= max(d.hinf, dec.hinf) * (1 - 1e-12)
    assert d.spectral_radius <= d.hinf + 1e-12
    assert d.hinf_exact == pytest.approx(d.hinf_exact_state_space, rel=1e-8)
    assert dec.as_dict()["dense"]["frequencies"] == 20_000


@pytest.mark.slow
def test_backends_agree_at_the_default_settings_on_1000_points(loop4):
    """The default design (proposed, g = 5, Q, 1000 points) by the working set, both backends.

    Three taps instead of the default ten keep the NLP within the suite's time (the ten-tap
    figures, same check, are rows of benchmarks/bench_mimo.py).
    """
    p = DesignProblem.from_loop(loop4, DesignSettings(taps=3, g=G))
    assert p.settings.method == "proposed" and p.settings.grid == 1000
    certs = {b: certify_dense(p, b, frequencies=1000) for b in ("cvxpy", "casadi")}
    costs = {}
    for b, c in certs.items():
        assert c.success, c.result.status
        ev = p.evaluate(c.l)  # measured on the 1000 points from the taps alone
        costs[b] = ev.hinf + ev.convergence_at_omega_r
        assert ev.hinf < 1
    assert costs["casadi"] == pytest.approx(costs["cvxpy"], rel=1e-4)
    for c in certs.values():  # each certified bound is below both optima, and close
        assert c.lower_bound <= min(costs.values()) + 1e-12
        assert min(costs.values()) - c.lower_bound < 1e-6


def test_support_resolve_bound_is_below_the_optimum(loop4, monkeypatch):
    """The re-solve on the multipliers' support (taken when the gap misses the
    tolerance, forced here with a zero tolerance) gives a bound below the optimum
    of the whole grid's SDP solved independently (cvxpy), and the higher bound is kept."""
    from workbench.core import defaults
    from workbench.design import conic
    from workbench.design.conic import ClarabelSdpDesign as MimoClarabelDesign

    p = DesignProblem.from_loop(loop4, DesignSettings(method="proposed", taps=2, grid=40, g=G))
    ref = solve(p, "cvxpy", direct=False)
    plain = MimoClarabelDesign(p).solve()
    monkeypatch.setattr(defaults, "DESIGN_VERIFY_TOL", 0.0)
    bounds = []
    support = MimoClarabelDesign._support_solve

    def spy(self, z, fraction):
        bounds.append(support(self, z, fraction))
        return bounds[-1]

    monkeypatch.setattr(MimoClarabelDesign, "_support_solve", spy)
    res = MimoClarabelDesign(p).solve()
    assert len(bounds) == len(conic.SUPPORT_FRACTIONS) and None not in bounds
    assert max(bounds) <= ref.objective + 1e-12  # weak duality: each support is a relaxation
    assert res.dual_bound == max(*bounds, plain.dual_bound)
    assert res.objective == pytest.approx(plain.objective, abs=1e-12)  # taps of the whole grid
    assert not res.verified.passed  # no gap passes a zero tolerance


_CLI = ["mimo", "design", "--method", "hinf-bounded", "--taps", "1", "--grid", "24"]
_CLI += ["--frequencies", "300", "--no-baseline"]


@pytest.mark.parametrize("json_out", [True, False])
def test_cli_exit_code_is_verified_passed(capsys, monkeypatch, json_out):
    """``workbench mimo design`` exits 0 exactly when ``verified.passed`` (as ``workbench
    design``): a verification that fails (forced with a zero tolerance) exits 1."""
    import json

    from workbench.cli import main
    from workbench.core import defaults

    argv = _CLI + (["--json"] if json_out else [])
    assert main(argv) == 0
    out = capsys.readouterr().out
    if json_out:
        doc = json.loads(out)
        assert doc["verified"]["passed"] and doc["verified"]["gap"] <= 1e-6
    monkeypatch.setattr(defaults, "DESIGN_VERIFY_TOL", 0.0)
    assert main(argv) == 1
    out = capsys.readouterr().out
    if json_out:
        assert json.loads(out)["verified"]["passed"] is False
    else:
        assert "not verified" in out and "from the certificate" in out
