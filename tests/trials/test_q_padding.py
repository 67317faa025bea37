"""``--q-padding``: the Q-filter's end handling on a trial, recorded and used by the law.

The default odd padding (MATLAB's filtfilt) keeps a mode of the learned input at
the trial's start that does not decay (tests/laws/test_finite_trial.py); a run
can ask for another end handling, which config.json records and a resume reads.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.cli._trials import stored_qfilter
from workbench.control.learning import LearningFilter
from workbench.control.qfilter import QFilter
from workbench.runfolder import load_run
from workbench.signals.reference import default_reference


def test_a_bad_padding_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["simulate", "--q-padding", "wide", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--q-padding" in err[0] and "gust" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("padding", ["gust", "none"])
def test_the_run_uses_and_records_the_padding_it_was_given(tmp_path, capsys, padding):
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{v:.17g}" for v in default_reference(300).values) + "\n")
    out = tmp_path / "run"
    argv = ["simulate", "--plant", "midr:3", "--trials", "3", "--noise", "0"]
    argv += ["--max-heat-flow", "inf"]  # a 300-sample trial asks for more than the rig gives
    assert main([*argv, "--reference", str(ref), "--q-padding", padding, "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["qfilter"]["padding"] == padding
    assert stored_qfilter(cfg["qfilter"]).padding == padding  # what a resume builds
    run = load_run(out)
    L = LearningFilter(np.asarray(cfg["learning_filter"], float))
    v2, e2, v3 = run.trials[1]["v"], run.trials[1]["e_measured"], run.trials[2]["v"]
    q = cfg["qfilter"]
    given = QFilter(q["order"], q["cutoff_hz"], padding=padding).apply(v2 + L.apply(e2))
    odd = QFilter(q["order"], q["cutoff_hz"], padding="odd").apply(v2 + L.apply(e2))
    assert np.max(np.abs(v3 - given)) < 1e-9 * np.max(np.abs(v3))  # the law's update (25)
    assert np.max(np.abs(v3 - odd)) > 1e-4 * np.max(np.abs(v3))  # and not the default's


def test_a_folder_without_a_recorded_padding_reads_as_odd():
    assert stored_qfilter({"order": 2, "cutoff_hz": 0.02}).padding == "odd"
