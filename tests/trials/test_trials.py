"""The trial runner: both simulation paths, the ILC law, saturation, reproducibility."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.plants import LinearPlant, make_plant
from workbench.runner.trials import SIGNALS, TrialSettings, markov, run_trials, simulate_trial
from workbench.signals.disturbances import Disturbances, DisturbanceSettings


class ProtocolOnly:
    """A plant seen through the Plant protocol only (no linear-model shortcut)."""

    def __init__(self, plant):
        self._plant = plant

    def describe(self):
        return self._plant.describe()

    def reset(self):
        return self._plant.reset()

    def step(self, inputs):
        return self._plant.step(inputs)

    def stop(self, success=True):
        self._plant.stop(success)


def trial_disturbance(samples, k=5, **changes):
    settings = DisturbanceSettings(**changes)
    return Disturbances(settings, 10, samples, 1.0, 4).trial(k)


@pytest.mark.parametrize("spec", ["design", "midr:3", "pde"])
@pytest.mark.parametrize("limits", [(None, None), (-2.0, 12.0)])
def test_fast_path_equals_the_per_sample_loop(loop, reference, spec, limits):
    plant = make_plant(spec)
    assert isinstance(plant, LinearPlant)
    settings = TrialSettings(u_min=limits[0], u_max=limits[1])
    d = trial_disturbance(reference.samples)
    w = reference.values * 1.3
    fast = simulate_trial(plant, loop, w, d, settings)
    slow = simulate_trial(ProtocolOnly(plant), loop, w, d, settings)
    for name in ("y", "u", "u_demand"):
        assert np.allclose(fast[name], slow[name], rtol=0, atol=1e-9), name
    if limits[0] is not None:
        hit = (slow["u_demand"] < limits[0]) | (slow["u_demand"] > limits[1])
        assert hit.sum() > 10  # the limits are really active in this test
        assert np.all(slow["u"] <= limits[1]) and np.all(slow["u"] >= limits[0])


@pytest.mark.parametrize("fast", [True, False])
def test_design_plant_equals_the_closed_loop_prediction(loop, reference, fast):
    # No modelling error, no noise, no heat-flow disturbance: the trial is the
    # closed loop (21)-(22) driven by w and the ambient temperature.
    d = trial_disturbance(reference.samples, heat_flow=0.0, noise_std=0.0, ambient_rise=3.0)
    w = reference.values
    plant = make_plant("design")
    if not fast:
        plant = ProtocolOnly(plant)
    got = simulate_trial(plant, loop, w, d, TrialSettings(fast=fast))
    resp = ct.forced_response(loop.closed_loop, U=np.vstack([w, d.theta_a]))
    assert np.allclose(got["y"], resp.outputs[0], rtol=0, atol=1e-10)
    assert np.allclose(got["u"], resp.outputs[1], rtol=0, atol=1e-9)


def test_ilc_law_and_recorded_signals(loop, qfilter, learning, reference):
    run = run_trials(
        make_plant("midr:3"), loop, qfilter, learning, reference, settings=TrialSettings(trials=3)
    )
    assert [t.k for t in run.trials] == [1, 2, 3]
    assert np.all(run.trials[0].v == 0)
    for prev, nxt in zip(run.trials[:-1], run.trials[1:], strict=True):
        expected = qfilter.apply(prev.v + learning.apply(prev.e_measured))
        assert np.allclose(nxt.v, expected, rtol=0, atol=1e-12)
    for t in run.trials:
        assert set(t.signals) == set(SIGNALS)
        assert np.allclose(t.w, reference.values + t.v)
        assert np.allclose(t.e, reference.values - t.y)
        assert np.allclose(t.y_measured - t.y, t.noise)
        assert t.rms == pytest.approx(np.sqrt(np.mean(t.e**2)))
        assert t.rms_measured == pytest.approx(np.sqrt(np.mean(t.e_measured**2)))
        assert t.max_abs_u == pytest.approx(np.max(np.abs(t.u)))
        assert t.saturated == 0
    # the ILC reduces the error of trial 1
    assert run.trials[2].rms < 0.7 * run.trials[0].rms


def test_saturation_is_applied_and_counted(loop, qfilter, learning, reference):
    settings = TrialSettings(trials=2, u_min=-1.0, u_max=10.0)
    run = run_trials(make_plant("midr:3"), loop, qfilter, learning, reference, settings=settings)
    for t in run.trials:
        assert np.all(t.u <= 10.0) and np.all(t.u >= -1.0)
        outside = (t.u_demand > 10.0) | (t.u_demand < -1.0)
        assert t.saturated == int(outside.sum()) > 0
        assert np.array_equal(t.u[outside], np.clip(t.u_demand[outside], -1.0, 10.0))


def test_same_seed_gives_identical_runs(loop, qfilter, learning, reference):
    def go(seed):
        dist = DisturbanceSettings(seed=seed)
        settings = TrialSettings(trials=3)
        return run_trials(
            make_plant("pde"), loop, qfilter, learning, reference, dist, settings
        ).trials

    a, b, c = go(7), go(7), go(8)
    for ta, tb in zip(a, b, strict=True):
        for name in SIGNALS:
            assert np.array_equal(ta.signals[name], tb.signals[name]), name
        assert ta.metrics == tb.metrics
    assert not np.array_equal(a[0].noise, c[0].noise)


def test_trials_to_threshold(loop, qfilter, learning, reference):
    run = run_trials(
        make_plant("design"),
        loop,
        qfilter,
        learning,
        reference,
        DisturbanceSettings.none(),
        TrialSettings(trials=4, threshold=1e-6),
    )
    assert run.trials_to_threshold is None
    rms = [t.rms for t in run.trials]
    # on the design model without disturbances the convergent design lowers the RMS every trial
    assert all(b < a for a, b in zip(rms, rms[1:], strict=False))
    expected = {  # threshold -> the first trial strictly below it, known from the ordering
        rms[0] * 1.0001: 1,
        rms[0]: 2,  # strictly below: trial 1 itself does not count
        (rms[1] + rms[2]) / 2: 3,
        rms[3] * 1.0001: 4,
        rms[3]: None,
    }
    for threshold, trial in expected.items():
        run.settings = TrialSettings(trials=4, threshold=threshold)
        assert run.trials_to_threshold == trial, threshold


def test_plant_without_the_needed_channels_is_refused(loop, qfilter, learning, reference):
    plant = make_plant("midr:3")
    info = plant.describe()
    bad = LinearPlant(
        plant.a, plant.b, plant.c[[0]], 1.0, "one-sensor", info.inputs, info.outputs[:1]
    )
    with pytest.raises(OptionError, match="plant must be a plant with an output theta_mid_2"):
        run_trials(bad, loop, qfilter, learning, reference)
    slow = make_plant("midr:3", sample_time=2.0)
    with pytest.raises(OptionError, match="sample time 1 s"):
        run_trials(slow, loop, qfilter, learning, reference)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"trials": 0}, "trials must be an integer from 1 to 1000"),
        ({"threshold": 0.0}, "threshold must be a number in \\(0, inf\\)"),
        ({"u_min": 5.0, "u_max": 1.0}, "u_max must be greater than u_min = 5 W"),
        ({"u_max": float("nan")}, "u_max must be a number in"),
    ],
)
def test_trial_settings_are_validated(changes, match):
    with pytest.raises(OptionError, match=match):
        TrialSettings(**changes)


@pytest.mark.parametrize("diagonal", [True, False])
def test_markov_parameters_equal_the_state_recursion(diagonal):
    rng = np.random.default_rng(5)
    diag = np.r_[0.999, 0.9, -0.5, 1e-30, 0.0, rng.uniform(0, 0.2, 20)]
    a = diag if diagonal else np.diag(diag) + 1e-3 * rng.normal(size=(25, 25))
    b = rng.normal(size=(25, 3))
    c = rng.normal(size=(2, 25))
    p = 300
    h = markov(a, b, c, p)
    dense = np.diag(a) if diagonal else a
    x = b.copy()
    expected = np.zeros((p, 2, 3))
    for k in range(1, p):
        expected[k] = c @ x
        x = dense @ x
    assert np.allclose(h, expected, rtol=0, atol=1e-13 * np.abs(expected).max())


class CountsStops(ProtocolOnly):
    """A plant that counts the calls of its ``stop``."""

    def __init__(self, plant):
        super().__init__(plant)
        self.stops = 0

    def stop(self, success=True):
        self.stops += 1
        super().stop(success)


def test_a_bad_reference_sample_time_stops_the_plant(loop, qfilter, learning, reference):
    from workbench.signals.reference import Reference

    plant = CountsStops(make_plant("midr:3"))
    coarse = Reference(reference.values, 2.0, "coarse")
    with pytest.raises(OptionError, match="reference must be a reference sampled at 1 s"):
        run_trials(plant, loop, qfilter, learning, coarse)
    assert plant.stops == 1


@pytest.mark.parametrize("segment", [5, 1])
def test_a_bad_disturbance_segment_is_named_and_stops_the_plant(
    loop, qfilter, learning, reference, segment
):
    plant = CountsStops(make_plant("midr:3"))
    with pytest.raises(
        OptionError,
        match="disturbance_segment must be a segment from 1 to 4 other than the controlled 1",
    ):
        run_trials(plant, loop, qfilter, learning, reference, DisturbanceSettings(segment=segment))
    assert plant.stops == 1


def test_a_run_folder_that_cannot_be_made_stops_the_plant(
    loop, qfilter, learning, reference, tmp_path
):
    from workbench.runner.trials import run_to_folder

    (tmp_path / "file").write_text("")
    plant = CountsStops(make_plant("midr:3"))
    with pytest.raises(OptionError, match="out must be a folder"):
        run_to_folder(tmp_path / "file", plant, loop, qfilter, learning, reference)
    assert plant.stops == 1
