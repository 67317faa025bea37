"""Problem (38) for a set of plants: the robust design's scenario problem, apart from any solver.

For plants ``P_1 .. P_n`` (the closed loops of the nominal inner loop around
rods 1 .. n) the constraints ``sigma_max(Q (I - P_k L)) <= gamma`` on the
design grid for every k are the nominal problem's constraints with more rows:
the grid repeated once per plant, P stacked, Q repeated. So the robust problem
is a :class:`~workbench.design.problem.DesignProblem` whose rows are
(plant, frequency) pairs (:func:`scenario_problem`), solved by the same
backends (cvxpy, CasADi) and certified by the same dual bound; the bound
``sigma_max(L) <= g`` does not depend on the plant and is posed once per
frequency (``bound_rows``), the convergence term at ``omega_r`` is the
nominal plant's (``pwy``), with its weight (``DesignSettings.weight``).

The plant k of a rod is what the robustness study computes
(:class:`workbench.model.truth.LoopGrid` around
:func:`workbench.model.truth.exact_plant`): the sampled PDE of the rod in the
loop whose gains were designed on the nominal model (:func:`scenario_responses`).
:func:`closed_loop` realises that loop in state space, so that
:func:`exact_margin` gives ``max sigma_max(Q (I - P L))`` over all frequencies
(:func:`workbench.design.hinfnorm.hinf_exact`), the certificate of a held-out rod
(:func:`rod_margin`).

Every piece is written once for m channels; one channel is the 1 x 1 case (the
fast paths of the SOCP and of the scalar truth plant chosen by shape). For the
4x4 problem the truth plant is the PDE's 4 x 4 transfer matrix from the heaters
to the midpoints of the loop's channel set (:func:`truth_plant`), the loop the
nominal 4x4 inner loop, the margin ``sigma_max`` and the scenario problem the
SDP (cvxpy) or the NLP (CasADi) of the m-channel design.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError
from ..model.rod import Rod
from ..model.truth import LoopGrid, ModalPlant, Segments, exact_plant
from .certify import ExchangeRules
from .conic import clarabel_socp
from .grid import sigma_max
from .hinfnorm import ExactNorm, hinf_exact
from .problem import DesignProblem
from .result import DesignResult, SolveReport
from .solve import solve

#: Frequencies of each plant in the first working set of :func:`solve_scenarios`.
WORKING_INITIAL = 32
#: The same for m > 1 channels: an LMI costs an SDP far more than a cone row the SOCP, and
#: few rows of each plant are active at the optimum.
WORKING_INITIAL_MATRIX = 8
#: Excess of a row's residual over gamma (or of |L| over g, relative) for which it joins.
WORKING_TOL = 1e-9
#: Rows of a violated plant within this of gamma join the working set with the violated ones.
WORKING_NEAR = 5e-3
#: Most working sets of :func:`solve_scenarios`.
WORKING_ROUNDS = 30
#: Modes of a truth plant whose discrete pole is below this are lumped into its delay term
#: for the all-frequency margin (the realisation of the loop stays well conditioned); the
#: change of G they make is bounded and reported (:func:`lumped_plant`).
LUMP = 1e-4
#: Singular values of a mode's residue below this, relative to its largest, are not states of
#: :func:`plant_realisation`.
RANK = 1e-12

__all__ = [
    "scenario_responses",
    "scenario_problem",
    "solve_scenarios",
    "scenario_margins",
    "loop_channels",
    "truth_plant",
    "plant_realisation",
    "closed_loop",
    "lumped_plant",
    "exact_margin",
    "held_out_margin",
    "rod_margin",
    "LUMP",
]


def loop_channels(loop: Any) -> tuple[Segments, Segments]:
    """The heaters and midpoints (segments from 1) of an inner loop's channels.

    One channel: two ints (the paper's 1 and 2 for a LoopGrid, which carries no
    model); m channels: two tuples, as :func:`~workbench.model.truth.exact_plant` takes them.
    """
    model = getattr(loop, "model", None)
    if model is None:
        if getattr(loop, "m", 1) > 1:
            raise OptionError("loop", "an inner loop (with its model's channels)", type(loop))
        return defaults.INPUT_SEGMENT, defaults.OUTPUT_SEGMENT
    ins, outs = tuple(model.input_segments), tuple(model.output_segments)
    return (ins[0], outs[0]) if len(ins) == 1 else (ins, outs)


def truth_plant(loop: Any, rod: Rod, sample_time: float | None = None) -> ModalPlant:
    """The exact sampled PDE of ``rod`` on the channels of ``loop`` (1 x 1 or m x m).

    Parameters
    ----------
    loop : InnerLoop
        The inner loop (its model's channel set and T_s).
    rod : Rod
        The truth rod.
    sample_time : float, optional
        T_s, s (default the loop's).

    Returns
    -------
    ModalPlant
    """
    ts = grid_sample_time(loop) if sample_time is None else float(sample_time)
    return exact_plant(rod, *loop_channels(loop), ts)


def scenario_responses(
    loop: Any,
    rods: Sequence[Rod],
    omega: np.ndarray,
    input_segment: Segments | None = None,
    output_segment: Segments | None = None,
    sample_time: float | None = None,
) -> np.ndarray:
    """``P_k(e^{j omega})`` of the nominal inner loop around the exact sampled PDE of each rod.

    Parameters
    ----------
    loop : InnerLoop or LoopGrid
        The inner loop designed on the nominal model (one or m channels), or its
        terms on ``omega`` (:class:`~workbench.model.truth.LoopGrid`).
    rods : sequence of Rod
        The rods.
    omega : numpy.ndarray
        Frequencies, rad/sample.
    input_segment, output_segment : int or sequence of int, optional
        The channels (from 1; default the loop's, :func:`loop_channels`).
    sample_time : float, optional
        T_s, s (default the loop's).

    Returns
    -------
    numpy.ndarray
        ``(len(rods), len(omega))`` (one channel) or ``(len(rods), len(omega), m, m)``
        complex, dimensionless.
    """
    grid = loop if isinstance(loop, LoopGrid) else LoopGrid(loop, omega)
    ts = float(grid_sample_time(loop) if sample_time is None else sample_time)
    ins, outs = input_segment, output_segment
    if ins is None or outs is None:
        own_ins, own_outs = loop_channels(loop)
        ins = own_ins if ins is None else ins
        outs = own_outs if outs is None else outs
    shape = (grid.omega.size,) if grid.m == 1 else (grid.omega.size, grid.m, grid.m)
    out = np.empty((len(rods), *shape), complex)
    for k, rod in enumerate(rods):
        plant = exact_plant(rod, ins, outs, ts)
        out[k] = grid.response(plant.at(grid.q))
    return out


def grid_sample_time(loop: Any) -> float:
    """T_s of an inner loop (s); a LoopGrid carries none: the default one."""
    model = getattr(loop, "model", None)
    return float(model.sample_time) if model is not None else defaults.SAMPLE_TIME


def _stacked(nominal: DesignProblem, responses: np.ndarray) -> np.ndarray:
    """The nominal plant and ``responses`` on the nominal grid, ``(n + 1, K, m, m)``."""
    K, m = nominal.omega.size, nominal.m
    P = np.asarray(responses, complex)
    if P.ndim == 2 and m == 1:
        P = P.reshape(P.shape[0], K, 1, 1)
    if P.ndim != 4 or P.shape[1:] != (K, m, m):
        shape = f"shape (n, {K}) or (n, {K}, m, m)"
        raise OptionError("responses", f"plants on the grid, {shape}", P.shape)
    return np.concatenate([nominal.Pm[None], P])


def scenario_problem(
    nominal: DesignProblem, responses: np.ndarray, rows: np.ndarray | None = None
) -> DesignProblem:
    """The design problem whose rows are the nominal plant's and those of ``responses``.

    Parameters
    ----------
    nominal : DesignProblem
        The nominal problem: its settings, Q, grid, P_wy (rows of the first plant,
        the convergence term, the all-frequency norm).
    responses : numpy.ndarray
        ``(n, K)`` (one channel) or ``(n, K, m, m)``: further plants on the
        nominal grid.
    rows : numpy.ndarray, optional
        ``(n + 1, K)`` booleans: the (plant, frequency) rows to pose (a working set;
        default all). ``sigma_max(L) <= g`` is posed on the rows of the first plant.

    Returns
    -------
    DesignProblem
        Its rows plant-major. Its ``hinf`` is the largest ``sigma_max(Q (I - P_k L))``
        over its rows.
    """
    P = _stacked(nominal, responses)
    n, K, m = P.shape[0], P.shape[1], nominal.m
    keep = np.ones((n, K), bool) if rows is None else np.asarray(rows, bool).reshape(n, K)
    omega = np.broadcast_to(nominal.omega, (n, K))[keep]
    settings = replace(nominal.settings)
    object.__setattr__(settings, "grid", omega.size)  # a stack of grids, not a user's grid
    bound = np.zeros((n, K), bool)
    bound[0] = True
    Pk = P[keep]
    return DesignProblem(
        nominal.pwy,
        settings,
        nominal.sample_time,
        nominal.pwy_ss,
        omega=omega,
        P=Pk if m > 1 else Pk[:, 0, 0],
        scalar=nominal.scalar,
        bound_rows=bound[keep],
    )


def _solve(problem: DesignProblem, backend: str, solver: str | None) -> DesignResult:
    """One working set's solve: the cvxpy backend with Clarabel hands the SOCP to Clarabel
    directly (as :func:`~workbench.design.certify.certify_dense` does), the others by
    :func:`~workbench.design.solve.solve`."""
    if backend == "cvxpy" and problem.scalar and (solver or "CLARABEL").upper() == "CLARABEL":
        return clarabel_socp(problem).assemble()
    return solve(problem, backend, solver)


def solve_scenarios(
    nominal: DesignProblem,
    responses: np.ndarray,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    initial: int | None = None,
) -> DesignResult:
    """The optimum of the scenario problem (every plant, every grid frequency) by a working set.

    Most of the ``(n + 1) K`` rows are inactive at the optimum: the problem is solved
    on a working set of rows (``initial`` frequencies of the nominal grid for every
    plant, log- and evenly spaced, :meth:`ExchangeRules.first
    <workbench.design.certify.ExchangeRules.first>`), the taps are measured on every
    row, the rows violated by more than :data:`WORKING_TOL` join, until none is. A
    working set has fewer constraints, so the dual bound of its problem is a lower
    bound for the whole one; the taps then satisfy every row, and the result is
    measured and verified on the whole scenario problem.

    Parameters
    ----------
    nominal : DesignProblem
        The nominal problem.
    responses : numpy.ndarray
        The other plants on the nominal grid (see :func:`scenario_problem`).
    backend, solver : str
        Either backend and its solver.
    initial : int, optional
        Frequencies of each plant in the first working set (default
        :data:`WORKING_INITIAL`, m > 1 :data:`WORKING_INITIAL_MATRIX`).

    Returns
    -------
    DesignResult
        On :func:`scenario_problem` of every row; ``iterations`` and
        ``solve_seconds`` summed over the working sets.
    """
    P = _stacked(nominal, responses)
    n, K, m = P.shape[0], P.shape[1], nominal.m
    if initial is None:
        initial = WORKING_INITIAL if m == 1 else WORKING_INITIAL_MATRIX
    work = np.zeros((n, K), bool)
    work[:, ExchangeRules(initial=min(initial, K)).first(K)] = True
    L0 = nominal.Q[None, :, None, None] * (np.eye(m) - P)  # residual of L = 1 (a guess)
    work[np.arange(n), sigma_max(L0.reshape(-1, m, m)).reshape(n, K).argmax(axis=1)] = True
    g, omega_r = nominal.values()
    iterations, seconds = 0, 0.0
    for _ in range(WORKING_ROUNDS):
        part = _solve(scenario_problem(nominal, responses, work), backend, solver)
        iterations += part.iterations or 0
        seconds += part.solve_seconds
        if part.l is None or part.hinf is None:
            return part
        gamma = float(part.hinf)
        L = nominal.response(part.l, nominal.omega)
        E = nominal.Q[None, :, None, None] * (np.eye(m) - P @ L[None])
        resid = sigma_max(E.reshape(-1, m, m)).reshape(n, K)
        over = resid > gamma + WORKING_TOL
        near = (resid > gamma - WORKING_NEAR) & over.any(axis=1, keepdims=True)
        if nominal.settings.bounded:
            abs_l = sigma_max(L)
            over_l = abs_l > g * (1.0 + WORKING_TOL)
            over[0] |= over_l
            near[0] |= (abs_l > g * (1.0 - WORKING_NEAR)) & over_l.any()
        if not (over & ~work).any():
            break
        # with the violated rows, the others of their plant (or of the bound) near gamma
        # (or g), the next working sets' active rows mostly: fewer rounds
        new = (over | near) & ~work
        work |= new
    whole = scenario_problem(nominal, responses)
    report = SolveReport(
        part.method, part.backend, part.solver, part.status, part.success, part.infeasible,
        iterations, seconds,
    )  # fmt: skip
    return DesignResult.assemble(
        whole, report, g, omega_r, coefficients=part.l, dual_bound=part.dual_bound
    )


def scenario_margins(nominal: DesignProblem, taps: np.ndarray, responses: np.ndarray) -> np.ndarray:
    """``max_i sigma_max(Q (I - P_k L))`` over the nominal grid, for each plant of ``responses``.

    Parameters
    ----------
    nominal : DesignProblem
        The nominal problem (grid, Q, the form of L).
    taps : numpy.ndarray
        The taps of L.
    responses : numpy.ndarray
        ``(n, K)`` or ``(n, K, m, m)`` plants on the nominal grid.

    Returns
    -------
    numpy.ndarray
        ``(n,)``, dimensionless.
    """
    K, m = nominal.omega.size, nominal.m
    P = np.asarray(responses, complex).reshape(-1, K, m, m)
    L = nominal.response(taps, nominal.omega)
    E = nominal.Q[None, :, None, None] * (np.eye(m) - P @ L[None])
    return sigma_max(E.reshape(-1, m, m)).reshape(P.shape[0], K).max(axis=1)


def plant_realisation(plant: ModalPlant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` with ``G(q) = C (qI - A)^{-1} B`` for a modal truth plant.

    A state per mode (for m channels, one per rank of its residue, by its SVD: the
    PDE's residues are of rank one) and the delay term's states (one per input).

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (r, r), ``B`` (r, m), ``C`` (p, r).
    """
    p = np.asarray(plant.poles, float)
    if plant.siso:
        Ap = np.diag(np.r_[p, 0.0])
        Bp = np.r_[np.asarray(plant.gains, float), 1.0].reshape(-1, 1)
        Cp = np.r_[np.ones(p.size), plant.delay_gain].reshape(1, -1)
        return Ap, Bp, Cp
    gains = np.asarray(plant.gains, float)
    rows, m = gains.shape[1], gains.shape[2]
    poles: list[float] = []
    ins, outs = [np.zeros((0, m))], [np.zeros((rows, 0))]
    for pole, r in zip(p, gains, strict=True):
        u, s, vt = np.linalg.svd(r)
        rank = int(np.sum(s > RANK * s[0])) if s[0] > 0 else 0
        poles += [float(pole)] * rank
        ins.append(s[:rank, None] * vt[:rank])
        outs.append(u[:, :rank])
    Ap = np.diag(np.r_[poles, np.zeros(m)])
    Bp = np.vstack([*ins, np.eye(m)])
    Cp = np.hstack([*outs, np.asarray(plant.delay_gain, float).reshape(rows, m)])
    return Ap, Bp, Cp


def closed_loop(loop: Any, plant: ModalPlant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the inner loop (gains of ``loop``) around the sampled ``plant``, w -> y.

    The plant ``G(q) = sum_i R_i / (q - p_i) + D / q`` is realised by its modes and
    its delay states (:func:`plant_realisation`); the
    controller is the observer (20) with the law (16),
    ``u = N w - [K_s, I] zhat``, ``zhat+ = A_a zhat + B_a u + K_L (y - C_a zhat)``.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop of one or m channels (designed on the nominal model).
    plant : ModalPlant
        The sampled truth plant on the loop's channels (1 x 1 or m x m).

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (n, n), ``B`` (n, m), ``C`` (m, n) of ``P_true = C (qI - A)^{-1} B``.
    """
    Ap, Bp, Cp = plant_realisation(plant)
    m = loop.Ba.shape[1]
    if Bp.shape[1] != m or Cp.shape[0] != m:
        raise OptionError(
            "plant", f"a plant of the loop's {m} channels", (Cp.shape[0], Bp.shape[1])
        )
    Aa, Ba, Ca = loop.Aa, loop.Ba, loop.Ca
    K = np.hstack([loop.Ks, np.eye(m)])
    KL = np.asarray(loop.KL).reshape(-1, m)
    N = np.asarray(loop.N, float).reshape(m, m)
    A = np.block([[Ap, -Bp @ K], [KL @ Cp, Aa - Ba @ K - KL @ Ca]])
    B = np.vstack([Bp @ N, Ba @ N])
    C = np.hstack([Cp, np.zeros((m, Aa.shape[0]))])
    return A, B, C


def lumped_plant(plant: ModalPlant, below: float = LUMP) -> tuple[ModalPlant, float]:
    """``plant`` with its modes of pole below ``below`` lumped into the delay term.

    ``R / (q - p) = R / q + R p / (q (q - p))``: on the unit circle the change is at
    most ``||R|| p / (1 - p)`` per mode lumped (``|R|`` for one channel, the largest
    singular value for m); their sum (K/W) is returned with it.
    """
    fast = plant.poles < below
    gains = np.asarray(plant.gains)
    size = np.abs(gains[fast]) if plant.siso else np.linalg.norm(gains[fast], 2, axis=(1, 2))
    bound = float(np.sum(size * plant.poles[fast] / (1.0 - plant.poles[fast])))
    moved = float(gains[fast].sum()) if plant.siso else gains[fast].sum(axis=0)
    lumped = ModalPlant(
        plant.poles[~fast], gains[~fast], plant.delay_gain + moved,
        plant.sample_time, plant.name + f", modes below {below:g} lumped",
    )  # fmt: skip
    return lumped, bound


def exact_margin(
    loop: Any, qfilter: Any, taps: np.ndarray, plant: ModalPlant, powers: np.ndarray | None = None
) -> ExactNorm:
    """``sup_w sigma_max(Q (I - P_true L))`` over all frequencies for the truth ``plant``.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop designed on the nominal model.
    qfilter : QFilter
        The design's Q-filter.
    taps : numpy.ndarray
        Taps ``l_1 .. l_s`` of L (27); m channels: the ``len(powers) m m`` numbers of
        the matrices.
    plant : ModalPlant
        The sampled truth plant on the loop's channels.
    powers : numpy.ndarray, optional
        The powers of q of L's matrices (m channels, :attr:`DesignProblem.powers
        <workbench.design.problem.DesignProblem.powers>`).

    Returns
    -------
    ExactNorm
        See :func:`~workbench.design.hinfnorm.hinf_exact`.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the loop around this plant is unstable (no finite margin).
    """
    taps = np.asarray(taps, float)
    if powers is not None:
        m = int(loop.Ba.shape[1])
        taps = taps.reshape(np.size(powers), m, m)
    return hinf_exact(closed_loop(loop, plant), qfilter, taps, powers)


def held_out_margin(
    loop: Any, qfilter: Any, taps: np.ndarray, plant: ModalPlant, powers: Any = None
) -> tuple[float, float]:
    """The all-frequency margin of L on one truth plant: what one held-out rod costs.

    Parameters
    ----------
    loop : InnerLoop
        The nominal inner loop.
    qfilter : QFilter
        The design's Q-filter.
    taps : numpy.ndarray
        L's taps.
    plant : ModalPlant
        The truth plant (the sampled exact PDE of a held-out rod on the loop's channels,
        one or m); its modes of pole below :data:`LUMP` are lumped into the delay term first.
    powers : numpy.ndarray, optional
        The shifts of L's taps for several channels (the problem's ``powers``; None for one).

    Returns
    -------
    (float, float)
        ``sup_w |Q (1 - P L)|`` (inf if the loop is unstable on this plant) and the bound
        on ``|G - G_lumped|`` (K/W) from the modes lumped.
    """
    lumped, err = lumped_plant(plant)
    try:
        margin = float(exact_margin(loop, qfilter, taps, lumped, powers).value)
    except np.linalg.LinAlgError:  # an unstable loop on this rod: no finite margin
        margin = math.inf
    return margin, err


def rod_margin(
    loop: Any, problem: DesignProblem, taps: np.ndarray, rod: Rod
) -> tuple[float, float]:
    """The all-frequency margin of L on one truth rod, for one channel or m (a held-out rod).

    The rod's exact sampled PDE on the loop's channels (:func:`truth_plant`), its fast
    modes lumped (:func:`lumped_plant`), the loop around it (:func:`closed_loop`) and
    :func:`exact_margin`.

    Parameters
    ----------
    loop : InnerLoop
        The nominal inner loop.
    problem : DesignProblem
        The nominal problem (its Q-filter, T_s and the form of L).
    taps : numpy.ndarray
        L's taps.
    rod : Rod
        The truth rod.

    Returns
    -------
    margin : float
        ``sup_w sigma_max(Q (I - P L))`` (inf when the loop around the rod is unstable).
    lumped : float
        The bound on ``||G - G_lumped||`` (K/W) of the modes lumped.
    """
    plant = truth_plant(loop, rod, problem.sample_time)
    return held_out_margin(
        loop, problem.qfilter, taps, plant, None if problem.scalar else problem.powers
    )
