"""``workbench mimo``: the JSON contract of design, one-line errors, the model table."""

import json

import numpy as np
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
    assert [r["states"] for r in rows] == [5, 9, 13, 17]  # the `workbench model` document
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


SMALL = ["--taps", "1", "--grid", "48", "--frequencies", "600", "--plant", "midr:3"]


@pytest.mark.parametrize(
    ("lines", "why"),
    [
        (["1,2,3,4"], "at least 2 samples"),
        (["t,a,b,c,d", "0,1,2,3,4"], "at least 2 samples"),  # a header and one line
        (["1,2,3", "1,2,3"], "4 columns (K) or 5 columns"),
        (["1,2,3,4", "1,x,3,4"], "numeric column(s) on every line"),
        (["0,1,2,3,4", "2,1,2,3,4"], "a time column 0, 1, 2"),
        (["1,2,3,nan", "1,2,3,4"], "finite numbers only"),
    ],
)
def test_a_bad_reference_csv_is_one_line_exit_2_before_the_design(
    tmp_path, capsys, monkeypatch, lines, why
):
    import workbench.mimo as mimo

    def no_design(*a, **k):
        raise AssertionError("designed before the reference was checked")

    monkeypatch.setattr(mimo, "design_mimo", no_design)
    csv = tmp_path / "ref.csv"
    csv.write_text("\n".join(lines) + "\n")
    out = tmp_path / "run"
    argv = ["mimo", "simulate", *SMALL, "--reference", str(csv), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reference" in err[0] and why in err[0], err
    assert not out.exists()


def _profile_csv(path, samples=240):
    """Four references with a time column: channel j a sine bump delayed by j * 20 s."""
    t = np.arange(samples, dtype=float)
    cols = [np.where((t >= 20 * j) & (t < 20 * j + 120), 2 * np.sin(np.pi * (t - 20 * j) / 120), 0)
            for j in range(4)]  # fmt: skip
    rows = ["time,r1,r2,r3,r4"] + [
        ",".join(f"{v:.6f}" for v in (t[i], *(c[i] for c in cols))) for i in range(samples)
    ]
    path.write_text("\n".join(rows) + "\n")
    return np.column_stack(cols)


def test_any_four_column_profile_runs_and_resumes_as_the_uninterrupted_run(
    tmp_path, capsys, monkeypatch
):
    import workbench.cli.mimo as cli_mimo
    from workbench.control.qfilter import QFilter
    from workbench.mimo import (
        FirMatrix,
        MimoInnerLoop,
        MimoTrialSettings,
        load_mimo_reference,
        run_mimo_trials,
    )
    from workbench.plants import make_plant
    from workbench.runfolder import load_run
    from workbench.signals.disturbances import DisturbanceSettings

    csv = tmp_path / "profile.csv"
    wanted = _profile_csv(csv)
    real_tick = cli_mimo._tick

    def stop_after_one(args):
        tick = real_tick(args)

        def stopping(trial, total):
            tick(trial, total)
            if trial.k == 1:
                raise KeyboardInterrupt

        return stopping

    monkeypatch.setattr(cli_mimo, "_tick", stop_after_one)
    cut = tmp_path / "cut"
    argv = ["mimo", "simulate", *SMALL, "--trials", "3", "--reference", str(csv)]
    assert main([*argv, "--out", str(cut)]) == 130
    capsys.readouterr()
    stored = load_run(cut)
    assert stored.status["status"] == "interrupted" and stored.trial_numbers == [1]
    for j in range(4):  # the CSV's profile is what every channel was asked to follow
        np.testing.assert_allclose(stored.trials[0][f"reference_{j + 1}"], wanted[:, j], atol=1e-6)
    assert stored.config["reference"]["source"] == str(csv)
    monkeypatch.setattr(cli_mimo, "_tick", real_tick)
    assert main(["mimo", "simulate", "--resume", str(cut), "--trials", "5"]) == 2  # settings kept
    assert "--trials" in capsys.readouterr().err
    code, resumed = _json(capsys, ["mimo", "simulate", "--resume", str(cut), "--json"])
    assert code == 0 and np.asarray(resumed["rms"]).shape == (3, 4)
    assert set(resumed["figures"]) == {"sigma", "channels", "rms", "profile"}
    assert load_run(cut).status["status"] == "complete"
    # the same three trials, uninterrupted, from the L and settings the folder recorded
    cfg = stored.config
    whole = run_mimo_trials(
        make_plant("midr:3"),
        MimoInnerLoop.paper_mimo(),
        QFilter(cfg["qfilter"]["order"], cfg["qfilter"]["cutoff_hz"]),
        FirMatrix(np.asarray(cfg["learning_filter"]["taps"]), cfg["learning_filter"]["powers"]),
        load_mimo_reference(csv),
        DisturbanceSettings(**cfg["disturbances"]),
        MimoTrialSettings(**cfg["trials"]),
    )
    assert resumed["rms"] == whole.metric("rms").tolist()  # bit for bit
    assert np.all(np.asarray(resumed["max_abs_u"]) <= 20.0 + 1e-12)


@pytest.mark.parametrize("argv", [["mimo", "design"], ["reproduce", "--mimo"]])
def test_a_sigterm_a_solver_turned_into_a_failure_stays_an_interrupt(
    tmp_path, capsys, monkeypatch, argv
):
    """IPOPT stops on SIGTERM with a failed status; the command ends 143, not 1."""
    import signal

    import workbench.design as design
    import workbench.mimo as mimo
    from workbench.core import interrupt
    from workbench.core.errors import RunFailure

    def stopped(*a, **k):
        interrupt.request(signal.SIGTERM)  # as the handler does when the signal lands
        raise RunFailure("MIMO design with casadi: NonIpopt_Exception_Thrown")

    monkeypatch.setattr(mimo, "design_mimo", stopped)  # the report's MIMO section
    monkeypatch.setattr(design, "design", stopped)  # workbench mimo design: the pipeline
    # the recorded signal outlives main(): put it back, or a later bare Ctrl-C reads 143
    monkeypatch.setattr(interrupt, "_last", interrupt.last_signal())
    if argv[0] == "reproduce":
        argv = [*argv, "--mimo-orders", "1", "--out", str(tmp_path / "out")]
    assert main(argv) == 143
    assert "interrupted (SIGTERM)" in capsys.readouterr().err
    if argv[0] == "reproduce":  # the paper's part is kept: its report and summary
        out = tmp_path / "out"
        summary = json.loads((out / "summary.json").read_text())
        assert "hinf_iii" in {r["key"] for r in summary["table"]}
        assert "Beyond the paper" not in (out / "report.html").read_text()
