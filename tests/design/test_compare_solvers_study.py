"""The solver comparison study runs at reduced size (studies are code), never silent."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

from workbench import figstyle

STUDY = Path(__file__).resolve().parents[2] / "studies" / "compare_solvers.py"


def test_compare_solvers_quick(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("compare_solvers", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    with figstyle.linting() as problems:
        assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    assert problems == []
    for name in (
        "table.csv",
        "results.json",
        "fig5.png",
        "fig6.png",
        "sweep_g.png",
        "sweep_omega_r.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    # every successful solver agrees on each design, and the bounded designs are near the paper's
    assert all(v < 1e-6 for v in doc["spread_of_hinf_across_solvers"].values())
    assert doc["best"]["hinf-bounded"]["hinf"] == pytest.approx(0.869, abs=5e-3)
    assert doc["best"]["hinf"]["hinf"] < 0.093
    # the sweep re-used one build per backend and solved every value
    for backend in ("cvxpy", "casadi"):
        sweep = doc["sweep_g"][backend]
        assert len(sweep["hinf"]) == 4 and all(s for s in sweep["status"])
        assert sweep["hinf"] == sorted(sweep["hinf"], reverse=True)  # looser g, lower norm
    out, err = capsys.readouterr()
    assert "best H-infinity norms" in out
    # a line per solve and per re-solve of a sweep, each with the time since the start
    steps = [ln for ln in err.splitlines() if re.match(r"\[\s*\d+\.\d s\] ", ln)]
    solves = [ln for ln in steps if re.search(r"solve \d+/\d+: ", ln)]
    assert len(solves) == len(doc["rows"]) and sum(" sweep g = " in ln for ln in steps) == 8
    # every solver's row carries the verification and the all-frequency norm
    rows = doc["rows"]
    assert len(doc["verified"]) == len(rows) >= 6
    # every installed solver of both backends is in the table for every design (SCS, slow,
    # too), each with its verification and all-frequency norm
    from workbench.design import installed_solvers

    expected = {
        (m, b, s)
        for m in ("hinf", "hinf-bounded", "proposed")
        for b in ("cvxpy", "casadi")
        for s in installed_solvers(b)
    }
    assert {(r["method"], r["backend"], r["solver"]) for r in rows} == expected
    assert all({"hinf_exact", "verified", "gap", "violation"} <= set(r) for r in rows)
    for r in rows:
        if r["verified"]:
            assert r["violation"] <= r["tolerance"] and abs(r["gap"]) <= r["tolerance"]
            assert r["hinf"] <= r["hinf_exact"]  # (i) on 200 points: 0.0725, truly 0.084
        else:
            assert doc["verified"][f"{r['method']}/{r['backend']}/{r['solver']}"]["reason"]
    header = (tmp_path / "table.csv").read_text().splitlines()[0].split(",")
    assert {"hinf_exact", "verified", "violation", "gap", "tolerance"} <= set(header)
