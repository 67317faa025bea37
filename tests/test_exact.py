"""The exact reference: closed form against the cosine series and against physics."""

import numpy as np
import pytest

from workbench.model import exact
from workbench.model.rod import Rod


@pytest.fixture(scope="module")
def rod():
    return Rod.paper()


@pytest.mark.parametrize("s", [0.0, 0.003j, 0.05j, 0.5j, 0.01 + 0.02j])
@pytest.mark.parametrize("seg,z", [(1, 0.12), (1, 0.04), (3, 0.12), (4, 0.3)])
def test_closed_form_equals_cosine_series(rod, s, seg, z):
    a = exact.transfer(rod, s, seg, z)
    b = exact.transfer_series(rod, s, seg, z, terms=400000)
    assert abs(a - b) <= 1e-7 * abs(a) + 1e-12


def test_static_energy_balance(rod):
    """At steady state all heat in leaves through the top: kappa2 * integral of theta = Qdot."""
    z = np.linspace(0, rod.length, 20001)
    theta = np.array([exact.transfer(rod, 0.0, 2, zi).real for zi in z])
    lost = rod.kappa2 * rod.width * rod.height * np.trapezoid(theta, z)
    assert lost == pytest.approx(1.0, rel=1e-6)


def test_high_frequency_does_not_overflow(rod):
    g = exact.transfer(rod, 1j * np.array([10.0, 1e3, 1e5]), 1, 0.12)
    assert np.all(np.isfinite(g))
    assert np.all(np.abs(g) < 1e-6)


def test_ambient_transfer_is_first_order(rod):
    assert exact.ambient_transfer(rod, 0.0) == pytest.approx(1.0)
    tau = rod.kappa1 / rod.kappa2
    assert abs(exact.ambient_transfer(rod, 1j / tau)) == pytest.approx(2**-0.5)


@pytest.mark.parametrize("z", [-0.1, 1.0, float("nan")])
def test_positions_off_the_rod_are_refused(rod, z):
    with pytest.raises(ValueError, match="z must be a number in"):
        exact.transfer(rod, 0.0, 1, z)


@pytest.mark.parametrize("z", [0.0, 0.08, 0.32])
def test_positions_on_edges_are_continuous(rod, z):
    eps = 1e-9
    inside = [exact.transfer(rod, 0.01j, 1, min(max(z + d, 0.0), 0.32)) for d in (-eps, eps)]
    assert inside[0] == pytest.approx(inside[1], rel=1e-6)
    assert exact.transfer(rod, 0.01j, 1, z) == pytest.approx(inside[0], rel=1e-6)
