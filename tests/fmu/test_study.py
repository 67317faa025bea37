"""The co-simulation study runs at reduced size and reaches its conclusion."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

from workbench import figstyle

STUDY = Path(__file__).resolve().parents[2] / "studies" / "fmu_cosim.py"


def test_fmu_cosim_study_quick(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("fmu_cosim", STUDY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with figstyle.linting() as problems:
        assert module.main(["--quick", "--out", str(tmp_path)]) == 0
    assert problems == []
    doc = json.loads((tmp_path / "results.json").read_text())
    for label in ("CS FMI 3", "CS FMI 2", "ME FMI 3"):
        assert doc["open_loop"][label]["max_abs_diff_K"] < 1e-6
        assert doc["trials"][label]["max_abs_rms_diff_K"] < 1e-6
        assert len(doc["trials"][label]["rms_K"]) == 3
    # the ILC learns on every plant: the last trial beats the first
    rms = doc["trials"]["midr:3"]["rms_K"]
    assert rms[-1] < rms[0]
    for name in ("open_loop.png", "trials.png"):
        assert (tmp_path / name).stat().st_size > 0
    err = capsys.readouterr().err
    steps = [ln for ln in err.splitlines() if re.match(r"\[\s*\d+\.\d s\] ", ln)]
    assert len(steps) == 3 + 3 + 4  # exports, open loops, runs of trials
