"""Ctrl-C and SIGTERM from the first moment: exit 130 / 143, one line, never a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from workbench import interrupt

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")


def _wait_for_our_code(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """Wait (bounded) until the child runs the workbench's code, not the interpreter's start-up.

    A signal that comes before Python has run a line of ours is the interpreter's to handle
    (a loaded machine can take more than a second to get there); what is tested is every
    moment after. The mark is NumPy's extension in the child's memory map: the command line
    installs its handlers before anything imports NumPy. Where ``/proc`` is missing, the
    delay alone counts, as before.
    """
    maps = f"/proc/{proc.pid}/maps"
    if not os.path.exists(maps):
        return
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        try:
            with open(maps) as fh:
                if "numpy" in fh.read():
                    return
        except OSError:
            return
        time.sleep(0.01)


def _signal_after(delay: float, signum: int, *args: str) -> tuple[int, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for_our_code(proc)
    time.sleep(delay)
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("no exit after the signal: " + proc.communicate()[1][-1500:])
    return proc.returncode, err


@pytest.mark.parametrize(
    ("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["INT", "TERM"]
)
@pytest.mark.parametrize("delay", [0.5, 1.0])
def test_a_signal_while_the_libraries_load(signum, code, delay):
    """While the subcommands import NumPy, SciPy, CasADi (the first seconds)."""
    returncode, err = _signal_after(delay, signum, "model", "--order", "8", "--freq", "0.1")
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-1500:]
    if returncode == 0:  # finished before the signal: a fast machine
        return
    assert returncode == code, err[-1500:]
    assert err.count("\n") == 1 and f"interrupted ({signal.Signals(signum).name})" in err


def test_an_interrupt_does_not_leak_into_the_next_run_of_a_library_user(loop_parts):
    """Ctrl-C during a file write (deferred), caught by the user; the next run goes through."""
    from workbench.plants import make_plant
    from workbench.trials import TrialSettings, run_trials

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
    from workbench.innerloop import InnerLoop
    from workbench.learning import LearningFilter
    from workbench.qfilter import QFilter
    from workbench.reference import default_reference

    return InnerLoop.paper(), QFilter(), LearningFilter(np.zeros(10)), default_reference(100)


def test_a_bare_ctrl_c_after_a_sigterm_run_reads_as_ctrl_c(monkeypatch):
    """main() run twice in one process: the second run's Ctrl-C is 130, whatever came before."""
    from workbench import cli

    def term(args):
        interrupt.request(signal.SIGTERM)
        interrupt.check()

    def bare(args):
        raise KeyboardInterrupt

    for func, code in ((term, 143), (bare, 130)):
        monkeypatch.setattr(cli, "_run", func)
        assert cli.main(["model"]) == code
    assert not interrupt.requested() and interrupt.last_signal() == signal.SIGINT
