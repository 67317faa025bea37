"""``workbench simulate``: the command-line contract."""

from __future__ import annotations

import json

import pytest

from workbench.cli import main
from workbench.runfolder import load_run

#: The documented ``--json`` contract, written out (scripts rely on these names and this order).
KEYS = (
    "rms",
    "rms_measured",
    "max_abs_e",
    "max_abs_u",
    "saturated",
    "trials_to_threshold",
    "run_dir",
    "threshold_held_from",
)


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
    assert tuple(doc) == KEYS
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
    assert [run.metrics[k]["rms"] for k in (1, 2, 3)] == pytest.approx(doc["rms"])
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


class _Spies:
    """Counts the plants ``simulate`` makes and stops; the design must not run."""

    def __init__(self, monkeypatch, design_error=None):
        import workbench.design
        import workbench.plants

        make = workbench.plants.make_plant
        self.made = self.stopped = self.designs = 0

        def make_plant(*args, **kwargs):
            plant = make(*args, **kwargs)
            self.made += 1
            real_stop = plant.stop

            def stop(success=True):
                self.stopped += 1
                real_stop(success)

            plant.stop = stop
            return plant

        def solve(*args, **kwargs):
            self.designs += 1
            raise design_error or AssertionError("the design ran")

        monkeypatch.setattr(workbench.plants, "make_plant", make_plant)
        monkeypatch.setattr(workbench.design, "solve", solve)


def test_a_bad_out_is_found_before_the_plant_and_the_design(tmp_path, capsys, monkeypatch):
    spies = _Spies(monkeypatch)
    (tmp_path / "file").write_text("")
    for out in (tmp_path / "file", tmp_path / "file" / "below"):
        code = main(["simulate", "--plant", "midr:3", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "--out must be a folder" in err
    assert spies.designs == 0 and spies.made == spies.stopped


def test_an_error_in_the_design_stops_the_plant(tmp_path, monkeypatch, capsys):
    spies = _Spies(monkeypatch, RuntimeError("solver crashed"))
    assert main(["simulate", "--plant", "midr:3", "--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "internal error (RuntimeError: solver crashed)" in err[-1]  # the one safety net
    assert spies.designs == 1 and spies.made == 1 and spies.stopped == 1
    assert not (tmp_path / "run").exists()  # the empty folder it made is taken back


def test_help_shows_the_defaults_of_workbench_defaults(monkeypatch, capsys):
    from workbench.cli import build_parser
    from workbench.core import defaults

    for name, value in [("TRIALS", 7), ("NOISE_STD", 0.25), ("RMS_THRESHOLD", 0.05),
                        ("DISTURBANCE_HEAT_FLOW", 12.5), ("AMBIENT_RISE", 4.5)]:  # fmt: skip
        monkeypatch.setattr(defaults, name, value)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for shown in ("(default 7)", "K (default 0.25)", "K (default 0.05)", "W (default 12.5)",
                  "K (default 4.5)"):  # fmt: skip
        assert shown in text
