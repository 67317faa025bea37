"""The ILC-trials study at its documented size: every case to the end, stops as results.

With 0.2 K of noise the learning input of designs (ii) and (iii) asks Qdot_1 for more
than 60 W at the first sample of trial 6, on every plant: the heat-flow interlock stops
those cases. The study keeps the five trials before the stop and names the trial, the
sample and the reason in its table; it used to end there with a traceback.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import re
from pathlib import Path

from workbench import figstyle
from workbench.trials import TrialSettings

STUDY = Path(__file__).resolve().parents[2] / "studies" / "ilc_trials.py"


def _load():
    spec = importlib.util.spec_from_file_location("ilc_trials", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    return study


def test_ilc_trials_study_full_size(tmp_path, capsys):
    study = _load()
    with figstyle.linting() as problems:
        assert study.main(["--out", str(tmp_path)]) == 0
    assert problems == []
    for name in ("table.csv", "results.json", "rms_by_plant.png", "rms_by_noise.png"):
        assert (tmp_path / name).stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    rows = {(r["design"], r["plant"], r["noise"]): r for r in doc["rows"]}
    assert set(rows) == {
        (d, p, n) for d in ("ii", "iii") for p in study.PLANTS for n in study.NOISES
    }
    # learning works on every plant: trial 10 below a tenth of trial 1 for design (iii)
    for plant in study.PLANTS:
        rms = rows[("iii", plant, 0.1)]["rms"]
        assert len(rms) == 10 and rms[9] < rms[0] / 10
        assert rows[("iii", plant, 0.1)]["stopped"] is None
    # the interlock's stops are results: trial, sample and reason, the trials before kept
    for design in ("ii", "iii"):
        for plant in study.PLANTS:
            r = rows[(design, plant, 0.2)]
            stop = r["stopped"]
            assert stop == {"trial": 6, "sample": 0, "reason": stop["reason"]}, stop
            assert stop["reason"].startswith(f"ImplausibleValue: {plant}: command Qdot_1 = ")
            assert "outside its plausible range [-60, 60] W" in stop["reason"]
            assert len(r["rms"]) == 5 and r["final_rms"] == r["rms"][-1]
    with (tmp_path / "table.csv").open() as fh:
        table = list(csv.DictReader(fh))
    stopped = [t for t in table if t["stopped_in_trial"]]
    assert len(stopped) == 8 and {t["noise_K"] for t in stopped} == {"0.2"}
    assert all(t["trials_completed"] == "5" and t["stopped_at_sample"] == "0" for t in stopped)
    # the reported conclusion quotes the numbers of the table
    final = rows[("iii", "pde", 0.1)]["final_rms"]
    assert f"final {final:.3f} K" in doc["conclusion"]
    assert "8 cases stopped in trial 6 at sample 0 by ImplausibleValue" in doc["conclusion"]
    out, err = capsys.readouterr()
    assert doc["conclusion"] in out and "Traceback" not in out + err
    cases = [ln for ln in err.splitlines() if re.match(r"\[\s*\d+\.\d s\] case \d+/24", ln)]
    assert len(cases) == 24


def test_a_stop_in_the_first_trials_is_a_row(tmp_path):
    """Any plant fault of a case, whenever it comes, ends that case only."""
    study = _load()
    from workbench.interlocks import InterlockSettings

    tight = TrialSettings(trials=3, interlocks=InterlockSettings(max_heat_flow=12.0))
    rows = study.run_cases(["design"], [0.0], 3, samples=300, settings=tight, say=lambda _m: None)
    for r in rows:
        assert r["stopped"]["trial"] == 1 and r["rms"] == [] and r["final_rms"] is None
        assert "(--max-heat-flow)" in r["stopped"]["reason"]
    assert "no trial completed" in study.conclusion(rows, ["design"], [0.0])
