"""The robust design of four channels: the 4x4 truth plants, their loop, the margin, the solve."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.design.robust import (
    closed_loop,
    exact_margin,
    lumped_plant,
    rod_margin,
    scenario_margins,
    scenario_problem,
    scenario_responses,
    solve_scenarios,
    truth_plant,
)
from workbench.model import exact
from workbench.model.truth import LoopGrid, exact_plant
from workbench.sweep.robust import (
    RobustSettings,
    held_out_check,
    parse_uncertainty,
    robust_design,
)

#: Two uncertain parameters, +-10 %: a small box for a small 4x4 problem.
BOX = """\
[study]
name = "box4"

[random]
samples = 6
seed = 777
truth_specific_heat = { dist = "uniform", low = "90 %", high = "110 %" }
truth_convection = { dist = "uniform", low = "90 %", high = "110 %" }
"""
ALL = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def loop():
    return InnerLoop.paper_mimo()


@pytest.fixture(scope="module")
def box():
    return parse_uncertainty(BOX, "box4")


@pytest.fixture(scope="module")
def small(loop):
    """2 taps of each entry, 60 frequencies, g = 5 (the 4x4 designs' bound)."""
    return DesignProblem.from_loop(loop, DesignSettings(g=5.0, taps=2, grid=60, gamma_max=0.99))


@pytest.fixture(scope="module")
def corners(box, loop, small):
    rods = [box.rod_at(v) for v in box.values(np.array([[0.0, 0.0], [1.0, 1.0]]))]
    return scenario_responses(loop, rods, small.omega)


@pytest.fixture(scope="module")
def solved(small, corners):
    return {b: solve_scenarios(small, corners, b) for b in ("cvxpy", "casadi")}


def test_the_transfer_matrix_holds_the_one_channel_plants(box):
    rod = box.rod_at(box.values(np.array([0.3, 0.8])))
    G = exact_plant(rod, ALL, ALL)
    assert G.gains.shape[1:] == (4, 4) and G.delay_gain.shape == (4, 4)
    q = np.exp(1j * np.array([0.0, 1e-3, 0.1, 1.0, np.pi]))
    at = G.at(q)
    for i in ALL:
        for j in ALL:
            one = exact_plant(rod, i, j)
            assert np.array_equal(one.poles, G.poles)
            assert np.abs(at[:, j - 1, i - 1] - one.at(q)).max() <= 1e-13 * np.abs(one.at(q)).max()
            # the static gain of the PDE in closed form
            assert G.dc_gain[j - 1, i - 1] == pytest.approx(exact.static_gain(rod, i, j), rel=1e-12)


def test_the_4x4_loop_grid_on_the_design_model_is_the_loops_pwy(loop):
    w = np.r_[0.0, np.geomspace(1e-4, np.pi, 40)]
    q = np.exp(1j * w)
    model = np.stack([loop.C @ np.linalg.solve(z * np.eye(loop.n) - loop.A, loop.B) for z in q])
    P = LoopGrid(loop, w).response(model)
    pwy = loop.Pwy(w / loop.sample_time, squeeze=False)
    assert np.abs(P - pwy).max() < 1e-9 * np.abs(pwy).max()
    assert np.allclose(P[0], np.eye(4), atol=1e-9)  # integral action: P(1) = I


def test_the_4x4_closed_loop_realisation_is_the_loop_grid_response(loop, box):
    rod = box.rod_at(box.values(np.array([0.9, 0.2])))
    plant, err = lumped_plant(truth_plant(loop, rod))
    assert err < 1e-7
    A, B, C = closed_loop(loop, plant)
    assert B.shape[1] == 4 and C.shape[0] == 4
    w = np.array([0.0, 1e-3, 0.02, 0.3, 2.0, np.pi])
    direct = np.stack([C @ np.linalg.solve(np.exp(1j * x) * np.eye(len(A)) - A, B) for x in w])
    grid = LoopGrid(loop, w).response(plant.at(np.exp(1j * w)))
    assert np.abs(direct - grid).max() < 1e-9 * np.abs(grid).max()


def test_both_backends_agree_on_the_4x4_robust_optimum_and_certify_it(small, corners, solved):
    for b, r in solved.items():
        assert r.success, (b, r.verified.reason)
        assert r.dual_bound is not None and r.dual_bound <= r.objective + 1e-7, b
        assert r.objective - r.dual_bound < 1e-5, b
    cv, ca = solved["cvxpy"], solved["casadi"]
    assert abs(cv.objective - ca.objective) < 1e-4
    # the worst sigma_max on the grid, plant by plant, is the result's gamma (<= gamma_max)
    margins = scenario_margins(small, cv.l, corners)
    assert max(margins.max(), small.evaluate(cv.l).hinf) == pytest.approx(cv.hinf, abs=1e-9)
    assert cv.hinf <= 0.99 + 1e-7
    # the scenario problem's whole grid: no row above gamma (the working set's optimum)
    whole = scenario_problem(small, corners).evaluate(cv.l)
    assert whole.hinf <= cv.hinf + 1e-9


def test_the_4x4_held_out_margin_is_the_all_frequency_maximum(loop, box, small, solved):
    taps = solved["cvxpy"].l
    rod = box.rod_at(box.held_out()[0])
    margin, err = rod_margin(loop, small, taps, rod)
    assert err < 1e-7
    plant = truth_plant(loop, rod)  # not lumped: the dense evaluation is independent of it
    w = np.linspace(0.0, np.pi, 200_001)
    grid = LoopGrid(loop, w)
    E = small.qfilter.response(w)[:, None, None] * (
        np.eye(4) - grid.response(plant.at(grid.q)) @ small.response(taps, w)
    )
    dense = float(np.linalg.norm(E, 2, axis=(1, 2)).max())
    assert dense <= margin + 1e-8 and margin - dense < 1e-6
    # the state-space norm (AB13DD) and the refined peak agree
    norm = exact_margin(loop, small.qfilter, taps, lumped_plant(plant)[0], small.powers)
    assert norm.converged and norm.value == margin


def test_the_4x4_robust_design_settles_and_checks_its_held_out_rods(loop, box):
    settings = DesignSettings(g=5.0, taps=2, grid=60, gamma_max=0.99)
    robust = RobustSettings(samples=0, search=16, starts=1, held_out=3)
    made = robust_design(box, settings, robust, loop=loop)
    assert made.result.success and made.converged, made.result.verified.reason
    assert made.problem.m == 4 and len(made.scenarios) >= 4  # the box's 4 vertices at least
    assert made.worst_margin <= made.result.hinf + robust.tol
    h = made.held_out
    assert h is not None and h.draws == 3
    # all frequencies against the design grid, rod by rod: never below
    values = box.held_out()[:3]
    on_grid = scenario_margins(
        made.problem, made.result.l,
        scenario_responses(loop, [box.rod_at(v) for v in values], made.problem.omega),
    )  # fmt: skip
    assert np.all(h.margins >= on_grid - 1e-9)
    assert h.converge == int(np.sum(h.margins < 1.0)) and h.passed == (h.max_margin <= 0.99)
    block = made.as_dict()["robust"]
    for key in ("scenarios", "rounds", "worst_rod", "worst_margin", "held_out"):
        assert key in block
    assert block["held_out"]["draws"] == 3


def test_rod_margin_of_one_channel_is_the_held_out_checks(box):
    """The per-rod margin written once: on the paper's loop, the held-out check's margins."""
    loop1 = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop1, DesignSettings(grid=300))
    taps = solve(problem).l
    held = held_out_check(box, loop1, problem, taps, RobustSettings(held_out=3))
    mine = [rod_margin(loop1, problem, taps, box.rod_at(v))[0] for v in box.held_out()[:3]]
    assert mine == pytest.approx(held.margins.tolist(), rel=1e-12)


def test_a_scenario_problem_on_some_of_its_rows_keeps_frequencies_that_repeat(
    small, corners, solved
):
    """The support re-solve of the SDP (a gap above tolerance) takes rows that share a
    frequency (one per plant); on main it refused them as not distinct frequencies."""
    whole = scenario_problem(small, corners)
    K = small.omega.size
    keep = (np.arange(whole.omega.size) % K) % 4 == 0  # each frequency for all 3 plants
    sub = whole.on_rows(keep)
    assert sub.omega.size == keep.sum() and np.unique(sub.omega).size == sub.omega.size // 3
    assert np.array_equal(sub.bound_rows, whole.bound_rows[keep])
    assert np.array_equal(sub.Pm, whole.Pm[keep])
    part, optimum = solve(sub), solved["cvxpy"].objective  # the whole problem's optimum
    assert part.success, part.verified.reason
    assert part.objective <= optimum + 1e-7  # fewer constraints
    assert part.dual_bound <= optimum + 1e-7  # a lower bound of the whole problem too
