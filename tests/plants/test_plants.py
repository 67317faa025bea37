"""The internal plants: exact ZOH, agreement with the exact PDE reference, the factory."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from workbench import MIDR, Rod
from workbench.core.errors import OptionError
from workbench.model.analysis import design_model
from workbench.model.exact import ambient_transfer, static_gain, transfer
from workbench.plants import LinearPlant, Plant, make_plant, zoh
from workbench.plants.pde import FiniteVolume

ROD = Rod.paper()


def discrete_dc(plant: LinearPlant) -> np.ndarray:
    """C (I - A)^-1 B of a discrete plant: its static gains."""
    m = plant.discrete_model()
    return m.c @ np.linalg.solve(np.eye(m.n_states) - m.dense_a(), m.b)


@pytest.mark.parametrize("spec", ["design", "midr:3", "midr:6", "pde"])
def test_plants_follow_the_protocol(spec):
    plant = make_plant(spec)
    assert isinstance(plant, Plant)
    info = plant.describe()
    assert info.sample_time == 1.0
    assert [s.name for s in info.inputs] == ["Qdot_1", "Qdot_2", "Qdot_3", "Qdot_4", "theta_a"]
    assert np.all(plant.reset() == 0.0)
    y1 = plant.step(np.array([1.0, 0, 0, 0, 0]))
    assert np.all(np.isfinite(y1))
    # reset brings back the initial state: the same input gives the same output
    plant.reset()
    assert np.array_equal(plant.step(np.array([1.0, 0, 0, 0, 0])), y1)
    plant.stop()
    plant.stop()  # idempotent


def test_step_refuses_wrong_input_size():
    plant = make_plant("midr:3")
    plant.reset()
    with pytest.raises(ValueError, match="expected 5 inputs"):
        plant.step(np.zeros(4))


def test_zoh_is_exact_for_a_step():
    # x(T) = A^-1 (e^{AT} - I) B u for a constant u: the closed form, evaluated apart
    a, b, _ = MIDR(3).build(4).matrices(ROD)
    ad, bd = zoh(a, b, 1.0)
    assert np.allclose(ad, scipy.linalg.expm(a), rtol=1e-12, atol=1e-14)
    closed = np.linalg.solve(a, (scipy.linalg.expm(a) - np.eye(a.shape[0])) @ b)
    assert np.allclose(bd, closed, rtol=1e-9, atol=1e-12)


def test_midr_plant_matches_continuous_step_response():
    a, b, c = MIDR(4).build(4).matrices(ROD)
    plant = make_plant("midr:4")
    plant.reset()
    u = np.array([2.0, 0.0, 1.0, 0.0, 0.5])
    for _ in range(30):
        y = plant.step(u)
    x30 = np.linalg.solve(a, (scipy.linalg.expm(30.0 * a) - np.eye(a.shape[0])) @ (b @ u))
    assert np.allclose(y, c @ x30, rtol=1e-10, atol=1e-12)


def test_midr_plant_static_gain_converges_to_the_exact_one():
    # MIDR(8) with its 33 states agrees with the exact static solution to 1e-4
    dc = discrete_dc(make_plant("midr:8"))
    for i in range(1, 5):
        for j in range(1, 5):
            assert dc[j - 1, i - 1] == pytest.approx(static_gain(ROD, i, j), rel=1e-4)
    assert np.allclose(dc[:, 4], 1.0, rtol=1e-10)  # ambient: every point follows it


def test_pde_frequency_response_agrees_with_the_exact_reference():
    fv = FiniteVolume()
    omega = np.array([0.0, 1e-3, 3e-3, 1e-2, 3e-2])
    h = fv.frequency_response(ROD, omega)
    for i in range(1, 5):
        for j in range(1, 5):
            exact = transfer(ROD, 1j * omega, i, ROD.midpoints[j - 1])
            assert np.abs(h[:, j - 1, i - 1] - exact).max() < 2e-4 * np.abs(exact[0])
    assert np.allclose(h[:, :, 4], ambient_transfer(ROD, 1j * omega)[:, None], rtol=1e-9)


def test_pde_plant_steady_state_equals_the_exact_static_solution():
    dc = discrete_dc(make_plant("pde"))
    for i in range(1, 5):
        for j in range(1, 5):
            assert dc[j - 1, i - 1] == pytest.approx(static_gain(ROD, i, j), rel=1e-4)


def test_pde_modal_zoh_equals_the_dense_matrix_exponential():
    fv = FiniteVolume(cells_per_segment=9)
    a, b, c = fv.matrices(ROD)
    plant = fv.plant(ROD, 2.0)
    dense = LinearPlant.from_continuous(
        a, b, c, 2.0, name="dense", inputs=plant.inputs, outputs=plant.outputs
    )
    rng = np.random.default_rng(3)
    u = rng.normal(size=(50, 5))
    assert np.allclose(plant.simulate(u), dense.simulate(u), rtol=1e-9, atol=1e-12)


def test_pde_rejects_even_cell_count():
    with pytest.raises(OptionError, match="cells_per_segment must be an odd integer"):
        FiniteVolume(cells_per_segment=10)


def test_design_plant_is_the_design_model():
    plant = make_plant("design")
    model = design_model()
    assert [s.name for s in plant.describe().outputs] == ["theta_mid_2"]
    assert discrete_dc(plant)[0, 0] == pytest.approx(model.dc_gain, rel=1e-10)
    # the design model's input-1 gain is close to, but not equal to, the exact one
    assert model.dc_gain == pytest.approx(static_gain(ROD, 1, 2), rel=0.05)


@pytest.mark.parametrize("spec", ["", "midr", "midr:", "midr:0", "midr:x", "pde:3", "fem", 3])
def test_bad_plant_names_are_refused(spec):
    with pytest.raises(
        OptionError, match=r"plant must be design, midr:M .*pde, fmu:PATH or rig:NAME"
    ):
        make_plant(spec)


def test_design_plant_refuses_inputs_its_minimal_model_cannot_carry():
    """With u = Qdot_3 and y at segment 1 of five, the other heat flows excite cancelled modes."""
    rod = Rod.paper().with_params(segments=5)
    with pytest.raises(OptionError, match="plant must be design only where"):
        make_plant("design", rod, input_segment=3, output_segment=1)
