"""The design problem (38): settings, conditioning, measures, analytic optima, certificates."""

import numpy as np
import pytest

from workbench.design import METHODS, DesignProblem, DesignSettings, solve
from workbench.errors import OptionError


@pytest.mark.parametrize(
    ("kwargs", "option"),
    [
        ({"g": 0.0}, "g"),
        ({"g": -1.0}, "g"),
        ({"omega_r": -0.1}, "omega_r"),
        ({"omega_r": 3.2}, "omega_r"),
        ({"taps": 0}, "taps"),
        ({"grid": 1}, "grid"),
        ({"method": "h2"}, "method"),
        ({"gamma_max": 1.5}, "gamma_max"),
        ({"gamma_max": 0.0}, "gamma_max"),
        ({"cutoff_hz": -0.1}, "cutoff_hz"),
    ],
)
def test_bad_settings_refused_in_one_line(kwargs, option):
    with pytest.raises(OptionError) as err:
        DesignSettings(**kwargs)
    assert err.value.option == option and "\n" not in str(err.value)


def test_cutoff_at_or_above_nyquist_refused():
    for cutoff in (0.5, 0.8):
        with pytest.raises(OptionError, match="cutoff_hz") as err:
            DesignProblem(lambda w: np.ones_like(w), DesignSettings(cutoff_hz=cutoff))
        assert "[5e-06, 0.5) Hz" in str(err.value)


def test_a_cutoff_too_low_for_the_filter_or_the_grid_is_refused():
    """1e-12 Hz broke the Butterworth design (SVD did not converge)."""
    for cutoff in (1e-12, 4e-6):
        with pytest.raises(OptionError, match=r"cutoff_hz must be a number in \[5e-06, 0.5\) Hz"):
            DesignProblem(lambda w: np.ones_like(w), DesignSettings(cutoff_hz=cutoff))
    q = DesignProblem(lambda w: np.ones_like(w), DesignSettings(cutoff_hz=5e-6)).qfilter
    assert q.response(np.array([0.0]))[0] == pytest.approx(1.0, abs=1e-6)  # DC gain sound


def test_grid_is_the_papers_and_includes_both_ends(paper_problem):
    w = paper_problem.omega
    assert w.size == 1000 and w[0] == 0.0 and w[-1] == pytest.approx(np.pi)
    # P_wy(1) = 1 because N is the inverse DC gain; Q(1) = 1
    assert paper_problem.P[0] == pytest.approx(1.0, abs=1e-9)
    assert paper_problem.Q[0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_change_of_variables_makes_the_constraint_matrix_orthonormal(paper_problem, method):
    p = paper_problem.with_settings(method=method)
    d = p.data
    a = d.A.reshape(-1, d.n)
    gram = a.T @ a
    if p.settings.bounded:
        f = d.F.reshape(-1, d.n) / p.settings.g
        gram = gram + f.T @ f
    assert np.allclose(gram, np.eye(d.n), atol=1e-10)
    # while the grid matrix in the taps themselves is very badly conditioned
    phi = p.basis(p.omega)
    a_l = (p.Q * p.P)[:, None] * phi
    assert np.linalg.cond(np.vstack([a_l.real, a_l.imag])) > 1e7


def test_zero_filter_measures(paper_problem):
    ev = paper_problem.evaluate(np.zeros(10))
    assert ev.hinf == pytest.approx(1.0) and ev.max_abs_L == 0.0
    assert ev.convergence_at_omega_r == pytest.approx(1.0)
    assert ev.violation == 0.0


def test_coarse_grid_keeps_the_taps_it_can_see():
    p = DesignProblem(lambda w: np.exp(-1j * w), DesignSettings(method="hinf-bounded", grid=2))
    assert p.data.n == 2  # w = 0 and pi see only two real combinations of ten taps
    r = solve(p)
    assert r.success and r.l.shape == (10,)


def test_delay_plant_hinf_optimum_is_zero(delay_problem):
    r = solve(delay_problem)
    assert r.success and r.hinf < 1e-6
    assert np.allclose(r.l, [1.0, 0.0, 0.0, 0.0], atol=1e-5)


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_delay_plant_bounded_optimum_is_one_minus_g(delay_problem, backend):
    # |L| <= g forces |1 - L(1)| >= 1 - g at w = 0 where Q = 1; l_1 = g attains it
    p = delay_problem.with_settings(method="hinf-bounded", g=0.3)
    r = solve(p, backend)
    assert r.success
    assert r.hinf == pytest.approx(0.7, abs=1e-6)
    assert r.objective == pytest.approx(0.7, abs=1e-6)
    # the certificate bounds the true optimum (IPOPT's own objective may sit 1e-8 below it,
    # at a point that violates a constraint by its tolerance)
    assert r.dual_bound <= 0.7 + 1e-9 and r.dual_bound == pytest.approx(0.7, abs=1e-6)


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_delay_plant_proposed_adds_the_term_at_omega_r(delay_problem, backend):
    p = delay_problem.with_settings(method="proposed", g=0.3, omega_r=0.0)
    r = solve(p, backend)
    assert r.objective == pytest.approx(1.4, abs=1e-6)
    assert r.convergence_at_omega_r == pytest.approx(0.7, abs=1e-6)
    assert r.dual_bound == pytest.approx(1.4, abs=1e-5)


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_infeasible_margin_reported_with_the_solvers_status(delay_problem, backend):
    # gamma >= 1 - g = 0.7 on this plant, so gamma <= 0.5 cannot hold
    p = delay_problem.with_settings(method="hinf-bounded", g=0.3, gamma_max=0.5)
    r = solve(p, backend)
    assert not r.success and r.infeasible
    assert r.status in ("infeasible", "Infeasible_Problem_Detected")
    assert r.l is None and r.hinf is None and r.dual_bound is None
    with pytest.raises(ValueError, match="no learning filter"):
        _ = r.learning_filter


def test_g_tiny_is_feasible_with_gamma_near_one(paper_problem):
    # with gamma_max = 1, L = 0 is always feasible: a tiny g gives gamma ~ 1 - g, not infeasible
    r = solve(paper_problem.with_settings(method="hinf-bounded", g=1e-3))
    assert r.success and 1 - 2e-3 < r.hinf <= 1.0 + 1e-9


def test_dual_bound_is_a_lower_bound_for_any_multipliers(paper_problem):
    """Weak duality: perturbed multipliers bound the optimum from below; exact ones meet it."""
    from workbench.design import build

    p = paper_problem.with_settings(method="hinf")
    built = build(p, "cvxpy")
    res = built.solve()
    z = -np.asarray(built.hinf_cone.dual_value[1])
    assert p.dual_bound(z) == pytest.approx(res.objective, abs=1e-6)
    rng = np.random.default_rng(0)
    for scale in (0.01, 0.1, 1.0):
        noisy = z * (1 + scale * rng.standard_normal(z.shape)) + 1e-3 * scale * rng.standard_normal(
            z.shape
        )
        bound = p.dual_bound(noisy)
        assert bound <= res.objective + 1e-9
    assert p.dual_bound(np.zeros_like(z)) <= res.objective


def test_casadi_reaches_a_zero_optimum(delay_problem):
    # gamma* = 0 sits at the apex of every cone; the NLP form must still converge
    r = solve(delay_problem, "casadi")
    assert r.success and r.hinf < 1e-6
    # P L = 1 where Q passes (|Q| >= 0.5, omega <= 0.13 rad/sample); there the four taps differ
    # only by terms of order omega^2 and beyond, so the NLP's tolerance leaves them free to
    # about 1e-4 (2.3e-4 on an AMD EPYC, where 1e-5 failed): L = q within 1e-3
    omega = np.linspace(0.0, np.pi, 4001)
    band = np.abs(delay_problem.qfilter.response(omega)) >= 0.5
    pl = np.exp(-1j * omega) * (np.exp(1j * np.outer(omega, np.arange(1, 5))) @ r.l)
    assert np.abs(1.0 - pl[band]).max() < 1e-6
    assert np.allclose(r.l, [1.0, 0.0, 0.0, 0.0], atol=1e-3)
