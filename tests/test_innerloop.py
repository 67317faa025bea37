"""The inner loop of Fig. 2 (Sections III-V)."""

import control as ct
import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop, InnerLoopSettings
from workbench.core.errors import OptionError


@pytest.fixture(scope="module")
def loop():
    return InnerLoop.paper()


def test_paper_feedforward_and_pwy(loop):
    assert loop.N.shape == (1, 1) and loop.siso and loop.m == loop.p == 1
    assert loop.N[0, 0] == pytest.approx(4.8575, abs=5e-5)
    assert loop.inputs == ("Qdot_1",) and loop.outputs == ("theta_mid_2",)
    mag = abs(loop.Pwy(2 * np.pi * 0.02)[0])
    assert 0.02 < mag < 0.03
    assert loop.closed_loop.nstates == 21


def test_closed_loop_poles_are_the_regulator_and_observer_poles(loop):
    """Separation principle: the 21 poles of (21) are those of A - B K_s and Aa - K_L Ca, so
    rho(A_cl) (28) follows from the two gains alone (the constructor only checks it is < 1)."""
    regulator = np.linalg.eigvals(loop.A - loop.B @ loop.Ks)
    observer = np.linalg.eigvals(loop.Aa - loop.KL @ loop.Ca)
    expected = np.sort_complex(np.concatenate([regulator, observer]))
    poles = np.sort_complex(np.linalg.eigvals(loop.closed_loop.A))
    assert np.allclose(poles, expected, atol=1e-9)
    assert loop.spectral_radius == pytest.approx(np.abs(expected).max(), rel=1e-12)
    assert loop.spectral_radius < 1


def test_unit_dc_gain_from_w_to_y(loop):
    assert abs(loop.Pwy(0.0)[0]) == pytest.approx(1.0, rel=1e-10)


def test_pwy_equals_the_full_closed_loop_and_not_the_observer(loop):
    """Pwy (10 plant modes) equals the 21-state loop (21)-(22); the observer does not enter."""
    omegas = np.linspace(0, np.pi, 50)
    full = np.asarray(loop.Pwy_system(np.exp(1j * omegas))).ravel()  # all 21 states
    assert loop.Pwy(omegas) == pytest.approx(full, rel=1e-8, abs=1e-12)
    other = InnerLoop.design(loop.model, InnerLoopSettings(qo_disturbance=20.0, ro=0.1))
    full_other = np.asarray(other.Pwy_system(np.exp(1j * omegas))).ravel()
    assert full_other == pytest.approx(full, rel=1e-8, abs=1e-12)


def test_gains_satisfy_their_riccati_equations(loop):
    s = loop.settings
    A, B, C = loop.A, loop.B, loop.C
    P = ct.dare(A, B, s.qs_output * C.T @ C, s.rs)[0]
    Ks = np.linalg.solve(B.T @ P @ B + s.rs, B.T @ P @ A)  # (34)
    assert loop.Ks == pytest.approx(Ks, rel=1e-8)
    Aa, Ca = loop.Aa, loop.Ca
    Qo = np.diag(np.r_[np.ones(loop.n), 2.0])
    Po = ct.dare(Aa.T, Ca.T, Qo, s.ro)[0]
    KL = (np.linalg.solve(Ca @ Po @ Ca.T + s.ro, Ca @ Po @ Aa.T)).T  # (37)
    assert loop.KL == pytest.approx(KL, rel=1e-8)


def test_observer_removes_a_constant_input_disturbance(loop):
    """A constant heat-flow disturbance on the plant input is estimated and cancelled."""
    n = loop.n
    x, zhat = np.zeros(n), np.zeros(n + 1)
    for _ in range(3000):
        y = float(loop.C[0] @ x)
        u = loop.control(zhat, 1.0)
        zhat = loop.observe(zhat, u, y)
        x = loop.A @ x + loop.B[:, 0] * (u + 0.3)
    assert float(loop.C[0] @ x) == pytest.approx(1.0, abs=1e-6)
    assert zhat[n] == pytest.approx(0.3, abs=1e-6)


def test_bad_weights_are_refused():
    with pytest.raises(OptionError, match="rs must be a finite number > 0"):
        InnerLoopSettings(rs=0.0)


@pytest.fixture(scope="module")
def loop4():
    return InnerLoop.paper_mimo()


def test_one_class_for_m_channels_shapes(loop4):
    n, m = loop4.n, loop4.m
    assert (m, loop4.p) == (4, 4) and not loop4.siso
    assert loop4.B.shape == (n, m) and loop4.C.shape == (m, n) and loop4.E.shape == (n, 1)
    assert loop4.Ks.shape == (m, n) and loop4.KL.shape == (n + m, m) and loop4.N.shape == (m, m)
    assert loop4.inputs == tuple(f"Qdot_{j}" for j in range(1, 5))
    assert loop4.Pwy(np.array([0.0, 0.1])).shape == (2, 4, 4)
    assert loop4.closed_loop.nstates == 2 * n + m


def test_the_4x4_loop_has_unit_dc_gain_on_every_channel(loop4):
    np.testing.assert_allclose(loop4.Pwy(0.0)[0], np.eye(4), atol=1e-12)


def test_4x4_pwy_is_the_closed_loop_w_to_y(loop4):
    w = np.array([0.003, 0.05, 0.7])
    direct = np.asarray(loop4.Pwy_system(np.exp(1j * w)))  # (p, m, K): all 2n + m states
    np.testing.assert_allclose(loop4.Pwy(w), np.moveaxis(direct, -1, 0), atol=1e-10)


def test_the_4x4_observer_removes_constant_disturbances_on_every_input(loop4):
    n, m = loop4.n, loop4.m
    x, zhat = np.zeros(n), np.zeros(n + m)
    w, delta = np.array([1.0, -0.5, 0.25, 2.0]), np.array([0.3, -0.2, 0.1, 0.05])
    for _ in range(3000):
        y = loop4.C @ x
        u = loop4.control(zhat, w)
        zhat = loop4.observe(zhat, u, y)
        x = loop4.A @ x + loop4.B @ (u + delta)
    np.testing.assert_allclose(loop4.C @ x, w, atol=1e-6)
    np.testing.assert_allclose(zhat[n:], delta, atol=1e-6)


def test_one_channel_vectors_give_the_scalar_law_bit_for_bit(loop):
    rng = np.random.default_rng(0)
    zhat = rng.standard_normal(loop.n + 1)
    u = loop.control(zhat, 0.7)
    assert isinstance(u, float) and loop.control(zhat, np.array([0.7])).tolist() == [u]
    assert np.array_equal(
        loop.observe(zhat, np.array([u]), np.array([0.2])), loop.observe(zhat, u, 0.2)
    )
    assert np.array_equal(loop.Pwy(0.3, squeeze=False).ravel(), loop.Pwy(0.3))


def test_a_non_square_channel_set_is_refused_in_one_line():
    with pytest.raises(OptionError) as err:
        InnerLoop.paper(inputs=(1, 2), outputs=(3,))
    assert err.value.option == "outputs" and "square" in str(err.value)
