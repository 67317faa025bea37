"""Two ways to solve the MIMO design problem, one result type, and the dense certification.

``cvxpy`` (:class:`MimoCvxpyDesign`)
    A semidefinite program: at every grid frequency the linear matrix
    inequality ``[[gamma I, E], [E^T, gamma I]] >= 0`` on the real embedding
    ``E`` (2m x 2m) of ``Q (I - P L)``, the same for ``L`` with ``g`` and for
    the convergence term with ``t``; solved by Clarabel (default) or SCS. With
    Clarabel the same SDP is by default handed to it as one cone program
    assembled with numpy (:class:`~workbench.mimo.conic.MimoClarabelDesign`,
    reported as backend ``clarabel``): cvxpy compiles every matrix inequality
    on its own, which took longer than the solve. The multipliers give a
    rigorous lower bound (:meth:`~workbench.mimo.problem.MimoDesignProblem.dual_bound`).
``casadi`` (:class:`MimoCasadiDesign`)
    A smooth NLP solved by IPOPT: ``sigma_max(E_i) <= gamma`` as
    ``gamma^2 I - E_i^H E_i = C_i C_i^H`` with a lower-triangular ``C_i``
    (see the class). IPOPT's multipliers of the linear ties of ``E_i`` to the
    taps are, up to one factor, the off-diagonal blocks of the SDP's
    multipliers; completed and corrected they give the same kind of rigorous
    lower bound (:meth:`MimoCasadiDesign._dual_bound`).

:func:`certify_mimo` solves either on a working set of a dense grid and adds
the local maxima of the violation until none is left, as
:func:`workbench.design.certify_dense` does for m = 1 (with its choice of
peaks and neighbours). :func:`decentralised` designs one SISO filter (38) per
diagonal channel and measures the diagonal L on the coupled plant, on the
design grid and (:class:`DenseFigures`) on a dense grid and over all
frequencies.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive
from ..design.certify import local_maxima
from ..design.result import JSON_KEYS as DESIGN_JSON_KEYS
from ..design.result import Verification, _verify
from ..design.solvers import choose_solver
from .problem import MimoDesignProblem, embed

__all__ = [
    "BACKENDS",
    "JSON_KEYS",
    "MimoDesignResult",
    "MimoCvxpyDesign",
    "MimoCasadiDesign",
    "MimoCertificate",
    "Decentralised",
    "DenseFigures",
    "solve_mimo",
    "certify_mimo",
    "decentralised",
    "sigma_over",
]

#: The two ways to solve the MIMO problem.
BACKENDS = ("cvxpy", "casadi")
#: cvxpy solvers with semidefinite cones this backend offers.
SDP_SOLVERS = ("CLARABEL", "SCS")

#: Keys of :meth:`MimoDesignResult.as_dict`: the ``workbench design --json`` keys
#: (:data:`workbench.design.result.JSON_KEYS`), then the MIMO figures.
JSON_KEYS = DESIGN_JSON_KEYS + ("channels", "powers", "spectral_radius", "violation", "grid")


@dataclass(frozen=True)
class MimoDesignResult:
    """A solved (or failed) MIMO design, the same for both backends.

    Metrics are measured again on the problem's grid from the taps.

    Parameters
    ----------
    method, backend, solver, status : str
        As for :class:`workbench.design.DesignResult`.
    success, infeasible : bool
        Whether the solver reports a solution / an infeasible problem.
    l : numpy.ndarray or None
        Taps ``(len(powers), m, m)``: ``l[k]`` is the matrix of ``q^powers[k]``.
    hinf : float or None
        Largest singular value of ``Q (I - P L)`` over the grid.
    max_abs_L : float or None
        Largest singular value of L over the grid.
    convergence_at_omega_r : float or None
        Largest singular value of ``Q (I - P L)`` at omega_r.
    spectral_radius : float or None
        Largest spectral radius of ``Q (I - P L)`` over the grid.
    objective : float or None
        Cost of the solution, measured (gamma + the convergence term).
    iterations : int or None
        Solver iterations.
    solve_seconds : float
        Wall time of build and solve, s.
    dual_bound : float or None
        A rigorous lower bound on the optimum (cvxpy), or None.
    violation : float or None
        Largest violation of a constraint on the grid.
    g, omega_r : float
        Values solved for.
    channels : int
        m.
    powers : tuple of int
        Powers of q in L.
    grid : int
        Number of grid frequencies.
    verification : Verification or None
        The success rule of ``workbench design`` applied to the taps (:attr:`verified`).
    hinf_exact : float or None
        ``sup sigma_max(Q (I - P L))`` over all frequencies
        (:meth:`MimoDesignProblem.hinf_exact`), where computed (the final design).
    """

    method: str
    backend: str
    solver: str
    status: str
    success: bool
    infeasible: bool
    l: np.ndarray | None  # noqa: E741 - the paper's name
    hinf: float | None
    max_abs_L: float | None
    convergence_at_omega_r: float | None
    spectral_radius: float | None
    objective: float | None
    iterations: int | None
    solve_seconds: float
    dual_bound: float | None
    violation: float | None
    g: float
    omega_r: float
    channels: int
    powers: tuple[int, ...] = field(default_factory=tuple)
    grid: int = 0
    verification: Verification | None = None
    hinf_exact: float | None = None

    @classmethod
    def assemble(
        cls,
        problem: MimoDesignProblem,
        head: dict,
        x: np.ndarray | None,
        gamma: float | None = None,
        dual_bound: float | None = None,
    ) -> MimoDesignResult:
        """The result of one solver call, its taps (vector x) measured on the problem's grid."""
        g, omega_r = problem.values()
        base: dict[str, Any] = dict(
            head,
            g=g,
            omega_r=omega_r,
            channels=problem.m,
            powers=tuple(int(k) for k in problem.powers),
            grid=int(problem.omega.size),
        )
        if not head["success"] or x is None or not np.all(np.isfinite(x)):
            base["success"] = False
            none: dict[str, Any] = dict.fromkeys(
                ("l", "hinf", "max_abs_L", "convergence_at_omega_r", "spectral_radius")
            )
            failed = Verification.failed("no taps to verify")
            return cls(
                objective=None,
                dual_bound=None,
                violation=None,
                verification=failed,
                **none,
                **base,
            )
        taps = problem.taps_array(x)
        ev = problem.evaluate(taps, gamma=gamma)
        verification = _verify(problem, ev, g, gamma, dual_bound)  # type: ignore[arg-type]
        objective = ev.hinf + (
            ev.convergence_at_omega_r if problem.settings.convergence_term else 0
        )
        return cls(
            l=taps,
            hinf=ev.hinf,
            max_abs_L=ev.max_abs_L,
            convergence_at_omega_r=ev.convergence_at_omega_r,
            spectral_radius=ev.spectral_radius,
            objective=float(objective),
            dual_bound=dual_bound,
            violation=ev.violation,
            verification=verification,
            **base,
        )

    @property
    def gap(self) -> float | None:
        """``objective - dual_bound``, where a bound exists."""
        if self.objective is None or self.dual_bound is None:
            return None
        return self.objective - self.dual_bound

    @property
    def verified(self) -> dict[str, object]:
        """The success rule of ``workbench design`` applied to these taps.

        :class:`workbench.design.result.Verification` as plain values: the
        objective and the largest violation of a constraint, measured from the
        taps on the grid, and the gap to the dual bound (both backends give
        one), each within :data:`workbench.core.defaults.DESIGN_VERIFY_TOL`.
        """
        v = self.verification or Verification.failed("not verified")
        return v.as_dict()

    def as_dict(self) -> dict[str, object]:
        """The result under :data:`JSON_KEYS` (lists and floats, None as null)."""
        out = {key: getattr(self, key) for key in JSON_KEYS}
        out["l"] = None if self.l is None else np.asarray(self.l).tolist()
        out["powers"] = list(self.powers)
        return out


# -- cvxpy: the semidefinite program ----------------------------------------------------------


class MimoCvxpyDesign:
    """The SDP of a MIMO design problem (per-frequency LMIs on real embeddings).

    Parameters
    ----------
    problem : MimoDesignProblem
        The problem.
    solver : str, optional
        ``CLARABEL`` (default) or ``SCS``.
    options : mapping, optional
        Extra solver options.
    """

    backend = "cvxpy"

    def __init__(
        self,
        problem: MimoDesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
    ) -> None:
        import cvxpy as cp

        available = [s for s in SDP_SOLVERS if s in cp.installed_solvers()]
        self.solver = choose_solver(solver, defaults.DESIGN_CVXPY_SOLVER, available)
        extra = {"SCS": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 200_000}}
        self.options = {**extra.get(self.solver, {}), **dict(options or {})}
        self.problem = problem
        start = time.perf_counter()
        st, d, m = problem.settings, problem.data, problem.m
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
        if st.bounded:
            RF = embed(np.moveaxis(d.F, -1, 1)).transpose(0, 2, 3, 1).reshape(K, h * h, r)
            self.bound_lmis = lmis(*lmi_maps(-RF, np.zeros((K, h * h)), None, st.g))
            constraints += self.bound_lmis
        self.conv_lmi = None
        if conv:
            B_r, A_r = problem.convergence_map()
            Rr = embed(np.moveaxis(A_r, -1, 0)).transpose(1, 2, 0).reshape(1, h * h, r)
            self.conv_lmi = lmis(*lmi_maps(Rr, embed(B_r).reshape(1, -1), r + 1, 0.0))[0]
            constraints += [self.conv_lmi]
            cost = cost + self.x[r + 1]
        self.cvx = cp.Problem(cp.Minimize(cost), constraints)
        self.build_seconds = time.perf_counter() - start

    def solve(self) -> MimoDesignResult:
        """Solve; the result's ``solve_seconds`` includes building the SDP."""
        import cvxpy as cp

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
        head = dict(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=success,
            infeasible=status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE),
            iterations=None if stats is None or stats.num_iters is None else int(stats.num_iters),
            solve_seconds=seconds,
        )
        if not success:
            return MimoDesignResult.assemble(self.problem, head, None)
        value = cast(np.ndarray, self.x.value)  # set by a successful solve
        x = self.problem.data.T @ value[: self.problem.data.n]
        return MimoDesignResult.assemble(
            self.problem, head, x, float(value[self.problem.data.n]), self._dual_bound()
        )

    def _dual_bound(self) -> float | None:
        Z = [c.dual_value for c in self.hinf_lmis]
        if any(z is None for z in Z):
            return None
        W = np.array([c.dual_value for c in self.bound_lmis]) if self.bound_lmis else None
        Zr = None if self.conv_lmi is None else np.asarray(self.conv_lmi.dual_value)
        try:
            return self.problem.dual_bound(np.array(Z), W=W, Z_r=Zr)
        except np.linalg.LinAlgError:
            return None


# -- CasADi: the smooth NLP -------------------------------------------------------------------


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


class MimoCasadiDesign:
    """The smooth NLP of a MIMO design problem, solved by IPOPT.

    ``sigma_max(E_i) <= gamma`` holds exactly when ``gamma^2 I - E_i^H E_i``
    has a Cholesky factor: a lower-triangular ``C_i`` with a non-negative real
    diagonal and ``gamma^2 I - E_i^H E_i = C_i C_i^H`` (m^2 real polynomial
    equations in m^2 real unknowns per frequency). ``E_i`` (and ``L_i / g``)
    are variables tied to y by linear equations, so every nonlinear constraint
    involves the few variables of one frequency and the Hessian is sparse.
    The convergence term is ``E_r = t V`` with ``I - V^H V = C_r C_r^H``.

    Parameters
    ----------
    problem : MimoDesignProblem
        The problem.
    solver : str, optional
        ``ipopt`` (the only NLP solver this backend drives).
    options : mapping, optional
        Extra IPOPT options (``ipopt.*``).
    y0 : numpy.ndarray, optional
        Starting point in the coordinates y (default zero: L = 0).
    """

    backend = "casadi"

    def __init__(
        self,
        problem: MimoDesignProblem,
        solver: str | None = None,
        options: Mapping[str, object] | None = None,
        y0: np.ndarray | None = None,
    ) -> None:
        import casadi as ca
        import scipy.sparse

        self.solver = choose_solver(solver, defaults.DESIGN_CASADI_SOLVER, ["ipopt"])
        self.problem, self.options = problem, {**_IPOPT, **dict(options or {})}
        start = time.perf_counter()
        st, d, m = problem.settings, problem.data, problem.m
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
        blocks = K * (2 if st.bounded else 1)
        extra = 1 + 2 * m * m + m * m if st.convergence_term else 0
        X = ca.MX.sym("x", r + 1 + blocks * n_blk + extra)
        yx, gx = X[:r], X[r]
        Zb = ca.reshape(X[r + 1 : r + 1 + blocks * n_blk], n_blk, blocks)
        mapped = row.map(K, "serial")
        start_y = np.zeros(r) if y0 is None else np.asarray(y0, float)
        chol_lb = np.r_[np.zeros(m), np.full(m * m - m, -np.inf)]

        def tie(Mr: np.ndarray, Mi: np.ndarray, const: np.ndarray, cols: slice):  # noqa: ANN202
            """Linear ties X_i = const_i - M_i y of the blocks ``cols``; their start values."""
            M = np.concatenate([Mr, Mi], axis=1).reshape(K * 2 * m * m, r)
            c = np.concatenate([const.real.reshape(K, -1), const.imag.reshape(K, -1)], axis=1)
            # sparse: an entry depends on the coordinates of its column of L only
            tie_map = ca.DM(scipy.sparse.csc_matrix(M))
            lin = ca.vec(Zb[: 2 * m * m, cols]) - (ca.DM(c.ravel()) - ca.mtimes(tie_map, yx))
            return lin, (c.ravel() - M @ start_y).reshape(K, 2 * m * m)

        eye = np.eye(m)
        A = d.A.reshape(K, m * m, r)
        Qi = problem.Q[:, None, None] * eye[None] + 0j
        lin_e, e0 = tie(A.real, A.imag, Qi, slice(0, K))
        cons = [lin_e, ca.vec(mapped(Zb[:, :K], gx))]
        g0 = float(
            min(
                st.gamma_max,
                sigma_over((e0[:, : m * m] + 1j * e0[:, m * m :]).reshape(K, m, m)).max() * 1.001
                + 1e-9,
            )
        )
        z0 = [np.hstack([e0, _start_factor(e0, g0)])]
        if st.bounded:
            F = d.F.reshape(K, m * m, r) / st.g
            lin_l, l0 = tie(-F.real, -F.imag, np.zeros((K, m, m), complex), slice(K, 2 * K))
            cons += [lin_l, ca.vec(mapped(Zb[:, K:], 1.0))]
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
            B_r, A_r = problem.convergence_map()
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
            t0 = float(sigma_over(ec)[0]) * 1.001 + 1e-6
            v0 = er0 / t0
            x0 += [t0, *v0, *_start_factor(v0[None, :], 1.0)[0]]
            cost = cost + t
        G = ca.vertcat(*cons)
        nlp = {"x": X, "f": cost, "g": G}
        # casadi's stubs accept only SX in the problem dict, MX is the documented other kind
        self._solver = ca.nlpsol("mimo_design", "ipopt", nlp, self.options)  # type: ignore[arg-type]
        zeros = [0.0] * int(G.numel())
        self._args = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=zeros, ubg=zeros)
        self.r = r
        self.build_seconds = time.perf_counter() - start

    def solve(self) -> MimoDesignResult:
        """Solve with IPOPT; ``solve_seconds`` includes building the NLP."""
        st = self.problem.settings
        start = time.perf_counter()
        sol = self._solver(**self._args)
        stats = self._solver.stats()
        seconds = time.perf_counter() - start + self.build_seconds
        status = str(stats.get("return_status", "unknown"))
        ok = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
        xs = np.asarray(sol["x"]).ravel()
        head = dict(
            method=st.method,
            backend=self.backend,
            solver=self.solver,
            status=status,
            success=ok,
            infeasible=status == "Infeasible_Problem_Detected",
            iterations=int(stats.get("iter_count", 0)),
            solve_seconds=seconds,
        )
        self.y_opt = xs[: self.r]
        bound = None
        if ok and np.all(np.isfinite(xs)):
            bound = self._dual_bound(np.asarray(sol["lam_g"]).ravel())
        res = MimoDesignResult.assemble(
            self.problem, head, self.problem.data.T @ xs[: self.r], float(xs[self.r]), bound
        )
        if res.success and res.violation is not None and res.violation > 1e-6 * max(st.g, 1.0):
            fields = {**vars(res), "success": False, "status": status + " (violates the grid)"}
            res = MimoDesignResult(**fields)
        return res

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
        and :meth:`MimoDesignProblem.dual_bound` makes the point exactly dual
        feasible and evaluates it: the larger of the two bounds is valid.
        """
        p, st, m = self.problem, self.problem.settings, self.problem.m
        K, mm = p.omega.size, m * m
        parts, at = [], 0
        for _ in range(2 if st.bounded else 1):
            parts.append(lam[at : at + K * 2 * mm].reshape(K, 2 * mm))
            at += K * 3 * mm  # the ties, then the Gram equations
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
            W = complete(f * scale_l * parts[1]) if st.bounded else None
            # the convergence tie is E_r - t V = b_r - A_r y - t V: y enters with the other sign
            Z_r = complete(-f * lam_r)[0] if lam_r is not None else None
            try:
                value = p.dual_bound(Z, W=W, Z_r=Z_r)
            except np.linalg.LinAlgError:
                continue
            if np.isfinite(value) and (best is None or value > best):
                best = float(value)
        return best


def build_mimo(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
    direct: bool = True,
):  # noqa: ANN201 - one of the designs
    """The backend's formulation of ``problem`` (``.solve()`` solves it).

    With the cvxpy backend and Clarabel (the default) and ``direct``, the SDP
    is handed to Clarabel as a cone program assembled at once
    (:class:`~workbench.mimo.conic.MimoClarabelDesign`, backend ``clarabel``):
    the same problem, without cvxpy's compilation of one matrix inequality
    per frequency (which takes longer than the solve on 1000 frequencies).
    """
    if backend == "cvxpy":
        chosen = (solver or defaults.DESIGN_CVXPY_SOLVER).upper()
        if direct and chosen == "CLARABEL":
            from .conic import MimoClarabelDesign

            return MimoClarabelDesign(problem, options)
        return MimoCvxpyDesign(problem, solver, options)
    if backend == "casadi":
        return MimoCasadiDesign(problem, solver, options)
    raise OptionError("backend", "one of " + ", ".join(BACKENDS), backend)


def solve_mimo(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
    start: np.ndarray | None = None,
    direct: bool = True,
) -> MimoDesignResult:
    """Solve the MIMO problem on its whole grid with one backend.

    ``start`` (taps) is the NLP's starting point (the previous working set's
    solution); the SDP needs none. ``direct``: see :func:`build_mimo`.
    """
    if backend == "casadi":
        y0 = None
        if start is not None:
            T = problem.data.T
            y0 = np.linalg.lstsq(T, np.asarray(start, float).ravel(), rcond=None)[0]
        return MimoCasadiDesign(problem, solver, options, y0=y0).solve()
    return build_mimo(problem, backend, solver, options, direct).solve()


# -- dense certification by a working set -----------------------------------------------------


def sigma_over(M: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix of a stack (K, m, m)."""
    if M.shape[-1] == 1:
        return np.abs(M[:, 0, 0])
    return np.sqrt(np.maximum(np.linalg.eigvalsh(np.conj(np.swapaxes(M, -1, -2)) @ M)[:, -1], 0))


@dataclass(frozen=True)
class MimoCertificate:
    """A MIMO design certified on a dense grid.

    Parameters
    ----------
    result : MimoDesignResult
        The last working-set solve.
    frequencies, working_set, rounds : int
        Dense grid size, final working-set size, number of solves.
    l : numpy.ndarray or None
        The certified taps (scaled into ``sigma_max(L) <= g`` on the dense grid if needed).
    hinf, max_abs_L, spectral_radius : float or None
        Largest singular value of ``Q (I - P L)``, of L, and the largest
        spectral radius of ``Q (I - P L)``, over the dense grid.
    lower_bound, upper_bound : float or None
        Bracket of the dense-grid optimum (dual bound of the last working set;
        measured cost of the certified taps).
    seconds : float
        Wall time, s.
    converged : bool
        Whether the working set stopped growing.
    hinf_exact : float or None
        ``sup sigma_max(Q (I - P L))`` of the certified taps over all frequencies
        (:meth:`MimoDesignProblem.hinf_exact`; None without a realisation of P_wy).
    """

    result: MimoDesignResult
    frequencies: int
    working_set: int
    rounds: int
    l: np.ndarray | None  # noqa: E741
    hinf: float | None
    max_abs_L: float | None
    spectral_radius: float | None
    lower_bound: float | None
    upper_bound: float | None
    seconds: float
    converged: bool
    hinf_exact: float | None = None

    @property
    def success(self) -> bool:
        """Whether the working set converged to a design feasible on the dense grid."""
        return self.result.success and self.converged and self.l is not None

    def as_dict(self) -> dict[str, object]:
        """Plain values (the taps as nested lists)."""
        return {
            "frequencies": self.frequencies,
            "working_set": self.working_set,
            "rounds": self.rounds,
            "hinf": self.hinf,
            "max_abs_L": self.max_abs_L,
            "spectral_radius": self.spectral_radius,
            "lower_bound": self.lower_bound,
            "upper_bound": self.upper_bound,
            "seconds": self.seconds,
            "converged": self.converged,
            "success": self.success,
            "hinf_exact": self.hinf_exact,
        }


def certify_mimo(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    initial: int = 32,
    tol: float = 1e-9,
    max_rounds: int = 30,
    direct: bool = True,
    exact: bool = True,
) -> MimoCertificate:
    """Solve the MIMO problem on a dense grid by a working set of its frequencies.

    Parameters
    ----------
    problem : MimoDesignProblem
        The problem (its settings; its grid is replaced by the dense one).
    backend, solver : str
        As for :func:`solve_mimo`.
    frequencies : int
        Dense grid size in ``[0, pi]`` (>= 2); the problem's own grid size
        gives the working-set solution of the problem itself.
    initial : int
        First working set, equally spaced (>= 2).
    tol : float
        Violation below which a frequency is not added.
    max_rounds : int
        Most solves.
    direct : bool
        Hand each working set's SDP to Clarabel directly (see :func:`build_mimo`).
    exact : bool
        Also compute ``hinf_exact`` of the certified taps.

    Returns
    -------
    MimoCertificate
    """
    start = time.perf_counter()
    frequencies = check_int("frequencies", frequencies, 2)
    initial = min(check_int("initial", initial, 2), frequencies)
    tol = check_positive("tol", tol)
    max_rounds = check_int("max_rounds", max_rounds, 1)
    st = problem.settings
    omega = np.linspace(0.0, np.pi, frequencies)
    P = np.asarray(problem.pwy(omega), complex).reshape(frequencies, problem.m, problem.m)
    Q = problem.qfilter.response(omega)
    phi = problem.basis(omega)
    eye = np.eye(problem.m)
    work = set(np.linspace(0, frequencies - 1, initial).round().astype(int).tolist())
    spread = max(frequencies // (2 * initial), 1)
    rounds, result, converged = 0, None, False
    L: np.ndarray | None = None
    E: np.ndarray | None = None
    while rounds < max_rounds:
        rounds += 1
        idx = np.array(sorted(work))
        sub = problem.on_frequencies(omega[idx], P[idx])
        start_taps: np.ndarray | None = None if result is None or not result.success else result.l
        result = solve_mimo(sub, backend, solver, start=start_taps, direct=direct)
        if not result.success:
            break
        L = np.einsum("ik,kab->iab", phi, cast(np.ndarray, result.l))  # success: taps set
        E = Q[:, None, None] * (eye - P @ L)
        excess = sigma_over(E) - result.hinf
        new = local_maxima(excess - tol, spread)
        if st.bounded:
            new |= local_maxima(sigma_over(L) - st.g - tol, spread)
        new -= work
        if not new:
            converged = True
            break
        work |= new
    seconds = time.perf_counter() - start
    assert result is not None  # max_rounds >= 1: the loop ran at least once
    if not result.success or L is None or E is None:
        none: dict[str, Any] = dict.fromkeys(
            ("l", "hinf", "max_abs_L", "spectral_radius", "lower_bound", "upper_bound")
        )
        return MimoCertificate(
            result, frequencies, len(work), rounds, seconds=seconds, converged=False, **none
        )  # type: ignore[arg-type]
    taps = np.asarray(result.l)
    sl = sigma_over(L)
    if st.bounded and sl.max() > st.g:
        scale = st.g / sl.max()
        taps, L, sl = taps * scale, L * scale, sl * scale
        E = Q[:, None, None] * (eye - P @ L)
    se = sigma_over(E)
    rho = float(np.abs(np.linalg.eigvals(E)).max())
    hinf = float(se.max())
    conv = 0.0
    if st.convergence_term:
        conv = float(sigma_over(sub.error_map(taps, np.array([st.omega_r])))[0])
    upper = hinf + conv if hinf <= st.gamma_max else None
    norm = problem.hinf_exact(taps) if exact else None
    return MimoCertificate(
        result=result,
        frequencies=frequencies,
        working_set=len(work),
        rounds=rounds,
        l=taps,
        hinf=hinf,
        max_abs_L=float(sl.max()),
        spectral_radius=rho,
        lower_bound=result.dual_bound,
        upper_bound=upper,
        seconds=time.perf_counter() - start,
        converged=converged,
        hinf_exact=None if norm is None else float(norm.value),
    )


# -- the decentralised baseline ------------------------------------------------------------------


@dataclass(frozen=True)
class Decentralised:
    """Four (m) SISO designs of (38), one per diagonal channel, on the coupled plant.

    Parameters
    ----------
    channel_results : tuple of workbench.design.DesignResult
        The SISO design of each diagonal channel ``P_jj`` (coupling ignored).
    l : numpy.ndarray
        The diagonal L as MIMO taps ``(len(powers), m, m)``.
    hinf_channels : tuple of float
        Each SISO design's ``max |Q (1 - P_jj L_j)|`` on its own channel.
    hinf : float
        Largest singular value of ``Q (I - P L)`` on the coupled plant, over the grid.
    spectral_radius : float
        Largest spectral radius of ``Q (I - P L)`` on the coupled plant, over the grid.
    max_abs_L : float
        Largest singular value of the diagonal L over the grid.
    dense : DenseFigures or None
        The same L measured on the coupled plant on the dense grid, with the
        supremum over all frequencies.
    """

    channel_results: tuple
    l: np.ndarray  # noqa: E741
    hinf_channels: tuple[float, ...]
    hinf: float
    spectral_radius: float
    max_abs_L: float
    dense: DenseFigures | None = None

    def as_dict(self) -> dict[str, object]:
        """Plain values."""
        return {
            "l": np.asarray(self.l).tolist(),
            "hinf_channels": list(self.hinf_channels),
            "hinf_coupled": self.hinf,
            "spectral_radius_coupled": self.spectral_radius,
            "max_abs_L": self.max_abs_L,
            "dense": None if self.dense is None else self.dense.as_dict(),
            "channels": [r.as_dict() for r in self.channel_results],
        }


@dataclass(frozen=True)
class DenseFigures:
    """A MIMO L measured on the coupled plant on a dense grid and over all frequencies.

    Parameters
    ----------
    frequencies : int
        Dense grid size in ``[0, pi]``.
    hinf, spectral_radius, max_abs_L : float
        Largest singular value and largest spectral radius of ``Q (I - P L)``,
        largest singular value of L, over the dense grid.
    hinf_exact : float or None
        ``sup sigma_max(Q (I - P L))`` over all frequencies
        (:meth:`MimoDesignProblem.hinf_exact`), None without a realisation of P_wy.
    hinf_exact_state_space : float or None
        ``AB13DD``'s value of it alone (an independent check).
    """

    frequencies: int
    hinf: float
    spectral_radius: float
    max_abs_L: float
    hinf_exact: float | None
    hinf_exact_state_space: float | None

    @classmethod
    def measure(
        cls,
        problem: MimoDesignProblem,
        taps: np.ndarray,
        frequencies: int = defaults.CERTIFY_FREQUENCIES,
        exact: bool = True,
    ) -> DenseFigures:
        """Measure the taps on ``frequencies`` points and (``exact``) over all frequencies."""
        frequencies = check_int("frequencies", frequencies, 2)
        omega = np.linspace(0.0, np.pi, frequencies)
        E = problem.error_map(taps, omega)
        L = problem.response(taps, omega)
        norm = problem.hinf_exact(taps) if exact else None
        return cls(
            frequencies=frequencies,
            hinf=float(sigma_over(E).max()),
            spectral_radius=float(np.abs(np.linalg.eigvals(E)).max()),
            max_abs_L=float(sigma_over(L).max()),
            hinf_exact=None if norm is None else float(norm.value),
            hinf_exact_state_space=None if norm is None else norm.state_space,
        )

    def as_dict(self) -> dict[str, object]:
        """Plain values."""
        return dict(vars(self))


def decentralised(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int | None = None,
) -> Decentralised:
    """Design one SISO filter (38) per diagonal channel and measure them on the coupled plant.

    Parameters
    ----------
    problem : MimoDesignProblem
        The MIMO problem (its settings give the SISO ones; lag taps stay zero).
    backend, solver : str
        A SISO backend of :mod:`workbench.design` and its solver.
    frequencies : int, optional
        Also measure the diagonal L on the coupled plant on this dense grid and
        over all frequencies (:class:`DenseFigures`).

    Returns
    -------
    Decentralised
    """
    from ..design import DesignProblem, solve

    st = problem.settings
    siso = st.siso()
    results = []
    for j in range(problem.m):

        def pjj(omega: np.ndarray, j: int = j) -> np.ndarray:
            return np.asarray(problem.pwy(np.asarray(omega, float)))[:, j, j]

        res = solve(DesignProblem(pjj, siso, problem.sample_time), backend, solver)
        if not res.success:
            from ..core.errors import RunFailure

            raise RunFailure(f"decentralised design of channel {j + 1}: {res.status}")
        results.append(res)
    taps = np.zeros((problem.powers.size, problem.m, problem.m))
    offset = int(np.flatnonzero(problem.powers == 1)[0])
    for j, res in enumerate(results):
        taps[offset : offset + st.taps, j, j] = res.l
    ev = problem.evaluate(taps)
    dense = None if frequencies is None else DenseFigures.measure(problem, taps, frequencies)
    return Decentralised(
        tuple(results),
        taps,
        tuple(float(cast(float, r.hinf)) for r in results),  # successful: hinf set
        ev.hinf,
        ev.spectral_radius,
        ev.max_abs_L,
        dense,
    )
