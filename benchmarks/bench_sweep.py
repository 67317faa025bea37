"""Benchmark of ``workbench sweep``: parallel speed-up and the cost of each execution path.

All in one run, against baselines measured in the same run:

1. 400 design-and-margin tasks (design (iii) for 400 values of g, each solved, and the
   convergence margin on the exact PDE of a perturbed rod): the whole study with
   ``--workers 2`` (a local process pool) against ``--workers 1`` (this process).
   Target: at least 1.7x on 2 cores.
2. Per-task overhead of the process pool and of the Dask path (a ``LocalCluster`` on
   127.0.0.1 with one worker process, started and stopped here), against calling the task
   function in a loop, measured on 400 cheap tasks (model facts of a cached model) from the
   first result to the last (the start-up of the workers is reported apart).
   Targets: pool below 5 ms per task, Dask below 15 ms per task.

The speed-up needs two idle cores. So that a miss on a shared machine can be told from a
slow pool, each run also reports the cores it actually obtained: the CPU time of its tasks
(the thread CPU time each task records) over the run's wall time (ideally 1.0 and 2.0), and the
load average before and after. Exit code 1 when a target is missed.

Run ``python benchmarks/bench_sweep.py [--tasks 400] [--frequencies 20000]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from workbench.sweep import TaskStore, parse_spec, run_study
from workbench.sweep.pool import LocalPool
from workbench.sweep.run import DaskExecutor, Executor, InProcess, _connect
from workbench.sweep.task import clear_cache, limit_threads, run_task

SPEEDUP_TARGET = 1.7
POOL_OVERHEAD_TARGET = 5e-3
DASK_OVERHEAD_TARGET = 15e-3


def design_spec(tasks: int, frequencies: int) -> str:
    return f"""
[study]
name = "bench_design_margin"
compute = ["design", "margin"]
[fixed]
method = "proposed"
frequencies = {frequencies}
truth_convection = "110 %"
truth_conductivity = "90 %"
[grid]
g = {{ start = 5, stop = 60, num = {tasks} }}
"""


def cheap_spec(tasks: int) -> str:
    return f"""
[study]
name = "bench_overhead"
compute = ["model"]
[grid]
truth_convection = {{ start = 100, stop = 200, num = {tasks} }}
"""


def _steady(executor: Executor) -> tuple[float, float, int]:
    """(seconds to the first result, seconds from the first to the last, results)."""
    t0 = time.perf_counter()
    times: list[float] = []

    def keep(task, result, error) -> None:  # noqa: ANN001
        if error is not None:
            raise SystemExit(f"bench_sweep: a task failed: {error}")
        times.append(time.perf_counter())

    try:
        executor.run(keep)
    finally:
        executor.close()
    return times[0] - t0, times[-1] - times[0], len(times)


def _cpu(folder: Path) -> float:
    """CPU seconds of the tasks stored in a study folder."""
    store = TaskStore(folder / "tasks.sqlite")
    try:
        return sum(float(r[1]["cpu_seconds"]) for r in store.results().values() if r[1])
    finally:
        store.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=400, help="tasks of each measurement")
    parser.add_argument(
        "--frequencies", type=int, default=20_000, help="dense grid of the margin (default 20000)"
    )
    args = parser.parse_args(argv)
    limit_threads()
    print(
        f"cores: {os.cpu_count()}, load average before: "
        + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    )
    misses = []

    # 1. speed-up of the whole study, 2 workers against 1
    study = parse_spec(design_spec(args.tasks, args.frequencies), "bench.toml")
    with tempfile.TemporaryDirectory() as tmp:
        clear_cache()
        t0 = time.perf_counter()
        run_study(study, Path(tmp) / "one", workers=1, progress=None)
        one = time.perf_counter() - t0
        cores_one = _cpu(Path(tmp) / "one") / one
        t0 = time.perf_counter()
        run_study(study, Path(tmp) / "two", workers=2, progress=None)
        two = time.perf_counter() - t0
        cores_two = _cpu(Path(tmp) / "two") / two
    ratio = one / two
    print(
        f"{args.tasks} design-and-margin tasks: 1 worker {one:.1f} s "
        f"({one / args.tasks * 1e3:.0f} ms/task, {cores_one:.2f} cores obtained), "
        f"2 workers {two:.1f} s ({cores_two:.2f} cores obtained): "
        f"{ratio:.2f}x (target >= {SPEEDUP_TARGET}x)"
    )
    print(
        f"  the machine gave the 2-worker run {cores_two / max(cores_one, 1e-9):.2f}x the CPU "
        "of the 1-worker run (2x on idle cores)"
    )
    if ratio < SPEEDUP_TARGET:
        misses.append(f"speed-up {ratio:.2f}x < {SPEEDUP_TARGET}x")

    # 2. per-task overhead of each path against the task function in a loop
    cheap = parse_spec(cheap_spec(args.tasks), "cheap.toml").tasks
    run_task(cheap[0].params, cheap[0].compute)  # the model, cached from here on
    t0 = time.perf_counter()
    for t in cheap:
        run_task(t.params, t.compute)
    direct = (time.perf_counter() - t0) / len(cheap)
    _, span, n = _steady(InProcess(cheap))
    process = span / (n - 1)
    start, span, n = _steady(LocalPool(cheap, 1))
    pool = span / (n - 1)
    print(
        f"per task: direct loop {direct * 1e3:.2f} ms, in-process executor "
        f"{process * 1e3:.2f} ms, pool (1 process) {pool * 1e3:.2f} ms "
        f"(+{(pool - direct) * 1e3:.2f} ms; start-up {start:.1f} s)"
    )
    if pool - direct > POOL_OVERHEAD_TARGET:
        misses.append(
            f"pool overhead {(pool - direct) * 1e3:.2f} ms > {POOL_OVERHEAD_TARGET * 1e3:.0f} ms"
        )
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        protocol="tcp",
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,
    ) as cluster:
        client = _connect(cluster.scheduler_address)
        try:
            start, span, n = _steady(DaskExecutor(cheap, client, cluster.scheduler_address))
        finally:
            client.close()
    dask = span / (n - 1)
    print(
        f"per task: Dask (LocalCluster, 1 worker process) {dask * 1e3:.2f} ms "
        f"(+{(dask - direct) * 1e3:.2f} ms; start-up {start:.1f} s)"
    )
    if dask - direct > DASK_OVERHEAD_TARGET:
        misses.append(
            f"Dask overhead {(dask - direct) * 1e3:.2f} ms > {DASK_OVERHEAD_TARGET * 1e3:.0f} ms"
        )
    print("load average after: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    if misses:
        print("MISSED: " + "; ".join(misses))
        return 1
    print("all targets met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
