"""Shared, once-built design problems: the paper's inner loop costs a second or two."""

import numpy as np
import pytest

from workbench.design import DesignProblem, DesignSettings


@pytest.fixture(scope="session")
def paper_problem():
    """The paper's design problem (iii) on the 1000-point grid; other methods via with_settings."""
    return DesignProblem.paper()


@pytest.fixture(scope="session")
def delay_problem():
    """A one-step delay plant P = e^{-j w}: L = l_1 q makes P L = l_1 (analytic optimum)."""

    def pwy(omega):
        return np.exp(-1j * np.asarray(omega))

    return DesignProblem(pwy, DesignSettings(method="hinf", taps=4, grid=200))
