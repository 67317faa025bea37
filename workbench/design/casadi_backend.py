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
sweep over ``g`` or ``omega_r`` re-solves the built solver; so are the rows of
the grid, posed on a working set (see :class:`CasadiDesign`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import os
import sys
import time
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from ..core import defaults, interrupt
from ._interrupts import with_stop_on_interrupt
from .problem import DesignProblem
from .result import DesignResult, SolveReport
from .solvers import choose_solver

__all__ = ["CasadiDesign", "installed_solvers", "NLP_SOLVERS", "roomy_allocator"]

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


#: glibc's ``mallopt`` parameters (malloc.h) and the values :func:`roomy_allocator` sets.
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_MAX = -1, -2, -4
#: Freed memory kept by the process before it is given back to the system, in bytes.
ALLOCATOR_TRIM = 512 << 20
#: Memory the heap grows by beyond each request, in bytes.
ALLOCATOR_PAD = 64 << 20


@functools.cache
def roomy_allocator() -> bool:
    """Let glibc's allocator keep and reuse freed memory in this process (once; False if not glibc).

    IPOPT's MUMPS allocates and frees its factorization's workspace (tens of MB) at
    every iteration. With glibc's defaults each such block is a fresh memory mapping,
    zeroed page by page by the kernel: about 800k page faults and a fifth of the CPU
    time of a working set of the default 4x4 design. Served from a heap that is not
    trimmed (no mapping per block, up to :data:`ALLOCATOR_TRIM` kept), the same
    factorizations take 50k page faults; the arithmetic, and so every result, is
    the same to the last bit. The setting holds for the whole process (the
    environment variables ``MALLOC_MMAP_MAX_``, ``MALLOC_TRIM_THRESHOLD_`` and
    ``MALLOC_TOP_PAD_`` do the same from its start).
    """
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # pragma: no cover - not glibc (macOS, Windows, musl)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    done = [
        mallopt(_M_MMAP_MAX, 0),
        mallopt(_M_TRIM_THRESHOLD, ALLOCATOR_TRIM),
        mallopt(_M_TOP_PAD, ALLOCATOR_PAD),
    ]
    return all(done)


def installed_solvers() -> list[str]:
    """The solvers of this backend that are installed (found once, then remembered)."""
    return list(_installed())


#: Size of the first working set of the exchange: grid frequencies equally spaced in [0, pi].
EXCHANGE_INITIAL = 64
#: Rows of the NLP grow in steps of this many (each size is built once, when first needed).
EXCHANGE_STEP = 32
#: Excess (absolute) of ``|r_i|`` over gamma, or of ``|L|`` over g, for which a grid
#: frequency outside the working set joins it.
EXCHANGE_TOL = 1e-10
#: Most NLP solves of one exchange; if it has not converged then, the full grid is solved.
EXCHANGE_ROUNDS = 12
#: IPOPT options of a warm start from the previous round's (or sweep point's) solution.
_WARM_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_bound_frac": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_frac": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.mu_init": 1e-6,
}


class CasadiDesign:
    """The NLP of a design problem, built once and solved for any ``g``, ``omega_r``.

    IPOPT's cost per iteration grows with the number of constraints (two per
    grid frequency), while at the optimum only a few of them are active (the
    peaks of ``|Q (1 - P L)|`` and the band where ``|L| = g``). The NLP is
    therefore posed on a *working set* of grid frequencies, its rows being
    parameters of a fixed-size NLP (empty rows hold zeros and are never
    active): solve, measure the taps on the whole grid, add every frequency
    where a constraint is violated by more than :data:`EXCHANGE_TOL`, and
    solve again, warm-started, until none is. The last solution is then the
    optimum of the NLP on the whole grid (to that tolerance), and its
    multipliers (zero off the working set) give the certificate on the whole
    grid. A re-solve for another ``g`` or ``omega_r`` starts from the
    previous active set, solution and multipliers.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    solver : str, optional
        An installed CasADi NLP solver (default ``ipopt``).
    options : mapping, optional
        Extra options of ``casadi.nlpsol`` (merged over the defaults).
    exchange : bool
        Solve on a working set (default; IPOPT only, and grids of more than
        ``2 * EXCHANGE_INITIAL`` frequencies); ``False`` poses every grid
        frequency at once, as one NLP.
    warm_start : bool
        Start each round and each re-solve from the previous solution and
        multipliers (IPOPT only; default ``True``).
    """

    backend = "casadi"

    def __init__(
        self,
        problem: DesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
        exchange: bool = True,
        warm_start: bool = True,
    ) -> None:
        self.problem = problem
        self.solver = choose_solver(solver, defaults.DESIGN_CASADI_SOLVER, installed_solvers())
        st, d = problem.settings, problem.scalar_data
        self._K, self._n = problem.omega.size, d.n
        self._options = {
            "print_time": False,
            **_SOLVER_OPTIONS.get(self.solver, {}),
            **dict(options or {}),
        }
        self._warm_ok = warm_start and self.solver == "ipopt"
        # measured with IPOPT; the SQP method fails on some working sets, so it keeps the grid
        self._exchange = exchange and self.solver == "ipopt" and self._K > 2 * EXCHANGE_INITIAL
        self._initial = (
            np.unique(np.linspace(0, self._K - 1, EXCHANGE_INITIAL).round().astype(int))
            if self._exchange
            else np.arange(self._K)
        )
        self._solvers: dict[tuple[int, bool], ca.Function] = {}
        self._lbx = [-np.inf] * self._n + [0.0]
        self._ubx = [np.inf] * self._n + [st.gamma_max]
        if st.convergence_term:
            self._lbx += [0.0, -1.0, -1.0]
            self._ubx += [np.inf, 1.0, 1.0]
        self._last: dict[str, Any] | None = None  # the previous solve, for a warm start
        self.nlpsol = self._nlpsol(self._capacity(self._initial.size), warm=False)

    # -- the NLP on a working set of ``capacity`` rows ------------------------------------------

    def _capacity(self, size: int) -> int:
        """Rows of the NLP holding ``size`` frequencies (steps of :data:`EXCHANGE_STEP`, <= K)."""
        return min(self._K, max(self._initial.size, -(-size // EXCHANGE_STEP) * EXCHANGE_STEP))

    def _nlpsol(self, capacity: int, warm: bool) -> ca.Function:
        """The solver of the NLP with ``capacity`` rows per constraint kind (built once)."""
        key = (capacity, warm)
        if key in self._solvers:
            return self._solvers[key]
        st, n = self.problem.settings, self._n
        y = ca.MX.sym("y", n)
        gamma = ca.MX.sym("gamma")
        g = ca.MX.sym("g")
        b_r = ca.MX.sym("b_r", 2)
        a_r = ca.MX.sym("A_r", 2, n)
        b_re, b_im = ca.MX.sym("b_re", capacity), ca.MX.sym("b_im", capacity)
        a_re, a_im = ca.MX.sym("A_re", capacity, n), ca.MX.sym("A_im", capacity, n)
        params = [g, b_r, ca.vec(a_r), b_re, b_im, ca.vec(a_re), ca.vec(a_im)]
        re = b_re - ca.mtimes(a_re, y)
        im = b_im - ca.mtimes(a_im, y)
        x, cons, cost = [y, gamma], [re**2 + im**2 - gamma**2], gamma
        if st.bounded:
            f_re, f_im = ca.MX.sym("F_re", capacity, n), ca.MX.sym("F_im", capacity, n)
            params += [ca.vec(f_re), ca.vec(f_im)]
            lre, lim = ca.mtimes(f_re, y), ca.mtimes(f_im, y)
            # relative to g: IPOPT's tolerance then bounds |L| <= g (1 + tol) for any g
            cons.append((lre**2 + lim**2) / g**2 - 1.0)
        if st.convergence_term:
            t = ca.MX.sym("t")
            v = ca.MX.sym("v", 2)
            cons += [b_r - ca.mtimes(a_r, y) - t * v, ca.sumsqr(v) - 1.0]
            x += [t, v]
            cost = cost + t
        nlp = {"x": ca.vertcat(*x), "p": ca.vertcat(*params), "f": cost, "g": ca.vertcat(*cons)}
        opts = {**self._options, **(_WARM_OPTIONS if warm else {})}
        if self.solver == "ipopt":  # Ctrl-C stops IPOPT at the next iteration
            opts, stop = with_stop_on_interrupt(opts, nlp, f"ilc_design_{capacity}")
            self._stops = [*getattr(self, "_stops", []), stop]  # alive as long as the solver
        with _muted_stdout():
            solver = ca.nlpsol(f"ilc_design_{capacity}", self.solver, nlp, opts)  # type: ignore[arg-type]
        self._solvers[key] = solver
        return solver

    def _bounds_g(self, capacity: int) -> tuple[list[float], list[float]]:
        st = self.problem.settings
        rows = capacity * (2 if st.bounded else 1)
        lbg = [-np.inf] * rows + ([0.0, 0.0, -np.inf] if st.convergence_term else [])
        return lbg, [0.0] * len(lbg)

    def _params(
        self,
        capacity: int,
        work_h: np.ndarray,
        work_f: np.ndarray,
        g: float,
        b_r: np.ndarray,
        a_r: np.ndarray,
    ) -> np.ndarray:
        """The parameter vector: the rows of the working sets, zeros in the empty rows."""
        d, n = self.problem.scalar_data, self._n
        b = np.zeros((2, capacity))
        a = np.zeros((2, capacity, n))
        b[:, : work_h.size] = d.b[:, work_h]
        a[:, : work_h.size] = d.A[:, work_h]
        parts: list[np.ndarray] = [np.array([g]), b_r, a_r.ravel(order="F"), b[0], b[1]]
        parts += [a[0].ravel(order="F"), a[1].ravel(order="F")]
        if self.problem.settings.bounded:
            f = np.zeros((2, capacity, n))
            f[:, : work_f.size] = d.F[:, work_f]
            parts += [f[0].ravel(order="F"), f[1].ravel(order="F")]
        return np.concatenate(parts)

    # -- solving -----------------------------------------------------------------------------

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
        start = time.perf_counter()
        last = self._last
        if last is not None and self._exchange:
            work_h = np.union1d(self._initial, last["active_h"])
            work_f = np.union1d(self._initial, last["active_f"])
        else:
            work_h = work_f = self._initial
        x0 = None if last is None or not self._warm_ok else last["x"]
        lam_h = lam_f = None
        if x0 is not None:
            lam_h, lam_f = last["lam_h"], last["lam_f"]  # type: ignore[index]  # x0 came from it
        iterations, rounds = 0, 0
        while True:
            rounds += 1
            full = rounds > EXCHANGE_ROUNDS
            if full:  # the exchange did not settle: the whole grid at once
                work_h = work_f = np.arange(self._K)
            outcome = self._solve_on(work_h, work_f, g, b_r, a_r, x0, lam_h, lam_f)
            stats, sol, status, success = outcome
            iterations += _iterations(stats) or 0
            if not success and self._exchange and not full and "nfeasib" not in status:
                # a working set the solver fails on: the whole grid, cold, decides (an
                # infeasible working set, a relaxation, makes the whole grid infeasible too)
                rounds, x0 = EXCHANGE_ROUNDS, None
                continue
            if not success or full or not self._exchange:
                break
            xs = np.asarray(sol["x"]).ravel()
            y, gamma = xs[: self._n], float(xs[self._n])
            d = prob.scalar_data
            resid = np.hypot(*(d.b - np.einsum("cks,s->ck", d.A, y)))
            new_h = np.setdiff1d(np.flatnonzero(resid - gamma > EXCHANGE_TOL), work_h)
            new_f = np.empty(0, int)
            if st.bounded:
                absl = np.hypot(*np.einsum("cks,s->ck", d.F, y))
                new_f = np.setdiff1d(np.flatnonzero(absl - g > EXCHANGE_TOL * min(g, 1.0)), work_f)
            if new_h.size == 0 and new_f.size == 0:
                break
            lam = np.asarray(sol["lam_g"]).ravel()
            cap = self._capacity(max(work_h.size, work_f.size))
            lam_h = _by_index(work_h, lam[: work_h.size])
            lam_f = _by_index(work_f, lam[cap : cap + work_f.size]) if st.bounded else {}
            lam_h["conv"] = lam[cap * (2 if st.bounded else 1) :]
            x0 = {"x": xs, "lam_x": np.asarray(sol["lam_x"]).ravel()} if self._warm_ok else None
            work_h, work_f = np.union1d(work_h, new_h), np.union1d(work_f, new_f)
        seconds = time.perf_counter() - start
        infeasible = (not success) and "nfeasib" in status
        # whatever the status: the point, if any, is verified by DesignResult.assemble
        has_point = sol is not None and not infeasible
        report = SolveReport(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=has_point,
            infeasible=infeasible,
            iterations=iterations if stats else None,
            solve_seconds=seconds,
        )
        if not has_point:
            self._last = None
            return DesignResult.assemble(prob, report, g, omega_r)
        xs = np.asarray(sol["x"]).ravel()
        y = xs[: self._n]
        lam = np.asarray(sol["lam_g"]).ravel()
        z, w, z_r = self._multipliers(work_h, work_f, y, lam, g)
        result = DesignResult.assemble(
            prob,
            report,
            g,
            omega_r,
            coefficients=prob.data.T @ y,
            objective=float(np.asarray(sol["f"]).ravel()[0]),
            dual_bound=prob.dual_bound(z, w=w, z_r=z_r, g=g, omega_r=omega_r),
        )
        if result.success:  # only a verified point starts the next solve
            self._remember(work_h, work_f, xs, np.asarray(sol["lam_x"]).ravel(), lam)
        else:
            self._last = None
        return result

    def _solve_on(self, work_h, work_f, g, b_r, a_r, x0, lam_h, lam_f):  # noqa: ANN001, ANN202
        """One NLP solve on the working sets: ``(stats, solution, status, success)``."""
        st = self.problem.settings
        cap = self._capacity(max(work_h.size, work_f.size))
        warm = x0 is not None
        solver = self._nlpsol(cap, warm)
        lbg, ubg = self._bounds_g(cap)
        args = {
            "p": self._params(cap, work_h, work_f, g, b_r, a_r),
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": lbg,
            "ubg": ubg,
        }
        if warm:
            lam = np.zeros(len(lbg))
            lam[: work_h.size] = [lam_h.get(int(i), 0.0) for i in work_h]
            if st.bounded:
                lam[cap : cap + work_f.size] = [lam_f.get(int(i), 0.0) for i in work_f]
            conv = lam_h.get("conv")
            if st.convergence_term and conv is not None:
                lam[len(lbg) - 3 :] = conv
            args.update(x0=x0["x"], lam_x0=x0["lam_x"], lam_g0=lam)
        else:
            x0_cold = [0.0] * self._n + [st.gamma_max]
            if st.convergence_term:
                x0_cold += [max(float(np.linalg.norm(b_r)), 1e-3), 1.0, 0.0]
            args["x0"] = x0_cold
        try:
            with interrupt.deferred(), _muted_stdout():  # a signal is raised after the solve
                sol = solver(**args)
            stats = solver.stats()
            status = str(stats.get("return_status", "unknown"))
            success = bool(stats.get("success", False))
        except RuntimeError as exc:  # a solver that gives up by raising, not by a status
            sol, stats, success = None, {}, False
            status = "solver_error: " + str(exc).strip().splitlines()[-1]
        return stats, sol, status, success

    def _multipliers(self, work_h, work_f, y, lam, g):  # noqa: ANN001, ANN202
        """``z, w, z_r`` on the whole grid from the NLP multipliers (zero off the working set).

        The derivative of ``lam_i (|r_i|^2 - gamma^2)`` in ``y`` is that of
        ``z_i^T r_i`` with ``z_i = 2 lam_i r_i``; likewise ``w_i = 2 nu_i F_i y / g^2``
        (the bound on L is posed as ``|F_i y|^2 / g^2 - 1 <= 0``), and the multiplier
        of ``r - t v = 0`` is ``z_r`` itself.
        """
        st, d = self.problem.settings, self.problem.scalar_data
        cap = self._capacity(max(work_h.size, work_f.size))
        z = np.zeros((2, self._K))
        z[:, work_h] = 2.0 * lam[: work_h.size] * (d.b[:, work_h] - d.A[:, work_h] @ y)
        w = z_r = None
        offset = cap
        if st.bounded:
            w = np.zeros((2, self._K))
            w[:, work_f] = 2.0 * lam[cap : cap + work_f.size] * (d.F[:, work_f] @ y) / g**2
            offset = 2 * cap
        if st.convergence_term:
            z_r = lam[offset : offset + 2]
        return z, w, z_r

    def _remember(self, work_h, work_f, xs, lam_x, lam) -> None:  # noqa: ANN001
        """Keep the active rows and the solution for the next solve's start."""
        st = self.problem.settings
        cap = self._capacity(max(work_h.size, work_f.size))
        lh = lam[: work_h.size]
        lf = lam[cap : cap + work_f.size] if st.bounded else np.zeros(work_f.size)
        scale = max(
            float(np.abs(lam[: len(lam) - (3 if st.convergence_term else 0)]).max()), 1e-300
        )
        lam_h = _by_index(work_h, lh)
        lam_h["conv"] = lam[len(lam) - 3 :] if st.convergence_term else None
        self._last = {
            "active_h": work_h[np.abs(lh) > 1e-6 * scale],
            "active_f": work_f[np.abs(lf) > 1e-6 * scale],
            "x": {"x": xs, "lam_x": lam_x},
            "lam_h": lam_h,
            "lam_f": _by_index(work_f, lf),
        }


def _by_index(work: np.ndarray, lam: np.ndarray) -> dict:
    """Multipliers of the rows of a working set, by grid index."""
    return dict(zip(work.tolist(), np.asarray(lam, float).tolist(), strict=True))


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
