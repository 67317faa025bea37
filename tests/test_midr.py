"""MIDR(M): structure, invariants and convergence against the exact PDE solution."""

import casadi as ca
import numpy as np
import pytest

from workbench import exact
from workbench.errors import OptionError
from workbench.midr import MIDR
from workbench.rod import Rod


@pytest.fixture(scope="module")
def rod():
    return Rod.paper()


def test_paper_model_has_13_states_in_paper_order(rod):
    model = MIDR(3).build(4)
    assert model.n_states == 13
    assert model.state_names[:5] == [
        "theta_1_0",
        "theta_1_1",
        "theta_1_2",
        "theta_1_3",
        "theta_2_1",
    ]
    assert model.state_names[-1] == "theta_4_3"
    sys = model.state_space(rod)
    assert sys.nstates == 13 and sys.ninputs == 5 and sys.noutputs == 4


def test_symbols_and_functions_are_named():
    model = MIDR(2).build(3)
    assert model.rhs.name() == "midr_rhs"
    assert model.rhs.name_in() == ["theta", "Qdot", "theta_a", "p"]
    assert model.output.name() == "midr_output"
    assert model.theta[0].name() == "theta_0"
    assert model.qdot[0].name() == "Qdot_0"
    assert [model.p[k].name() for k in range(7)][:2] == ["length", "width"]


def test_symbolic_parameters_match_numeric_model(rod):
    """The rhs keeps the physical parameters symbolic: another rod, same Function."""
    model = MIDR(3).build(4)
    other = rod.with_params({"conductivity": 200.0, "length": 0.5})
    A, B, _ = model.matrices(other)
    x = np.linspace(0.1, 1.3, 13)
    u = np.array([1.0, -2.0, 0.5, 3.0])
    d = 0.7
    f = np.array(model.rhs(x, u, d, other.parameter_vector())).ravel()
    assert f == pytest.approx(A @ x + B @ np.r_[u, d], rel=1e-12)


@pytest.mark.parametrize("M,S", [(1, 1), (1, 4), (3, 4), (5, 2), (8, 4), (12, 16)])
def test_ambient_only_steady_state_is_ambient_everywhere(rod, M, S):
    model = MIDR(M).build(S)
    A, B, C = model.matrices(rod.with_params(segments=S))
    theta = np.linalg.solve(A, -B[:, -1] * 2.5)  # theta_a = 2.5 K, no heat flow
    assert theta == pytest.approx(np.full(model.n_states, 2.5), rel=1e-9)
    assert C @ theta == pytest.approx(np.full(S, 2.5), rel=1e-9)


@pytest.mark.parametrize("M", [1, 2, 3, 6, 12])
def test_energy_balance_holds_exactly(rod, M):
    """(10): the rate of change of the stored heat equals heat in minus convection."""
    S = 4
    model = MIDR(M).build(S)
    A, B, _ = model.matrices(rod)
    rng = np.random.default_rng(M)
    x, u = rng.normal(size=model.n_states), rng.normal(size=S)
    dx = A @ x + B @ np.r_[u, 0.0]
    mean = np.zeros(model.n_states)  # integral of theta~ over the rod, per coefficient
    for idx in model.coefficient_map():
        mean[idx] += rod.segment_length / (M + 1)
    area = rod.width * rod.height
    stored = rod.kappa1 * area * mean @ dx
    lost = rod.kappa2 * area * mean @ x
    assert stored == pytest.approx(u.sum() - lost, rel=1e-9)


def _rel_err(rod, M, omegas, S=4):
    model = MIDR(M).build(S)
    sys = model.state_space(rod.with_params(segments=S))["theta_mid_2", "Qdot_1"]
    r = rod.with_params(segments=S)
    g = np.asarray(sys(1j * omegas)).ravel()
    ref = exact.transfer(r, 1j * omegas, 1, r.midpoints[1])
    return np.abs(g - ref) / np.abs(ref)


def test_error_shrinks_with_order_and_is_small_at_M8(rod):
    omegas = np.linspace(0.0, 0.1, 21)
    worst = [float(np.max(_rel_err(rod, M, omegas))) for M in (1, 2, 3, 4, 6, 8)]
    assert all(b < a for a, b in zip(worst, worst[1:], strict=False)), worst
    assert worst[-1] < 1e-3


def test_static_gain_converges_to_exact_static_solution(rod):
    ref = exact.static_gain(rod, 1, 2)
    errs = []  # not monotone from M = 2 to 3 (1e-3 both), but converging: take every other
    for M in (1, 3, 5, 8, 12):
        model = MIDR(M).build(4)
        A, B, C = model.matrices(rod)
        g = float(-(C[1] @ np.linalg.solve(A, B[:, 0])))
        errs.append(abs(g - ref) / ref)
    # strictly down to the rounding floor of the solve (5e-12 from M = 8 on: there M = 12 is
    # not below M = 8 on every CPU), and there to stay
    assert all(b < a or b < 1e-10 for a, b in zip(errs, errs[1:], strict=False)), errs
    assert errs[-2] < 1e-10 and errs[-1] < 1e-10


def test_high_order_many_segments_stays_accurate(rod):
    """M = 12 on 16 segments: no global monomials, refined solve; agrees with the exact PDE."""
    err = _rel_err(rod, 12, np.array([0.0, 0.01, 0.05, 0.1, 0.3]), S=16)
    assert np.max(err) < 1e-8


def test_profile_interpolates_the_coefficients(rod):
    model = MIDR(3).build(4)
    theta = np.arange(13.0)
    # at the segment edges the profile equals the shared end coefficients (8)
    edges = rod.edges[:-1]
    vals = model.profile(theta, rod, edges)
    assert vals == pytest.approx(theta[model.coefficient_map()[:, 0]])
    mids = model.profile(theta, rod, rod.midpoints)
    assert mids == pytest.approx(np.array(model.output(theta)).ravel())


def test_bad_order_is_refused():
    with pytest.raises(OptionError, match="order must be an integer from 1 to 30, got 0"):
        MIDR(0)
    with pytest.raises(OptionError, match="order must be an integer from 1 to 30, got 31"):
        MIDR(31)
    with pytest.raises(OptionError, match="segments must be an integer from 1 to 32"):
        MIDR(3).build(0)
    with pytest.raises(OptionError, match="segments must be an integer from 1 to 32"):
        MIDR(3).build(33)


def test_rhs_is_casadi_function_of_sx():
    model = MIDR(3).build(4)
    assert isinstance(model.rhs, ca.Function)
    assert model.rhs.is_a("SXFunction")
