"""Gradient (adjoint) ILC, matrix-free: ``v_{k+1} = v_k + beta G^T e_k``.

``G^T e`` is computed as the inner closed loop run on the time-reversed error
and reversed again (:meth:`~workbench.laws._model.TrialModel.simulate_adjoint`):
a simulation of P samples, no lifted matrix. The step is
``beta = step / ||g||_1^2`` with ``||g||_1``, the sum of the absolute Markov
parameters, a rigorous upper bound on the lifted plant's ``||G||_2``
(1.019 against 0.968 at P = 1200 on the design model). On the model
``e_{k+1} = (I - beta G G^T) e_k``, whose norm is at most 1 exactly when
``beta ||G||_2^2 <= 2``: the law checks ``beta ||g||_1^2 = step < 2`` when built
and refuses a larger step (or, with ``force = 1``, warns and runs it);
below it ``||e_{k+1}|| <= ||e_k||`` on every trial.

**m channels.** The same law on the lifted m x m model: G is the P m x P m
block lower-triangular Toeplitz matrix of the blocks ``G_k`` (m x m), ``G^T e``
the time-reversed simulation of the closed loop's dual (the transposed
blocks), and ``||G||_2 <= sum_k ||G_k||_2`` (G a sum of shifted blocks; 1.106
against 0.950 at P = 200 on the 4 x 4 design model). The condition checked is
the same, ``beta ||G||_2^2 <= step < 2``; one channel is the 1 x 1 case.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ._convergence import FORCE, Convergence, enforce, gradient_certificate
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
        ``step`` (1, relative to ``1 / ||g||_1^2``, in (0, 10], default 1;
        monotone below 2), ``force`` (0 or 1, default 0: refuse a step of 2 or
        more; 1: warn and run).

    Attributes
    ----------
    convergence : Convergence
        The check of ``beta ||G||_2^2 < 2``.

    Raises
    ------
    ConvergenceError
        ``step >= 2`` and ``force`` is 0.
    """

    name = "gradient"
    needs = ("v", "e_measured")
    uses: tuple[str, ...] = ()
    PARAMS = {
        "step": Param(1.0, 0.0, 10.0, "1", "step relative to 1/||g||_1^2", low_open=True),
        "force": FORCE,
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.model = TrialModel(context.loop, context.samples)
        self.norm = self.model.gain_bound()
        self.beta = float(self.params["step"]) / self.norm**2
        self.convergence: Convergence = gradient_certificate(self.name, self.model.g_y, self.beta)
        enforce(
            self.convergence,
            bool(self.params["force"]),
            f"step {self.params['step']:g}",
            "take a step below 2",
        )

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``v + beta G^T e``, K, (P,) or (P, m) (the adjoint by time-reversed simulation)."""
        v = np.asarray(signals["v"], float)
        return v + self.beta * self.model.simulate_adjoint(signals["e_measured"])

    def describe(self) -> dict[str, object]:
        """Name, parameters, the gain bound used (K/K) and the convergence check."""
        return {
            "name": self.name,
            "params": dict(self.params),
            "gain_bound": self.norm,
            "convergence": self.convergence.as_dict(),
        }
