"""Studies are code: run them at reduced size (as FMPy's test_examples does)."""

import importlib.util
import json
from pathlib import Path

import pytest

STUDIES = Path(__file__).resolve().parent.parent / "studies"


def load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bernstein_order_study(tmp_path, capsys):
    study = load("bernstein_order")
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    for name in (
        "table.csv",
        "results.json",
        "poles_zeros.png",
        "rhp_zeros.png",
        "frequency_error.png",
        "build_time.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    rows = {(r["segments"], r["order"]): r for r in doc["rows"]}
    assert rows[(4, 3)]["states"] == 13 and rows[(4, 3)]["minimal_states"] == 10
    assert rows[(4, 3)]["rhp_zeros"][0][0] == pytest.approx(0.1011, abs=5e-5)
    assert "M = 3 on 4 segments" in doc["conclusion"]
    # the error in the ILC band shrinks with M on either segment count
    for s in (4, 8):
        errs = [rows[(s, m)]["max_rel_error_band"] for m in (1, 2, 4)]
        assert errs[0] > errs[1] > errs[2]


def test_compare_laws_study_quick(tmp_path, capsys):
    study = load("compare_laws")
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    for name in (
        "table.csv",
        "noise.csv",
        "constrained.csv",
        "results.json",
        "rms_per_trial.png",
        "final_input.png",
        "noise_sensitivity.png",
        "datadriven_frf.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    rows = {r["law"]: r for r in doc["rows"]}
    # the constrained must-show, in the study's own table (10 trials, tight limits)
    con, clipped = doc["constrained"]["rows"]
    assert con["max_beyond_limits"] == 0.0 and con["saturated_samples"] == 0
    assert clipped["saturated_samples"] > 0  # the unconstrained law does want more
    assert con["final_rms"] < clipped["final_rms"]
    assert doc["constrained"]["verdict"] == {
        "never_beyond_limits": True,
        "lower_final_rms_than_clipped": True,
    }
    assert "never commands beyond the limits: yes" in capsys.readouterr().out
    # every law at each noise level of the quick run
    assert {(r["law"], r["noise"]) for r in doc["noise"]} == {
        (law, n) for law in rows for n in (0.0, 0.1)
    }
    assert set(rows) == {
        "paper",
        "p-type",
        "inverse-model",
        "norm-optimal",
        "gradient",
        "constrained",
        "data-driven",
    }
    lo, hi = doc["limits"]
    for r in rows.values():
        assert r["peak_heat_flow"] <= max(-lo, hi)  # the limits hold for every law
        assert r["rms"][-1] < r["rms"][0]  # every law learns on pde
    # the model-based laws beat the model-free P-type
    assert rows["norm-optimal"]["final_rms"] < rows["p-type"]["final_rms"]
