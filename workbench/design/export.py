"""The designed filters L and Q for a real-time target, as JSON and as a MATLAB .mat file.

Both files hold the same fields::

    Ts            sampling period T_s, in s
    L_taps        l_1 .. l_s of L(q) = sum_j l_j q^j (27), non-causal
    L_shifts      1 .. s, the forward shift of each tap
    Q_b, Q_a      numerator b_0..b_n and denominator 1, a_1..a_n of the one-way
                  Butterworth filter (26); Q is this filter run forward and then
                  backward over the trial (zero phase, order 2n)
    Q_sos         the same filter as second-order sections, one row
                  [b0 b1 b2 1 a1 a2] per section (MATLAB's sosfilt layout):
                  the form to run on a target, exact at any order
    Q_order       n
    Q_cutoff_hz   cutoff of the one-way filter, in Hz
    Q_padding     end handling of the forward-backward pass (see workbench.control.qfilter)

plus, in JSON, an optional ``design`` record (the result's metrics).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from ..control.learning import LearningFilter
from ..control.qfilter import QFilter
from ..core.jsonio import to_jsonable

__all__ = ["filter_record", "save_json", "save_mat", "load_json", "load_mat"]


def filter_record(L: LearningFilter, Q: QFilter) -> dict[str, object]:
    """The fields of the export (see the module notes) as plain Python values."""
    return {
        "Ts": Q.sample_time,
        "L_taps": L.coefficients.tolist(),
        "L_shifts": list(range(1, L.taps + 1)),
        "Q_b": Q.b.tolist(),
        "Q_a": Q.a.tolist(),
        "Q_sos": Q.sos.tolist(),
        "Q_order": Q.order,
        "Q_cutoff_hz": Q.cutoff_hz,
        "Q_padding": Q.padding,
    }


def save_json(
    path: str | Path, L: LearningFilter, Q: QFilter, design: dict[str, object] | None = None
) -> Path:
    """Write L and Q to a JSON file.

    Parameters
    ----------
    path : str or Path
        The file to write.
    L : LearningFilter
        The learning filter.
    Q : QFilter
        The Q-filter.
    design : dict, optional
        A record of the design (for example :meth:`DesignResult.as_dict`).

    Returns
    -------
    Path
        The file written.
    """
    record = filter_record(L, Q)
    if design is not None:
        record["design"] = to_jsonable(design)
    out = Path(path)
    out.write_text(json.dumps(record, indent=2) + "\n")
    return out


def save_mat(path: str | Path, L: LearningFilter, Q: QFilter) -> Path:
    """Write L and Q to a MATLAB .mat file (:func:`scipy.io.savemat`, format 5).

    Parameters
    ----------
    path : str or Path
        The file to write.
    L : LearningFilter
        The learning filter.
    Q : QFilter
        The Q-filter.

    Returns
    -------
    Path
        The file written.
    """
    record = filter_record(L, Q)
    data = {
        key: (np.atleast_2d(np.asarray(value, float)) if isinstance(value, list) else value)
        for key, value in record.items()
    }
    out = Path(path)
    scipy.io.savemat(out, data, oned_as="row")
    return out


def _from_record(record: dict[str, Any]) -> tuple[LearningFilter, QFilter]:
    L = LearningFilter(np.ravel(np.asarray(record["L_taps"], float)))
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
