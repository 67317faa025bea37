"""Faults of the emulator end a ``workbench run`` on the rig with one line and exit 1.

The emulator (pde plant, time-scale 50) injects each fault during trial 2;
the run must stop with exit code 1 and one line on stderr, with status
``failed`` and the reason in status.json, trial 1 intact and readable, and
every heater at zero on the emulator: commanded and confirmed by the runner
where the link allows, else switched off by the emulator's watchdog.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.rig.emulator import parse_fault
from workbench.runfolder import load_run

#: Samples of the short trials of these runs.
SAMPLES = 30
#: Heater commands before trial 2: one at connect, SAMPLES in trial 1, one all-off after it.
TRIAL2 = SAMPLES + 2


def _stale(cfg: dict) -> None:
    cfg["sensors"]["theta_mid_1"]["stale_samples"] = 5


RUN_FAULTS = [
    (f"drop@{TRIAL2 + 8}", None, "cannot connect", True),
    (f"freeze:theta_mid_1@{TRIAL2 + 3}", _stale, "frozen", False),
    (f"nan:theta_mid_2@{TRIAL2 + 8}", None, "theta_mid_2", False),
    (f"overtemp@{TRIAL2 + 8}=5", None, "", False),
    (f"refuse-all@{TRIAL2 + 8}", None, "refused", True),
]


@pytest.mark.parametrize(
    "fault, edit, text, watchdog", RUN_FAULTS, ids=[f[0].split("@")[0] for f in RUN_FAULTS]
)
def test_fault_ends_the_run_with_one_line_exit_1_and_heaters_off(
    make_config, emulators, rigkit, tmp_path: Path, capsys, fault, edit, text, watchdog
) -> None:
    _, served = make_config(edit=edit, watchdog=1.0)
    names = [served.ambient.name, *(s.name for s in served.sensors)]
    em = emulators(served, faults=(parse_fault(fault, names),), plant="pde", time_scale=50.0)
    path, _ = make_config(port=em.port, edit=edit, watchdog=1.0)
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{0.5 * min(k, 10) / 10:.3f}" for k in range(SAMPLES)) + "\n")
    out = tmp_path / "run"
    argv = ["run", "--plant", "rig:modbus", "--rig", str(path), "--time-scale", "50"]
    argv += ["--trials", "3", "--reference", str(ref), "--cooldown", "none"]
    argv += ["--max-missed", "1000", "--out", str(out)]  # pacing is not under test here
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()  # progress lines, then the one error
    errors = [line for line in err if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1 and err[-1] == errors[0]
    assert errors[0].startswith("workbench run: error: ") and text in errors[0]
    run = load_run(out)
    assert run.status["status"] == "failed" and run.status["trials_completed"] == [1]
    assert text in run.status["message"]
    t1 = run.trials[0]
    assert len(t1["y_measured"]) == SAMPLES and np.all(np.isfinite(t1["y_measured"]))
    if watchdog:  # the link is gone or the device refuses zero: its watchdog switches off
        rigkit.wait_for(lambda: not np.any(em.state().heaters), 10.0, "the watchdog")
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled
    assert (st.watchdog_trips > 0) == watchdog
