"""Benchmark: ten ILC trials of 1200 samples, fast internal path against a per-sample loop.

Both paths run the same closed loop (plant, observer (20), control law (16),
saturation) and the same ILC law; the baseline drives the plant through the
Plant protocol one sample at a time in Python, the fast path is the lifted
simulation of :mod:`workbench.trials` that a linear internal plant offers.
Target: at least 10x (without limits; every sample that hits a limit adds a
vectorised correction). Run: ``python benchmarks/bench_trials.py``.
"""

from __future__ import annotations

import time

import numpy as np

from workbench.design import DesignProblem, DesignSettings, solve
from workbench.disturbances import DisturbanceSettings
from workbench.innerloop import InnerLoop
from workbench.plants import make_plant
from workbench.reference import default_reference
from workbench.trials import TrialSettings, run_trials


def timed(plant, loop, learning, qfilter, ref, settings) -> tuple[float, np.ndarray, int]:
    t0 = time.perf_counter()
    run = run_trials(plant, loop, qfilter, learning, ref, DisturbanceSettings(), settings)
    return time.perf_counter() - t0, run.metric("rms"), int(run.metric("saturated").sum())


def main() -> None:
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    learning = solve(problem).learning_filter
    ref = default_reference(1200)
    print("10 trials x 1200 samples, design (iii); seconds (best of 3 and of 7 runs), ratio")
    print(
        f"{'plant':8s} {'limits':>13s} {'saturated':>9s} {'per-sample':>11s} {'fast':>9s} "
        f"{'ratio':>7s} {'same':>5s}"
    )
    for limits in [(None, None), (-10.0, 30.0), (-5.0, 25.0)]:
        for spec in ["design", "midr:6", "pde"]:
            plant = make_plant(spec)
            fast = TrialSettings(u_min=limits[0], u_max=limits[1], fast=True)
            slow = TrialSettings(u_min=limits[0], u_max=limits[1], fast=False)
            t_fast, rms_fast, n_sat = min(
                (timed(plant, loop, learning, problem.qfilter, ref, fast) for _ in range(7)),
                key=lambda r: r[0],
            )
            t_slow, rms_slow, _ = min(
                (timed(plant, loop, learning, problem.qfilter, ref, slow) for _ in range(3)),
                key=lambda r: r[0],
            )
            same = bool(np.allclose(rms_fast, rms_slow, rtol=1e-9, atol=1e-12))
            lim = "none" if limits[0] is None else f"[{limits[0]:g}, {limits[1]:g}] W"
            print(
                f"{spec:8s} {lim:>13s} {n_sat:9d} {t_slow:11.3f} {t_fast:9.4f} "
                f"{t_slow / t_fast:6.1f}x {str(same):>5s}"
            )


if __name__ == "__main__":
    main()
