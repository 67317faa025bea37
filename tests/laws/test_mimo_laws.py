"""Learning laws on the 4x4 problem (issue 19): the one runner, every channel at once.

Norm-optimal learning on the model it is built for (midr:3: the full MIDR(3) model, whose
input-output map is the design model's minimal realisation) with no noise, no disturbance
and no limits: the tracking error of the whole trial never grows from one trial to the next
(the law's guarantee, ``||e_{k+1}|| <= ||e_k||``), and it falls on every channel. Laws
without an m-channel form (data-driven) refuse several channels with one OptionError
naming the law. The m-channel P-type, inverse-model and gradient laws: test_mimo_forms.py.
"""

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.control.qfilter import QFilter
from workbench.core.errors import OptionError
from workbench.laws import LawContext, make_law
from workbench.laws._model import TrialModel
from workbench.plants import make_plant
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_mimo_reference

P = 200


@pytest.fixture(scope="module")
def loop4():
    return InnerLoop.paper_mimo()


def test_lifted_model_of_4_channels_is_the_block_toeplitz_of_its_markov_parameters(loop4):
    model = TrialModel(loop4, 30)
    rng = np.random.default_rng(1)
    v, e = rng.standard_normal((30, 4)), rng.standard_normal((30, 4))
    g = model.matrix("y")
    np.testing.assert_allclose(model.apply(v), (g @ v.ravel()).reshape(30, 4), atol=1e-12)
    np.testing.assert_allclose(model.adjoint(e), (g.T @ e.ravel()).reshape(30, 4), atol=1e-12)
    # against a simulation of the closed loop w -> y (the loop's own state space)
    x, y = np.zeros(model.a.shape[0]), np.empty((30, 4))
    for i in range(30):
        y[i] = model.c[:4] @ x
        x = model.a @ x + model.b @ v[i]
    np.testing.assert_allclose(model.apply(v), y, atol=1e-10)


def _trials(loop, law, trials):
    """``trials`` 4x4 trials of ``law`` on midr:3: no noise, no disturbance, and no limits
    of the runner (a law that keeps limits keeps them alone)."""
    return _trials_of(loop, law, trials, P)


def _trials_of(loop, law, trials, samples):
    """:func:`_trials` on trials of ``samples`` samples."""
    return run_trials(
        make_plant("midr:3"),
        loop,
        QFilter(),
        None,
        default_mimo_reference(samples=samples),
        DisturbanceSettings.none(),
        TrialSettings(trials=trials, u_min=None, u_max=None),
        law=law,
    )


def test_norm_optimal_falls_monotonically_on_every_channel(loop4):
    law = make_law("norm-optimal", LawContext(loop4, P, (-np.inf, np.inf), None, None), {})
    run = _trials(loop4, law, 6)
    total = run.metric("rms_total")
    rms = run.metric("rms")
    print("norm-optimal 4x4 RMS per channel, trial 1 and 6:", rms[0], rms[-1])
    assert rms.shape == (6, 4)
    assert np.all(np.diff(total) <= 1e-12 * total[0]), total
    assert np.all(rms[-1] < rms[0] / 3), rms[[0, -1]]


def test_constrained_never_leaves_its_limits_on_any_channel(loop4):
    """Limits of +-3 W that the paper's law would cross on the 4x4 reference (its first
    trial already asks for more): the QP keeps every heater inside on every later trial."""
    law = make_law("constrained", LawContext(loop4, P, (-3.0, 3.0), None, None), {})
    run = _trials(loop4, law, 5)
    demand = np.stack([t.signals["u_demand"] for t in run.trials])  # (K, P, 4)
    lo, hi = law.lo, law.hi
    print("constrained 4x4: largest |u| per trial", np.abs(demand).max(axis=(1, 2)))
    assert np.abs(demand[0]).max() > hi  # trial 1 (v = 0) is outside: the test can fail
    tol = 1e-6 * max(1.0, hi)
    assert np.all(demand[1:] <= hi + tol) and np.all(demand[1:] >= lo - tol)


def test_the_law_without_a_4x4_form_refuses_in_one_line(loop4):
    """data-driven (a scalar estimate and a scalar robust design) is the one law of one
    channel only; the line names the option, the law and the laws that have the form."""
    with pytest.raises(OptionError) as info:
        make_law("data-driven", LawContext(loop4, P, (-20.0, 20.0), QFilter(), None), {})
    text = str(info.value)
    assert "\n" not in text and text.startswith("law must be one with a form for 4 channels")
    assert "data-driven identifies and designs for one channel only" in text
    for name in ("paper", "p-type", "inverse-model", "norm-optimal", "gradient", "constrained"):
        assert name in text


# -- the m-channel P-type, inverse-model and gradient laws ---------------------------------


def _dense_sigma(loop, law_response, gain, omega):
    """``max_w sigma_max(Q(I - gain P_wy L))`` on a grid, by numpy from the loop's own P_wy."""
    p = loop.Pwy(omega / loop.model.sample_time, squeeze=False)
    e = np.eye(loop.m) - gain * p @ law_response(omega)
    return QFilter().response(omega) * np.linalg.norm(e, 2, axis=(1, 2))


@pytest.fixture(scope="module")
def loop1():
    """The paper's single-channel problem (input 1, output 2): the 1x1 case."""
    from workbench.model.analysis import design_model

    return InnerLoop.design(design_model())


def test_ptype_4x4_converges_on_every_channel(loop4):
    """The default of several channels (gain 1.4, shift 14): (29) is 0.400, reached at
    w = 0 where P_wy(0) = I (|1 - 1.4| = 0.4: a lower bound the value must meet), and the
    law's verified bound agrees with hinf_exact's matrix path (AB13DD of a realisation,
    independent) to its accuracy; on midr:3 every channel's RMS falls at least 3x."""
    from workbench.design.hinfnorm import hinf_exact
    from workbench.laws._convergence import _pwy_state_space
    from workbench.laws._supremum import RTOL

    law = make_law("p-type", LawContext(loop4, P, (-np.inf, np.inf), QFilter(), None), {})
    assert (law.gain, law.shift) == (1.4, 14) and law.params["shift"] == 14
    np.testing.assert_allclose(loop4.Pwy(np.array([0.0]), squeeze=False)[0], np.eye(4), atol=1e-9)
    conv = law.convergence
    ref = hinf_exact(_pwy_state_space(loop4), QFilter(), 1.4 * np.eye(4)[None], np.array([14]))
    print("p-type 4x4:", conv.summary(), "| hinf_exact", ref.value)
    assert conv.certified and 0.4 <= conv.value <= 0.4 * (1 + 2 * RTOL)
    assert ref.value <= conv.value <= ref.value * (1 + 2 * RTOL)
    run = _trials(loop4, law, 10)
    rms = run.metric("rms")
    print("p-type 4x4 RMS, trial 1 and 10:", rms[0], rms[-1])
    assert np.all(rms[-1] < rms[0] / 3), rms[[0, -1]]


def test_ptype_4x4_refuses_the_single_channel_shift_in_one_line(loop4):
    """Shift 60 (the single channel's delay) on the 4x4 problem: (29) is 1.73: refused."""
    from workbench.laws import ConvergenceError

    with pytest.raises(ConvergenceError) as info:
        make_law("p-type", LawContext(loop4, P, (-np.inf, np.inf), QFilter(), None), {"shift": 60})
    text = str(info.value)
    assert "\n" not in text and "sup_w sigma_max(Q(I - gain P_wy z^shift)) < 1 fails, 1.73" in text


def test_ptype_1x1_is_the_single_channel_law(loop1):
    """m = 1: the (P, 1) update is the (P,) one, and the m-channel check (the verified bound
    of a 1x1 matrix tap) bounds the single-channel hinf_exact figure (0.875) to its accuracy."""
    from workbench.laws._convergence import frequency_certificate
    from workbench.laws._supremum import RTOL

    law = make_law("p-type", LawContext(loop1, 300, qfilter=QFilter()))
    assert law.shift == 60 and law.convergence.certified
    rng = np.random.default_rng(2)
    v, e = rng.standard_normal(300), rng.standard_normal(300)
    one = law.next_input({"v": v, "e_measured": e})
    col = law.next_input({"v": v[:, None], "e_measured": e[:, None]})
    np.testing.assert_allclose(col[:, 0], one, rtol=0, atol=1e-12)
    matrix = frequency_certificate(
        "p-type", loop1, QFilter(), np.array([[[1.4]]]), 0, "", (60,), realised=False
    )
    exact = law.convergence.value
    print("p-type 1x1: matrix form", matrix.value, "single channel", exact)
    assert exact <= matrix.value <= exact * (1 + 2 * RTOL)


def test_inverse_model_4x4_is_the_matrix_inverse_and_converges(loop4):
    """The cut FIR of the 4x4 inverse against the ideal one from numpy's SVD of P_wy
    (``P L_inv = U diag(s^2 / (s^2 + rho)) U^H``), its (29) against a dense grid of
    sigma_max computed directly, and 10 trials on midr:3 (every channel's RMS / 3)."""
    samples = 400
    law = make_law(
        "inverse-model", LawContext(loop4, samples, (-np.inf, np.inf), QFilter(), None), {}
    )
    rho = law.params["regularization"]
    assert rho == 0.1 and law.taps.shape == (801, 4, 4)
    omega = np.linspace(0.0, np.pi, 300)
    p = loop4.Pwy(omega / loop4.model.sample_time, squeeze=False)
    u, s, _ = np.linalg.svd(p)
    ideal = np.einsum("wik,wk,wjk->wij", u, s**2 / (s**2 + rho), u.conj())
    np.testing.assert_allclose(p @ law.response(omega), ideal, atol=2e-3)
    grid = np.linspace(0.0, np.pi, 20001)
    dense = float(np.max(_dense_sigma(loop4, law.response, law.gain, grid)))
    conv = law.convergence
    print("inverse-model 4x4:", conv.summary(), "| dense grid", dense)
    assert conv.certified and dense <= conv.value <= dense * (1 + 1e-3)
    run = _trials_of(loop4, law, 10, samples)
    rms = run.metric("rms")
    print("inverse-model 4x4 RMS, trial 1 and 10:", rms[0], rms[-1])
    assert np.all(rms[-1] < rms[0] / 3), rms[[0, -1]]


def test_inverse_model_1x1_is_the_single_channel_law(loop1):
    """m = 1: the matrix inverse of a 1x1 P_wy and the matrix FIR are the single-channel
    formula and convolution to 1e-12; the m-channel check bounds the single-channel 0.807."""
    from workbench.control.learning import LearningFilter
    from workbench.laws._convergence import frequency_certificate
    from workbench.laws._supremum import RTOL
    from workbench.laws.inverse import regularised_inverse

    law = make_law("inverse-model", LawContext(loop1, 600, qfilter=QFilter()))
    n = 1 << 14
    omega = 2 * np.pi * np.arange(n) / n
    p = loop1.Pwy(omega / loop1.model.sample_time)
    scalar = np.fft.ifft(np.conj(p) / (np.abs(p) ** 2 + 1e-2)).real
    np.testing.assert_allclose(regularised_inverse(p[:, None, None], 1e-2)[:, 0, 0], scalar,
                               rtol=0, atol=1e-12)  # fmt: skip
    powers = tuple(range(-law.lag, law.preview + 1))
    fir = LearningFilter(law.taps[:, None, None], powers)
    e = np.random.default_rng(3).standard_normal(600)
    np.testing.assert_allclose(fir.apply(e[:, None])[:, 0], law.filter(e), rtol=0, atol=1e-12)
    matrix = frequency_certificate(
        "inverse-model", loop1, QFilter(), law.gain * law.taps[:, None, None], 0, "", powers,
        realised=False,
    )  # fmt: skip
    exact = law.convergence.value
    print("inverse-model 1x1: matrix form", matrix.value, "single channel", exact)
    assert exact <= matrix.value <= exact * (1 + 2 * RTOL)


def test_gradient_4x4_falls_monotonically_and_its_bound_holds(loop4):
    """The lifted 4x4 model built densely with numpy: ||G||_2 (SVD) below the law's bound,
    ``beta ||G||^2`` below its reported value (< 2), ``||I - beta G G^T||_2 <= 1``
    directly, the adjoint by simulation of the dual equal to ``G^T e``; on midr:3 (the
    design model's map) ``||e_k||`` never grows and every channel's RMS falls 3x."""
    law = make_law("gradient", LawContext(loop4, P, (-np.inf, np.inf), None, None), {})
    g = law.model.matrix("y")
    gnorm = float(np.linalg.norm(g, 2))
    contraction = float(np.linalg.norm(np.eye(g.shape[0]) - law.beta * g @ g.T, 2))
    print("gradient 4x4: ||G||_2", gnorm, "bound", law.norm, "beta ||G||^2", law.beta * gnorm**2)
    print("  reported", law.convergence.value, "||I - beta G G^T||_2", contraction)
    assert gnorm <= law.norm and law.beta * gnorm**2 <= law.convergence.value < 2.0
    assert contraction <= 1.0 + 1e-12
    e = np.random.default_rng(4).standard_normal((P, 4))
    np.testing.assert_allclose(
        law.model.simulate_adjoint(e), (g.T @ e.ravel()).reshape(P, 4), atol=1e-10
    )
    run = _trials(loop4, law, 10)
    total, rms = run.metric("rms_total"), run.metric("rms")
    print("gradient 4x4 total RMS:", total)
    assert np.all(np.diff(total) <= 1e-12 * total[0]), total
    assert np.all(rms[-1] < rms[0] / 3), rms[[0, -1]]


def test_gradient_1x1_is_the_single_channel_law(loop1):
    """m = 1: the matrix simulation (forward and dual) with 1x1 matrices is the scalar one."""
    from workbench.laws._model import simulate_system

    mdl = TrialModel(loop1, 300)
    v = np.random.default_rng(5).standard_normal(300)
    a, b, c, d = mdl.a, mdl.b, mdl.c[:1], np.array([[mdl.d[0]]])
    np.testing.assert_allclose(simulate_system(a, b, c, d, v[:, None])[:, 0], mdl.simulate(v),
                               rtol=0, atol=1e-12)  # fmt: skip
    dual = simulate_system(a.T, c.T, b.T, d.T, v[::-1, None])[::-1, 0]
    np.testing.assert_allclose(dual, mdl.simulate_adjoint(v), rtol=0, atol=1e-12)


# -- the command line ------------------------------------------------------------------------

FOUR = ["--inputs", "1,2,3,4", "--outputs", "1,2,3,4"]


def _no_design(monkeypatch):
    """Make every design step raise: the design model, the inner loop, the design (38)."""
    import workbench.design
    import workbench.model.analysis

    def refuse(*args, **kwargs):
        raise AssertionError("a design ran before the refusal")

    monkeypatch.setattr(workbench.model.analysis, "design_model", refuse)
    monkeypatch.setattr(InnerLoop, "design", refuse)
    monkeypatch.setattr(workbench.design, "solve", refuse)


def test_cli_refuses_a_single_channel_law_on_4_channels_before_any_design(
    tmp_path, capsys, monkeypatch
):
    """Issue 19: ``simulate --law data-driven`` on the 4x4 problem was refused only by
    make_law, after the design model, the inner loop and the run folder; now by the
    options alone: one line, exit 2, no folder, and no design step called."""
    import time

    from workbench.cli import main

    _no_design(monkeypatch)
    out = tmp_path / "r"
    argv = ["simulate", "--plant", "midr:3", "--trials", "2", *FOUR, "--law", "data-driven"]
    start = time.perf_counter()
    code = main([*argv, "--out", str(out)])
    print(f"refused in {time.perf_counter() - start:.3f} s")
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "law must be one with a form for 4 channels" in err[0] and "data-driven" in err[0]
    assert not out.exists()


def test_cli_refusal_of_a_single_channel_law_loads_no_design_machinery(tmp_path):
    """The same refusal in a fresh process comes before the inner loop's and the design's
    modules are imported (python-control, the design package): what a refusal costs is
    the start of the command, not a design (measured: 1.9-2.8 s wall under a load of 11 on
    2 cores against 1.2-1.3 s for ``workbench --help``; 7.2-8.7 s before)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from workbench.cli import main\n"
        f"rc = main({['simulate', '--plant', 'midr:3', *FOUR, '--law', 'data-driven']!r}"
        f" + ['--out', {str(tmp_path / 'r')!r}])\n"
        "heavy = [m for m in ('control', 'workbench.control.innerloop', 'workbench.runner.trials',"
        " 'cvxpy') if m in sys.modules]\n"
        "print(rc, heavy)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.stdout.strip() == "2 []", (done.stdout, done.stderr)
    assert len(done.stderr.strip().splitlines()) == 1 and "data-driven" in done.stderr


def test_cli_runs_the_4x4_ptype_law_with_the_default_of_several_channels(tmp_path, capsys):
    """``workbench simulate --inputs 1,2,3,4 --outputs 1,2,3,4 --law p-type`` runs with the
    shift of several channels (14), recorded in config.json with its check; no L designed."""
    import json

    from workbench.cli import main

    out = tmp_path / "r"
    argv = ["simulate", "--plant", "midr:3", "--trials", "3", *FOUR, "--law", "p-type", "--json"]
    assert main([*argv, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "max|L|" not in err and "law p-type: sup_w sigma_max(Q(I - gain P_wy z^shift))" in err
    law = json.loads((out / "config.json").read_text())["law"]
    assert law["params"]["shift"] == 14 and law["convergence"]["certified"] is True


def test_cli_refuses_a_divergent_4x4_ptype_law_without_designing_l(tmp_path, capsys, monkeypatch):
    """A shift that fails (29) on the 4x4 model: one line naming the figure, exit 2, and the
    design (38) never called (the P-type law needs no L)."""
    import workbench.design
    from workbench.cli import main

    def refuse(*args, **kwargs):
        raise AssertionError("L was designed")

    monkeypatch.setattr(workbench.design, "solve", refuse)
    out = tmp_path / "r"
    argv = ["simulate", "--plant", "midr:3", "--trials", "2", *FOUR, "--law", "p-type"]
    assert main([*argv, "--law-param", "shift=60", "--out", str(out)]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "is not certified to converge monotonically" in last and "1.73" in last
    assert not out.exists()
