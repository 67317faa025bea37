"""``workbench mimo``: the JSON contract of design, one-line errors, the model table."""

import json

import pytest

from workbench.cli import main
from workbench.design import JSON_KEYS


def _json(capsys, argv):
    code = main(argv)
    out = capsys.readouterr().out
    return code, json.loads(out) if out.strip().startswith(("{", "[")) else out


def test_design_json_contract_and_figures(capsys, tmp_path):
    code, doc = _json(
        capsys,
        [
            "mimo",
            "design",
            "--method",
            "hinf-bounded",
            "--taps",
            "1",
            "--grid",
            "24",
            "--frequencies",
            "600",
            "--figures",
            str(tmp_path),
            "--json",
        ],
    )
    assert code == 0
    assert set(JSON_KEYS) <= set(doc)  # the same keys as ``workbench design --json``
    assert doc["hinf"] < 1 and doc["dense"]["hinf"] < 1 and doc["dense"]["converged"]
    assert len(doc["per_channel"]["hinf_diagonal"]) == 4
    assert doc["decentralised"]["hinf_coupled"] >= max(doc["decentralised"]["hinf_channels"])
    assert (tmp_path / "mimo_sigma.png").stat().st_size > 1000
    assert (tmp_path / "mimo_channels.png").is_file()
    assert len(doc["l"]) == 1 and len(doc["l"][0]) == 4


def test_model_table(capsys):
    code, rows = _json(capsys, ["mimo", "model", "--orders", "1-4", "--json"])
    assert code == 0
    assert [r["full_states"] for r in rows] == [5, 9, 13, 17]
    assert all(r["rhp_zeros"] == [] for r in rows)


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["mimo", "design", "--taps", "0"], "--taps"),
        (["mimo", "design", "--lag-taps", "-1"], "--lag-taps"),
        (["mimo", "simulate", "--plant", "design"], "--plant"),
        (["mimo", "model", "--orders", "3-1"], "--orders"),
    ],
)
def test_bad_input_one_line_exit_2(capsys, argv, flag):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0]
