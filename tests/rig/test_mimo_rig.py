"""Must show (issue 19): the 4x4 problem on the rig, through ``workbench run``.

The emulator (``workbench rig emulate``'s server, pde plant, time-scale 50) serves the
shipped register map on 127.0.0.1 (an ephemeral port, started and stopped here);
``workbench run --plant rig:modbus --inputs 1,2,3,4 --outputs 1,2,3,4`` drives all four
heaters from the measured midpoints with the one trial runner: paced on absolute
deadlines, interlocks on every heater and sensor, samples streamed, the confirmed
switch-off on every way out. Its trials are compared with the same trials run as a
simulation (``workbench simulate --plant pde`` with the same settings: no synthetic
noise, no ambient rise, the emulator adds neither).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.rig.emulator import parse_fault
from workbench.runfolder.store import load_run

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


def _json(capsys, argv: list[str]) -> tuple[int, dict]:
    capsys.readouterr()
    code = main(argv)
    out = capsys.readouterr().out
    return code, (json.loads(out) if code == 0 else {})


@pytest.fixture
def rig(make_config, emulators):
    """A 4-channel rig: the emulator on the pde plant, and a configuration pointing at it."""
    _, served = make_config(watchdog=1.0)

    def start(faults=()):
        em = emulators(served, faults=faults, plant="pde", time_scale=SCALE)
        path, _ = make_config(port=em.port, watchdog=1.0)
        return em, path

    return start


def _rig_argv(path: Path, ref: Path, out: Path) -> list[str]:
    return [
        "run", "--plant", "rig:modbus", "--rig", str(path), "--time-scale", str(SCALE),
        *SETTINGS, "--reference", str(ref), "--cooldown", "none", "--max-missed", "1000",
        "--out", str(out),
    ]  # fmt: skip


def test_ten_4x4_trials_on_the_rig_converge_and_match_the_simulation(rig, tmp_path, capsys):
    ref = _reference(tmp_path / "ref.csv")
    em, path = rig()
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
    # a sensor of channel 3 reads NaN in trial 2 (sample 30 of it)
    em, path = rig(faults=(parse_fault(f"nan:theta_mid_3@{SAMPLES + 1 + 30}", names),))
    out = tmp_path / "run"
    argv = _rig_argv(path, ref, out)
    argv[argv.index("--trials") + 1] = "3"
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
