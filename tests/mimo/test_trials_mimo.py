"""Ten MIMO trials on the PDE converge on every channel and land in a run folder."""

import json

import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.mimo import (
    FirMatrix,
    MimoDesignProblem,
    MimoDesignSettings,
    MimoTrialSettings,
    certify_mimo,
    default_mimo_reference,
    run_mimo_trials,
)
from workbench.plants import make_plant
from workbench.report.channels import rod_profiles
from workbench.runfolder import load_run
from workbench.signals.disturbances import DisturbanceSettings


@pytest.fixture(scope="module")
def design(loop4):
    """A reduced 4x4 design (iii): 2 taps, g = 5, certified on 200 frequencies."""
    problem = MimoDesignProblem.from_loop(
        loop4, MimoDesignSettings(method="proposed", taps=2, grid=200)
    )
    cert = certify_mimo(problem, "cvxpy", frequencies=200, initial=24)
    assert cert.success and cert.hinf < 1
    return problem, FirMatrix(cert.l, tuple(problem.powers))


@pytest.fixture(scope="module")
def run(design, loop4, tmp_path_factory):
    problem, fir = design
    out = tmp_path_factory.mktemp("mimo") / "run"
    return run_mimo_trials(
        make_plant("pde"),
        loop4,
        problem.qfilter,
        fir,
        default_mimo_reference(),
        DisturbanceSettings(heat_flow=0.0),
        MimoTrialSettings(u_min=-20.0, u_max=20.0),
        out=out,
        config={"test": True},
    )


def test_ten_trials_converge_on_every_channel(run):
    rms = run.metric("rms")
    assert rms.shape == (10, 4)
    assert np.all(rms[-1] < rms[0] / 5), rms[[0, -1]]
    assert np.all(run.metric("max_abs_u") <= 20.0 + 1e-12)


def test_run_folder_holds_every_channel(run):
    stored = load_run(run.run_dir)
    assert stored.status["status"] == "complete"
    assert stored.trial_numbers == list(range(1, 11))
    for j in range(1, 5):
        assert f"y_{j}" in stored.trials[0] and f"u_{j}" in stored.trials[0]
        np.testing.assert_allclose(
            [stored.metrics[k][f"rms_{j}"] for k in range(1, 11)], run.metric("rms")[:, j - 1]
        )
    assert stored.units["y_1"] == "K" and stored.units["u_3"] == "W"
    config = json.loads((run.run_dir / "config.json").read_text())
    assert config["kind"] == "mimo" and config["channels"]["inputs"][3] == "Qdot_4"


def test_limits_hold_and_are_counted(design, loop4):
    problem, fir = design
    r = run_mimo_trials(
        make_plant("midr:3"),
        loop4,
        problem.qfilter,
        fir,
        default_mimo_reference(samples=400),
        DisturbanceSettings.none(),
        MimoTrialSettings(trials=2, u_min=-3.0, u_max=3.0),
    )
    u = np.stack([t.signals["u"] for t in r.trials])
    assert u.max() <= 3.0 + 1e-12 and u.min() >= -3.0 - 1e-12
    assert r.metric("saturated").sum() > 0


def test_profile_along_the_rod_passes_the_sensors(run, loop4):
    last = run.trials[-1]
    rod = loop4.model.rod
    z, theta = rod_profiles(
        rod, last, [300.0, 900.0], loop4.model.input_segments, 3, cells_per_segment=75
    )
    # the replay on the same finite-volume model gives the trial's sensor readings
    for row, t in zip(theta, (300, 900), strict=True):
        for j in range(4):
            centre = (j + 0.5) * rod.segment_length
            i = int(np.argmin(np.abs(z - centre)))
            assert row[i] == pytest.approx(last.signals["y"][t, j], abs=1e-9)


def test_mismatched_reference_refused(design, loop4):
    problem, fir = design
    from workbench.mimo import MimoReference

    ref = MimoReference(np.zeros((100, 3)), 1.0, "x")
    with pytest.raises(OptionError, match="reference"):
        run_mimo_trials(make_plant("pde"), loop4, problem.qfilter, fir, ref)


def _small(design, loop4, **kw):
    """Four short trials on midr:3 with noise, drift and limits: what resume is tested on."""
    problem, fir = design
    return run_mimo_trials(
        make_plant("midr:3"),
        loop4,
        problem.qfilter,
        fir,
        default_mimo_reference(samples=300),
        DisturbanceSettings(heat_flow=0.0, seed=5),
        MimoTrialSettings(trials=4, u_min=-20.0, u_max=20.0),
        **kw,
    )


def test_resume_after_ctrl_c_gives_the_uninterrupted_run(design, loop4, tmp_path):
    whole = _small(design, loop4)
    out = tmp_path / "run"

    def stop_after_two(trial, total):
        if trial.k == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _small(design, loop4, out=out, progress=stop_after_two)
    before = load_run(out)
    assert before.status["status"] == "interrupted" and before.trial_numbers == [1, 2]
    resumed = _small(design, loop4, resume=out)
    # the same run: the noise of trial k and the learning state v do not depend on the stop
    assert resumed.metric("rms").tolist() == whole.metric("rms").tolist()
    assert [t.k for t in resumed.trials] == [1, 2, 3, 4]
    after = load_run(out)
    assert after.status["status"] == "complete" and after.trial_numbers == [1, 2, 3, 4]
    for k in range(4):
        for j in range(4):
            np.testing.assert_array_equal(
                after.trials[k][f"v_{j + 1}"], whole.trials[k].signals["v"][:, j]
            )


def test_resume_and_a_second_run_are_refused_where_they_do_not_fit(design, loop4, tmp_path):
    from workbench.runfolder import run_state

    out = tmp_path / "run"
    _small(design, loop4, out=out)
    assert run_state(out) == "complete" and (out / "lock.json").is_file()
    with pytest.raises(OptionError, match="out must be a folder without an earlier run"):
        _small(design, loop4, out=out)  # a complete run is never overwritten
    with pytest.raises(OptionError, match="resume must be a run folder of a run that did not"):
        _small(design, loop4, resume=out)
    status = json.loads((out / "status.json").read_text())
    status["status"] = "interrupted"  # as if it had been
    (out / "status.json").write_text(json.dumps(status))
    problem, fir = design
    with pytest.raises(OptionError, match=r"same settings \(disturbances differs\)"):
        run_mimo_trials(
            make_plant("midr:3"), loop4, problem.qfilter, fir,
            default_mimo_reference(samples=300), DisturbanceSettings(heat_flow=0.0, seed=6),
            MimoTrialSettings(trials=4, u_min=-20.0, u_max=20.0), resume=out,
        )  # fmt: skip
    siso = tmp_path / "siso"
    siso.mkdir()
    (siso / "config.json").write_text(json.dumps({"command": "simulate", "plant": "pde"}))
    with pytest.raises(OptionError, match="resume must be a run folder of MIMO trials"):
        _small(design, loop4, resume=siso)


def test_default_profile_heats_1_and_2_then_3_and_4_at_low_frequency():
    from workbench.core import defaults

    ref = default_mimo_reference()
    r, p = ref.values, ref.samples
    half = p // 2
    assert r.shape == (defaults.TRIAL_SAMPLES, 4)
    # first half: segments 1 and 2 heated to the plateau, 3 and 4 held at ambient; then reversed
    assert np.all(r[:half, 2:] == 0) and np.all(r[half:, :2] == 0)
    assert r[:half, :2].max() == pytest.approx(4.0, abs=1e-3)
    assert r[half:, 2:].max() == pytest.approx(4.0, abs=1e-3)
    np.testing.assert_array_equal(r[:, 0], r[:, 1])
    # smooth, with its energy far below the Q-filter's cutoff (as Fig. 7's reference)
    f = np.fft.rfftfreq(p, ref.sample_time)
    energy = np.abs(np.fft.rfft(r, axis=0)) ** 2
    low = energy[f < defaults.QFILTER_CUTOFF_HZ / 4].sum(axis=0)
    assert np.all(low / energy.sum(axis=0) > 0.995)
    assert np.abs(np.diff(r, axis=0)).max() < 0.05  # K per sample: no steps


def test_a_folder_a_live_run_owns_is_refused_before_any_trial(design, loop4, tmp_path):
    from workbench.runfolder import RunStore

    out = tmp_path / "run"
    owner = RunStore(out)  # a live run of this process holds the lock and beats
    try:
        status = json.loads((out / "status.json").read_text())
        assert status["status"] == "running" and status["owner"]["pid"] > 0
        with pytest.raises(OptionError, match="a folder that no other run is writing to"):
            _small(design, loop4, out=out)
    finally:
        owner.close("interrupted", "test")
    assert load_run(out).trial_numbers == []
