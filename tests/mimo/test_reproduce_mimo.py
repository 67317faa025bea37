"""``workbench reproduce --mimo``: the MIMO section end to end, at a reduced design size.

The design is reduced through reproduce's own options (1 tap per entry of L, a
grid of 48 frequencies, certification on 1000, the model table for M = 3 only);
the trials are the full ten of 1200 samples on ``pde``, with noise on every
sensor, ambient drift and the heat-flow limits of every heater.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from workbench.cli import main
from workbench.core import defaults
from workbench.runfolder import load_run, run_state

REDUCED = [
    "--mimo-taps",
    "1",
    "--mimo-grid",
    "48",
    "--mimo-frequencies",
    "1000",
    "--mimo-orders",
    "3",
]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce_mimo") / "out"
    assert main(["reproduce", "--mimo", *REDUCED, "--out", str(out)]) == 0
    return out


def test_every_channel_converges_in_the_run_folder(reproduced):
    run = load_run(reproduced / "mimo" / "run")
    assert run.status["status"] == "complete" and run_state(run.path) == "complete"
    assert run.trial_numbers == list(range(1, 11))
    assert run.config["kind"] == "mimo" and run.config["plant"] == "pde"
    first, last = run.trials[0], run.trials[-1]
    for j in range(1, 5):
        # the RMS from the stored signals themselves, not from the stored numbers
        rms = [np.sqrt(np.mean((t[f"reference_{j}"] - t[f"y_{j}"]) ** 2)) for t in (first, last)]
        assert rms[1] < rms[0] / 5, (j, rms)
        assert rms[0] == pytest.approx(run.metrics[1][f"rms_{j}"], rel=1e-12)
        for t in run.trials:  # the limits hold on every heater; the noise is on every sensor
            assert np.abs(t[f"u_{j}"]).max() <= defaults.MIMO_HEAT_FLOW_MAX + 1e-12
            np.testing.assert_allclose(t[f"y_measured_{j}"] - t[f"y_{j}"], t[f"noise_{j}"])
            assert 0.5 * defaults.NOISE_STD < np.std(t[f"noise_{j}"]) < 2 * defaults.NOISE_STD
    assert last["theta_a"][-1] > first["theta_a"][-1] > 0  # the ambient drifts over the run
    noise = np.column_stack([first[f"noise_{j}"] for j in range(1, 5)])
    assert np.abs(np.corrcoef(noise.T) - np.eye(4)).max() < 0.15  # a generator per sensor


def test_figures_and_the_section_of_the_report(reproduced):
    figures = reproduced / "mimo" / "figures"
    for name in ("mimo_sigma", "mimo_channels", "mimo_rms", "mimo_profile"):
        assert (figures / f"{name}.png").stat().st_size > 5000
    html = (reproduced / "report.html").read_text()
    assert "Beyond the paper: ILC of the channel set 4x4, heaters 1-4 to midpoints 1-4" in html
    assert len(re.findall(r"src='data:image/png;base64,", html)) == 6 + 4  # Figs. 3-8 + MIMO
    assert "decentralised (4 SISO designs)" in html and "RMS channel 4" in html
    assert "hinf_exact (all frequencies)" in html and "dual bound" in html


def test_summary_rows_and_numbers_agree_with_the_run(reproduced):
    summary = json.loads((reproduced / "summary.json").read_text())
    table = {row["key"]: row["this_run"] for row in summary["table"]}
    mimo = json.loads((reproduced / "mimo" / "mimo.json").read_text())
    assert summary["files"]["mimo_run"] == str(reproduced / "mimo" / "run")
    assert summary["seconds"]["mimo"] > 0
    assert mimo["settings"]["taps"] == 1 and mimo["settings"]["frequencies"] == 1000
    hinf = table["mimo_hinf"]
    assert hinf["cvxpy"] < 1 and hinf["casadi"] == pytest.approx(hinf["cvxpy"], rel=1e-4)
    # the SDP's dual bound on the working set: below the dense maximum, and close to it
    bound, dense = mimo["designs"]["cvxpy"]["dual_bound"], mimo["designs"]["cvxpy"]["hinf_dense"]
    assert dense * (1 - 1e-3) <= bound <= dense * (1 + 1e-6)
    # the decentralised design, on the coupled plant, is no better than any of its channels
    base = mimo["decentralised"]
    assert table["mimo_hinf_decentralised"] == base["hinf_dense"]
    assert base["hinf_dense"] >= max(base["hinf_channels"]) - 1e-9
    # every design's all-frequency norm: at least the dense grid's maximum, and close to it
    for d in (*mimo["designs"].values(), base):
        assert d["hinf_dense"] <= d["hinf_exact"] <= d["hinf_dense"] * (1 + 1e-3)
    assert table["mimo_hinf_exact"] == {b: d["hinf_exact"] for b, d in mimo["designs"].items()}
    run = load_run(reproduced / "mimo" / "run")
    stored = [[run.metrics[k][f"rms_{j}"] for j in range(1, 5)] for k in (1, 10)]
    assert table["mimo_rms_first"] == pytest.approx(stored[0], rel=1e-12)
    assert table["mimo_rms_last"] == pytest.approx(stored[1], rel=1e-12)
    assert [r["order"] for r in mimo["model_table"]] == [3]
    assert mimo["model_table"][0]["full_states"] == 13 and mimo["model_table"][0]["rhp_zeros"] == []


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--mimo-taps", "2"], "--mimo-taps"),  # without --mimo
        (["--mimo", "--mimo-taps", "0"], "--mimo-taps"),
        (["--mimo", "--mimo-frequencies", "x"], "--mimo-frequencies"),
        (["--mimo", "--mimo-orders", "4-2"], "--mimo-orders"),
        (["--mimo", "--mimo-orders", "0-3"], "--mimo-orders"),
        (["--mimo", "--mimo-backends", "cvxpy,mosek"], "--mimo-backends"),
        (["--mimo", "--plant", "design"], "--plant"),
    ],
)
def test_bad_mimo_options_are_one_line_before_any_work(tmp_path, capsys, argv, flag):
    out = tmp_path / "out"
    assert main(["reproduce", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert not out.exists()
