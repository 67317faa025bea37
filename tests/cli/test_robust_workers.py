"""``workbench design --method robust --workers N`` (and ``--scheduler``): the held-out rods on
the sweep engine's executors, the same certificate as in this process; bad values refused."""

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

FAST = ["--taps", "10", "--grid", "200", "--held-out", "6"]


def _run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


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
