"""The non-causal FIR learning filter L (27)."""

import numpy as np
import pytest

from workbench.control.learning import LearningFilter
from workbench.core.errors import OptionError


def test_apply_matches_response_on_a_complex_exponential():
    rng = np.random.default_rng(1)
    L = LearningFilter(rng.standard_normal(10))
    p = np.arange(200)
    for w in (0.0, 0.3, 1.7, np.pi):
        e = np.exp(1j * w * p)
        out = L.apply(e)
        # (L e)(p) = L(e^{jw}) e^{jwp} wherever p + s is still inside the trial
        assert np.allclose(out[: 200 - 10], L.response(w) * e[: 200 - 10])


def test_apply_is_a_forward_shift_with_zero_beyond_the_end():
    L = LearningFilter([0.0, 0.0, 1.0])  # q^3
    e = np.arange(1.0, 8.0)
    assert L.apply(e).tolist() == [4.0, 5.0, 6.0, 7.0, 0.0, 0.0, 0.0]
    assert LearningFilter([1.0, 2.0]).apply(np.array([1.0, 1.0, 1.0])).tolist() == [3.0, 1.0, 0.0]


def test_apply_on_columns_and_trial_shorter_than_filter():
    L = LearningFilter(np.arange(1.0, 11.0))
    e = np.ones((4, 2))
    # only l_1..l_3 see samples inside a 4-sample trial
    assert np.allclose(L.apply(e)[:, 0], [6.0, 3.0, 1.0, 0.0])
    assert np.allclose(L.apply(e)[:, 1], L.apply(e[:, 0]))


def test_response_at_zero_is_the_sum_and_symmetry():
    L = LearningFilter([1.0, -2.0, 4.0])
    assert L.response(0.0) == pytest.approx(3.0)
    w = np.linspace(0.1, 3.0, 7)
    assert np.allclose(L.response(-w), np.conj(L.response(w)))
    assert L.response(w).shape == w.shape


def test_frozen_and_read_only():
    L = LearningFilter([1.0, 2.0])
    with pytest.raises(AttributeError):
        L.coefficients = np.zeros(2)  # type: ignore[misc]
    with pytest.raises(ValueError):
        L.coefficients[0] = 5.0
    assert L == LearningFilter((1.0, 2.0)) and hash(L) == hash(LearningFilter([1, 2]))


@pytest.mark.parametrize("bad", [[], [1.0, np.nan], ["a"], [np.inf]])
def test_bad_coefficients_refused(bad):
    with pytest.raises(OptionError) as err:
        LearningFilter(bad)
    assert err.value.option == "coefficients"


def test_matrix_filter_with_lag_taps_acts_channel_by_channel():
    """An m x m filter: (L e)(p) = sum_k L_k e(p + k), zero outside the trial."""
    taps = np.zeros((3, 2, 2))
    taps[0] = [[1.0, 0.0], [0.0, 2.0]]  # q^-1: delays
    taps[2] = [[0.0, 1.0], [0.0, 0.0]]  # q^1 from channel 2 into channel 1
    L = LearningFilter(taps, (-1, 0, 1))
    assert (L.m, L.taps, L.siso) == (2, 3, False) and L.matrices.shape == (3, 2, 2)
    e = np.column_stack([np.arange(1.0, 6.0), 10 * np.arange(1.0, 6.0)])
    out = L.apply(e)
    assert out[:, 0].tolist() == [20.0, 31.0, 42.0, 53.0, 4.0]
    assert out[:, 1].tolist() == [0.0, 20.0, 40.0, 60.0, 80.0]
    w = np.array([0.0, 0.4])
    expect = np.einsum("k,kab->ab", np.exp(1j * 0.4 * np.array([-1, 0, 1])), taps)
    np.testing.assert_allclose(L.response(w)[1], expect, atol=1e-15)
    assert L.response(w).shape == (2, 2, 2)


def test_scalar_filter_is_the_one_channel_case():
    L = LearningFilter([0.5, 0.25])
    assert (L.m, L.siso, L.powers) == (1, True, (1, 2)) and L.matrices.shape == (2, 1, 1)
    M = LearningFilter(L.matrices, L.powers)
    e = np.random.default_rng(2).standard_normal(50)
    np.testing.assert_allclose(M.apply(e[:, None])[:, 0], L.apply(e), atol=1e-15)
    assert L != M and L == LearningFilter([0.5, 0.25], (1, 2))


@pytest.mark.parametrize(
    ("taps", "powers", "option"),
    [
        (np.ones((2, 2, 3)), (), "coefficients"),
        ([1.0, 2.0], (1,), "powers"),
        ([1.0, 2.0], (1, 1), "powers"),
    ],
)
def test_bad_matrix_filters_refused(taps, powers, option):
    with pytest.raises(OptionError) as err:
        LearningFilter(taps, powers)
    assert err.value.option == option
