"""The held-out check on the sweep engine: the same margins in this process, on the local
pool and on Dask as the plain loop over the rods; a failed rod refused in one line."""

from __future__ import annotations

import dataclasses
import io
import math
import os

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from workbench.control.innerloop import InnerLoop
from workbench.core.errors import RunFailure
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.design.robust import exact_margin
from workbench.model.truth import exact_plant
from workbench.sweep import TaskStore, build_dataset, parse_spec, run_study
from workbench.sweep.cluster import local_cluster
from workbench.sweep.robust import (
    DEFAULT_UNCERTAINTY,
    RobustSettings,
    Uncertainty,
    held_out_check,
    lumped_plant,
    parse_uncertainty,
)

#: The robustness study's box (alpha, lambda, c_p, rho +-20 %), 8 rods: both sides of 1 for (iii).
BOX = DEFAULT_UNCERTAINTY.replace("samples = 1000", "samples = 8").replace(
    "seed = 20261215", "seed = 9090"
)


@pytest.fixture(scope="module")
def case():
    """The box, the paper's loop and design (iii) on a small grid."""
    box = parse_uncertainty(BOX, "box")
    assert box.dim == 4 and box.seed == 9090
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(grid=300))
    return box, loop, problem, solve(problem).l


def _loop_over_rods(box, loop, problem, taps) -> np.ndarray:
    """The held-out check as it was: every rod in turn, in this process (one BLAS thread)."""
    out = []
    with threadpool_limits(limits=1):
        for v in box.held_out():
            plant, _ = lumped_plant(exact_plant(box.rod_at(v), sample_time=problem.sample_time))
            try:
                out.append(exact_margin(loop, problem.qfilter, taps, plant).value)
            except np.linalg.LinAlgError:
                out.append(math.inf)
    return np.array(out)


def test_the_engines_margins_are_the_loops_on_one_and_two_workers(case):
    box, loop, problem, taps = case
    expected = _loop_over_rods(box, loop, problem, taps)
    assert np.sum(expected < 1.0) not in (0, expected.size)  # rods on both sides of 1
    stream = io.StringIO()
    one = held_out_check(box, loop, problem, taps, progress=stream)
    two = held_out_check(box, loop, problem, taps, workers=2)
    np.testing.assert_allclose(one.margins, expected, rtol=0, atol=1e-12)
    assert np.array_equal(one.margins, two.margins)  # the same bits whichever executor
    assert one.draws == two.draws == 8
    assert one.converge == int(np.sum(expected < 1.0)) == two.converge
    assert one.max_margin == expected.max() and one.worst_rod == two.worst_rod
    assert one.worst_rod == box.describe(box.held_out()[int(np.argmax(expected))])
    assert not one.passed and one.seed == 9090 and one.lumped == two.lumped < 1e-8
    assert "held-out: 8/8 rods" in stream.getvalue()


@pytest.mark.skipif(os.name != "posix", reason="Dask's local cluster of processes")
def test_the_margins_on_a_local_dask_cluster_are_the_same_bits(case):
    box, loop, problem, taps = case
    mine = held_out_check(box, loop, problem, taps, RobustSettings(held_out=5))
    with local_cluster(1) as cluster:  # 127.0.0.1, an ephemeral port
        stream = io.StringIO()
        theirs = held_out_check(
            box, loop, problem, taps, RobustSettings(held_out=5),
            scheduler=cluster.scheduler_address, progress=stream,
        )  # fmt: skip
    assert np.array_equal(mine.margins, theirs.margins) and theirs.draws == 5
    assert "held-out: 5/5 rods" in stream.getvalue()


@dataclasses.dataclass(frozen=True)
class _OneBadRod(Uncertainty):
    """Three held-out rods, the second with a convection coefficient no rod has."""

    def held_out(self) -> np.ndarray:
        values = super().held_out()[:3].copy()
        values[1, 0] = -1.0
        return values


def test_a_rod_that_fails_is_one_line_naming_it(case):
    box, loop, problem, taps = case
    bad = _OneBadRod(box.source, box.study, box.names, box.low, box.high)
    with pytest.raises(RunFailure) as err:
        held_out_check(bad, loop, problem, taps)
    text = str(err.value)
    assert "\n" not in text and "1 of 3 rods failed" in text and "rod 1 (-1," in text


#: A sweep asking for the held-out margin (and the dense-grid margin) of design (iii).
SWEEP = """
[study]
name = "held-out-group"
compute = ["held_out", "margin"]

[fixed]
grid = 300
frequencies = 20000

[grid]
truth_specific_heat = ["80 %", "120 %"]
"""


def test_a_sweeps_held_out_group_is_the_all_frequency_margin(tmp_path):
    study = parse_spec(SWEEP, "s.toml")
    assert study.compute == ("design", "margin", "held_out")  # the design comes with it
    outcome, _ = run_study(study, tmp_path / "s", progress=None)
    assert outcome.computed == 2 and outcome.failed == 0
    store = TaskStore(tmp_path / "s" / "tasks.sqlite")
    try:
        ds = build_dataset(study, store)
    finally:
        store.close()
    exact, dense = ds["held_out_margin"].values, ds["margin"].values
    # all frequencies >= any grid; the grid of 20,000 within 1e-5 of it; the slow rod worse
    assert np.all(dense <= exact + 1e-8) and np.all(exact - dense < 1e-5)
    assert exact[1] > exact[0] and np.all(ds["held_out_lumped"].values < 1e-8)


#: The held-out margin of the robust design, asked for by a sweep spec (small: 10 taps).
ROBUST_SWEEP = """
[study]
name = "robust-held-out"
compute = ["held_out"]

[fixed]
method = "robust"
taps = 10
grid = 200

[grid]
truth_specific_heat = ["80 %", "120 %"]
"""


def test_a_sweep_asks_for_the_held_out_margin_of_the_robust_design():
    from workbench.core import defaults
    from workbench.model.analysis import design_model
    from workbench.sweep.robust import robust_design
    from workbench.sweep.task import run_task

    study = parse_spec(ROBUST_SWEEP, "r.toml")
    got = [run_task(t.params, t.compute) for t in study.tasks]
    # the design `workbench design --method robust --taps 10 --grid 200` makes
    box = parse_uncertainty(DEFAULT_UNCERTAINTY, "default")
    loop = InnerLoop.design(design_model(box.rod, defaults.ORDER))
    settings = DesignSettings(taps=10, grid=200, gamma_max=defaults.ROBUST_GAMMA_MAX)
    made = robust_design(box, settings, loop=loop, certify=False)
    for t, r in zip(study.tasks, got, strict=True):
        assert r["l"] == made.result.l.tolist() and r["hinf"] == made.result.hinf
        rod = box.rod.with_params({"specific_heat": t.params["truth_specific_heat"]})
        plant = exact_plant(rod, sample_time=made.problem.sample_time)
        lumped, _ = lumped_plant(plant)
        exact = exact_margin(loop, made.problem.qfilter, made.result.l, lumped).value
        assert r["held_out_margin"] == pytest.approx(exact, rel=0, abs=1e-12)
        assert r["held_out_margin"] <= defaults.ROBUST_GAMMA_MAX + 1e-3  # a rod of the box


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a process of its own")
def test_ctrl_c_in_the_held_out_rods_ends_the_command_and_its_workers():
    import queue
    import signal
    import subprocess
    import sys
    import threading
    import time

    import psutil

    cmd = [sys.executable, "-m", "workbench.cli", "design", "--method", "robust"]
    cmd += ["--taps", "10", "--grid", "200", "--workers", "2"]  # 1000 held-out rods
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True)
    reader.start()
    err: list[str] = []
    try:
        end = time.monotonic() + 600
        while not any(x.startswith("held-out: ") for x in err) and time.monotonic() < end:
            try:
                err.append(lines.get(timeout=1.0))
            except queue.Empty:
                assert proc.poll() is None, "".join(err)
        workers = []
        while len(workers) < 2 and time.monotonic() < end:  # both started and computing
            workers = [
                c for c in psutil.Process(proc.pid).children() if "spawn" in " ".join(c.cmdline())
            ]
            time.sleep(0.2)
        assert len(workers) == 2, "".join(err)
        time.sleep(2.0)
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
        elapsed = time.monotonic() - t0
        reader.join(timeout=10)
        while not lines.empty():
            err.append(lines.get())
        gone, alive = psutil.wait_procs(workers, timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
        proc.stdout.close()
        proc.stderr.close()
    text = "".join(err)
    assert proc.returncode == 130, text
    assert "Traceback" not in text and "held-out: stopped, " in text, text
    assert elapsed < 30 and alive == []  # at once, and no worker left behind
