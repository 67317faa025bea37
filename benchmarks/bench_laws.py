"""Benchmark: time per trial of each learning law at 1200 samples, against the paper's law.

For every law of :mod:`workbench.laws`: the one-time build (factorisations,
the sparse QP's matrices) and the update ``v_{k+1} = f(trial k)`` per trial,
as a ratio to the paper's ``Q(v + L e)`` measured in the same run, next to the
time of one lifted trial of the design plant. Targets (exit 1 when missed):

- norm-optimal's update, which reuses the Cholesky factor of H, at least 10x
  faster than solving the same P x P system afresh (``numpy.linalg.solve``)
  as a naive implementation would every trial;
- every law's update within 30 s per trial (the rig's trial lasts 1200 s).

Run: ``python benchmarks/bench_laws.py``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from workbench.analysis import design_model
from workbench.disturbances import DisturbanceSettings
from workbench.innerloop import InnerLoop
from workbench.laws import LAWS, LawContext, make_law
from workbench.laws._model import TrialModel
from workbench.learning import LearningFilter
from workbench.plants import make_plant
from workbench.qfilter import QFilter
from workbench.reference import default_reference
from workbench.trials import TrialSettings, run_trials

P = 1200


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def data_driven(loop, ctx, ref, qfilter, learning):
    """Its identification and design happen in one update (build); the rest are Q(v + aLe)."""
    times = []

    class Timed:
        def __init__(self, law):
            self.law, self.name, self.needs = law, law.name, law.needs

        def next_input(self, signals):
            t0 = time.perf_counter()
            out = self.law.next_input(signals)
            times.append(time.perf_counter() - t0)
            return out

        def describe(self):
            return self.law.describe()

    law = make_law("data-driven", ctx)
    n = int(law.params["excite_trials"])
    run_trials(
        make_plant("design"),
        loop,
        qfilter,
        learning,
        ref,
        DisturbanceSettings(),
        TrialSettings(trials=n + 4),
        law=Timed(law),
    )
    return ("data-driven", times[n], min(times[n + 1 :]))


def main() -> int:
    loop = InnerLoop.design(design_model())
    qfilter = QFilter()
    learning = LearningFilter(np.linspace(2.0, 0.1, 20))  # a stand-in L of the paper's size
    settings = TrialSettings(trials=2, u_min=-20.0, u_max=40.0)
    ctx = LawContext(loop, P, settings.limits, qfilter, learning)
    ref = default_reference(P)
    run = run_trials(
        make_plant("design"),
        loop,
        qfilter,
        learning,
        ref,
        DisturbanceSettings(),
        settings,
    )
    signals = run.trials[-1].signals
    t_trial = best(
        lambda: run_trials(
            make_plant("design"),
            loop,
            qfilter,
            learning,
            ref,
            DisturbanceSettings(),
            TrialSettings(trials=1),
        ),
        3,
    )
    rows = []
    for name in LAWS:
        if name == "data-driven":
            rows.append(data_driven(loop, ctx, ref, qfilter, learning))
            continue
        t0 = time.perf_counter()
        law = make_law(name, ctx)
        build = time.perf_counter() - t0
        sig = {n: signals[n] for n in law.needs}
        update = best(
            lambda law=law, sig=sig: law.next_input(sig), 3 if name == "constrained" else 7
        )
        rows.append((name, build, update))
    paper = dict((r[0], r[2]) for r in rows)["paper"]
    print(f"{P} samples; one lifted trial of the design plant: {t_trial * 1e3:.1f} ms")
    print("(data-driven: 'build' is its identification and design, in the update after")
    print(" its excitation trials)")
    print(f"{'law':14s} {'build s':>9s} {'update ms':>10s} {'x paper':>9s}")
    for name, build, update in rows:
        print(f"{name:14s} {build:9.3f} {update * 1e3:10.2f} {update / paper:9.1f}")
    # the naive norm-optimal: a fresh dense solve of H every trial
    g = TrialModel(loop, P).matrix("y")
    h = g.T @ g + 0.1 * np.eye(P)
    rhs = g.T @ signals["e_measured"]
    naive = best(lambda: np.linalg.solve(h, rhs), 3)
    fast = dict((r[0], r[2]) for r in rows)["norm-optimal"]
    print(
        f"norm-optimal: factored once {fast * 1e3:.2f} ms, dense solve per trial "
        f"{naive * 1e3:.2f} ms, ratio {naive / fast:.1f}x (target >= 10x)"
    )
    failed = naive / fast < 10 or any(u > 30.0 for _, _, u in rows)
    if failed:
        print("TARGET MISSED", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
