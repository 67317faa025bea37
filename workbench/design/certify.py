"""Certification of a design on a dense frequency grid by a working-set method.

Condition (29) must hold for every frequency, not just on the 1000 points of
the paper's grid. :func:`certify_dense` solves (38) on a small working set of
the dense grid, measures the filter on the whole dense grid, adds the
frequencies where a constraint is violated (the local maxima of the
violation), and re-solves until no constraint is violated beyond a tolerance.

The result brackets the optimum of (38) on the dense grid:

* the dual bound of the last working-set problem is a lower bound (a working
  set has fewer constraints than the dense grid);
* the taps found, scaled so that ``|L| <= g`` holds on the whole dense grid,
  are feasible there, and their cost measured on the dense grid is an upper
  bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import check_int, check_positive
from .problem import DesignProblem
from .result import DesignResult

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

    @property
    def success(self) -> bool:
        """Whether the working set converged to a design feasible on the dense grid."""
        return self.result.success and self.violation is not None

    @property
    def gap(self) -> float | None:
        """``upper_bound - lower_bound``: the certified distance from the dense optimum."""
        if self.lower_bound is None or self.upper_bound is None:
            return None
        return self.upper_bound - self.lower_bound


#: Growth of the distances of the neighbours added around a violated peak.
RATIO = 4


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


def certify_dense(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    initial: int = 64,
    tol: float = 1e-9,
    max_rounds: int = 30,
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

    Returns
    -------
    DenseCertificate
    """
    from . import solve

    start = time.perf_counter()
    frequencies = check_int("frequencies", frequencies, 2)
    initial = min(check_int("initial", initial, 2), frequencies)
    tol = check_positive("tol", tol)
    max_rounds = check_int("max_rounds", max_rounds, 1)
    st = problem.settings
    dense = problem.on_frequencies(np.linspace(0.0, np.pi, frequencies))
    phi = dense._phi
    qp = dense.Q * dense.P
    work = set(np.linspace(0, frequencies - 1, initial).round().astype(int).tolist())
    spread = frequencies // (2 * initial)
    rounds, result = 0, None
    excess_max = None
    while rounds < max_rounds:
        rounds += 1
        idx = np.array(sorted(work))
        sub = problem.on_frequencies(dense.omega[idx], dense.P[idx])
        result = solve(sub, backend, solver)
        if not result.success:
            break
        L = phi @ result.l
        resid = np.abs(dense.Q - qp * L)
        excess = resid - result.hinf
        new = _local_maxima(excess - tol, spread)
        excess_max = float(excess.max())
        if st.bounded:
            over = np.abs(L) - st.g
            excess_max = max(excess_max, float(over.max()))
            new |= _local_maxima(over - tol, spread)
        new -= work
        if not new:
            break
        work |= new
    seconds = time.perf_counter() - start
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
            seconds=seconds,
        )
    taps = np.asarray(result.l, float)
    L = phi @ taps
    if st.bounded and np.abs(L).max() > st.g:
        taps = taps * (st.g / np.abs(L).max())
    ev = dense.evaluate(taps, g=result.g, omega_r=result.omega_r)
    upper = ev.hinf + (ev.convergence_at_omega_r if st.convergence_term else 0.0)
    feasible = ev.hinf <= st.gamma_max
    return DenseCertificate(
        result=result,
        frequencies=frequencies,
        working_set=len(work),
        rounds=rounds,
        l=taps,
        hinf=ev.hinf,
        max_abs_L=ev.max_abs_L,
        violation=max(0.0, excess_max if excess_max is not None else 0.0),
        lower_bound=result.dual_bound,
        upper_bound=upper if feasible else None,
        seconds=time.perf_counter() - start,
    )
