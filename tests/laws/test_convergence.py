"""Every law checks its condition of monotone convergence for its model before trial 1 (issue 17).

Checked against what the check does not use: dense frequency grids of the
loop's own modal P_wy, the design's ``hinf_exact``, a second representation of
the same L, dense lifted matrices, and 80 noise-free trials on the design plant.
"""

from __future__ import annotations

import contextlib
import json
import math

import numpy as np
import pytest

from workbench.analysis import design_model
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.design.hinfnorm import RTOL, hinf_exact
from workbench.disturbances import DisturbanceSettings
from workbench.errors import OptionError
from workbench.innerloop import InnerLoop
from workbench.laws import LAWS, ConvergenceError, ConvergenceWarning, LawContext, make_law
from workbench.laws._model import TrialModel
from workbench.learning import LearningFilter
from workbench.plants import make_plant
from workbench.qfilter import QFilter
from workbench.reference import default_reference
from workbench.trials import TrialSettings, run_trials

#: The protocol of issue 17's command: no noise, no disturbance, no drift, seed 1.
QUIET = DisturbanceSettings(heat_flow=0.0, ambient_rise=0.0, noise_std=0.0, seed=1)
#: A dense uniform grid on [0, pi], rad/sample, for the independent maxima: pi k / 2^17.
GRID = np.linspace(0.0, np.pi, (1 << 17) + 1)


@pytest.fixture(scope="module")
def dloop() -> InnerLoop:
    """The command line's inner loop (``workbench simulate``)."""
    return InnerLoop.design(design_model())


@pytest.fixture(scope="module")
def design(dloop):
    problem = DesignProblem.from_loop(dloop, DesignSettings(method="proposed"))
    return problem, solve(problem)


def _ctx(loop, samples=1200, limits=(-20.0, 40.0), learning=None) -> LawContext:
    return LawContext(loop, samples, limits, QFilter(), learning)


def _grid_max(loop, q, l_response) -> tuple[float, float]:
    """``max Q |1 - P_wy L|`` on GRID from the loop's modal P_wy, and where (rad/sample)."""
    p = loop.Pwy(GRID / loop.model.sample_time)
    qv = np.ones_like(GRID) if q is None else q.response(GRID)
    f = qv * np.abs(1.0 - p * l_response(GRID))
    return float(f.max()), float(GRID[f.argmax()])


def test_p_type_at_its_defaults_does_not_diverge_over_80_noise_free_trials(dloop):
    """Issue 17's command (``simulate --law p-type --plant design --trials 80 --seed 1
    --noise 0 --disturbance-heat-flow 0 --ambient-rise 0``): with the old defaults
    (gain 0.5, shift 1) the RMS bottomed out at 0.366 K in trial 9 and the 60 W interlock
    tripped in trial 56. At the new defaults the RMS falls on every one of the 80 trials
    (theory: ||v_k - v_inf|| contracts by 0.875 per trial), no interlock."""
    law = make_law("p-type", _ctx(dloop))
    run = run_trials(
        make_plant("design"),
        dloop,
        QFilter(),
        LearningFilter([1.0]),  # not used by the law
        default_reference(),
        QUIET,
        TrialSettings(trials=80),
        law=law,
    )
    rms = run.metric("rms")
    assert len(rms) == 80  # no interlock, no implausible command
    assert np.all(np.diff(rms) < 0), rms
    assert rms[-1] < 0.01 and run.metric("max_abs_u").max() < 20.0
    assert law.convergence.certified and law.convergence.value < 0.9


def test_the_old_p_type_defaults_are_refused_naming_the_margin_and_the_frequency(dloop):
    """max_w |Q(1 - 0.5 P_wy e^{jw})| = 1.081 at 0.021 rad/sample, where Q is about 1: the
    same number as a 131,073-point grid of the loop's modal P_wy (never below it)."""
    with pytest.raises(ConvergenceError) as info:
        make_law("p-type", _ctx(dloop), {"gain": 0.5, "shift": 1})
    text = str(info.value)
    assert "\n" not in text
    assert "1.081" in text and "0.021" in text and "rad/sample" in text and "margin -0.08" in text
    assert "force=1" in text
    assert isinstance(info.value, OptionError)  # exit 2 on the command line
    conv = info.value.convergence
    grid, where = _grid_max(dloop, QFilter(), lambda w: 0.5 * np.exp(1j * w))
    assert grid <= conv.value <= grid * (1 + 1e-7)
    assert conv.frequency == pytest.approx(where, abs=1e-4)
    assert QFilter().response(conv.frequency) > 0.999  # not where Q cuts


def test_forced_parameters_warn_and_run(dloop):
    with pytest.warns(ConvergenceWarning, match="running anyway"):
        law = make_law("p-type", _ctx(dloop), {"gain": 0.5, "shift": 1, "force": 1})
    assert law.convergence.certified is False and law.describe()["params"]["force"] == 1
    v = law.next_input({"v": np.zeros(1200), "e_measured": np.ones(1200)})
    assert np.all(np.isfinite(v))


@pytest.mark.parametrize("loop_name", ["design", "paper"])
def test_every_law_certifies_its_defaults(loop_name, dloop, design):
    """The defaults meet each law's condition with a margin, on the command line's loop
    and on the studies' (InnerLoop.paper()); data-driven is pending (no model yet)."""
    loop = dloop if loop_name == "design" else InnerLoop.paper()
    _, result = design
    for name in LAWS:
        law = make_law(name, _ctx(loop, learning=result.learning_filter))
        conv = law.convergence
        if name == "data-driven":
            assert conv.certified is None and conv.value is None
            continue
        assert conv.certified is True, (name, conv.summary())
        if conv.frequency is not None:  # (29): at least 0.05 below 1
            assert conv.margin >= 0.05, (name, conv.summary())
        assert law.describe()["convergence"]["certified"] is True


def test_the_paper_law_checks_the_designs_own_exact_norm(dloop, design):
    """The same figure as the design's hinf_exact (the same exact all-frequency norm)."""
    _, result = design
    law = make_law("paper", _ctx(dloop, learning=result.learning_filter))
    assert law.convergence.value == pytest.approx(result.hinf_exact, rel=1e-12)
    assert law.convergence.value < 1.0
    bad = LearningFilter([0.0, 0.0, 5.0])  # L = 5 z^3: |1 - 5 P_wy| = 4 at DC
    with pytest.raises(ConvergenceError, match=r"fails, 4 at 0 rad/sample"):
        make_law("paper", _ctx(dloop, learning=bad))
    none = make_law("paper", _ctx(dloop, learning=LearningFilter(np.zeros(10))))
    assert none.convergence.certified  # L = 0: no learning, v = 0 on every trial


def test_a_design_below_1_on_its_grid_but_not_between_is_refused():
    """Design (iii) with g = 2 and omega_r = 0 (a cell of studies/g_omega_map.toml) meets
    gamma < 1 on its 1000-point grid (0.99999999999) but not between the grid points: the
    paper law's exact check finds 1.00005 at 0.031 rad/sample and refuses it."""
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed", g=2.0, omega_r=0.0))
    result = solve(problem)
    assert result.success and result.hinf < 1.0 < result.hinf_exact
    with pytest.raises(ConvergenceError, match=r"fails, 1\.0000\d* at 0\.03\d* rad/sample"):
        make_law("paper", _ctx(loop, learning=result.learning_filter))


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("p-type", {}),
        ("p-type", {"shift": 0, "gain": 0.2, "force": 1}),  # L = gain: the 1 at z^1
        ("p-type", {"shift": 55, "gain": 1.0}),
        ("inverse-model", {}),  # 801 taps from z^-400 to z^400 (Horner, no AB13DD)
        ("inverse-model", {"gain": 1.5, "preview": 100, "lag": 50}),
    ],
)
def test_the_exact_condition_bounds_a_dense_grid_and_is_attained(dloop, name, params):
    with pytest.warns(ConvergenceWarning) if params.get("force") else contextlib.nullcontext():
        law = make_law(name, _ctx(dloop, samples=400), params)
    if name == "p-type":

        def response(w):
            return law.gain * np.exp(1j * law.shift * w)
    else:

        def response(w):  # sum_j taps_j e^{j w j} on GRID by one inverse FFT (w = 2 pi k / N)
            n = 2 * (GRID.size - 1)
            placed = np.zeros(n)
            placed[np.arange(-law.lag, law.preview + 1) % n] = law.taps
            return law.gain * n * np.fft.ifft(placed)[: GRID.size]

    grid, _ = _grid_max(dloop, law.q, response)
    value = law.convergence.value
    assert grid <= value <= grid * (1 + 1e-6), (grid, value)


def test_one_l_in_two_representations_has_one_norm():
    """L = l_1 + l_2 z written as taps (0.45, 0.5) one power down (delay 1), against the
    delay-0 L = 0.5 z + 0.45 z^2 of the analytic case of tests/design/test_hinfnorm.py
    (P = 1/z): |1 - P L| is |0.5 - 0.45 e^{-jw}| and |0.5 - 0.45 e^{jw}|, the same."""
    delay = (np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)))
    q = QFilter(1, 0.2)
    a = hinf_exact(delay, q, np.array([0.5, 0.45]))
    b = hinf_exact(delay, q, np.array([0.45, 0.5]), delay=1)
    assert a.converged and b.converged
    assert b.value == pytest.approx(a.value, rel=2 * RTOL)
    # and a gain with zeros appended (L = 0.3 z^2 as taps (0, 0, 0.3, 0), one power down)
    loop = InnerLoop.paper()
    ss = DesignProblem.from_loop(loop).pwy_ss
    c = hinf_exact(ss, QFilter(), np.array([0.0, 0.3]))
    d = hinf_exact(ss, QFilter(), np.array([0.0, 0.0, 0.3, 0.0]), delay=1)
    assert d.value == pytest.approx(c.value, rel=2 * RTOL)
    # the causal realisation of a delayed L (AB13DD's route) has the same norm
    for res in (b, d):
        assert res.state_space == pytest.approx(res.value, rel=1e-8)


def test_norm_optimal_refuses_weights_its_cholesky_factor_cannot_be_trusted_with(dloop):
    """weight_change 1e-300 made a singular H and a LinAlgError traceback; 1e-9 gave
    cond(H) ~ 1e9. Both are refused in one line; cond(H) of the defaults is bounded by
    the rigorous ||g||_1 and above the dense matrix's own condition number."""
    for wd in (1e-300, 1e-9):
        with pytest.raises(ConvergenceError, match=r"cond\(w_e G\^T G"):
            make_law("norm-optimal", LawContext(dloop, 400), {"weight_change": wd})
    with pytest.warns(ConvergenceWarning), pytest.raises(OptionError, match="positive definite"):
        make_law("norm-optimal", LawContext(dloop, 400), {"weight_change": 1e-300, "force": 1})
    law = make_law("norm-optimal", LawContext(dloop, 400))
    g = TrialModel(dloop, 400).matrix("y")
    h = g.T @ g + 0.1 * np.eye(400)
    assert np.linalg.cond(h) <= law.convergence.value < 12.0


def test_gradient_step_is_checked_against_the_lifted_plant(dloop):
    """beta ||g||_1^2 < 2 with ||g||_1 >= ||G||_2 (dense SVD): at step 1.99 the lifted
    error map I - beta G G^T has norm <= 1 (dense); step 3 is refused, forced it warns."""
    law = make_law("gradient", LawContext(dloop, 400), {"step": 1.99})
    g = TrialModel(dloop, 400).matrix("y")
    assert np.linalg.norm(g, 2) <= law.norm
    assert np.linalg.norm(np.eye(400) - law.beta * g @ g.T, 2) <= 1.0 + 1e-12
    with pytest.raises(ConvergenceError, match=r"beta \|\|G\|\|_2\^2 < 2 fails, 3 .*margin -1"):
        make_law("gradient", LawContext(dloop, 400), {"step": 3})
    with pytest.warns(ConvergenceWarning):
        make_law("gradient", LawContext(dloop, 400), {"step": 3, "force": 1})


def test_constrained_law_says_which_steps_started_outside_the_limits(dloop):
    """delta = 0 feasible is what makes the QP's step monotone: the steps from trials whose
    demand was beyond the limits are the uncertified ones (trial 1, v = 0; and trial 2,
    predicted from the saturated trial 1, so not exactly); from a trial inside the limits
    on, every next one is inside again (on the model the QP's prediction is exact)."""
    settings = TrialSettings(trials=5, u_min=-8.0, u_max=9.0)  # trial 1 asks for more than 9 W
    law = make_law("constrained", LawContext(dloop, 400, settings.limits))
    assert law.convergence.certified
    run = run_trials(
        make_plant("design"), dloop, QFilter(), None, default_reference(400), QUIET, settings,
        law=law,
    )  # fmt: skip
    demands = [t.signals["u_demand"] for t in run.trials]
    inside = [bool(-8.0 - 1e-6 <= u.min() and u.max() <= 9.0 + 1e-6) for u in demands]
    assert inside[0] is False and law.uncertified[0] == 1
    assert law.uncertified == [k for k, ok in enumerate(inside, start=1) if not ok]
    first = inside.index(True)
    assert all(inside[first:])  # recursive feasibility on the model
    rms = run.metric("rms")
    assert np.all(np.diff(rms[first:]) < 0)  # and monotone from there


def test_cli_refuses_a_divergent_law_in_one_line_and_force_runs_it_warning(tmp_path, capsys):
    from workbench.cli import main

    argv = ["simulate", "--plant", "design", "--trials", "1", "--law", "p-type"]
    argv += ["--law-param", "gain=0.5", "--law-param", "shift=1"]
    assert main([*argv, "--out", str(tmp_path / "r")]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "margin -0.0808" in last and "0.02101 rad/sample" in last
    assert "--law-param force=1" in last
    assert not (tmp_path / "r").exists()
    assert main([*argv, "--law-param", "force=1", "--out", str(tmp_path / "f"), "--json"]) == 0
    err = capsys.readouterr().err
    assert "warning: law p-type (gain 0.5, shift 1) is not certified" in err
    cfg = json.loads((tmp_path / "f" / "config.json").read_text())
    assert cfg["law"]["convergence"]["certified"] is False
    assert math.isclose(cfg["law"]["convergence"]["margin"], -0.0808, abs_tol=1e-4)


def test_cli_designs_no_l_for_a_law_that_uses_none(tmp_path, capsys):
    """Issue 18: ``simulate --law norm-optimal`` designed and printed an L it did not use."""
    from workbench.cli import main

    out = tmp_path / "r"
    argv = ["simulate", "--plant", "design", "--trials", "2", "--law", "norm-optimal"]
    assert main([*argv, "--out", str(out), "--json"]) == 0
    err = capsys.readouterr().err
    assert "design proposed" not in err and "max|L|" not in err
    assert "law norm-optimal: cond(w_e G^T G" in err and "certified" in err
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["learning_filter"] is None and cfg["design"] is None
    assert json.loads((out / "designs.json").read_text()) == {}
    # the paper's law still designs its L and says so
    assert main(["simulate", "--plant", "design", "--trials", "1", "--out", str(tmp_path / "p"),
                 "--json"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert "design proposed with cvxpy" in err and "law paper: sup_w |Q(1 - P_wy L)|" in err


def test_a_run_without_l_resumes(tmp_path, capsys, dloop):
    """A run folder whose learning_filter is null (a law that uses none) is resumed."""
    from workbench.cli import main

    law = make_law("gradient", LawContext(dloop, 300))
    config = {"command": "simulate", "design": None, "backend": "cvxpy", "seed": 0}

    def stop_after_1(trial, total):
        if trial.k == 1:
            raise KeyboardInterrupt

    args = (dloop, QFilter(), None, default_reference(300), QUIET, TrialSettings(trials=3))
    with pytest.raises(KeyboardInterrupt):
        run_trials(make_plant("design"), *args, law=law, out=tmp_path / "r", config=config,
                   progress=stop_after_1)  # fmt: skip
    whole = run_trials(make_plant("design"), *args, law=law)
    assert main(["simulate", "--resume", str(tmp_path / "r"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rms"] == pytest.approx(whole.metric("rms").tolist(), rel=1e-12)
