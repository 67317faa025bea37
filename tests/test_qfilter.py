"""The zero-phase Butterworth Q-filter (26): its response and its filtering of a trial."""

import numpy as np
import pytest
import scipy.signal as sig

from workbench.control.qfilter import PADDINGS, QFilter
from workbench.core.errors import OptionError


def test_paper_filter_unit_dc_gain_and_half_power_at_cutoff():
    q = QFilter()
    wc = 2 * np.pi * 0.02 * 1.0
    assert q.response(0.0) == pytest.approx(1.0, abs=1e-12)
    # one-way Butterworth is -3 dB at the cutoff, so the forward-backward gain is 1/2 (-6 dB)
    assert q.response(wc) == pytest.approx(0.5, abs=1e-9)
    assert q.cutoff_rad_per_sample == pytest.approx(wc)


def test_response_is_monotone_low_pass_of_order_2n():
    q = QFilter(order=2)
    w = np.linspace(0.0, np.pi, 400)
    r = q.response(w)
    assert np.all(np.isreal(r)) and np.all(r >= 0)
    assert np.all(np.diff(r) <= 1e-15)
    # order 2n = 4 -> about -24 dB per octave well above the cutoff (0.126 rad/sample)
    wc = q.cutoff_rad_per_sample
    slope = 20 * np.log10(q.response(0.8) / q.response(0.4))
    assert slope == pytest.approx(-24, abs=3)
    # |H|^2 = 1 / (1 + (w / wc)^(2n)) for the analogue prototype: 1e-4 a decade above
    assert q.response(10 * wc) < 1e-4


def test_response_matches_double_pass_of_the_one_way_filter():
    q = QFilter(order=3, cutoff_hz=0.1)
    w = np.linspace(0.01, 3.0, 50)
    _, h = sig.freqz(q.b, q.a, worN=w)
    assert np.allclose(q.response(w), (h * np.conj(h)).real)


@pytest.mark.parametrize("padding", PADDINGS)
def test_apply_is_zero_phase_in_the_trial_interior(padding):
    q = QFilter(padding=padding)
    p = np.arange(2000)
    w0 = 0.1  # rad/sample, near the cutoff 0.1257 where Q is about 0.7
    x = np.cos(w0 * p)
    y = q.apply(x)
    inner = slice(400, 1600)
    # a zero-phase filter scales a sinusoid by Q(e^{jw}) without shifting it
    assert np.allclose(y[inner], q.response(w0) * x[inner], atol=1e-3)


def test_apply_passes_a_constant_and_is_time_reversal_symmetric():
    q = QFilter()
    assert np.allclose(q.apply(np.full(300, 2.5)), 2.5, atol=1e-12)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(500)
    # forward-backward equals backward-forward away from the ends ...
    assert np.allclose(q.apply(x[::-1])[::-1][100:400], q.apply(x)[100:400], atol=1e-9)
    # ... and everywhere with Gustafsson's initial conditions
    g = QFilter(padding="gust")
    assert np.allclose(g.apply(x[::-1])[::-1], g.apply(x), atol=1e-9)


def test_apply_filters_columns_and_short_trials():
    q = QFilter()
    x = np.column_stack([np.ones(50), np.arange(50.0)])
    y = q.apply(x)
    assert y.shape == x.shape
    assert np.allclose(y[:, 0], q.apply(x[:, 0]))
    assert q.apply(np.array([1.0, 1.0])).shape == (2,)


def test_pad_length_of_paper_filter():
    # impulse response decays like r^k, r = |pole|: 1e-3 after about 78 samples
    assert 60 <= QFilter().pad_length <= 100


@pytest.mark.parametrize(
    ("kwargs", "option"),
    [
        ({"cutoff_hz": 0.5}, "cutoff_hz"),
        ({"cutoff_hz": 0.7}, "cutoff_hz"),
        ({"cutoff_hz": 0.0}, "cutoff_hz"),
        ({"cutoff_hz": 0.3, "sample_time": 2.0}, "cutoff_hz"),
        ({"order": 0}, "order"),
        ({"order": 1.5}, "order"),
        ({"sample_time": -1.0}, "sample_time"),
        ({"padding": "zeros"}, "padding"),
    ],
)
def test_bad_settings_refused_naming_the_option(kwargs, option):
    with pytest.raises(OptionError) as err:
        QFilter(**kwargs)
    assert err.value.option == option
    assert "\n" not in str(err.value)


def test_nyquist_named_in_the_cutoff_range():
    with pytest.raises(OptionError, match=r"\[5e-06, 0\.5\) Hz"):  # 1e-5 Nyquist to Nyquist
        QFilter(cutoff_hz=0.5)


def test_too_short_trial_refused():
    with pytest.raises(OptionError):
        QFilter().apply(np.array([1.0]))


@pytest.mark.parametrize("order", [10, 16, 20])
def test_high_orders_stay_exact(order):
    """Second-order sections: unit DC gain, 0.5 at the cutoff, a stable trial filter."""
    q = QFilter(order=order, cutoff_hz=0.02)
    wc = 2 * np.pi * 0.02
    assert q.response([0.0, wc]) == pytest.approx([1.0, 0.5], abs=1e-10)
    x = np.ones(1200)
    assert q.apply(x) == pytest.approx(x, abs=1e-9)
    assert np.max(q.response(np.linspace(0, np.pi, 2000))) <= 1 + 1e-10
