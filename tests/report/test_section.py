"""The report's section of a channel set, in its 1x1 case: the paper's channel, the same code
as the 4x4 section of ``reproduce --mimo`` (tests/mimo/test_reproduce_mimo.py)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from workbench.core import figstyle
from workbench.report.section import SectionSettings, channel_section
from workbench.runfolder import load_run


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    out = tmp_path_factory.mktemp("section_1x1")
    st = SectionSettings(taps=10, grid=48, frequencies=1000, orders=(3,), trials=3, samples=300)
    said: list[str] = []
    with figstyle.linting() as problems:
        n = channel_section(
            out, inputs=(1,), outputs=(2,), plant="midr:3", settings=st, progress=said.append
        )
    assert problems == []
    return out, n, said


def test_one_channel_is_the_papers_design_iii(section):
    out, n, _ = section
    for backend, d in n["designs"].items():
        # one channel: the largest singular value is |Q(1 - P L)|, so is the spectral radius
        assert d["spectral_radius_dense"] == pytest.approx(d["hinf_dense"], rel=1e-12), backend
        # the paper's 0.931 for design (iii) (Sec. V), certified: the dual bound below it
        assert d["hinf_dense"] == pytest.approx(0.931, abs=1e-3), backend
        assert d["dual_bound"] <= d["hinf_dense"] * (1 + 1e-6)
        assert d["hinf_dense"] <= d["hinf_exact"] <= d["hinf_dense"] * 1.01
        assert d["verified"]["passed"]
    assert n["decentralised"] is None  # a baseline of one channel is the design itself
    table = n["model_table"][0]  # the paper's MIDR(3): 13 states, 10 minimal, one RHP zero
    assert (table["full_states"], table["minimal_states"], table["cancelled"]) == (13, 10, 3)
    assert np.real(table["rhp_zeros"]) == pytest.approx([0.1011], abs=5e-5)
    assert json.loads((out / "mimo.json").read_text())["settings"]["inputs"] == [1]


def test_one_channel_trials_tables_and_figures(section):
    out, n, said = section
    run = load_run(out / "run")
    assert run.trial_numbers == [1, 2, 3] and "kind" not in run.config  # a one-channel run
    stored = [run.metrics[k]["rms"] for k in run.trial_numbers]
    assert np.asarray(n["rms"])[:, 0] == pytest.approx(stored, rel=1e-12)
    assert sum("1x1 trial" in line for line in said) == 3
    page = (out / "section.html").read_text()
    assert "1x1, heater 1 to midpoint 2" in page and "RMS channel 1 (K)" in page
    assert "RMS channel 2" not in page and "SISO designs)" not in page  # no baseline row
    assert len(re.findall(r"src='data:image/png;base64,", page)) == 4
    for name in ("sigma", "channels", "rms", "profile"):
        assert (out / "figures" / f"mimo_{name}.png").stat().st_size > 5000


def test_a_complete_run_is_read_back_on_resume_and_another_l_refused(section, tmp_path):
    import shutil

    from workbench.core.errors import OptionError

    out, n, _ = section
    again = tmp_path / "again"
    shutil.copytree(out, again)
    (again / "section.html").unlink()  # not finished: designed again, the run folder kept
    st = SectionSettings(taps=10, grid=48, frequencies=1000, orders=(3,), trials=3, samples=300)
    said: list[str] = []
    kw = {"inputs": (1,), "outputs": (2,), "plant": "midr:3", "settings": st, "resume": True}
    doc = channel_section(again, progress=said.append, **kw)
    assert any("run: complete (3 trials), kept" in line for line in said)
    assert not any("trial 1/3" in line for line in said)
    assert np.asarray(doc["rms"]).tolist() == np.asarray(n["rms"]).tolist()
    config = json.loads((again / "run" / "config.json").read_text())
    config["learning_filter"][0] += 1e-6  # a run made with another L
    (again / "run" / "config.json").write_text(json.dumps(config))
    (again / "section.html").unlink()
    with pytest.raises(OptionError, match="learning_filter differs"):
        channel_section(again, **kw)
