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
