"""The study specs of studies/: they parse to the studies the issue names, and run reduced."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from workbench.sweep import TaskStore, load_spec, run_study
from workbench.sweep.run import DATASET, STORE

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def test_robustness_spec_is_the_issues_study():
    s = load_spec(STUDIES / "robustness.toml")
    assert s.dims == ("method", "sample") and s.shape == (2, 1000)
    assert s.axes[0].values == ("hinf-bounded", "proposed")
    assert sorted(s.drawn) == [
        "truth_conductivity",
        "truth_convection",
        "truth_density",
        "truth_specific_heat",
    ]
    nominal = s.rod
    for name, x in s.drawn.items():
        v = getattr(nominal, name[6:])
        assert np.all((x >= 0.8 * v) & (x <= 1.2 * v))
    # the design rod is nominal for every task; trials only for the first 50 draws
    assert {t.params["convection"] for t in s.tasks} == {nominal.convection}
    assert sum("trials" in t.compute for t in s.tasks) == 100
    assert all(t.params["plant"] == "pde" for t in s.tasks)


def test_g_omega_and_bernstein_specs():
    s = load_spec(STUDIES / "g_omega_map.toml")
    assert s.dims == ("g", "omega_r") and "trials" in s.compute
    b = load_spec(STUDIES / "bernstein_order.toml")
    assert b.dims == ("segments", "order") and b.shape == (3, 12)
    assert [f["file"] for f in b.figures] == [
        "poles_zeros.png",
        "rhp_zeros.png",
        "frequency_error.png",
        "build_time.png",
    ]


def test_robustness_spec_runs_reduced(tmp_path):
    """Two tasks of the robustness study, with its figures and summaries (the rest missing);
    the heat maps of the g/omega_r map are drawn by the README test."""
    study = load_spec(STUDIES / "robustness.toml")
    study.tasks = study.tasks[:2]
    for t in study.tasks:
        t.params.update(grid=300, frequencies=3000, trials=min(3, t.params["trials"]))
    outcome, written = run_study(study, tmp_path, progress=None)
    assert outcome.computed == 2
    assert len(written["figures"]) == len(study.figures)
    assert all(Path(f).stat().st_size > 0 for f in written["figures"])


def test_bernstein_spec_gives_the_scripts_numbers(tmp_path):
    """The spec, reduced to M = 1..4 on 4 segments, against studies/bernstein_order.py."""
    path = STUDIES / "bernstein_order.py"
    spec = importlib.util.spec_from_file_location("bernstein_order_script", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    study = load_spec(STUDIES / "bernstein_order.toml")
    study.tasks = [t for t in study.tasks if t.params["segments"] == 4 and t.params["order"] <= 4]
    _, written = run_study(study, tmp_path, progress=None)
    assert [Path(f).name for f in written["figures"]] == [
        "poles_zeros.png",
        "rhp_zeros.png",
        "frequency_error.png",
        "build_time.png",
    ]
    with xr.open_dataset(tmp_path / DATASET, engine="h5netcdf") as ds:
        for m in range(1, 5):
            row = script.analyse(study.rod, m, 4)
            point = ds.sel(segments=4, order=m)
            assert int(point["states"]) == row["states"]
            assert int(point["minimal_states"]) == row["minimal_states"]
            assert float(point["max_rel_error_band"]) == row["max_rel_error_band"]
            assert np.array_equal(point["rel_error"].values, row["rel_error"])
            rhp = np.sort(np.real(row["rhp_zeros"]))
            got = point["rhp_zeros_real"].values
            assert np.allclose(np.sort(got[np.isfinite(got)]), rhp, rtol=1e-12)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["done"] == 4


def test_readme_minimal_spec_runs_from_the_command_line(tmp_path, capsys):
    """The minimal spec of the sweeps page (docs/guide/sweeps.md, once the README's),
    reduced, through ``workbench sweep --json``."""
    from workbench.cli import main

    readme = (STUDIES.parent / "docs" / "guide" / "sweeps.md").read_text()
    text = readme.split("```toml\n", 1)[1].split("```", 1)[0]
    study = load_spec_text(text)
    assert study.dims == ("method", "truth_convection") and len(study.tasks) == 14
    small = text.replace("num = 7", "num = 2").replace(
        "[grid]", "[fixed]\ngrid = 200\nfrequencies = 2000\n\n[grid]"
    )
    spec = tmp_path / "alpha.toml"
    spec.write_text(small)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["tasks"] == 4 and doc["computed"] == 4 and doc["failed"] == 0
    assert len(doc["figures"]) == 1 and Path(doc["figures"][0]).stat().st_size > 0
    with xr.open_dataset(doc["dataset"], engine="h5netcdf") as ds:
        assert np.all(np.isfinite(ds["margin"].values))


def load_spec_text(text):
    from workbench.sweep import parse_spec

    return parse_spec(text, "readme.toml")


def _cover(study):
    """Tasks that take every value of every grid axis at least once (a diagonal through the
    grid), at the first Monte Carlo sample and, if some samples run no trials, at the first
    of those too: one step of every case of the spec."""
    sizes = [len(a.values) for a in study.axes]
    steps = max(sizes, default=1)
    samples = [0]
    if study.trial_samples is not None and study.trial_samples < study.samples:
        samples.append(study.trial_samples)
    wanted = set()
    for s in samples if study.draws else [None]:
        for i in range(steps):
            index = tuple(i % n for n in sizes) + ((s,) if s is not None else ())
            wanted.add(index)
    return [t for t in study.tasks if t.index in wanted]


@pytest.mark.parametrize("path", sorted(STUDIES.glob("*.toml")), ids=lambda p: p.name)
def test_every_study_spec_runs_one_step_of_every_case(path, tmp_path):
    """Issue 18: every shipped spec runs without a failed task or a traceback, its figures
    and summaries drawn; the cases: every value of every axis, with and without trials."""
    study = load_spec(path)
    study.tasks = _cover(study)
    axes = {a.name: set(a.values) for a in study.axes}
    for name, values in axes.items():
        assert {t.params[name] for t in study.tasks} == values
    outcome, written = run_study(study, tmp_path, progress=None)
    store = TaskStore(tmp_path / STORE)
    try:
        errors = [e for _, _, e in store.results().values() if e]
    finally:
        store.close()
    assert outcome.failed == 0 and not errors, errors
    assert outcome.computed == len({t.key for t in study.tasks})
    assert len(written["figures"]) == len(study.figures)
    assert all(Path(f).stat().st_size > 0 for f in written["figures"])
    assert len(written["summary"]["entries"]) == len(study.summaries)
