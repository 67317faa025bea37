"""benchmarks/run_all.py: the convention by which it finds benchmarks and judges them.

Fake benchmarks in a temporary folder, one of each kind (rows(), BENCH-ROW lines,
exit code only, one that raises): the table has their rows with the right
verdicts and the exit code is 1 exactly when a row misses. No timing here.
"""

import importlib.util
import shutil
import sys
import time
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"

ROWS_OK = """
from benchlib import Row
def rows(quick=False):
    return [Row("fast thing", "<= 2x", "1.00x", "base: 1 s", True)]
"""
LINES = """
import os
from benchlib import Row
print("noise")
if os.environ.get("BENCH_ROWS"):
    print(Row("line row", "<= 1x", "3.00x", "base", False).line())
raise SystemExit(1)
"""
EXIT_ONLY = "raise SystemExit(0)\n"
RAISES = """
def rows(quick=False):
    raise RuntimeError("broken benchmark")
"""


@pytest.fixture
def runner(tmp_path, monkeypatch):
    folder = tmp_path / "benchmarks"
    folder.mkdir()
    shutil.copy(BENCH / "benchlib.py", folder / "benchlib.py")
    shutil.copy(BENCH / "run_all.py", folder / "run_all.py")
    monkeypatch.syspath_prepend(str(folder))
    spec = importlib.util.spec_from_file_location("run_all_under_test", folder / "run_all.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "machine", lambda: "test machine")
    yield module, folder
    sys.modules.pop("benchlib", None)


def test_every_kind_of_benchmark_becomes_rows_with_verdicts(runner, capsys):
    module, folder = runner
    (folder / "bench_a.py").write_text(ROWS_OK)
    (folder / "bench_b.py").write_text(LINES)
    (folder / "bench_c.py").write_text(EXIT_ONLY)
    rows = {p.stem: module.run(p, quick=True) for p in module.discover()}
    assert [(r.figure, r.ok) for r in rows["bench_a"]] == [("fast thing", True)]
    # its row, and the non-zero exit code is not lost although the row says missed anyway
    assert [(r.figure, r.ok) for r in rows["bench_b"]] == [("line row", False)]
    assert len(rows["bench_c"]) == 1 and rows["bench_c"][0].ok
    assert all(r.bench == stem for stem, rs in rows.items() for r in rs)


def test_exit_code_is_one_exactly_when_a_row_misses(runner, capsys):
    module, folder = runner
    (folder / "bench_a.py").write_text(ROWS_OK)
    (folder / "bench_c.py").write_text(EXIT_ONLY)
    assert module.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "fast thing" in out and "2 rows, 2 met, 0 missed" in out
    (folder / "bench_d.py").write_text(RAISES)
    assert module.main(["--quick"]) == 1
    out = capsys.readouterr().out
    assert "RuntimeError: broken benchmark" in out and "MISSED" in out
    assert module.main(["--only", "a"]) == 0
    assert module.main(["--only", "nothing"]) == 2


@pytest.mark.parametrize("name", ["cli", "design", "model_build", "reproduce", "threads", "trials"])
def test_the_benchmarks_of_issue_10_give_rows(name):
    source = (BENCH / f"bench_{name}.py").read_text()
    assert "def rows(quick: bool = False)" in source
    assert "main_for(rows)" in source


SLOW = """
import subprocess, sys, time
from benchlib import Row
QUICK_SECONDS = 60
def rows(quick=False):
    helper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield Row(f"first {helper.pid}", "<= 2x", "1.00x", "base: 1 s", True)
    time.sleep(120)
    yield Row("never measured", "<= 2x", "1.00x", "base: 1 s", True)
"""


def _gone(pid: int, seconds: float = 10.0) -> bool:
    """Whether ``pid`` has ended (or is a zombie) within ``seconds``: a killed process takes
    a moment to be torn down on a loaded machine."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return True
        if stat[stat.rfind(")") + 2] in "ZX":
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


def test_rows_are_shown_as_measured_and_a_benchmark_over_its_budget_is_stopped(runner):
    """Quick: the budget the benchmark asks for; the row measured before it is shown at once
    and kept, the rest is a missed row, and the benchmark's own processes end with it."""
    module, folder = runner
    (folder / "bench_slow.py").write_text(SLOW)
    (folder / "bench_then.py").write_text(EXIT_ONLY)
    path, then = module.discover()
    assert module.asked(path) == 60.0 and module.asked(then) == module.QUICK_DEFAULT
    assert module.order([path, then], quick=True) == [then, path]  # least first
    shown = []
    rows = module.run(
        path, quick=True, budget=4.0, show=lambda r: shown.append((time.monotonic(), r))
    )
    done = time.monotonic()
    assert [r.ok for r in rows] == [True, False]
    assert rows[0].figure.startswith("first ") and "budget" in rows[1].figure
    assert "4 s" in rows[1].target and all(r.bench == "bench_slow" for r in rows)
    assert [r for _, r in shown] == rows and done - shown[0][0] > 2.0  # shown before the end
    assert _gone(int(rows[0].figure.split()[1]))  # what it started was stopped with it


def test_quick_budgets_stretch_when_there_is_time_and_keep_a_floor_for_the_rest(runner):
    module, folder = runner
    (folder / "bench_a.py").write_text(EXIT_ONLY)
    (folder / "bench_b.py").write_text("QUICK_SECONDS = 100\n" + EXIT_ONLY)
    a, b = module.discover()
    stretch, floor = module.STRETCH, module.FLOOR
    assert module.budget_for(a, [b], 300.0, True) == pytest.approx(stretch * 20)
    assert module.budget_for(a, [b], 10_000.0, True) == pytest.approx(10_000 * 20 / 120)
    assert module.budget_for(a, [b, b], 50.0, True) == pytest.approx(50 - 2 * floor)
    assert module.budget_for(b, [a] * 30, 60.0, True) == floor
    assert module.budget_for(a, [], 1.0, False) == module.FULL_SECONDS


def test_a_quick_run_keeps_to_its_total_and_says_which_benchmark_was_stopped(
    runner, monkeypatch, capsys
):
    """The budgets of those after a slow benchmark are what it left: the run ends in about
    the total, every benchmark has its rows, the stopped one a missed row; exit code 1."""
    module, folder = runner
    (folder / "bench_a.py").write_text(ROWS_OK)
    (folder / "bench_b.py").write_text(SLOW)
    (folder / "bench_c.py").write_text(EXIT_ONLY)
    monkeypatch.setattr(module, "QUICK_TOTAL", 12.0)
    t0 = time.monotonic()
    assert module.main(["--quick"]) == 1
    assert time.monotonic() - t0 < 12.0 + module.STOP_GRACE + 10.0
    out = capsys.readouterr().out
    assert "stopped at its quick budget" in out and "fast thing" in out
    assert "bench_c: 1 rows, ok" in out and "4 rows, 3 met, 1 missed" in out
