"""Norm-optimal ILC in lifted form, factored once.

Trial k+1's input minimises, on the lifted model ``e_{k+1} = e_k - G (v_{k+1} - v_k)``
(G the P x P lower-triangular Toeplitz matrix of the inner closed loop's Markov
parameters from w to y, :class:`~workbench.laws._model.TrialModel`),

.. math:: J = w_e \\|e_{k+1}\\|^2 + w_{\\Delta} \\|v_{k+1} - v_k\\|^2 + w_v \\|v_{k+1}\\|^2,

whose minimiser is ``v_{k+1} = v_k + H^{-1}(w_e G^T e_k - w_v v_k)`` with
``H = w_e G^T G + (w_\\Delta + w_v) I``. H is the same on every trial: it is
formed and Cholesky-factored once (O(P^3 / 3), about 0.6 GFLOP at P = 1200);
a trial then costs one FFT adjoint and two triangular solves (O(P^2)).

Convergence: with ``w_v = 0`` the model's error obeys
``e_{k+1} = (I + (w_e / w_Delta) G G^T)^{-1} e_k``, so ``||e_{k+1}|| <= ||e_k||``
on every trial for any positive ``w_e`` and ``w_Delta`` (the norm of the
lifted error, by construction); with ``w_v > 0`` the error converges to a
limit ``e_inf`` with ``||e_{k+1} - e_inf|| <= w_Delta / (w_Delta + w_v)
||e_k - e_inf||``. What the implementation needs is a Cholesky factor of H it
can trust: H is positive definite (``w_Delta > 0``), and the law checks when
built that ``cond(H) <= (w_e ||G||^2 + w_Delta + w_v) / (w_Delta + w_v)`` is at
most 1e8 (``||G||_2`` bounded by the sum of the absolute Markov parameters),
so that the solve is exact to about 2e-8 relative
(:func:`~workbench.laws._convergence.quadratic_certificate`). The defaults give
cond(H) <= 11.4 on the design model at P = 1200.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from ..core.errors import OptionError
from ._convergence import FORCE, Convergence, quadratic_checked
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
        1/K^2, in [0, 1e6], default 0), ``force`` (0 or 1, default 0: refuse
        weights whose H is too ill-conditioned to trust; 1: warn and run).

    Attributes
    ----------
    convergence : Convergence
        The check of H (see the module notes).

    Raises
    ------
    ConvergenceError
        ``cond(H)`` may exceed 1e8 and ``force`` is 0.
    """

    name = "norm-optimal"
    needs = ("v", "e_measured")
    uses: tuple[str, ...] = ()
    PARAMS = {
        "weight_error": Param(1.0, 0.0, 1e6, "1/K^2", "weight w_e on the error", low_open=True),
        "weight_change": Param(
            0.1, 0.0, 1e6, "1/K^2", "weight w_Delta on the input change", low_open=True
        ),
        "weight_input": Param(0.0, 0.0, 1e6, "1/K^2", "weight w_v on the input"),
        "force": FORCE,
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.model = TrialModel(context.loop, context.samples)
        we = float(self.params["weight_error"])
        wd = float(self.params["weight_change"])
        wv = float(self.params["weight_input"])
        self.we, self.wv = we, wv
        self.convergence: Convergence = quadratic_checked(self.name, self.params, self.model.g_y)
        g = self.model.matrix("y")
        h = we * (g.T @ g)
        h[np.diag_indices_from(h)] += wd + wv
        try:
            self.factor = cho_factor(h, lower=False, check_finite=False)
        except np.linalg.LinAlgError:  # forced past the check, and H not positive definite
            raise OptionError(
                "law_param weight_change",
                "large enough for a positive definite H (see the convergence check)",
                wd,
            ) from None

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``v + H^{-1}(w_e G^T e - w_v v)``, K."""
        v = np.asarray(signals["v"], float)
        rhs = self.we * self.model.adjoint(signals["e_measured"]) - self.wv * v
        return v + cho_solve(self.factor, rhs.ravel(), check_finite=False).reshape(v.shape)

    def describe(self) -> dict[str, object]:
        """Name, parameters and the convergence check."""
        return {
            "name": self.name,
            "params": dict(self.params),
            "convergence": self.convergence.as_dict(),
        }
