"""``workbench design``: the JSON contract, exports and one-line refusals with exit code 2."""

import json
import subprocess
import sys

import pytest

from workbench.cli import main
from workbench.design.export import load_json, load_mat

KEYS = [
    "method",
    "backend",
    "solver",
    "status",
    "l",
    "hinf",
    "max_abs_L",
    "convergence_at_omega_r",
    "objective",
    "iterations",
    "solve_seconds",
    "dual_bound",
    "verified",
    "hinf_exact",
]
VERIFIED_KEYS = [
    "objective",
    "solver_objective",
    "dual_bound",
    "gap",
    "violation",
    "tolerance",
    "passed",
    "reason",
]


def test_json_keys_exactly_and_paper_value(capsys):
    assert main(["design", "--method", "hinf-bounded", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == KEYS
    assert doc["method"] == "hinf-bounded" and doc["backend"] == "cvxpy"
    assert doc["solver"] == "CLARABEL" and doc["status"] == "optimal"
    assert doc["hinf"] == pytest.approx(0.869, abs=5e-4) and doc["max_abs_L"] <= 20 + 1e-6
    assert len(doc["l"]) == 10 and doc["dual_bound"] <= doc["objective"]
    ver = doc["verified"]
    assert list(ver) == VERIFIED_KEYS and ver["passed"] is True and ver["reason"] == ""
    assert ver["objective"] == doc["objective"] and ver["violation"] <= ver["tolerance"] == 1e-6
    assert 0 <= ver["gap"] <= 1e-6 and abs(ver["solver_objective"] - doc["objective"]) < 1e-6
    # the supremum over all frequencies is above the grid's maximum, and close to it
    assert doc["hinf"] <= doc["hinf_exact"] <= doc["hinf"] * (1 + 1e-3)


def test_casadi_json_on_a_real_stdout_is_clean(capsys):
    # a subprocess has a real stdout, where solver banners would land
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "workbench.cli",
            "design",
            "--backend",
            "casadi",
            "--solver",
            "sqpmethod",
            "--method",
            "hinf",
            "--grid",
            "200",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    doc = json.loads(out.stdout)
    assert doc["backend"] == "casadi" and doc["solver"] == "sqpmethod"
    # a real solve, judged by the success rule: exit 0, verified, and cvxpy's optimum
    assert out.returncode == 0 and doc["status"] == "Solve_Succeeded"
    assert doc["verified"]["passed"] is True and doc["verified"]["gap"] <= 1e-6
    # cvxpy's optimum in this process (only CasADi's banners need the real stdout)
    assert main(["design", "--method", "hinf", "--grid", "200", "--json"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert doc["objective"] == pytest.approx(ref["objective"], abs=1e-6)


def test_human_output_and_exports(tmp_path, capsys):
    js, mat = tmp_path / "lq.json", tmp_path / "lq.mat"
    assert main(["design", "--taps", "6", "--grid", "300", "--export", str(js)]) == 0
    assert main(["design", "--taps", "6", "--grid", "300", "--export", str(mat)]) == 0
    out = capsys.readouterr().out
    assert "H-infinity" in out and "certificate" in out
    (L1, Q1), (L2, Q2) = load_json(js), load_mat(mat)
    assert L1.taps == 6 and L1 == L2 and Q1 == Q2


def test_infeasible_is_reported_not_raised(capsys):
    code = main(["design", "--method", "hinf-bounded", "--gamma-max", "0.5", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 1 and doc["status"] == "infeasible" and doc["l"] is None


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--g", "0"], "--g"),
        (["--g", "-3"], "--g"),
        (["--omega-r", "3.5"], "--omega-r"),
        (["--omega-r", "-1"], "--omega-r"),
        (["--taps", "0"], "--taps"),
        (["--grid", "1"], "--grid"),
        (["--cutoff-hz", "0.5"], "--cutoff-hz"),
        (["--solver", "MOSEKX"], "--solver"),
        (["--backend", "casadi", "--solver", "CLARABEL"], "--solver"),
        (["--export", "x.txt"], "--export"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, flag):
    assert main(["design", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and flag in err and "Traceback" not in err


def test_not_installed_solver_names_the_installed(capsys):
    assert main(["design", "--solver", "GUROBI"]) == 2
    assert "CLARABEL" in capsys.readouterr().err


def test_bad_method_is_an_argparse_error(capsys):
    assert main(["design", "--method", "h2"]) == 2  # the parser's refusal, returned
    assert "--method must be one of" in capsys.readouterr().err


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
@pytest.mark.parametrize("method", ["hinf", "hinf-bounded", "proposed"])
def test_json_has_the_exact_norm_and_verification_for_every_design(capsys, method, backend):
    """``hinf_exact`` and ``verified`` in ``design --json`` for designs (i), (ii), (iii), both
    backends, against the API's own solve and a denser grid than the command's."""
    import numpy as np

    from workbench.design import DesignProblem, DesignSettings, solve

    args = ["design", "--method", method, "--backend", backend, "--grid", "300", "--json"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["verified"]["passed"] is True and doc["verified"]["objective"] == doc["objective"]
    problem = DesignProblem.paper(DesignSettings(method=method, grid=300))
    ref = solve(problem, backend)
    assert doc["hinf_exact"] == pytest.approx(ref.hinf_exact, rel=1e-9)
    dense = problem.on_frequencies(np.linspace(0.0, np.pi, 20_000)).evaluate(doc["l"]).hinf
    assert doc["hinf"] <= doc["hinf_exact"] and dense <= doc["hinf_exact"] * (1 + 1e-12)
