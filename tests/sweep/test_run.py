"""Running studies: the same results with 1 worker, 2 workers and Dask; failures kept; resume."""

import collections
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from workbench.sweep import TaskStore, parse_spec, run_study
from workbench.sweep.run import DATASET, STORE

SPEC = """
[study]
name = "det"
compute = ["model", "design", "margin", "trials"]
trial_samples = 1

[fixed]
grid = 300
frequencies = 5000
trials = 2

[grid]
method = ["hinf-bounded", "proposed"]
truth_conductivity = [50.0, 1e-20]   # the second is refused by the rod: a failed task

[random]
samples = 3
seed = 5
truth_convection = { dist = "uniform", low = "80 %", high = "120 %" }

[[figure]]
kind = "histogram"
value = "margin"
by = "method"

[[summary]]
value = "margin"
by = "method"
below = 1.0
"""


def _open(folder):
    with xr.open_dataset(folder / DATASET, engine="h5netcdf") as ds:
        return ds.load()


def _deterministic(ds):
    return {
        name: ds[name].values
        for name in ds.data_vars
        if ds[name].attrs.get("deterministic", 1) == 1 and name != "seconds"
    }


def _assert_same(a, b):
    va, vb = _deterministic(a), _deterministic(b)
    assert va.keys() == vb.keys()
    for name in va:
        x, y = va[name], vb[name]
        assert x.shape == y.shape, name
        if x.dtype.kind == "f":
            assert x.tobytes() == y.tobytes(), name  # to the last bit, NaN included
        else:
            assert np.array_equal(x, y), name


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    outcome, written = run_study(parse_spec(SPEC, "det.toml"), out, workers=1, progress=None)
    return out, outcome, written


def test_serial_run_keeps_failures_and_writes_everything(serial):
    out, outcome, written = serial
    assert outcome.total == 12 and outcome.computed == 6 and outcome.failed == 6
    ds = _open(out)
    assert ds["margin"].dims == ("method", "truth_conductivity", "sample")
    assert ds["rms"].dims == ("method", "truth_conductivity", "sample", "trial")
    assert ds["margin"].attrs["units"] == "1" and ds["truth_convection"].attrs["units"]
    assert ds.attrs["spec"].strip() == SPEC.strip()
    status = ds["task_status"].values
    assert np.all(status[:, 0] == 1) and np.all(status[:, 1] == 2)
    assert all("conductivity" in e for e in ds["error"].values[:, 1].ravel())
    # trials only for the first sample, RMS falls from trial 1 to trial 2
    rms = ds["rms"].values[:, 0]
    assert np.all(np.isfinite(rms[:, 0])) and np.all(np.isnan(rms[:, 1:]))
    assert np.all(rms[:, 0, 1] < rms[:, 0, 0])
    assert (out / "table.csv").read_text().count("\n") == 13
    assert written["figures"] and all(os.path.exists(f) for f in written["figures"])
    groups = written["summary"]["entries"][0]["groups"]
    assert groups["method = proposed"]["count"] == 3


def test_same_bits_with_two_workers_and_with_dask(serial, tmp_path):
    from distributed import LocalCluster

    ref = _open(serial[0])
    pool = tmp_path / "pool"
    outcome, _ = run_study(parse_spec(SPEC, "det.toml"), pool, workers=2, progress=None)
    assert outcome.executor == "pool:2" and outcome.computed == 6
    _assert_same(ref, _open(pool))
    with LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address=None,
        # the scheduler's HTTP server (no dashboard) defaults to port 8787: with it in use
        # elsewhere it warns and moves; on a free port of its own from the start
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as cluster:
        dask = tmp_path / "dask"
        outcome, _ = run_study(
            parse_spec(SPEC, "det.toml"),
            dask,
            scheduler=cluster.scheduler_address,
            progress=None,
        )
    assert outcome.executor.startswith("dask:tcp://127.0.0.1:") and outcome.computed == 6
    _assert_same(ref, _open(dask))


def test_out_with_a_study_needs_resume(serial):
    from workbench.errors import OptionError

    with pytest.raises(OptionError, match="resume"):
        run_study(parse_spec(SPEC, "det.toml"), serial[0], progress=None)
    outcome, _ = run_study(parse_spec(SPEC, "det.toml"), serial[0], resume=True, progress=None)
    # completed tasks are skipped, failed ones tried again
    assert outcome.skipped == 6 and outcome.computed == 0 and outcome.failed == 6


RESUME_SPEC = """
[study]
name = "resume"
compute = ["design", "margin"]

[fixed]
grid = 300
frequencies = 5000

[grid]
g = { start = 5, stop = 40, num = 24 }
"""


def _done(db):
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as con:
            return con.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def test_resume_after_sigint_computes_no_task_twice(tmp_path):
    spec = tmp_path / "resume.toml"
    spec.write_text(RESUME_SPEC)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "workbench.cli",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 180
        while _done(out / STORE) < 4 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    first = _done(out / STORE)
    assert 4 <= first < 24
    partial = _open(out)  # the dataset holds what was done
    assert int((partial["task_status"].values == 1).sum()) == first

    # resumed in this process (the interrupted run above was the pool's)
    outcome, _ = run_study(
        parse_spec(RESUME_SPEC, "resume.toml"), out, workers=1, resume=True, progress=None
    )
    assert outcome.skipped == first and outcome.computed == 24 - first and outcome.failed == 0
    store = TaskStore(out / STORE)
    try:
        log = store.computations()
    finally:
        store.close()
    counts = collections.Counter(key for key, _, _ in log)
    assert len(counts) == 24 and set(counts.values()) == {1}  # every task computed once
    assert {s for _, s, _ in log} == {1, 2}

    clean = tmp_path / "clean"
    run_study(parse_spec(RESUME_SPEC, "resume.toml"), clean, workers=1, progress=None)
    _assert_same(_open(clean), _open(out))
