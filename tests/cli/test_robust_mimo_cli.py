"""``--method robust`` for four channels: ``design --inputs 1,2,3,4`` and ``mimo design``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .test_robust_cli import _run

SPEC = """\
[study]
name = "small-box"

[random]
samples = 4
seed = 4242
truth_specific_heat = { dist = "uniform", low = "90 %", high = "110 %" }
truth_convection = { dist = "uniform", low = "90 %", high = "110 %" }
"""
FOUR = ["--inputs", "1,2,3,4", "--outputs", "1,2,3,4"]
#: Small enough for a test: 2 taps of each entry, 60 frequencies, 2 held-out rods.
FAST = ["--taps", "2", "--grid", "60", "--held-out", "2"]


@pytest.fixture()
def spec(tmp_path):
    path = tmp_path / "u.toml"
    path.write_text(SPEC)
    return str(path)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (
            ["mimo", "design", "--method", "robust", "--frequencies", "1000"],
            "--frequencies must be not given with --method robust",
        ),
        (
            ["design", "--method", "robust", *FOUR, "--lag-taps", "1"],
            "--lag-taps must be not given with --method robust",
        ),
        (
            ["mimo", "design", "--method", "robust", "--figures", "."],
            "--figures must be not given with --method robust",
        ),
        (["mimo", "design"], "--uncertainty must be given only with --method robust"),
    ],  # fmt: skip
)
def test_bad_options_of_the_4x4_robust_design_are_one_line_exit_2(capsys, spec, argv, words):
    code, out, err = _run(capsys, [*argv, "--uncertainty", spec])
    assert code == 2, (out, err)
    assert "Traceback" not in err and words in err.strip().splitlines()[-1], err


def test_the_4x4_robust_design_json_and_its_held_out_verdict(capsys, spec):
    code, out, err = _run(
        capsys, ["design", "--method", "robust", *FOUR, "--uncertainty", spec, *FAST, "--json"]
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["method"] == "robust" and doc["verified"]["passed"]
    assert np.shape(doc["l"]) == (2, 4, 4)  # 2 taps of a 4 x 4 L
    block = doc["robust"]
    assert block["scenarios"] >= 4 + 16 and block["rounds"] >= 1 and block["converged"]
    assert set(block["worst_rod"]) == {"specific_heat", "convection"}
    assert block["worst_margin"] <= doc["hinf"] + 1e-3 and doc["hinf"] <= 0.99 + 1e-6
    held = block["held_out"]
    assert held["draws"] == 2 and held["seed"] == 4242 and held["passed"]
    assert held["converge"] == 2 and held["max_margin"] <= 0.99
    # mimo design takes the same method; a bound below the held-out margins fails: exit 1
    bound = f"{0.5 * held['max_margin']:.6f}"
    argv = ["mimo", "design", "--method", "robust", "--uncertainty", spec, *FAST]
    code, out, err = _run(capsys, [*argv, "--margin-bound", bound])
    assert code == 1, err
    assert "design robust of 4 channels with cvxpy" in out
    assert "held-out rods (seed 4242): 2 of 2 converge monotonically" in out and "FAILED" in out
    taps = out.strip().splitlines()[-1].split("=")[1].split()
    assert np.abs(np.asarray(taps, float) - np.ravel(doc["l"])).max() < 1e-5  # the same design
