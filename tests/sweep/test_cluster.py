"""Dask workers for studies: glibc's allocator defaults in the workers the workbench starts and
in ``dask worker`` processes started with the README's configuration file; a note otherwise."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workbench.sweep import parse_spec
from workbench.sweep.cluster import (
    TRIM_VARIABLE,
    WORKER_CONFIG_YAML,
    DaskExecutor,
    allocator_note,
    local_cluster,
    worker_trim_threshold,
)
from workbench.sweep.run import _connect
from workbench.sweep.spec import task_key
from workbench.sweep.task import run_task

pytestmark = pytest.mark.skipif(os.name != "posix", reason="glibc's allocator, POSIX processes")

#: Two real design-and-margin tasks (the design of the first is cached for the second).
SPEC = """
[study]
name = "cluster"
compute = ["design", "margin"]
[fixed]
grid = 300
frequencies = 20000
[grid]
truth_convection = [110.0, 170.0]
"""


@pytest.fixture
def environ():
    """This process's environment as it was (a nanny writes its variables into it)."""
    saved = dict(os.environ)
    yield
    os.environ.clear()
    os.environ.update(saved)


def _results(executor) -> dict[str, dict]:
    got: dict[str, dict] = {}

    def keep(task, result, error):
        assert error is None, error
        got[task.key] = result

    try:
        executor.run(keep)
    finally:
        executor.close()
    return got


def test_local_cluster_workers_run_with_glibcs_defaults_and_the_same_bits(environ):
    os.environ.pop(TRIM_VARIABLE, None)
    tasks = parse_spec(SPEC, "c.toml").tasks
    with local_cluster(1) as cluster:
        client = _connect(cluster.scheduler_address)
        try:
            assert set(client.run(worker_trim_threshold).values()) == {None}
            assert allocator_note(client) is None
            got = _results(DaskExecutor(tasks, client, cluster.scheduler_address))
        finally:
            client.close()
    assert TRIM_VARIABLE not in os.environ  # not leaked into this process either
    for t in tasks:
        mine = run_task(t.params, t.compute)
        for name in ("margin", "margin_omega", "nominal_margin", "hinf", "l"):
            assert got[t.key][name] == mine[name], name


def test_a_worker_with_dasks_default_is_noted(environ):
    os.environ.pop(TRIM_VARIABLE, None)
    with local_cluster(1, glibc_defaults=False) as cluster:
        client = _connect(cluster.scheduler_address)
        try:
            assert set(client.run(worker_trim_threshold).values()) == {"65536"}
            note = allocator_note(client)
        finally:
            client.close()
    assert note is not None and "1 of 1 Dask workers" in note and TRIM_VARIABLE in note
    assert TRIM_VARIABLE not in os.environ  # the nanny's, not left in this process
    assert "\n" not in note


def _wait_for(path: Path, proc: subprocess.Popen, seconds: float) -> None:
    end = time.monotonic() + seconds
    while not path.exists() and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.1)
    assert path.exists(), proc.communicate(timeout=10)


def test_dask_worker_with_the_readme_configuration_file(tmp_path, environ):
    """``dask scheduler`` and ``dask worker`` as the README starts them, the configuration
    file in the folder DASK_CONFIG names: the worker process has no trim threshold."""
    config = tmp_path / "dask"
    config.mkdir()
    (config / "workbench.yaml").write_text(WORKER_CONFIG_YAML)
    env = {k: v for k, v in os.environ.items() if k != TRIM_VARIABLE}
    env["DASK_CONFIG"] = str(config)
    dask = [str(Path(sys.executable).with_name("dask"))]
    file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    *dask,
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    # its HTTP server binds even without a dashboard: 8787 by default
                    "--dashboard-address",
                    "127.0.0.1:0",
                    "--scheduler-file",
                    str(file),
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                start_new_session=True,
            )
        )
        _wait_for(file, procs[0], 120)
        procs.append(
            subprocess.Popen(
                [
                    *dask,
                    "worker",
                    "--scheduler-file",
                    str(file),
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                start_new_session=True,
            )
        )
        address = json.loads(file.read_text())["address"]
        client = _connect(address)
        try:
            client.wait_for_workers(1, timeout=120)
            assert set(client.run(worker_trim_threshold).values()) == {None}
            assert allocator_note(client) is None
        finally:
            client.close()
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)
            p.stderr.close()


CHEAP = """
[study]
name = "cheap"
compute = ["model"]
[grid]
truth_convection = { start = 100, stop = 200, num = 40 }
"""


def test_short_tasks_go_in_batches_and_a_batch_that_fails_whole_goes_again_task_by_task(
    monkeypatch,
):
    """A batch lost as a whole (as when its worker keeps dying) is run again a task at a
    time: only its culprit fails, every other task keeps its result, each recorded once."""

    import workbench.sweep.cluster as cluster

    tasks = parse_spec(CHEAP, "cheap.toml").tasks
    culprit = tasks[20].key
    real = cluster.run_batch
    # the function reaches the worker pickled by value: what it sees goes through a module
    monkeypatch.setattr(cluster, "_sizes_seen", [], raising=False)

    def fragile(batch):
        cluster._sizes_seen.append(len(batch))
        if any(task_key(p, c) == culprit for p, c in batch):
            raise RuntimeError("the worker died")  # the whole batch lost
        return real(batch)

    monkeypatch.setattr(cluster, "run_batch", fragile)
    monkeypatch.setattr(cluster, "BATCH_SECONDS", 1000.0)  # as large as allowed
    with local_cluster(1, processes=False) as c:
        client = _connect(c.scheduler_address)
        kept: dict[str, tuple] = {}

        def keep(task, result, error):
            assert task.key not in kept
            kept[task.key] = (result, error)

        executor = DaskExecutor(tasks, client, c.scheduler_address)
        try:
            executor.run(keep)
        finally:
            executor.close()
            client.close()
    assert set(kept) == {t.key for t in tasks}
    sizes = cluster._sizes_seen
    assert max(sizes) > 1 and sizes.count(1) > 1  # batches, then the lost one task by task
    assert kept.pop(culprit) == (None, "RuntimeError: the worker died")
    assert all(error is None and result["states"] > 0 for result, error in kept.values())
