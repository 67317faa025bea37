"""The learning laws behind one interface (issue 13), each against something independent."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.analysis import design_model
from workbench.disturbances import Disturbances, DisturbanceSettings
from workbench.errors import OptionError
from workbench.innerloop import InnerLoop
from workbench.laws import (
    LAWS,
    ConvergenceWarning,
    LawContext,
    PaperLaw,
    make_law,
    parse_law_params,
)
from workbench.laws._model import TrialModel
from workbench.learning import LearningFilter
from workbench.lifted import markov
from workbench.persample import Channels
from workbench.plants import make_plant
from workbench.qfilter import QFilter
from workbench.reference import default_reference
from workbench.trials import TrialSettings, run_to_folder, run_trials, simulate_trial

P = 400  # samples of a trial in these tests (the laws are built for any P)

#: No noise, no disturbance, no drift: the design plant is then exactly the law's model.
QUIET = DisturbanceSettings(heat_flow=0.0, ambient_rise=0.0, noise_std=0.0)


@pytest.fixture(scope="module")
def dloop() -> InnerLoop:
    return InnerLoop.design(design_model())


@pytest.fixture(scope="module")
def ref():
    return default_reference(P)


def _run(loop, ref, law, settings=None, dist=QUIET, plant="design"):
    return run_trials(
        make_plant(plant),
        loop,
        QFilter(),
        LearningFilter([1.0]),
        ref,
        dist,
        settings or TrialSettings(trials=6),
        law=law,
    )


def test_paper_law_through_the_interface_is_the_runners_law_bit_for_bit(loop, qfilter, learning):
    """The paper's law (25) by hand, trial by trial with the public one-trial API,
    against run_trials through the law interface: every RMS equal to the last bit."""
    reference = default_reference(P)
    dist = DisturbanceSettings(seed=3, from_trial=3)  # noise, Peltier disturbance, drift
    settings = TrialSettings(trials=5)
    plant = make_plant("midr:6")
    law = PaperLaw(LawContext(loop, P, settings.limits, qfilter, learning))
    run = run_trials(plant, loop, qfilter, learning, reference, dist, settings, law=law)
    # by hand: v_1 = 0, w = r + v, v_{k+1} = Q(v_k + L e_meas,k)
    ch = Channels(make_plant("midr:6"), loop, dist.segment)
    d_all = Disturbances(dist, settings.trials, P, loop.model.sample_time, len(ch.heat), 1)
    r = np.asarray(reference.values, float)
    v = np.zeros(P)
    expected = []
    for k in range(1, settings.trials + 1):
        d = d_all.trial(k)
        res = simulate_trial(make_plant("midr:6"), loop, r + v, d, settings)
        expected.append(float(np.sqrt(np.mean((r - res["y"]) ** 2))))
        v = qfilter.apply(v + learning.apply(r - (res["y"] + d.noise)))
    assert run.metric("rms").tolist() == expected
    assert run.metric("rms")[-1] < run.metric("rms")[0] / 3  # and it does learn


def test_the_trial_model_is_the_closed_loops_toeplitz_matrix(dloop):
    """The n-state w-channel against the full 2n+1-state closed loop (21), and the
    matrix-free adjoint (time-reversed simulation) against the dense transpose."""
    m = TrialModel(dloop, P)
    cl = dloop.closed_loop
    h = markov(np.asarray(cl.A), np.asarray(cl.B)[:, :1], np.asarray(cl.C), P)[:, :, 0]
    scale = np.max(np.abs(m.g_y))
    np.testing.assert_allclose(m.g_y, h[:, 0], rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(m.g_u[1:], h[1:, 1], rtol=0, atol=1e-10 * np.max(np.abs(m.g_u)))
    assert m.g_u[0] == dloop.N
    x = np.random.default_rng(0).normal(size=P)
    g = m.matrix("y")
    np.testing.assert_allclose(m.simulate(x), g @ x, atol=1e-12)
    np.testing.assert_allclose(m.simulate_adjoint(x), g.T @ x, atol=1e-12)
    np.testing.assert_allclose(m.adjoint(x), g.T @ x, atol=1e-12)
    # the gain bound bounds the finite-horizon operator norm
    assert np.linalg.norm(g, 2) <= m.gain_bound()


@pytest.mark.parametrize(
    "params",
    [{}, {"weight_error": 5.0, "weight_change": 1.0}, {"weight_change": 0.01}],
)
def test_norm_optimal_converges_monotonically_on_the_design_model(dloop, ref, params):
    law = make_law("norm-optimal", LawContext(dloop, P), params)
    run = _run(dloop, ref, law)
    rms = run.metric("rms")
    assert np.all(np.diff(rms) < 0), rms  # theory: ||e_{k+1}|| <= ||e_k|| on every trial
    assert rms[-1] < rms[0] / 10


def test_norm_optimal_solves_its_quadratic_problem(dloop):
    """One update against the normal equations solved densely (numpy lstsq)."""
    law = make_law("norm-optimal", LawContext(dloop, P), {"weight_input": 0.3})
    rng = np.random.default_rng(1)
    v, e = rng.normal(size=P), rng.normal(size=P)
    g = TrialModel(dloop, P).matrix("y")
    we, wd, wv = 1.0, 0.1, 0.3
    a = np.vstack([np.sqrt(we) * g, np.sqrt(wd) * np.eye(P), np.sqrt(wv) * np.eye(P)])
    b = np.r_[np.sqrt(we) * (e + g @ v), np.sqrt(wd) * v, np.zeros(P)]
    expected = np.linalg.lstsq(a, b, rcond=None)[0]
    got = law.next_input({"v": v, "e_measured": e})
    np.testing.assert_allclose(got, expected, atol=1e-8 * np.max(np.abs(expected)))


def test_gradient_law_converges_monotonically_on_the_design_model(dloop, ref):
    run = _run(dloop, ref, make_law("gradient", LawContext(dloop, P), {"step": 1.5}))
    rms = run.metric("rms")
    assert np.all(np.diff(rms) < 0), rms
    assert rms[-1] < rms[0] / 2


def test_p_type_is_arimotos_update():
    loop = InnerLoop.paper()
    params = {"gain": 0.5, "shift": 2, "qfilter": 0, "force": 1}  # not convergent: forced
    with pytest.warns(ConvergenceWarning, match="running anyway"):
        law = make_law("p-type", LawContext(loop, 5), params)
    v = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    e = np.array([1.0, 0.0, 2.0, 4.0, 6.0])
    assert law.next_input({"v": v, "e_measured": e}).tolist() == [2.0, 4.0, 6.0, 4.0, 5.0]


def test_inverse_model_is_a_stable_inversion_of_p_wy(dloop, ref):
    """Its FIR times P_wy (the loop's own modal formula) is |P|^2 / (|P|^2 + rho) on the
    whole band; it looks ahead (non-causal); on the design model it converges on every trial."""
    law = make_law("inverse-model", LawContext(dloop, P, qfilter=QFilter()))
    assert law.convergence.certified  # (29) with Q, checked when built
    omega = np.linspace(0.0, np.pi, 300)
    pw = dloop.Pwy(omega)
    np.testing.assert_allclose(
        law.response(omega) * pw, np.abs(pw) ** 2 / (np.abs(pw) ** 2 + 1e-2), atol=2e-3
    )
    assert np.abs(law.taps[law.lag + 1 :]).sum() > 0.5 * np.abs(law.taps).sum()  # preview
    rms = _run(dloop, ref, law).metric("rms")
    assert np.all(np.diff(rms) < 0), rms
    assert rms[-1] < rms[0] / 5


def test_constrained_law_keeps_the_limits_and_beats_the_clipped_unconstrained_law(dloop, ref):
    settings = TrialSettings(trials=6, u_min=-8.0, u_max=17.0)  # trial 1 (v = 0) inside
    lo, hi = settings.limits
    ctx = LawContext(dloop, P, settings.limits)
    con = _run(dloop, ref, make_law("constrained", ctx), settings)
    clipped = _run(dloop, ref, make_law("norm-optimal", ctx), settings)
    for t in con.trials:  # what the law makes the control law ask for stays within the limits
        assert lo - 1e-6 <= t.signals["u_demand"].min()
        assert t.signals["u_demand"].max() <= hi + 1e-6
        assert lo <= t.signals["u"].min() and t.signals["u"].max() <= hi
    assert clipped.metric("saturated")[1:].min() > 0  # the unconstrained law does want more
    assert con.metric("rms")[-1] < clipped.metric("rms")[-1]
    assert np.all(np.diff(con.metric("rms")) < 0)


def test_run_folder_records_the_law(tmp_path, dloop, ref):
    law = make_law("gradient", LawContext(dloop, P), {"step": 0.5})
    run_to_folder(
        tmp_path / "run",
        make_plant("design"),
        dloop,
        QFilter(),
        LearningFilter([1.0]),
        ref,
        QUIET,
        TrialSettings(trials=2),
        law=law,
    )
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["law"]["name"] == "gradient"
    assert cfg["law"]["params"] == {"step": 0.5, "force": 0}
    assert cfg["law"]["convergence"]["certified"] is True


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("norm-optimal", {"weight_change": 0}, r"law_param weight_change must be a number in \(0"),
        ("norm-optimal", {"weight_error": "x"}, "law_param weight_error"),
        ("gradient", {"step": 11}, r"law_param step must be a number in \(0, 10\]"),
        ("p-type", {"shift": 1.5}, "law_param shift must be an integer"),
        ("p-type", {"gains": 1}, r"a parameter of law p-type \(gain, shift, qfilter, force\)"),
        ("paper", {}, "given a Q-filter and a learning filter"),
        ("constrained", {}, "given actuator limits"),
        ("nope", {}, "law must be one of"),
    ],
)
def test_bad_law_parameters_are_one_line_naming_them(name, params, match):
    with pytest.raises(OptionError, match=match) as info:
        make_law(name, LawContext(InnerLoop.paper(), 10), params)
    assert "\n" not in str(info.value)


def test_law_params_from_the_command_line():
    assert parse_law_params(["a=1", " b = 2 "]) == {"a": "1", "b": "2"}
    for bad in (["a"], ["=1"], ["a=1", "a=2"]):
        with pytest.raises(OptionError, match="law_param"):
            parse_law_params(bad)
    assert set(LAWS) == {
        "paper",
        "p-type",
        "inverse-model",
        "norm-optimal",
        "gradient",
        "constrained",
        "data-driven",
    }


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["--law", "gradient", "--law-param", "step=11"], "--law-param step must be"),
        (["--law", "foo"], "--law must be one of"),
        (["--law", "constrained"], "constrained needs --u-min or --u-max"),
        (["--law-param", "gain"], "--law-param must be KEY=VALUE"),
    ],
)
def test_cli_bad_law_is_one_line_exit_2(argv, text, capsys, tmp_path):
    from workbench.cli import main

    assert main(["simulate", "--out", str(tmp_path / "r"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert text in err and "\n" not in err
    assert not (tmp_path / "r").exists()


def test_a_run_of_any_law_resumed_after_ctrl_c_equals_the_uninterrupted_run(tmp_path, dloop, ref):
    """The law's state is the last complete trial: resuming gives the same trials."""
    law = make_law("norm-optimal", LawContext(dloop, P))
    dist = DisturbanceSettings(seed=2, from_trial=2)
    settings = TrialSettings(trials=4)
    args = (dloop, QFilter(), LearningFilter([1.0]), ref, dist, settings)
    whole = run_trials(make_plant("midr:3"), *args, law=law)

    def stop_after_2(trial, total):
        if trial.k == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_trials(make_plant("midr:3"), *args, law=law, out=tmp_path / "r", progress=stop_after_2)
    resumed = run_trials(make_plant("midr:3"), *args, law=law, resume=tmp_path / "r")
    assert resumed.metric("rms").tolist() == whole.metric("rms").tolist()


@pytest.mark.parametrize(
    ("command", "law", "params"),
    [("simulate", "gradient", ["step=0.5"]), ("run", "constrained", ["margin=0.5"])],
)
def test_cli_runs_a_law_and_records_it(command, law, params, tmp_path, capsys):
    from workbench.cli import main

    argv = [command, "--plant", "midr:3", "--trials", "2", "--law", law]
    argv += [x for p in params for x in ("--law-param", p)]
    argv += ["--u-min", "-20", "--u-max", "40", "--out", str(tmp_path / "r"), "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rms"][1] < doc["rms"][0]
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    key, _, value = params[0].partition("=")
    assert cfg["law"]["name"] == law and cfg["law"]["params"][key] == float(value)
