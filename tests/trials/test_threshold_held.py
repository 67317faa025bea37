"""When the RMS first fell below the threshold, and from which trial it stayed below (issue 18).

``workbench simulate`` said "RMS < 0.1 K from trial 4" when trials 5-7 were above it: the
first trial below is ``trials_to_threshold`` (kept, same meaning), the trial from which
every later one is below is ``threshold_held_from`` (new), and the line says both.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.cli._trials import _threshold_text
from workbench.trials import METRICS, Trial, TrialRun, TrialSettings

#: Issue 18's case: below at trial 4, above in trials 5-7 (the disturbance), below from 8.
RMS = [1.1, 0.4, 0.15, 0.09, 0.13, 0.12, 0.11, 0.08, 0.07, 0.06]


def _run(rms, threshold=0.1):
    trials = [
        Trial(k, {}, {**dict.fromkeys(METRICS, 0.0), "rms": r}) for k, r in enumerate(rms, start=1)
    ]
    return TrialRun("design", TrialSettings(trials=len(rms), threshold=threshold), trials)


@pytest.mark.parametrize(
    ("rms", "first", "held", "text"),
    [
        (RMS, 4, 8, "RMS < 0.1 K first at trial 4, above it again in 3 later trials, "
                    "below from trial 8 to the last (10)"),
        ([0.3, 0.09, 0.08], 2, 2, "RMS < 0.1 K from trial 2 on"),
        ([0.3, 0.09, 0.2], 2, None, "RMS < 0.1 K first at trial 2, above it again in 1 later "
                                    "trial (the last, 3, too)"),
        ([0.3, 0.2], None, None, "RMS < 0.1 K not reached"),
        ([0.3, 0.1], None, None, "RMS < 0.1 K not reached"),  # strictly below
    ],
)  # fmt: skip
def test_first_below_and_held_from(rms, first, held, text):
    run = _run(rms)
    assert run.trials_to_threshold == first
    assert run.threshold_held_from == held
    doc = run.summary()
    assert doc["trials_to_threshold"] == first and doc["threshold_held_from"] == held
    # the definition, checked from the numbers themselves
    below = np.asarray(rms) < 0.1
    if held is not None:
        assert below[held - 1 :].all() and (held == 1 or not below[held - 2])
    assert _threshold_text({**doc, "rms": rms}, 0.1) == text


def test_simulate_prints_both_and_its_json_has_both(tmp_path, capsys):
    from workbench.cli import main

    argv = ["simulate", "--plant", "design", "--trials", "3", "--threshold", "0.5"]
    assert main([*argv, "--out", str(tmp_path / "a"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rms = np.asarray(doc["rms"])
    assert doc["trials_to_threshold"] == int(np.argmax(rms < 0.5)) + 1
    assert doc["threshold_held_from"] is not None
    assert (rms[doc["threshold_held_from"] - 1 :] < 0.5).all()
    assert main([*argv, "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert _threshold_text(doc, 0.5) in out
