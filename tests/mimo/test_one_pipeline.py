"""One design pipeline for any channel set: its 1x1 case is the recorded single-channel
design, its 4x4 case the recorded MIMO optimum (tests/golden/pipeline.json, recorded from the
two copies the pipeline replaced), and the 4x4 all-frequency norm is that of an independent
dense evaluation.

The independent evaluation uses none of the design code: P_wy from the whole closed loop
(21)-(22) (plant, observer and disturbance estimate: 2n + m states, not the n plant modes the
design's realisation keeps by the separation principle), Q as |H|^2 of the one-way filter's
sections (scipy), L from the taps and their shifts, and a plain maximisation over the
frequency axis.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.signal import sosfreqz

from workbench.design import DesignProblem, DesignSettings, certify_dense, design
from workbench.model.analysis import ALL_SEGMENTS

RECORD = json.loads((Path(__file__).resolve().parents[1] / "golden" / "pipeline.json").read_text())[
    "figures"
]
#: The sizes of the recorded MIMO design (tests/golden/pipeline.py).
MIMO = {"taps": 2, "grid": 200, "frequencies": 2000}


def _sigma_independent(loop, qfilter, taps, powers):
    """``w -> sigma_max(Q (I - P_wy L))`` from the whole closed loop, w in rad/sample."""
    cl = loop.Pwy_system
    A, B, C = (np.asarray(x, float) for x in (cl.A, cl.B, cl.C))
    eye, m = np.eye(A.shape[0]), loop.m

    def sigma(w):
        w = np.atleast_1d(np.asarray(w, float))
        z = np.exp(1j * w)
        P = C @ np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (w.size, *B.shape)))
        L = np.einsum("wk,kab->wab", np.exp(1j * np.multiply.outer(w, powers)), taps)
        q = np.abs(sosfreqz(qfilter.sos, worN=w)[1]) ** 2
        return np.linalg.norm(q[:, None, None] * (np.eye(m) - P @ L), ord=2, axis=(1, 2))

    return sigma


def _sup(sigma, points=20_001):
    """The supremum over [0, pi]: a grid, then each of its best peaks refined."""
    w = np.linspace(0.0, np.pi, points)
    values = sigma(w)
    best = float(values.max())
    step = w[1]
    for k in np.argsort(values)[-6:]:
        lo, hi = max(0.0, w[k] - step), min(np.pi, w[k] + step)
        opt = minimize_scalar(
            lambda x: -float(sigma(np.array([x]))[0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-12},
        )
        best = max(best, -float(opt.fun))
    return best


@pytest.fixture(scope="module")
def designs(loop4):
    settings = DesignSettings(method="proposed", taps=MIMO["taps"], grid=MIMO["grid"], g=5.0)
    return {
        b: design(settings, backend=b, frequencies=MIMO["frequencies"], baseline=False, loop=loop4)
        for b in ("cvxpy", "casadi")
    }


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_the_4x4_design_iii_is_the_recorded_mimo_optimum(designs, backend):
    d, rec = designs[backend], RECORD["mimo"][backend]
    c = d.certificate
    assert d.result.success and c.success
    assert d.problem.m == 4 and not d.problem.scalar
    assert d.result.objective == pytest.approx(rec["objective"], rel=1e-6)
    assert c.hinf == pytest.approx(rec["hinf_dense"], rel=1e-6)
    assert c.lower_bound == pytest.approx(rec["dual_bound"], rel=1e-6)
    # both backends reach the other's optimum: each bound below both costs
    other = RECORD["mimo"]["casadi" if backend == "cvxpy" else "cvxpy"]
    assert c.lower_bound <= min(rec["objective"], other["objective"]) + 1e-12


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_the_4x4_all_frequency_norm_is_reported_and_independent(loop4, designs, backend):
    d = designs[backend]
    exact = d.certificate.hinf_exact
    assert exact is not None
    assert d.as_dict()["dense"]["hinf_exact"] == exact and d.comparison()["design"]["hinf_exact"]
    sigma = _sigma_independent(loop4, d.problem.qfilter, d.certificate.l, d.problem.powers)
    dense = _sup(sigma)
    assert exact == pytest.approx(dense, rel=1e-6)
    assert exact >= d.certificate.hinf * (1 - 1e-12)  # a supremum, above the dense grid's max


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
@pytest.mark.parametrize("method", ["hinf-bounded", "proposed"])
def test_the_1x1_case_in_the_matrix_form_is_the_recorded_single_channel_design(
    loop1, method, backend
):
    """The paper's channel through the m-channel form (the SDP with m = 1, the working set on
    the 1000-point grid): the recorded optimum and all-frequency norm of both backends."""
    problem = DesignProblem.from_loop(loop1, DesignSettings(method=method), scalar=False)
    assert problem.m == 1 and not problem.scalar
    cert = certify_dense(problem, backend, frequencies=1000)
    rec = {b: RECORD["designs"][f"{method}/{b}"] for b in ("cvxpy", "casadi")}
    assert cert.success
    for b in ("cvxpy", "casadi"):  # the optimum is flat: its taps differ in the 3rd digit
        assert cert.upper_bound == pytest.approx(rec[b]["objective"], abs=1e-6)
        assert cert.hinf_exact == pytest.approx(rec[b]["hinf_exact"], abs=1e-6)
    assert cert.lower_bound <= min(rec[b]["objective"] for b in rec) + 1e-9


def test_the_1x1_pipeline_is_the_recorded_loop(loop1):
    """The generic loop of the paper's channel: N and P_wy as recorded (to 1e-12)."""
    rec = RECORD["loop"]
    assert loop1.N.shape == (1, 1) and loop1.siso
    assert loop1.N[0, 0] == pytest.approx(rec["N"], rel=1e-12)
    from workbench.core import defaults

    omega = np.array([0.0, 1e-3, 1e-2, 2 * np.pi * defaults.QFILTER_CUTOFF_HZ, 0.3, 1.0, 3.0])
    np.testing.assert_allclose(np.abs(loop1.Pwy(omega)), rec["pwy_abs"], rtol=1e-12, atol=1e-15)
    assert tuple(loop1.inputs) == ("Qdot_1",) and tuple(loop1.outputs) == ("theta_mid_2",)


def test_the_4x4_loop_is_the_recorded_one(loop4):
    np.testing.assert_allclose(loop4.N, RECORD["mimo"]["N"], rtol=1e-12, atol=1e-15)
    assert loop4.m == loop4.p == len(ALL_SEGMENTS) == 4
