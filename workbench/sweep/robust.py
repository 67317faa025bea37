"""The robust design: L for every rod of an uncertainty box, certified on held-out rods.

The uncertainty is a sweep spec (:mod:`workbench.sweep.spec`) whose ``[random]``
table names the uncertain rod parameters (``truth_NAME``) with their
distributions, parsed and drawn by the sweep engine's own parser and sampler
(:func:`load_uncertainty`). Its box is each parameter's range (uniform: low to
high; normal: mean +- 3 std; lognormal: median e^(+-3 sigma)); its draws (the
spec's ``samples`` and ``seed``) are the held-out rods.

:func:`robust_design` builds the scenario set as the design's frequency working
set is built: the box's vertices and a space-filling sample (Sobol,
:mod:`scipy.stats.qmc`), then rounds of: solve the scenario problem
(:func:`workbench.design.robust.scenario_problem`, either backend), find the
worst rod for that L by local searches over the box (Nelder-Mead,
:func:`scipy.optimize.minimize`) from the worst rods of a Sobol search sample,
add the rods whose margin exceeds gamma + tol, until none does. Every rod's
plant is the nominal inner loop (designed on MIDR of the nominal rod, as on
the rig) around the exact sampled PDE of that rod, as in the robustness study;
for a loop of m channels (the 4x4 problem: ``inputs=outputs=(1, 2, 3, 4)``) the
PDE's m x m transfer matrix of the loop's channels, and every margin ``sigma_max``.

The certificate (:func:`held_out_check`) is the margin over all frequencies,
``sup_w |Q (1 - P L)|`` (:func:`workbench.design.robust.exact_margin`), on every
held-out rod; it passes when the largest is at most the bound (0.99 by default:
monotonic convergence with a margin of 0.01 on each of them).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any, TextIO

import numpy as np
from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

from ..core import defaults
from ..core.errors import RunFailure, check_int, check_range
from ..design.problem import DesignProblem, DesignSettings
from ..design.result import DesignResult
from ..design.robust import (
    loop_channels,
    scenario_margins,
    scenario_responses,
    solve_scenarios,
)
from ..model.truth import LoopGrid
from .heldout import LUMP, HeldOutRods, held_out_margin, lumped_plant
from .run import run_tasks
from .uncertainty import DEFAULT_UNCERTAINTY, Uncertainty, load_uncertainty, parse_uncertainty

__all__ = [
    "Uncertainty",
    "RobustSettings",
    "HeldOut",
    "RobustDesign",
    "load_uncertainty",
    "parse_uncertainty",
    "robust_design",
    "robust_settings",
    "held_out_check",
    "held_out_margin",
    "HeldOutRods",
    "lumped_plant",
    "LUMP",
    "worst_rod",
    "DEFAULT_UNCERTAINTY",
]

#: Function evaluations of one local search of the worst rod, per uncertain parameter.
SEARCH_EVALUATIONS = 60


@dataclass(frozen=True)
class RobustSettings:
    """Options of the robust design's scenario set and of its certificate, validated when built.

    Parameters
    ----------
    samples : int
        Space-filling rods of the first scenario set (Sobol, besides the box's vertices), >= 0.
    seed : int
        Seed of the space-filling sample and of the search sample (independent of the
        held-out draws' seed), >= 0.
    tol : float
        A rod whose margin on the design grid exceeds gamma + tol joins the scenario set
        (dimensionless, > 0).
    rounds : int
        Most rounds (solve, search), >= 1.
    starts : int
        Local searches of the worst rod per round, >= 1.
    search : int
        Rods of the search sample the local searches start from the worst of, >= starts.
    margin_bound : float
        Largest all-frequency margin of a held-out rod for the certificate to pass, in (0, 1].
    held_out : int or None
        Check only the first this many held-out rods (None: all the spec's draws).
    """

    samples: int = defaults.ROBUST_SAMPLES
    seed: int = defaults.ROBUST_SEED
    tol: float = defaults.ROBUST_TOL
    rounds: int = defaults.ROBUST_ROUNDS
    starts: int = defaults.ROBUST_STARTS
    search: int = defaults.ROBUST_SEARCH_SAMPLE
    margin_bound: float = defaults.ROBUST_MARGIN_BOUND
    held_out: int | None = None

    def __post_init__(self) -> None:
        check_int("samples", self.samples, 0, 4096)
        check_int("seed", self.seed, 0)
        check_range("tol", self.tol, 0.0, 1.0, low_open=True)
        check_int("rounds", self.rounds, 1, 1000)
        check_int("starts", self.starts, 1, 100)
        check_int("search", self.search, self.starts, 1 << 16)
        check_range("margin_bound", self.margin_bound, 0.0, 1.0, low_open=True)
        if self.held_out is not None:
            check_int("held_out", self.held_out, 1)


@dataclass(frozen=True)
class HeldOut:
    """The certificate: the all-frequency margin on held-out rods.

    Parameters
    ----------
    draws : int
        Rods checked.
    converge : int
        Rods with a margin below 1 (monotonic convergence, (29)).
    max_margin : float
        The largest margin (an upper bound, within a relative 1e-9 of a value
        attained, :data:`workbench.design.hinfnorm.RTOL`); inf if a loop is unstable.
    worst_rod : dict
        The uncertain parameters of the rod with the largest margin (SI).
    bound : float
        The bound the check compares against.
    passed : bool
        ``max_margin <= bound``.
    seed : int
        Seed of the draws.
    margins : numpy.ndarray
        Every rod's margin.
    lumped : float
        Largest bound on ``|G - G_lumped|`` (K/W) over the rods from the modes lumped
        into the delay term (see :data:`workbench.design.robust.LUMP`).
    seconds : float
        Wall time of the check, s.
    """

    draws: int
    converge: int
    max_margin: float
    worst_rod: dict[str, float]
    bound: float
    passed: bool
    seed: int
    margins: np.ndarray = field(repr=False)
    lumped: float
    seconds: float

    def as_dict(self) -> dict[str, object]:
        """The JSON form (the margins as a list)."""
        return {
            "draws": self.draws,
            "converge": self.converge,
            "max_margin": self.max_margin,
            "worst_rod": self.worst_rod,
            "bound": self.bound,
            "passed": self.passed,
            "seed": self.seed,
            "lumped_gain_bound": self.lumped,
            "seconds": self.seconds,
            "margins": self.margins.tolist(),
        }


@dataclass(frozen=True)
class RobustDesign:
    """A robust design: the scenario problem's result, its scenario set and its certificate.

    Attributes
    ----------
    result : DesignResult
        The last solve of the scenario problem (``hinf``: the worst margin over the
        scenarios on the design grid).
    nominal : DesignResult
        The same taps measured on the nominal problem.
    problem : DesignProblem
        The nominal problem (grid, Q, the nominal P_wy).
    loop : InnerLoop
        The nominal inner loop.
    uncertainty : Uncertainty
        The box.
    scenarios : numpy.ndarray
        The scenario rods' uncertain values, ``(n, dim)`` SI.
    rounds : int
        Rounds run.
    converged : bool
        Whether the last search found no rod above gamma + tol.
    worst : numpy.ndarray
        The worst rod the last search found (SI values).
    worst_margin : float
        Its margin on the design grid.
    history : list of dict
        Per round: scenarios, gamma, worst margin found, seconds.
    held_out : HeldOut or None
        The certificate, if checked.
    seconds : float
        Wall time of the design (without the certificate), s.
    """

    result: DesignResult
    nominal: DesignResult
    problem: DesignProblem
    loop: Any
    uncertainty: Uncertainty
    scenarios: np.ndarray
    rounds: int
    converged: bool
    worst: np.ndarray
    worst_margin: float
    history: list[dict[str, float]]
    held_out: HeldOut | None
    seconds: float

    @property
    def success(self) -> bool:
        """Solved, verified, converged and (if checked) certified on the held-out rods."""
        ok = self.result.success and self.converged
        return ok and (self.held_out is None or self.held_out.passed)

    def robust_dict(self) -> dict[str, object]:
        """The ``robust`` block of the design JSON."""
        u = self.uncertainty
        return {
            "scenarios": len(self.scenarios),
            "rounds": self.rounds,
            "converged": self.converged,
            "worst_rod": u.describe(self.worst),
            "worst_margin": self.worst_margin,
            "gamma": self.result.hinf,
            "uncertainty": {
                n: [float(lo), float(hi)] for n, lo, hi in zip(u.names, u.low, u.high, strict=True)
            },
            "scenario_rods": [u.describe(v) for v in self.scenarios],
            "history": self.history,
            "nominal": {
                "hinf": self.nominal.hinf,
                "convergence_at_omega_r": self.nominal.convergence_at_omega_r,
                "hinf_exact": self.nominal.hinf_exact,
            },
            "weight": self.problem.settings.weight,
            "held_out": None if self.held_out is None else self.held_out.as_dict(),
            "seconds": self.seconds,
        }

    def as_dict(self) -> dict[str, object]:
        """The design JSON: the scenario problem's result (:data:`~workbench.design.JSON_KEYS`),
        ``method`` ``robust``, and the ``robust`` block."""
        out = self.result.as_dict()
        out["method"] = "robust"
        out["robust"] = self.robust_dict()
        return out


def _vertices(dim: int) -> np.ndarray:
    return np.array(np.meshgrid(*[[0.0, 1.0]] * dim, indexing="ij")).reshape(dim, -1).T


def _sobol(dim: int, n: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    if n == 0:
        return np.zeros((0, dim))
    sampler = qmc.Sobol(dim, scramble=True, seed=seed)
    m = max(0, math.ceil(math.log2(n)))
    return sampler.random_base2(m)[:n]


class _Plants:
    """P_k on the design grid of the rods at points of the unit cube (what a rod costs)."""

    def __init__(self, uncertainty: Uncertainty, loop: Any, problem: DesignProblem) -> None:
        self.u, self.problem = uncertainty, problem
        self.grid = LoopGrid(loop, problem.omega)
        self.channels = loop_channels(loop)
        self.ts = float(problem.sample_time)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        rods = [self.u.rod_at(v) for v in self.u.values(np.atleast_2d(x))]
        return scenario_responses(self.grid, rods, self.grid.omega, *self.channels, self.ts)

    def margin(self, taps: np.ndarray, x: np.ndarray) -> np.ndarray:
        return scenario_margins(self.problem, taps, self(x))

    def first_margin(self, taps: np.ndarray, x: np.ndarray) -> float:
        return float(self.margin(taps, x)[0])


class _Largest:
    """``-margin(x)`` for a minimiser, keeping the largest margin seen and where."""

    def __init__(self, margin: Callable[[np.ndarray], float], x0: np.ndarray) -> None:
        self.margin = margin
        self.x = np.array(x0, float)
        self.value = float(margin(self.x))

    def __call__(self, x: np.ndarray) -> float:
        x = np.clip(x, 0.0, 1.0)
        value = float(self.margin(x))
        if value > self.value:
            self.value, self.x = value, x.copy()
        return -value


def worst_rod(
    margin: Callable[[np.ndarray], float], starts: np.ndarray, evaluations: int
) -> list[tuple[float, np.ndarray]]:
    """Local searches of the largest ``margin(x)`` over the unit cube, one from each start.

    Parameters
    ----------
    margin : callable
        ``margin(x) -> float`` for a point x of the unit cube.
    starts : numpy.ndarray
        ``(n, dim)`` starting points.
    evaluations : int
        Most evaluations of one search.

    Returns
    -------
    list of (float, numpy.ndarray)
        Per start, the largest margin found and where, best first.
    """
    from scipy.optimize import minimize

    dim = starts.shape[1]
    found: list[tuple[float, np.ndarray]] = []
    for x0 in starts:
        track = _Largest(margin, x0)
        # a first simplex of 0.1 of the box along each axis, inwards
        step = 0.1 * np.where(x0 > 0.5, -1.0, 1.0)
        simplex = np.vstack([x0, np.clip(x0 + np.diag(step), 0.0, 1.0)])
        options = {"maxfev": evaluations, "initial_simplex": simplex, "xatol": 1e-4, "fatol": 1e-7}
        minimize(track, x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * dim, options=options)  # type: ignore[call-overload]
        found.append((track.value, track.x))
    return sorted(found, key=lambda t: -t[0])


def robust_settings(channels: int = 1, **changes: Any) -> DesignSettings:
    """The robust design's default options for ``channels`` channels, with ``changes``.

    Design (iii)'s with ``gamma_max`` :data:`~workbench.core.defaults.ROBUST_GAMMA_MAX` and
    :data:`~workbench.core.defaults.ROBUST_TAPS` taps (one channel) or
    :data:`~workbench.core.defaults.ROBUST_MIMO_TAPS` taps of each entry and g
    :data:`~workbench.core.defaults.MIMO_DESIGN_G` (m channels, as the nominal 4x4 design).
    """
    one = channels == 1
    base: dict[str, Any] = {
        "taps": defaults.ROBUST_TAPS if one else defaults.ROBUST_MIMO_TAPS,
        "gamma_max": defaults.ROBUST_GAMMA_MAX,
        "g": defaults.DESIGN_G if one else defaults.MIMO_DESIGN_G,
    }
    return DesignSettings(**{**base, **changes})


def robust_design(
    uncertainty: Uncertainty,
    settings: DesignSettings | None = None,
    robust: RobustSettings | None = None,
    *,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    loop: Any = None,
    order: int = defaults.ORDER,
    inputs: object = None,
    outputs: object = None,
    certify: bool = True,
    progress: Callable[[str], None] | None = None,
) -> RobustDesign:
    """The robust design over ``uncertainty`` (module notes), with its certificate.

    Parameters
    ----------
    uncertainty : Uncertainty
        The box and the held-out rods (:func:`load_uncertainty`).
    settings : DesignSettings, optional
        The design problem's options (default: design (iii)'s with
        :data:`~workbench.core.defaults.ROBUST_TAPS` taps (m channels:
        :data:`~workbench.core.defaults.ROBUST_MIMO_TAPS` and g
        :data:`~workbench.core.defaults.MIMO_DESIGN_G`) and ``gamma_max``
        :data:`~workbench.core.defaults.ROBUST_GAMMA_MAX`): ``gamma_max`` bounds the
        worst rod's margin, ``weight`` weighs the nominal rate at ``omega_r`` against
        it (the trade-off: the cost is ``gamma + weight |Q (1 - P L)|(omega_r)``).
    robust : RobustSettings, optional
        The scenario set's and the certificate's options.
    backend, solver : str
        The backend (cvxpy or casadi) and its solver.
    loop : InnerLoop, optional
        The nominal inner loop of one or m channels (default: designed on
        MIDR(``order``) of the nominal rod for the channel set ``inputs``, ``outputs``).
    order : int
        MIDR order of the nominal design model.
    inputs, outputs : int, str or sequence of int, optional
        The channel set of the default loop (the paper's 1 and 2 by default;
        ``"1,2,3,4"`` both for the 4x4 problem; ignored with ``loop``).
    certify : bool
        Check the held-out rods (:func:`held_out_check`).
    progress : callable, optional
        Called with a line of text after each round.

    Returns
    -------
    RobustDesign
    """
    from ..control.innerloop import InnerLoop
    from ..model.analysis import design_model

    robust = robust if robust is not None else RobustSettings()
    if loop is None:
        chosen = {k: v for k, v in (("inputs", inputs), ("outputs", outputs)) if v is not None}
        loop = InnerLoop.design(design_model(uncertainty.rod, order, **chosen))  # type: ignore[arg-type]
    if settings is None:
        settings = robust_settings(loop.m)
    start = time.perf_counter()
    problem = DesignProblem.from_loop(loop, settings)
    with threadpool_limits(limits=1):  # small dense algebra: threads only cost here
        plants = _Plants(uncertainty, loop, problem)
        found = _rounds(problem, plants, robust, backend, solver, progress)
        result, X, rounds, converged, worst, worst_margin, history = found
        nominal = _on_nominal(problem, result)
        seconds = time.perf_counter() - start
        held = None
        if certify and result.l is not None:
            held = held_out_check(uncertainty, loop, problem, result.l, robust)
    return RobustDesign(
        result, nominal, problem, loop, uncertainty, uncertainty.values(X), rounds, converged,
        uncertainty.values(worst), worst_margin, history, held, seconds,
    )  # fmt: skip


def _rounds(
    problem: DesignProblem,
    plants: _Plants,
    robust: RobustSettings,
    backend: str,
    solver: str | None,
    progress: Callable[[str], None] | None,
) -> tuple[DesignResult, np.ndarray, int, bool, np.ndarray, float, list[dict[str, float]]]:
    """The scenario set's rounds: solve, search the worst rod, add it, until none is above."""
    dim = plants.u.dim
    X = np.vstack([_vertices(dim), _sobol(dim, robust.samples, robust.seed)])
    P = plants(X)
    search = _sobol(dim, robust.search, robust.seed + 1)
    P_search = plants(search)  # the search sample's plants do not depend on L
    history: list[dict[str, float]] = []
    result, worst, worst_margin, converged = None, X[0], math.inf, False
    rounds = 0
    for rounds in range(1, robust.rounds + 1):
        t0 = time.perf_counter()
        result = solve_scenarios(problem, P, backend, solver)
        if result.l is None or result.hinf is None:
            break
        gamma, taps = float(result.hinf), result.l
        sampled = scenario_margins(problem, taps, P_search)
        starts = search[np.argsort(-sampled)[: robust.starts]]
        found = worst_rod(partial(plants.first_margin, taps), starts, SEARCH_EVALUATIONS * dim)
        worst, worst_margin = found[0][1], found[0][0]
        history.append({
            "round": rounds, "scenarios": len(X), "gamma": gamma,
            "worst_margin": worst_margin, "seconds": time.perf_counter() - t0,
        })  # fmt: skip
        if progress is not None:
            progress(
                f"round {rounds}: {len(X)} rods, gamma {gamma:.6f}, worst rod found "
                f"{worst_margin:.6f} ({time.perf_counter() - t0:.1f} s)"
            )
        new = [x for m, x in found if m > gamma + robust.tol]
        if not new:
            converged = True
            break
        X = np.vstack([X, *new])
        P = np.vstack([P, plants(np.array(new))])
    assert result is not None
    return result, X, rounds, converged, worst, worst_margin, history


def _on_nominal(problem: DesignProblem, result: DesignResult) -> DesignResult:
    """The scenario result's taps measured on the nominal problem (its own dual bound kept)."""
    g, omega_r = problem.values()
    return DesignResult.assemble(
        problem, _report(result), g, omega_r, coefficients=result.l, dual_bound=result.dual_bound
    )


def _report(result: DesignResult) -> Any:
    from ..design.result import SolveReport

    r = result
    return SolveReport(
        r.method, r.backend, r.solver, r.status, r.success, r.infeasible, r.iterations,
        r.solve_seconds,
    )  # fmt: skip


def held_out_check(
    uncertainty: Uncertainty,
    loop: Any,
    problem: DesignProblem,
    taps: np.ndarray,
    robust: RobustSettings | None = None,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: TextIO | None = None,
) -> HeldOut:
    """The all-frequency margin of L on the held-out rods of ``uncertainty``.

    Each rod is a task of the sweep engine (:class:`~workbench.sweep.heldout.HeldOutRods`
    through :func:`workbench.sweep.run.run_tasks`): in this process, on ``workers`` local
    processes or on the Dask cluster at ``scheduler``, the same margins on each.

    Parameters
    ----------
    uncertainty : Uncertainty
        Its draws (the sweep engine's) are the held-out rods.
    loop : InnerLoop
        The nominal inner loop.
    problem : DesignProblem
        The nominal problem (its Q-filter).
    taps : numpy.ndarray
        L's taps.
    robust : RobustSettings, optional
        ``bound`` and ``held_out`` (how many rods).
    workers : int
        Local processes (1: this process), as ``workbench sweep --workers``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``), as ``workbench sweep --scheduler``.
    progress : text stream, optional
        Where the progress line goes (``held-out: n/N rods ...``; None: nowhere).

    Returns
    -------
    HeldOut

    Raises
    ------
    RunFailure
        When the margin of a rod could not be computed (its error line).
    """
    robust = robust if robust is not None else RobustSettings()
    start = time.perf_counter()
    values = uncertainty.held_out()
    if robust.held_out is not None:
        values = values[: robust.held_out]
    rods = HeldOutRods(
        loop, problem.qfilter, taps, uncertainty, problem.sample_time,
        powers=None if problem.scalar else problem.powers,
    )  # fmt: skip
    tasks = rods.tasks(values)
    got = run_tasks(
        tasks, function=rods, workers=workers, scheduler=scheduler, progress=progress,
        what="held-out", unit="rods",
    )  # fmt: skip
    failed = [t for t in tasks if got[t.key][1] is not None]
    if failed:
        shown = ", ".join(f"{x:g}" for x in failed[0].params["values"])
        raise RunFailure(
            f"held-out check: {len(failed)} of {len(tasks)} rods failed; the first, "
            f"rod {failed[0].number} ({shown}): {got[failed[0].key][1]}"
        )
    results = [got[t.key][0] or {} for t in tasks]
    margins = np.array([float(r["margin"]) for r in results])
    lumped = max((float(r["lumped"]) for r in results), default=0.0)
    worst = int(np.argmax(margins))
    top = float(margins[worst])
    return HeldOut(
        draws=len(values), converge=int(np.sum(margins < 1.0)), max_margin=top,
        worst_rod=uncertainty.describe(values[worst]), bound=robust.margin_bound,
        passed=bool(top <= robust.margin_bound), seed=uncertainty.seed, margins=margins,
        lumped=lumped, seconds=time.perf_counter() - start,
    )  # fmt: skip
