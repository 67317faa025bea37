"""The study folder: names from a spec stay inside it, a foreign folder is never written,
links are refused, and one process owns a study at a time (issue 17)."""

from __future__ import annotations

import collections
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workbench.cli import main
from workbench.core.errors import OptionError
from workbench.sweep import TaskStore, parse_spec, run_study
from workbench.sweep.run import STORE

from .test_run import _done as _rows
from .test_workers import SPEC

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX links and signals")

CHEAP = """
[study]
name = "{name}"
compute = ["model"]

[grid]
truth_convection = [140.0, 160.0]
{figure}
"""

FIGURE = """
[[figure]]
kind = "line"
x = "truth_convection"
value = "dc_gain"
file = "{file}"
"""


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("name", ["../../escaped", "../escaped", "/ABS/escaped", "a/b", ".."])
def test_a_study_name_that_leaves_the_output_folder_is_refused(tmp_path, monkeypatch, capsys, name):
    work = tmp_path / "work" / "deep"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    name = name.replace("/ABS", str(tmp_path))
    spec = work / "s.toml"
    spec.write_text(CHEAP.format(name=name, figure=""))
    before = _tree(tmp_path)
    assert main(["sweep", str(spec)]) == 2
    line = _one_line(capsys)
    assert "s.toml: study.name" in line and "plain name" in line, line
    assert _tree(tmp_path) == before  # nothing written anywhere


def test_a_name_whose_folder_is_a_link_out_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (tmp_path / "studies" / "out").mkdir(parents=True)
    (tmp_path / "studies" / "out" / "alpha").symlink_to(outside)
    spec = tmp_path / "s.toml"
    spec.write_text(CHEAP.format(name="alpha", figure=""))
    assert main(["sweep", str(spec)]) == 2
    line = _one_line(capsys)
    assert "study.name" in line and "studies/out" in line, line
    assert list(outside.iterdir()) == []


@pytest.mark.parametrize("file", ["../x.png", "/tmp/x.png", "sub/x.png", "x.exe"])
def test_a_figure_file_that_leaves_figures_is_refused(file):
    with pytest.raises(OptionError, match=r"figure\[0\]\.file"):
        parse_spec(CHEAP.format(name="n", figure=FIGURE.format(file=file)), "s.toml")


def test_two_figures_with_one_file_are_refused():
    two = FIGURE.format(file="a.png") * 2
    with pytest.raises(OptionError, match=r"figure\[1\]\.file.*figure\[0\] has it"):
        parse_spec(CHEAP.format(name="n", figure=two), "s.toml")


def test_out_into_a_folder_that_is_not_a_study_is_refused(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "table.csv").write_text("my,own,table\n")
    spec = tmp_path / "s.toml"
    spec.write_text(CHEAP.format(name="n", figure=""))
    for extra in ([], ["--resume"]):
        assert main(["sweep", str(spec), "--out", str(out), *extra]) == 2
        line = _one_line(capsys)
        assert line.startswith("workbench sweep: error: --out must be a new or empty folder"), line
        assert "table.csv" in line
    assert (out / "table.csv").read_text() == "my,own,table\n"
    assert sorted(p.name for p in out.iterdir()) == ["table.csv"]


def _study(tmp_path: Path) -> tuple[Path, Path]:
    spec = tmp_path / "s.toml"
    spec.write_text(CHEAP.format(name="n", figure=FIGURE.format(file="gain.png")))
    out = tmp_path / "study"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    return spec, out


@pytest.mark.parametrize(
    "planted", ["table.csv", "table.csv.part", "results.nc.tmp", "summary.json", "figures/gain.png"]
)
def test_a_study_folder_with_a_link_in_it_is_refused(tmp_path, capsys, planted):
    spec, out = _study(tmp_path)
    capsys.readouterr()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    link = out / planted
    link.unlink(missing_ok=True)
    link.symlink_to(victim)
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 2
    line = _one_line(capsys)
    assert "--out must be a study folder without symbolic links" in line and planted in line
    assert victim.read_text() == "precious\n"
    assert link.is_symlink()


def test_the_store_is_not_opened_through_a_link(tmp_path):
    victim = tmp_path / "victim.sqlite"
    victim.write_bytes(b"")
    folder = tmp_path / "f"
    folder.mkdir()
    (folder / "tasks.sqlite-wal").symlink_to(victim)
    with pytest.raises(OSError, match="link"):
        TaskStore(folder / "tasks.sqlite")
    assert victim.read_bytes() == b""


def test_a_closed_store_is_one_file_that_a_read_only_reader_leaves_alone(tmp_path):
    import sqlite3

    store = TaskStore(tmp_path / "tasks.sqlite")
    store.set_meta("spec", "x")
    store.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tasks.sqlite"]
    db = sqlite3.connect(f"file:{tmp_path / 'tasks.sqlite'}?mode=ro", uri=True)
    assert db.execute("SELECT value FROM meta").fetchall() == [("x",)]
    db.close()
    # a WAL database would have made -wal and -shm here (a monitor's read of a finished study)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tasks.sqlite"]
    again = TaskStore(tmp_path / "tasks.sqlite")  # a resume opens it in WAL mode again
    assert again.meta("spec") == "x"
    again.close()


RESUME_SPEC = SPEC.replace('"workers"', '"twice"').replace("num = 12", "num = 10")


def _sweep(spec: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", "sweep", str(spec), "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_two_resumes_of_one_study_at_once_the_second_is_refused(tmp_path):
    spec = tmp_path / "twice.toml"
    spec.write_text(RESUME_SPEC)
    out = tmp_path / "out"
    study = parse_spec(RESUME_SPEC, "twice.toml")
    first_two = parse_spec(RESUME_SPEC, "twice.toml")
    first_two.tasks = first_two.tasks[:2]
    run_study(first_two, out, progress=None)  # an unfinished study: 2 of 10 tasks

    first = _sweep(spec, out, "--resume")
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and first.poll() is None:
            try:
                owner = json.loads((out / "lock.json").read_text())
            except (OSError, ValueError):
                owner = {}
            if owner.get("pid") == first.pid and not owner.get("ended") and _rows(out / STORE) > 2:
                break
            time.sleep(0.05)
        assert first.poll() is None, first.communicate()
        # held still (SIGSTOP) while the second starts: a loaded machine's slow start of a
        # Python process must not let the first finish its tasks and let go of the folder
        os.kill(first.pid, signal.SIGSTOP)
        try:
            second = _sweep(spec, out, "--resume")
            _, err = second.communicate(timeout=120)
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert second.returncode == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1, lines
        assert "--out must be a study folder that no other process is writing to" in lines[0]
        assert f"PID {first.pid}" in lines[0]
        _, err = first.communicate(timeout=300)
    finally:
        for p in (first,):
            if p.poll() is None:
                p.kill()
                p.wait(10)
    assert first.returncode == 0, err
    store = TaskStore(out / STORE)
    try:
        counts = collections.Counter(key for key, _, _ in store.computations())
        assert store.done() == {t.key for t in study.tasks}
    finally:
        store.close()
    assert len(counts) == 10 and set(counts.values()) == {1}  # no task computed twice
    assert json.loads((out / "lock.json").read_text())["ended"] == "complete"
