"""Ctrl-C and SIGTERM from the first moment: exit 130 / 143, one line, never a traceback.

From the package's first line on (the moment is read from the child's caught-signal
mask, so the test does not depend on the machine's speed), at delays that fall in the
imports, the parser, the design and the trials; acknowledged at once while a command
stops; an interrupt that lands in a destructor acted on at the next safe point.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from workbench.core import interrupt

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")


def _handler_installed(pid: int) -> bool:
    """Whether process ``pid`` catches SIGTERM: the workbench's first line has run.

    Python itself catches only SIGINT; ``workbench/core/startup.py`` adds SIGTERM as the
    package's first line. Before that the interpreter is starting (``site`` and the
    environment's ``.pth`` files), and a signal there is the interpreter's to handle.
    """
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


def _signal_after(delay: float, signum: int, *args: str, program: list[str] | None = None):
    """Start the command, wait (bounded) for the package's first line, then ``delay`` s more,
    send ``signum``; return the exit code and stderr."""
    proc = subprocess.Popen(
        [*(program or [sys.executable, "-m", "workbench.cli"]), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and proc.poll() is None and not _handler_installed(proc.pid):
            time.sleep(0.001)
        time.sleep(delay)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    except BaseException:
        proc.kill()
        proc.communicate()
        raise
    return proc.returncode, err


needs_proc = pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="Linux /proc")

#: From the package's first line on: the imports, the parser, the design (a run on midr:3
#: of 400 trials does not end within these delays).
DELAYS = [0.0, 0.003, 0.02, 0.08, 0.25, 0.6, 1.5, 3.0]


@needs_proc
@pytest.mark.parametrize(
    ("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["INT", "TERM"]
)
def test_a_signal_at_any_moment_is_one_line(tmp_path, signum, code):
    """With ``--quiet`` stderr is that one line; without, it is the last line, after the
    progress lines of the moment (the design's, the trials')."""
    name = signal.Signals(signum).name
    for n, delay in enumerate(DELAYS):
        quiet = ["--quiet"] if n % 2 else []
        out = tmp_path / f"run{n}"
        # no heat-flow bound: the run can only end by the signal (a bounded one may stop on
        # its plausibility check after some 50 trials on a fast machine)
        argv = ["simulate", "--plant", "midr:3", "--trials", "400", "--max-heat-flow", "inf"]
        argv += ["--out", str(out), *quiet]
        returncode, err = _signal_after(delay, signum, *argv)
        where = f"{name} {delay} s after the first line: exit {returncode}: {err[-1500:]}"
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, where
        assert returncode == code and err.endswith("\n"), where
        last = err.splitlines()[-1]
        assert err.count("interrupted") == 1 and (err.count("\n") == 1 or not quiet), where
        assert last.startswith("workbench simulate: ") and f"interrupted ({name})" in last, where
        assert last.endswith("results so far are kept"), where


@needs_proc
def test_the_workbench_script_handles_a_signal_from_its_first_line(tmp_path):
    script = Path(sys.executable).with_name("workbench")
    if not script.exists():
        pytest.skip("no workbench script next to this interpreter")
    for delay in (0.0, 0.3):
        returncode, err = _signal_after(delay, signal.SIGTERM, "loop", program=[str(script)])
        if returncode == 0:  # the loop was designed before the signal: a fast machine
            continue
        assert returncode == 143 and err.count("\n") == 1 and "(SIGTERM)" in err, err


#: Imported first by site, before the command runs: a probe that sends the signal at the
#: first import of $PROBE_MODULE (a point of the command the test can name exactly).
_PROBE = """
import os, signal, sys

class _Probe:
    fired = False

    def find_spec(self, name, path=None, target=None):
        if not _Probe.fired and name == os.environ["PROBE_MODULE"]:
            _Probe.fired = True
            os.kill(os.getpid(), int(os.environ["PROBE_SIGNAL"]))
        return None

sys.meta_path.insert(0, _Probe())
"""


def _signal_at_import(tmp_path: Path, module: str, signum: int, *args: str):
    """Run the command with a signal sent to itself as ``module`` is first imported."""
    probe = tmp_path / "probe"
    probe.mkdir(exist_ok=True)
    (probe / "sitecustomize.py").write_text(_PROBE)
    env = dict(os.environ, PROBE_MODULE=module, PROBE_SIGNAL=str(int(signum)))
    env["PYTHONPATH"] = os.pathsep.join([str(probe), *filter(None, [env.get("PYTHONPATH")])])
    proc = subprocess.run(
        [sys.executable, "-m", "workbench.cli", *args],
        capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    return proc.returncode, proc.stderr


#: Points of ``simulate``, each with one of the two signals: the package's own first
#: imports (before the command line's handler of the main branch existed), the parser's
#: NumPy, the design's cvxpy, the trial runner, the run folder's h5py.
POINTS = [
    ("workbench.core.errors", signal.SIGINT),
    ("workbench.cli", signal.SIGTERM),
    ("numpy", signal.SIGINT),
    ("cvxpy", signal.SIGTERM),
    ("workbench.runner.trials", signal.SIGINT),
    ("h5py", signal.SIGTERM),
]


@pytest.mark.parametrize(("module", "signum"), POINTS, ids=[m for m, _ in POINTS])
def test_a_signal_while_a_library_is_imported_is_one_line(tmp_path, module, signum):
    name = signal.Signals(signum).name
    argv = ["simulate", "--plant", "midr:3", "--trials", "3", "--out", str(tmp_path / "run")]
    returncode, err = _signal_at_import(tmp_path, module, signum, *argv, "--quiet")
    where = f"{name} at import {module}: exit {returncode}: {err[-1500:]}"
    assert returncode != 0, f"{module} was never imported: the probe did not fire"
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, where
    assert returncode == 128 + signum and err.count("\n") == 1, where
    assert f"interrupted ({name})" in err, where


def _register(monkeypatch, name, func):
    """A command ``name`` that runs ``func`` (the parser of every test run has it)."""
    from workbench import cli

    real = cli.build_parser

    def build():
        parser = real()
        sub = next(a for a in parser._actions if a.dest == "command")
        sub.add_parser(name).set_defaults(func=func)
        return parser

    monkeypatch.setattr(cli, "build_parser", build)
    return cli


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_is_acknowledged_at_once_and_ends_on_its_line(
    monkeypatch, capsys, signum, code
):
    """While a command takes its time to stop safely, the user already reads that it does."""
    seen = {}
    name = signal.Signals(signum).name

    def slow_to_stop(args):
        try:
            os.kill(os.getpid(), signum)
            time.sleep(30)  # cut short by the interrupt
        except KeyboardInterrupt:
            seen["while stopping"] = capsys.readouterr().err  # heaters off, files closed ...
            raise

    cli = _register(monkeypatch, "slowstop", slow_to_stop)
    assert cli.main(["slowstop"]) == code
    assert seen["while stopping"] == f"workbench slowstop: interrupted ({name}), stopping ..."
    assert capsys.readouterr().err == " stopped; results so far are kept\n"


def test_output_while_stopping_ends_the_acknowledgement_first(monkeypatch, capsys):
    def stops_with_a_word(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(30)
        except KeyboardInterrupt:
            sys.stderr.write("  heaters off, confirmed at zero\n")
            raise

    cli = _register(monkeypatch, "wordy", stops_with_a_word)
    assert cli.main(["wordy"]) == 130
    assert capsys.readouterr().err.splitlines() == [
        "workbench wordy: interrupted (SIGINT), stopping ...",
        "  heaters off, confirmed at zero",
        "workbench wordy: interrupted (SIGINT); results so far are kept",
    ]


def test_an_import_an_interrupt_broke_is_the_interrupt_not_an_internal_error(monkeypatch, capsys):
    """A SIGTERM inside a C extension's module initialisation surfaces as that import's
    ImportError ("initialization failed"; a fresh clone's run of the test above, at 0.6 s)."""

    def imports_when_signalled(args):
        interrupt.request(signal.SIGTERM)  # the handler ran inside the extension's init...
        raise ImportError("initialization failed")  # ...and Python turned it into this

    cli = _register(monkeypatch, "importing", imports_when_signalled)
    assert cli.main(["importing"]) == 143
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "workbench importing: interrupted (SIGTERM), stopping ... stopped; results so far are kept"
    ], err


def test_an_interrupt_in_a_destructor_is_acted_on_at_the_next_safe_point(monkeypatch, capsys):
    """Python prints and drops an exception of a destructor; the interrupt is kept instead."""

    class Finalised:
        def __del__(self):
            raise KeyboardInterrupt  # as a signal landing in a library's finaliser

    def command(args):
        Finalised()  # dropped at once: its __del__ runs here
        interrupt.check()  # the next safe point
        return 0

    cli = _register(monkeypatch, "finaliser", command)
    assert cli.main(["finaliser"]) == 130
    err = capsys.readouterr().err
    assert "Exception ignored" not in err and "Traceback" not in err, err
    assert err == (
        "workbench finaliser: interrupted (SIGINT), stopping ... stopped; results so far are kept\n"
    )


def test_an_interrupt_does_not_leak_into_the_next_run_of_a_library_user(loop_parts):
    """Ctrl-C during a file write (deferred), caught by the user; the next run goes through."""
    from workbench.plants import make_plant
    from workbench.runner.trials import TrialSettings, run_trials

    with pytest.raises(KeyboardInterrupt):
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGINT)
    run = run_trials(make_plant("design"), *loop_parts, settings=TrialSettings(trials=2))
    assert len(run.trials) == 2
    assert not interrupt.requested()


def test_the_exit_code_follows_the_signal():
    interrupt.request(signal.SIGTERM)
    assert interrupt.exit_code() == 143
    interrupt.request(signal.SIGINT)
    assert interrupt.exit_code() == 130
    with pytest.raises(KeyboardInterrupt):
        interrupt.check()
    assert not interrupt.requested()  # consumed by the raise


@pytest.fixture(scope="module")
def loop_parts():
    from workbench.control.innerloop import InnerLoop
    from workbench.control.learning import LearningFilter
    from workbench.control.qfilter import QFilter
    from workbench.signals.reference import default_reference

    return InnerLoop.paper(), QFilter(), LearningFilter(np.zeros(10)), default_reference(100)


def test_a_bare_ctrl_c_after_a_sigterm_run_reads_as_ctrl_c(monkeypatch):
    """main() run twice in one process: the second run's Ctrl-C is 130, whatever came before."""
    from workbench import cli

    def term(args, *rest):
        interrupt.request(signal.SIGTERM)
        interrupt.check()

    def bare(args, *rest):
        raise KeyboardInterrupt

    for func, code in ((term, 143), (bare, 130)):
        monkeypatch.setattr(cli, "_run", func)
        assert cli.main(["model"]) == code
    assert not interrupt.requested() and interrupt.last_signal() == signal.SIGINT
