"""``workbench reproduce``: the whole case study into one folder, numbers beside the paper's.

And the main job run again into its folder: refused with both ways on named, replaced
with ``--force`` (after saying what goes), continued with ``--resume`` after Ctrl-C in
the trials and again in the report, each ending with the report of an uninterrupted run.
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time

import pytest

from workbench.cli import main
from workbench.report.reproduce import PAPER
from workbench.runfolder import load_run


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    assert main(["reproduce", "--out", str(out)]) == 0
    return out


def _table(folder):
    return json.loads((folder / "summary.json").read_text())["table"]


def _page(folder):
    """report.html without its header table (the date, the command line, resumed at)."""
    text = (folder / "report.html").read_text()
    head = re.search(r"<table class='header'>.*?</table>", text, re.S)
    assert head is not None
    return text.replace(head.group(0), "")


def test_report_and_summary(reproduced, capsys):
    summary = json.loads((reproduced / "summary.json").read_text())
    table = {row["key"]: row for row in summary["table"]}
    assert set(PAPER) <= set(table)
    # the paper column holds the paper's numbers (typed in here from Sec. III and V)
    stated = {"full_states": 13, "minimal_states": 10, "cancelled": 3, "zeros": 9}
    stated |= {"rhp_zero": 0.1011, "relative_degree": 1, "N": 4.8575, "closed_loop_states": 21}
    stated |= {"pwy_at_cutoff": 0.03, "hinf_i": 0.093, "hinf_ii": 0.869, "hinf_iii": 0.931}
    stated |= {"max_L_ii": 20.0, "max_L_iii": 20.0, "trials_iii": 3}
    assert {key: table[key]["paper"] for key in stated} == stated
    assert table["zeros"]["unit"] == "1/s" and table["rhp_zero"]["unit"] == "1/s"
    verdict = {key: row["verdict"] for key, row in table.items()}
    for key in ("full_states", "minimal_states", "N", "rhp_zero", "hinf_ii", "hinf_iii"):
        assert verdict[key].startswith("agrees"), (key, verdict[key])
    assert verdict["hinf_i"].startswith("improves on the paper: 0.076418 against the paper's")
    assert "lower bound" not in verdict["hinf_i"] and "(exact, not a grid)" in verdict["hinf_i"]
    # |P_wy| at the cutoff, 0.0244 against "approximately 0.03": 19 % off is not agreement
    assert verdict["pwy_at_cutoff"].startswith("differs")
    # the paper's 3 trials are measured on its rig: compared with this run's measured RMS
    run = {key: row["this_run"] for key, row in table.items()}
    assert table["trials_iii"]["quantity"].startswith("trials until the measured RMS < 0.1 K")
    assert run["trials_iii"] is None and verdict["trials_iii"].startswith("differs")
    assert "stays above 0.1 K in all 10 trials (lowest 0.1114 K, trial 10)" in verdict["trials_iii"]
    stored = load_run(reproduced / "runs" / "proposed")
    measured = [stored.metrics[k]["rms_measured"] for k in stored.trial_numbers]
    assert min(measured) > 0.1 and measured[-1] == pytest.approx(0.1114, abs=5e-5)
    # the true RMS beside it, labelled as such, with no verdict against the paper
    true = table["trials_iii_true"]
    assert true["quantity"].startswith("trials until the true RMS") and true["paper"] is None
    assert true["this_run"] == 4 and "no rig can measure it" in true["verdict"]
    assert "above again in trials 5-6" in true["verdict"]
    for tag in ("i", "ii", "iii"):  # the exact all-frequency norm, at least the grid's maximum
        for backend in ("cvxpy", "casadi"):
            grid = table[f"hinf_{tag}"]["this_run"][backend]
            assert grid <= table[f"hinf_exact_{tag}"]["this_run"][backend] <= grid * 1.01
    assert (run["full_states"], run["minimal_states"], run["cancelled"]) == (13, 10, 3)
    assert run["zeros"]["count"] == 9 and run["relative_degree"] == 1
    assert run["rhp_zero"] == [pytest.approx(0.1011, abs=5e-5)]
    assert run["N"] == pytest.approx(4.8575, abs=5e-4)
    assert run["closed_loop_states"] == 21
    assert run["pwy_at_cutoff"] == pytest.approx(0.0244, abs=5e-4)
    for backend in ("cvxpy", "casadi"):  # the paper's norms, from both backends
        assert run["hinf_ii"][backend] == pytest.approx(0.869, abs=1e-3)
        assert run["hinf_iii"][backend] == pytest.approx(0.931, abs=1e-3)
        assert run["hinf_i"][backend] < 0.093
        assert run["max_L_iii"][backend] == pytest.approx(20.0, abs=1e-3)
    # the header: what made it, when, with which settings, on what kind of plant
    header = summary["header"]
    from workbench.core.version import __version__

    assert header["workbench"] == __version__ and re.match(r"\d{4}-\d\d-\d\d ", header["date"])
    assert header["command"] == f"workbench reproduce --out {reproduced} --plant pde --seed 1"
    assert header["plant"].startswith("pde: simulated") and header["noise"].startswith("0.1 K")
    assert "noise seed 1" in header["seeds"]
    html = (reproduced / "report.html").read_text()
    assert "<th>verdict</th>" in html and "improves on the paper" in html
    assert "How the verdicts are made" in html and "within half a unit of the paper" in html
    assert f"<td>{__version__}</td>" in html and "pde: simulated" in html
    assert len(re.findall(r"src='data:image/png;base64,", html)) == 6
    for n in range(3, 9):
        assert f"Fig. {n}" in html
    pngs = sorted(p.name for p in (reproduced / "figures").glob("fig*.png"))
    assert [p[:4] for p in pngs] == ["fig3", "fig4", "fig5", "fig6", "fig7", "fig8"]


def test_runs_of_designs_ii_and_iii_are_kept(reproduced):
    for method in ("hinf-bounded", "proposed"):
        run = load_run(reproduced / "runs" / method)
        assert run.trial_numbers == list(range(1, 11))
        assert run.status["status"] == "complete"
        assert run.config["design"] == method
        assert set(run.designs) == {f"{method}/cvxpy", f"{method}/casadi"}


def test_a_second_run_is_refused_naming_both_ways_on(reproduced, capsys):
    assert main(["reproduce", "--out", str(reproduced)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out must be a folder without an earlier reproduction" in err
    assert "--resume continues an interrupted one, --force replaces it" in err
    assert "a finished reproduction" in err
    assert main(["reproduce", "--out", str(reproduced), "--resume"]) == 2  # nothing to continue
    err = capsys.readouterr().err
    assert "--resume must be a folder with an interrupted reproduction" in err and "--force" in err


def test_an_out_that_cannot_be_made_is_one_line(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["reproduce", "--out", str(tmp_path / "file" / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out must be a folder that can be made" in err


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "workbench.cli", "reproduce", *args]


def _interrupt_at(out, mark: str, *extra: str) -> str:
    """Run ``reproduce`` in a child, send it SIGINT when ``mark`` is on its stderr; its stderr."""
    proc = subprocess.Popen(
        _cli("--out", str(out), *extra), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    seen, end = b"", time.monotonic() + 300
    try:
        while mark.encode() not in seen:
            assert time.monotonic() < end and proc.poll() is None, seen.decode()[-2000:]
            ready, _, _ = select.select([proc.stderr], [], [], 1.0)
            if ready:
                seen += os.read(proc.stderr.fileno(), 65536)
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = (seen + rest).decode()
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted (SIGINT), stopping ... stopped; results so far are kept" in err
    return err


def _run(*args: str) -> subprocess.CompletedProcess:
    done = subprocess.run(_cli(*args), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


@pytest.mark.slow
@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_interrupted_twice_then_resumed_and_forced_end_with_the_same_report(reproduced, tmp_path):
    out = tmp_path / "r"
    # Ctrl-C in the trials of design (ii): its run folder keeps its complete trials
    _interrupt_at(out, "(ii) trial 2/10")
    first = load_run(out / "runs" / "hinf-bounded")
    assert first.status["status"] == "interrupted" and first.trial_numbers[:2] == [1, 2]
    assert json.loads((out / "reproduction.json").read_text())["status"] == "interrupted"
    assert not (out / "summary.json").exists()
    done = subprocess.run(_cli("--out", str(out)), capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "--resume continues an interrupted one" in done.stderr
    assert "an interrupted reproduction" in done.stderr
    # resumed, and interrupted again while it draws the figures
    err = _interrupt_at(out, "report: figures", "--resume")
    kept = len(first.trial_numbers)
    assert f"hinf-bounded: {kept} complete trials kept, continuing from {kept + 1}" in err
    assert f"(ii) trial {kept}/10" not in err and f"(ii) trial {kept + 1}/10" in err
    drawn = {p.name: p.stat().st_ino for p in (out / "figures").glob("*.png")}
    # resumed to the end: the run folders and the figures already drawn are kept as they are
    err = _run("--out", str(out), "--resume").stderr
    assert "hinf-bounded: complete (10 trials), kept" in err and "trial 1/10" not in err
    assert {p: (out / "figures" / p).stat().st_ino for p in drawn} == drawn
    assert not list(out.rglob("*.tmp"))
    assert _table(out) == _table(reproduced)  # every number as in an uninterrupted run
    assert _page(out) == _page(reproduced)  # and the whole report but its header
    header = json.loads((out / "summary.json").read_text())["header"]
    assert header["command"] == f"workbench reproduce --out {out} --plant pde --seed 1"
    assert len(header["resumed"].split(", ")) == 2
    # --force: says what it removes (the reproduction's own entries only), then replaces it
    (out / "notes.txt").write_text("mine")
    err = _run("--out", str(out), "--force").stderr
    said = next(line for line in err.splitlines() if "--force: removing" in line)
    for name in ("report.html", "summary.json", "figures/ (6 files)", "runs/", "reproduction.json"):
        assert name in said, said
    assert "notes.txt" not in said and (out / "notes.txt").read_text() == "mine"
    assert "resumed" not in json.loads((out / "summary.json").read_text())["header"]
    assert _table(out) == _table(reproduced) and _page(out) == _page(reproduced)


def test_resume_with_other_settings_is_refused(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    manifest = {"settings": {"plant": "pde", "seed": 1, "mimo": False}, "status": "interrupted"}
    (out / "reproduction.json").write_text(json.dumps(manifest))
    (out / "lock.json").write_text("{}")
    assert main(["reproduce", "--out", str(out), "--resume", "--seed", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--seed must be as the interrupted reproduction" in err
    assert "seed 1" in err
    assert main(["reproduce", "--out", str(out), "--resume", "--force"]) == 2
    assert "--force: not allowed with argument --resume" in capsys.readouterr().err
