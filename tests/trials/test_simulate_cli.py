"""``workbench simulate``: the command-line contract."""

from __future__ import annotations

import json

import pytest

from workbench.cli import main
from workbench.cli.simulate import JSON_KEYS
from workbench.runstore import load_run


def test_simulate_json_contract(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "simulate",
            "--trials",
            "3",
            "--plant",
            "midr:3",
            "--seed",
            "4",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert tuple(doc) == JSON_KEYS
    for key in ("rms", "rms_measured", "max_abs_e", "max_abs_u", "saturated"):
        assert len(doc[key]) == 3
    assert doc["rms"][2] < doc["rms"][0]
    assert doc["saturated"] == [0, 0, 0]
    assert doc["run_dir"] == str(out)
    assert "trial  3/3" in captured.err  # progress on stderr
    run = load_run(out)
    assert run.trial_numbers == [1, 2, 3]
    assert run.status["status"] == "complete"
    assert run.config["plant"] == "midr:3" and run.config["disturbances"]["seed"] == 4
    assert run.metrics[3]["rms"] == pytest.approx(doc["rms"][2])
    assert "proposed" in run.designs


def test_simulate_reports_saturation(tmp_path, capsys):
    code = main(
        ["simulate", "--trials", "1", "--plant", "design", "--u-min", "-2", "--u-max", "8", "--out",
         str(tmp_path / "r"), "--json"]
    )  # fmt: skip
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["saturated"][0] > 0 and doc["max_abs_u"][0] == pytest.approx(8.0)


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--plant", "midr:0"], "--plant"),
        (["--trials", "0"], "--trials"),
        (["--noise", "-0.1"], "--noise"),
        (["--seed", "-1"], "--seed"),
        (["--design", "hinf"], "--design"),
        (["--backend", "matlab"], "--backend"),
        (["--u-min", "3", "--u-max", "2"], "--u-max"),
        (["--trials", "x"], "--trials"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, args, flag):
    try:
        code = main(["simulate", *args, "--out", str(tmp_path / "x")])
    except SystemExit as exc:  # argparse's own checks (choices, types)
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and flag in err
    assert not (tmp_path / "x" / "trials.h5").exists()
