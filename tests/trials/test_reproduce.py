"""``workbench reproduce``: the whole case study into one folder, numbers beside the paper's."""

from __future__ import annotations

import json
import re

import pytest

from workbench.cli import main
from workbench.reproduce import PAPER
from workbench.runstore import load_run


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    assert main(["reproduce", "--out", str(out)]) == 0
    return out


def test_report_and_summary(reproduced, capsys):
    summary = json.loads((reproduced / "summary.json").read_text())
    table = {row["key"]: row for row in summary["table"]}
    assert set(PAPER) <= set(table)
    # the paper column holds the paper's numbers (typed in here from Sec. III and V)
    stated = {"full_states": 13, "minimal_states": 10, "cancelled": 3, "zeros": 9}
    stated |= {"rhp_zero": 0.1011, "relative_degree": 1, "N": 4.8575, "closed_loop_states": 21}
    stated |= {"pwy_at_cutoff": 0.03, "hinf_i": 0.093, "hinf_ii": 0.869, "hinf_iii": 0.931}
    stated |= {"max_L_ii": 20.0, "max_L_iii": 20.0, "trials_iii": 3}
    assert {key: table[key]["paper"] for key in stated} == stated
    verdict = {key: row["verdict"] for key, row in table.items()}
    for key in ("full_states", "minimal_states", "N", "rhp_zero", "hinf_ii", "hinf_iii"):
        assert verdict[key].startswith("agrees"), (key, verdict[key])
    assert verdict["hinf_i"].startswith("improves on the paper: 0.0764 against the paper's 0.093")
    assert (
        "certified lower bound" in verdict["hinf_i"] and "over all frequencies" in verdict["hinf_i"]
    )
    assert verdict["trials_iii"].startswith("differs") and "rig experiment" in verdict["trials_iii"]
    for tag in ("i", "ii", "iii"):  # the exact all-frequency norm, at least the grid's maximum
        for backend in ("cvxpy", "casadi"):
            grid = table[f"hinf_{tag}"]["this_run"][backend]
            assert grid <= table[f"hinf_exact_{tag}"]["this_run"][backend] <= grid * 1.01
    run = {key: row["this_run"] for key, row in table.items()}
    assert (run["full_states"], run["minimal_states"], run["cancelled"]) == (13, 10, 3)
    assert run["zeros"]["count"] == 9 and run["relative_degree"] == 1
    assert run["rhp_zero"] == [pytest.approx(0.1011, abs=5e-5)]
    assert run["N"] == pytest.approx(4.8575, abs=5e-4)
    assert run["closed_loop_states"] == 21
    assert run["pwy_at_cutoff"] == pytest.approx(0.0244, abs=5e-4)
    for backend in ("cvxpy", "casadi"):  # the paper's norms, from both backends
        assert run["hinf_ii"][backend] == pytest.approx(0.869, abs=1e-3)
        assert run["hinf_iii"][backend] == pytest.approx(0.931, abs=1e-3)
        assert run["hinf_i"][backend] < 0.093
        assert run["max_L_iii"][backend] == pytest.approx(20.0, abs=1e-3)
    assert run["trials_iii"] is not None and run["trials_iii"] <= 5
    html = (reproduced / "report.html").read_text()
    assert "<th>verdict</th>" in html and "improves on the paper" in html
    assert len(re.findall(r"src='data:image/png;base64,", html)) == 6
    for n in range(3, 9):
        assert f"Fig. {n}" in html
    pngs = sorted(p.name for p in (reproduced / "figures").glob("fig*.png"))
    assert [p[:4] for p in pngs] == ["fig3", "fig4", "fig5", "fig6", "fig7", "fig8"]


def test_runs_of_designs_ii_and_iii_are_kept(reproduced):
    for method in ("hinf-bounded", "proposed"):
        run = load_run(reproduced / "runs" / method)
        assert run.trial_numbers == list(range(1, 11))
        assert run.status["status"] == "complete"
        assert run.config["design"] == method
        assert set(run.designs) == {f"{method}/cvxpy", f"{method}/casadi"}


def test_reproduce_refuses_to_overwrite(reproduced, capsys):
    assert main(["reproduce", "--out", str(reproduced)]) == 2
    assert "--out must be a folder without an earlier reproduction" in capsys.readouterr().err


def test_an_out_that_cannot_be_made_is_one_line(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["reproduce", "--out", str(tmp_path / "file" / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out must be a folder that can be made" in err
