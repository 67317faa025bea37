"""Norm-optimal ILC in lifted form, factored once.

Trial k+1's input minimises, on the lifted model ``e_{k+1} = e_k - G (v_{k+1} - v_k)``
(G the P x P lower-triangular Toeplitz matrix of the inner closed loop's Markov
parameters from w to y, :class:`~workbench.laws._model.TrialModel`),

.. math:: J = w_e \\|e_{k+1}\\|^2 + w_{\\Delta} \\|v_{k+1} - v_k\\|^2 + w_v \\|v_{k+1}\\|^2,

whose minimiser is ``v_{k+1} = v_k + H^{-1}(w_e G^T e_k - w_v v_k)`` with
``H = w_e G^T G + (w_\\Delta + w_v) I``. H is the same on every trial: it is
formed and Cholesky-factored once (O(P^3 / 3), about 0.6 GFLOP at P = 1200);
a trial then costs one FFT adjoint and two triangular solves (O(P^2)). With
``w_v = 0`` the error of the model contracts on every trial,
``||e_{k+1}|| <= ||e_k||``, for any positive ``w_e`` and ``w_Delta``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from ._model import TrialModel
from .base import LawContext, Param, check_params

__all__ = ["NormOptimalLaw"]


class NormOptimalLaw:
    """Norm-optimal ILC ``v_{k+1} = argmin J`` (see the module docstring).

    Parameters
    ----------
    context : LawContext
        The inner loop (its design model gives G) and the trial length.
    params : mapping, optional
        ``weight_error`` (w_e, 1/K^2, in (0, 1e6], default 1), ``weight_change``
        (w_Delta, 1/K^2, in (0, 1e6], default 0.1), ``weight_input`` (w_v,
        1/K^2, in [0, 1e6], default 0).
    """

    name = "norm-optimal"
    needs = ("v", "e_measured")
    PARAMS = {
        "weight_error": Param(1.0, 0.0, 1e6, "1/K^2", "weight w_e on the error", low_open=True),
        "weight_change": Param(
            0.1, 0.0, 1e6, "1/K^2", "weight w_Delta on the input change", low_open=True
        ),
        "weight_input": Param(0.0, 0.0, 1e6, "1/K^2", "weight w_v on the input"),
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.model = TrialModel(context.loop, context.samples)
        we = float(self.params["weight_error"])
        wd = float(self.params["weight_change"])
        wv = float(self.params["weight_input"])
        self.we, self.wv = we, wv
        g = self.model.matrix("y")
        h = we * (g.T @ g)
        h[np.diag_indices_from(h)] += wd + wv
        self.factor = cho_factor(h, lower=False, check_finite=False)

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``v + H^{-1}(w_e G^T e - w_v v)``, K."""
        v = np.asarray(signals["v"], float)
        rhs = self.we * self.model.adjoint(signals["e_measured"]) - self.wv * v
        return v + cho_solve(self.factor, rhs, check_finite=False)

    def describe(self) -> dict[str, object]:
        """Name and parameters."""
        return {"name": self.name, "params": dict(self.params)}
