"""Section III of the paper: minimal realisation, zeros, discretization."""

import control as ct
import numpy as np
import pytest

from workbench.model.analysis import design_model, relative_degree
from workbench.systems.minreal import minimal_realization


@pytest.fixture(scope="module")
def dm():
    return design_model()


def test_paper_numbers(dm):
    assert dm.full.nstates == 13
    assert dm.continuous.nstates == 10
    assert len(dm.minimal.cancelled) == 3
    assert len(dm.zeros) == 9
    assert len(dm.rhp_zeros) == 1
    assert dm.rhp_zeros[0].real == pytest.approx(0.1011, abs=5e-5)
    assert np.all(dm.poles.real < 0)


def test_discrete_model_is_nonminimum_phase_with_relative_degree_one(dm):
    assert dm.siso_discrete.nstates == 10
    assert dm.discrete_relative_degree == 1
    assert np.sum(np.abs(dm.discrete_zeros) > 1) == 1
    # the ZOH zero outside the unit circle belongs to the RHP zero of the continuous model
    assert np.abs(dm.discrete_zeros).max() == pytest.approx(1.1065, abs=1e-4)


def test_minimal_model_has_same_transfer_function(dm):
    full = dm.full["theta_mid_2", "Qdot_1"]
    omegas = np.logspace(-4, 1, 40)
    g_full = np.asarray(full(1j * omegas)).ravel()
    g_min = np.asarray(dm.siso(1j * omegas)).ravel()
    assert g_min == pytest.approx(g_full, rel=1e-9)
    assert dm.dc_gain == pytest.approx(float(ct.dcgain(full)), rel=1e-12)


def test_cancelled_modes_are_exact_pole_zero_pairs(dm):
    for c in dm.minimal.cancelled:
        assert c.pole.real < 0
        assert abs(c.pole - c.zero) < 1e-9 * abs(c.pole)
        assert min(c.controllability, c.observability) < 1e-12
    # the decision is not marginal: kept modes are 1e10 times further from cancellation
    assert dm.minimal.margin > 1e10


def test_naive_minreal_is_fragile_where_pbh_is_not(dm):
    """control.minreal keeps 11..13 states depending on its tolerance; PBH gives 10."""
    full = dm.full["theta_mid_2", "Qdot_1"]
    counts = {ct.minreal(full, tol, verbose=False).nstates for tol in (1e-10, 1e-8)}
    assert counts & {11, 12, 13}
    for tol in (1e-12, 1e-9, 1e-6):
        assert minimal_realization(dm.full, "Qdot_1", "theta_mid_2", tol).system.nstates == 10


def test_ambient_channel_is_preserved(dm):
    """Only the ambient, all temperatures equal it: the minimal model keeps DC gain 1."""
    assert float(ct.dcgain(dm.continuous["theta_mid_2", "theta_a"])) == pytest.approx(1.0)


def test_relative_degree_of_known_systems():
    assert relative_degree(ct.ss(ct.tf([1], [1, 2, 3], 1.0))) == 2
    assert relative_degree(ct.ss(ct.tf([1, 1], [1, 2, 3], 1.0))) == 1
    assert relative_degree(ct.ss(ct.tf([2, 1, 1], [1, 2, 3], 1.0))) == 0


@pytest.mark.parametrize("order", [1, 2, 4, 6])
def test_other_orders_give_a_minimal_model(order):
    dm = design_model(order=order)
    full = dm.full["theta_mid_2", "Qdot_1"]
    omegas = np.logspace(-3, 0, 15)
    g_full = np.asarray(full(1j * omegas)).ravel()
    assert np.asarray(dm.siso(1j * omegas)).ravel() == pytest.approx(g_full, rel=1e-8)


@pytest.mark.parametrize(
    "segments,order,u,y", [(4, 3, 1, 2), (5, 3, 3, 1), (5, 8, 3, 1), (3, 4, 2, 3), (6, 2, 1, 6)]
)
def test_every_carried_input_is_reproduced_exactly(segments, order, u, y):
    """Inputs carried along in the minimal model keep their transfer to y; others are named."""
    from workbench.model.rod import Rod

    dm = design_model(Rod.paper().with_params(segments=segments), order, u, y)
    omegas = np.r_[0.0, np.logspace(-3, 0, 12)]
    for name in dm.continuous.input_labels:
        full = np.asarray(dm.full[dm.output_name, name](1j * omegas)).ravel()
        mini = np.asarray(dm.continuous[dm.output_name, name](1j * omegas)).ravel()
        scale = np.abs(full).max()
        assert np.abs(mini - full).max() <= 1e-8 * scale, name
    assert dm.input_name in dm.continuous.input_labels
    carried = set(dm.continuous.input_labels) | set(dm.minimal.inexact_inputs)
    assert carried == set(dm.full.input_labels)


def test_the_paper_model_carries_every_input():
    assert design_model().minimal.inexact_inputs == ()
