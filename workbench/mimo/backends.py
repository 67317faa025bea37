"""Two ways to solve the MIMO design problem, one result type, and the dense certification.

``cvxpy`` (:class:`MimoCvxpyDesign`)
    A semidefinite program: at every grid frequency the linear matrix
    inequality ``[[gamma I, E], [E^T, gamma I]] >= 0`` on the real embedding
    ``E`` (2m x 2m) of ``Q (I - P L)``, the same for ``L`` with ``g`` and for
    the convergence term with ``t``; solved by Clarabel (default) or SCS. The
    multipliers give a rigorous lower bound
    (:meth:`~workbench.mimo.problem.MimoDesignProblem.dual_bound`).
``casadi`` (:class:`MimoCasadiDesign`)
    A smooth NLP solved by IPOPT. ``sigma_max(E) <= gamma`` is posed as
    ``H = I - (E/gamma)^H (E/gamma) >= 0`` and a Hermitian matrix is positive
    semidefinite exactly when all elementary symmetric functions of its
    eigenvalues ``e_1(H), ..., e_m(H)`` are non-negative (its characteristic
    polynomial has real roots; Descartes' rule of signs). Those are
    polynomials in the entries of H, obtained from the traces ``tr(H^k)`` by
    Newton's identities: m smooth inequalities per frequency, no extra
    variables. The convergence term is ``E_r = t V``, ``sigma_max(V) <= 1`` (a
    direction, as the SISO NLP does, so that ``E_r = 0`` at the optimum is
    not the apex of a cone). The NLP gives no certificate (``dual_bound`` None).

:func:`certify_mimo` solves either on a working set of a dense grid and adds
the local maxima of the violation until none is left, as
:func:`workbench.design.certify_dense` does for m = 1. :func:`decentralised`
designs one SISO filter (38) per diagonal channel and measures the diagonal L
on the coupled plant.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..design._solvers import choose_solver
from ..errors import OptionError, check_int, check_positive
from .problem import MimoDesignProblem, embed

__all__ = [
    "BACKENDS",
    "JSON_KEYS",
    "MimoDesignResult",
    "MimoCvxpyDesign",
    "MimoCasadiDesign",
    "MimoCertificate",
    "Decentralised",
    "solve_mimo",
    "certify_mimo",
    "decentralised",
    "sigma_over",
]

#: The two ways to solve the MIMO problem.
BACKENDS = ("cvxpy", "casadi")
#: cvxpy solvers with semidefinite cones this backend offers.
SDP_SOLVERS = ("CLARABEL", "SCS")

#: Keys of :meth:`MimoDesignResult.as_dict`: the ``workbench design --json`` keys, then
#: the MIMO figures.
JSON_KEYS = (
    "method",
    "backend",
    "solver",
    "status",
    "l",
    "hinf",
    "max_abs_L",
    "convergence_at_omega_r",
    "objective",
    "iterations",
    "solve_seconds",
    "dual_bound",
    "channels",
    "powers",
    "spectral_radius",
    "violation",
    "grid",
)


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
        base = dict(
            head,
            g=g,
            omega_r=omega_r,
            channels=problem.m,
            powers=tuple(int(k) for k in problem.powers),
            grid=int(problem.omega.size),
        )
        if not head["success"] or x is None or not np.all(np.isfinite(x)):
            base["success"] = False
            none = dict.fromkeys(
                ("l", "hinf", "max_abs_L", "convergence_at_omega_r", "spectral_radius")
            )
            return cls(objective=None, dual_bound=None, violation=None, **none, **base)
        taps = problem.taps_array(x)
        ev = problem.evaluate(taps, gamma=gamma)
        objective = ev.hinf + (ev.convergence_at_omega_r if problem.settings.convergence_term else 0)
        return cls(
            l=taps,
            hinf=ev.hinf,
            max_abs_L=ev.max_abs_L,
            convergence_at_omega_r=ev.convergence_at_omega_r,
            spectral_radius=ev.spectral_radius,
            objective=float(objective),
            dual_bound=dual_bound,
            violation=ev.violation,
            **base,
        )

    @property
    def gap(self) -> float | None:
        """``objective - dual_bound``, where a bound exists."""
        if self.objective is None or self.dual_bound is None:
            return None
        return self.objective - self.dual_bound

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
        self.y = cp.Variable(r, name="y")
        self.gamma = cp.Variable(name="gamma")
        eye = np.eye(h)
        # all frequencies in one affine map: vec(E_i) = b_i - R_i y
        R = embed(np.moveaxis(d.A, -1, 1)).transpose(0, 2, 3, 1).reshape(K * h * h, r)
        b = embed(problem.Q[:, None, None] * np.eye(m)).reshape(-1)
        e_all = b - R @ self.y
        self.hinf_lmis = []
        for i in range(K):
            E = cp.reshape(e_all[i * h * h : (i + 1) * h * h], (h, h), order="C")
            self.hinf_lmis.append(cp.bmat([[self.gamma * eye, E], [E.T, self.gamma * eye]]) >> 0)
        constraints = [*self.hinf_lmis, self.gamma <= st.gamma_max, self.gamma >= 0]
        cost = self.gamma
        self.bound_lmis = []
        if st.bounded:
            RF = embed(np.moveaxis(d.F, -1, 1)).transpose(0, 2, 3, 1).reshape(K * h * h, r)
            l_all = RF @ self.y
            for i in range(K):
                Lm = cp.reshape(l_all[i * h * h : (i + 1) * h * h], (h, h), order="C")
                self.bound_lmis.append(cp.bmat([[st.g * eye, Lm], [Lm.T, st.g * eye]]) >> 0)
            constraints += self.bound_lmis
        self.conv_lmi = None
        if st.convergence_term:
            B_r, A_r = problem.convergence_map()
            Rr = embed(np.moveaxis(A_r, -1, 0)).transpose(1, 2, 0).reshape(h * h, r)
            Er = cp.reshape(embed(B_r).reshape(-1) - Rr @ self.y, (h, h), order="C")
            self.t = cp.Variable(name="t")
            self.conv_lmi = cp.bmat([[self.t * eye, Er], [Er.T, self.t * eye]]) >> 0
            constraints += [self.conv_lmi]
            cost = cost + self.t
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
        success = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.y.value is not None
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
        x = self.problem.data.T @ self.y.value
        return MimoDesignResult.assemble(
            self.problem, head, x, float(self.gamma.value), self._dual_bound()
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


def _symmetric_functions(ca, H, m: int):  # noqa: ANN001, ANN202 - CasADi symbols
    """``e_1 .. e_m`` of the eigenvalues of the Hermitian matrix whose embedding is ``H``.

    The embedding has every eigenvalue twice, so ``p_k = tr(H^k) / 2``; Newton's
    identities ``k e_k = sum_{i=1}^k (-1)^(i-1) e_(k-i) p_i`` give the rest.
    """
    p, power = [], H
    for k in range(1, m + 1):
        if k > 1:
            power = ca.mtimes(power, H)
        p.append(ca.trace(power) / 2)
    e = [1.0]
    for k in range(1, m + 1):
        acc = 0
        for i in range(1, k + 1):
            acc = acc + (-1) ** (i - 1) * e[k - i] * p[i - 1]
        e.append(acc / k)
    return ca.vertcat(*e[1:])


#: Rows of the NLP grow in steps of this many (padding rows are inactive).
_ROW_STEP = 32
_IPOPT = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-10,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.max_iter": 3000,
}


class MimoCasadiDesign:
    """The smooth NLP of a MIMO design problem, solved by IPOPT (see the module notes).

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

        self.solver = choose_solver(solver, defaults.DESIGN_CASADI_SOLVER, ["ipopt"])
        self.problem, self.options = problem, {**_IPOPT, **dict(options or {})}
        start = time.perf_counter()
        st, d, m = problem.settings, problem.data, problem.m
        h, r, K = 2 * m, d.n, problem.omega.size
        rows = int(np.ceil(K / _ROW_STEP) * _ROW_STEP)
        # one frequency: e_k(I - (E/gamma)^T (E/gamma)), E = reshape(b - R y)
        y = ca.SX.sym("y", r)
        gam = ca.SX.sym("gamma")
        Rs = ca.SX.sym("R", h * h, r)
        bs = ca.SX.sym("b", h * h)
        E = ca.reshape(bs - ca.mtimes(Rs, y), h, h) / gam
        H = ca.SX.eye(h) - ca.mtimes(E.T, E)
        row = ca.Function(
            "mimo_row", [y, gam, Rs, bs], [_symmetric_functions(ca, H, m)],
            ["y", "gamma", "R", "b"], ["e"],
        )
        # column-major reshape in CasADi: transpose the row-major embedding
        def flat(M: np.ndarray) -> np.ndarray:  # (K, r, h, h) -> (K, h*h, r), column-major
            return np.transpose(M, (0, 3, 2, 1)).reshape(M.shape[0], h * h, r)

        Re = flat(embed(np.moveaxis(d.A, -1, 1)))
        be = np.transpose(embed(problem.Q[:, None, None] * np.eye(m)), (0, 2, 1)).reshape(K, -1)
        pad = rows - K
        Re = np.concatenate([Re, np.zeros((pad, h * h, r))])
        be = np.concatenate([be, np.zeros((pad, h * h))])
        x_parts, lbx, ubx, x0 = [y, ca.MX()], [], [], []
        X = ca.MX.sym("x", r + 1 + (1 + 2 * m * m if st.convergence_term else 0))
        yx, gx = X[:r], X[r]
        mapped = row.map(rows, "serial")
        g_parts = [ca.vec(mapped(yx, gx, ca.DM(np.hstack(list(Re))), ca.DM(be.T)))]
        if st.bounded:
            Fe = flat(embed(np.moveaxis(d.F, -1, 1))) / st.g
            Fe = np.concatenate([Fe, np.zeros((pad, h * h, r))])
            zero = ca.DM(np.zeros((h * h, rows)))
            g_parts.append(ca.vec(mapped(yx, 1.0, ca.DM(np.hstack(list(-Fe))), zero)))
        n_ineq = sum(int(p.numel()) for p in g_parts)
        cost = gx
        lbg, ubg = [0.0] * n_ineq, [np.inf] * n_ineq
        if st.convergence_term:
            B_r, A_r = problem.convergence_map()
            t = X[r + 1]
            v = X[r + 2 :]
            Vc = ca.reshape(v[: m * m], m, m) + 0  # real part (column-major)
            Vi = ca.reshape(v[m * m :], m, m)
            Ve = ca.vertcat(ca.horzcat(Vc, -Vi), ca.horzcat(Vi, Vc))
            Rr = np.transpose(embed(np.moveaxis(A_r, -1, 0)), (2, 1, 0)).reshape(h * h, r)
            br = embed(B_r).T.reshape(-1)
            Er = ca.DM(br) - ca.mtimes(ca.DM(Rr), yx)
            # E_r = t V: the embedding's independent entries (its first column block)
            resid = ca.reshape(Er, h, h) - t * Ve
            g_parts.append(ca.vec(resid[:, :m]))
            lbg += [0.0] * (h * m)
            ubg += [0.0] * (h * m)
            Hv = ca.MX.eye(h) - ca.mtimes(Ve.T, Ve)
            g_parts.append(_symmetric_functions(ca, Hv, m))
            lbg += [0.0] * m
            ubg += [np.inf] * m
            cost = cost + t
        del x_parts
        nlp = {"x": X, "f": cost, "g": ca.vertcat(*g_parts)}
        self._solver = ca.nlpsol("mimo_design", "ipopt", nlp, self.options)
        n_x = X.numel()
        lbx = [-np.inf] * r + [1e-6] + ([0.0] + [-np.inf] * (2 * m * m) if st.convergence_term else [])
        ubx = [np.inf] * r + [st.gamma_max] + ([np.inf] * (1 + 2 * m * m) if st.convergence_term else [])
        x0 = np.zeros(n_x)
        x0[:r] = 0.0 if y0 is None else np.asarray(y0, float)
        x0[r] = st.gamma_max
        if st.convergence_term:
            x0[r + 1] = 1.0
        self._args = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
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
        res = MimoDesignResult.assemble(
            self.problem, head, self.problem.data.T @ xs[: self.r], float(xs[self.r])
        )
        if res.success and res.violation is not None and res.violation > 1e-6 * max(st.g, 1.0):
            res = MimoDesignResult(**{**vars(res), "success": False, "status": status + " (violated)"})
        return res


def build_mimo(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
):  # noqa: ANN201 - one of the two designs
    """The backend's formulation of ``problem`` (``.solve()`` solves it)."""
    if backend == "cvxpy":
        return MimoCvxpyDesign(problem, solver, options)
    if backend == "casadi":
        return MimoCasadiDesign(problem, solver, options)
    raise OptionError("backend", "one of " + ", ".join(BACKENDS), backend)


def solve_mimo(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
) -> MimoDesignResult:
    """Solve the MIMO problem on its whole grid with one backend."""
    return build_mimo(problem, backend, solver, options).solve()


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
        }


def _peaks(excess: np.ndarray, spread: int) -> set[int]:
    """Local maxima of a positive excess, each with neighbours at 1, 4, 16, ... samples."""
    left = np.r_[-np.inf, excess[:-1]]
    right = np.r_[excess[1:], -np.inf]
    peaks = np.flatnonzero((excess > 0) & (excess >= left) & (excess >= right))
    if peaks.size == 0:
        return set()
    steps = 4 ** np.arange(int(np.log(max(spread, 1)) / np.log(4)) + 1)
    offsets = np.r_[0, steps, -steps]
    idx = (peaks[:, None] + offsets[None, :]).ravel()
    return set(idx[(idx >= 0) & (idx < excess.size)].tolist())


def certify_mimo(
    problem: MimoDesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    initial: int = 32,
    tol: float = 1e-9,
    max_rounds: int = 30,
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
    L = E = None
    while rounds < max_rounds:
        rounds += 1
        idx = np.array(sorted(work))
        sub = problem.on_frequencies(omega[idx], P[idx])
        result = solve_mimo(sub, backend, solver)
        if not result.success:
            break
        L = np.einsum("ik,kab->iab", phi, result.l)
        E = Q[:, None, None] * (eye - P @ L)
        excess = sigma_over(E) - result.hinf
        new = _peaks(excess - tol, spread)
        if st.bounded:
            new |= _peaks(sigma_over(L) - st.g - tol, spread)
        new -= work
        if not new:
            converged = True
            break
        work |= new
    seconds = time.perf_counter() - start
    if result is None or not result.success or L is None:
        none = dict.fromkeys(("l", "hinf", "max_abs_L", "spectral_radius", "lower_bound", "upper_bound"))
        return MimoCertificate(result, frequencies, len(work), rounds, seconds=seconds, converged=False, **none)  # type: ignore[arg-type]
    taps = np.asarray(result.l)
    sl = sigma_over(L)
    if st.bounded and sl.max() > st.g:
        scale = st.g / sl.max()
        taps, L, sl = taps * scale, L * scale, sl * scale
        E = Q[:, None, None] * (eye - P @ L)
    se = sigma_over(E)
    rho = float(np.abs(np.linalg.eigvals(E)).max())
    hinf = float(se.max())
    conv = result.convergence_at_omega_r if st.convergence_term else 0.0
    if st.convergence_term:
        conv = float(sigma_over(sub.error_map(taps, np.array([st.omega_r])))[0])
    upper = hinf + conv if hinf <= st.gamma_max else None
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
    """

    channel_results: tuple
    l: np.ndarray  # noqa: E741
    hinf_channels: tuple[float, ...]
    hinf: float
    spectral_radius: float
    max_abs_L: float

    def as_dict(self) -> dict[str, object]:
        """Plain values."""
        return {
            "l": np.asarray(self.l).tolist(),
            "hinf_channels": list(self.hinf_channels),
            "hinf_coupled": self.hinf,
            "spectral_radius_coupled": self.spectral_radius,
            "max_abs_L": self.max_abs_L,
            "channels": [r.as_dict() for r in self.channel_results],
        }


def decentralised(
    problem: MimoDesignProblem, backend: str = defaults.DESIGN_BACKEND, solver: str | None = None
) -> Decentralised:
    """Design one SISO filter (38) per diagonal channel and measure them on the coupled plant.

    Parameters
    ----------
    problem : MimoDesignProblem
        The MIMO problem (its settings give the SISO ones; lag taps stay zero).
    backend, solver : str
        A SISO backend of :mod:`workbench.design` and its solver.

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
            from ..errors import RunFailure

            raise RunFailure(f"decentralised design of channel {j + 1}: {res.status}")
        results.append(res)
    taps = np.zeros((problem.powers.size, problem.m, problem.m))
    offset = int(np.flatnonzero(problem.powers == 1)[0])
    for j, res in enumerate(results):
        taps[offset : offset + st.taps, j, j] = res.l
    ev = problem.evaluate(taps)
    return Decentralised(
        tuple(results),
        taps,
        tuple(float(r.hinf) for r in results),
        ev.hinf,
        ev.spectral_radius,
        ev.max_abs_L,
    )
