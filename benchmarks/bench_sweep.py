"""Benchmark of ``workbench sweep``: the robustness study, Dask against the local pool, overheads.

All against baselines measured in the same run; each row is printed as it is measured.

1. **The robustness study** (``studies/robustness.toml``: 1000 rods, 2000 tasks, 100 of
   them with trials) on 2 workers, today's task function against the one of commit
   7ff9183 (``sweep_baseline.py``: the margin on the whole dense grid, twice per task),
   both through the same pool, store and dataset. Run on a subset: every 25th task
   of the study (80 tasks, 4 with trials: the study's share; quick: every 100th, 20
   tasks, 2 with trials, twice the share, which brings the two closer), and
   extrapolated to the study as *start-up + 2000 x the time per task +
   the writing of the results*, each part measured on the subset's run (start-up: to
   the first result; time per task: from the first result to the last over the
   tasks between). Targets: at most 1/3 of the baseline (3x faster), and the
   subset's ``results.nc`` equal to the baseline's bit for bit.
2. **Dask against the local pool**, one worker process each, on the same real
   design-and-margin tasks of the study (the design cached after the first): the
   cluster started by :func:`workbench.sweep.cluster.local_cluster` (workers with
   glibc's allocator defaults). Target: the median CPU time per task on Dask at most
   1.2x the pool's, and the time per task from the first result to the last
   likewise (120 tasks, quick; 300 else). Not quick: the same with Dask's default
   nanny, whose ``MALLOC_TRIM_THRESHOLD_=65536`` these rows are about, reported.
3. **Speed-up** of 2 workers over 1 on design-and-margin tasks that each solve a
   design (design (iii) over g; 400 tasks, quick 10), each side on worker processes
   of the local pool, the time per task once each worker has given its first result
   (that one also starts the process and builds the model): at least 1.7x. It needs
   two idle cores; the row says how many the runs obtained (the tasks' CPU time over
   the wall time).
4. **Overhead per task** of the pool and of Dask on cheap tasks (model facts of a
   cached model), against the task function in a loop: pool below 5 ms, Dask below
   15 ms.

Run ``python benchmarks/bench_sweep.py [--quick]``.
"""

from __future__ import annotations

import copy
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from benchlib import ROOT, Row, main_for

import workbench.sweep.pool as pool_module
from workbench.sweep import load_spec, parse_spec, run_study
from workbench.sweep.cluster import local_cluster
from workbench.sweep.outputs import OUTPUTS
from workbench.sweep.pool import LocalPool
from workbench.sweep.run import DaskExecutor, Executor, _connect
from workbench.sweep.spec import Study, Task
from workbench.sweep.task import limit_threads, run_task

#: Seconds asked for in ``run_all.py --quick`` (its quick run took 120 s at load 12 on 2 cores).
QUICK_SECONDS = 50
#: The study of row 1.
ROBUSTNESS = ROOT / "studies" / "robustness.toml"
#: Row 1: at most this share of the baseline's time (3x faster).
STUDY_TARGET = 1 / 3
#: Row 2: Dask's time per task against the pool's.
DASK_TARGET = 1.2
SPEEDUP_TARGET = 1.7
POOL_OVERHEAD_TARGET = 5e-3
DASK_OVERHEAD_TARGET = 15e-3


def _load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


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


# -- 1. the robustness study against the baseline --------------------------------------------
def subset(study: Study, step: int) -> Study:
    """The study with every ``step``-th of its tasks (the dataset keeps the study's shape)."""
    part = copy.copy(study)
    part.tasks = study.tasks[::step]
    return part


def timed_study(study: Study, folder: Path, task_fn: Callable | None = None) -> dict[str, float]:
    """Run ``study`` on 2 workers (with ``task_fn`` in place of run_task); its phases, s."""
    stamps: list[float] = []
    saved = pool_module.run_task
    if task_fn is not None:
        pool_module.run_task = task_fn  # what the pool sends to its workers
    try:
        t0 = time.perf_counter()
        outcome, _ = run_study(
            study,
            folder,
            workers=2,
            progress=None,
            on_result=lambda t, ok: stamps.append(time.perf_counter()),
        )
        end = time.perf_counter()
    finally:
        pool_module.run_task = saved
    if outcome.failed or outcome.computed != len(study.tasks):
        raise SystemExit(f"bench_sweep: the subset study did not complete: {outcome}")
    n = len(stamps)
    return {
        "start": stamps[0] - t0,
        "per_task": (stamps[-1] - stamps[0]) / (n - 1),
        "finish": end - stamps[-1],
        "wall": end - t0,
        "tasks": n,
    }


def extrapolated(phases: dict[str, float], tasks: int) -> float:
    """Start-up + ``tasks`` x the time per task + the writing of the results, s."""
    return phases["start"] + (tasks - 1) * phases["per_task"] + phases["finish"]


def same_results(a: Path, b: Path) -> tuple[int, list[str]]:
    """(outputs compared, names that differ) between two study folders' results.nc."""
    import xarray as xr

    with (
        xr.open_dataset(a / "results.nc", engine="h5netcdf") as x,
        xr.open_dataset(b / "results.nc", engine="h5netcdf") as y,
    ):
        names = [n for n in x.data_vars if n in OUTPUTS and OUTPUTS[n].deterministic]
        differ = []
        for name in names:
            u, v = x[name].values, y[name].values
            same = u.tobytes() == v.tobytes() if u.dtype.kind == "f" else np.array_equal(u, v)
            if not same:
                differ.append(name)
    return len(names), differ


def study_rows(quick: bool, tmp: Path) -> Iterator[Row]:
    import sweep_baseline

    study = load_spec(ROBUSTNESS)
    total = len(study.tasks)
    step = 100 if quick else 25
    part = subset(study, step)
    n = len(part.tasks)
    trials = sum("trials" in t.compute for t in part.tasks)
    runs: dict[str, list[dict[str, float]]] = {"base": [], "mine": []}
    order = ["base", "mine"] if quick else ["base", "mine", "mine", "base"]
    for k, which in enumerate(order):
        fn = sweep_baseline.run_task if which == "base" else None
        runs[which].append(timed_study(part, tmp / f"study-{k}-{which}", fn))
    base = statistics.median(extrapolated(r, total) for r in runs["base"])
    mine = statistics.median(extrapolated(r, total) for r in runs["mine"])
    per = {w: statistics.median(r["per_task"] for r in rs) for w, rs in runs.items()}
    ratio = mine / base
    yield Row(
        f"robustness study, {total} tasks on 2 workers (extrapolated from {n}: every "
        f"{step}th, {trials} with trials)",
        f"<= {STUDY_TARGET:.3f}x (3x faster)",
        f"{ratio:.3f}x ({mine:.0f} s; {per['mine'] * 1e3:.0f} ms/task), {_load()}",
        f"task function of {sweep_baseline.COMMIT[:7]}: {base:.0f} s "
        f"({per['base'] * 1e3:.0f} ms/task)",
        bool(ratio <= STUDY_TARGET),
    )
    compared, differ = same_results(tmp / "study-0-base", tmp / "study-1-mine")
    yield Row(
        f"robustness subset ({n} tasks): results.nc against the baseline's",
        "bit for bit",
        f"{compared - len(differ)} of {compared} outputs identical"
        + (f" (differ: {', '.join(differ)})" if differ else ""),
        f"task function of {sweep_baseline.COMMIT[:7]}",
        not differ,
    )


# -- 2. Dask against the local pool on real tasks ---------------------------------------------
def _collect(executor: Executor) -> tuple[float, list[float], list[float]]:
    """Run ``executor``: (its start, the time of each result, the CPU s of each task)."""
    t0 = time.perf_counter()
    stamps: list[float] = []
    cpu: list[float] = []

    def keep(task, result, error) -> None:  # noqa: ANN001
        if error is not None:
            raise SystemExit(f"bench_sweep: a task failed: {error}")
        stamps.append(time.perf_counter())
        cpu.append(float(result["cpu_seconds"]))

    try:
        executor.run(keep)
    finally:
        executor.close()
    return t0, stamps, cpu


def _per_task(executor: Executor) -> tuple[float, float]:
    """(median CPU s of a task, s per task from the first result to the last), design excluded."""
    _, stamps, cpu = _collect(executor)
    # results arrive in order on one worker; the first task builds the design
    return statistics.median(cpu[1:]), (stamps[-1] - stamps[1]) / (len(stamps) - 2)


def _on_dask_default(tasks: list[Task]) -> tuple[float, float]:
    """:func:`_per_task` on a cluster with Dask's own nanny settings."""
    with local_cluster(1, glibc_defaults=False) as cluster:
        client = _connect(cluster.scheduler_address)
        try:
            return _per_task(DaskExecutor(tasks, client, cluster.scheduler_address))
        finally:
            client.close()


def dask_rows(quick: bool, client: Any, address: str) -> Iterator[Row]:
    study = load_spec(ROBUSTNESS)
    tasks = [t for t in study.tasks if "trials" not in t.compute][: 120 if quick else 300]
    got: dict[str, list[tuple[float, float]]] = {"pool": [], "dask": []}
    for _ in range(1 if quick else 2):
        got["pool"].append(_per_task(LocalPool(tasks, 1)))
        got["dask"].append(_per_task(DaskExecutor(tasks, client, address)))
    cpu = {k: statistics.median(c for c, _ in v) for k, v in got.items()}
    per = {k: statistics.median(s for _, s in v) for k, v in got.items()}
    label = f"{len(tasks) - 1} real design-and-margin tasks, 1 worker process"
    for what, t in (("median CPU per task", cpu), ("time per task, first result to last", per)):
        r = t["dask"] / t["pool"]
        yield Row(
            f"Dask (local_cluster): {what} against the local pool ({label})",
            f"<= {DASK_TARGET:g}x",
            f"{r:.2f}x ({t['dask'] * 1e3:.1f} ms), {_load()}",
            f"local pool: {t['pool'] * 1e3:.1f} ms",
            bool(r <= DASK_TARGET),
        )
    if not quick:
        c, _ = _on_dask_default(tasks)
        yield Row(
            "Dask with the nanny's default MALLOC_TRIM_THRESHOLD_=65536: median CPU per task",
            "reported (what local_cluster avoids)",
            f"{c / cpu['pool']:.2f}x ({c * 1e3:.1f} ms)",
            f"local pool: {cpu['pool'] * 1e3:.1f} ms",
            True,
        )


# -- 3. speed-up and 4. overheads --------------------------------------------------------------
def _steady_rate(workers: int, tasks: list[Task]) -> tuple[float, float]:
    """(s per task once every worker has given its first result, cores obtained) on the pool.

    Each worker's first task also starts its process and builds its model and loop;
    the rate is taken after them, as a long study sees it.
    """
    _, stamps, cpu = _collect(LocalPool(tasks, workers))
    span = stamps[-1] - stamps[workers - 1]
    return span / (len(stamps) - workers), sum(cpu[workers:]) / span


def speedup_rows(quick: bool) -> Iterator[Row]:
    tasks = parse_spec(design_spec(10 if quick else 400, 20_000), "bench.toml").tasks
    one, cores_one = _steady_rate(1, tasks)
    two, cores_two = _steady_rate(2, tasks)
    ratio = one / two
    yield Row(
        f"{len(tasks)} design-and-margin tasks (a design each): 2 worker processes against 1, "
        "time per task after each worker's first",
        f">= {SPEEDUP_TARGET}x (2 idle cores)",
        f"{ratio:.2f}x ({two:.2f} s; {cores_two:.2f} cores obtained), {_load()}",
        f"1 worker: {one:.2f} s ({cores_one:.2f} cores obtained)",
        bool(ratio >= SPEEDUP_TARGET),
    )


def _steady(executor: Executor) -> tuple[float, float, int]:
    """(seconds to the first result, seconds from the first to the last, results)."""
    t0, times, _ = _collect(executor)
    return times[0] - t0, times[-1] - times[0], len(times)


def _overhead(where: str, per_task: float, direct: float, target: float) -> Row:
    return Row(
        f"overhead per cheap task, {where}",
        f"< {target * 1e3:g} ms",
        f"{(per_task - direct) * 1e3:.2f} ms ({per_task * 1e3:.2f} ms/task), {_load()}",
        f"task function in a loop: {direct * 1e3:.2f} ms",
        bool(per_task - direct < target),
    )


def overhead_rows(quick: bool, client: Any, address: str) -> Iterator[Row]:
    cheap = parse_spec(cheap_spec(100 if quick else 400), "cheap.toml").tasks
    run_task(cheap[0].params, cheap[0].compute)  # the model, cached from here on
    t0 = time.perf_counter()
    for t in cheap:
        run_task(t.params, t.compute)
    direct = (time.perf_counter() - t0) / len(cheap)
    _, span, n = _steady(LocalPool(cheap, 1))
    pool = span / (n - 1)
    yield _overhead(
        f"local pool (1 process, {len(cheap)} tasks)", pool, direct, POOL_OVERHEAD_TARGET
    )
    _, span, n = _steady(DaskExecutor(cheap, client, address))
    dask = span / (n - 1)
    where = f"Dask (local_cluster, 1 worker process, {len(cheap)} tasks)"
    yield _overhead(where, dask, direct, DASK_OVERHEAD_TARGET)


def rows(quick: bool = False) -> Iterator[Row]:
    """The rows, each as it is measured (see the module notes)."""
    limit_threads()
    with tempfile.TemporaryDirectory() as tmp:
        yield from study_rows(quick, Path(tmp))
        with local_cluster(1) as cluster:  # one cluster for rows 2 and 4
            client = _connect(cluster.scheduler_address)
            try:
                yield from dask_rows(quick, client, cluster.scheduler_address)
                yield from overhead_rows(quick, client, cluster.scheduler_address)
            finally:
                client.close()
        yield from speedup_rows(quick)


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
