"""Design problem (38) in cvxpy: a second-order cone program (one channel), an SDP (m).

One channel (:class:`CvxpyDesign`, the fast path): every ``|.|`` of (38) is a
three-dimensional second-order cone in the well-conditioned coordinates ``y``
of :class:`~workbench.design.problem.GridData`. ``g``, ``omega_r`` (through the
convergence row ``b_r - A_r y``) are cvxpy Parameters, so a sweep re-solves the
compiled problem without rebuilding it.

m channels (:class:`CvxpySdpDesign`): every ``sigma_max(.) <= t`` is a linear
matrix inequality on the real embedding (:func:`~workbench.design.dual.embed`),
solved by Clarabel or SCS; the multipliers give the same kind of rigorous lower
bound (:func:`~workbench.design.dual.sdp_bound`).
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Mapping
from typing import Any, cast

import cvxpy as cp
import numpy as np

from ..core import defaults
from .dual import embed
from .problem import DesignProblem
from .result import DesignResult, SolveReport
from .solvers import SDP_SOLVERS, choose_solver

__all__ = ["CvxpyDesign", "CvxpySdpDesign", "installed_solvers", "SDP_SOLVERS"]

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


def _report(
    method: str, backend: str, solver: str, status: str, success: bool, stats: Any, seconds: float
) -> SolveReport:
    """What a cvxpy solve reports (status, iterations, time in s), for both forms."""
    return SolveReport(
        method=method,
        backend=backend,
        solver=solver,
        status=status,
        success=success,
        infeasible=status in _INFEASIBLE,
        iterations=None if stats is None or stats.num_iters is None else int(stats.num_iters),
        solve_seconds=seconds,
    )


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
        st, d = problem.settings, problem.scalar_data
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
        on = problem.bound_index  # the rows that carry |L| <= g (a scenario problem's first)
        if on.size:
            filt = cp.vstack([d.F[0][on] @ self.y, d.F[1][on] @ self.y])
            self.bound_cone = cp.SOC(self.g * np.ones(on.size), filt, axis=0)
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
        report = _report(st.method, self.backend, self.solver, status, has_point, stats, seconds)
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
        w = None
        if self.bound_cone is not None:
            w = self.problem.bound_multipliers(-self.bound_cone.dual_value[1], axis=1)
        z_r = None if self.conv_cone is None else -np.ravel(self.conv_cone.dual_value[1])
        return self.problem.dual_bound(-dual[1], w=w, z_r=z_r, g=g, omega_r=omega_r)


class CvxpySdpDesign:
    """The SDP of an m-channel design problem (per-frequency LMIs on real embeddings).

    At every grid frequency the linear matrix inequality
    ``[[gamma I, E], [E^T, gamma I]] >= 0`` on the real embedding ``E``
    (2m x 2m) of ``Q (I - P L)``, the same for ``L`` with ``g`` (on the rows of
    :attr:`~workbench.design.problem.DesignProblem.bound_index`) and for the
    convergence term with ``t``. The direct cone program
    (:class:`workbench.design.conic.ClarabelSdpDesign`) is the same problem
    without cvxpy's compilation of one matrix inequality per frequency.

    Parameters
    ----------
    problem : DesignProblem
        The problem (m-channel form).
    solver : str, optional
        ``CLARABEL`` (default) or ``SCS``.
    options : mapping, optional
        Extra solver options.
    """

    backend = "cvxpy"

    def __init__(
        self,
        problem: DesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
    ) -> None:
        available = [s for s in SDP_SOLVERS if s in cp.installed_solvers()]
        self.solver = choose_solver(solver, defaults.DESIGN_CVXPY_SOLVER, available)
        extra = {"SCS": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 200_000}}
        self.options = {**extra.get(self.solver, {}), **dict(options or {})}
        self.problem = problem
        start = time.perf_counter()
        st, d, m = problem.settings, problem.matrix_data, problem.m
        h, r, K = 2 * m, d.n, problem.omega.size
        # x = [y; gamma; t]; every LMI is one affine map of x, reshaped: vec(M_i) = c_i + G_i x
        # (one product per frequency compiles far faster than a block matrix of expressions)
        conv = st.convergence_term
        nx = r + 1 + int(conv)
        self.x = cp.Variable(nx, name="x")
        self.y, self.gamma = self.x[:r], self.x[r]

        def lmi_maps(Rm: np.ndarray, c0: np.ndarray, scale_col: int | None, scale: float):
            """(c, G) of ``[[s I, X], [X^T, s I]]`` with ``vec(X) = c0 - Rm y`` (row-major)."""
            n = Rm.shape[0]
            G = np.zeros((n, 2 * h, 2 * h, nx))
            c = np.zeros((n, 2 * h, 2 * h))
            Rr = -Rm.reshape(n, h, h, r)
            G[:, :h, h:, :r] = Rr
            G[:, h:, :h, :r] = np.swapaxes(Rr, 1, 2)
            X0 = c0.reshape(n, h, h)
            c[:, :h, h:] = X0
            c[:, h:, :h] = np.swapaxes(X0, 1, 2)
            if scale_col is None:
                c[:, np.arange(2 * h), np.arange(2 * h)] = scale
            else:
                G[:, np.arange(2 * h), np.arange(2 * h), scale_col] = 1.0
            return c.reshape(n, -1), G.reshape(n, -1, nx)

        def lmis(c: np.ndarray, G: np.ndarray) -> list:
            return [
                cp.reshape(c[i] + G[i] @ self.x, (2 * h, 2 * h), order="C") >> 0
                for i in range(c.shape[0])
            ]

        R = embed(np.moveaxis(d.A, -1, 1)).transpose(0, 2, 3, 1).reshape(K, h * h, r)
        b = embed(problem.Q[:, None, None] * np.eye(m)).reshape(K, h * h)
        self.hinf_lmis = lmis(*lmi_maps(R, b, r, 0.0))
        constraints = [*self.hinf_lmis, self.gamma <= st.gamma_max, self.gamma >= 0]
        cost = self.gamma
        self.bound_lmis = []
        on = problem.bound_index  # elsewhere F = 0: the LMI would be g I >= 0
        if on.size:
            RF = embed(np.moveaxis(d.F[on], -1, 1)).transpose(0, 2, 3, 1).reshape(on.size, h * h, r)
            self.bound_lmis = lmis(*lmi_maps(-RF, np.zeros((on.size, h * h)), None, st.g))
            constraints += self.bound_lmis
        self.conv_lmi = None
        if conv:
            B_r, A_r = problem.convergence_data()
            Rr = embed(np.moveaxis(A_r, -1, 0)).transpose(1, 2, 0).reshape(1, h * h, r)
            self.conv_lmi = lmis(*lmi_maps(Rr, embed(B_r).reshape(1, -1), r + 1, 0.0))[0]
            constraints += [self.conv_lmi]
            cost = cost + self.x[r + 1]
        self.cvx = cp.Problem(cp.Minimize(cost), constraints)
        self.build_seconds = time.perf_counter() - start

    def solve(self) -> DesignResult:
        """Solve; the result's ``solve_seconds`` includes building the SDP."""
        st = self.problem.settings
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self.cvx.solve(solver=self.solver, **self.options)
            status = str(self.cvx.status)
        except cp.error.SolverError as exc:
            status = f"solver_error: {exc}".splitlines()[0]
        seconds = time.perf_counter() - start + self.build_seconds
        stats = self.cvx.solver_stats
        success = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.x.value is not None
        report = _report(st.method, self.backend, self.solver, status, success, stats, seconds)
        g, omega_r = self.problem.values()
        if not success:
            return DesignResult.assemble(self.problem, report, g, omega_r)
        value = cast(np.ndarray, self.x.value)  # set by a successful solve
        n = self.problem.data.n
        return DesignResult.assemble(
            self.problem,
            report,
            g,
            omega_r,
            coefficients=self.problem.data.T @ value[:n],
            gamma=float(value[n]),
            objective=None if self.cvx.value is None else float(self.cvx.value),
            dual_bound=self._dual_bound(),
        )

    def _dual_bound(self) -> float | None:
        Z = [c.dual_value for c in self.hinf_lmis]
        if any(z is None for z in Z):
            return None
        W = None
        if self.bound_lmis:
            W = self.problem.bound_multipliers(np.array([c.dual_value for c in self.bound_lmis]))
        Zr = None if self.conv_lmi is None else np.asarray(self.conv_lmi.dual_value)
        try:
            return self.problem.dual_bound(np.array(Z), w=W, z_r=Zr)
        except np.linalg.LinAlgError:
            return None
