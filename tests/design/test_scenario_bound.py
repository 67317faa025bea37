"""The bound on L of a scenario problem is posed once per frequency, on the nominal rows.

A scenario problem (:func:`workbench.design.robust.scenario_problem`) stacks the
nominal plant's rows with those of further plants; L, hence ``sigma_max(L) <= g``,
does not depend on the plant, so only the nominal rows carry the bound (``F = 0``
on the others, where the bound would be the trivial ``g I >= 0``). Every backend
poses it there only (:attr:`DesignProblem.bound_index`); the check is the same
rows with the bound posed on every one of them (``bound_rows`` None: n + 1 copies
of the bound at each frequency, the same feasible set), solved by Clarabel.
"""

from __future__ import annotations

import clarabel
import cvxpy as cp
import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, build, solve
from workbench.design.conic import ClarabelSdpDesign, clarabel_socp
from workbench.design.cvxpy_backend import CvxpyDesign, CvxpySdpDesign
from workbench.design.grid import sigma_max
from workbench.design.robust import scenario_problem, scenario_responses
from workbench.sweep.robust import DEFAULT_UNCERTAINTY, parse_uncertainty

#: The 4x4 bound on L: below the designs' 5, so that it is active at the optimum.
G4 = 2.0
#: Agreement of the optima (the backends' gaps are below 1e-8 on this problem).
TOL = 1e-8
#: The three formulations of the m-channel problem, as ``build`` chooses them.
BACKENDS = {
    "clarabel": {"backend": "cvxpy"},  # the cone program handed to Clarabel directly
    "cvxpy": {"backend": "cvxpy", "direct": False},  # compiled by cvxpy (Clarabel)
    "casadi": {"backend": "casadi"},  # the NLP (IPOPT)
}


def _with_bound_rows(p: DesignProblem, rows: np.ndarray | None) -> DesignProblem:
    """The same rows (plant, frequency) with other rows carrying the bound on L."""
    P = p.Pm if p.m > 1 else p.Pm[:, 0, 0]
    return DesignProblem(
        p.pwy, p.settings, p.sample_time, p.pwy_ss, omega=p.omega, P=P, scalar=p.scalar,
        bound_rows=rows,
    )  # fmt: skip


def _psd_cones(design: object) -> int:
    """The matrix inequalities a backend posed (for the NLP: its Gram blocks, and t's)."""
    if isinstance(design, ClarabelSdpDesign):
        return sum(isinstance(c, clarabel.PSDTriangleConeT) for c in design.cones)
    if isinstance(design, CvxpySdpDesign):
        return sum(isinstance(c, cp.constraints.PSD) for c in design.cvx.constraints)
    assert design.warm is not None  # type: ignore[attr-defined]  # the NLP, solved
    return int(design.warm.blocks.shape[0]) + 1  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def box():
    """The default box (alpha, lambda, c_p, rho within +-20 %): its corners are the plants."""
    return parse_uncertainty(DEFAULT_UNCERTAINTY, "default")


@pytest.fixture(scope="module")
def four():
    """The 4x4 nominal problem (iii): 2 taps of each entry, 8 frequencies, g = 2."""
    loop = InnerLoop.paper_mimo()
    return loop, DesignProblem.from_loop(loop, DesignSettings(g=G4, taps=2, grid=8, gamma_max=0.99))


@pytest.fixture(scope="module")
def scen(box, four):
    loop, nominal = four
    rods = [box.rod_at(v) for v in box.values(np.array([[0.0] * 4, [1.0] * 4]))]
    return scenario_problem(nominal, scenario_responses(loop, rods, nominal.omega))


@pytest.fixture(scope="module")
def everywhere(scen):
    """The same rows with the bound on every one (n + 1 copies at each frequency)."""
    return _with_bound_rows(scen, None)


@pytest.fixture(scope="module")
def reference(everywhere):
    """:func:`everywhere` solved by Clarabel."""
    design = build(everywhere, "cvxpy")
    assert _psd_cones(design) == 2 * everywhere.omega.size + 1  # every row carries it
    result = design.solve()
    assert result.success, result.verified.reason
    return result


@pytest.mark.parametrize("name", BACKENDS)
def test_each_backend_poses_the_bound_once_per_frequency_and_keeps_the_optimum(
    name, four, scen, everywhere, reference
):
    _, nominal = four
    K, rows = nominal.omega.size, scen.omega.size  # rows = K (n + 1), n = 2 further plants
    assert rows == 3 * K and np.array_equal(np.flatnonzero(scen.bound_rows), np.arange(K))
    design = build(scen, **BACKENDS[name])
    result = design.solve()
    assert result.success, (name, result.verified.reason)
    # K (n + 1) error LMIs, K bounds on L (not K (n + 1)), one convergence term
    assert _psd_cones(design) == rows + K + 1
    # the optimum of the problem with the bound on every row: gamma, objective, and taps
    # that attain it there (the optimal taps are not unique here: 2 taps, 8 frequencies)
    assert result.objective == pytest.approx(reference.objective, abs=TOL)
    assert result.hinf == pytest.approx(reference.hinf, abs=TOL)
    there = everywhere.evaluate(result.l)
    assert there.violation <= 1e-7
    weight = nominal.settings.convergence_weight
    value = there.hinf + weight * there.convergence_at_omega_r
    assert value == pytest.approx(reference.objective, abs=TOL)
    # the bound holds at every frequency, where it is active too
    abs_l = sigma_max(nominal.response(result.l, nominal.omega))
    assert abs_l.max() <= G4 * (1 + 1e-7) and abs_l.max() >= G4 * (1 - 1e-5)
    # a certificate of the whole problem: below the objective, and below the reference's
    assert result.dual_bound is not None
    assert result.dual_bound <= result.objective + 1e-9
    assert result.dual_bound <= reference.objective + 1e-8
    assert result.objective - result.dual_bound < 1e-5


def test_the_bound_on_a_nominal_row_changes_the_optimum(four, scen, reference):
    """Dropping the bound from the nominal row where it is active moves the optimum by far
    more than the tolerances above: a backend that dropped it could not pass them."""
    _, nominal = four
    abs_l = sigma_max(nominal.response(reference.l, nominal.omega))
    active = int(np.argmax(abs_l))
    assert abs_l[active] == pytest.approx(G4, rel=1e-6)
    rows = scen.bound_rows.copy()
    rows[active] = False  # the further plants' rows at that frequency carry none either
    dropped = solve(_with_bound_rows(scen, rows), "cvxpy")
    # (not a success: the verification measures sigma_max(L) on every row, posed or not)
    assert dropped.l is not None and dropped.objective is not None
    assert dropped.dual_bound is not None and dropped.dual_bound <= dropped.objective + 1e-9
    assert dropped.objective < reference.objective - 100 * TOL  # 2.4e-6 lower
    abs_d = sigma_max(nominal.response(dropped.l, nominal.omega))
    assert abs_d[active] > G4 * (1 + 1e-4)  # above g where it was dropped, only there
    assert np.delete(abs_d, active).max() <= G4 * (1 + 1e-7)


def test_rows_without_the_bound_pose_none(scen, reference):
    """The support re-solve of the SDP may keep only the further plants' rows: no bound
    is posed, both SDP forms solve that relaxation to one optimum, at most the whole's."""
    sub = scen.on_rows(~scen.bound_rows)
    assert not sub.bound_rows.any() and sub.settings.bounded
    objectives = []
    for name in ("clarabel", "cvxpy"):
        design = build(sub, **BACKENDS[name])
        r = design.solve()
        assert _psd_cones(design) == sub.omega.size + 1, name
        # (L is not bounded on these rows; the verification measures it on every row)
        assert r.l is not None and r.objective is not None and r.hinf <= 0.99 + 1e-7, name
        assert r.dual_bound is not None and r.dual_bound <= r.objective + 1e-9, name
        assert r.objective - r.dual_bound < 1e-5, name
        objectives.append(r.objective)
    assert abs(objectives[0] - objectives[1]) < 1e-5
    assert max(objectives) <= reference.objective + 1e-7  # fewer constraints


def test_one_channel_scenario_socp_poses_the_bound_on_the_nominal_rows(box):
    """The SOCP forms alike (cvxpy's cones, the cone program to Clarabel), against the
    bound on every row; the NLP (its working set) as a third answer."""
    loop = InnerLoop.paper()
    nominal = DesignProblem.from_loop(loop, DesignSettings(grid=60, gamma_max=0.99))
    rods = [
        box.rod_at(v) for v in box.values(np.array([[0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 0.0]]))
    ]
    scen = scenario_problem(nominal, scenario_responses(loop, rods, nominal.omega))
    K = nominal.omega.size
    reference = CvxpyDesign(_with_bound_rows(scen, None))
    assert reference.bound_cone is not None and reference.bound_cone.args[0].size == 3 * K
    ref = reference.solve()
    assert ref.success, ref.verified.reason
    assert ref.max_abs_L == pytest.approx(nominal.settings.g, rel=1e-7)  # the bound is active
    design = CvxpyDesign(scen)
    assert design.bound_cone is not None and design.bound_cone.args[0].size == K
    for result in (design.solve(), clarabel_socp(scen).assemble(), solve(scen, "casadi")):
        assert result.success, (result.backend, result.verified.reason)
        assert result.objective == pytest.approx(ref.objective, abs=TOL), result.backend
        assert result.dual_bound is not None and result.dual_bound <= result.objective + 1e-9
        assert result.dual_bound <= ref.objective + 1e-8
        assert result.objective - result.dual_bound < 1e-5
