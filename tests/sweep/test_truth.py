"""The truth plant of a study: exact sampled PDE, loop around another plant, the margin."""

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.core.errors import OptionError, RunFailure
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.model import exact
from workbench.model.analysis import design_model
from workbench.model.rod import Rod
from workbench.model.truth import (
    ModalPlant,
    convergence_margin,
    exact_plant,
    loop_response,
    midr_plant,
)
from workbench.plants.pde import FiniteVolume

OMEGA = np.linspace(0.0, np.pi, 401)


@pytest.fixture(scope="module")
def loop():
    return InnerLoop.design(design_model(Rod.paper(), 3))


def _model_response(loop, omega):
    d = loop.model.siso_discrete
    return np.asarray(d(np.exp(1j * omega)), complex).reshape(-1)


def test_loop_around_its_own_model_is_pwy(loop):
    """With the design model as the plant, the loop response is the loop's own P_wy (30)."""
    p = loop_response(loop, _model_response(loop, OMEGA), OMEGA)
    ref = loop.Pwy(OMEGA)
    assert np.max(np.abs(p - ref) / np.abs(ref)) < 1e-9


@pytest.mark.parametrize(
    "changes",
    [{}, {"convection": 190.0, "conductivity": 40.0}, {"density": 6500.0, "specific_heat": 500.0}],
)
def test_integral_action_gives_unit_dc_gain_on_any_plant(loop, changes):
    """The observer's disturbance state integrates: P_true(1) = 1 whatever the rod."""
    truth = exact_plant(Rod.paper().with_params(changes))
    p = loop_response(loop, truth.response(np.array([0.0])), np.array([0.0]))
    assert p[0] == pytest.approx(1.0, abs=1e-9)


def test_exact_plant_static_gain():
    rod = Rod.paper()
    truth = exact_plant(rod)
    assert truth.dc_gain == pytest.approx(exact.static_gain(rod, 1, 2), rel=1e-12)
    assert abs(truth.response(np.array([0.0]))[0] - exact.static_gain(rod, 1, 2)) < 1e-12


def test_finite_volume_converges_to_the_exact_sampled_plant_at_second_order():
    """Refining the independent finite-volume reference 3x cuts its distance to the exact
    sampled plant about 9x (its error is O(dz^2)): the exact plant is its limit."""
    rod = Rod.paper().with_params({"convection": 130.0})
    w = np.array([1e-3, 1e-2, 0.05, 0.2])
    ex = exact_plant(rod).response(w)
    errs = []
    for cells in (25, 75):
        pl = FiniteVolume(cells).plant(rod)
        fv = ModalPlant(pl.a, pl.c[1] * pl.b[:, 0], 0.0, 1.0, "fv").response(w)
        errs.append(np.abs(fv - ex) / np.abs(ex))
    ratio = errs[0] / errs[1]
    assert np.all(errs[1] < 2e-3)
    assert np.all((ratio > 7.5) & (ratio < 10.5)), ratio


def test_midr_truth_of_the_design_order_is_the_design_model(loop):
    truth = midr_plant(Rod.paper(), 3, 4)
    g = _model_response(loop, OMEGA)
    assert np.max(np.abs(truth.response(OMEGA) - g) / np.abs(g)) < 1e-8


def test_midr_truth_on_finer_segments_approaches_the_pde():
    rod = Rod.paper()
    w = np.array([1e-3, 1e-2, 0.05])
    ex = exact_plant(rod).response(w)
    coarse = np.abs(midr_plant(rod, 3, 4).response(w) - ex)
    fine = np.abs(midr_plant(rod, 3, 12).response(w) - ex)
    assert np.all(fine < coarse / 5)


def test_midr_truth_segments_refused():
    with pytest.raises(OptionError, match="truth_segments"):
        midr_plant(Rod.paper(), 3, 8)


def test_too_many_modes_is_a_run_failure(monkeypatch):
    # the rod refuses a conductivity low enough to need 2e5 modes at T_s = 1 s: lower the cap
    import workbench.model.truth as truth

    monkeypatch.setattr(truth, "_MAX_MODES", 10)
    with pytest.raises(RunFailure, match="modes"):
        exact_plant(Rod.paper().with_params({"conductivity": 1.0}))


def test_margin_on_the_design_grid_is_the_designs_hinf(loop):
    """The margin with the design model as the truth, on the design grid, is the H-inf norm."""
    problem = DesignProblem.from_loop(loop, DesignSettings(method="hinf-bounded", grid=300))
    result = solve(problem)
    d = loop.model.siso_discrete
    lam, V = np.linalg.eig(np.asarray(d.A))
    res = (np.asarray(d.C)[0] @ V) * np.linalg.solve(V, np.asarray(d.B)[:, 0])
    nominal = ModalPlant(lam, res, 0.0, 1.0, "model")
    margin, _ = convergence_margin(loop, problem.qfilter, result.l, nominal, 300)
    assert margin == pytest.approx(result.hinf, rel=1e-9)
    # on a dense grid it can only be larger, and not by much for a smooth response
    dense, _ = convergence_margin(loop, problem.qfilter, result.l, nominal, 20000)
    assert result.hinf - 1e-12 <= dense < result.hinf + 1e-2
