"""workbench.systems.lti against python-control, the library it stands in for on the fast paths."""

import control as ct
import numpy as np
import pytest

from workbench.model.analysis import design_model
from workbench.model.midr import MIDR
from workbench.model.rod import Rod
from workbench.systems.lti import Realization


@pytest.fixture(scope="module")
def full():
    return MIDR(3).build(4).realization(Rod.paper())


def test_full_model_matches_python_control_channel_by_channel(full):
    sys = full.to_control()
    assert sys.input_labels == list(full.input_labels)
    assert sys.state_labels == list(full.state_labels)
    s = 1j * np.logspace(-4, 0, 9)
    for out in ("theta_mid_1", "theta_mid_3"):
        for inp in ("Qdot_2", "theta_a"):
            ours, theirs = full[out, inp], sys[out, inp]
            assert np.asarray(ours(s)) == pytest.approx(np.asarray(theirs(s)).ravel(), rel=1e-10)
            assert np.sort_complex(ours.zeros()) == pytest.approx(
                np.sort_complex(ct.zeros(theirs)), rel=1e-8
            )
            assert ours.dcgain()[0, 0] == pytest.approx(float(ct.dcgain(theirs)), rel=1e-12)


def test_zoh_equals_control_c2d(full):
    d = full.sample(0.7)
    ref = ct.c2d(full.to_control(), 0.7, method="zoh")
    for ours, theirs in ((d.A, ref.A), (d.B, ref.B), (d.C, ref.C), (d.D, ref.D)):
        assert np.asarray(ours) == pytest.approx(np.asarray(theirs), abs=1e-15, rel=1e-13)
    assert d.dt == 0.7
    assert d["theta_mid_2", "Qdot_1"].dcgain()[0, 0] == pytest.approx(
        float(ct.dcgain(ref["theta_mid_2", "Qdot_1"])), rel=1e-10
    )


def test_design_model_numbers_are_python_controls(full):
    dm = design_model()
    assert np.sort_complex(ct.poles(dm.siso)) == pytest.approx(dm.poles, rel=1e-12)
    assert np.sort_complex(ct.zeros(dm.siso)) == pytest.approx(dm.zeros, rel=1e-9)
    assert dm.discrete.dt == dm.sample_time and dm.discrete.nstates == 10


def test_bad_names_and_shapes_are_refused(full):
    with pytest.raises(ValueError, match="no output named 'y'"):
        full["y", "Qdot_1"]
    with pytest.raises(ValueError, match="inconsistent shapes"):
        Realization(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), [[0.0]], ["u"], ["y"], ["a", "b"])
