"""``workbench design --method robust``: bad uncertainty specs, the JSON, the exit codes, the
held-out rods on the sweep's executors (``--workers``, ``--scheduler``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.control.innerloop import InnerLoop
from workbench.core import defaults
from workbench.design import DesignProblem, DesignSettings
from workbench.model.analysis import design_model
from workbench.sweep.robust import RobustSettings, held_out_check, parse_uncertainty

SPEC = """\
[study]
name = "small-box"

[random]
samples = 6
seed = 4242
truth_specific_heat = { dist = "uniform", low = "90 %", high = "110 %" }
truth_density = { dist = "uniform", low = "90 %", high = "110 %" }
"""

#: Small enough for a test: 10 taps, 200 frequencies, few search rods.
FAST = ["--taps", "10", "--grid", "200", "--held-out", "6"]


def _run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        (
            SPEC.replace("truth_density", "truth_viscosity"),
            "random.truth_viscosity must be a known parameter",
        ),
        (
            SPEC.replace(
                'low = "90 %", high = "110 %" }\ntruth_density',
                'low = "90 %", high = "90 %" }\ntruth_density',
            ),
            "low < high",
        ),  # fmt: skip
        (
            SPEC.replace('"90 %", high = "110 %" }\n', "0.5, high = 2 }\n", 1)
            .replace(
                'truth_specific_heat = { dist = "uniform", low = 0.5, high = 2 }',
                'truth_density = { dist = "uniform", low = 0.5, high = 2 }',
            )
            .replace('truth_density = { dist = "uniform", low = "90 %", high = "110 %" }\n', ""),
            "random.truth_density must be a range inside the plausible [1, 100000] kg/m^3",
        ),
        (
            SPEC + 'g = { dist = "uniform", low = 10, high = 20 }\n',
            "random.g must be an uncertain rod parameter",
        ),
        (SPEC + "[grid]\ng = [10, 20]\n", "grid must be only [study] and [random]"),
        ('[study]\nname = "x"\n', "random must be the uncertain rod parameters"),
    ],  # fmt: skip
)
def test_a_bad_uncertainty_spec_is_one_line_exit_2(capsys, tmp_path, spec, words):
    path = tmp_path / "u.toml"
    path.write_text(spec)
    code, out, err = _run(capsys, ["design", "--method", "robust", "--uncertainty", str(path)])
    assert code == 2, (out, err)
    line = err.strip().splitlines()[-1]
    assert "Traceback" not in err and words in line, err


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--uncertainty", "no_such.toml"], "--uncertainty must be an existing uncertainty spec"),
        (["--robust-seed", "4242"], "--robust-seed must be a seed other than the held-out"),
        (["--weight", "-1"], "--weight must be a number in [0, 1000]"),
        (["--margin-bound", "1.5"], "--margin-bound must be a number in (0, 1]"),
        (["--frequencies", "1000"], "--frequencies must be not given with --method robust"),
    ],
)
def test_bad_robust_options_are_one_line_exit_2(capsys, tmp_path, extra, words):
    path = tmp_path / "u.toml"
    path.write_text(SPEC)
    argv = ["design", "--method", "robust", "--uncertainty", str(path), *FAST]
    if extra[0] == "--uncertainty":
        argv = ["design", "--method", "robust", *FAST]
    code, out, err = _run(capsys, [*argv, *extra])
    assert code == 2, (out, err)
    assert "Traceback" not in err and words in err.strip().splitlines()[-1], err


def test_the_robust_design_json_and_its_held_out_verdict(capsys, tmp_path):
    path = tmp_path / "u.toml"
    path.write_text(SPEC)
    argv = ["design", "--method", "robust", "--uncertainty", str(path), *FAST, "--json"]
    code, out, err = _run(capsys, argv)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["method"] == "robust" and doc["verified"]["passed"]
    block = doc["robust"]
    assert block["scenarios"] >= 4 + 16 and block["rounds"] >= 1 and block["converged"]
    assert set(block["worst_rod"]) == {"specific_heat", "density"}
    held = block["held_out"]
    assert held["draws"] == 6 and held["converge"] == 6 and held["seed"] == 4242
    assert held["max_margin"] <= 0.99 and held["passed"]
    assert block["worst_margin"] <= doc["hinf"] + 1e-3 and doc["hinf"] <= 0.99 + 1e-6
    assert len(doc["l"]) == 10
    # the same design with a bound no rod can meet: the check fails, exit code 1
    code, out, err = _run(capsys, [*argv, "--margin-bound", "0.5"])
    assert code == 1, err
    assert json.loads(out)["robust"]["held_out"]["passed"] is False


def test_the_held_out_rods_on_two_workers_give_the_certificate_of_this_process(capsys, tmp_path):
    path = tmp_path / "u.toml"
    path.write_text(SPEC)
    argv = ["design", "--method", "robust", "--uncertainty", str(path), *FAST]
    code, out, err = _run(capsys, [*argv, "--workers", "2", "--json"])
    assert code == 0, err
    doc = json.loads(out)
    held = doc["robust"]["held_out"]
    assert "held-out: 6/6 rods" in err  # the sweep's progress line, on stderr
    # the same taps checked in this process, the loop rebuilt as the command builds it
    u = parse_uncertainty(SPEC, "u")
    loop = InnerLoop.design(design_model(u.rod, defaults.ORDER))
    settings = DesignSettings(taps=10, grid=200, gamma_max=defaults.ROBUST_GAMMA_MAX)
    problem = DesignProblem.from_loop(loop, settings)
    here = held_out_check(u, loop, problem, np.array(doc["l"]), RobustSettings(held_out=6))
    assert held["margins"] == here.margins.tolist()
    assert held["draws"] == 6 and held["max_margin"] == here.max_margin and held["passed"]


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--workers", "0"], "--workers must be an integer from 1 to 512, got 0"),
        (
            ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
            "--workers must be not given with --scheduler",
        ),
        (["--method", "proposed", "--workers", "2"], "--workers must be given only with"),
        (["--method", "proposed", "--scheduler", "tcp://h:1"], "--scheduler must be given only"),
    ],
)
def test_bad_execution_options_are_one_line_exit_2(capsys, extra, words):
    argv = ["design", *extra] if "proposed" in extra else ["design", "--method", "robust", *extra]
    code, out, err = _run(capsys, argv)
    assert code == 2, (out, err)
    assert "Traceback" not in err and words in err.strip().splitlines()[-1], err
