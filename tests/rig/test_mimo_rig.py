"""Must show (issue 19): the 4x4 problem on the rig, through ``workbench run``.

The emulator (``workbench rig emulate``'s server, pde plant, time-scale 50) serves the
shipped register map on 127.0.0.1 (an ephemeral port, started and stopped here), in
lock-step (one sample per heater write) where a run is compared with another within a
tight tolerance, so that the comparison holds on a loaded machine; on the wall clock for
the fault test;
``workbench run --plant rig:modbus --inputs 1,2,3,4 --outputs 1,2,3,4`` drives all four
heaters from the measured midpoints with the one trial runner: paced on absolute
deadlines, interlocks on every heater and sensor, samples streamed, the confirmed
switch-off on every way out. Its trials are compared with the same trials run as a
simulation (``workbench simulate --plant pde`` with the same settings: no synthetic
noise, no ambient rise, the emulator adds neither).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.rig.emulator import parse_fault
from workbench.runfolder import load_run

#: Samples of a trial: short, so that ten trials take about a minute at time-scale 50.
SAMPLES = 240
SCALE = 50.0
CHANNELS = ["--inputs", "1,2,3,4", "--outputs", "1,2,3,4"]
#: The same run on the rig and in simulation: a small 4x4 design (iii), limits of every heater.
SETTINGS = [
    *CHANNELS, "--taps", "2", "--grid", "100", "--trials", "10", "--noise", "0",
    "--ambient-rise", "0", "--disturbance-heat-flow", "0", "--u-min", "-20", "--u-max", "20",
]  # fmt: skip


def _reference(path: Path) -> Path:
    """Four smooth bumps, channel j delayed by 15 j s, back to zero for the last third."""
    t = np.arange(SAMPLES, dtype=float)
    cols = []
    for j in range(4):
        x = np.clip((t - 15 * j) / 120.0, 0.0, 1.0)
        cols.append(2.0 * np.sin(np.pi * x) ** 2)
    rows = [",".join(f"{c[i]:.6f}" for c in cols) for i in range(SAMPLES)]
    path.write_text("\n".join(rows) + "\n")
    return path


def _completed(folder: Path) -> int:
    """Trials the run in ``folder`` says it has completed (0 while there is no status)."""
    try:
        return len(json.loads((folder / "status.json").read_text())["trials_completed"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _json(capsys, argv: list[str]) -> tuple[int, dict]:
    capsys.readouterr()
    code = main(argv)
    out = capsys.readouterr().out
    return code, (json.loads(out) if code == 0 else {})


@pytest.fixture
def rig(make_config, emulators):
    """A 4-channel rig: the emulator on the pde plant, and a configuration pointing at it."""
    _, served = make_config(watchdog=2.0)  # 100 samples at x50: more than any stall

    def start(faults=(), lock_step=False):
        em = emulators(served, faults=faults, plant="pde", time_scale=SCALE, lock_step=lock_step)
        path, _ = make_config(port=em.port, watchdog=2.0)
        return em, path

    return start


def _rig_argv(path: Path, ref: Path, out: Path, cooldown: bool = False) -> list[str]:
    return [
        "run", "--plant", "rig:modbus", "--rig", str(path), "--time-scale", str(SCALE),
        *SETTINGS, "--reference", str(ref), *([] if cooldown else ["--cooldown", "none"]),
        "--max-missed", "1000", "--out", str(out),
    ]  # fmt: skip


def test_ten_4x4_trials_on_the_rig_converge_and_match_the_simulation(rig, tmp_path, capsys):
    ref = _reference(tmp_path / "ref.csv")
    em, path = rig(lock_step=True)
    code, on_rig = _json(capsys, [*_rig_argv(path, ref, tmp_path / "rig"), "--json"])
    assert code == 0
    code, simulated = _json(
        capsys,
        ["simulate", "--plant", "pde", *SETTINGS, "--reference", str(ref), "--json",
         "--out", str(tmp_path / "sim")],
    )  # fmt: skip
    assert code == 0
    rms_rig, rms_sim = np.asarray(on_rig["rms"]), np.asarray(simulated["rms"])
    assert rms_rig.shape == rms_sim.shape == (10, 4)
    print("rig RMS trial 1, 10:", rms_rig[0], rms_rig[-1])
    print("sim RMS trial 1, 10:", rms_sim[0], rms_sim[-1])
    print("largest |rig - sim|:", np.abs(rms_rig - rms_sim).max())
    assert np.all(rms_rig[-1] <= rms_rig[0] / 3), rms_rig[[0, -1]]
    assert np.abs(rms_rig - rms_sim).max() <= 0.05
    stored = load_run(tmp_path / "rig")
    assert stored.status["status"] == "complete"
    assert stored.config["channels"]["inputs"] == ["Qdot_1", "Qdot_2", "Qdot_3", "Qdot_4"]
    assert all(f"u_{j}" in stored.trials[0] for j in range(1, 5))
    st = em.state()
    assert np.all(st.heaters == 0.0)


def test_a_rig_fault_ends_the_4x4_run_with_one_line_exit_1_heaters_off(rig, tmp_path, capsys):
    ref = _reference(tmp_path / "ref.csv")
    names = ["theta_a", *(f"theta_mid_{j}" for j in range(1, 5))]
    # a sensor of channel 3 reads NaN in trial 2 (sample 30 of it): in lock-step, where the
    # emulator's samples are the runner's writes whatever the load, and at a time-scale that
    # leaves a loaded machine 50 ms per sample (at 50 a read could miss its sample instead)
    fault = parse_fault(f"nan:theta_mid_3@{SAMPLES + 1 + 30}", names)
    em, path = rig(faults=(fault,), lock_step=True)
    out = tmp_path / "run"
    argv = _rig_argv(path, ref, out)
    argv[argv.index("--trials") + 1] = "3"
    argv[argv.index("--time-scale") + 1] = "20"
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1 and err[-1] == errors[0], err[-3:]
    assert "theta_mid_3" in errors[0] and " in trial 2" in errors[0]
    assert err[-2].startswith("workbench run: heaters off, confirmed at zero"), err[-2]
    stored = load_run(out)
    assert stored.status["status"] == "failed" and stored.status["trials_completed"] == [1]
    assert len(stored.trials[0]["y_measured_4"]) == SAMPLES
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_resume_after_sigkill_equals_the_uninterrupted_4x4_run(rig, rigkit, tmp_path, capsys):
    """Two emulators, each from ambient; a cool-down to ambient before every trial after the
    first, so that a trial of the resumed run starts where the uninterrupted one's does.
    Both in lock-step (the comparison is tight): their watchdog still counts wall seconds,
    so the killed runner's heaters go off within it."""
    ref = _reference(tmp_path / "ref.csv")
    em_whole, path_whole = rig(lock_step=True)
    em, path = rig(lock_step=True)
    cut = tmp_path / "cut"
    argv = _rig_argv(path, ref, cut, cooldown=True)
    argv[argv.index("--trials") + 1] = "4"
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:  # killed once trials 1 and 2 are on disk (status.json read 4 times a second: the
        # emulator shares this process, a busy poll would slow its plant down)
        end = time.monotonic() + 300.0
        while _completed(cut) < 2:
            assert time.monotonic() < end and proc.poll() is None, "two complete trials"
            time.sleep(0.25)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    rigkit.wait_for(lambda: not np.any(em.state().heaters), 10.0, "the watchdog")
    kept = load_run(cut)
    assert kept.trial_numbers[:2] == [1, 2]
    code, resumed = _json(capsys, ["run", "--resume", str(cut), "--max-missed", "1000", "--json"])
    assert code == 0
    whole_argv = _rig_argv(path_whole, ref, tmp_path / "whole", cooldown=True)
    whole_argv[whole_argv.index("--trials") + 1] = "4"
    code, whole = _json(capsys, [*whole_argv, "--json"])
    assert code == 0
    a, b = np.asarray(resumed["rms"]), np.asarray(whole["rms"])
    print("resumed - uninterrupted, largest RMS difference:", np.abs(a - b).max())
    assert a.shape == b.shape == (4, 4)
    kept_rms = [[kept.metrics[k][f"rms_{j}"] for j in range(1, 5)] for k in (1, 2)]
    assert a[:2].tolist() == kept_rms  # the kept trials are the folder's, bit for bit
    assert np.abs(a - b).max() <= 0.05
    assert load_run(cut).status["status"] == "complete"
