"""``workbench reproduce --robust``: the robust section end to end, at a reduced size.

Six held-out rods for the margins, the report's trials on the pde plant of the first
two, the robust design with cvxpy only (the backends' agreement is tested with the
design, tests/design); the paper's part is the full one.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from workbench.cli import main
from workbench.core import figstyle
from workbench.core.errors import OptionError
from workbench.report.robust import RobustSectionSettings
from workbench.sweep.robust import (
    DEFAULT_UNCERTAINTY,
    RobustSettings,
    held_out_check,
    parse_uncertainty,
)
from workbench.sweep.robustcompare import first_below

RODS, TRIAL_RODS = 6, 2
SMALL = ["--robust-rods", str(RODS), "--robust-trial-rods", str(TRIAL_RODS)]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce_robust") / "out"
    with figstyle.linting() as problems:
        argv = ["reproduce", "--robust", *SMALL, "--robust-backends", "cvxpy", "--out", str(out)]
        assert main(argv) == 0
    assert problems == []  # every figure saved (the section's too) passes figstyle's lint
    return out


def test_section_in_report_summary_and_manifest(reproduced):
    html = (reproduced / "report.html").read_text()
    assert "Beyond the paper: the robust design on rods other than the nominal one" in html
    assert len(re.findall(r"src='data:image/png;base64,", html)) == 6 + 2  # Figs. 3-8 + robust
    for name in ("margin_histogram", "rms_envelope"):
        assert (reproduced / "robust" / "figures" / f"{name}.png").stat().st_size > 5000
    summary = json.loads((reproduced / "summary.json").read_text())
    assert summary["files"]["robust"] == str(reproduced / "robust" / "robust.json")
    assert summary["seconds"]["robust"] > 0
    keys = {row["key"] for row in summary["table"]}
    assert {"robust_converge", "robust_max_margin", "robust_below", "robust_median_trials"} <= keys
    manifest = json.loads((reproduced / "reproduction.json").read_text())
    assert manifest["status"] == "complete" and "robust" in manifest["entries"]
    assert manifest["settings"]["robust"] == {
        "rods": RODS, "trial_rods": TRIAL_RODS, "backends": ["cvxpy"],
    }  # fmt: skip
    assert "--robust --robust-rods 6 --robust-trial-rods 2" in manifest["command"]


def test_table_counts_are_what_the_margins_and_trials_say(reproduced):
    n = json.loads((reproduced / "robust" / "robust.json").read_text())
    table = {
        r["key"]: r["this_run"]
        for r in json.loads((reproduced / "summary.json").read_text())["table"]
    }
    assert list(n["designs"]) == ["hinf-bounded", "proposed", "robust"]
    html = (reproduced / "report.html").read_text()
    for name, d in n["designs"].items():
        margins, rms = np.asarray(d["margins"], float), np.asarray(d["rms"], float)
        assert margins.shape == (RODS,) and rms.shape == (TRIAL_RODS, 10)
        assert d["converge"] == table["robust_converge"][name] == int(np.sum(margins < 1))
        assert d["max_margin"] == table["robust_max_margin"][name] == margins.max()
        below = int(np.sum(rms[:, -1] < 0.1))
        assert d["below_by_last_trial"] == table["robust_below"][name] == below
        first = [first_below(r, 0.1) for r in rms]
        reached = [f for f in first if np.isfinite(f)]
        median = float(np.median(reached)) if reached else None
        assert d["median_trials_to_threshold"] == table["robust_median_trials"][name] == median
        assert f"{d['converge']} of {RODS}</td><td>{margins.max():.4f}" in html
    # the robust design's margins: the held-out check on the same rods, computed here again
    u = parse_uncertainty(DEFAULT_UNCERTAINTY)
    assert n["settings"]["held_out_seed"] == u.seed != n["settings"]["design_seed"]
    robust = n["robust"]["cvxpy"]
    assert robust["scenarios"] >= 2**u.dim and robust["rounds"] >= 1
    assert robust["dual_bound"] <= robust["objective"] * (1 + 1e-6)
    assert robust["gamma"] <= 0.99 + 1e-6  # gamma_max of the robust design
    # the report's (iii) loses rods the robust design keeps (the robustness study's finding)
    d = n["designs"]
    assert d["robust"]["converge"] == RODS and d["robust"]["max_margin"] < 1
    assert d["robust"]["max_margin"] < d["proposed"]["max_margin"]


def test_robust_margins_agree_with_a_fresh_check(reproduced):
    """The section's (iii) margins are held_out_check's on the first RODS rods of the spec."""
    from workbench.control.innerloop import InnerLoop
    from workbench.design import DesignProblem, DesignSettings, solve

    n = json.loads((reproduced / "robust" / "robust.json").read_text())
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    u = parse_uncertainty(DEFAULT_UNCERTAINTY)
    h = held_out_check(u, loop, problem, solve(problem).l, RobustSettings(held_out=RODS))
    np.testing.assert_allclose(n["designs"]["proposed"]["margins"], h.margins, rtol=1e-9)


def test_resume_keeps_a_finished_section_and_refuses_other_sizes(reproduced, tmp_path, capsys):
    out = tmp_path / "again"
    shutil.copytree(reproduced, out)
    manifest = json.loads((out / "reproduction.json").read_text())
    (out / "reproduction.json").write_text(json.dumps(manifest | {"status": "interrupted"}))
    (out / "report.html").unlink()  # interrupted before the report
    base = ["reproduce", "--resume", "--out", str(out)]
    for argv in (["--robust", "--robust-rods", "5"], []):  # other sizes; the section off
        assert main([*base, *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "robust" in err[0], err
    assert main([*base, "--robust", *SMALL, "--robust-backends", "cvxpy"]) == 0
    err = capsys.readouterr().err
    assert f"robust: the section in {out / 'robust'} is finished, kept" in err
    assert "robust: design with" not in err  # nothing of the section computed again
    html = (out / "report.html").read_text()
    assert "Beyond the paper: the robust design on rods other than the nominal one" in html
    before = json.loads((reproduced / "summary.json").read_text())["table"]
    after = json.loads((out / "summary.json").read_text())["table"]
    assert [r for r in after if r["key"].startswith("robust_")] == [
        r for r in before if r["key"].startswith("robust_")
    ]


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--robust-rods", "6"], "--robust-rods"),  # without --robust
        (["--robust-trial-rods", "2"], "--robust-trial-rods"),
        (["--robust", "--robust-rods", "0"], "--robust-rods"),
        (["--robust", "--robust-rods", "1001"], "--robust-rods"),
        (["--robust", "--robust-rods", "x"], "--robust-rods"),
        (["--robust", "--robust-rods", "4", "--robust-trial-rods", "5"], "--robust-trial-rods"),
        (["--robust", "--robust-trial-rods", "0"], "--robust-trial-rods"),
        (["--robust", "--robust-backends", "cvxpy,mosek"], "--robust-backends"),
    ],
)
def test_bad_robust_options_are_one_line_before_any_work(tmp_path, capsys, argv, flag):
    out = tmp_path / "out"
    assert main(["reproduce", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert not out.exists()


def test_settings_refuse_bad_sizes_in_the_api():
    with pytest.raises(OptionError, match="rods"):
        RobustSectionSettings(rods=0)
    with pytest.raises(ValueError, match="trial_rods"):
        RobustSectionSettings(rods=3, trial_rods=4)
    assert RobustSectionSettings(rods=3, trial_rods=3).backends == ("cvxpy", "casadi")
