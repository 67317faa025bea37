"""Faults of the emulator end a ``workbench run`` on the rig with one line and exit 1.

The emulator (pde plant, time-scale 50) injects each fault during trial 2;
the run must stop with exit code 1 and one line on stderr that names the fault,
the trial and the sample, with status ``failed`` and the reason in status.json,
trial 1 intact and readable, and every heater at zero on the emulator:
commanded and confirmed by the runner where the link allows, else switched off
by the emulator's watchdog. The line before it closes the run: ``heaters off,
confirmed at zero``, or, when the fault defeats the switch-off too (``drop``,
``slow``, ``refuse-all``), that they were not confirmed; the error line then
names both the fault and the failure to confirm.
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
#: Heater commands before trial 2: SAMPLES in trial 1 (none is zero: the reference starts
#: above zero), the switch-off after it (the zeros of connect and of the keep-alives are
#: written over zero: the emulator does not count them).
TRIAL2 = SAMPLES + 1


def _stale(cfg: dict) -> None:
    cfg["sensors"]["theta_mid_1"]["stale_samples"] = 5


RUN_FAULTS = [  # (fault, edit, in the message, watchdog trips (None: either), confirmed off)
    (f"drop@{TRIAL2 + 8}", None, "failed after", True, False),  # connection lost, refused
    (f"freeze:theta_mid_1@{TRIAL2 + 3}", _stale, "frozen", False, True),
    (f"nan:theta_mid_2@{TRIAL2 + 8}", None, "theta_mid_2", False, True),
    (f"overtemp@{TRIAL2 + 8}=5", None, "", False, True),
    (f"refuse-all@{TRIAL2 + 8}", None, "the device refused the heater command", True, False),
    # every reply 20 samples (0.4 s) late: past the 0.2 s timeout of every attempt
    (f"slow@{TRIAL2 + 8}=20", None, "no reply within", None, False),
]


@pytest.mark.parametrize(
    "fault, edit, text, watchdog, confirmed",
    RUN_FAULTS,
    ids=[f[0].split("@")[0] for f in RUN_FAULTS],
)
def test_fault_ends_the_run_with_one_line_exit_1_and_heaters_off(
    make_config, emulators, rigkit, tmp_path: Path, capsys, fault, edit, text, watchdog, confirmed
) -> None:
    _, served = make_config(edit=edit, watchdog=1.0)
    names = [served.ambient.name, *(s.name for s in served.sensors)]
    em = emulators(served, faults=(parse_fault(fault, names),), plant="pde", time_scale=50.0)
    path, _ = make_config(port=em.port, edit=edit, watchdog=1.0)
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{0.5 * min(k + 1, 10) / 10:.3f}" for k in range(SAMPLES)) + "\n")
    out = tmp_path / "run"
    argv = ["run", "--plant", "rig:modbus", "--rig", str(path), "--time-scale", "50"]
    argv += ["--trials", "3", "--reference", str(ref), "--cooldown", "none"]
    argv += ["--max-missed", "1000", "--out", str(out)]  # pacing is not under test here
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()  # progress lines, then the one error
    errors = [line for line in err if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1 and err[-1] == errors[0], err[-3:]
    line = errors[0]
    assert line.startswith("workbench run: error: ") and text in line
    assert " in trial 2" in line  # the trial, and the sample where there is one
    # the closing line, just before: how the heaters were left
    if confirmed:
        assert err[-2].startswith("workbench run: heaters off, confirmed at zero"), err[-2]
        assert "not confirmed" not in line
    else:
        assert err[-2].startswith("workbench run: heaters NOT confirmed off"), err[-2]
        fault_part, _, off_part = line.partition("; then switching off failed: ")
        assert text in fault_part and " in trial 2" in fault_part  # the fault, where
        assert off_part.startswith("heaters not confirmed off: ")  # and the failure
    run = load_run(out)
    assert run.status["status"] == "failed" and run.status["trials_completed"] == [1]
    assert text in run.status["message"]
    t1 = run.trials[0]
    assert len(t1["y_measured"]) == SAMPLES and np.all(np.isfinite(t1["y_measured"]))
    if watchdog:  # the link is gone or the device refuses zero: its watchdog switches off
        rigkit.wait_for(lambda: not np.any(em.state().heaters), 10.0, "the watchdog")
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled
    if watchdog is not None:
        assert (st.watchdog_trips > 0) == watchdog
