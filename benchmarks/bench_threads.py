"""Benchmark: the BLAS threading policy of the workbench's own computations (issue 10).

The policy (:mod:`workbench.core.threads`, :data:`workbench.core.defaults.BLAS_THREADS` = 1)
against OpenBLAS's default of one thread per core, set for each run with
threadpoolctl (no environment variable), interleaved in the same process on
workloads the commands run:

* ``workbench model --order 12 --segments 16``'s work: MIDR(12) on 16 segments,
  minimal realisation, zeros, ZOH (mid-size dense linear algebra, 193 states);
* the dense certification of design (ii) on 100,000 frequencies;
* ten trials of design (iii) on the ``pde`` plant, in memory.

Target: under the policy every workload at most 1.1x its time with the default
threads (the policy may not cost anything beyond timing noise; where it wins,
the ratio is below 1).

Run ``python benchmarks/bench_threads.py [--quick]``.
"""

from __future__ import annotations

import os

from benchlib import Row, interleaved, main_for, ratio_row

TARGET = 1.1


def rows(quick: bool = False) -> list[Row]:
    from threadpoolctl import threadpool_limits

    from workbench.control.innerloop import InnerLoop
    from workbench.core import defaults
    from workbench.design import DesignProblem, DesignSettings, certify_dense, solve
    from workbench.model.analysis import design_model
    from workbench.model.rod import Rod
    from workbench.plants import make_plant
    from workbench.runner.trials import TrialSettings, run_trials
    from workbench.signals.disturbances import DisturbanceSettings
    from workbench.signals.reference import default_reference

    rod16 = Rod.paper().with_params(segments=16)
    loop = InnerLoop.paper()
    bounded = DesignSettings(method="hinf-bounded")
    proposed = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    learning = solve(proposed).learning_filter
    ref = default_reference()

    def model() -> None:
        dm = design_model(rod16, 12, 1, 4)
        dm.zeros, dm.discrete_zeros  # noqa: B018 - the analysis the command prints

    def certify() -> None:
        certify_dense(DesignProblem.from_loop(loop, bounded))

    def trials() -> None:
        run_trials(
            make_plant("pde"),
            loop,
            proposed.qfilter,
            learning,
            ref,
            DisturbanceSettings(),
            TrialSettings(),
        )

    cores = os.cpu_count() or 1
    out = []
    for name, fn in (
        ("MIDR(12), 16 segments, analysed", model),
        ("dense certification of (ii), 1e5 frequencies", certify),
        ("10 trials of (iii) on pde, in memory", trials),
    ):
        fn()  # warm-up

        def policy(fn=fn) -> None:
            with threadpool_limits(limits=defaults.BLAS_THREADS, user_api="blas"):
                fn()

        def default(fn=fn) -> None:
            with threadpool_limits(limits=cores, user_api="blas"):
                fn()

        t = interleaved({"policy": policy, "default": default}, repeat=3 if quick else 7)
        out.append(
            ratio_row(
                f"{name}: {defaults.BLAS_THREADS} BLAS thread (policy)",
                t["policy"],
                t["default"],
                TARGET,
                f"{cores} threads (OpenBLAS default)",
            )
        )
    return out


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
