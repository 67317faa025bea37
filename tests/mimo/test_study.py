"""studies/mimo_ilc.py at reduced size (studies are code)."""

import importlib.util
import json
from pathlib import Path

import pytest

STUDY = Path(__file__).resolve().parents[2] / "studies" / "mimo_ilc.py"


def test_mimo_ilc_study(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("mimo_ilc", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "mimo.json").read_text())
    assert doc["designs"]["cvxpy"]["hinf_dense"] < 1
    assert doc["designs"]["casadi"]["hinf_dense"] == pytest.approx(
        doc["designs"]["cvxpy"]["hinf_dense"], rel=1e-4
    )
    assert doc["decentralised"]["hinf_coupled"] >= max(doc["decentralised"]["hinf_channels"])
    for name in ("mimo_sigma.png", "mimo_rms.png", "mimo_profile.png", "mimo_channels.png"):
        assert (tmp_path / "figures" / name).stat().st_size > 1000
    assert "decentralised" in (tmp_path / "note.md").read_text()
    assert (tmp_path / "run" / "trials.h5").is_file()
