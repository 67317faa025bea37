"""The paper's law (25): ``v_{k+1} = Q(v_k + L e_k)``, L designed by (38)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..core.errors import OptionError
from ._convergence import FORCE, Convergence, enforce, frequency_certificate
from .base import LawContext, Param, check_params

__all__ = ["PaperLaw"]


class PaperLaw:
    """``v_{k+1} = Q(v_k + L e_k)`` with the designed zero-phase Q and non-causal FIR L.

    Monotonically convergent on the model when (28) and (29) hold:
    ``sup_w |Q(1 - P_wy L)| < 1`` over all frequencies. The design (38) bounds
    it on its grid only; the law checks the supremum itself when built, by the
    same exact norm as the design's ``hinf_exact`` (0.931 for design (iii),
    0.869 for (ii)). ``L = 0`` (no learning) is certified trivially: ``v`` stays
    0 and every trial is the first.

    Parameters
    ----------
    context : LawContext
        Must carry ``qfilter`` and ``learning`` (the design); its inner loop is
        the model the condition is checked on.
    params : mapping, optional
        ``force`` (0 or 1, default 0: refuse a design that fails (29) on the
        model; 1: warn and run). Q and L come from the design.

    Attributes
    ----------
    convergence : Convergence
        The check of (29).

    Raises
    ------
    ConvergenceError
        The design fails (29) on the model and ``force`` is 0.
    """

    name = "paper"
    needs = ("v", "e_measured")
    uses = ("qfilter", "learning")
    PARAMS: dict[str, Param] = {"force": FORCE}

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        if context.qfilter is None or context.learning is None:
            raise OptionError("law", "given a Q-filter and a learning filter", self.name)
        self.qfilter, self.learning = context.qfilter, context.learning
        taps = np.asarray(self.learning.coefficients, float)
        condition = "sup_w |Q(1 - P_wy L)| < 1"
        if not np.any(taps):
            self.convergence: Convergence = Convergence(
                self.name, condition, None, 1.0, True, "(L = 0: no learning, v = 0 on every trial)",
                None, None, "trivially: every trial is the first", "L = 0",
            )  # fmt: skip
        else:
            powers = None if taps.ndim == 1 else tuple(self.learning.powers)
            if powers is not None:
                condition = "sup_w sigma_max(Q(I - P_wy L)) < 1"
            self.convergence = frequency_certificate(
                self.name, context.loop, self.qfilter, taps, 0, condition, powers
            )
        enforce(
            self.convergence,
            bool(self.params["force"]),
            f"L of {taps.size} taps, max |l_k| {float(np.max(np.abs(taps))):.3g}",
            "design L again (a lower gamma_max, another g or Q-filter)",
        )

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``Q(v + L e_measured)``, K."""
        return self.qfilter.apply(signals["v"] + self.learning.apply(signals["e_measured"]))

    def describe(self) -> dict[str, object]:
        """Name, parameters and the convergence check (Q and L are recorded by the run itself)."""
        return {
            "name": self.name,
            "params": dict(self.params),
            "convergence": self.convergence.as_dict(),
        }
