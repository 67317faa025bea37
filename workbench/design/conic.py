"""The design problem (38) handed to Clarabel directly as a cone program, assembled with numpy.

The same problems as the cvxpy backend's, in the same coordinates ``y``,
written out at once as Clarabel's cone program ``min c^T x`` subject to
``b - A x = s`` in the cones (cvxpy would compile a new problem for every
working set of the certification, which costs about as much as the solve; for
m channels it compiles each of thousands of matrix inequalities separately,
which took longer than the solve):

**One channel** (:func:`clarabel_socp`): second-order cones of dimension 3 for
``(gamma, b_i - A_i y)``, ``(g, F_i y)`` and ``(t, b_r - A_r y)``; Clarabel's
multipliers, negated, are those of :func:`workbench.design.dual.socp_bound`.
A working set may keep only some rows of either kind (``rows``).

**m channels** (:class:`ClarabelSdpDesign`): ``x = [y; gamma; t]``;
``gamma_max - gamma >= 0`` and ``gamma >= 0``; per grid frequency
``[[gamma I, E], [E^T, gamma I]]`` in the cone of positive semidefinite
``4m x 4m`` matrices (``E`` the real embedding of ``Q (I - P L)``), and
``[[g I, L], [L^T, g I]]`` for bounded methods on the rows that carry it
(:attr:`~workbench.design.problem.DesignProblem.bound_index`: a scenario
problem's nominal rows, not its further plants'); ``[[t I, E_r], [E_r^T, t I]]``
for the convergence term. Clarabel takes a symmetric matrix as the upper
triangle, column by column, with the off-diagonal entries scaled by ``sqrt 2``
(``svec``; then ``<svec X, svec Y> = tr(X Y)``). Only the off-diagonal block
depends on ``y`` and only the diagonal on ``gamma``; the sparse ``A`` is built
in one vectorised step. Clarabel's multipliers of the cones are the matrices
``Z_i, W_i, Z_r`` of :func:`workbench.design.dual.sdp_bound`.

Every result is verified and certified as every backend's is
(:meth:`workbench.design.result.DesignResult.assemble`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from ..core import defaults
from .problem import DesignProblem
from .result import DesignResult, SolveReport

__all__ = [
    "ClarabelSdpDesign",
    "SocpPoint",
    "clarabel_socp",
    "clarabel_solve",
    "svec_index",
    "smat",
    "EQUILIBRATE",
]

#: Whether Clarabel equilibrates the one-channel problems (see :func:`clarabel_socp`).
EQUILIBRATE = False


def _csc(m: np.ndarray) -> object:
    """A dense matrix as a CSC matrix of its nonzeros, built column by column directly."""
    import scipy.sparse as sp

    mt = m.T
    nz = mt != 0
    rows = np.nonzero(nz)[1]
    indptr = np.concatenate([[0], np.cumsum(nz.sum(axis=1))])
    return sp.csc_matrix((mt[nz], rows, indptr), shape=m.shape)


@dataclass(frozen=True)
class SocpPoint:
    """What Clarabel returned for a working set, before the taps are verified."""

    problem: DesignProblem
    report: SolveReport
    g: float
    omega_r: float
    taps: np.ndarray | None
    objective: float | None
    z: np.ndarray | None  # multipliers of the rows of DesignProblem.dual_bound (0 where absent)
    w: np.ndarray | None
    z_r: np.ndarray | None

    def assemble(self) -> DesignResult:
        """The result, its taps verified on the whole grid and certified by the multipliers."""
        if self.taps is None or self.z is None:
            return DesignResult.assemble(self.problem, self.report, self.g, self.omega_r)
        bound = self.problem.dual_bound(
            self.z, w=self.w, z_r=self.z_r, g=self.g, omega_r=self.omega_r
        )
        return DesignResult.assemble(
            self.problem,
            self.report,
            self.g,
            self.omega_r,
            coefficients=self.taps,
            objective=self.objective,
            dual_bound=bound,
        )


def clarabel_solve(
    problem: DesignProblem, options: dict[str, object] | None = None
) -> DesignResult:
    """Solve (38) on a (working-set) grid with Clarabel called on the cone program directly.

    The cone program is the one the cvxpy backend hands Clarabel, in the same
    coordinates ``y``, written out at once (:func:`clarabel_socp`); the result is
    verified and certified as every backend's is.
    """
    return clarabel_socp(problem, options).assemble()


def clarabel_socp(
    problem: DesignProblem,
    options: dict[str, object] | None = None,
    rows: tuple[np.ndarray, np.ndarray] | None = None,
) -> SocpPoint:
    """Clarabel on the cone program of (38) on the problem's grid, not yet verified.

    ``min gamma (+ t)`` subject to ``gamma_max - gamma >= 0``, ``(gamma, b_i - A_i y)``,
    ``(g, F_i y)`` and ``(t, b_r - A_r y)`` in second-order cones, in Clarabel's
    form ``s = b - A x`` in the cones. Clarabel's multipliers of the residual rows,
    negated, are the ``z_i, w_i, z_r`` of :meth:`DesignProblem.dual_bound`, which
    certifies the result.

    ``rows`` (two boolean masks over the grid) keeps only some of the constraints:
    ``|Q (1 - P L)| <= gamma`` where the first is true, ``|L| <= g`` where the second
    is (a working set needs the bound only where ``|L|`` comes near g, the residual
    only where it comes near gamma). The bound is posed only on the rows that carry
    it (:attr:`~workbench.design.problem.DesignProblem.bound_index`). Absent rows get
    zero multipliers, so the dual bound stays a bound for the problem with every
    constraint on the grid.

    Clarabel's equilibration is off (:data:`EQUILIBRATE`): in the coordinates ``y``
    the constraint matrix has orthonormal columns already, and scaling it only
    costs iterations (about a fifth here) and accuracy.
    """
    import clarabel
    import scipy.sparse as sp

    st, d = problem.settings, problem.scalar_data
    g, omega_r = problem.values()
    if st.convergence_term:
        b_r, a_r = problem.convergence_data(omega_r)
    K, n = problem.omega.size, d.n
    keep_r = np.ones(K, bool) if rows is None else np.asarray(rows[0], bool)
    keep_l = np.zeros(K, bool)  # |L| <= g where the problem carries it (F = 0 elsewhere)
    keep_l[problem.bound_index] = True
    if rows is not None:
        keep_l &= np.asarray(rows[1], bool)
    kr, kl = int(keep_r.sum()), int(keep_l.sum())
    cols = n + 1 + int(st.convergence_term)
    blocks_a, blocks_b = [np.zeros((1, cols))], [np.array([st.gamma_max])]
    blocks_a[0][0, n] = 1.0
    hinf = np.zeros((kr, 3, cols))
    hinf[:, 0, n] = -1.0
    hinf[:, 1, :n], hinf[:, 2, :n] = d.A[0][keep_r], d.A[1][keep_r]
    blocks_a.append(hinf.reshape(-1, cols))
    blocks_b.append(np.column_stack([np.zeros(kr), d.b[0][keep_r], d.b[1][keep_r]]).ravel())
    if kl:
        bound = np.zeros((kl, 3, cols))
        bound[:, 1, :n], bound[:, 2, :n] = -d.F[0][keep_l], -d.F[1][keep_l]
        blocks_a.append(bound.reshape(-1, cols))
        blocks_b.append(np.column_stack([np.full(kl, g), np.zeros((kl, 2))]).ravel())
    if st.convergence_term:
        conv = np.zeros((3, cols))
        conv[0, n + 1] = -1.0
        conv[1:, :n] = a_r
        blocks_a.append(conv)
        blocks_b.append(np.concatenate([[0.0], b_r]))
    cones = [clarabel.NonnegativeConeT(1)]
    cones += [clarabel.SecondOrderConeT(3)] * (kr + kl)
    cones += [clarabel.SecondOrderConeT(3)] if st.convergence_term else []
    c = np.zeros(cols)
    c[n:] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.equilibrate_enable = EQUILIBRATE
    for key, value in (options or {}).items():  # e.g. max_iter (tests of the success rule)
        setattr(settings, key, value)
    start = time.perf_counter()
    sol = clarabel.DefaultSolver(
        sp.csc_matrix((cols, cols)),
        c,
        _csc(np.vstack(blocks_a)),
        np.concatenate(blocks_b),
        cones,
        settings,
    ).solve()
    status = str(sol.status)
    # whatever the status (AlmostSolved, MaxIterations, ...): the point is verified by assemble
    infeasible = "Infeasible" in status
    success = not infeasible and len(sol.x) == cols and bool(np.all(np.isfinite(sol.x)))
    report = SolveReport(
        method=st.method,
        backend="clarabel",  # the SOCP handed to Clarabel directly, without cvxpy
        solver="CLARABEL",
        status=status,
        success=success,
        infeasible=infeasible,
        iterations=int(sol.iterations),
        solve_seconds=time.perf_counter() - start,
    )
    if not success:
        return SocpPoint(problem, report, g, omega_r, None, None, None, None, None)
    x, zs = np.asarray(sol.x), -np.asarray(sol.z)
    z = np.zeros((2, K))
    z[:, keep_r] = zs[1 : 1 + 3 * kr].reshape(kr, 3)[:, 1:].T
    w = None
    if st.bounded:
        w = np.zeros((2, K))
        w[:, keep_l] = zs[1 + 3 * kr : 1 + 3 * (kr + kl)].reshape(kl, 3)[:, 1:].T
    z_r = zs[-2:] if st.convergence_term else None
    taps = d.T @ x[:n]
    return SocpPoint(problem, report, g, omega_r, taps, float(sol.obj_val), z, w, z_r)


# -- m channels: the semidefinite program ---------------------------------------------------

#: Clarabel statuses whose point is handed on (and measured again on the grid).
SOLVED = ("Solved", "AlmostSolved")
#: Settings of the first attempt, then of those tried in turn after a numerical failure:
#: without Ruiz equilibration first (with it, Clarabel's default faer factorisation stopped
#: with NumericalError on the 400- and 1000-point grids at 10 taps; without it, it solved
#: them), then with it, then with the slower QDLDL factorisation.
ATTEMPTS: tuple[dict[str, object], ...] = (
    {"equilibrate_enable": False},
    {},
    {"direct_solve_method": "qdldl"},
)
#: A frequency whose multipliers' trace is above this fraction of the largest (of its kind:
#: error or bound on L) is in the support of the dual solution (``ClarabelSdpDesign.solve``),
#: tried in turn, the smallest support first, until the gap is within the tolerance (on the
#: 251-point final working set of the default design: 1e-2 kept 9.2e-8 in 1.2 s, 1e-4 6.6e-7
#: in 5 s; the whole working set stopped AlmostSolved at 1.64e-6).
SUPPORT_FRACTIONS = (1e-2, 1e-4)


@cache
def svec_index(n: int) -> np.ndarray:
    """``(n, n)`` row of each entry ``(i, j)`` in Clarabel's ``svec`` of an n x n matrix.

    The upper triangle column by column: ``(0,0), (0,1), (1,1), (0,2), ...``;
    symmetric (``[i, j]`` and ``[j, i]`` name the same row).
    """
    i, j = np.triu_indices(n)
    order = np.lexsort((i, j))  # column-major: by column j, then row i
    idx = np.empty((n, n), int)
    rows = np.arange(order.size)
    idx[i[order], j[order]] = rows
    idx[j[order], i[order]] = rows
    idx.setflags(write=False)
    return idx


def smat(z: np.ndarray, n: int) -> np.ndarray:
    """The symmetric matrices ``(..., n, n)`` of Clarabel's ``svec`` vectors ``(..., n(n+1)/2)``."""
    S = svec_index(n)
    Z = np.asarray(z)[..., S]
    off = ~np.eye(n, dtype=bool)
    Z[..., off] /= np.sqrt(2.0)
    return Z


def _embedding_pattern(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the real embedding ``[[X, -Y], [Y, X]]`` of a complex m x m matrix sits.

    Returns the svec rows of the ``4m x 4m`` matrix inequality holding its
    entries (the upper-right block), the index of each entry in the vector
    ``[Re E row by row, Im E row by row]`` (2 m^2), and its sign.
    """
    h = 2 * m
    i, j = np.divmod(np.arange(h * h), h)
    a, b = i % m, j % m
    same = (i < m) == (j < m)
    src = np.where(same, a * m + b, m * m + a * m + b)
    sign = np.where(same, 1.0, np.where(i < m, -1.0, 1.0))
    return svec_index(2 * h)[i, h + j], src, sign


class ClarabelSdpDesign:
    """The SDP of an m-channel design problem as Clarabel's cone program (module notes).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    options : mapping, optional
        Clarabel settings by name (e.g. ``max_iter``, ``direct_solve_method``).
    support : bool
        Re-solve on the support of the multipliers when the gap misses the
        tolerance (:meth:`solve`).
    """

    backend = "clarabel"
    solver = "CLARABEL"

    def __init__(
        self,
        problem: DesignProblem,
        options: Mapping[str, object] | None = None,
        support: bool = True,
    ) -> None:
        import clarabel
        import scipy.sparse as sp

        self.problem = problem
        self.options = dict(options or {})
        self.support = support
        self.support_bound: float | None = None
        start = time.perf_counter()
        st, m = problem.settings, problem.m
        K, n4, mm = problem.omega.size, 4 * m, m * m
        ne, nt = 2 * mm, n4 * (n4 + 1) // 2
        d = problem.matrix_data
        nx = d.n  # the coordinates y of the taps (x = T y)
        conv = st.convergence_term
        ig = nx  # gamma, then t, then the entries e_i of each block of inequalities
        self.nx, self.ig = nx, ig
        rows = [np.array([0, 1])]
        cols = [np.array([ig, ig])]
        vals = [np.array([1.0, -1.0])]
        bvec = [np.array([st.gamma_max, 0.0])]
        # each block of inequalities: the embedded matrix is e_i = const_i - coef_i y (the
        # real and imaginary parts of a complex m x m, row by row), its own variables tied
        # to y by equations: an entry of Q (I - P L) or of L depends on the coordinates of
        # one column of L only (DesignProblem.data), so the ties are sparse and every
        # inequality involves 2 m^2 + 1 variables, not all of y
        A = d.A.reshape(K, mm, nx)
        eye_c = np.r_[np.eye(m).ravel(), np.zeros(mm)]
        blocks: list[tuple[np.ndarray, np.ndarray, int | None, float]] = [
            (np.concatenate([A.real, A.imag], axis=1), problem.Q[:, None] * eye_c, ig, 0.0)
        ]
        self.bound_index = problem.bound_index  # F = 0 on the other rows
        if self.bound_index.size:
            F = d.F.reshape(K, mm, nx)[self.bound_index]
            coef_l = -np.concatenate([F.real, F.imag], axis=1)
            blocks.append((coef_l, np.zeros((F.shape[0], ne)), None, st.g))
        counts = [coef.shape[0] for coef, _, _, _ in blocks]
        at = np.cumsum([0, *counts]) * ne  # each block's first variable e_i, after ``first``
        first = nx + 1 + int(conv)
        ncol = first + int(at[-1])
        for j, (coef, const, _, _) in enumerate(blocks):
            nz = coef != 0
            ties = 2 + at[j] + np.arange(counts[j] * ne).reshape(counts[j], ne)
            rows += [ties.ravel(), np.broadcast_to(ties[:, :, None], coef.shape)[nz]]
            cols += [
                first + at[j] + np.arange(counts[j] * ne),
                np.broadcast_to(np.arange(nx), coef.shape)[nz],
            ]
            vals += [np.ones(counts[j] * ne), coef[nz]]
            bvec.append(const.ravel())
        cones = [clarabel.NonnegativeConeT(2), clarabel.ZeroConeT(int(at[-1]))]
        offset = 2 + int(at[-1])
        rows_off, src, sign = _embedding_pattern(m)
        diag = svec_index(n4)[np.arange(n4), np.arange(n4)]
        w = np.sqrt(2.0) * sign
        self._starts: list[int] = []  # first row of each block's cones
        for j, (_, _, scale_col, scale) in enumerate(blocks):
            k = counts[j]
            base = offset + nt * np.arange(k)
            rows.append((base[:, None] + rows_off[None, :]).ravel())
            cols.append((first + at[j] + ne * np.arange(k)[:, None] + src[None, :]).ravel())
            vals.append(np.tile(-w, k))
            b = np.zeros((k, nt))
            self._diagonal(b, base, diag, scale_col, scale, rows, cols, vals)
            bvec.append(b.ravel())
            cones += [clarabel.PSDTriangleConeT(n4)] * k
            self._starts.append(offset)
            offset += k * nt
        if conv:  # one inequality at omega_r, directly in y
            B_r, A_r = problem.convergence_data()
            a_r = A_r.reshape(mm, nx)
            coef = np.concatenate([a_r.real, a_r.imag])
            const = np.r_[B_r.real.ravel(), B_r.imag.ravel()]
            rows.append(np.repeat(offset + rows_off, nx))
            cols.append(np.tile(np.arange(nx), rows_off.size))
            vals.append((w[:, None] * coef[src]).ravel())
            b = np.zeros((1, nt))
            b[0, rows_off] = w * const[src]
            self._diagonal(b, np.array([offset]), diag, ig + 1, 0.0, rows, cols, vals)
            bvec.append(b.ravel())
            cones.append(clarabel.PSDTriangleConeT(n4))
            self._starts.append(offset)
            offset += nt
        self.nt, self.n4, self.K = nt, n4, K
        self.P = sp.csc_matrix((ncol, ncol))
        self.A = sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(offset, ncol),
        )
        self.b = np.concatenate(bvec)
        self.c = np.zeros(ncol)
        self.c[ig : ig + 1 + int(conv)] = 1.0
        self.cones = cones
        self.build_seconds = time.perf_counter() - start

    @staticmethod
    def _diagonal(b, base, diag, scale_col, scale, rows, cols, vals) -> None:  # noqa: ANN001
        """The diagonal ``s I`` of the inequalities at rows ``base``: a variable or a constant."""
        if scale_col is None:
            b[:, diag] = scale
            return
        on = (base[:, None] + diag[None, :]).ravel()
        rows.append(on)
        cols.append(np.full(on.size, scale_col))
        vals.append(np.full(on.size, -1.0))

    def settings(self, extra: Mapping[str, object] | None = None):  # noqa: ANN201
        """Clarabel's settings: quiet, then the options given, then ``extra``."""
        import clarabel

        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for key, value in {**self.options, **dict(extra or {})}.items():
            setattr(settings, key, value)
        return settings

    def _solver(self, settings):  # noqa: ANN001, ANN202 - clarabel objects
        import clarabel

        return clarabel.DefaultSolver(self.P, self.c, self.A, self.b, self.cones, settings)

    def solve(self) -> DesignResult:
        """Solve; the result's ``solve_seconds`` includes building the cone program.

        Without options of its own, the settings of :data:`ATTEMPTS` are tried in
        turn until one solves (the status of the last attempt is reported, the
        settings used are :attr:`attempt`).

        When the objective measured from the taps is further from the dual bound
        than :data:`workbench.core.defaults.DESIGN_VERIFY_TOL` (Clarabel stops
        ``AlmostSolved`` on the larger working sets at 10 taps, its multipliers
        accurate to ~1e-6), the problem is solved again on the frequencies in the
        support of the multipliers only (:data:`SUPPORT_FRACTIONS`): fewer
        constraints, so a relaxation whose dual bound is a rigorous lower bound
        of this problem too; the highest bound is reported (the best of the
        supports' as :attr:`support_bound`). The taps stay those of the whole grid.
        """
        st = self.problem.settings
        start = time.perf_counter()
        for attempt in ATTEMPTS if not self.options else ({},):
            sol = self._solver(self.settings(attempt)).solve()
            self.attempt = attempt
            if str(sol.status) in SOLVED:
                break
        status = str(sol.status)
        x = np.asarray(sol.x)
        success = status in SOLVED and x.size == self.c.size and bool(np.all(np.isfinite(x)))
        report = SolveReport(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=success,
            infeasible="Infeasible" in status,
            iterations=int(sol.iterations),
            solve_seconds=time.perf_counter() - start + self.build_seconds,
        )
        g, omega_r = self.problem.values()
        if not success:
            return DesignResult.assemble(self.problem, report, g, omega_r)
        z = np.asarray(sol.z)
        taps, gamma = self.problem.data.T @ x[: self.nx], float(x[self.ig])
        point = {"coefficients": taps, "gamma": gamma, "objective": float(sol.obj_val)}
        result = DesignResult.assemble(
            self.problem, report, g, omega_r, dual_bound=self._dual_bound(z), **point
        )
        gap, obj = result.gap, result.objective
        tol = defaults.DESIGN_VERIFY_TOL
        for fraction in SUPPORT_FRACTIONS if self.support else ():
            if obj is None or (gap is not None and gap <= tol * max(1.0, abs(obj))):
                break
            bound = self._support_solve(z, fraction)
            if bound is None or (result.dual_bound is not None and bound <= result.dual_bound):
                continue
            self.support_bound = bound
            report = replace(report, solve_seconds=time.perf_counter() - start + self.build_seconds)
            result = DesignResult.assemble(
                self.problem, report, g, omega_r, dual_bound=bound, **point
            )
            gap = result.gap
        return result

    def _support_solve(self, z: np.ndarray, fraction: float) -> float | None:
        """The dual bound of the problem on the support of the multipliers ``z`` (or None)."""
        Z, W, _ = self.multipliers(z)
        keep = np.zeros(self.K, bool)
        for M in (Z, W):
            if M is not None:
                tr = np.trace(M, axis1=1, axis2=2)
                keep |= tr > fraction * max(float(tr.max()), 0.0)
        if keep.all() or not keep.any():
            return None
        p = self.problem
        sub = p.on_rows(keep)  # a scenario problem's rows share frequencies
        res = ClarabelSdpDesign(sub, self.options, support=False).solve()
        return res.dual_bound if res.l is not None else None

    def multipliers(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(Z, W, Z_r)`` of :func:`~workbench.design.dual.sdp_bound` from Clarabel's ``z``."""
        st = self.problem.settings
        parts = []
        for start, count in zip(self._starts, self._counts(), strict=True):
            vec = z[start : start + count * self.nt].reshape(count, self.nt)
            parts.append(smat(vec, self.n4))
        Z = parts.pop(0)
        W = self.problem.bound_multipliers(parts.pop(0)) if self.bound_index.size else None
        Z_r = parts.pop(0)[0] if st.convergence_term else None
        return Z, W, Z_r

    def _counts(self) -> list[int]:
        """Cones of each block: the error's K, the bound's (its rows), the convergence term's."""
        st, kb = self.problem.settings, self.bound_index.size
        return [self.K] + ([kb] if kb else []) + ([1] if st.convergence_term else [])

    def _dual_bound(self, z: np.ndarray) -> float | None:
        Z, W, Z_r = self.multipliers(z)
        try:
            return self.problem.dual_bound(Z, w=W, z_r=Z_r)
        except np.linalg.LinAlgError:
            return None
