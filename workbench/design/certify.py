"""Certification of a design on a dense frequency grid by a working-set method, for m channels.

Condition (29) must hold for every frequency, not just on the 1000 points of
the paper's grid. :func:`certify_dense` solves (38) on a small working set of
the dense grid, measures the filter (on a coarse sub-grid first, on the whole
dense grid before it stops: :mod:`.dense`), adds the frequencies where a
constraint is violated (the local maxima of the violation, with a few
neighbours), and re-solves until the bracket below is as narrow as asked, or
nothing is violated any more. How the working set starts and grows are the
:class:`ExchangeRules`; the one-channel default is tuned for 1e5 frequencies
(with Clarabel direct, each working-set frequency carries only the constraint
that brought it in: the bound ``|L| <= g`` is active in the high band, the
residual's in the low one, so the cones are about halved).

The result brackets the optimum of (38) on the dense grid, for any rules:

* the dual bound of the last working-set problem is a lower bound (a working
  set has fewer constraints than the dense grid);
* the taps found, scaled so that ``sigma_max(L) <= g`` holds on the whole
  dense grid, are feasible there, and their cost measured on the dense grid is
  an upper bound.

:attr:`DenseCertificate.verified` applies the one success rule of every backend
(:class:`~workbench.design.result.Verification`) on the dense grid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..core import defaults
from ..core.errors import check_int, check_positive, check_range
from .conic import clarabel_socp
from .dense import DenseGrid, DenseMeasure, coarse_violations, with_neighbours
from .problem import DesignProblem
from .result import DesignResult, Verification
from .solve import build

__all__ = ["DenseCertificate", "ExchangeRules", "certify_dense", "GAP"]

#: Default width of the bracket at which the exchange ends, relative to max(1, cost).
GAP = 0.1 * defaults.DESIGN_VERIFY_TOL


@dataclass(frozen=True)
class ExchangeRules:
    """How the working set of :func:`certify_dense` starts and grows.

    Parameters
    ----------
    initial : int
        Size of the first working set (>= 2).
    logfrac : float
        Share of the first set that is log-spaced (from the first grid step to
        pi; the rest equally spaced): the low frequencies, where a sampled
        plant's features are narrow, get points from the first solve on.
    reach : bool
        Each peak's neighbours reach only up to its distance from the working
        set (a peak near the set adds few points); ``False``: the widest
        neighbourhood around every peak, less the points already in the set.
    drop : float
        Points added in earlier rounds whose residual and ``sigma_max(L)`` are
        below ``1 - drop`` of gamma and g leave the working set (0: none ever
        leaves), unless the working-set optimum ever falls.
    split : bool
        With Clarabel direct and a one-channel problem, each working-set
        frequency carries only the constraint whose peak brought it in.
    close : bool
        End the exchange when the bracket is at most ``gap`` wide (else only
        when no dense frequency is violated beyond ``tol``).
    coarse : int
        Size of the coarse sub-grid a round searches first (0: every round
        measures the whole dense grid).
    warm : bool
        Start each round's solve from the previous round's taps (the m-channel NLP).
    """

    initial: int = 64
    logfrac: float = 0.5
    reach: bool = True
    drop: float = 0.01
    split: bool = True
    close: bool = True
    coarse: int = 10_000
    warm: bool = False

    def __post_init__(self) -> None:
        check_int("initial", self.initial, 2)
        check_range("logfrac", self.logfrac, 0.0, 1.0)
        check_range("drop", self.drop, 0.0, 1.0, high_open=True)
        check_int("coarse", self.coarse, 0)

    @classmethod
    def complete(cls, initial: int = 32) -> ExchangeRules:
        """Rules that grow the set only, each round measuring the whole dense grid, until
        no frequency is violated (the rules of the recorded 4x4 designs)."""
        return cls(initial, 0.0, False, 0.0, False, False, 0, True)

    def first(self, frequencies: int) -> np.ndarray:
        """The first working set: ``initial`` dense indices, even and log-spaced."""
        size = min(self.initial, frequencies)
        nlog = int(size * self.logfrac)
        even = np.linspace(0, frequencies - 1, max(2, size - nlog)).round().astype(int)
        if nlog < 1 or frequencies < 3:
            return np.unique(even)
        log = np.geomspace(1, frequencies - 1, nlog).round().astype(int)
        return np.union1d(even, log)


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
        The certified taps (the solver's, scaled into ``sigma_max(L) <= g`` if needed).
    hinf : float or None
        ``max sigma_max(Q (I - P_wy L))`` over the dense grid.
    max_abs_L : float or None
        ``max sigma_max(L)`` over the dense grid.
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
    spectral_radius : float or None
        Largest spectral radius of ``Q (I - P_wy L)`` over the dense grid (``hinf``
        for one channel).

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
    spectral_radius: float | None = None
    _problem: DesignProblem | None = field(default=None, repr=False, compare=False)

    @cached_property
    def _exact(self) -> tuple[float, float] | None:
        if self.l is None or self._problem is None or self._problem.pwy_ss is None:
            return None
        exact = self._problem.hinf_exact(self.l)
        assert exact is not None
        st = self._problem.settings
        conv = self._problem.evaluate(self.l).convergence_at_omega_r
        return exact.value, exact.value + st.convergence_weight * conv

    @property
    def hinf_exact(self) -> float | None:
        """``sup sigma_max(Q (I - P_wy L))`` over all frequencies of the certified taps, or None."""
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
        ``(max sigma_max(L) - g) / max(g, 1)``).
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

    def as_dict(self) -> dict[str, object]:
        """The certificate as plain values (``dense`` of ``workbench design --json``)."""
        return {
            "frequencies": self.frequencies,
            "working_set": self.working_set,
            "rounds": self.rounds,
            "hinf": self.hinf,
            "max_abs_L": self.max_abs_L,
            "spectral_radius": self.spectral_radius,
            "lower_bound": self.lower_bound,
            "upper_bound": self.upper_bound,
            "upper_bound_exact": self.upper_bound_exact,
            "hinf_exact": self.hinf_exact,
            "seconds": self.seconds,
            "converged": self.converged,
            "success": self.success,
            "verified": self.verified.as_dict(),
        }


def certify_dense(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    initial: int | None = None,
    tol: float = 1e-9,
    max_rounds: int = 30,
    direct: bool = True,
    gap: float = GAP,
    rules: ExchangeRules | None = None,
) -> DenseCertificate:
    """Solve (38) on a dense grid by adding violated frequencies to a working set.

    Each round solves (38) on the working set; its taps are measured on a
    coarse sub-grid and on the dense points beside the active ones, and the
    local maxima of the violation found there (refined on the dense grid) join
    the working set with a few neighbours each (:func:`~workbench.design.dense.with_neighbours`).
    A round whose coarse search finds nothing new, or whose excess seen leaves
    room for the bracket to close, measures the whole dense grid, and the
    exchange ends when the bracket of the optimum on the dense grid,
    ``[dual bound of the working set, cost of the taps on the dense grid]``, is
    at most ``gap * max(1, cost)`` wide, or no frequency of the dense grid is
    violated by more than ``tol`` any more (:class:`ExchangeRules` says which
    of these steps a run takes).

    The bracket is rigorous whatever the rounds did: the working set is a
    subset of the dense grid's constraints, so its dual bound bounds the dense
    optimum from below, and the taps (scaled into ``sigma_max(L) <= g``) are
    measured on every dense frequency. :attr:`DenseCertificate.verified` applies
    the success rule of every backend to them on the dense grid.

    Parameters
    ----------
    problem : DesignProblem
        The problem (its settings; its grid is replaced by the dense one).
    backend, solver : str
        As for :func:`workbench.design.solve`.
    frequencies : int
        Size of the dense grid, equally spaced in ``[0, pi]`` (>= 2); the
        problem's own grid size gives the working-set solution of the problem itself.
    initial : int, optional
        Size of the first working set (>= 2; default that of ``rules``).
    tol : float
        Violation (absolute) below which a frequency is not added.
    max_rounds : int
        Largest number of solves.
    direct : bool
        With the cvxpy backend and Clarabel (the default), solve each working
        set by handing Clarabel the cone program directly (:mod:`.conic`): the
        same problem, without cvxpy's compilation every round. ``False``
        builds each round through the backend.
    gap : float
        Width of the bracket, relative to ``max(1, cost)``, at which the
        exchange ends (in ``(0, 1e-3]``; default :data:`GAP`, a tenth of the
        success rule's tolerance).
    rules : ExchangeRules, optional
        How the working set starts and grows: by default :class:`ExchangeRules`
        for a one-channel problem (tuned for 1e5 frequencies) and
        :meth:`ExchangeRules.complete` for m channels (the rules of the recorded
        4x4 designs, which they reproduce to the last bit).

    Returns
    -------
    DenseCertificate
    """
    start = time.perf_counter()
    rules = rules or (ExchangeRules() if problem.scalar else ExchangeRules.complete())
    if initial is not None:
        rules = ExchangeRules(**{**vars(rules), "initial": check_int("initial", initial, 2)})
    frequencies = check_int("frequencies", frequencies, 2)
    tol = check_positive("tol", tol)
    max_rounds = check_int("max_rounds", max_rounds, 1)
    gap = check_range("gap", gap, 0.0, 1e-3, low_open=True)
    st = problem.settings
    g = st.g if st.bounded else None
    grid = DenseGrid(problem, frequencies)
    chosen = (solver or defaults.DESIGN_CVXPY_SOLVER).upper() if backend == "cvxpy" else ""
    socp = direct and chosen == "CLARABEL" and grid.scalar  # the SOCP handed to Clarabel
    # with ``split``, a peak of one constraint adds that one (the SOCP handed to Clarabel)
    ws = _WorkingSet(rules.first(frequencies), frequencies, g, socp and rules.split)
    spread = max(frequencies // (2 * min(rules.initial, frequencies)), 1)
    # Rounds look for violations on a coarse sub-grid first (every stride-th point, refined
    # around its peaks on the dense grid); only a round in which it finds nothing new measures
    # the whole dense grid, and only that can end the exchange.
    stride = max(1, (frequencies - 1) // rules.coarse) if rules.coarse else 1
    coarse = np.arange(0, frequencies, stride)
    if coarse[-1] != frequencies - 1:
        coarse = np.append(coarse, frequencies - 1)
    rounds, result = 0, None
    dense: DenseMeasure | None = None  # the last round's taps measured on the whole dense grid
    converged = False
    dropping, best = rules.drop > 0, -np.inf
    work = ws.first
    while rounds < max_rounds:
        rounds += 1
        work = ws.indices()
        sub = grid.sub(work)
        dense = None
        if socp:
            raw = clarabel_socp(sub, rows=(ws.on_r[work], ws.on_l[work]) if ws.split else None)
            if ws.split and raw.taps is not None and ws.add_missing(grid, raw.taps, work, tol):
                continue  # a constraint left out where the taps break it joins first
            result = raw.assemble()
        else:
            begin = result.l if rules.warm and result is not None else None
            result = build(sub, backend, solver, start=begin, direct=direct).solve()
        if result.l is None:  # no point to go on from (an inaccurate one is: see below)
            break
        taps = np.asarray(result.l, float)
        assert result.hinf is not None  # a point has taps, measured on the working set
        gamma = float(result.hinf)
        new, new_l, near = np.zeros(0, int), np.zeros(0, int), True
        act_r = act_l = np.zeros(work.size, bool)
        if dropping or stride > 1:
            act_r, act_l = ws.active(grid, taps, work, gamma, rules.drop)
        if stride > 1:
            new, new_l, seen, seen_l = coarse_violations(
                grid, taps, gamma, coarse, stride, g, tol, work[act_r | act_l]
            )
            new, new_l = ws.fresh(new, new_l)
            # whether the bracket may close: the excess seen is within what the width allows
            if result.dual_bound is not None and result.objective is not None:
                room = gap * max(1.0, result.objective) - (result.objective - result.dual_bound)
                near = seen <= room and (g is None or seen_l <= room * g)
        if new.size + new_l.size == 0 or near or rounds == max_rounds:
            dense = DenseMeasure.measure(grid, sub, result)  # the whole dense grid
            if rules.close and dense.closes(result.dual_bound, gap, st.gamma_max):
                converged = True
                break
            if new.size + new_l.size == 0:
                new, new_l = dense.peaks(tol)
                if rules.reach:
                    new, new_l = ws.fresh(new, new_l)
                if new.size + new_l.size == 0:  # nothing violated beyond tol: complete
                    converged = True
                    break
        added = ws.additions(new, new_l, spread, rules.reach)
        if added is None:
            converged = dense is not None
            break
        if rounds == max_rounds:
            break
        if dropping and gamma >= best:
            ws.drop(work, act_r, act_l)
        elif dropping:
            dropping = False
        best = max(best, gamma)
        ws.add(*added)
    return _certificate(problem, grid, result, dense, int(work.size), rounds, converged, start)


class _WorkingSet:
    """Which constraint each dense frequency carries in the working set: the residual's
    (``sigma_max(Q (I - P L)) <= gamma``) and the bound's (``sigma_max(L) <= g``). The first
    set carries both; with ``split``, a peak of one constraint adds that one only."""

    def __init__(self, first: np.ndarray, frequencies: int, g: float | None, split: bool):
        self.first, self.frequencies, self.g = first, frequencies, g
        self.split = split and g is not None
        self.on_r = np.zeros(frequencies, bool)
        self.on_l = np.zeros(frequencies, bool)
        self.on_r[first] = True
        self.on_l[first] = g is not None

    def indices(self) -> np.ndarray:
        """The dense indices of the working set."""
        return np.flatnonzero(self.on_r | self.on_l)

    def fresh(self, new: np.ndarray, new_l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Of peaks of the residual and of L, those whose constraint is not in the set."""
        return new[~self.on_r[new]], new_l[~self.on_l[new_l]]

    def add_missing(self, grid: DenseGrid, taps: np.ndarray, work: np.ndarray, tol: float) -> bool:
        """Add the left-out constraints of ``work`` that ``taps`` break; whether any were."""
        resid, lw = grid.values(taps, work)
        gam = float(resid[self.on_r[work]].max())
        bound_g = np.inf if self.g is None else self.g
        miss_r = ~self.on_r[work] & (resid > gam + tol)
        miss_l = ~self.on_l[work] & (lw > bound_g + tol)
        if not (miss_r.any() or miss_l.any()):
            return False
        self.on_r[work[miss_r]] = True
        self.on_l[work[miss_l]] = True
        return True

    def active(
        self, grid: DenseGrid, taps: np.ndarray, work: np.ndarray, gamma: float, drop: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The constraints of ``work`` within ``drop`` (relative) of being active."""
        resid, lw = grid.values(taps, work)
        act_r = self.on_r[work] & (resid >= gamma * (1.0 - drop))
        act_l = self.on_l[work] & (lw >= (np.inf if self.g is None else self.g * (1.0 - drop)))
        return act_r, act_l

    def additions(
        self, new: np.ndarray, new_l: np.ndarray, spread: int, reach: bool
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The frequencies to add for the peaks found, with their neighbours (None: none)."""
        if reach:
            add_r = with_neighbours(new, np.flatnonzero(self.on_r), spread, self.frequencies)
            add_l = with_neighbours(new_l, np.flatnonzero(self.on_l), spread, self.frequencies)
            return add_r, add_l
        # the widest neighbourhoods, less what the working set holds
        none = np.zeros(0, int)
        held = self.on_r | self.on_l
        add_r = with_neighbours(new, none, spread, self.frequencies)
        add_l = with_neighbours(new_l, none, spread, self.frequencies)
        add_r, add_l = add_r[~held[add_r]], add_l[~held[add_l]]
        return None if add_r.size + add_l.size == 0 else (add_r, add_l)

    def drop(self, work: np.ndarray, act_r: np.ndarray, act_l: np.ndarray) -> None:
        """Drop what earlier rounds added where it is far from active (never the first set;
        the caller stops dropping once the working-set optimum falls, so that the exchange
        then only grows the set, and ends)."""
        self.on_r[work[self.on_r[work] & ~act_r]] = False
        self.on_l[work[self.on_l[work] & ~act_l]] = False
        self.on_r[self.first] = True
        self.on_l[self.first] = self.g is not None

    def add(self, add_r: np.ndarray, add_l: np.ndarray) -> None:
        """Add the frequencies, each with its own constraint (split) or both."""
        if self.split:
            self.on_r[add_r] = True
            self.on_l[add_l] = True
        else:
            added = np.union1d(add_r, add_l)
            self.on_r[added] = True
            self.on_l[added] = self.g is not None


def _certificate(
    problem: DesignProblem,
    grid: DenseGrid,
    result: DesignResult | None,
    dense: DenseMeasure | None,
    working_set: int,
    rounds: int,
    converged: bool,
    start: float,
) -> DenseCertificate:
    """The certificate of the exchange's last round (without taps if it found none)."""
    common = {"frequencies": grid.n, "working_set": working_set, "rounds": rounds}
    if result is None or result.l is None or dense is None:
        return DenseCertificate(
            result=result,  # type: ignore[arg-type]
            **common,  # type: ignore[arg-type]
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
        **common,  # type: ignore[arg-type]
        l=dense.taps,
        hinf=dense.hinf,
        max_abs_L=dense.max_abs_L,
        violation=dense.violation,
        lower_bound=result.dual_bound,
        upper_bound=dense.upper if dense.hinf <= problem.settings.gamma_max else None,
        objective=dense.upper,
        seconds=time.perf_counter() - start,
        converged=converged,
        spectral_radius=grid.spectral_radius(dense.taps),
        _problem=problem,
    )
