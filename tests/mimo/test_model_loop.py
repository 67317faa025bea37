"""The 4x4 model and inner loop: invariants and independent checks."""

import numpy as np
import pytest

from workbench.control.learning import LearningFilter
from workbench.core.errors import OptionError
from workbench.mimo import mimo_model
from workbench.model.analysis import design_model
from workbench.signals.reference import default_mimo_reference, load_mimo_reference
from workbench.systems.lti import transmission_zeros


@pytest.mark.parametrize("order", [1, 3, 6, 12])
def test_model_states_and_zeros(order):
    m = mimo_model(order=order)
    assert m.full.nstates == 4 * order + 1
    # the three modes symmetric under the rod's mirror image that no heater excites
    assert m.continuous.nstates == m.full.nstates - len(m.minimal.cancelled)
    assert m.minimal.margin > 1e6
    # the square 4x4 system is minimum phase (collocated heaters and sensors)
    assert m.rhp_zeros.size == 0
    z = m.zeros
    assert z.size == m.continuous.nstates - 4
    # each zero makes the Rosenbrock matrix singular
    A, B, C = (np.asarray(x) for x in (m.continuous.A, m.continuous.B[:, :4], m.continuous.C))
    for s in z:
        ros = np.block([[A - s * np.eye(A.shape[0]), B], [C, np.zeros((4, 4))]])
        sv = np.linalg.svd(ros, compute_uv=False)
        assert sv[-1] < 1e-8 * sv[0]
    # static gain of the minimal model is that of the full MIDR model
    f = m.full
    full_dc = -np.asarray(f.C) @ np.linalg.solve(np.asarray(f.A), np.asarray(f.B)[:, :4])
    np.testing.assert_allclose(m.dc_gain, full_dc, rtol=1e-9)


def test_transmission_zeros_of_a_known_system():
    # (s + 2) / ((s + 1)(s + 3)) in controllable form: one zero at -2
    A = np.array([[0.0, 1.0], [-3.0, -4.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[2.0, 1.0]])
    np.testing.assert_allclose(transmission_zeros(A, B, C, np.zeros((1, 1))), [-2.0], atol=1e-12)


def test_bad_channels_refused():
    with pytest.raises(OptionError, match="outputs") as err:
        design_model(inputs=(1, 2), outputs=(1,))
    assert "square" in str(err.value)
    with pytest.raises(OptionError, match="inputs"):
        design_model(inputs=(1, 5), outputs=(1, 2))
    for bad in ("1,1", "0", "x", (1.5,), (), "2,"):
        with pytest.raises(OptionError, match="inputs"):
            design_model(inputs=bad, outputs=2)


def test_loop_unit_dc_gain_and_closed_loop(loop4):
    assert loop4.m == 4 and loop4.spectral_radius < 1
    np.testing.assert_allclose(loop4.Pwy(np.array([0.0]))[0], np.eye(4), atol=1e-12)
    # P_wy from the modes equals the 2n+m-state closed loop's w -> y response
    w = np.array([0.003, 0.05, 0.7])
    cl = loop4.closed_loop
    q = np.exp(1j * w)
    A, B, C = np.asarray(cl.A), np.asarray(cl.B)[:, :4], np.asarray(cl.C)[:4]
    ref = np.stack([C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) for z in q])
    np.testing.assert_allclose(loop4.Pwy(w), ref, atol=1e-10)
    # the mirror symmetry of the rod: channel 1 <-> 4, 2 <-> 3
    J = np.eye(4)[::-1]
    np.testing.assert_allclose(J @ loop4.N @ J, loop4.N, atol=1e-9)


def test_matrix_learning_filter_apply_matches_response():
    rng = np.random.default_rng(0)
    taps = rng.standard_normal((4, 2, 2))
    fir = LearningFilter(taps, (-1, 0, 1, 2))
    p = 256
    k = 5
    w = 2 * np.pi * k / p
    e = np.exp(1j * w * np.arange(p))[:, None] * np.array([1.0, 0.5])
    out = fir.apply(e.real) + 1j * fir.apply(e.imag)
    inner = slice(3, p - 3)  # away from the ends, where samples beyond the trial are zero
    expect = (fir.response(np.array([w]))[0] @ np.array([1.0, 0.5]))[None, :] * e[:, :1]
    np.testing.assert_allclose(out[inner], expect[inner], atol=1e-12)


def test_reference_default_and_csv(tmp_path):
    ref = default_mimo_reference(samples=400)
    half = 200
    assert ref.values.shape == (400, 4)
    assert ref.values[:half, :2].max() == pytest.approx(4.0, abs=1e-3)
    assert np.all(ref.values[:half, 2:] == 0) and np.all(ref.values[half:, :2] == 0)
    path = tmp_path / "r.csv"
    np.savetxt(
        path,
        np.column_stack([np.arange(400.0), ref.values]),
        delimiter=",",
        header="t,r1,r2,r3,r4",
        comments="",
    )
    back = load_mimo_reference(path)
    np.testing.assert_allclose(back.values, ref.values)
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2,3\n4,5,6\n")
    with pytest.raises(OptionError, match="reference"):
        load_mimo_reference(bad)
