"""A design for a real-time target and for checking it: JSON and MATLAB .mat, any channels.

Both files hold the same fields::

    Ts            sampling period T_s, in s
    L_taps        the taps of L: l_1 .. l_s of L(q) = sum_j l_j q^j (27) for one
                  channel, else (len(L_shifts), m, m) with L_taps[k] the matrix of
                  q^L_shifts[k] (entry [a, b] from the error of channel b to the
                  ILC signal of channel a); non-causal
    L_shifts      the power of q of each tap (1 .. s without lag taps)
    Q_b, Q_a      numerator b_0..b_n and denominator 1, a_1..a_n of the one-way
                  Butterworth filter (26); Q is this filter run forward and then
                  backward over the trial (zero phase, order 2n), on every channel
    Q_sos         the same filter as second-order sections, one row
                  [b0 b1 b2 1 a1 a2] per section (MATLAB's sosfilt layout):
                  the form to run on a target, exact at any order
    Q_order       n
    Q_cutoff_hz   cutoff of the one-way filter, in Hz
    Q_padding     end handling of the forward-backward pass (see workbench.control.qfilter)

and, when the design's problem is given (:func:`plant_record`), what is needed
to check the design without the workbench::

    inputs, outputs           the channels (Qdot_i in W, theta_mid_j in K)
    model_A, model_B, model_C the discrete design model (14) of the channels (B: the
                              control inputs), model_E its ambient input (K)
    Ks, KL, N                 the inner loop's gains (16), (20) and feedforward
    Pwy_A, Pwy_B, Pwy_C       P_wy(z) = C (zI - A)^-1 B (30), the plant modes of the
                              closed loop
    omega                     the design grid, rad/sample (K points)
    Pwy_re, Pwy_im            P_wy on the grid, (K, m, m)
    Q_grid                    the zero-phase Q's gain on the grid
    method, g, omega_r, gamma_max   the problem (38) the taps solve

plus the design's figures: the ``design`` record in JSON, ``design_<name>``
scalars in the .mat file (``objective``, ``dual_bound``, ``hinf``, ``max_abs_L``,
``hinf_exact``, ...; of a design certified on a dense grid also
``design_dense_<name>``: ``frequencies``, ``hinf``, ``lower_bound``,
``upper_bound``, ``hinf_exact``). Either file is written whole under a
temporary name and renamed over the target (:mod:`workbench.core.fsio`).
With those, ``Q (I - P_wy L)`` on the grid is ``Q_grid * (I - Pwy @ L)`` with
``L = sum_k L_taps[k] exp(j omega L_shifts[k])``; ``tests/design/test_export_channels.py``
re-checks a 4x4 design's certificate from the file with numpy alone.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from ..control.learning import LearningFilter
from ..control.qfilter import QFilter
from ..core.fsio import replace_file
from ..core.jsonio import to_jsonable

__all__ = [
    "filter_record",
    "plant_record",
    "save_json",
    "save_mat",
    "load_json",
    "load_mat",
    "DESIGN_SCALARS",
    "DENSE_SCALARS",
]

#: Figures of a design's dense certificate written as ``design_dense_<name>`` scalars.
DENSE_SCALARS = ("frequencies", "hinf", "lower_bound", "upper_bound", "hinf_exact")
#: Figures of a design record written to a .mat file as ``design_<name>`` scalars.
DESIGN_SCALARS = (
    "objective",
    "dual_bound",
    "hinf",
    "max_abs_L",
    "convergence_at_omega_r",
    "hinf_exact",
    "g",
    "omega_r",
)


def filter_record(L: LearningFilter, Q: QFilter) -> dict[str, object]:
    """The fields of L and Q (see the module notes) as plain Python values."""
    return {
        "Ts": Q.sample_time,
        "L_taps": L.coefficients.tolist(),
        "L_shifts": list(L.powers),
        "Q_b": Q.b.tolist(),
        "Q_a": Q.a.tolist(),
        "Q_sos": Q.sos.tolist(),
        "Q_order": Q.order,
        "Q_cutoff_hz": Q.cutoff_hz,
        "Q_padding": Q.padding,
    }


def plant_record(problem: Any, loop: Any = None) -> dict[str, object]:
    """The model, P_wy and the problem of a design (module notes) as arrays and values.

    Parameters
    ----------
    problem : DesignProblem
        The design problem (its grid, Q, P_wy and its realisation ``pwy_ss``).
    loop : InnerLoop, optional
        The inner loop (the design model (14) and the gains).
    """
    st = problem.settings
    out: dict[str, object] = {
        "method": st.method,
        "g": st.g,
        "omega_r": st.omega_r,
        "gamma_max": st.gamma_max,
        "omega": np.asarray(problem.omega, float),
        "Pwy_re": np.asarray(problem.Pm.real),
        "Pwy_im": np.asarray(problem.Pm.imag),
        "Q_grid": np.asarray(problem.Q, float),
    }
    if problem.pwy_ss is not None:
        out.update(zip(("Pwy_A", "Pwy_B", "Pwy_C"), problem.pwy_ss, strict=True))
    if loop is not None:
        out.update(
            inputs=list(loop.inputs),
            outputs=list(loop.outputs),
            model_A=loop.A,
            model_B=loop.B,
            model_C=loop.C,
            model_E=loop.E,
            Ks=loop.Ks,
            KL=loop.KL,
            N=loop.N,
        )
    return out


def save_json(
    path: str | Path,
    L: LearningFilter,
    Q: QFilter,
    design: Mapping[str, object] | None = None,
    plant: Mapping[str, object] | None = None,
) -> Path:
    """Write L and Q (and the design's record and plant) to a JSON file.

    Parameters
    ----------
    path : str or Path
        The file to write.
    L : LearningFilter
        The learning filter.
    Q : QFilter
        The Q-filter.
    design : mapping, optional
        A record of the design (for example :meth:`DesignResult.as_dict`).
    plant : mapping, optional
        :func:`plant_record` of the design's problem.

    Returns
    -------
    Path
        The file written.
    """
    record = filter_record(L, Q)
    if plant is not None:
        record.update(to_jsonable(dict(plant)))
    if design is not None:
        record["design"] = to_jsonable(dict(design))
    out = Path(path)
    replace_file(out, (json.dumps(record, indent=2) + "\n").encode())
    return out


def save_mat(
    path: str | Path,
    L: LearningFilter,
    Q: QFilter,
    design: Mapping[str, object] | None = None,
    plant: Mapping[str, object] | None = None,
) -> Path:
    """Write L and Q (and the design's figures and plant) to a MATLAB .mat file (format 5).

    Parameters are those of :func:`save_json`; of ``design`` the scalars of
    :data:`DESIGN_SCALARS` are written, as ``design_<name>`` (NaN for a missing one).

    Returns
    -------
    Path
        The file written.
    """
    record: dict[str, Any] = {**filter_record(L, Q), **dict(plant or {})}
    data: dict[str, Any] = {}
    for key, value in record.items():
        if key in ("inputs", "outputs"):
            data[key] = np.array(value, dtype=object)
        elif isinstance(value, list | np.ndarray) and np.ndim(value) == 1:
            data[key] = np.atleast_2d(np.asarray(value, float))
        elif isinstance(value, list | np.ndarray):
            data[key] = np.asarray(value, float)
        else:
            data[key] = value
    for name in DESIGN_SCALARS if design is not None else ():
        value = design.get(name)  # type: ignore[union-attr]
        data[f"design_{name}"] = float("nan") if value is None else float(value)  # type: ignore[arg-type]
    dense = None if design is None else design.get("dense")
    if isinstance(dense, Mapping):
        for name in DENSE_SCALARS:
            value = dense.get(name)
            data[f"design_dense_{name}"] = float("nan") if value is None else float(value)
    out = Path(path)
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, data, oned_as="row")  # type: ignore[arg-type]  # file-like: documented
    replace_file(out, buffer.getvalue())
    return out


def _from_record(record: Mapping[str, Any]) -> tuple[LearningFilter, QFilter]:
    taps = np.asarray(record["L_taps"], float)
    shifts = tuple(int(k) for k in np.ravel(record.get("L_shifts", [])))
    taps = taps.ravel() if taps.ndim < 3 else taps
    L = LearningFilter(taps, shifts if taps.ndim == 3 or shifts else ())
    Q = QFilter(
        order=int(np.ravel(record["Q_order"])[0]),
        cutoff_hz=float(np.ravel(record["Q_cutoff_hz"])[0]),
        sample_time=float(np.ravel(record["Ts"])[0]),
        padding=str(np.ravel(record["Q_padding"])[0]),
    )
    checks = [("Q_b", Q.b), ("Q_a", Q.a)]
    if "Q_sos" in record:
        checks.append(("Q_sos", Q.sos.ravel()))
    for key, mine in checks:
        stored = np.ravel(np.asarray(record[key], float))
        if stored.shape != mine.shape or not np.allclose(stored, mine, rtol=1e-12, atol=0):
            raise ValueError(f"{key} in the file does not match the stored order and cutoff")
    return L, Q


def load_json(path: str | Path) -> tuple[LearningFilter, QFilter]:
    """Read L and Q back from :func:`save_json`; the Q coefficients are checked."""
    return _from_record(json.loads(Path(path).read_text()))


def load_mat(path: str | Path) -> tuple[LearningFilter, QFilter]:
    """Read L and Q back from :func:`save_mat`; the Q coefficients are checked."""
    return _from_record(scipy.io.loadmat(Path(path)))
