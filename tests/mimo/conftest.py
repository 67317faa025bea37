"""Shared MIMO fixtures: the 4x4 loop and the SISO special case, built once."""

import pytest

from workbench.mimo import MimoInnerLoop, mimo_model


@pytest.fixture(scope="session")
def loop4():
    """The 4x4 inner loop with the paper's weights (all heaters, all midpoints)."""
    return MimoInnerLoop.paper_mimo()


@pytest.fixture(scope="session")
def loop1():
    """The SISO channel of the paper (Qdot_1 -> theta_mid_2) through the MIMO code."""
    return MimoInnerLoop.design(mimo_model(input_segments=(1,), output_segments=(2,)))
