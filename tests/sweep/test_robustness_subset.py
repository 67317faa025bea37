"""40 tasks of the robustness study give the bits recorded from the code before it was made faster.

``robustness_subset.json`` holds every deterministic output of ``results.nc`` for the
first 20 rods of ``studies/robustness.toml`` (both designs, design and margin on the
study's 100,000 frequencies), as computed by the commit it names
(``record_robustness_subset.py``). The study is run here as users run it (two worker
processes), and every value must be the recorded one to the last bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from workbench.sweep import load_spec, parse_spec, run_study
from workbench.sweep.run import DATASET

from .record_robustness_subset import DATA, SUBSET_SPEC

STUDY = Path(__file__).resolve().parents[2] / "studies" / "robustness.toml"


@pytest.fixture(scope="module")
def recorded():
    return json.loads(DATA.read_text())


def test_the_subset_is_the_studys_own_first_20_rods():
    """Same parameters, task by task, as the first 20 samples of the 1000-rod study."""
    full = {(t.index[0], t.index[-1]): t for t in load_spec(STUDY).tasks}
    subset = parse_spec(SUBSET_SPEC, "subset.toml").tasks
    assert len(subset) == 40
    for t in subset:
        mine = full[(t.index[0], t.index[-1])]
        assert t.params == mine.params
        assert set(t.compute) <= set(mine.compute)
    assert {t.index[-1] for t in subset} == set(range(20))


def test_forty_tasks_give_the_recorded_bits(tmp_path, recorded):
    outcome, _ = run_study(
        parse_spec(SUBSET_SPEC, "subset.toml"), tmp_path / "s", workers=2, progress=None
    )
    assert outcome.computed == 40 and outcome.failed == 0
    with xr.open_dataset(tmp_path / "s" / DATASET, engine="h5netcdf") as ds:
        ds = ds.load()
    assert [str(m) for m in ds["method"].values] == recorded["method"]
    assert list(ds["margin"].dims) == recorded["dims"]
    want = recorded["values"]
    assert {"margin", "nominal_margin", "margin_omega", "l", "hinf"} <= set(want)
    for name, values in want.items():
        got = ds[name].values
        if got.dtype.kind == "f":
            ref = np.asarray(values, dtype=float)
            assert got.shape == ref.shape, name
            differ = np.flatnonzero(got.ravel().view(np.uint64) != ref.ravel().view(np.uint64))
            assert differ.size == 0, (
                f"{name}: {differ.size} values differ from commit {recorded['commit'][:10]}, "
                f"e.g. {got.ravel()[differ[0]]!r} against {ref.ravel()[differ[0]]!r}"
            )
        else:
            assert got.tolist() == values, name
    # the figures of the study: design (ii) converges on every rod here, (iii) not on all
    margin = ds["margin"].sel({"method": "hinf-bounded"}).values
    assert np.all(margin < 1.0)
