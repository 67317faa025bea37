"""The robustness study of the robust design runs at reduced size: (ii), (iii) and robust on the
same held-out rods, the figures in the workbench's style and readable (figstyle's lint)."""

import importlib.util
import json
import re
from pathlib import Path

from workbench.core import figstyle

STUDY = Path(__file__).resolve().parents[2] / "studies" / "robustness_robust.py"


def test_robustness_robust_at_reduced_size(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("robustness_robust", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    with figstyle.linting() as problems:
        assert study.main(["--out", str(tmp_path), "--rods", "24", "--trials-rods", "2"]) == 0
    assert problems == []
    for name in ("summary.json", "margin_histogram.png", "rms_envelope.png"):
        assert (tmp_path / name).stat().st_size > 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert list(doc) == ["hinf-bounded", "proposed", "robust"]
    ii, iii, robust = doc["hinf-bounded"], doc["proposed"], doc["robust"]
    assert ii["rods"] == iii["rods"] == robust["rods"] == 24
    # the robustness study's finding on these rods: (iii) loses some, the robust design none
    assert robust["converge"] == 24 and robust["max_margin"] < 0.99
    assert iii["converge"] < 24 and iii["max_margin"] > 1.0
    for d in (ii, iii, robust):
        assert d["trials_rods"] == 2 and d["trials_stopped"] == 0
    err = capsys.readouterr().err
    assert len([ln for ln in err.splitlines() if re.match(r"\[\s*\d+\.\d s\] ", ln)]) >= 5
