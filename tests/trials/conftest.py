"""Shared pieces of the trial tests: the paper's inner loop and a stand-in learning filter."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.control.learning import LearningFilter
from workbench.control.qfilter import QFilter
from workbench.signals.reference import default_reference


@pytest.fixture(scope="session")
def loop() -> InnerLoop:
    return InnerLoop.paper()


@pytest.fixture(scope="session")
def qfilter() -> QFilter:
    return QFilter()


@pytest.fixture(scope="session")
def learning(loop, qfilter) -> LearningFilter:
    """A hand-made L: a ridge least-squares inverse of P_wy in the Q pass band.

    Not one of the paper's designs (those come from workbench.design): a filter
    with |L| <= about 21 and max |Q(1 - P_wy L)| about 0.9, to exercise the
    runner on its own.
    """
    omega = np.linspace(0.0, np.pi, 400)
    p = loop.Pwy(omega)
    weight = qfilter.response(omega)
    taps = np.arange(1, 11)
    basis = np.exp(1j * np.outer(omega, taps))
    rows = weight[:, None] * p[:, None] * basis
    ridge = 0.1 * np.eye(taps.size)
    a = np.vstack([rows.real, rows.imag, ridge])
    b = np.r_[weight, np.zeros(omega.size), np.zeros(taps.size)]
    coeffs = np.linalg.lstsq(a, b, rcond=None)[0]
    return LearningFilter(coeffs)


@pytest.fixture(scope="session")
def reference():
    return default_reference(600)
