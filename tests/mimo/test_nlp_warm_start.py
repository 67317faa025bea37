"""The m-channel NLP started from a solved working set (its point and multipliers by
frequency, or its taps alone) reaches the optimum of a cold start and of the SDP on the
larger set."""

import numpy as np
import pytest

from workbench.design import DesignProblem, DesignSettings, build, solve
from workbench.design.casadi_matrix import WarmStart
from workbench.design.dense import DenseGrid


@pytest.fixture(scope="module")
def grids(loop4):
    problem = DesignProblem.from_loop(
        loop4, DesignSettings(method="proposed", taps=2, grid=200, g=5.0)
    )
    grid = DenseGrid(problem, 200)
    small = np.unique(np.linspace(0, 199, 12).round().astype(int))
    large = np.union1d(small, np.arange(0, 200, 9))
    return grid.sub(small), grid.sub(large)


def test_a_warm_start_reaches_the_cold_and_the_sdp_optimum(grids):
    small, large = grids
    first = build(small, "casadi")
    assert first.solve().success and isinstance(first.warm, WarmStart)
    # the frequencies both sets share carry the first solve's point
    assert first.warm.blocks.shape == (2 * small.omega.size, 3 * 16)
    warm = build(large, "casadi", start=first.warm).solve()
    cold = build(large, "casadi").solve()
    sdp = solve(large, "cvxpy")
    assert warm.success and cold.success and sdp.success
    assert warm.objective == pytest.approx(sdp.objective, abs=1e-7)
    assert warm.objective == pytest.approx(cold.objective, abs=1e-7)
    assert warm.dual_bound is not None and warm.dual_bound <= sdp.objective + 1e-9
    assert warm.objective - warm.dual_bound <= 1e-6


def test_a_start_from_taps_reaches_the_cold_and_the_sdp_optimum(grids):
    """Started from taps alone (a previous working set's, as in the certification's rounds):
    the same optimum, in fewer iterations."""
    small, large = grids
    first = build(small, "casadi").solve()
    assert first.success
    started = build(large, "casadi", start=first.l).solve()
    cold = build(large, "casadi").solve()
    sdp = solve(large, "cvxpy")
    assert started.success and cold.success and sdp.success
    assert started.objective == pytest.approx(cold.objective, abs=1e-9)
    assert started.objective == pytest.approx(sdp.objective, abs=1e-7)
    assert started.dual_bound is not None and started.dual_bound <= sdp.objective + 1e-9
    assert started.objective - started.dual_bound <= 1e-6
    # the taps are near the optimum: the barrier starts low, IPOPT does not start over
    # (measured 31 against 53 cold; 50 when the barrier started at IPOPT's default 0.1)
    assert started.iterations < 0.75 * cold.iterations
