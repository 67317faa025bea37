"""Shared pieces of the runner tests: the inner loop, filters, the fake rig module."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from workbench.control.innerloop import InnerLoop
from workbench.control.learning import LearningFilter
from workbench.control.qfilter import QFilter
from workbench.signals.disturbances import DisturbanceSettings  # noqa: F401 - for killable.py
from workbench.signals.reference import default_reference

HERE = Path(__file__).parent


def load_fakerig():
    spec = importlib.util.spec_from_file_location("fakerig", HERE / "fakerig.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ridge_learning(loop: InnerLoop, qfilter: QFilter) -> LearningFilter:
    """A hand-made L (ridge least-squares inverse of P_wy in the Q pass band), as in
    tests/trials/conftest.py: |L| about 21, max |Q(1 - P_wy L)| about 0.9."""
    omega = np.linspace(0.0, np.pi, 400)
    p = loop.Pwy(omega)
    weight = qfilter.response(omega)
    taps = np.arange(1, 11)
    basis = np.exp(1j * np.outer(omega, taps))
    rows = weight[:, None] * p[:, None] * basis
    a = np.vstack([rows.real, rows.imag, 0.1 * np.eye(taps.size)])
    b = np.r_[weight, np.zeros(omega.size), np.zeros(taps.size)]
    return LearningFilter(np.linalg.lstsq(a, b, rcond=None)[0])


@pytest.fixture(scope="session")
def fakerig():
    return load_fakerig()


@pytest.fixture(scope="session")
def loop() -> InnerLoop:
    return InnerLoop.paper()


@pytest.fixture(scope="session")
def qfilter() -> QFilter:
    return QFilter()


@pytest.fixture(scope="session")
def learning(loop, qfilter) -> LearningFilter:
    return ridge_learning(loop, qfilter)


@pytest.fixture(scope="session")
def reference():
    return default_reference(300)
