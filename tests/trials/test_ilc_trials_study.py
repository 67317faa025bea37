"""The ILC-trials study runs at reduced size and draws its conclusion from its numbers."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

STUDY = Path(__file__).resolve().parents[2] / "studies" / "ilc_trials.py"


def test_ilc_trials_study_quick(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("ilc_trials", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    for name in ("table.csv", "results.json", "rms_by_plant.png", "rms_by_noise.png"):
        assert (tmp_path / name).stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(doc["rows"]) == 2 * 2 * 2
    rows = {(r["design"], r["plant"], r["noise"]): r for r in doc["rows"]}
    # learning works on every plant: trial 5 below a third of trial 1 for design (iii)
    for plant in ("design", "pde"):
        rms = rows[("iii", plant, 0.1)]["rms"]
        assert len(rms) == 5 and rms[3] < rms[0] / 3
    # the reported conclusion quotes the numbers of the table
    final = rows[("iii", "pde", 0.1)]["final_rms"]
    assert f"final {final:.3f} K" in doc["conclusion"]
    assert doc["conclusion"] in capsys.readouterr().out
