"""What a study stores is what it measured: each metric under its own name, the margin of
a task whose trials stop, and coordinates that are the spec's values (issue 17)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import xarray as xr

from workbench.sweep import TaskStore, load_spec, parse_spec, run_study
from workbench.sweep.outputs import OUTPUTS
from workbench.sweep.params import PARAMS
from workbench.sweep.run import DATASET, STORE, TABLE

from .test_study_specs import STUDIES

DESIGN = """
[study]
name = "exact"
compute = ["design"]

[fixed]
grid = 200

[grid]
cutoff_hz = ["26 mHz", "0.018 Hz", 0.02]
omega_r = { start = 0, stop = 0.12, num = 7 }
"""


def test_outputs_parameters_and_bookkeeping_have_names_of_their_own():
    from workbench.sweep.outputs import BOOKKEEPING

    assert not set(OUTPUTS) & set(BOOKKEEPING)
    assert not set(OUTPUTS) & set(PARAMS)
    assert not set(PARAMS) & set(BOOKKEEPING)


@pytest.fixture(scope="module")
def design_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("exact")
    study = parse_spec(DESIGN, "exact.toml")
    study.tasks = [t for t in study.tasks if t.index[1] in (0, 3)]  # omega_r 0 and 0.06
    run_study(study, out, progress=None)
    with xr.open_dataset(out / DATASET, engine="h5netcdf") as ds:
        return out, study, ds.load()


def test_coordinates_are_the_specs_values(design_study):
    out, study, ds = design_study
    assert study.axes[0].values == (0.026, 0.018, 0.02)  # not 26 * 1e-3 = 0.026000000000000002
    assert study.axes[1].values == (
        0.0,
        0.02,
        0.04,
        0.06,
        0.08,
        0.1,
        0.12,
    )  # not 0.06000000000000001
    point = ds.sel(cutoff_hz=0.026, omega_r=0.06)  # no KeyError
    assert int(point["task_status"]) == 1
    assert float(point["hinf"]) > 0
    with open(out / TABLE, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["cutoff_hz"] for r in rows} == {"0.026", "0.018", "0.02"}
    # the task itself ran with the spec's value
    store = TaskStore(out / STORE)
    try:
        assert {t.params["cutoff_hz"] for t in study.tasks} == {0.026, 0.018, 0.02}
    finally:
        store.close()


def test_solver_status_and_task_status_are_apart(design_study):
    out, study, ds = design_study
    store = TaskStore(out / STORE)
    try:
        stored = {k: r for k, (_, r, _) in store.results().items()}
    finally:
        store.close()
    for task in study.tasks:
        point = ds.isel(dict(zip(study.dims, task.index, strict=True)))
        assert str(point["solver_status"].values) == stored[task.key]["solver_status"]
        assert str(point["solver_status"].values) == "optimal"
        assert int(point["task_status"]) == 1  # done, whatever the solver said
    assert "status" not in ds.data_vars
    with open(out / TABLE, newline="") as fh:
        header = next(csv.reader(fh))
    assert "solver_status" in header and "task_status" in header and "status" not in header
    assert len(header) == len(set(header))


def test_a_task_whose_trials_stop_keeps_its_margin_and_says_why(tmp_path):
    """Draw 19 of the robustness study under design (iii): the worst rod (margin 1.33); its
    trials leave the 60 W range of the plant. The task keeps its design and margin."""
    study = load_spec(STUDIES / "robustness.toml")
    study.tasks = [t for t in study.tasks if t.params["method"] == "proposed" and t.index[-1] == 19]
    outcome, _ = run_study(study, tmp_path, progress=None)
    assert outcome.computed == 1 and outcome.failed == 0
    with xr.open_dataset(tmp_path / DATASET, engine="h5netcdf") as ds:
        point = ds.sel({"method": "proposed", "sample": 19}).load()
    assert int(point["task_status"]) == 1
    assert float(point["margin"]) == pytest.approx(1.33, abs=0.005)  # the paper-rod figure
    assert not bool(point["monotonic"])
    stop = str(point["trials_stop"].values)
    completed = int(point["trials_completed"])
    assert completed == 9  # the comment of studies/robustness.toml
    assert stop.startswith(f"trial {completed + 1}: ImplausibleValue") and "60" in stop
    rms = point["rms"].values
    assert np.all(np.isfinite(rms[:completed])) and np.all(np.isnan(rms[completed:]))
    assert math.isnan(float(point["final_rms"]))  # trial 10 was not reached
    assert rms[8] == pytest.approx(1.18, abs=0.005)


ENVELOPE = """
[study]
name = "env"
compute = ["trials"]

[fixed]
trials = 4

[random]
samples = 3
seed = 1
truth_convection = { dist = "uniform", low = "90 %", high = "110 %" }

[[figure]]
kind = "envelope"
value = "rms"
"""


def test_the_envelope_shows_the_tasks_whose_trials_stopped(tmp_path):
    """The worst rods are those whose trials stop: the envelope keeps them (it dropped them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from workbench.sweep import build_dataset
    from workbench.sweep.figures import _figure

    study = parse_spec(ENVELOPE, "env.toml")
    rms = {0: [1.0, 0.5, 0.25, 0.125], 1: [2.0, 1.0, 0.5, 0.25], 2: [3.0, 9.0]}  # 2 stopped
    store = TaskStore(tmp_path / STORE)
    try:
        session = store.new_session("test")
        for t in study.tasks:
            store.record(t.key, session, {"rms": rms[t.index[-1]], "seconds": 0.0})
        ds = build_dataset(study, store)
    finally:
        store.close()
    f = _figure(study, ds, study.figures[0], plt)
    try:
        lines = f.axes[0].get_lines()
        median, least, most = (np.asarray(line.get_ydata(), float) for line in lines[:3])
        assert "n = 3, 1 stopped early" in lines[0].get_label()
    finally:
        plt.close(f)
    assert most.tolist() == [3.0, 9.0, 0.5, 0.25]  # the stopped rod's 9 K in trial 2 is shown
    assert least.tolist() == [1.0, 0.5, 0.25, 0.125]
    assert median.tolist() == [2.0, 1.0, 0.375, 0.1875]  # trials 3, 4: the two that got there


REFUSED = """
[study]
name = "refused"
compute = ["design", "margin", "trials"]

[fixed]
method = "proposed"
omega_r = 0.0
trials = 2

[grid]
g = [2.0]
"""


def test_a_task_whose_law_refuses_its_learning_filter_keeps_the_design_and_says_why(tmp_path):
    """Design (iii) with g = 2, omega_r = 0 is below 1 on its grid but 1.000045 between grid
    points: the paper law refuses it before trial 1, and the task records that as its stop."""
    spec = tmp_path / "refused.toml"
    spec.write_text(REFUSED)
    out = tmp_path / "out"
    outcome, _ = run_study(load_spec(spec), out, progress=None)
    assert outcome.computed == 1 and outcome.failed == 0
    with xr.open_dataset(out / DATASET, engine="h5netcdf") as ds:
        point = ds.isel(g=0).load()
    assert int(point["task_status"]) == 1
    assert float(point["margin"]) > 0  # computed before the trials
    assert str(point["trials_stop"].values).startswith("not run: ")
    assert int(point["trials_completed"]) == 0
