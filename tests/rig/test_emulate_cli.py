"""``workbench rig emulate`` on port 0 prints its port; ``workbench rig check`` against it.

The emulator command runs in a thread of the test (bounded by --duration and a
join timeout), bound to 127.0.0.1 on a free port that it prints.
"""

from __future__ import annotations

import json
import re
import threading
import time

from workbench.cli import main


def test_emulate_prints_its_port_and_check_heats_nothing(make_config, capsys) -> None:
    codes: list[int] = []
    argv = ["rig", "emulate", "--port", "0", "--plant", "midr:3", "--time-scale", "10"]
    argv += ["--duration", "6", "--noise", "0"]
    thread = threading.Thread(target=lambda: codes.append(main(argv)), daemon=True)
    thread.start()
    text, port = "", None
    end = time.monotonic() + 60.0
    while port is None and time.monotonic() < end and thread.is_alive():
        text += capsys.readouterr().out
        m = re.search(r"listening on 127\.0\.0\.1:(\d+)", text)
        port = int(m.group(1)) if m else None
        time.sleep(0.05)
    assert port is not None and port > 0, text
    path, _ = make_config(port=port)
    assert main(["rig", "check", "--rig", str(path), "--repeats", "3", "--json"]) == 0
    out = capsys.readouterr().out
    report = json.loads(out[out.index("{") : out.rindex("}") + 1])
    assert report["heated"] is False
    assert report["sensors"]["theta_mid_2"]["value"] == 22.0  # the emulator's lab ambient
    assert all(a["read_back_W"] == 0.0 for a in report["actuators"].values())
    thread.join(timeout=60.0)
    assert not thread.is_alive() and codes == [0]
    assert "stopped" in capsys.readouterr().out


def test_emulate_lock_step_says_so_and_bad_substeps_are_one_line(capsys) -> None:
    argv = ["rig", "emulate", "--port", "0", "--plant", "midr:3", "--lock-step"]
    assert main([*argv, "--duration", "0.5", "--json"]) == 0
    events = {e["event"]: e for e in map(json.loads, capsys.readouterr().out.splitlines())}
    assert events["serving"]["lock_step"] is True and events["serving"]["substeps"] == 1
    assert events["stopped"]["plant_time_s"] == 0.0  # no write: the rod stood still
    assert main([*argv, "--duration", "0.5"]) == 0
    assert "in lock-step (one sample per heater write)" in capsys.readouterr().out
    assert main([*argv, "--substeps", "0", "--duration", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith("error: --substeps must be an integer from 1 to 1000, got 0"), err
    assert not any("Traceback" in line for line in err)


def test_emulate_help_says_what_lock_step_is_for(capsys) -> None:
    assert main(["rig", "emulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--lock-step a rehearsal: the rod advances one sample per heater command" in text
    assert "exact on a loaded machine" in text and "--substeps SUBSTEPS" in text
