"""``workbench run``: the options of simulate plus the rig's, refused with one line; --resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workbench.cli import main
from workbench.runfolder import load_run
from workbench.signals.reference import default_reference


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["simulate", "--plant", "rig:modbus"], "--plant"),
        (["run", "--plant", "pde", "--rig", "x.toml"], "--rig"),
        (["run", "--time-scale", "0"], "--time-scale"),
        (["run", "--time-scale", "nan"], "--time-scale"),
        (["run", "--time-scale", "1e-320"], "--time-scale"),
        (["run", "--time-scale", "1e-3"], "--time-scale"),
        (["simulate", "--max-heat-flow", "0"], "--max-heat-flow"),
        (["simulate", "--max-heat-flow", "nan"], "--max-heat-flow"),
        (["simulate", "--max-temperature", "-3"], "--max-temperature"),
        (["simulate", "--max-missed", "0"], "--max-missed"),
        (["simulate", "--u-max", "70"], "--u-max"),
        (["simulate", "--disturbance-heat-flow", "80"], "--disturbance-heat-flow"),
        (["run", "--cooldown-tolerance", "0"], "--cooldown-tolerance"),
        (["run", "--cooldown-average", "-1"], "--cooldown-average"),
        (["run", "--cooldown-average", "nan"], "--cooldown-average"),
        (["run", "--cooldown-hold", "100", "--cooldown-timeout", "50"], "--cooldown-timeout"),
        (["simulate", "--progress-interval", "-1"], "--progress-interval"),
        (["run", "--resume", "nowhere"], "--resume"),
        (["run", "--resume", "nowhere", "--trials", "3"], "--resume"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, flag):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--out", str(tmp_path / "run")] if "--resume" not in argv else argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_run_resume_after_sigkill_gives_the_run_simulate_gives(tmp_path, capsys):
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{v:.17g}" for v in default_reference(300).values) + "\n")
    common = ["--plant", "midr:3", "--trials", "4", "--reference", str(ref)]
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    with open(tmp_path / "stderr.txt", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "workbench.cli", "run", *common, "--time-scale", "600",
             "--max-missed", "1000000", "--out", str(out)],  # fmt: skip
            env=env, stdout=subprocess.DEVNULL, stderr=err,
        )  # fmt: skip
    try:
        end = time.monotonic() + 90.0
        while time.monotonic() < end and proc.poll() is None:
            try:
                done = json.loads((out / "status.json").read_text()).get("trials_completed", [])
            except (OSError, ValueError):
                done = []
            if done:
                break
            time.sleep(0.02)
        assert proc.poll() is None, (tmp_path / "stderr.txt").read_text()
        time.sleep(0.2)  # into trial 2
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    before = load_run(out)
    assert 1 <= len(before.trial_numbers) < 4
    # a loaded test machine misses deadlines at x600: not what this test is about
    assert main(["run", "--resume", str(out), "--max-missed", "1000000", "--json"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert main(["simulate", *common, "--out", str(tmp_path / "sim"), "--json"]) == 0
    simulated = json.loads(capsys.readouterr().out)
    assert resumed["run_dir"] == str(out)
    # the dry run paced at x600 and resumed after SIGKILL is the simulation (to rounding)
    for key in ("rms", "rms_measured", "max_abs_u"):
        assert resumed[key] == pytest.approx(simulated[key], rel=1e-9, abs=1e-12), key
    assert load_run(out).status["status"] == "complete"
    assert main(["run", "--resume", str(out)]) == 2  # complete: nothing to resume
    assert "did not complete" in capsys.readouterr().err
