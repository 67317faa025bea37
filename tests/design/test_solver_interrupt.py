"""Ctrl-C inside an IPOPT solve: CasADi's interface swallowed it and solved on for minutes."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from workbench.core import interrupt
from workbench.design import DesignProblem, DesignSettings, build


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_ctrl_c_stops_ipopt_within_an_iteration():
    """A library user's Ctrl-C (no handler of ours installed) reaches them as KeyboardInterrupt."""
    problem = DesignProblem.paper(DesignSettings(taps=120))
    # IPOPT gives up after 30 s if the interrupt is lost (the test then fails, not hangs)
    design = build(problem, "casadi", options={"ipopt.max_cpu_time": 30.0})
    assert problem.data.A.shape[1] > 0  # the grid matrices made: the solve goes to IPOPT at once
    timer = threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGINT))
    start = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            design.solve()
    finally:
        timer.cancel()
    assert time.monotonic() - start < 30, time.monotonic() - start  # the solve takes minutes
    assert not interrupt.requested()  # consumed: the next solve starts clean
