"""The robust design: the scenario problem, the worst-rod search, the held-out certificate."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.design.robust import (
    closed_loop,
    exact_margin,
    scenario_margins,
    scenario_problem,
    scenario_responses,
    solve_scenarios,
)
from workbench.model.truth import LoopGrid, MarginGrid, exact_plant
from workbench.sweep.robust import (
    RobustSettings,
    lumped_plant,
    parse_uncertainty,
    robust_design,
    worst_rod,
)

#: Two uncertain parameters, +-20 %: a box whose corners (+-44 % heat capacity) matter.
BOX = """\
[study]
name = "box"

[random]
samples = 12
seed = 777
truth_specific_heat = { dist = "uniform", low = "80 %", high = "120 %" }
truth_convection = { dist = "uniform", low = "80 %", high = "120 %" }
"""


@pytest.fixture(scope="module")
def loop():
    return InnerLoop.paper()


@pytest.fixture(scope="module")
def box():
    return parse_uncertainty(BOX, "box")


@pytest.fixture(scope="module")
def small(loop):
    """A small problem: 10 taps, 300 frequencies, worst margin at most 0.99."""
    return DesignProblem.from_loop(loop, DesignSettings(grid=300, gamma_max=0.99))


@pytest.fixture(scope="module")
def corners(box, loop, small):
    x = np.array([[0, 0], [0, 1], [1, 0], [1, 1], [0.5, 0.5]], float)
    rods = [box.rod_at(v) for v in box.values(x)]
    return scenario_responses(loop, rods, small.omega)


def test_the_closed_loop_realisation_is_the_loop_grid_response(loop, box):
    rod = box.rod_at(box.values(np.array([0.9, 0.2])))
    plant = exact_plant(rod)
    A, B, C = closed_loop(loop, plant)
    w = np.array([0.0, 1e-3, 0.02, 0.3, 2.0, np.pi])
    direct = np.array(
        [(C @ np.linalg.solve(np.exp(1j * x) * np.eye(len(A)) - A, B))[0, 0] for x in w]
    )
    grid = LoopGrid(loop, w).response(plant.at(np.exp(1j * w)))
    assert np.abs(direct - grid).max() < 1e-9 * np.abs(grid).max()


def test_both_backends_agree_on_the_robust_optimum_and_certify_it(small, corners):
    results = {b: solve_scenarios(small, corners, b) for b in ("cvxpy", "casadi")}
    for b, r in results.items():
        assert r.success, (b, r.verified.reason)
        assert r.dual_bound is not None and r.dual_bound <= r.objective + 1e-7, b
        assert r.objective - r.dual_bound < 1e-5, b
    cv, ca = results["cvxpy"], results["casadi"]
    assert abs(cv.objective - ca.objective) < 1e-4
    # independent of the working set: the whole scenario problem solved at once
    whole = solve(scenario_problem(small, corners))
    assert whole.success and abs(whole.objective - cv.objective) < 1e-6
    # the worst margin on the grid, measured plant by plant, is the result's gamma, <= 0.99
    margins = scenario_margins(small, cv.l, corners)
    assert max(margins.max(), small.evaluate(cv.l).hinf) == pytest.approx(cv.hinf, abs=1e-9)
    assert cv.hinf <= 0.99 + 1e-7
    # more plants, more constraints: never below the nominal optimum
    assert cv.objective >= solve(small).objective - 1e-7


def test_the_weight_trades_the_nominal_rate_for_the_worst_margin(small, corners):
    rates = []
    for w in (0.05, 1.0, 20.0):
        problem = small.with_settings(weight=w, gamma_max=1.0)
        r = solve_scenarios(problem, corners)
        assert r.success, r.verified.reason
        assert r.objective == pytest.approx(r.hinf + w * r.convergence_at_omega_r, abs=1e-7)
        rates.append((r.convergence_at_omega_r, r.hinf))
    conv = [c for c, _ in rates]
    worst = [h for _, h in rates]
    assert conv[0] >= conv[1] - 1e-6 >= conv[2] - 2e-6  # heavier weight: faster at omega_r
    assert worst[0] <= worst[1] + 1e-6 <= worst[2] + 2e-6  # ... for a larger worst margin


def test_the_local_search_finds_the_brute_force_worst_rod(box, loop, small):
    taps = solve(small).l  # design (iii), which loses monotonic convergence on slow rods
    grid = LoopGrid(loop, small.omega)

    def margin(x):
        rod = box.rod_at(box.values(x))
        p = grid.response(exact_plant(rod).at(grid.q))
        return float(scenario_margins(small, taps, p[None])[0])

    axis = np.linspace(0, 1, 21)
    brute = max(margin(np.array([a, b])) for a in axis for b in axis)
    sample = np.random.default_rng(3).random((16, 2))
    starts = sample[np.argsort([-margin(x) for x in sample])[:2]]
    found = worst_rod(margin, starts, 120)
    assert found[0][0] >= brute - 1e-9
    assert found[0][0] <= brute + 0.02  # the grid's cell is small: no much larger margin


def test_the_held_out_certificate_is_the_all_frequency_margin(box, loop, small, corners):
    taps = solve_scenarios(small, corners).l
    for v in box.held_out()[:3]:
        plant = exact_plant(box.rod_at(v))
        lumped, err = lumped_plant(plant)
        assert err < 1e-8
        exact = exact_margin(loop, small.qfilter, taps, lumped)
        dense = MarginGrid(loop, small.qfilter, taps, 20_000).dense(plant)[0]
        # all frequencies >= any grid, and the grid of 20,000 comes within 1e-5 of it
        assert dense <= exact.value + 1e-8 and exact.value - dense < 1e-5


def test_robust_design_converges_and_passes_its_held_out_rods(box, loop):
    settings = DesignSettings(grid=300, gamma_max=0.99)
    robust = RobustSettings(samples=4, search=32, starts=2, held_out=12)
    made = robust_design(box, settings, robust, loop=loop)
    assert made.result.success and made.converged, made.result.verified.reason
    h = made.held_out
    assert h is not None and h.draws == 12 and h.passed
    assert h.converge == 12 and h.max_margin <= 0.99
    # the worst rod of the box is a corner with the largest heat capacity (c_p +20 %)
    assert made.worst[0] == pytest.approx(box.high[0])
    assert made.worst_margin <= made.result.hinf + robust.tol
    doc = made.as_dict()
    block = doc["robust"]
    assert doc["method"] == "robust"
    for key in ("scenarios", "rounds", "worst_rod", "worst_margin", "held_out"):
        assert key in block
    assert set(block["held_out"]) >= {"draws", "converge", "max_margin"}
    # design (iii) on the same held-out rods: its largest margin is far above
    iii = solve(DesignProblem.from_loop(loop, DesignSettings(grid=300))).l
    from workbench.sweep.robust import held_out_check

    other = held_out_check(box, loop, made.problem, iii, robust)
    assert other.max_margin > h.max_margin
