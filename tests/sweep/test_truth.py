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
    MarginGrid,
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


# -- the margin of one design on many plants (MarginGrid) ------------------------------------
@pytest.fixture(scope="module")
def designed(loop):
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed", grid=300))
    return problem, solve(problem)


def _truths():
    rod = Rod.paper()
    yield exact_plant(rod)
    for changes in (
        {"convection": 190.0, "conductivity": 40.0},
        {"density": 6500.0, "specific_heat": 500.0},
        {"convection": 60.0, "conductivity": 64.0, "density": 9500.0},
    ):
        yield exact_plant(rod.with_params(changes))
    yield midr_plant(rod, 3, 4)  # the design model's own order: few modes, no series
    yield midr_plant(rod.with_params({"conductivity": 45.0}), 5, 12)


@pytest.mark.parametrize("frequencies", [2, 9, 5000, 100_000])
def test_margin_from_a_few_points_is_the_whole_grids_to_the_bit(loop, designed, frequencies):
    """The maximum found where the cheap evaluation puts it is the maximum of every point
    computed exactly, its value and its (first) frequency, bit for bit."""
    problem, result = designed
    grid = MarginGrid(loop, problem.qfilter, result.l, frequencies)
    for truth in _truths():
        fast, dense = grid.margin(truth), grid.dense(truth)
        assert fast == dense, truth.name
        assert dense == convergence_margin(loop, problem.qfilter, result.l, truth, frequencies)
        at = grid.points(truth)
        if frequencies >= 5000:
            assert at is not None and at.size <= 64, truth.name  # a few points, not the grid


def test_a_value_does_not_depend_on_the_points_computed_with_it(loop, designed):
    """Every value at a set of two or more points is the whole grid's there."""
    problem, result = designed
    grid = MarginGrid(loop, problem.qfilter, result.l, 100_000)
    truth = exact_plant(Rod.paper().with_params({"convection": 140.0}))
    full = grid.values(truth.at(grid.loop.q))
    rng = np.random.default_rng(3)
    for n in (2, 3, 5, 8, 17, 64, 1000):
        at = np.sort(rng.choice(full.size, n, replace=False))
        assert grid.values(truth.at(grid.loop.q[at]), at).tobytes() == full[at].tobytes(), n


def test_the_cheap_evaluation_is_within_its_bound():
    """The fast modes as one polynomial in 1/q: the error, against the exact sum, is
    within the bound it states, and that bound is tiny."""
    from workbench.model.truth import _series

    omega = np.linspace(0.0, np.pi, 20_001)
    q = np.exp(1j * omega)
    for truth in _truths():
        g, bound = _series(truth, np.conj(q))
        exact = truth.at(q)
        assert np.max(np.abs(g - exact)) <= bound, truth.name
        assert bound < 1e-12 * truth.dc_gain, truth.name


def test_a_plant_the_series_cannot_bound_is_computed_at_every_point(loop, designed):
    """A pole on the unit circle (between two grid points) has no bounded series: every point."""
    problem, result = designed
    grid = MarginGrid(loop, problem.qfilter, result.l, 2000)
    truth = exact_plant(Rod.paper())
    pole = np.exp(0.1234567j)
    marginal = ModalPlant(
        np.r_[pole, truth.poles], np.r_[1e-6, truth.gains], truth.delay_gain, 1.0, "marginal"
    )
    assert np.isfinite(grid.dense(marginal)[0])
    assert grid.points(marginal) is None
    assert grid.margin(marginal) == grid.dense(marginal)
