"""Shared MIMO fixtures: the 4x4 loop and the SISO special case, built once."""

import pytest

from workbench.control.innerloop import InnerLoop


@pytest.fixture(scope="session")
def loop4():
    """The 4x4 inner loop with the paper's weights (all heaters, all midpoints)."""
    return InnerLoop.paper_mimo()


@pytest.fixture(scope="session")
def loop1():
    """The SISO channel of the paper (Qdot_1 -> theta_mid_2): the one code's 1x1 case."""
    return InnerLoop.paper()
