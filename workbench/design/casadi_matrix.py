"""Design problem (38) of m channels as a smooth nonlinear program in CasADi (IPOPT).

``sigma_max(E_i) <= gamma`` is posed as ``gamma^2 I - E_i^H E_i = C_i C_i^H``
with a lower-triangular ``C_i`` (see :class:`CasadiMatrixDesign`). IPOPT's
multipliers of the linear ties of ``E_i`` to the taps are, up to one factor,
the off-diagonal blocks of the SDP's multipliers; completed and corrected they
give the same kind of rigorous lower bound (:meth:`CasadiMatrixDesign._dual_bound`).
The one-channel problem's NLP is :class:`workbench.design.casadi_backend.CasadiDesign`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import defaults
from .casadi_backend import _WARM_OPTIONS, roomy_allocator
from .dual import embed
from .problem import DesignProblem, sigma_max
from .result import DesignResult, SolveReport
from .solvers import choose_solver

__all__ = ["CasadiMatrixDesign", "WarmStart"]


def _herm_parts(Xr, Xi, m: int) -> list:  # noqa: ANN001 - CasADi symbols
    """The m^2 independent real entries of a Hermitian matrix ``Xr + j Xi``."""
    out = []
    for a in range(m):
        for c in range(a + 1):
            out.append(Xr[a, c])
            if c < a:
                out.append(Xi[a, c])
    return out


def _cholesky(ca, v, m: int):  # noqa: ANN001, ANN202 - CasADi symbols
    """A lower-triangular complex ``C = Cr + j Ci`` with real diagonal from m^2 entries of v.

    ``v`` holds the diagonal (m), then the real and the imaginary parts of the
    entries below it, row by row.
    """
    low = m * (m - 1) // 2
    Cr, Ci = ca.SX.zeros(m, m), ca.SX.zeros(m, m)
    k = 0
    for a in range(m):
        Cr[a, a] = v[a]
        for c in range(a):
            Cr[a, c], Ci[a, c] = v[m + k], v[m + low + k]
            k += 1
    return Cr, Ci


def _gram_gap(ca, Xr, Xi, Cr, Ci, scale, m: int) -> list:  # noqa: ANN001 - CasADi symbols
    """Entries of ``scale^2 I - X^H X - C C^H`` (Hermitian; zero means sigma_max(X) <= scale)."""
    Gr = ca.mtimes(Xr.T, Xr) + ca.mtimes(Xi.T, Xi)
    Gi = ca.mtimes(Xr.T, Xi) - ca.mtimes(Xi.T, Xr)
    Hr = ca.mtimes(Cr, Cr.T) + ca.mtimes(Ci, Ci.T)
    Hi = ca.mtimes(Ci, Cr.T) - ca.mtimes(Cr, Ci.T)
    return _herm_parts(scale**2 * ca.SX.eye(m) - Gr - Hr, -Gi - Hi, m)


def _start_factor(X: np.ndarray, scale: float) -> np.ndarray:
    """Start values of the factor entries for ``scale^2 I - X^H X`` (rows of X: (K, 2 m^2)).

    ``X`` holds the real then the imaginary parts (row-major); the factor of the
    positive part of the gap (plus 1e-10 I) in the layout of :func:`_cholesky`.
    """
    K, two = X.shape
    m = int(round(np.sqrt(two // 2)))
    Xc = (X[:, : m * m] + 1j * X[:, m * m :]).reshape(K, m, m)
    H = scale**2 * np.eye(m) - np.conj(np.swapaxes(Xc, 1, 2)) @ Xc
    lam, U = np.linalg.eigh(H)
    H = (U * np.maximum(lam, 0)[:, None, :]) @ np.conj(np.swapaxes(U, 1, 2)) + 1e-10 * np.eye(m)
    C = np.linalg.cholesky(H)
    low = np.tril_indices(m, -1)
    return np.hstack(
        [
            np.real(np.diagonal(C, axis1=1, axis2=2)),
            C[:, low[0], low[1]].real,
            C[:, low[0], low[1]].imag,
        ]
    )


def _g_rows(counts: list[int], mm: int) -> np.ndarray:
    """Rows of the constraints by block (the residual's K, then the bound's, one per row
    that carries it): its 2 m^2 ties, then its m^2 Gram equations; ``(sum counts, 3 m^2)``."""
    out, at = [], 0
    for k in counts:
        i = np.arange(k)[:, None]
        ties = at + i * 2 * mm + np.arange(2 * mm)[None, :]
        gram = at + 2 * mm * k + i * mm + np.arange(mm)[None, :]
        out.append(np.hstack([ties, gram]))
        at += 3 * mm * k
    return np.vstack(out)


def _match(old: np.ndarray, new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(dst, src)``: the positions in ``new`` of the frequencies found in ``old`` and theirs
    there (to 1e-12 rad/sample)."""
    if old.size == 0 or new.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    order = np.argsort(old, kind="stable")
    pos = order[np.clip(np.searchsorted(old[order], new), 0, old.size - 1)]
    hit = np.abs(old[pos] - new) <= 1e-12
    return np.flatnonzero(hit), pos[hit]


_IPOPT = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-10,
    # the monotone barrier: 57 iterations against the adaptive one's 299 (3 taps, 40 points)
    "ipopt.mu_strategy": "monotone",
    # no MUMPS scaling: its automatic choice cost most of the time (45 s against 4-9 s for
    # the first working set of the default design, 32 points, 10 taps; same iterations)
    "ipopt.mumps_scaling": 0,
    "ipopt.max_iter": 3000,
}


#: IPOPT's options for a start from a previous working set's solution and multipliers: the
#: point is not pushed into the interior, the barrier restarts at 1e-3 (the second round of the
#: default 4x4 design: 181 iterations against 258 from its taps alone; 412 with mu_init 1e-6).
_WARM_IPOPT = {**_WARM_OPTIONS, "ipopt.mu_init": 1e-3}

#: IPOPT's option for a start from taps (``y0``: the previous working set's, in the
#: certification): the barrier starts at 1e-5 instead of 0.1, since the taps are near the
#: optimum already (the second working set of the default 4x4 design, 56 frequencies: 48
#: iterations against 134, the same optimum to 1e-16).
_START_IPOPT = {"ipopt.mu_init": 1e-5}


@dataclass(frozen=True)
class WarmStart:
    """A solved NLP's point and multipliers, by frequency, to start another working set from.

    Parameters
    ----------
    omega : numpy.ndarray
        The frequencies of the solved working set, in rad/sample.
    taps : numpy.ndarray
        Its taps (the coordinates y differ between working sets; the taps do not).
    gamma : float
        Its gamma.
    blocks, lam_x_blocks : numpy.ndarray
        Per block (the residual's K, then the bound's, one per row of ``bound``):
        its variables and their bound multipliers, shape ``(blocks, 3 m^2)``.
    lam_g_blocks : numpy.ndarray
        Per block: the multipliers of its ties and its Gram equations, ``(blocks, 3 m^2)``.
    extra, lam_x_extra, lam_g_extra : numpy.ndarray
        The convergence term's variables and multipliers (empty without it).
    lam_gamma : float
        The multiplier of gamma's bounds.
    bound : numpy.ndarray
        The rows of ``omega`` that carry the bound on L (its
        :attr:`~workbench.design.problem.DesignProblem.bound_index`).
    """

    omega: np.ndarray
    taps: np.ndarray
    gamma: float
    blocks: np.ndarray
    lam_x_blocks: np.ndarray
    lam_g_blocks: np.ndarray
    extra: np.ndarray
    lam_x_extra: np.ndarray
    lam_g_extra: np.ndarray
    lam_gamma: float
    bound: np.ndarray


class CasadiMatrixDesign:
    """The smooth NLP of an m-channel design problem, solved by IPOPT.

    ``sigma_max(E_i) <= gamma`` holds exactly when ``gamma^2 I - E_i^H E_i``
    has a Cholesky factor: a lower-triangular ``C_i`` with a non-negative real
    diagonal and ``gamma^2 I - E_i^H E_i = C_i C_i^H`` (m^2 real polynomial
    equations in m^2 real unknowns per frequency). ``E_i`` (and ``L_i / g`` on
    the rows that carry the bound,
    :attr:`~workbench.design.problem.DesignProblem.bound_index`) are variables
    tied to y by linear equations, so every nonlinear constraint involves the
    few variables of one frequency and the Hessian is sparse.
    The convergence term is ``E_r = t V`` with ``I - V^H V = C_r C_r^H``.

    Parameters
    ----------
    problem : DesignProblem
        The problem (m-channel form).
    solver : str, optional
        ``ipopt`` (the only NLP solver this backend drives).
    options : mapping, optional
        Extra IPOPT options (``ipopt.*``).
    y0 : numpy.ndarray, optional
        Starting point in the coordinates y (default zero: L = 0).
    warm : WarmStart, optional
        A solved working set (:attr:`warm`) to start from: its point and
        multipliers at the frequencies both share, its taps (``y0`` is then
        ignored) and gamma, with IPOPT's warm-start options.
    """

    backend = "casadi"

    def __init__(
        self,
        problem: DesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
        y0: np.ndarray | None = None,
        warm: WarmStart | None = None,
    ) -> None:
        import casadi as ca
        import scipy.sparse

        self.solver = choose_solver(solver, defaults.DESIGN_CASADI_SOLVER, ["ipopt"])
        self.problem = problem
        start_opts = _WARM_IPOPT if warm else _START_IPOPT if y0 is not None else {}
        self.options = {**_IPOPT, **start_opts, **dict(options or {})}
        roomy_allocator()  # MUMPS's workspace reused, not mapped anew at every iteration
        self.warm: WarmStart | None = None  # set by a successful solve
        start = time.perf_counter()
        st, d, m = problem.settings, problem.matrix_data, problem.m
        r, K = d.n, problem.omega.size
        n_blk = 3 * m * m  # per frequency: Re E, Im E (row-major), the Cholesky factor
        # one frequency's nonlinear equations, as a function of its own variables only
        zs = ca.SX.sym("z", n_blk)
        sc = ca.SX.sym("scale")
        Xr_s = ca.reshape(zs[: m * m], m, m).T
        Xi_s = ca.reshape(zs[m * m : 2 * m * m], m, m).T
        Cr, Ci = _cholesky(ca, zs[2 * m * m :], m)
        row = ca.Function(
            "mimo_row",
            [zs, sc],
            [ca.vertcat(*_gram_gap(ca, Xr_s, Xi_s, Cr, Ci, sc, m))],
            ["z", "scale"],
            ["gap"],
        )
        # the bound on L only on the rows that carry it (elsewhere F = 0: g I >= 0)
        bound = problem.bound_index
        counts = [K, bound.size] if bound.size else [K]
        blocks = sum(counts)
        extra = 1 + 2 * m * m + m * m if st.convergence_term else 0
        X = ca.MX.sym("x", r + 1 + blocks * n_blk + extra)
        yx, gx = X[:r], X[r]
        Zb = ca.reshape(X[r + 1 : r + 1 + blocks * n_blk], n_blk, blocks)
        if warm is not None:
            y0 = np.linalg.lstsq(problem.data.T, warm.taps.ravel(), rcond=None)[0]
        start_y = np.zeros(r) if y0 is None else np.asarray(y0, float)
        chol_lb = np.r_[np.zeros(m), np.full(m * m - m, -np.inf)]

        def tie(Mr: np.ndarray, Mi: np.ndarray, const: np.ndarray, cols: slice):  # noqa: ANN202
            """Linear ties X_i = const_i - M_i y of the blocks ``cols``, the map of the Gram
            equations over as many blocks, the start values."""
            k = Mr.shape[0]
            M = np.concatenate([Mr, Mi], axis=1).reshape(k * 2 * m * m, r)
            c = np.concatenate([const.real.reshape(k, -1), const.imag.reshape(k, -1)], axis=1)
            # sparse: an entry depends on the coordinates of its column of L only
            tie_map = ca.DM(scipy.sparse.csc_matrix(M))
            lin = ca.vec(Zb[: 2 * m * m, cols]) - (ca.DM(c.ravel()) - ca.mtimes(tie_map, yx))
            return lin, row.map(k, "serial"), (c.ravel() - M @ start_y).reshape(k, 2 * m * m)

        eye = np.eye(m)
        A = d.A.reshape(K, m * m, r)
        Qi = problem.Q[:, None, None] * eye[None] + 0j
        lin_e, mapped, e0 = tie(A.real, A.imag, Qi, slice(0, K))
        cons = [lin_e, ca.vec(mapped(Zb[:, :K], gx))]
        g0 = float(
            min(
                st.gamma_max,
                sigma_max((e0[:, : m * m] + 1j * e0[:, m * m :]).reshape(K, m, m)).max() * 1.001
                + 1e-9,
            )
        )
        z0 = [np.hstack([e0, _start_factor(e0, g0)])]
        if bound.size:
            F = d.F.reshape(K, m * m, r)[bound] / st.g
            zero = np.zeros((bound.size, m, m), complex)
            lin_l, mapped_l, l0 = tie(-F.real, -F.imag, zero, slice(K, blocks))
            cons += [lin_l, ca.vec(mapped_l(Zb[:, K:], 1.0))]
            z0.append(np.hstack([l0, _start_factor(l0, 1.0)]))
        lbx = (
            [-np.inf] * r
            + [0.0]
            + list(np.tile(np.r_[np.full(2 * m * m, -np.inf), chol_lb], blocks))
        )
        ubx = [np.inf] * r + [st.gamma_max] + [np.inf] * (blocks * n_blk)
        x0 = [*start_y, g0, *np.concatenate(z0).ravel()]
        cost = gx
        if st.convergence_term:
            B_r, A_r = problem.convergence_data()
            off = r + 1 + blocks * n_blk
            t = X[off]
            zr = X[off + 1 : off + 1 + n_blk]
            Ar = A_r.reshape(m * m, r)
            Er = ca.DM(np.r_[B_r.real.ravel(), B_r.imag.ravel()]) - ca.mtimes(
                ca.DM(np.vstack([Ar.real, Ar.imag])), yx
            )
            cons += [Er - t * zr[: 2 * m * m], row(zr, 1.0)]
            lbx += [0.0] + [-np.inf] * (2 * m * m) + list(chol_lb)
            ubx += [np.inf] * (1 + n_blk)
            er0 = (
                np.r_[B_r.real.ravel(), B_r.imag.ravel()] - np.vstack([Ar.real, Ar.imag]) @ start_y
            )
            ec = (er0[: m * m] + 1j * er0[m * m :]).reshape(1, m, m)
            t0 = float(sigma_max(ec)[0]) * 1.001 + 1e-6
            v0 = er0 / t0
            x0 += [t0, *v0, *_start_factor(v0[None, :], 1.0)[0]]
            cost = cost + t
        G = ca.vertcat(*cons)
        nlp = {"x": X, "f": cost, "g": G}
        # casadi's stubs accept only SX in the problem dict, MX is the documented other kind
        self._solver = ca.nlpsol("mimo_design", "ipopt", nlp, self.options)  # type: ignore[arg-type]
        zeros = [0.0] * int(G.numel())
        self._args: dict[str, Any] = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=zeros, ubg=zeros)
        self.r, self._blocks, self._bound = r, blocks, bound
        self._rows = _g_rows(counts, m * m)
        if warm is not None:
            self._args.update(self._warm_args(warm, np.asarray(x0, float), len(zeros)))
        self.build_seconds = time.perf_counter() - start

    def solve(self) -> DesignResult:
        """Solve with IPOPT; ``solve_seconds`` includes building the NLP."""
        st = self.problem.settings
        start = time.perf_counter()
        sol = self._solver(**self._args)
        stats = self._solver.stats()
        seconds = time.perf_counter() - start + self.build_seconds
        status = str(stats.get("return_status", "unknown"))
        ok = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
        xs = np.asarray(sol["x"]).ravel()
        self.y_opt = xs[: self.r]
        taps, gamma = self.problem.data.T @ xs[: self.r], float(xs[self.r])
        ok = ok and bool(np.all(np.isfinite(xs)))
        if ok and self.problem.evaluate(taps, gamma=gamma).violation > 1e-6 * max(st.g, 1.0):
            ok, status = False, status + " (violates the grid)"
        report = SolveReport(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=ok,
            infeasible=status == "Infeasible_Problem_Detected",
            iterations=int(stats.get("iter_count", 0)),
            solve_seconds=seconds,
        )
        g, omega_r = self.problem.values()
        if not ok:  # no point: IPOPT failed, or its point breaks (38) on the grid
            return DesignResult.assemble(self.problem, report, g, omega_r)
        lam_g = np.asarray(sol["lam_g"]).ravel()
        self.warm = self._warm_point(taps, xs, np.asarray(sol["lam_x"]).ravel(), lam_g)
        bound = self._dual_bound(lam_g)
        objective = float(np.asarray(sol["f"]).ravel()[0])
        return DesignResult.assemble(
            self.problem, report, g, omega_r, taps, gamma, objective, bound
        )

    def _warm_args(self, warm: WarmStart, x0: np.ndarray, n_g: int) -> dict[str, np.ndarray]:
        """``x0, lam_x0, lam_g0`` from ``warm`` at the shared frequencies (x0 elsewhere)."""
        omega, K, r, blocks = self.problem.omega, self.problem.omega.size, self.r, self._blocks
        dst, src = _match(warm.omega, omega)  # the residual's blocks, then the bound's
        dst_l, src_l = _match(warm.omega[warm.bound], omega[self._bound])
        dst = np.concatenate([dst, K + dst_l])
        src = np.concatenate([src, warm.omega.size + src_l])
        lam_x, lam_g = np.zeros_like(x0), np.zeros(n_g)
        end = r + 1 + warm.blocks.shape[1] * blocks
        x0[r], lam_x[r] = warm.gamma, warm.lam_gamma
        x0[r + 1 : end].reshape(blocks, -1)[dst] = warm.blocks[src]
        lam_x[r + 1 : end].reshape(blocks, -1)[dst] = warm.lam_x_blocks[src]
        lam_g[self._rows[dst]] = warm.lam_g_blocks[src]
        x0[end:], lam_x[end:] = warm.extra, warm.lam_x_extra
        lam_g[self._rows.size :] = warm.lam_g_extra
        return {"x0": x0, "lam_x0": lam_x, "lam_g0": lam_g}

    def _warm_point(
        self, taps: np.ndarray, xs: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray
    ) -> WarmStart:
        """This solve's point and multipliers by block, for the next working set."""
        r, blocks = self.r, self._blocks
        end = r + 1 + 3 * self.problem.m**2 * blocks
        return WarmStart(
            omega=self.problem.omega.copy(),
            taps=np.asarray(taps, float).copy(),
            gamma=float(xs[r]),
            blocks=xs[r + 1 : end].reshape(blocks, -1).copy(),
            lam_x_blocks=lam_x[r + 1 : end].reshape(blocks, -1).copy(),
            lam_g_blocks=lam_g[self._rows],
            extra=xs[end:].copy(),
            lam_x_extra=lam_x[end:].copy(),
            lam_g_extra=lam_g[self._rows.size :].copy(),
            lam_gamma=float(lam_x[r]),
            bound=self._bound.copy(),
        )

    def _dual_bound(self, lam: np.ndarray) -> float | None:
        """A rigorous lower bound from IPOPT's multipliers of the linear ties.

        The multiplier ``lambda_i`` of the tie ``e_i = b_i - A_i y`` (the real and
        imaginary parts of ``Q (I - P L)``) is, up to one positive factor, the
        off-diagonal block ``Z_i12 = embed(Lambda_i)`` of the SDP's multiplier
        (both make the Lagrangian independent of y); the bound ties (on ``L / g``)
        and the convergence tie give ``W_i12`` and ``Z_r12`` alike. Each block is
        completed to the positive semidefinite matrix of least trace
        (``[[U S U^T, B], [B^T, V S V^T]]`` for ``B = U S V^T``), the factor set
        by ``sum_i tr Z_i = 1`` (the SDP's condition on gamma), both signs tried,
        and :func:`~workbench.design.dual.sdp_bound` makes the point exactly dual
        feasible and evaluates it: the larger of the two bounds is valid.
        """
        p, st, m = self.problem, self.problem.settings, self.problem.m
        mm = m * m
        parts, at = [], 0
        for k in (p.omega.size, self._bound.size):  # the residual's blocks, the bound's
            parts.append(lam[at : at + k * 2 * mm].reshape(k, 2 * mm))
            at += k * 3 * mm  # the ties, then the Gram equations
        lam_r = lam[at : at + 2 * mm].reshape(1, 2 * mm) if st.convergence_term else None
        scale_l = 1.0 / st.g  # the bound ties are on L / g

        def complete(v: np.ndarray) -> np.ndarray:
            B = embed((v[:, :mm] + 1j * v[:, mm:]).reshape(-1, m, m))
            U, S, Vt = np.linalg.svd(B)
            top = (U * S[:, None, :]) @ np.swapaxes(U, 1, 2)
            bottom = (np.swapaxes(Vt, 1, 2) * S[:, None, :]) @ Vt
            return np.block([[top, B], [np.swapaxes(B, 1, 2), bottom]])

        Z0 = complete(parts[0])
        trace = float(np.trace(Z0, axis1=1, axis2=2).sum())
        if not np.isfinite(trace) or trace <= 0:
            return None
        best = None
        for sign in (1.0, -1.0):
            f = sign / trace
            Z = complete(f * parts[0])
            W = p.bound_multipliers(complete(f * scale_l * parts[1])) if parts[1].size else None
            # the convergence tie is E_r - t V = b_r - A_r y - t V: y enters with the other sign
            Z_r = complete(-f * lam_r)[0] if lam_r is not None else None
            try:
                value = p.dual_bound(Z, w=W, z_r=Z_r)
            except np.linalg.LinAlgError:
                continue
            if np.isfinite(value) and (best is None or value > best):
                best = float(value)
        return best
