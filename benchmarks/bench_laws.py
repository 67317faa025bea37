"""Benchmark: time per trial of each learning law at 1200 samples, against the paper's law.

Every law of :mod:`workbench.laws` is built for the paper's inner loop and a
trial of 1200 samples with limits [-20, 40] W, and given the signals of a trial
of the ``pde`` plant under the Section V protocol. What is timed is the update
``v_{k+1} = f(trial k)`` a run pays after every trial; the baseline, measured
in the same run and interleaved with it (medians), is the paper's update
``Q(v + L e)``. The data-driven law is timed at the two updates it has: the
one after its excitation trials (identification and the first robust design)
and a learning trial's (the new pair checked and added, the estimate, and a
redesign: ``redesign_tol = 0`` forces it, the worst case); each on a copy of
the law's state, so every repeat does the same work.

Targets (ratios to the paper's update; the trial itself lasts 1200 s on the rig):

=================================  =========  ====================================
update                              target     why
=================================  =========  ====================================
p-type, inverse-model               <= 5x      a filter, as the paper's
norm-optimal                        <= 50x     two triangular solves with the
                                               Cholesky factor of H, kept
gradient                            <= 300x    two simulations of the loop
constrained                         <= 3000x   a sparse QP (Clarabel), banded KKT
data-driven, learning trial         <= 5000x   least squares and one SOCP
data-driven, identification         <= 5000x   the same, once
=================================  =========  ====================================

and norm-optimal's update at least 10x faster than solving the same P x P
system afresh (``numpy.linalg.solve``), as a naive implementation would every
trial. Exit code 1 when a target is missed.

Run: ``python benchmarks/bench_laws.py [--quick]``.
"""

from __future__ import annotations

import copy
import statistics
import time
from collections.abc import Callable

import numpy as np
from benchlib import Row, interleaved, main_for, ratio_row

P = 1200
LIMITS = (-20.0, 40.0)
#: Ratio targets against the paper's update.
TARGETS = {
    "p-type": 5.0,
    "inverse-model": 5.0,
    "norm-optimal": 50.0,
    "gradient": 300.0,
    "constrained": 3000.0,
    "data-driven, learning trial": 5000.0,
    "data-driven, identification": 5000.0,
}
NAIVE_SPEEDUP = 10.0


def _copies(law, signals, baseline, repeat):
    """Median time of ``law.next_input`` on a fresh copy of the law, interleaved with
    the baseline (the copy is made outside the timing)."""
    mine, base = [], []
    for _ in range(repeat):
        c = copy.deepcopy(law)
        t0 = time.perf_counter()
        c.next_input(signals)
        mine.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        baseline()
        base.append(time.perf_counter() - t0)
    return statistics.median(mine), statistics.median(base)


def rows(quick: bool = False) -> list[Row]:
    from workbench.control.innerloop import InnerLoop
    from workbench.design import DesignProblem, DesignSettings, solve
    from workbench.laws import LAWS, LawContext, make_law
    from workbench.laws._model import TrialModel
    from workbench.plants import make_plant
    from workbench.runner.trials import TrialSettings, run_trials
    from workbench.signals.disturbances import DisturbanceSettings
    from workbench.signals.reference import default_reference

    repeat = 3 if quick else 7
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    learning = solve(problem).learning_filter
    settings = TrialSettings(trials=6, u_min=LIMITS[0], u_max=LIMITS[1])
    ctx = LawContext(loop, P, settings.limits, problem.qfilter, learning)
    ref = default_reference(P)
    # the data-driven law through six trials of pde: its state before its updates after
    # trials 3 (identification) and 6 (a learning trial; 5 is the disturbance, left out)
    dd = make_law("data-driven", ctx, {"redesign_tol": 0.0})
    states = {}

    def keep(trial, total):
        if trial.k in (3, 6):
            states[trial.k] = (copy.deepcopy(dd), trial)

    run = run_trials(
        make_plant("pde"),
        loop,
        problem.qfilter,
        learning,
        ref,
        DisturbanceSettings(seed=1),
        settings,
        law=dd,
        progress=keep,
    )
    signals = run.trials[-1].signals
    paper = make_law("paper", ctx)
    sig_paper = {n: signals[n] for n in paper.needs}

    def baseline() -> None:
        paper.next_input(sig_paper)

    # a naive norm-optimal: a fresh dense solve of H = G^T G + w I every trial
    g = TrialModel(loop, P).matrix("y")
    h = g.T @ g + 0.1 * np.eye(P)
    rhs = g.T @ signals["e_measured"]

    def naive_solve() -> None:
        np.linalg.solve(h, rhs)

    out: list[Row] = []
    fast = naive = None
    for name in LAWS:
        if name in ("paper", "data-driven"):
            continue
        law = make_law(name, ctx, {"margin": 2.0} if name == "constrained" else {})
        sig = {n: signals[n] for n in law.needs}

        def update(law=law, sig=sig) -> None:  # type: ignore[no-untyped-def]
            law.next_input(sig)

        fns: dict[str, Callable[[], object]] = {"law": update, "paper": baseline}
        if name == "norm-optimal":
            fns["naive"] = naive_solve
        t = interleaved(fns, repeat=repeat)
        if name == "norm-optimal":
            fast, naive = t["law"], t["naive"]
        out.append(
            ratio_row(
                f"{name}: update per trial, {P} samples",
                t["law"],
                t["paper"],
                TARGETS[name],
                "paper's Q(v + L e)",
            )
        )
    # the data-driven law's two updates, each on a copy of its state before it

    for k, label in ((3, "identification"), (6, "learning trial")):
        state, trial = states[k]
        sig = {n: trial.signals[n] for n in state.needs}
        mine, base = _copies(state, sig, baseline, max(3, repeat // 2))
        key = f"data-driven, {label}"
        out.append(
            ratio_row(
                f"{key}: update per trial, {P} samples",
                mine,
                base,
                TARGETS[key],
                "paper's Q(v + L e)",
            )
        )
    assert fast is not None and naive is not None  # measured interleaved, above
    out.append(
        ratio_row(
            "norm-optimal's update (Cholesky factor kept) against a dense solve per trial",
            fast,
            naive,
            1.0 / NAIVE_SPEEDUP,
            "numpy.linalg.solve of the P x P system",
        )
    )
    return out


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
