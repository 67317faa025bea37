"""Design problem (38) as a second-order cone program in cvxpy.

Every ``|.|`` of (38) is a three-dimensional second-order cone in the
well-conditioned coordinates ``y`` of :class:`~workbench.design.problem.GridData`.
``g``, ``omega_r`` (through the convergence row ``b_r - A_r y``) are cvxpy
Parameters, so a sweep re-solves the compiled problem without rebuilding it.
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Mapping

import cvxpy as cp
import numpy as np

from ..core import defaults
from .problem import DesignProblem
from .result import DesignResult, SolveReport
from .solvers import choose_solver

__all__ = ["CvxpyDesign", "installed_solvers"]

#: Solver options where a solver's defaults stop short of the common accuracy.
_SOLVER_OPTIONS: dict[str, dict[str, object]] = {
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 100_000},
}
_INFEASIBLE = (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)


@functools.cache
def _installed() -> tuple[str, ...]:
    """The installed cvxpy solvers for continuous second-order cone programs."""
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC

    out = []
    for name in cp.installed_solvers():
        solver = SOLVER_MAP_CONIC.get(name)
        if solver is None or solver.MIP_CAPABLE and name.endswith("_BB"):
            continue
        if cp.SOC in solver.SUPPORTED_CONSTRAINTS:
            out.append(name)
    return tuple(out)


def installed_solvers() -> list[str]:
    """The solvers of this backend that are installed (found once, then remembered)."""
    return list(_installed())


class CvxpyDesign:
    """The SOCP of a design problem, built once and solved for any ``g``, ``omega_r``.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    solver : str, optional
        An installed cvxpy SOCP solver (default ``CLARABEL``).
    options : mapping, optional
        Extra keyword options of the solver.
    """

    backend = "cvxpy"

    def __init__(
        self,
        problem: DesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
    ) -> None:
        self.problem = problem
        self.solver = choose_solver(solver, defaults.DESIGN_CVXPY_SOLVER, installed_solvers())
        self.options = {**_SOLVER_OPTIONS.get(self.solver, {}), **dict(options or {})}
        st, d = problem.settings, problem.data
        K = problem.omega.size
        self.y = cp.Variable(d.n, name="y")
        self.gamma = cp.Variable(name="gamma")
        ones = np.ones(K)
        resid = cp.vstack([d.b[0] - d.A[0] @ self.y, d.b[1] - d.A[1] @ self.y])
        self.hinf_cone = cp.SOC(self.gamma * ones, resid, axis=0)
        constraints = [self.hinf_cone, self.gamma <= st.gamma_max]
        cost = self.gamma
        self.g = cp.Parameter(nonneg=True, name="g", value=st.g)
        self.bound_cone = None
        if st.bounded:
            filt = cp.vstack([d.F[0] @ self.y, d.F[1] @ self.y])
            self.bound_cone = cp.SOC(self.g * ones, filt, axis=0)
            constraints.append(self.bound_cone)
        self.conv_cone = None
        self.b_r = cp.Parameter(2, name="b_r")
        self.a_r = cp.Parameter((2, d.n), name="A_r")
        if st.convergence_term:
            self.t = cp.Variable(name="t")
            self.conv_cone = cp.SOC(self.t, self.b_r - self.a_r @ self.y)
            constraints.append(self.conv_cone)
            cost = cost + self.t
        self.cvx = cp.Problem(cp.Minimize(cost), constraints)

    def solve(self, g: float | None = None, omega_r: float | None = None) -> DesignResult:
        """Solve for ``g`` and ``omega_r`` (default: the problem's settings).

        Parameters
        ----------
        g : float, optional
            Bound on ``|L|`` (> 0).
        omega_r : float, optional
            Frequency of the convergence term, in rad/sample, in ``[0, pi]``.

        Returns
        -------
        DesignResult
        """
        st = self.problem.settings
        g, omega_r = self.problem.values(g, omega_r)
        self.g.value = g
        self.b_r.value, self.a_r.value = self.problem.convergence_data(omega_r)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():  # an inaccurate solution shows in the status
                warnings.simplefilter("ignore", UserWarning)
                self.cvx.solve(solver=self.solver, **self.options)
            status = str(self.cvx.status)
        except cp.error.SolverError as exc:
            status = f"solver_error: {exc}".splitlines()[0]
        seconds = time.perf_counter() - start
        stats = self.cvx.solver_stats
        # whatever the status: the taps, if any, are verified by DesignResult.assemble
        has_point = not status.startswith("solver_error") and self.y.value is not None
        report = SolveReport(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=has_point,
            infeasible=status in _INFEASIBLE,
            iterations=None if stats is None or stats.num_iters is None else int(stats.num_iters),
            solve_seconds=seconds,
        )
        if not has_point or report.infeasible:
            return DesignResult.assemble(self.problem, report, g, omega_r)
        value = self.cvx.value
        return DesignResult.assemble(
            self.problem,
            report,
            g,
            omega_r,
            coefficients=self.problem.data.T @ self.y.value,
            objective=None if value is None else float(value),
            dual_bound=self._dual_bound(g, omega_r),
        )

    def _dual_bound(self, g: float, omega_r: float) -> float | None:
        """The certificate from the cone multipliers (cvxpy's sign: Lagrangian f - <z, x>)."""
        dual = self.hinf_cone.dual_value
        if dual is None or any(
            c is not None and c.dual_value is None for c in (self.bound_cone, self.conv_cone)
        ):
            return None
        w = None if self.bound_cone is None else -self.bound_cone.dual_value[1]
        z_r = None if self.conv_cone is None else -np.ravel(self.conv_cone.dual_value[1])
        return self.problem.dual_bound(-dual[1], w=w, z_r=z_r, g=g, omega_r=omega_r)
