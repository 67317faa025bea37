"""studies/mimo_ilc.py at reduced size (studies are code); its figures can be read."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

from workbench.core import figstyle

STUDY = Path(__file__).resolve().parents[2] / "studies" / "mimo_ilc.py"


def test_mimo_ilc_study(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("mimo_ilc", STUDY)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    # its default folder is the one .gitignore covers, not ./studies_out
    assert study.DEFAULT_OUT == STUDY.parent / "out" / "mimo_ilc"
    with figstyle.linting() as problems:
        assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    assert problems == []
    doc = json.loads((tmp_path / "mimo.json").read_text())
    assert doc["designs"]["cvxpy"]["hinf_dense"] < 1
    assert doc["designs"]["casadi"]["hinf_dense"] == pytest.approx(
        doc["designs"]["cvxpy"]["hinf_dense"], rel=1e-4
    )
    assert doc["decentralised"]["hinf_dense"] >= max(doc["decentralised"]["hinf_channels"])
    for name in ("mimo_sigma.png", "mimo_rms.png", "mimo_profile.png", "mimo_channels.png"):
        assert (tmp_path / "figures" / name).stat().st_size > 1000
    assert "decentralised" in (tmp_path / "note.md").read_text()
    assert (tmp_path / "run" / "trials.h5").is_file()
    # resumed with the run folder complete: its 4x4 trials are read back, not run again
    from workbench.report.section import SectionSettings, channel_section

    (tmp_path / "section.html").unlink()
    st = SectionSettings(taps=1, grid=48, frequencies=1000, orders=(1, 3), trials=3, samples=300)
    again = channel_section(tmp_path, settings=st, resume=True)
    assert again["rms"].tolist() == doc["rms"] and (tmp_path / "section.html").is_file()
    err = capsys.readouterr().err
    steps = [ln for ln in err.splitlines() if re.match(r"\[\s*\d+\.\d s\] ", ln)]
    assert any("4x4: design (iii) with casadi" in ln for ln in steps)
    assert sum("4x4 trial" in ln for ln in steps) == 3


def test_a_finished_section_is_kept_on_resume(tmp_path):
    """channel_section(resume=True) on a finished section reads it back and computes nothing."""
    from workbench.report.section import SectionSettings, channel_section

    (tmp_path / "mimo.json").write_text(json.dumps({"designs": {}, "rms": [[1.0]]}))
    (tmp_path / "note.md").write_text("note")
    (tmp_path / "section.html").write_text("<h2>x</h2>")
    said = []
    st = SectionSettings(taps=1, grid=48, frequencies=1000, orders=(3,), trials=3, samples=300)
    doc = channel_section(tmp_path, settings=st, progress=said.append, resume=True)
    assert doc == {"designs": {}, "rms": [[1.0]]} and "finished, kept" in said[0]
    assert not (tmp_path / "run").exists()
