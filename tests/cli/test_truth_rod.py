"""Trials on a truth rod other than the design's: ``--truth-rod``, ``--truth-param``."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from workbench.cli import main
from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.model.analysis import design_model
from workbench.model.rod import Rod, models_dir
from workbench.plants import make_plant
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import default_reference


def _run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def _simulate(capsys, tmp_path, name, *extra):
    out = tmp_path / name
    argv = ["simulate", "--plant", "midr:3", "--trials", "2", "--out", str(out), "--json"]
    code, stdout, err = _run(capsys, [*argv, *extra])
    assert code == 0, err
    return json.loads(stdout), json.loads((out / "config.json").read_text())


def test_the_truth_rod_changes_the_plant_not_the_design(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rod_file = tmp_path / "slow.toml"
    src = (models_dir() / "paper_rod.toml").read_text()
    rod_file.write_text(src.replace("value = 420,", "value = 504,"))  # c_p + 20 %
    nominal, cfg0 = _simulate(capsys, tmp_path, "nominal")
    by_file, cfg1 = _simulate(capsys, tmp_path, "file", "--truth-rod", str(rod_file))
    by_param, cfg2 = _simulate(capsys, tmp_path, "param", "--truth-param", "specific_heat=120%")
    assert cfg0["truth_rod"] is None
    assert cfg1["truth_rod"]["specific_heat"] == pytest.approx(504.0)
    assert cfg2["truth_rod"]["specific_heat"] == pytest.approx(504.0)
    # the same design either way (the nominal rod's), different trials
    taps = [json.loads((tmp_path / n / "designs.json").read_text()) for n in ("file", "nominal")]
    assert taps[0]["proposed"]["l"] == taps[1]["proposed"]["l"]
    assert by_file["rms"] == pytest.approx(by_param["rms"], rel=1e-12)
    assert abs(by_file["rms"][1] - nominal["rms"][1]) > 1e-3
    # independent: the Python call with the nominal loop and design, the plant on the rod
    loop = InnerLoop.design(design_model())
    problem = DesignProblem.from_loop(loop, DesignSettings())
    learning = solve(problem).learning_filter
    rod = Rod.paper().with_params({"specific_heat": 504.0})
    run = run_trials(
        make_plant("midr:3", rod),
        loop,
        problem.qfilter,
        learning,
        default_reference(),
        DisturbanceSettings(),
        TrialSettings(trials=2),
    )
    assert by_file["rms"] == pytest.approx(np.asarray(run.metric("rms")).tolist(), rel=1e-9)


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--truth-param", "viscosity=1"], "--truth-param must be NAME=VALUE with NAME one of"),
        (["--truth-param", "density"], "--truth-param must be NAME=VALUE"),
        (["--truth-param", "density=1e9"], "--truth-param must be density=VALUE with VALUE in"),
        (["--truth-param", "density=abc"], "--truth-param must be density=VALUE"),
        (["--truth-param", "convection=0%"], "--truth-param must be convection=VALUE"),
        (
            ["--truth-param", "density=7000", "--truth-param", "density=7100"],
            "each parameter once",
        ),
        (["--truth-rod", "no_such_rod.toml"], "--truth-rod must be an existing rod file"),
        (
            ["--plant", "fmu:rod.fmu", "--truth-param", "density=7000"],
            "--truth-rod must be given only with a plant built from a rod",
        ),
    ],
)
def test_bad_truth_options_are_one_line_exit_2(capsys, tmp_path, monkeypatch, extra, words):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(capsys, ["simulate", "--out", str(tmp_path / "x"), *extra])
    assert code == 2, err
    line = err.strip().splitlines()[-1]
    assert "Traceback" not in err and words in line, err
    assert not (tmp_path / "x").exists()


def _stopped_after_one(capsys, out, *extra):
    """A folder of a run of 2 trials on midr:3 that stopped after its first."""
    base = ["simulate", "--plant", "midr:3", "--json", "--trials", "1", "--out", str(out)]
    code, _, err = _run(capsys, [*base, *extra])
    assert code == 0, err
    cfg = json.loads((out / "config.json").read_text())
    cfg["trials"]["trials"] = 2
    (out / "config.json").write_text(json.dumps(cfg))
    status = json.loads((out / "status.json").read_text())
    status["status"] = "interrupted"
    (out / "status.json").write_text(json.dumps(status))
    return cfg


def test_a_resumed_run_keeps_its_truth_rod_and_refuses_a_new_one(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = _stopped_after_one(capsys, tmp_path / "run", "--truth-param", "convection=130%")
    assert cfg["truth_rod"]["convection"] == pytest.approx(195.0)
    # the same folder with the truth rod taken out of its config: the same trial 1
    shutil.copytree(tmp_path / "run", tmp_path / "nominal")
    (tmp_path / "nominal" / "lock.json").unlink(missing_ok=True)
    (tmp_path / "nominal" / "config.json").write_text(json.dumps({**cfg, "truth_rod": None}))
    resume = ["simulate", "--resume", str(tmp_path / "run")]
    code, _, err = _run(capsys, [*resume, "--truth-param", "density=1"])
    assert code == 2 and "--resume must be given without --truth-param" in err, err
    rms = {}
    for name in ("run", "nominal"):
        code, stdout, err = _run(capsys, ["simulate", "--resume", str(tmp_path / name), "--json"])
        assert code == 0, err
        rms[name] = json.loads(stdout)["rms"]
    # trial 1 is the folder's; trial 2 ran on the recorded truth rod again, not the nominal one
    assert rms["run"][0] == rms["nominal"][0] and abs(rms["run"][1] - rms["nominal"][1]) > 1e-3


def test_the_api_takes_the_truth_rod_as_the_command_line_does(capsys, tmp_path, monkeypatch):
    """``wb.simulate(truth_param=...)`` gives the command's ``--json`` and config.json."""
    import workbench as wb

    monkeypatch.chdir(tmp_path)
    by_cli, cfg = _simulate(capsys, tmp_path, "cli", "--truth-param", "specific_heat=120%")
    by_api = wb.simulate(plant="midr:3", trials=2, truth_param={"specific_heat": "120%"},
                         out=tmp_path / "api")  # fmt: skip
    assert by_api["rms"] == pytest.approx(by_cli["rms"], rel=1e-12)
    stored = json.loads((tmp_path / "api" / "config.json").read_text())
    assert stored["truth_rod"] == cfg["truth_rod"]
    with pytest.raises(ValueError, match="truth_param must be NAME=VALUE"):
        wb.simulate(plant="midr:3", trials=1, truth_param=["viscosity=1"], out=tmp_path / "x")
