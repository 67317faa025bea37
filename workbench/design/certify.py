"""Certification of a design on a dense frequency grid by a working-set method.

Condition (29) must hold for every frequency, not just on the 1000 points of
the paper's grid. :func:`certify_dense` solves (38) on a small working set of
the dense grid, measures the filter (on a coarse sub-grid first, on the whole
dense grid before it stops), adds the frequencies where a constraint is
violated (the local maxima of the violation, with a few neighbours), and
re-solves until the bracket below is as narrow as asked, or nothing is violated
any more. P_wy and Q are evaluated on the dense grid once (Q in closed form),
L by Horner's rule (or one FFT for many taps) each round; with the default
cvxpy backend and Clarabel, each working set's SOCP is handed to Clarabel
directly (cvxpy would compile a new problem every round, which costs about as
much as the solve), and each working-set frequency carries only the
constraint that brought it in (the bound ``|L| <= g`` is active in the high
band, the residual's in the low one: the cones are about halved).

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

from ..control.qfilter import QFilter
from ..core import defaults
from ..core.errors import check_int, check_positive, check_range
from .problem import DesignProblem
from .result import DesignResult, SolveReport, Verification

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
        Number of frequencies in the last working set (each carries the
        residual's constraint, the bound's or both).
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
    objective : float or None
        The cost of (38) of the certified taps on the dense grid (``upper_bound``
        when they keep ``gamma <= gamma_max`` there).
    converged : bool
        Whether the exchange ended before ``max_rounds``: the bracket at most
        ``gap`` wide, or no dense frequency violated beyond ``tol`` (the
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
    objective: float | None = None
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
    def verified(self) -> Verification:
        """The one success rule applied on the dense grid to the certified taps.

        As for every backend's result (:class:`~workbench.design.result.Verification`),
        with the dense grid for the problem's: the objective is the cost of the
        certified taps measured on the whole dense grid (:attr:`upper_bound`), the
        certificate is the working set's dual bound (:attr:`lower_bound`), and the
        largest violation of (38) is measured there (``hinf - gamma_max`` and
        ``(max |L| - g) / max(g, 1)``).
        """
        if self.l is None or self.hinf is None or self.max_abs_L is None:
            if self.result is not None and self.result.infeasible:
                why = "a working set is infeasible, so is the dense grid (more constraints)"
            else:
                why = "no certified taps (the working-set solver returned no point)"
            return Verification.failed(why)
        assert self._problem is not None  # a certificate with taps keeps its problem
        st = self._problem.settings
        tol = defaults.DESIGN_VERIFY_TOL
        parts = [0.0, self.hinf - st.gamma_max]
        if st.bounded:
            parts.append((self.max_abs_L - self.result.g) / max(self.result.g, 1.0))
        violation = max(parts)
        objective = self.objective
        lower = self.lower_bound
        gap = None if objective is None or lower is None else objective - lower
        reasons = []
        if violation > tol:
            reasons.append(f"a constraint of (38) is violated by {violation:.2e} on the dense grid")
        if objective is None or gap is None:
            reasons.append("no certificate (dual bound) to check the dense cost against")
        elif abs(gap) > tol * max(1.0, abs(objective)):
            reasons.append(f"the dense cost is {gap:.2e} from the certificate")
        if not self.converged:
            reasons.append(f"the working set did not settle in {self.rounds} rounds")
        return Verification(
            objective=objective,
            solver_objective=self.result.verified.solver_objective,
            dual_bound=self.lower_bound,
            gap=gap,
            violation=violation,
            tolerance=tol,
            passed=not reasons,
            reason="; ".join(reasons) + (f" (tolerance {tol:g})" if reasons else ""),
        )

    @property
    def success(self) -> bool:
        """Whether the certified taps pass the success rule on the dense grid (:attr:`verified`)."""
        return self.result is not None and self.result.success and self.verified.passed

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

#: Points added in earlier rounds whose residual and |L| are below ``1 - DROP`` of gamma
#: and g leave the working set (0: none ever leaves).
DROP = 0.01

#: Whether Clarabel equilibrates the working-set problems (see :func:`_clarabel_raw`).
EQUILIBRATE = False

#: Whether a working-set frequency carries only the constraint whose peak brought it in
#: (with Clarabel direct; see :func:`certify_dense`).
SPLIT = True

#: Share of the first working set that is log-spaced (see :func:`_initial_set`).
LOGFRAC = 0.5

#: Default width of the bracket at which the exchange ends, relative to max(1, cost).
GAP = 0.1 * defaults.DESIGN_VERIFY_TOL


def _peaks(excess: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of ``excess`` where it is positive."""
    inner = (excess[1:-1] > 0) & (excess[1:-1] >= excess[:-2]) & (excess[1:-1] >= excess[2:])
    peaks = np.flatnonzero(inner) + 1
    ends = [
        i
        for i, j in ((0, 1), (excess.size - 1, excess.size - 2))
        if excess[i] > 0 and (excess.size == 1 or excess[i] >= excess[j])
    ]
    return np.union1d(peaks, np.array(ends, dtype=int)) if ends else peaks


def _with_neighbours(
    peaks: np.ndarray, work: np.ndarray, spread: int, n: int, ratio: float = RATIO
) -> np.ndarray:
    """The ``peaks`` (dense indices) and their neighbours, to add to the working set ``work``.

    Each peak gets neighbours at distances 1, R, R^2, ... (R = :data:`RATIO`) up to its
    distance from the nearest point of the working set (at most ``spread``): the next
    solution then cannot push the peak into a gap beside a lone added point (which
    would make the exchange converge only linearly), and a peak that lies close to the
    working set already, as peaks do once the exchange settles, adds few points.
    """
    if peaks.size == 0:
        return peaks
    if work.size == 0:
        work = np.array([-(10**12)])  # nothing near: the widest neighbourhood
    pos = np.searchsorted(work, peaks)
    lo = work[np.clip(pos - 1, 0, work.size - 1)]
    hi = work[np.clip(pos, 0, work.size - 1)]
    reach = np.clip(np.minimum(np.abs(peaks - lo), np.abs(hi - peaks)), 1, max(spread, 1))
    steps = np.unique(
        (ratio ** np.arange(int(np.log(max(spread, 1)) / np.log(ratio)) + 1)).round()
    ).astype(int)
    offsets = np.concatenate([[0], steps, -steps])
    near = np.abs(offsets)[None, :] <= reach[:, None]
    idx = (peaks[:, None] + offsets[None, :])[near]
    return np.unique(idx[(idx >= 0) & (idx < n)])


def local_maxima(excess: np.ndarray, spread: int) -> set[int]:
    """The positive local maxima of ``excess`` with their neighbours, as a set of indices.

    The widest neighbourhood of :func:`_with_neighbours` (distances 1, R, R^2, ... up
    to ``spread``) around every peak of :func:`_peaks`: the rule for an exchange that
    does not track how close its working set already is (the MIMO certification).
    """
    return set(
        _with_neighbours(_peaks(excess), np.array([], dtype=int), spread, excess.size).tolist()
    )


def _coarse_violations(
    taps: np.ndarray,
    gamma: float,
    coarse: np.ndarray,
    stride: int,
    unit: np.ndarray,
    Q: np.ndarray,
    qp: np.ndarray,
    g: float | None,
    threshold: float,
    anchors: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Dense-grid peaks of the violation, found from its peaks on the ``coarse`` sub-grid.

    Each coarse peak above ``threshold`` is refined on the dense points within one
    stride of it (measured exactly), and the dense peaks there are returned. A peak
    narrower than the stride can be missed here; the dense measurement that must
    follow before the exchange ends finds it. Also returned: the largest excess of
    ``|Q (1 - P L)|`` over ``gamma`` and of ``|L|`` over ``g`` seen (a lower estimate
    of the dense ones). The dense points within one stride of the ``anchors`` (the
    active points of the working set) are measured too: a narrow peak beside an active
    point, which the next solution moves by a few samples, is found without waiting
    for a whole dense measurement.
    """
    lc = _response(unit[coarse], taps)
    checks = [np.abs(Q[coarse] - qp[coarse] * lc) - gamma]
    if g is not None:
        checks.append(np.abs(lc) - g)
    n = unit.size
    found = [np.zeros(0, int), np.zeros(0, int)]
    seen = [float(c.max()) for c in checks] + [-np.inf]
    extra = np.zeros(0, int) if anchors is None else anchors
    for k, check in enumerate(checks):
        peaks = np.union1d(coarse[_peaks(check - threshold)], extra)
        if peaks.size == 0:
            continue
        near = (peaks[:, None] + np.arange(-stride, stride + 1)[None, :]).ravel()
        window = np.unique(np.clip(near, 0, n - 1))
        lw = _response(unit[window], taps)
        values = np.abs(Q[window] - qp[window] * lw) - gamma if k == 0 else np.abs(lw) - g
        seen[k] = max(seen[k], float(values.max()))
        # window is sorted: its peaks are the dense peaks unless two windows touch
        lo, hi = max(int(window[0]) - 1, 0), min(int(window[-1]) + 2, n)
        excess = np.full(hi - lo, -np.inf)
        excess[window - lo] = values - threshold
        found[k] = _peaks(excess) + lo
    return found[0], found[1], seen[0], seen[1]


def _csc(m: np.ndarray) -> object:
    """A dense matrix as a CSC matrix of its nonzeros, built column by column directly."""
    import scipy.sparse as sp

    mt = m.T
    nz = mt != 0
    rows = np.nonzero(nz)[1]
    indptr = np.concatenate([[0], np.cumsum(nz.sum(axis=1))])
    return sp.csc_matrix((mt[nz], rows, indptr), shape=m.shape)


@dataclass(frozen=True)
class _Raw:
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


def _clarabel(problem: DesignProblem, options: dict[str, object] | None = None) -> DesignResult:
    """Solve (38) on a (working-set) grid with Clarabel called on the cone program directly.

    The cone program is the one the cvxpy backend hands Clarabel, in the same
    coordinates ``y``, written out at once (:func:`_clarabel_raw`); the result is
    verified and certified as every backend's is.
    """
    return _clarabel_raw(problem, options).assemble()


def _clarabel_raw(
    problem: DesignProblem,
    options: dict[str, object] | None = None,
    rows: tuple[np.ndarray, np.ndarray] | None = None,
) -> _Raw:
    """Clarabel on the cone program of (38) on the problem's grid, not yet verified.

    ``min gamma (+ t)`` subject to ``gamma_max - gamma >= 0``, ``(gamma, b_i - A_i y)``,
    ``(g, F_i y)`` and ``(t, b_r - A_r y)`` in second-order cones, in Clarabel's
    form ``s = b - A x`` in the cones. Clarabel's multipliers of the residual rows,
    negated, are the ``z_i, w_i, z_r`` of :meth:`DesignProblem.dual_bound`, which
    certifies the result.

    ``rows`` (two boolean masks over the grid) keeps only some of the constraints:
    ``|Q (1 - P L)| <= gamma`` where the first is true, ``|L| <= g`` where the second
    is (a working set needs the bound only where ``|L|`` comes near g, the residual
    only where it comes near gamma). Absent rows get zero multipliers, so the dual
    bound stays a bound for the problem with every constraint on the grid.

    Clarabel's equilibration is off (:data:`EQUILIBRATE`): in the coordinates ``y``
    the constraint matrix has orthonormal columns already, and scaling it only
    costs iterations (about a fifth here) and accuracy.
    """
    import clarabel
    import scipy.sparse as sp

    st, d = problem.settings, problem.data
    g, omega_r = problem.values()
    if st.convergence_term:
        b_r, a_r = problem.convergence_data(omega_r)
    K, n = problem.omega.size, d.n
    keep_r = np.ones(K, bool) if rows is None else np.asarray(rows[0], bool)
    keep_l = np.ones(K, bool) if rows is None else np.asarray(rows[1], bool)
    if not st.bounded:
        keep_l = np.zeros(K, bool)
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
        return _Raw(problem, report, g, omega_r, None, None, None, None, None)
    x, zs = np.asarray(sol.x), -np.asarray(sol.z)
    z = np.zeros((2, K))
    z[:, keep_r] = zs[1 : 1 + 3 * kr].reshape(kr, 3)[:, 1:].T
    w = None
    if st.bounded:
        w = np.zeros((2, K))
        w[:, keep_l] = zs[1 + 3 * kr : 1 + 3 * (kr + kl)].reshape(kl, 3)[:, 1:].T
    z_r = zs[-2:] if st.convergence_term else None
    taps = d.T @ x[:n]
    return _Raw(problem, report, g, omega_r, taps, float(sol.obj_val), z, w, z_r)


def _response(z: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """``L = sum_k l_k z^k`` at the points ``z = e^{j w}`` by Horner's rule (no basis matrix)."""
    acc = np.full(z.shape, complex(taps[-1]))
    for coefficient in taps[-2::-1]:  # in place: no temporaries of the grid's size
        acc *= z
        acc += coefficient
    acc *= z
    return acc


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


def _q_dense(qfilter: QFilter, omega: np.ndarray) -> np.ndarray:
    """The zero-phase Q-filter's gain on the dense grid, in closed form.

    The one-way filter is a Butterworth low-pass designed by the bilinear
    transform with the cutoff pre-warped (:attr:`QFilter.sos` is
    :func:`scipy.signal.butter`), so its gain is exactly
    ``|H|^2 = 1 / (1 + (tan(w / 2) / tan(w_c / 2))^(2 n))``: one tangent per point
    instead of the sections' complex quotients, and more accurate near ``pi``,
    where the sections' double zeros at ``z = -1`` cancel. Equal to
    :meth:`QFilter.response` to rounding (tested).
    """
    with np.errstate(over="ignore"):
        x = np.tan(0.5 * omega) / np.tan(0.5 * qfilter.cutoff_rad_per_sample)
        x **= 2 * qfilter.order
        x += 1.0
        return 1.0 / x  # type: ignore[no-any-return]


def _pwy_dense(problem: DesignProblem, omega: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """P_wy on the dense grid from its modes, at the points ``unit = e^{j w}`` already known.

    With ``(A, b, c)`` of :attr:`DesignProblem.pwy_ss` and ``A = V diag(p) V^-1``,
    ``P_wy(q) = sum_k r_k / (q - p_k)``, one pass over the grid per mode in place,
    as :meth:`workbench.control.innerloop.InnerLoop.Pwy` evaluates it, without a second
    complex exponential of the grid. Checked against ``problem.pwy`` at a few
    points; a nearly defective ``A``, a problem without a state space, or a
    disagreement beyond rounding evaluates ``problem.pwy`` on the whole grid.
    """
    ss = problem.pwy_ss
    if ss is not None:
        a, b, c = ss
        lam, V = np.linalg.eig(a)
        if np.linalg.cond(V) <= 1e8 and np.all(np.abs(lam) < 1.0):
            residues = (c[0] @ V) * np.linalg.solve(V, b[:, 0])
            P = np.zeros(unit.shape, complex)
            tmp = np.empty_like(P)
            for r, p in zip(residues, lam, strict=True):
                np.subtract(unit, p, out=tmp)
                np.divide(r, tmp, out=tmp)
                P += tmp
            probe = np.unique(np.linspace(0, omega.size - 1, 9).round().astype(int))
            ref = np.asarray(problem.pwy(omega[probe]), complex).reshape(-1)
            if np.all(np.abs(P[probe] - ref) <= 1e-9 * np.abs(ref) + 1e-12):
                return P
    return np.asarray(problem.pwy(omega), complex).reshape(-1)


def _initial_set(frequencies: int, size: int) -> np.ndarray:
    """The first working set: about ``size`` dense indices, half equally spaced, half log-spaced.

    The equally spaced half sees the whole band; the log-spaced half (from the first
    grid step to ``pi``) resolves the low frequencies, where a sampled plant's
    features are narrow (a pole at ``z = r`` near 1 shapes its response over a band
    of about ``1 - r`` rad/sample) and where an equally spaced coarse set has few
    points: the first solve then finds the peaks there, not the next few rounds.
    """
    nlog = int(size * LOGFRAC)
    even = np.linspace(0, frequencies - 1, max(2, size - nlog)).round().astype(int)
    if nlog < 1 or frequencies < 3:
        return np.unique(even)
    log = np.geomspace(1, frequencies - 1, nlog).round().astype(int)
    return np.union1d(even, log)


def certify_dense(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    initial: int = 64,
    tol: float = 1e-9,
    max_rounds: int = 30,
    direct: bool = True,
    gap: float = GAP,
) -> DenseCertificate:
    """Solve (38) on a dense grid by adding violated frequencies to a working set.

    Each round solves (38) on the working set; its taps are measured on a
    coarse sub-grid and on the dense points beside the active ones, and the
    local maxima of the violation found there (refined on the dense grid) join
    the working set with a few neighbours each (:func:`_with_neighbours`). A
    round whose coarse search finds nothing new, or whose excess seen leaves
    room for the bracket to close, measures the whole dense grid, and the
    exchange ends when the bracket of the optimum on the dense grid,
    ``[dual bound of the working set, cost of the taps on the dense grid]``, is
    at most ``gap * max(1, cost)`` wide, or no frequency of the dense grid is
    violated by more than ``tol`` any more. Points that earlier rounds added
    and that have fallen far from active (below ``1 - DROP`` of gamma and g)
    leave the working set, unless the working-set optimum ever falls (then the
    set only grows, and the exchange ends). With Clarabel direct, each
    frequency carries only the constraint whose peak brought it in (the first
    set carries both); a constraint left out where the taps break it joins
    before the round counts.

    The bracket is rigorous whatever the rounds did: the working set is a
    subset of the dense grid's constraints, so its dual bound bounds the dense
    optimum from below, and the taps (scaled into ``|L| <= g``) are measured on
    every dense frequency. :attr:`DenseCertificate.verified` applies the success
    rule of every backend to them on the dense grid.

    Parameters
    ----------
    problem : DesignProblem
        The problem (its settings; its grid is replaced by the dense one).
    backend, solver : str
        As for :func:`workbench.design.solve`.
    frequencies : int
        Size of the dense grid, equally spaced in ``[0, pi]`` (>= 2).
    initial : int
        Size of the first working set (>= 2): half equally spaced in the dense
        grid, half log-spaced (:func:`_initial_set`).
    tol : float
        Violation (absolute) below which a frequency is not added.
    max_rounds : int
        Largest number of solves.
    direct : bool
        With the cvxpy backend and Clarabel (the default), solve each working
        set by handing Clarabel the cone program directly (:func:`_clarabel`):
        the same SOCP, without cvxpy's compilation every round. ``False``
        builds each round through the backend.
    gap : float
        Width of the bracket, relative to ``max(1, cost)``, at which the
        exchange ends (in ``(0, 1e-3]``; default :data:`GAP`, a tenth of the
        success rule's tolerance).

    Returns
    -------
    DenseCertificate
    """
    from .solve import build

    start = time.perf_counter()
    frequencies = check_int("frequencies", frequencies, 2)
    initial = min(check_int("initial", initial, 2), frequencies)
    tol = check_positive("tol", tol)
    max_rounds = check_int("max_rounds", max_rounds, 1)
    gap = check_range("gap", gap, 0.0, 1e-3, low_open=True)
    st = problem.settings
    g = st.g if st.bounded else None
    omega = np.linspace(0.0, np.pi, frequencies)
    unit = np.exp(1j * omega)
    # P_wy and Q on the dense grid, once (not through on_frequencies: no check of 1e5 points)
    P = _pwy_dense(problem, omega, unit)
    Q = _q_dense(problem.qfilter, omega)
    qp = Q * P
    chosen = (solver or defaults.DESIGN_CVXPY_SOLVER).upper() if backend == "cvxpy" else ""
    direct = direct and chosen == "CLARABEL"
    first = _initial_set(frequencies, initial)
    # Which constraint each dense frequency carries in the working set: the residual's
    # (|Q (1 - P L)| <= gamma) and the bound's (|L| <= g). The first set carries both; a peak
    # of one adds that one (with Clarabel direct: the other backends take both everywhere).
    split = direct and SPLIT and g is not None
    on_r = np.zeros(frequencies, bool)
    on_l = np.zeros(frequencies, bool)
    on_r[first] = True
    on_l[first] = g is not None
    spread = frequencies // (2 * initial)
    # Rounds look for violations on a coarse sub-grid first (every stride-th point, refined
    # around its peaks on the dense grid); only a round in which it finds nothing new measures
    # the whole dense grid, and only that can end the exchange.
    stride = max(1, (frequencies - 1) // COARSE)
    coarse = np.arange(0, frequencies, stride)
    if coarse[-1] != frequencies - 1:
        coarse = np.append(coarse, frequencies - 1)
    rounds, result, sub = 0, None, problem
    dense: _Dense | None = None  # the last round's taps measured on the whole dense grid
    converged = False
    dropping, best = DROP > 0, -np.inf
    pwy_cache: dict[float, complex] = problem.__dict__.setdefault("_pwy_cache", {})
    q_cache: dict[float, float] = problem.__dict__.setdefault("_q_cache", {})
    work = first
    while rounds < max_rounds:
        rounds += 1
        work = np.flatnonzero(on_r | on_l)
        sub = problem.on_frequencies(omega[work], P[work])
        sub.qfilter = problem.qfilter  # the same filter: its sections are designed once
        sub.__dict__["Q"] = Q[work]  # and its response on the working set is known
        sub.__dict__["_pwy_cache"] = pwy_cache  # P_wy at omega_r, computed once
        sub.__dict__["_q_cache"] = q_cache  # and Q there
        dense = None
        if direct:
            raw = _clarabel_raw(sub, rows=(on_r[work], on_l[work]) if split else None)
            if split and raw.taps is not None:
                # a constraint left out where the taps break it joins the working set first
                lw = _response(unit[work], raw.taps)
                resid = np.abs(Q[work] - qp[work] * lw)
                gam = float(resid[on_r[work]].max())
                bound_g = np.inf if g is None else g
                miss_r = ~on_r[work] & (resid > gam + tol)
                miss_l = ~on_l[work] & (np.abs(lw) > bound_g + tol)
                if miss_r.any() or miss_l.any():
                    on_r[work[miss_r]] = True
                    on_l[work[miss_l]] = True
                    continue
            result = raw.assemble()
        else:
            result = build(sub, backend, solver).solve()
        if result.l is None:  # no point to go on from (an inaccurate one is: see below)
            break
        taps = np.asarray(result.l, float)
        assert result.hinf is not None  # a success has taps, measured on the working set
        gamma = float(result.hinf)
        new, new_l, near = np.zeros(0, int), np.zeros(0, int), True
        lw = _response(unit[work], taps)
        act_r = on_r[work] & (np.abs(Q[work] - qp[work] * lw) >= gamma * (1.0 - DROP))
        act_l = on_l[work] & (np.abs(lw) >= (np.inf if g is None else g * (1.0 - DROP)))
        if stride > 1:
            new, new_l, seen, seen_l = _coarse_violations(
                taps, gamma, coarse, stride, unit, Q, qp, g, tol, work[act_r | act_l]
            )
            new, new_l = new[~on_r[new]], new_l[~on_l[new_l]]
            # whether the bracket may close: the excess seen is within what the width allows
            if result.dual_bound is not None and result.objective is not None:
                room = gap * max(1.0, result.objective) - (result.objective - result.dual_bound)
                near = seen <= room and (g is None or seen_l <= room * g)
        if new.size + new_l.size == 0 or near or rounds == max_rounds:
            dense = _Dense.measure(sub, result, unit, Q, qp)  # the whole dense grid
            if dense.closes(result.dual_bound, gap, st.gamma_max):
                converged = True
                break
            if new.size + new_l.size == 0:
                new, new_l = dense.peaks(tol)
                new, new_l = new[~on_r[new]], new_l[~on_l[new_l]]
                if new.size + new_l.size == 0:  # nothing violated beyond tol: complete
                    converged = True
                    break
        if rounds == max_rounds:
            break
        add_r = _with_neighbours(new, np.flatnonzero(on_r), spread, frequencies)
        add_l = _with_neighbours(new_l, np.flatnonzero(on_l), spread, frequencies)
        if dropping and gamma >= best:
            # drop what earlier rounds added where it is far from active (never the first
            # set); if the working-set optimum ever falls, dropping stops (the exchange then
            # only grows the set, and ends)
            on_r[work[on_r[work] & ~act_r]] = False
            on_l[work[on_l[work] & ~act_l]] = False
            on_r[first] = True
            on_l[first] = g is not None
        elif dropping:
            dropping = False
        best = max(best, gamma)
        if split:
            on_r[add_r] = True
            on_l[add_l] = True
        else:
            added = np.union1d(add_r, add_l)
            on_r[added] = True
            on_l[added] = g is not None
    if result is None or result.l is None or dense is None:
        return DenseCertificate(
            result=result,  # type: ignore[arg-type]
            frequencies=frequencies,
            working_set=int(work.size),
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
    return DenseCertificate(
        result=result,
        frequencies=frequencies,
        working_set=int(work.size),
        rounds=rounds,
        l=dense.taps,
        hinf=dense.hinf,
        max_abs_L=dense.max_abs_L,
        violation=dense.violation,
        lower_bound=result.dual_bound,
        upper_bound=dense.upper if dense.hinf <= st.gamma_max else None,
        objective=dense.upper,
        seconds=time.perf_counter() - start,
        converged=converged,
        _problem=problem,
    )


@dataclass(frozen=True)
class _Dense:
    """A working-set solution measured on the whole dense grid."""

    taps: np.ndarray  # scaled into |L| <= g on the dense grid where it was above
    hinf: float  # max |Q (1 - P L)| of those taps on the dense grid
    max_abs_L: float
    upper: float  # their cost of (38)
    violation: float  # of the solver's taps: above the working-set gamma, |L| above g
    excess: np.ndarray  # |Q (1 - P L)| - gamma of the solver's taps
    over: np.ndarray | None  # |L| - g of the solver's taps (bounded designs)

    @classmethod
    def measure(
        cls,
        sub: DesignProblem,
        result: DesignResult,
        unit: np.ndarray,
        Q: np.ndarray,
        qp: np.ndarray,
    ) -> _Dense:
        st = sub.settings
        taps = np.asarray(result.l, float)
        L = _response_uniform(unit, taps)
        resid = np.abs(Q - qp * L)
        assert result.hinf is not None  # measured only after a success
        excess = resid - float(result.hinf)
        violation = float(excess.max())
        abs_l = np.abs(L)
        over = None
        if st.bounded:
            over = abs_l - result.g
            violation = max(violation, float(over.max()))
            if abs_l.max() > result.g:  # scaled into the bound: feasible on the dense grid
                scale = result.g / abs_l.max()
                taps, L, abs_l = taps * scale, L * scale, abs_l * scale
                resid = np.abs(Q - qp * L)
        hinf = float(resid.max())
        # the response at omega_r does not depend on the grid
        conv = sub.evaluate(taps, g=result.g, omega_r=result.omega_r).convergence_at_omega_r
        upper = hinf + (conv if st.convergence_term else 0.0)
        return cls(taps, hinf, float(abs_l.max()), upper, max(0.0, violation), excess, over)

    def closes(self, lower: float | None, gap: float, gamma_max: float) -> bool:
        """Whether ``[lower, upper]`` is at most ``gap * max(1, upper)`` wide (and feasible)."""
        if lower is None or self.hinf > gamma_max:
            return False
        return self.upper - lower <= gap * max(1.0, abs(self.upper))

    def peaks(self, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """The dense peaks of the violations above ``tol``."""
        over = np.zeros(0, int) if self.over is None else _peaks(self.over - tol)
        return _peaks(self.excess - tol), over
