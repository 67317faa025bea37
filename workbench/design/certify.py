"""Certification of a design on a dense frequency grid by a working-set method.

Condition (29) must hold for every frequency, not just on the 1000 points of
the paper's grid. :func:`certify_dense` solves (38) on a small working set of
the dense grid, measures the filter (on a coarse sub-grid first, on the whole
dense grid before it stops), adds the frequencies where a constraint is
violated (the local maxima of the violation), and re-solves until no
constraint is violated beyond a tolerance. P_wy and Q are evaluated on the
dense grid once, L by Horner's rule (or one FFT for many taps) each round;
with the default cvxpy backend and Clarabel, each working set's SOCP is
handed to Clarabel directly (cvxpy would compile a new problem every round,
which costs about as much as the solve).

The result brackets the optimum of (38) on the dense grid:

* the dual bound of the last working-set problem is a lower bound (a working
  set has fewer constraints than the dense grid);
* the taps found, scaled so that ``|L| <= g`` holds on the whole dense grid,
  are feasible there, and their cost measured on the dense grid is an upper
  bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .. import defaults
from ..errors import check_int, check_positive
from ..qfilter import QFilter
from .problem import DesignProblem
from .result import DesignResult, SolveReport

__all__ = ["DenseCertificate", "certify_dense"]


@dataclass(frozen=True)
class DenseCertificate:
    """A design certified on a dense grid.

    Parameters
    ----------
    result : DesignResult
        The last solve, on the working set (its metrics are on the working set).
    frequencies : int
        Size of the dense grid in ``[0, pi]``.
    working_set : int
        Number of frequencies in the last working set.
    rounds : int
        Number of solves.
    l : numpy.ndarray or None
        The certified taps (the solver's, scaled into ``|L| <= g`` if needed).
    hinf : float or None
        ``max |Q (1 - P_wy L)|`` over the dense grid.
    max_abs_L : float or None
        ``max |L|`` over the dense grid.
    violation : float or None
        Largest violation on the dense grid by the solver's taps, relative to
        the working-set optimum (``hinf`` above the working set's, ``|L|`` above g).
    lower_bound, upper_bound : float or None
        Bracket of the optimum of (38) on the dense grid.
    seconds : float
        Wall time of the whole certification, in s (the dense P_wy included).
    converged : bool
        Whether the working set stopped growing before ``max_rounds`` (the
        bracket is valid either way, but wider when it did not).

    The all-frequency figures :attr:`hinf_exact` and :attr:`upper_bound_exact`
    are computed when first asked for (they do not slow the certification).
    """

    result: DesignResult
    frequencies: int
    working_set: int
    rounds: int
    l: np.ndarray | None  # noqa: E741 - the paper's name
    hinf: float | None
    max_abs_L: float | None
    violation: float | None
    lower_bound: float | None
    upper_bound: float | None
    seconds: float
    converged: bool = True
    _problem: DesignProblem | None = field(default=None, repr=False, compare=False)

    @cached_property
    def _exact(self) -> tuple[float, float] | None:
        if self.l is None or self._problem is None or self._problem.pwy_ss is None:
            return None
        exact = self._problem.hinf_exact(self.l)
        assert exact is not None
        st = self._problem.settings
        conv = self._problem.evaluate(self.l).convergence_at_omega_r
        return exact.value, exact.value + (conv if st.convergence_term else 0.0)

    @property
    def hinf_exact(self) -> float | None:
        """``sup |Q (1 - P_wy L)|`` over all frequencies of the certified taps, or None."""
        return None if self._exact is None else self._exact[0]

    @property
    def upper_bound_exact(self) -> float | None:
        """The cost of (38) over all frequencies of the certified taps (>= ``upper_bound``).

        ``[lower_bound, upper_bound_exact]`` brackets the optimum of (38) over
        all frequencies (the dense grid's dual bound is below it too, since the
        dense grid has fewer constraints), or None when the taps break
        ``gamma <= gamma_max`` or P_wy has no state space.
        """
        if self._exact is None or self.upper_bound is None or self._problem is None:
            return None
        if self._exact[0] > self._problem.settings.gamma_max:
            return None  # feasible on the dense grid, not between its points
        return self._exact[1]

    @property
    def success(self) -> bool:
        """Whether the working set converged to a design feasible on the dense grid."""
        return self.result.success and self.violation is not None and self.converged

    @property
    def gap(self) -> float | None:
        """``upper_bound - lower_bound``: the certified distance from the dense optimum."""
        if self.lower_bound is None or self.upper_bound is None:
            return None
        return self.upper_bound - self.lower_bound


#: Growth of the distances of the neighbours added around a violated peak.
RATIO = 4

#: From this many taps on, the dense response is one real FFT instead of Horner's rule
#: (an FFT of length 2 (1e5 - 1) costs about as much as 30 Horner steps).
FFT_TAPS = 32

#: Size of the coarse sub-grid on which a round looks for violations first.
COARSE = 10_000


def _local_maxima(excess: np.ndarray, spread: int) -> set[int]:
    """The local maxima of ``excess`` where it is positive, each with neighbours.

    The neighbours at distances 1, 2, 4, ... up to ``spread`` samples keep the
    next solution from pushing the peak into the gap beside a lone added point,
    which would make the exchange converge only linearly.
    """
    left = np.concatenate([[-np.inf], excess[:-1]])
    right = np.concatenate([excess[1:], [-np.inf]])
    peaks = np.flatnonzero((excess > 0) & (excess >= left) & (excess >= right))
    if peaks.size == 0:
        return set()
    steps = RATIO ** np.arange(int(np.log(max(spread, 1)) / np.log(RATIO)) + 1)
    offsets = np.concatenate([[0], steps, -steps])
    idx = (peaks[:, None] + offsets[None, :]).ravel()
    return set(idx[(idx >= 0) & (idx < excess.size)].tolist())


def _coarse_violations(
    result: DesignResult,
    coarse: np.ndarray,
    stride: int,
    unit: np.ndarray,
    Q: np.ndarray,
    qp: np.ndarray,
    st: object,
    tol: float,
    spread: int,
) -> set[int]:
    """Dense-grid frequencies to add, found from the peaks of the violation on ``coarse``.

    Each coarse peak above ``tol`` is refined on the dense points within one
    stride of it (measured exactly), and :func:`_local_maxima` picks the dense
    peaks and their neighbours there. A peak narrower than the stride can be
    missed here; the dense measurement that must follow before the exchange
    ends finds it.
    """
    bounded = bool(getattr(st, "bounded", False))
    g = float(getattr(st, "g", np.inf))
    taps = np.asarray(result.l, float)
    lc = _response(unit[coarse], taps)
    checks = [np.abs(Q[coarse] - qp[coarse] * lc) - result.hinf]
    if bounded:
        checks.append(np.abs(lc) - g)
    n = unit.size
    new: set[int] = set()
    for k, check in enumerate(checks):
        x = check - tol
        left = np.concatenate([[-np.inf], x[:-1]])
        right = np.concatenate([x[1:], [-np.inf]])
        peaks = coarse[(x > 0) & (x >= left) & (x >= right)]
        if peaks.size == 0:
            continue
        near = (peaks[:, None] + np.arange(-stride, stride + 1)[None, :]).ravel()
        window = np.unique(np.clip(near, 0, n - 1))
        lw = _response(unit[window], taps)
        if k == 0:
            values = np.abs(Q[window] - qp[window] * lw) - result.hinf
        else:
            values = np.abs(lw) - g
        excess = np.full(n, -np.inf)
        excess[window] = values - tol
        new |= _local_maxima(excess, spread)
    return new


def _clarabel(problem: DesignProblem, options: dict[str, object] | None = None) -> DesignResult:
    """Solve (38) on a (working-set) grid with Clarabel called on the cone program directly.

    The cone program is the one the cvxpy backend hands Clarabel, in the same
    coordinates ``y``, written out at once: ``min gamma (+ t)`` subject to
    ``gamma_max - gamma >= 0``, ``(gamma, b_i - A_i y)``, ``(g, F_i y)`` and
    ``(t, b_r - A_r y)`` in second-order cones, in Clarabel's form
    ``s = b - A x`` in the cones. Clarabel's multipliers of the residual
    rows, negated, are the ``z_i, w_i, z_r`` of
    :meth:`DesignProblem.dual_bound`, which certifies the result.
    """
    import clarabel
    import scipy.sparse as sp

    st, d = problem.settings, problem.data
    g, omega_r = problem.values()
    if st.convergence_term:
        b_r, a_r = problem.convergence_data(omega_r)
    K, n = problem.omega.size, d.n
    cols = n + 1 + int(st.convergence_term)
    blocks_a, blocks_b = [np.zeros((1, cols))], [np.array([st.gamma_max])]
    blocks_a[0][0, n] = 1.0
    hinf = np.zeros((K, 3, cols))
    hinf[:, 0, n] = -1.0
    hinf[:, 1, :n], hinf[:, 2, :n] = d.A[0], d.A[1]
    blocks_a.append(hinf.reshape(-1, cols))
    blocks_b.append(np.column_stack([np.zeros(K), d.b[0], d.b[1]]).ravel())
    if st.bounded:
        bound = np.zeros((K, 3, cols))
        bound[:, 1, :n], bound[:, 2, :n] = -d.F[0], -d.F[1]
        blocks_a.append(bound.reshape(-1, cols))
        blocks_b.append(np.column_stack([np.full(K, g), np.zeros((K, 2))]).ravel())
    if st.convergence_term:
        conv = np.zeros((3, cols))
        conv[0, n + 1] = -1.0
        conv[1:, :n] = a_r
        blocks_a.append(conv)
        blocks_b.append(np.concatenate([[0.0], b_r]))
    cones = [clarabel.NonnegativeConeT(1)]
    cones += [clarabel.SecondOrderConeT(3)] * (K * (2 if st.bounded else 1))
    cones += [clarabel.SecondOrderConeT(3)] if st.convergence_term else []
    c = np.zeros(cols)
    c[n:] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in (options or {}).items():  # e.g. max_iter (tests of the success rule)
        setattr(settings, key, value)
    start = time.perf_counter()
    sol = clarabel.DefaultSolver(
        sp.csc_matrix((cols, cols)),
        c,
        sp.csc_matrix(np.vstack(blocks_a)),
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
        return DesignResult.assemble(problem, report, g, omega_r)
    x, zs = np.asarray(sol.x), -np.asarray(sol.z)
    z = zs[1 : 1 + 3 * K].reshape(K, 3)[:, 1:].T
    w = zs[1 + 3 * K : 1 + 6 * K].reshape(K, 3)[:, 1:].T if st.bounded else None
    z_r = zs[-2:] if st.convergence_term else None
    return DesignResult.assemble(
        problem,
        report,
        g,
        omega_r,
        coefficients=d.T @ x[:n],
        gamma=float(x[n]),
        objective=float(sol.obj_val),
        dual_bound=problem.dual_bound(z, w=w, z_r=z_r, g=g, omega_r=omega_r),
    )


def _response(z: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """``L = sum_k l_k z^k`` at the points ``z = e^{j w}`` by Horner's rule (no basis matrix)."""
    acc = np.full(z.shape, complex(taps[-1]))
    for coefficient in taps[-2::-1]:
        acc = acc * z + coefficient
    return acc * z


def _response_uniform(unit: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """:func:`_response` on the uniform grid ``w_m = pi m / (N - 1)``, ``unit = e^{j w_m}``.

    Many taps: for real taps ``sum_k l_k e^{j w_m (k - 1)}`` is the complex
    conjugate of the real DFT of length ``2 (N - 1)`` of the taps, whose ``N``
    outputs are exactly the grid; ``unit`` supplies the last power: O(N log N)
    instead of O(N s), equal to Horner's rule to rounding (tested). Few taps
    (below :data:`FFT_TAPS`): Horner's rule, which is then the cheaper one.
    """
    n = unit.size
    m = 2 * (n - 1)
    taps = np.asarray(taps)
    if taps.size < FFT_TAPS or taps.size > m or np.iscomplexobj(taps):
        return _response(unit, taps)
    import scipy.fft

    return unit * np.conj(scipy.fft.rfft(taps.astype(float), m))


def _q_uniform(qfilter: QFilter, unit: np.ndarray) -> np.ndarray:
    """The zero-phase Q-filter's gain ``|H|^2`` at the points ``unit = e^{j w}``.

    The sections evaluated as :func:`scipy.signal.sosfreqz` does (Horner's rule in
    ``z^-1`` for each section's numerator and denominator, their quotients
    multiplied), but at ``z^-1 = conj(unit)``, which the dense grid has already:
    no second complex exponential of 1e5 points, and no per-section overhead.
    Equal to :meth:`QFilter.response` to rounding (tested).
    """
    zm1 = np.conj(unit)
    h = np.ones(unit.shape, complex)
    num, den = np.empty_like(h), np.empty_like(h)
    for b0, b1, b2, a0, a1, a2 in np.asarray(qfilter.sos, dtype=float):
        np.multiply(zm1, b2, out=num)
        num += b1
        num *= zm1
        num += b0
        np.multiply(zm1, a2, out=den)
        den += a1
        den *= zm1
        den += a0
        num /= den
        h *= num
    return np.abs(h) ** 2  # type: ignore[no-any-return]


def certify_dense(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    initial: int = 64,
    tol: float = 1e-9,
    max_rounds: int = 30,
    direct: bool = True,
) -> DenseCertificate:
    """Solve (38) on a dense grid by adding violated frequencies to a working set.

    Parameters
    ----------
    problem : DesignProblem
        The problem (its settings; its grid is replaced by the dense one).
    backend, solver : str
        As for :func:`workbench.design.solve`.
    frequencies : int
        Size of the dense grid, equally spaced in ``[0, pi]`` (>= 2).
    initial : int
        Size of the first working set, equally spaced in the dense grid (>= 2).
    tol : float
        Violation (absolute) below which a frequency is not added.
    max_rounds : int
        Largest number of solves.
    direct : bool
        With the cvxpy backend and Clarabel (the default), solve each working
        set by handing Clarabel the cone program directly (:func:`_clarabel`):
        the same SOCP, without cvxpy's compilation every round. ``False``
        builds each round through the backend.

    Returns
    -------
    DenseCertificate
    """
    from . import build

    start = time.perf_counter()
    frequencies = check_int("frequencies", frequencies, 2)
    initial = min(check_int("initial", initial, 2), frequencies)
    tol = check_positive("tol", tol)
    max_rounds = check_int("max_rounds", max_rounds, 1)
    st = problem.settings
    omega = np.linspace(0.0, np.pi, frequencies)
    # P_wy and Q on the dense grid, once (not through on_frequencies: no check of 1e5 points)
    P = np.asarray(problem.pwy(omega), complex).reshape(-1)
    unit = np.exp(1j * omega)
    Q = _q_uniform(problem.qfilter, unit)
    qp = Q * P
    chosen = (solver or defaults.DESIGN_CVXPY_SOLVER).upper() if backend == "cvxpy" else ""
    direct = direct and chosen == "CLARABEL"
    work = set(np.linspace(0, frequencies - 1, initial).round().astype(int).tolist())
    spread = frequencies // (2 * initial)
    # Rounds look for violations on a coarse sub-grid first (every stride-th point, refined
    # around its peaks on the dense grid); only a round in which it finds none measures the
    # whole dense grid, and only that can end the exchange.
    stride = max(1, (frequencies - 1) // COARSE)
    coarse = np.unique(np.r_[np.arange(0, frequencies, stride), frequencies - 1])
    rounds, result = 0, None
    resid = None  # |Q (1 - P L)| on the dense grid, of the last round that measured it
    excess_max = None
    converged = False
    L = None
    pwy_cache: dict[float, complex] = problem.__dict__.setdefault("_pwy_cache", {})
    q_cache: dict[float, float] = problem.__dict__.setdefault("_q_cache", {})
    while rounds < max_rounds:
        rounds += 1
        idx = np.array(sorted(work))
        sub = problem.on_frequencies(omega[idx], P[idx])
        sub.qfilter = problem.qfilter  # the same filter: its sections are designed once
        sub.__dict__["Q"] = Q[idx]  # and its response on the working set is known
        sub.__dict__["_pwy_cache"] = pwy_cache  # P_wy at omega_r, computed once
        sub.__dict__["_q_cache"] = q_cache  # and Q there
        result = _clarabel(sub) if direct else build(sub, backend, solver).solve()
        if not result.success:
            break
        L, resid = None, None
        new = set()
        if stride > 1:
            new = _coarse_violations(result, coarse, stride, unit, Q, qp, st, tol, spread)
            new -= work
        if not new:  # the coarse grid sees nothing: measure the whole dense grid
            L = _response_uniform(unit, np.asarray(result.l, float))
            resid = np.abs(Q - qp * L)
            excess = resid - result.hinf
            new = _local_maxima(excess - tol, spread)
            excess_max = float(excess.max())
            if st.bounded:
                over = np.abs(L) - st.g
                excess_max = max(excess_max, float(over.max()))
                new |= _local_maxima(over - tol, spread)
            new -= work
            if not new:
                converged = True
                break
        work |= new
    if result is not None and result.success and L is None:  # rounds ran out on a coarse one
        L = _response_uniform(unit, np.asarray(result.l, float))
        excess_max = float((np.abs(Q - qp * L) - result.hinf).max())
        if st.bounded:
            excess_max = max(excess_max, float((np.abs(L) - st.g).max()))
    if result is None or not result.success:
        return DenseCertificate(
            result=result,  # type: ignore[arg-type]
            frequencies=frequencies,
            working_set=len(work),
            rounds=rounds,
            l=None,
            hinf=None,
            max_abs_L=None,
            violation=None,
            lower_bound=None,
            upper_bound=None,
            seconds=time.perf_counter() - start,
            converged=False,
        )
    taps = np.asarray(result.l, float)
    assert L is not None  # measured on the dense grid after a successful solve
    abs_l = np.abs(L)
    if st.bounded and abs_l.max() > st.g:
        scale = st.g / abs_l.max()
        taps, L, abs_l = taps * scale, L * scale, abs_l * scale
        resid = None
    # measured on the dense grid (the response at omega_r does not depend on the grid)
    hinf = float((np.abs(Q - qp * L) if resid is None else resid).max())
    conv = sub.evaluate(taps, g=result.g, omega_r=result.omega_r).convergence_at_omega_r
    upper = hinf + (conv if st.convergence_term else 0.0)
    feasible = hinf <= st.gamma_max
    return DenseCertificate(
        result=result,
        frequencies=frequencies,
        working_set=len(work),
        rounds=rounds,
        l=taps,
        hinf=hinf,
        max_abs_L=float(abs_l.max()),
        violation=max(0.0, excess_max if excess_max is not None else 0.0),
        lower_bound=result.dual_bound,
        upper_bound=upper if feasible else None,
        seconds=time.perf_counter() - start,
        converged=converged,
        _problem=problem,
    )
