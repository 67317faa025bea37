"""Studies are code: run them (as FMPy's test_examples does), and their figures can be read.

Every shipped study runs here: ``bernstein_order`` and ``ilc_trials`` at their
documented (full) size, the others at the reduced size ``--quick`` that still runs
every case (each in the test module of its area). The full size of every study runs
in ``test_every_study_at_its_full_size`` (slow: about 8 minutes on the 2-core
machine; set ``WORKBENCH_FULL_STUDIES=1`` to run it).
"""

import importlib.util
import json
import os
import re
from pathlib import Path

import pytest

from workbench.core import figstyle

STUDIES = Path(__file__).resolve().parent.parent / "studies"
SHIPPED = sorted(p.stem for p in STUDIES.glob("*.py"))


def load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def progress_lines(err: str) -> list[str]:
    """The study's progress lines: ``[   12.3 s] ...``, their times never going back."""
    lines = [ln for ln in err.splitlines() if re.match(r"\[\s*\d+\.\d s\] ", ln)]
    times = [float(ln[1:].split(" s]")[0]) for ln in lines]
    assert times == sorted(times)
    return lines


def test_every_study_writes_where_gitignore_covers():
    """``studies/out/<name>`` beside the studies (``.gitignore``: studies/out/), wherever run."""
    assert SHIPPED == [
        "bernstein_order",
        "compare_laws",
        "compare_solvers",
        "fmu_cosim",
        "ilc_trials",
        "mimo_ilc",
        "robustness_robust",
    ]
    ignored = (STUDIES.parent / ".gitignore").read_text().split()
    assert "studies/out/" in ignored
    for name in SHIPPED:
        text = (STUDIES / f"{name}.py").read_text()
        assert "studies_out" not in text, name
        assert 'DEFAULT_OUT = Path(__file__).resolve().parent / "out" / ' in text, name
        assert re.search(r"default=(DEFAULT_OUT|\"studies/out/)", text), name


def test_bernstein_order_study(tmp_path, capsys):
    """At its documented size: M = 1-12 on 4, 8 and 16 segments."""
    study = load("bernstein_order")
    with figstyle.linting() as problems:
        assert study.main(["--out", str(tmp_path)]) == 0
    assert problems == []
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
    assert set(rows) == {(s, m) for s in (4, 8, 16) for m in range(1, 13)}
    assert rows[(4, 3)]["states"] == 13 and rows[(4, 3)]["minimal_states"] == 10
    assert rows[(4, 3)]["rhp_zeros"][0][0] == pytest.approx(0.1011, abs=5e-5)
    assert "M = 3 on 4 segments" in doc["conclusion"]
    # the error in the ILC band shrinks with M on every segment count
    for s in (4, 8, 16):
        errs = [rows[(s, m)]["max_rel_error_band"] for m in (1, 2, 4)]
        assert errs[0] > errs[1] > errs[2]
    assert len(progress_lines(capsys.readouterr().err)) >= 36  # a line per (S, M)


def test_compare_laws_study_quick(tmp_path, capsys):
    """Every case (law, rod, noise level) at a reduced size, the constrained case in full."""
    study = load("compare_laws")
    with figstyle.linting() as problems:
        assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    assert problems == []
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
    laws = {"paper", "p-type", "inverse-model", "norm-optimal", "gradient", "constrained"}
    laws |= {"data-driven"}
    assert {(r["law"], r["plant"]) for r in doc["rows"]} == {
        (law, rod) for law in laws for rod in ("pde", "pde +20%", "pde -20%")
    }
    rows = {r["law"]: r for r in doc["rows"] if r["plant"] == "pde"}
    # the constrained must-show, in the study's own table (10 trials, tight limits)
    con, clipped = doc["constrained"]["rows"]
    assert con["max_beyond_limits"] == 0.0 and con["saturated_samples"] == 0
    assert clipped["saturated_samples"] > 0  # the unconstrained law does want more
    assert con["final_rms"] < clipped["final_rms"]
    assert doc["constrained"]["verdict"] == {
        "never_beyond_limits": True,
        "lower_final_rms_than_clipped": True,
    }
    out, err = capsys.readouterr()
    assert "never commands beyond the limits: yes" in out
    # every law at every noise level of the study
    assert {(r["law"], r["noise"]) for r in doc["noise"]} == {
        (law, n) for law in laws for n in study.NOISES
    }
    lo, hi = doc["limits"]
    for r in rows.values():
        assert r["peak_heat_flow"] <= max(-lo, hi)  # the limits hold for every law
        assert r["rms"][-1] < r["rms"][0]  # every law learns on pde
    # the model-based laws beat the model-free P-type
    assert rows["norm-optimal"]["final_rms"] < rows["p-type"]["final_rms"]
    assert len(progress_lines(err)) >= 7 * 3 + 7 * 5 + 2  # a line per run of trials


@pytest.mark.slow
@pytest.mark.skipif(
    not os.environ.get("WORKBENCH_FULL_STUDIES"),
    reason="the full size of every study takes about 8 minutes on 2 cores: "
    "set WORKBENCH_FULL_STUDIES=1",
)
@pytest.mark.parametrize("name", SHIPPED)
def test_every_study_at_its_full_size(name, tmp_path, capsys):
    """The documented size, to the end, without a traceback, every figure readable."""
    study = load(name)
    with figstyle.linting() as problems:
        code = study.main(["--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err[-3000:]
    assert "Traceback" not in out + err
    assert problems == []
    assert len(progress_lines(err)) >= 3
    assert list(tmp_path.rglob("*.png"))
