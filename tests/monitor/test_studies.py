"""Study folders read as a ``workbench sweep`` fills them: counts, state, figure; no file made.

The sweep runs as its own process; the reader sees it running with some of its
tasks done (its store is read while the study writes it), draws the spec's
figure from what is done, and sees it complete with the counts of its own
``summary.json``. The study folder ends with exactly the files the sweep writes.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from workbench.monitor.studies import StudyReader, store_holders

SPEC = """
[study]
name = "filling"
compute = ["model"]

[grid]
segments = [4, 8]
order = { start = 1, stop = 8 }

[[figure]]
kind = "line"
x = "order"
value = "minimal_states"
by = "segments"
"""


@pytest.mark.slow
def test_a_study_is_read_while_it_fills(tmp_path):
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "study"
    cmd = [
        sys.executable,
        "-m",
        "workbench.cli",
        "sweep",
        str(tmp_path / "s.toml"),
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        reader = StudyReader(out)
        seen: list[tuple[str, int]] = []
        figure_while_running = None
        end = time.monotonic() + 600
        while proc.poll() is None and time.monotonic() < end:
            if (out / "tasks.sqlite").exists() and (out / "spec.toml").exists():
                s = reader.summary()
                if s["tasks_total"] is None:  # spec.toml caught while it is written
                    continue
                seen.append((s["state"], s["tasks_done"]))
                assert s["tasks_total"] == 16 and s["error"] == "", s
                if s["state"] == "running" and 0 < s["tasks_done"] < 16:
                    figure_while_running = figure_while_running or reader.figure(0)
            time.sleep(0.05)
        assert proc.wait(600) == 0, proc.stderr.read() if proc.stderr else ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)
        if proc.stderr is not None:
            proc.stderr.close()
    running = [done for state, done in seen if state == "running"]
    assert running and min(running) < 16, seen  # seen running, before every task was done
    assert [d for _, d in seen] == sorted(d for _, d in seen)  # never fewer done than before
    assert figure_while_running is not None and figure_while_running[:4] == b"\x89PNG"
    final = reader.summary()
    summary = json.loads((out / "summary.json").read_text())
    assert final["state"] == "complete" and not store_holders(out / "tasks.sqlite")
    assert (final["tasks_done"], final["tasks_failed"]) == (summary["done"], summary["failed"])
    assert reader.figure(0)[:4] == b"\x89PNG"
    files = sorted(p.name for p in out.iterdir())
    assert files == [
        "figures",
        "lock.json",  # the study's owner record, kept (as a run folder's is)
        "results.nc",
        "spec.toml",
        "summary.json",
        "table.csv",
        "tasks.sqlite",
    ]


def test_a_study_that_only_holds_its_lock_is_a_study_not_a_run(tmp_path):
    from workbench.monitor.index import is_run_folder
    from workbench.monitor.studies import is_study_folder

    study, run = tmp_path / "study", tmp_path / "run"
    study.mkdir()
    run.mkdir()
    (study / "lock.json").write_text(json.dumps({"pid": 1, "kind": "sweep"}))
    (run / "lock.json").write_text(json.dumps({"pid": 1, "kind": "run"}))
    assert is_study_folder(study) and not is_run_folder(study)
    assert is_run_folder(run) and not is_study_folder(run)
    (tmp_path / "elsewhere.json").write_text(json.dumps({"kind": "sweep"}))
    (run / "lock.json").unlink()
    (run / "lock.json").symlink_to(tmp_path / "elsewhere.json")  # a planted link is not read
    assert not is_study_folder(run)
