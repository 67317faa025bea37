"""``workbench design --export`` of the 4x4 design: the certificate re-checked from the file alone.

The check below uses numpy only (scipy just to read the .mat file): L from its taps and
shifts, P_wy from its exported state space (and that state space from the exported model and
gains), Q from its exported second-order sections. From those it recomputes the design's
figures on the design grid, its dense certificate, and its all-frequency norm.
"""

import json

import numpy as np
import pytest
import scipy.io

from workbench.cli import main

ARGS = ["design", "--inputs", "1,2,3,4", "--outputs", "1,2,3,4", "--taps", "2", "--grid", "200"]
ARGS += ["--frequencies", "2000", "--no-baseline", "--json"]


def _read(path):
    """The exported fields as numpy arrays and the design's figures as a flat dict."""
    if path.suffix == ".json":
        doc = json.loads(path.read_text())
        design = doc.pop("design")
        figures = {k: design[k] for k in ("objective", "hinf", "max_abs_L", "hinf_exact")}
        figures.update({f"dense_{k}": v for k, v in design["dense"].items()})
        out = {k: (v if k in ("inputs", "outputs") else np.asarray(v)) for k, v in doc.items()}
        return out, figures
    raw = scipy.io.loadmat(path)
    figures = {
        k[len("design_") :]: float(v.ravel()[0]) for k, v in raw.items() if k.startswith("design_")
    }
    out = {k: v for k, v in raw.items() if not k.startswith(("__", "design_"))}
    out = {
        k: (np.squeeze(v) if k not in ("L_taps", "Pwy_re", "Pwy_im") else v) for k, v in out.items()
    }
    for k in ("inputs", "outputs"):
        out[k] = [str(np.ravel(x)[0]).strip() for x in np.ravel(raw[k])]
    for k in ("Pwy_A", "Pwy_B", "Pwy_C", "model_A", "model_B", "model_C", "Ks", "N", "Q_sos"):
        out[k] = np.atleast_2d(raw[k])
    return out, figures


def _pwy(f, omega):
    A, B, C = f["Pwy_A"], f["Pwy_B"], f["Pwy_C"]
    z = np.exp(1j * np.asarray(omega, float))
    eye = np.eye(A.shape[0])
    return C @ np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (z.size, *B.shape)))


def _q(f, omega):
    """|H|^2 of the one-way sections [b0 b1 b2 1 a1 a2] (Q is H run forward and backward)."""
    z = np.exp(-1j * np.asarray(omega, float))
    h = np.ones(z.shape, complex)
    for b0, b1, b2, a0, a1, a2 in f["Q_sos"]:
        h *= (b0 + b1 * z + b2 * z * z) / (a0 + a1 * z + a2 * z * z)
    return np.abs(h) ** 2


def _error(f, omega, P=None):
    taps, shifts = np.asarray(f["L_taps"], float), np.ravel(f["L_shifts"]).astype(int)
    L = np.einsum("wk,kab->wab", np.exp(1j * np.multiply.outer(omega, shifts)), taps)
    P = _pwy(f, omega) if P is None else P
    m = P.shape[1]
    return _q(f, omega)[:, None, None] * (np.eye(m) - P @ L), L


def _sigma(M):
    return np.linalg.norm(M, ord=2, axis=(1, 2))


@pytest.mark.parametrize("suffix", [".json", ".mat"])
def test_the_4x4_export_rechecks_its_certificate_with_numpy(tmp_path, capsys, suffix):
    path = tmp_path / f"L4{suffix}"
    assert main([*ARGS, "--export", str(path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    f, fig = _read(path)
    # the channels and the problem, as the design ran it
    assert list(f["inputs"]) == [f"Qdot_{j}" for j in range(1, 5)]
    assert list(f["outputs"]) == [f"theta_mid_{j}" for j in range(1, 5)]
    assert np.shape(f["L_taps"]) == (2, 4, 4) and list(np.ravel(f["L_shifts"])) == [1, 2]
    assert str(np.ravel(f["method"])[0]) == "proposed" and float(f["g"]) == 5.0
    # P_wy's state space is the exported model closed by the exported gains (30) ...
    np.testing.assert_allclose(f["Pwy_A"], f["model_A"] - f["model_B"] @ f["Ks"], atol=1e-12)
    np.testing.assert_allclose(f["Pwy_B"], f["model_B"] @ f["N"], atol=1e-12)
    np.testing.assert_allclose(f["Pwy_C"], f["model_C"], atol=0)
    # ... and its response on the design grid the exported one; Q the exported gain
    omega = np.ravel(f["omega"])
    P = _pwy(f, omega)
    np.testing.assert_allclose(P, f["Pwy_re"] + 1j * f["Pwy_im"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_q(f, omega), np.ravel(f["Q_grid"]), rtol=0, atol=1e-12)
    # the design's figures on the grid, from the taps
    E, L = _error(f, omega, P)
    hinf, max_l = _sigma(E).max(), _sigma(L).max()
    w_r = np.array([float(f["omega_r"])])
    conv = _sigma(_error(f, w_r)[0])[0]
    assert hinf == pytest.approx(fig["hinf"], rel=1e-9)
    assert max_l == pytest.approx(fig["max_abs_L"], rel=1e-9) and max_l <= 5.0 * (1 + 1e-6)
    assert hinf + conv == pytest.approx(fig["objective"], rel=1e-9)
    # the dense certificate: the cost of the taps on the dense grid, within the tolerance of
    # the dual bound that brackets the optimum from below
    dense = np.linspace(0.0, np.pi, int(fig["dense_frequencies"]))
    hinf_dense = _sigma(_error(f, dense)[0]).max()
    assert hinf_dense == pytest.approx(fig["dense_hinf"], rel=1e-9)
    upper = hinf_dense + conv
    assert upper == pytest.approx(fig["dense_upper_bound"], rel=1e-9)
    assert fig["dense_lower_bound"] <= upper and upper - fig["dense_lower_bound"] <= 1e-6
    # the all-frequency norm: a fine grid, its peak refined by golden sections (numpy alone)
    fine = np.linspace(0.0, np.pi, 100_001)
    values = _sigma(_error(f, fine)[0])
    k = int(values.argmax())
    lo, hi = fine[max(k - 1, 0)], fine[min(k + 1, fine.size - 1)]
    ratio = (np.sqrt(5) - 1) / 2
    for _ in range(60):
        a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        fa, fb = _sigma(_error(f, np.array([a, b]))[0])
        lo, hi = (a, hi) if fb > fa else (lo, b)
    peak = max(values.max(), _sigma(_error(f, np.array([0.5 * (lo + hi)]))[0])[0])
    assert fig["hinf_exact"] == pytest.approx(peak, rel=1e-6) and peak < 1.0
    assert fig["hinf_exact"] == pytest.approx(doc["dense"]["hinf_exact"], rel=1e-12)
