"""Progress on the console (issue 18): the first line before the libraries load, elapsed
times of the whole process, ``--quiet``, and a console whose lines stay whole."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from types import SimpleNamespace

from workbench.cli import main
from workbench.runner import progress

HEAVY = ("numpy", "scipy", "casadi", "cvxpy", "h5py", "matplotlib", "control")

#: A child that runs the ``workbench`` program's main() and reports its first stderr write
#: with the libraries loaded at that moment.
FIRST_WRITE = """
import json, sys
from workbench.cli import main

class Spy:
    def __init__(self, real):
        self.real, self.first = real, None
    def write(self, text):
        if self.first is None and text:
            heavy = [m for m in {heavy!r} if m in sys.modules]
            self.first = {{"text": text, "loaded": heavy}}
        return self.real.write(text)
    def __getattr__(self, name):
        return getattr(self.real, name)

spy = sys.stderr = Spy(sys.stderr)
sys.argv = ["workbench", *{argv!r}]
code = main()
sys.stdout.write("\\nFIRST " + json.dumps(spy.first) + " CODE " + str(code) + "\\n")
"""


def _first_write(tmp_path, *argv: str) -> dict:
    code = FIRST_WRITE.format(heavy=HEAVY, argv=list(argv))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    line = next(x for x in proc.stdout.splitlines() if x.startswith("FIRST "))
    first, _, exit_code = line.removeprefix("FIRST ").rpartition(" CODE ")
    return {**(json.loads(first) or {}), "code": int(exit_code), "err": proc.stderr}


def test_a_long_command_says_it_starts_before_it_loads_a_library(tmp_path):
    doc = _first_write(tmp_path, "simulate", "--trials", "0", "--out", str(tmp_path / "run"))
    assert doc["text"] == "workbench simulate: starting ..." and doc["loaded"] == [], doc
    # refused later (by the trial settings): still one line, the start and the refusal
    assert doc["code"] == 2 and doc["err"].count("\n") == 1, doc
    assert doc["err"].startswith("workbench simulate: starting ... error: --trials must be")


def test_quiet_says_nothing_but_the_refusal(tmp_path):
    argv = ["simulate", "--quiet", "--trials", "0", "--out", str(tmp_path / "run")]
    doc = _first_write(tmp_path, *argv)
    assert doc["code"] == 2 and doc["err"].startswith("workbench simulate: error: --trials"), doc
    assert doc["err"].count("\n") == 1


def test_elapsed_counts_the_whole_process():
    """The interpreter's start and the imports count (``reproduce`` said 7.6 s for 13.4 s)."""
    code = (
        "import time\ntime.sleep(0.6)\nfrom workbench.runner.progress import elapsed\n"
        "print(elapsed())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert 0.6 <= float(out.stdout) < 60, out


def test_reproduce_reports_the_time_of_the_whole_process(monkeypatch, capsys, tmp_path):
    import workbench.report.reproduce
    from workbench.report.verdicts import Row

    row = Row("trials_iii", "trials until RMS < 0.1 K", 3, 3, "", "Sec. V", "agrees")
    result = SimpleNamespace(rows=[row], files={"report": "report.html"}, seconds={"total": 0.01})
    monkeypatch.setattr(workbench.report.reproduce, "reproduce", lambda *a, **k: result)
    before = progress.elapsed()  # this test process has run for a while already
    assert main(["reproduce", "--plant", "design", "--out", str(tmp_path / "r")]) == 0
    said = capsys.readouterr().out.strip().splitlines()[-1]
    seconds = float(said.rpartition("(in ")[2].removesuffix(" s)"))
    assert seconds >= before - 0.05 and before > 0.5, said  # not the work's 0.01 s


def test_quiet_run_prints_its_results_and_no_progress(capsys, tmp_path):
    (tmp_path / "short.csv").write_text("\n".join(["0.5"] * 120))
    argv = ["simulate", "--plant", "design", "--trials", "2", "--reference"]
    argv += [str(tmp_path / "short.csv"), "--out", str(tmp_path / "run")]
    assert main([*argv, "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.err == "" and "RMS e" in out.out and "run folder" in out.out
    assert main([*argv[:-1], str(tmp_path / "run2")]) == 0  # without: the progress lines
    assert "design model and inner loop" in capsys.readouterr().err


def test_a_forced_uncertified_law_is_said_even_when_quiet(capsys, tmp_path):
    (tmp_path / "short.csv").write_text("\n".join(["0.5"] * 120))
    argv = ["simulate", "--plant", "design", "--trials", "1", "--reference"]
    argv += [str(tmp_path / "short.csv"), "--out", str(tmp_path / "run"), "--quiet"]
    argv += ["--law", "p-type"] + [f"--law-param={p}" for p in ("gain=0.5", "shift=1", "force=1")]
    assert main(argv) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "warning: law p-type" in err[0] and "not certified" in err[0], err


class TestConsole:
    """The console's lines: progress dropped when quiet, held lines continued by their
    speaker, ended by anything else."""

    def test_quiet_drops_progress_and_keeps_notices(self):
        stream = io.StringIO()
        console = progress.Console(stream, quiet=True)
        console.write("  trial 1/10: RMS 0.3 K\n")
        console.notice("workbench simulate: error: --trials must be ...")
        assert stream.getvalue() == "workbench simulate: error: --trials must be ...\n"

    def test_a_held_line_goes_on_with_its_speaker(self):
        stream = io.StringIO()
        console = progress.Console(stream)
        console.hold("workbench run: starting ...")
        console.hold("workbench run: interrupted (SIGINT), stopping ...")
        assert console.complete("stopped; results so far are kept")
        assert stream.getvalue() == (
            "workbench run: starting ... interrupted (SIGINT), stopping ... stopped; results "
            "so far are kept\n"
        )
        assert not console.complete("again")  # nothing held any more

    def test_other_output_ends_a_held_line_first(self):
        stream = io.StringIO()
        console = progress.Console(stream)
        console.write("a progress line without its end ")
        console.hold("workbench run: starting ...")
        console.write("workbench run: design ... ")
        console.notice("workbench sweep: error: another speaker")
        assert stream.getvalue().splitlines() == [
            "a progress line without its end ",
            "workbench run: starting ...",
            "workbench run: design ... ",
            "workbench sweep: error: another speaker",
        ]

    def test_a_result_on_stdout_ends_a_held_line(self, capsys):
        with progress.console() as console:
            console.hold("workbench design: starting ...")
            print("design proposed with cvxpy/CLARABEL: optimal")
        out = capsys.readouterr()
        assert out.err == "workbench design: starting ...\n"
        assert out.out == "design proposed with cvxpy/CLARABEL: optimal\n"


WARNS = """
import sys, warnings
from workbench import cli

real = cli.build_parser

def build():
    parser = real()
    sub = next(a for a in parser._actions if a.dest == "command")
    p = sub.add_parser("warns")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=lambda args: warnings.warn("margin 0.98 < 1\\nat 0.02 rad/sample") or 0)
    return parser

cli.build_parser = build
sys.argv = ["workbench", "warns", "--quiet"]
raise SystemExit(cli.main())
"""


def test_a_warning_of_the_program_is_one_line_even_when_quiet(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", WARNS], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "workbench warns: warning: margin 0.98 < 1 at 0.02 rad/sample\n"
