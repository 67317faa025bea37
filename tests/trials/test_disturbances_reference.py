"""Disturbances of Section V and the reference profile."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.signals.disturbances import Disturbances, DisturbanceSettings
from workbench.signals.reference import default_reference, load_reference


def test_peltier_disturbance_switches_on_from_trial_5():
    d = Disturbances(DisturbanceSettings(heat_flow=4.0, start=100.0, ramp=20.0), 10, 600, 1.0, 4)
    for k in range(1, 5):
        assert np.all(d.trial(k).heat_flows == 0)
    h = d.trial(5).heat_flows
    assert np.all(h[:, [0, 1, 3]] == 0)
    assert np.all(h[:100, 2] == 0) and np.all(h[120:, 2] == 4.0)
    assert np.all(np.diff(h[:, 2]) >= 0)
    assert np.array_equal(d.trial(9).heat_flows, h)  # repeats from trial to trial


def test_disturbance_can_stop_within_a_trial():
    s = DisturbanceSettings(heat_flow=-2.0, start=10.0, stop=50.0, ramp=0.0)
    h = Disturbances(s, 10, 100, 1.0, 4).heat_flow_profile()
    assert np.all(h[10:50] == -2.0) and np.all(h[:10] == 0) and np.all(h[50:] == 0)


def test_ambient_rises_by_the_given_amount_over_the_run():
    d = Disturbances(DisturbanceSettings(ambient_rise=3.0), 10, 1200, 1.0, 4)
    first, last = d.trial(1).theta_a, d.trial(10).theta_a
    assert first[0] == 0.0
    assert last[-1] == pytest.approx(3.0 * (1 - 1 / 12000))
    steps = np.diff(np.concatenate([d.trial(k).theta_a for k in range(1, 11)]))
    assert np.allclose(steps, 3.0 / 12000)


def test_noise_is_seeded_per_trial():
    s = DisturbanceSettings(noise_std=0.1, seed=11)
    a = Disturbances(s, 10, 5000, 1.0, 4)
    b = Disturbances(s, 3, 5000, 1.0, 4)  # another run length: the same noise
    assert np.array_equal(a.trial(2).noise, b.trial(2).noise)
    assert not np.array_equal(a.trial(2).noise, a.trial(3).noise)
    assert np.std(a.trial(2).noise) == pytest.approx(0.1, rel=0.05)
    quiet = Disturbances(DisturbanceSettings.none(), 10, 50, 1.0, 4).trial(7)
    assert not quiet.noise.any() and not quiet.theta_a.any() and not quiet.heat_flows.any()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"noise_std": -0.1}, "noise must be a number in \\[0, 10\\] K"),
        ({"from_trial": 0}, "disturbance_from_trial must be an integer >= 1"),
        ({"start": 100.0, "stop": 50.0}, "disturbance_stop must be a number in \\(100"),
        ({"seed": -1}, "seed must be an integer >= 0"),
    ],
)
def test_disturbance_settings_are_validated(changes, match):
    with pytest.raises(OptionError, match=match):
        DisturbanceSettings(**changes)


def test_disturbing_element_must_exist_and_differ_from_the_controlled_one():
    with pytest.raises(OptionError, match="disturbance_segment must be a segment from 1 to 4"):
        Disturbances(DisturbanceSettings(segment=1), 10, 100, 1.0, 4)
    with pytest.raises(OptionError, match="disturbance_segment"):
        Disturbances(DisturbanceSettings(segment=5), 10, 100, 1.0, 4)


def test_default_reference_is_smooth_low_frequency_and_starts_and_ends_at_zero():
    r = default_reference()
    assert r.samples == 1200 and r.sample_time == 1.0
    assert r.values[0] == 0.0 and r.values[-1] == 0.0
    assert r.values.max() == pytest.approx(4.0)
    f, amp = r.spectrum()
    energy = amp**2
    assert energy[f <= 0.005].sum() > 0.99 * energy.sum()  # far below the 0.02 Hz cutoff
    assert np.max(np.abs(np.diff(r.values))) < 0.05  # K per sample: no jumps


def test_reference_from_csv(tmp_path):
    one = tmp_path / "one.csv"
    one.write_text("temperature_K\n0\n1.5\n2\n# comment\n1\n")
    assert load_reference(one).values.tolist() == [0.0, 1.5, 2.0, 1.0]
    two = tmp_path / "two.csv"
    two.write_text("time_s,temperature_K\n0,0\n2,1\n4,3\n")
    r = load_reference(two, sample_time=2.0)
    assert r.values.tolist() == [0.0, 1.0, 3.0] and r.sample_time == 2.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("0\n1\nabc\n", "reference must be 1 numeric column\\(s\\) on every line"),
        ("0,1,2\n1,2,3\n", "reference must be a CSV file of 1 column \\(K\\) or 2 columns"),
        ("0,0\n1,1\n3,2\n", "reference must be a time column 0, 1, 2, ... s"),
        ("5\n", "reference must be a CSV file with at least 2 samples"),
        ("0\nnan\n", "reference must be finite numbers only"),
    ],
)
def test_malformed_csv_is_refused_with_one_clear_line(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(OptionError, match=match):
        load_reference(path)
    with pytest.raises(OptionError, match="reference must be an existing CSV file"):
        load_reference(tmp_path / "missing.csv")


def test_a_csv_that_is_not_utf8_is_refused_with_one_clear_line(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes("# temp\u00e9rature\n0\n1\n".encode("latin-1"))
    with pytest.raises(OptionError, match="reference must be a UTF-8 text CSV file, got 'latin1"):
        load_reference(path)
