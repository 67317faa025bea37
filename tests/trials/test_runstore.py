"""Run folders: saved as the run goes, readable after an error or Ctrl-C."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import scipy.io

from workbench.core.errors import OptionError
from workbench.plants import make_plant
from workbench.runfolder import RunStore, load_run, new_run_dir
from workbench.runner.trials import SIGNALS, TrialSettings, run_trials


class FailingPlant:
    """A plant that raises ``error`` during trial ``fail_in`` (per-sample protocol only)."""

    def __init__(self, fail_in, error):
        self._plant = make_plant("midr:3")
        self._trial = 0
        self._steps = 0
        self.fail_in, self.error = fail_in, error
        self.stopped = 0

    def describe(self):
        return self._plant.describe()

    def reset(self):
        self._trial += 1
        self._steps = 0
        return self._plant.reset()

    def step(self, inputs):
        self._steps += 1
        if self._trial == self.fail_in and self._steps == 100:
            raise self.error
        return self._plant.step(inputs)

    def stop(self, success=True):
        self.stopped += 1


@pytest.mark.parametrize("error", [RuntimeError("sensor lost"), KeyboardInterrupt()])
def test_interrupted_run_keeps_completed_trials(
    tmp_path, loop, qfilter, learning, reference, error
):
    store = RunStore(tmp_path / "run")
    store.write_config({"plant": "failing"})
    plant = FailingPlant(3, error)
    with pytest.raises(type(error)):
        run_trials(
            plant, loop, qfilter, learning, reference, settings=TrialSettings(trials=5), store=store
        )
    assert plant.stopped == 1  # the plant was left safe
    run = load_run(tmp_path / "run")
    assert run.trial_numbers == [1, 2]
    assert run.status["status"] == (
        "interrupted" if isinstance(error, KeyboardInterrupt) else "failed"
    )
    assert run.status["trials_completed"] == [1, 2]
    assert run.config == {"plant": "failing"}
    assert run.trials[1]["y"].shape == (reference.samples,)
    mat = scipy.io.loadmat(tmp_path / "run" / "trials.mat")
    assert mat["y"].shape == (2, reference.samples)
    assert np.array_equal(mat["y"][1], run.trials[1]["y"])


def test_run_folder_is_self_describing(tmp_path, loop, qfilter, learning, reference):
    store = RunStore(tmp_path / "r")
    store.write_designs({"proposed": {"l": np.arange(3.0)}})
    result = run_trials(
        make_plant("design"),
        loop,
        qfilter,
        learning,
        reference,
        settings=TrialSettings(trials=2),
        store=store,
    )
    store.close("complete")
    with h5py.File(tmp_path / "r" / "trials.h5") as f:
        assert sorted(f) == ["trial_001", "trial_002"]
        g = f["trial_002"]
        for name, (unit, meaning) in SIGNALS.items():
            assert g[name].attrs["unit"] == unit
            assert g[name].attrs["description"] == meaning
        assert g.attrs["rms_unit"] == "K"
        assert g.attrs["rms"] == pytest.approx(result.trials[1].rms)
    run = load_run(tmp_path / "r")
    assert run.status["status"] == "complete"
    assert run.designs == {"proposed": {"l": [0.0, 1.0, 2.0]}}
    assert run.units["u"] == "W" and run.units["max_abs_u"] == "W"
    for t, back in zip(result.trials, run.trials, strict=True):
        for name in SIGNALS:
            assert np.array_equal(t.signals[name], back[name])
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["trials"] == [1, 2]
    mat = scipy.io.loadmat(tmp_path / "r" / "trials.mat")
    assert mat["rms"].ravel() == pytest.approx(result.metric("rms"))
    assert str(mat["units"]["u"][0, 0][0]) == "W"


def test_a_folder_with_a_run_is_not_overwritten(tmp_path):
    store = RunStore(tmp_path / "a")
    store.write_trial(1, {"y": np.zeros(3)}, {"rms": 0.0})
    with pytest.raises(OptionError, match="out must be a folder that no other run is writing"):
        RunStore(tmp_path / "a")  # its owner still writes it
    store.close()
    with pytest.raises(OptionError, match="out must be a folder without an earlier run"):
        RunStore(tmp_path / "a")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OptionError, match="out must be a folder"):
        RunStore(tmp_path / "file")


def test_new_run_dirs_are_unique(tmp_path):
    a, b = new_run_dir(tmp_path), new_run_dir(tmp_path)
    assert a != b and a.is_dir() and b.is_dir()


def test_a_trial_cut_short_while_written_is_not_read_back(tmp_path, monkeypatch):
    store = RunStore(tmp_path / "run")
    signals = {"y": np.arange(5.0), "u": np.ones(5), "e": np.zeros(5)}
    store.write_trial(1, signals, {"rms": 0.5})
    real = h5py.Group.create_dataset
    calls = []

    def breaks_at_the_second(self, name, *args, **kwargs):
        calls.append(name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", breaks_at_the_second)
    with pytest.raises(KeyboardInterrupt):
        store.write_trial(2, signals, {"rms": 0.25})
    monkeypatch.undo()
    run = load_run(store.path)
    assert run.trial_numbers == [1] and list(run.metrics) == [1]
    assert set(run.trials[0]) == set(signals)
    # the run goes on: trial 2 written again in full
    store.write_trial(2, signals, {"rms": 0.25})
    run = load_run(store.path)
    assert run.trial_numbers == [1, 2] and run.metrics[2]["rms"] == 0.25
    # the store keeps trials.h5 open while the run lives: another open in this process must
    # not ask for HDF5's file lock either (HDF5 refuses mixed locking flags in one process)
    with h5py.File(store.h5_path, "r", locking=False) as f:
        assert sorted(f) == ["trial_001", "trial_002"]
    store.close()


def test_the_run_store_does_not_need_the_command_line_layer():
    import subprocess
    import sys

    code = "import sys, workbench.runfolder; print('workbench.cli' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
