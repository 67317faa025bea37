"""The data-driven law (issue 13): a robust (38) on P_wy estimated from the trials.

Checked against what it does not use: the exact sampled PDE response of the
inner loop (:mod:`workbench.sweep.truth`, the rod's modal series, ZOH mode by
mode), the nominal design of :mod:`workbench.design`, a brute-force worst
case over the uncertainty set, and an uninterrupted run for ``--resume``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from workbench.design import DesignProblem, DesignSettings, solve
from workbench.disturbances import DisturbanceSettings
from workbench.innerloop import InnerLoop
from workbench.laws import DataDrivenLaw, LawContext, make_law
from workbench.laws._robust import robust_design, worst_case
from workbench.learning import LearningFilter
from workbench.plants import make_plant
from workbench.qfilter import QFilter
from workbench.reference import default_reference
from workbench.rod import Rod
from workbench.sweep.truth import exact_plant, loop_response
from workbench.trials import TrialSettings, run_trials

#: The stated number: below 0.1 K within this many trials (the first three
#: of them are v = 0 and two excitation trials), with the Section V protocol.
TRIALS_TO_0P1K = 8
#: The study's actuator limits, W.
LIMITS = (-20.0, 40.0)


def _rod(change: float) -> Rod:
    rod = Rod.paper()
    return dataclasses.replace(
        rod,
        convection=(1 + change) * rod.convection,
        conductivity=(1 + change) * rod.conductivity,
    )


def _exact_pwy(loop: InnerLoop, rod: Rod, omega: np.ndarray) -> np.ndarray:
    """The inner loop's w -> y response around the exact sampled PDE of ``rod``."""
    plant = exact_plant(rod, loop.model.input_segment, loop.model.output_segment)
    return loop_response(loop, plant.response(omega), omega)


def test_robust_design_without_uncertainty_is_the_nominal_design_iii():
    """W = 0: the robust SOCP is (38) itself; its optimum is the design package's."""
    problem = DesignProblem.paper(DesignSettings(method="proposed"))
    nominal = solve(problem)
    robust = robust_design(problem, np.zeros(problem.omega.size), 0.0)
    assert robust is not None
    ev = problem.evaluate(robust.learning.coefficients)
    assert ev.hinf + ev.convergence_at_omega_r == pytest.approx(nominal.objective, abs=1e-6)
    assert robust.gamma == pytest.approx(ev.hinf, abs=1e-12)
    assert ev.max_abs_L <= problem.settings.g * (1 + 1e-6)


def test_robust_design_bounds_every_plant_of_the_set_and_the_nominal_one_does_not():
    """For |P - P_hat| <= W the worst |Q(1 - P L)|, by brute force over the phase of
    Delta on the circle |Delta| = W (the sup of a convex function is on it), is at
    most gamma; the formula |Q|(|1 - P_hat L| + W |L|) is that sup."""
    problem = DesignProblem.paper(DesignSettings(method="proposed"))
    radius = 0.3 * np.abs(problem.P)  # 30 % of |P| at every frequency
    robust = robust_design(problem, radius, 0.3 * abs(problem.pwy_at(0.0)))
    assert robust is not None and robust.gamma < 1.0
    phases = np.exp(1j * np.linspace(0, 2 * np.pi, 256, endpoint=False))
    q = problem.Q
    for taps, bound in ((robust.learning.coefficients, robust.gamma), (None, None)):
        coeffs = taps if taps is not None else solve(problem).learning_filter.coefficients
        lw = LearningFilter(coeffs).response(problem.omega)
        plants = problem.P[:, None] + radius[:, None] * phases[None, :]
        brute = np.max(np.abs(q[:, None] * (1 - plants * lw[:, None])), axis=1)
        formula = worst_case(q, problem.P, radius, lw)
        np.testing.assert_allclose(brute, formula, rtol=1e-3, atol=1e-12)
        if bound is not None:
            assert brute.max() <= bound + 1e-6
        else:  # the nominal design is not robust to this set: some plant in it diverges
            assert brute.max() > 1.0


@pytest.fixture(scope="module")
def loop() -> InnerLoop:
    return InnerLoop.paper()


def _protocol_run(loop, rod, seed=1, trials=TRIALS_TO_0P1K, dist=None):
    samples = 1200
    settings = TrialSettings(trials=trials, u_min=LIMITS[0], u_max=LIMITS[1])
    law = make_law("data-driven", LawContext(loop, samples, settings.limits))
    run = run_trials(
        make_plant("pde", rod=rod),
        loop,
        QFilter(),
        LearningFilter([1.0]),  # unused: the law designs its own L
        default_reference(samples),
        dist or DisturbanceSettings(seed=seed),  # 0.1 K noise, 10 W from trial 5, 3 K drift
        settings,
        law=law,
    )
    return law, run


@pytest.mark.parametrize("change", [0.0, -0.2, 0.2], ids=["pde", "pde-20%", "pde+20%"])
def test_data_driven_reaches_0p1_k_with_the_section_v_protocol_without_a_model(loop, change):
    """Started with no model of the plant, on the PDE (and on rods with alpha and lambda
    both 20 % off) with noise, the disturbance from trial 5, the drift and actuator
    limits: below 0.1 K within TRIALS_TO_0P1K trials (measured: 6 or 7 for seeds 0-3).
    The L it designed makes the ILC contract on the exact PDE response (29), as its
    robust bound says; its W bounds the estimate's error where Q passes (100 % measured
    with seed 1); the disturbance's pair (trials 4-5) is left out of the estimate."""
    rod = _rod(change)
    law, run = _protocol_run(loop, rod)
    assert run.trials_to_threshold is not None and run.trials_to_threshold <= TRIALS_TO_0P1K
    for t in run.trials:
        assert LIMITS[0] <= t.signals["u"].min() and t.signals["u"].max() <= LIMITS[1]
    assert 4 in law.left_out
    omega = np.linspace(0.0, np.pi, 20_000)
    exact = _exact_pwy(loop, rod, omega)
    assert law.qfilter is not None and law.learning is not None and law.gamma is not None
    q = law.qfilter.response(omega)
    true_factor = np.max(np.abs(q * (1 - exact * law.learning.response(omega))))
    assert true_factor < min(1.0, law.gamma + 0.05)
    # the estimate against the exact response where Q passes (the band the design acts on)
    band = q >= 0.5
    estimate = law.response(omega[band])[0]
    error = np.abs(estimate - exact[band])
    assert np.mean(error <= law.uncertainty(omega[band])) >= 0.95  # W bounds the error
    assert np.max(error) < 0.1 * np.max(np.abs(exact))


def test_data_driven_on_the_quiet_pde(loop):
    """No noise, no disturbance, no drift: below 0.1 K within 6 trials, and the bound
    the design guarantees is what the exact PDE gives (to 0.01)."""
    quiet = DisturbanceSettings(noise_std=0.0, ambient_rise=0.0, heat_flow=0.0)
    assert make_law("data-driven", LawContext(loop, 1200)).convergence.certified is None
    law, run = _protocol_run(loop, Rod.paper(), trials=6, dist=quiet)
    # its convergence check is the robust bound of the L in use (pending before trial 1)
    assert law.convergence.certified and law.convergence.value == law.gamma < 1.0
    assert run.trials_to_threshold is not None and run.trials_to_threshold <= 6
    omega = np.linspace(0.0, np.pi, 20_000)
    q = law.qfilter.response(omega)
    exact = _exact_pwy(loop, Rod.paper(), omega)
    true_factor = np.max(np.abs(q * (1 - exact * law.learning.response(omega))))
    assert true_factor == pytest.approx(law.gamma, abs=0.01)


P = 1200  # on the cheap MIDR(3) plant for the checks below


def _short(loop, params=None, trials=6, **kw):
    law = make_law("data-driven", LawContext(loop, P, (-np.inf, np.inf)), params)
    run = run_trials(
        make_plant("midr:3"),
        loop,
        QFilter(),
        LearningFilter([1.0]),
        default_reference(P),
        DisturbanceSettings(seed=4, from_trial=4),
        TrialSettings(trials=trials),
        law=law,
        **kw,
    )
    return law, run


def test_it_re_estimates_after_every_trial_and_redesigns_when_the_estimate_moves(loop):
    """One estimate per trial from trial 3 on; with redesign_tol = 0 every estimate that
    moved redesigns, with the largest tolerance only the first does (unless L lost its
    guarantee). The pair of trials 3-4 (the disturbance switched on in trial 4) is left
    out, and the estimate does not move then."""
    eager, _ = _short(loop, {"redesign_tol": 0.0})
    assert [e["trial"] for e in eager.log] == [3, 4, 5, 6]
    assert eager.left_out == [3]
    assert eager.log[1]["change"] == 0.0 and not eager.log[1]["attempted"]
    assert all(e["attempted"] for e in eager.log if e["change"] != 0.0)
    assert sum(e["redesigned"] for e in eager.log) >= 2
    assert [e["pairs"] for e in eager.log] == [2, 2, 3, 4]
    for e in eager.log:  # a new L only with a guarantee; the one in use keeps its own
        assert e["gamma"] < 1.0
    lazy, _ = _short(loop, {"redesign_tol": 10.0})
    assert lazy.log[0]["redesigned"]
    for e in lazy.log[1:]:
        assert e["attempted"] == (e["current"] >= 1.0)
        assert 0.0 <= e["change"]


def test_a_resumed_data_driven_run_does_not_restart_its_identification(loop, tmp_path):
    """Interrupted after trial 4 and resumed: the same trials (so the same next input)
    as the uninterrupted run; restore() on a fresh law gives that input directly."""
    whole_law, whole = _short(loop)

    def stop_after_4(trial, total):
        if trial.k == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _short(loop, out=tmp_path / "r", progress=stop_after_4)
    _, resumed = _short(loop, resume=tmp_path / "r")
    assert resumed.metric("rms").tolist() == whole.metric("rms").tolist()
    for a, b in zip(resumed.trials, whole.trials, strict=True):
        assert np.array_equal(a.signals["v"], b.signals["v"])
    fresh = make_law("data-driven", LawContext(loop, P, (-np.inf, np.inf)))
    assert isinstance(fresh, DataDrivenLaw)
    signals = [{n: t.signals[n] for n in fresh.needs} for t in whole.trials[:4]]
    np.testing.assert_array_equal(fresh.restore(signals), whole.trials[4].signals["v"])
    assert fresh.log == whole_law.log[:2]


def test_saturated_samples_are_cut_from_the_estimate(loop):
    """A pair is used up to the first sample at which either trial hit a limit."""
    law = make_law("data-driven", LawContext(loop, 10, (-1.0, 1.0)))
    u = np.zeros(10)
    demand = u.copy()
    demand[6] = 2.0
    assert law._unsaturated(u, demand) == 6
    assert law._unsaturated(u, u) == 10


def test_workbench_simulate_resume_of_a_data_driven_run(tmp_path, capsys, monkeypatch):
    """The command line: a data-driven run stopped by Ctrl-C after trial 4 and resumed with
    --resume (the law and its parameters from config.json) equals the uninterrupted run."""
    import json

    from workbench.cli import main

    argv = ["simulate", "--plant", "midr:3", "--trials", "6", "--law", "data-driven"]
    argv += ["--law-param", "confidence=2.5", "--u-min", "-20", "--u-max", "40", "--json"]
    assert main([*argv, "--out", str(tmp_path / "whole")]) == 0
    whole = json.loads(capsys.readouterr().out)
    calls = {"n": 0}
    real = DataDrivenLaw.next_input

    def stop_after_4(self, signals):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(self, signals)

    monkeypatch.setattr(DataDrivenLaw, "next_input", stop_after_4)
    assert main([*argv, "--out", str(tmp_path / "cut")]) == 130
    monkeypatch.setattr(DataDrivenLaw, "next_input", real)
    capsys.readouterr()
    assert main(["simulate", "--resume", str(tmp_path / "cut"), "--json"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["rms"] == whole["rms"]
