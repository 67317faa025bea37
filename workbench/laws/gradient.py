"""Gradient (adjoint) ILC, matrix-free: ``v_{k+1} = v_k + beta G^T e_k``.

``G^T e`` is computed as the inner closed loop run on the time-reversed error
and reversed again (:meth:`~workbench.laws._model.TrialModel.simulate_adjoint`):
a simulation of P samples, no lifted matrix. The step is
``beta = step / ||G||^2`` with ``||G||`` bounded by the peak of ``|P_wy|``;
for ``0 < step < 2`` the error of the model decreases monotonically.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ._model import TrialModel
from .base import LawContext, Param, check_params

__all__ = ["GradientLaw"]


class GradientLaw:
    """Steepest descent of ``||e_{k+1}||^2`` on the design model.

    Parameters
    ----------
    context : LawContext
        The inner loop (its design model is simulated) and the trial length.
    params : mapping, optional
        ``step`` (1, relative to ``1 / ||G||^2``, in (0, 2), default 1).
    """

    name = "gradient"
    needs = ("v", "e_measured")
    PARAMS = {
        "step": Param(
            1.0, 0.0, 2.0, "1", "step relative to 1/||G||^2", low_open=True, high_open=True
        ),
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.model = TrialModel(context.loop, context.samples)
        self.norm = self.model.gain_bound()
        self.beta = float(self.params["step"]) / self.norm**2

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``v + beta G^T e``, K (the adjoint by time-reversed simulation)."""
        v = np.asarray(signals["v"], float)
        return v + self.beta * self.model.simulate_adjoint(signals["e_measured"])

    def describe(self) -> dict[str, object]:
        """Name, parameters and the gain bound used (K/K)."""
        return {"name": self.name, "params": dict(self.params), "gain_bound": self.norm}
