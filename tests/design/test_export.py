"""Export of L and Q for a real-time target: JSON and MATLAB .mat round trips."""

import json

import numpy as np
import pytest
import scipy.io

from workbench.control.learning import LearningFilter
from workbench.control.qfilter import QFilter
from workbench.design.export import load_json, load_mat, save_json, save_mat


@pytest.fixture
def filters():
    return LearningFilter([-1.19, -1.06, 17.46, 1e7]), QFilter(order=3, cutoff_hz=0.05)


def test_json_round_trip(tmp_path, filters):
    L, Q = filters
    path = save_json(tmp_path / "f.json", L, Q, design={"hinf": np.float64(0.869)})
    L2, Q2 = load_json(path)
    assert L2 == L and Q2 == Q
    doc = json.loads(path.read_text())
    assert doc["L_shifts"] == [1, 2, 3, 4] and doc["design"]["hinf"] == 0.869
    assert np.allclose(doc["Q_b"], Q.b) and np.allclose(doc["Q_a"], Q.a)


def test_mat_round_trip(tmp_path, filters):
    L, Q = filters
    path = save_mat(tmp_path / "f.mat", L, Q)
    L2, Q2 = load_mat(path)
    assert L2 == L and Q2 == Q
    raw = scipy.io.loadmat(path)
    assert raw["L_taps"].shape == (1, 4) and raw["Q_b"].shape == (1, 4)
    assert float(raw["Ts"][0, 0]) == 1.0


def test_tampered_coefficients_refused(tmp_path, filters):
    L, Q = filters
    path = save_json(tmp_path / "f.json", L, Q)
    doc = json.loads(path.read_text())
    doc["Q_b"][0] *= 2
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="Q_b"):
        load_json(path)


def test_export_holds_second_order_sections_that_run_as_q(tmp_path):
    """Q_sos in the file, run forward and backward, equals QFilter.apply (at a high order too)."""
    import scipy.signal

    q = QFilter(order=12, cutoff_hz=0.02, padding="none")
    path = save_mat(tmp_path / "f.mat", LearningFilter([1.0, 0.5]), q)
    sos = np.ascontiguousarray(scipy.io.loadmat(path)["Q_sos"])
    x = np.sin(np.linspace(0, 20, 1200)) + np.linspace(0, 1, 1200)
    ref = scipy.signal.sosfiltfilt(sos, x, padtype=None)
    assert ref == pytest.approx(q.apply(x), abs=1e-12)
