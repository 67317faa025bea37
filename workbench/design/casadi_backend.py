"""Design problem (38) as a smooth nonlinear program in CasADi.

In the well-conditioned coordinates ``y`` of
:class:`~workbench.design.problem.GridData` the cones of the SOCP become
smooth constraints::

    |b_i - A_i y|^2 - gamma^2 <= 0,    0 <= gamma <= gamma_max,
    |F_i y|^2 - g^2 <= 0                                   (bounded methods),
    b_r - A_r y - t v = 0,  |v|^2 <= 1                     (proposed).

The convergence term ``t >= |b_r - A_r y|`` is written with a direction
``v`` instead of ``|r|^2 <= t^2``: at the optimum of design (iii) the residual
is zero, the apex of the cone, where the squared form loses its constraint
qualification and IPOPT stalls at ``t ~ 1e-4``; the bilinear form does not.
``g`` and the convergence row ``(b_r, A_r)`` are parameters of the NLP, so a
sweep over ``g`` or ``omega_r`` re-solves the built solver.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import time
from collections.abc import Mapping

import casadi as ca
import numpy as np

from .. import defaults
from ._solvers import choose_solver
from .problem import DesignProblem
from .result import DesignResult, SolveReport

__all__ = ["CasadiDesign", "installed_solvers", "NLP_SOLVERS"]

#: CasADi NLP solver plugins this backend can drive, where their plugin loads. (blocksqp needs
#: the HSL linear solvers and fatrop an optimal-control structure, so they are left out.)
NLP_SOLVERS = ("ipopt", "sqpmethod", "knitro", "snopt", "worhp")

#: Options of each solver: quiet, IPOPT's adaptive barrier (half the iterations), and the
#: SQP method with qpOASES (CasADi's own qrqp fails on these indefinite QPs; the SQP method
#: still stops early on design (iii), whose bilinear term it does not handle). qpOASES prints
#: its banner on the C stdout whatever the options, so the solver runs with stdout muted.
_SOLVER_OPTIONS: dict[str, dict[str, object]] = {
    "ipopt": {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-9,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.max_iter": 1000,
    },
    "sqpmethod": {
        "qpsol": "qpoases",
        "qpsol_options": {"printLevel": "none", "error_on_fail": False},
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "max_iter": 200,
        # the Lagrangian's Hessian is zero at the cold start (linear cost): without convexifying
        # it, the first QP is unbounded and the bounded design stops at once
        "convexify_strategy": "eigen-clip",
    },
}


@functools.cache
def _installed() -> tuple[str, ...]:
    """The CasADi NLP solver plugins that load on this machine."""
    out = []
    for name in NLP_SOLVERS:
        try:
            if ca.has_nlpsol(name):
                out.append(name)
        except RuntimeError:  # pragma: no cover - a plugin that fails to load
            continue
    return tuple(out)


def installed_solvers() -> list[str]:
    """The solvers of this backend that are installed (found once, then remembered)."""
    return list(_installed())


class CasadiDesign:
    """The NLP of a design problem, built once and solved for any ``g``, ``omega_r``.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    solver : str, optional
        An installed CasADi NLP solver (default ``ipopt``).
    options : mapping, optional
        Extra options of ``casadi.nlpsol`` (merged over the defaults).
    """

    backend = "casadi"

    def __init__(
        self,
        problem: DesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
    ) -> None:
        self.problem = problem
        self.solver = choose_solver(solver, defaults.DESIGN_CASADI_SOLVER, installed_solvers())
        st, d = problem.settings, problem.data
        K, n = problem.omega.size, d.n
        y = ca.MX.sym("y", n)
        gamma = ca.MX.sym("gamma")
        g = ca.MX.sym("g")
        b_r = ca.MX.sym("b_r", 2)
        a_r = ca.MX.sym("A_r", 2, n)
        re = ca.DM(d.b[0]) - ca.mtimes(ca.DM(d.A[0]), y)
        im = ca.DM(d.b[1]) - ca.mtimes(ca.DM(d.A[1]), y)
        x, cons, cost = [y, gamma], [re**2 + im**2 - gamma**2], gamma
        self._lbg = [-np.inf] * K
        if st.bounded:
            lre, lim = ca.mtimes(ca.DM(d.F[0]), y), ca.mtimes(ca.DM(d.F[1]), y)
            cons.append(lre**2 + lim**2 - g**2)
            self._lbg += [-np.inf] * K
        self._lbx = [-np.inf] * n + [0.0]
        self._ubx = [np.inf] * n + [st.gamma_max]
        if st.convergence_term:
            t = ca.MX.sym("t")
            v = ca.MX.sym("v", 2)
            cons += [b_r - ca.mtimes(a_r, y) - t * v, ca.sumsqr(v) - 1.0]
            self._lbg += [0.0, 0.0, -np.inf]
            x += [t, v]
            cost = cost + t
            self._lbx += [0.0, -1.0, -1.0]
            self._ubx += [np.inf, 1.0, 1.0]
        self._n, self._K = n, K
        nlp = {
            "x": ca.vertcat(*x),
            "p": ca.vertcat(g, b_r, ca.vec(a_r)),
            "f": cost,
            "g": ca.vertcat(*cons),
        }
        opts = {"print_time": False, **_SOLVER_OPTIONS.get(self.solver, {}), **dict(options or {})}
        with _muted_stdout():
            self.nlpsol = ca.nlpsol("ilc_design", self.solver, nlp, opts)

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
        prob, st = self.problem, self.problem.settings
        g, omega_r = prob.values(g, omega_r)
        b_r, a_r = prob.convergence_data(omega_r)
        p = np.concatenate([[g], b_r, a_r.ravel(order="F")])
        x0 = [0.0] * self._n + [st.gamma_max]
        if st.convergence_term:
            x0 += [max(float(np.linalg.norm(b_r)), 1e-3), 1.0, 0.0]
        start = time.perf_counter()
        try:
            with _muted_stdout():
                sol = self.nlpsol(x0=x0, p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=0.0)
            stats = self.nlpsol.stats()
            status = str(stats.get("return_status", "unknown"))
            success = bool(stats.get("success", False))
        except RuntimeError as exc:  # a solver that gives up by raising, not by a status
            stats, success = {}, False
            status = "solver_error: " + str(exc).strip().splitlines()[-1]
        seconds = time.perf_counter() - start
        report = SolveReport(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=success,
            infeasible=(not success) and "nfeasib" in status,
            iterations=_iterations(stats),
            solve_seconds=seconds,
        )
        if not success:
            return DesignResult.assemble(prob, report, g, omega_r)
        xs = np.asarray(sol["x"]).ravel()
        y = xs[: self._n]
        return DesignResult.assemble(
            prob,
            report,
            g,
            omega_r,
            coefficients=prob.data.T @ y,
            gamma=float(xs[self._n]),
            objective=float(sol["f"]),
            dual_bound=self._dual_bound(y, np.asarray(sol["lam_g"]).ravel(), g, omega_r),
        )

    def _dual_bound(self, y: np.ndarray, lam: np.ndarray, g: float, omega_r: float) -> float:
        """The certificate from the NLP multipliers (Lagrangian ``f + lam^T g``).

        The derivative of ``lam_i (|r_i|^2 - gamma^2)`` in ``y`` is that of
        ``z_i^T r_i`` with ``z_i = 2 lam_i r_i``; likewise ``w_i = 2 nu_i F_i y``,
        and the multiplier of ``r - t v = 0`` is ``z_r`` itself.
        """
        d, K = self.problem.data, self._K
        resid = d.b - np.einsum("cks,s->ck", d.A, y)
        z = 2.0 * lam[:K] * resid
        w = z_r = None
        offset = K
        if self.problem.settings.bounded:
            w = 2.0 * lam[K : 2 * K] * np.einsum("cks,s->ck", d.F, y)
            offset = 2 * K
        if self.problem.settings.convergence_term:
            z_r = lam[offset : offset + 2]
        return self.problem.dual_bound(z, w=w, z_r=z_r, g=g, omega_r=omega_r)


@contextlib.contextmanager
def _muted_stdout():
    """Send the C-level stdout to /dev/null (solver banners would spoil ``--json``)."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real file (pytest capture): nothing to do
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _iterations(stats: Mapping[str, object]) -> int | None:
    for key in ("iter_count", "iterations"):
        value = stats.get(key)
        if isinstance(value, int | np.integer):
            return int(value)
    return None
