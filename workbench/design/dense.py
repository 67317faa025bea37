"""A design's taps measured on a dense frequency grid: the kernels of the working-set exchange.

:class:`DenseGrid` holds P_wy and Q on ``N`` equally spaced frequencies in
``[0, pi]`` (computed once) and measures taps on all of them or on any subset
(the working set, a coarse sub-grid, windows around peaks): ``sigma_max(Q (I -
P L))`` and ``sigma_max(L)``. Its two forms follow the problem's
(:attr:`~workbench.design.problem.DesignProblem.scalar`):

* one channel: P from its modes in place, Q in closed form, L by Horner's rule
  (or one real FFT for many taps on the whole grid), moduli;
* m channels: P and Q as the problem evaluates them, L from the basis matrix,
  largest singular values (:func:`~workbench.design.problem.sigma_max`).

The peak finding (:func:`peaks`, :func:`with_neighbours`) and the coarse search
(:func:`coarse_violations`) are the same for both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.qfilter import QFilter
from .problem import DesignProblem, sigma_max
from .result import DesignResult

__all__ = [
    "DenseGrid",
    "DenseMeasure",
    "peaks",
    "with_neighbours",
    "local_maxima",
    "coarse_violations",
    "RATIO",
    "FFT_TAPS",
]

#: Growth of the distances of the neighbours added around a violated peak.
RATIO = 4

#: From this many taps on, the dense response is one real FFT instead of Horner's rule
#: (an FFT of length 2 (1e5 - 1) costs about as much as 30 Horner steps).
FFT_TAPS = 32


def peaks(excess: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of ``excess`` where it is positive."""
    inner = (excess[1:-1] > 0) & (excess[1:-1] >= excess[:-2]) & (excess[1:-1] >= excess[2:])
    peaks = np.flatnonzero(inner) + 1
    ends = [
        i
        for i, j in ((0, 1), (excess.size - 1, excess.size - 2))
        if excess[i] > 0 and (excess.size == 1 or excess[i] >= excess[j])
    ]
    return np.union1d(peaks, np.array(ends, dtype=int)) if ends else peaks


def with_neighbours(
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

    The widest neighbourhood of :func:`with_neighbours` (distances 1, R, R^2, ... up
    to ``spread``) around every peak of :func:`peaks` (the exchange's rule without reach).
    """
    return set(
        with_neighbours(peaks(excess), np.array([], dtype=int), spread, excess.size).tolist()
    )


class DenseGrid:
    """P_wy and Q of a problem on ``frequencies`` points equally spaced in ``[0, pi]``.

    Parameters
    ----------
    problem : DesignProblem
        The problem (its form, Q-filter, P_wy and powers).
    frequencies : int
        Size N of the dense grid (>= 2).
    """

    def __init__(self, problem: DesignProblem, frequencies: int) -> None:
        self.problem, self.n = problem, int(frequencies)
        self.scalar = problem.scalar
        self.omega = np.linspace(0.0, np.pi, self.n)
        if self.scalar:
            self.unit = np.exp(1j * self.omega)
            # P_wy and Q on the dense grid, once (not by on_frequencies: no check of 1e5 points)
            self.P = _pwy_dense(problem, self.omega, self.unit)
            self.Q = _q_dense(problem.qfilter, self.omega)
            self.qp = self.Q * self.P
        else:
            self.P = problem._shaped(problem.pwy(self.omega), self.n)
            self.Q = problem.qfilter.response(self.omega)
            self.phi = problem.basis(self.omega)
            self.eye = np.eye(problem.m)

    def sub(self, idx: np.ndarray) -> DesignProblem:
        """The problem on the frequencies ``idx`` of the grid (a working set)."""
        p = self.problem
        sub = p.on_frequencies(self.omega[idx], self.P[idx])
        sub.qfilter = p.qfilter  # the same filter: its sections are designed once
        if self.scalar:
            sub.__dict__["Q"] = self.Q[idx]  # and its response on the working set is known
        sub.__dict__["_pwy_cache"] = p.__dict__.setdefault("_pwy_cache", {})  # P_wy at omega_r
        sub.__dict__["_q_cache"] = p.__dict__.setdefault("_q_cache", {})  # and Q there
        return sub

    def response(self, taps: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """``L`` of the taps on the grid (``idx`` None) or at the grid points ``idx``."""
        if self.scalar:
            return (
                _response_uniform(self.unit, taps)
                if idx is None
                else _response(self.unit[idx], taps)
            )
        phi = self.phi if idx is None else self.phi[idx]
        return np.einsum("ik,kab->iab", phi, taps)

    def error(self, L: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """``Q (I - P L)`` for the response ``L`` (on the grid, or at ``idx``)."""
        Q, P = (self.Q, self.P) if idx is None else (self.Q[idx], self.P[idx])
        if self.scalar:
            return Q - (self.qp if idx is None else self.qp[idx]) * L
        return Q[:, None, None] * (self.eye - P @ L)

    def residual(self, L: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """``sigma_max(Q (I - P L))`` for the response ``L``."""
        E = self.error(L, idx)
        return np.abs(E) if self.scalar else sigma_max(E)

    def magnitude(self, L: np.ndarray) -> np.ndarray:
        """``sigma_max(L)``."""
        return np.abs(L) if self.scalar else sigma_max(L)

    def spectral_radius(self, taps: np.ndarray) -> float:
        """The largest spectral radius of ``Q (I - P L)`` on the grid (one channel: modulus)."""
        E = self.error(self.response(taps))
        return float(np.abs(E).max() if self.scalar else np.abs(np.linalg.eigvals(E)).max())

    def values(self, taps: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``sigma_max(Q (I - P L))`` and ``sigma_max(L)`` of the taps at the points ``idx``."""
        L = self.response(taps, idx)
        return self.residual(L, idx), self.magnitude(L)


def coarse_violations(
    grid: DenseGrid,
    taps: np.ndarray,
    gamma: float,
    coarse: np.ndarray,
    stride: int,
    g: float | None,
    threshold: float,
    anchors: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Dense-grid peaks of the violation, found from its peaks on the ``coarse`` sub-grid.

    Each coarse peak above ``threshold`` is refined on the dense points within one
    stride of it (measured exactly), and the dense peaks there are returned. A peak
    narrower than the stride can be missed here; the dense measurement that must
    follow before the exchange ends finds it. Also returned: the largest excess of
    the residual over ``gamma`` and of ``sigma_max(L)`` over ``g`` seen (a lower
    estimate of the dense ones). The dense points within one stride of the
    ``anchors`` (the active points of the working set) are measured too: a narrow
    peak beside an active point, which the next solution moves by a few samples, is
    found without waiting for a whole dense measurement.
    """
    resid, absl = grid.values(taps, coarse)
    checks = [resid - gamma]
    if g is not None:
        checks.append(absl - g)
    n = grid.n
    found = [np.zeros(0, int), np.zeros(0, int)]
    seen = [float(c.max()) for c in checks] + [-np.inf]
    extra = np.zeros(0, int) if anchors is None else anchors
    for k, check in enumerate(checks):
        top = np.union1d(coarse[peaks(check - threshold)], extra)
        if top.size == 0:
            continue
        near = (top[:, None] + np.arange(-stride, stride + 1)[None, :]).ravel()
        window = np.unique(np.clip(near, 0, n - 1))
        r_w, l_w = grid.values(taps, window)
        values = r_w - gamma if k == 0 else l_w - g
        seen[k] = max(seen[k], float(values.max()))
        # window is sorted: its peaks are the dense peaks unless two windows touch
        lo, hi = max(int(window[0]) - 1, 0), min(int(window[-1]) + 2, n)
        excess = np.full(hi - lo, -np.inf)
        excess[window - lo] = values - threshold
        found[k] = peaks(excess) + lo
    return found[0], found[1], seen[0], seen[1]


@dataclass(frozen=True)
class DenseMeasure:
    """A working-set solution measured on the whole dense grid."""

    taps: np.ndarray  # scaled into sigma_max(L) <= g on the dense grid where it was above
    hinf: float  # max sigma_max(Q (I - P L)) of those taps on the dense grid
    max_abs_L: float
    upper: float  # their cost of (38)
    violation: float  # of the solver's taps: above the working-set gamma, L above g
    excess: np.ndarray  # residual - gamma of the solver's taps
    over: np.ndarray | None  # sigma_max(L) - g of the solver's taps (bounded designs)

    @classmethod
    def measure(cls, grid: DenseGrid, sub: DesignProblem, result: DesignResult) -> DenseMeasure:
        """Measure the result's taps on every point of the grid."""
        st = sub.settings
        taps = np.asarray(result.l, float)
        L = grid.response(taps)
        resid = grid.residual(L)
        assert result.hinf is not None  # measured only after a success
        excess = resid - float(result.hinf)
        violation = float(excess.max())
        abs_l = grid.magnitude(L)
        over = None
        if st.bounded:
            over = abs_l - result.g
            violation = max(violation, float(over.max()))
            if abs_l.max() > result.g:  # scaled into the bound: feasible on the dense grid
                scale = result.g / abs_l.max()
                taps, L, abs_l = taps * scale, L * scale, abs_l * scale
                resid = grid.residual(L)
        hinf = float(resid.max())
        # the response at omega_r does not depend on the grid
        conv = sub.evaluate(taps, g=result.g, omega_r=result.omega_r).convergence_at_omega_r
        upper = hinf + st.convergence_weight * conv
        return cls(taps, hinf, float(abs_l.max()), upper, max(0.0, violation), excess, over)

    def closes(self, lower: float | None, gap: float, gamma_max: float) -> bool:
        """Whether ``[lower, upper]`` is at most ``gap * max(1, upper)`` wide (and feasible)."""
        if lower is None or self.hinf > gamma_max:
            return False
        return self.upper - lower <= gap * max(1.0, abs(self.upper))

    def peaks(self, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """The dense peaks of the violations above ``tol``."""
        over = np.zeros(0, int) if self.over is None else peaks(self.over - tol)
        return peaks(self.excess - tol), over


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


def _pwy_dense(problem: Any, omega: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """P_wy on the dense grid from its modes, at the points ``unit = e^{j w}`` already known.

    With ``(A, b, c)`` of :attr:`DesignProblem.pwy_ss` and ``A = V diag(p) V^-1``,
    ``P_wy(q) = sum_k r_k / (q - p_k)``, one pass over the grid per mode in place,
    as :meth:`workbench.control.innerloop.InnerLoop.Pwy` evaluates it, without a second
    complex exponential of the grid. Checked against ``problem.pwy`` at a few
    points; a nearly defective ``A``, a problem without a state space, or a
    disagreement beyond rounding evaluates ``problem.pwy`` on the whole grid.
    """
    ss = problem.pwy_ss
    if ss is not None and ss[1].shape[1] == 1:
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
