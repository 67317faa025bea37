"""The paper's law (25): ``v_{k+1} = Q(v_k + L e_k)``, L designed by (38)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import OptionError
from .base import LawContext, Param, check_params

__all__ = ["PaperLaw"]


class PaperLaw:
    """``v_{k+1} = Q(v_k + L e_k)`` with the designed zero-phase Q and non-causal FIR L.

    Parameters
    ----------
    context : LawContext
        Must carry ``qfilter`` and ``learning`` (the design).
    params : mapping, optional
        None: the law has no parameters of its own (Q and L come from the design).
    """

    name = "paper"
    needs = ("v", "e_measured")
    PARAMS: dict[str, Param] = {}

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        check_params(self.name, self.PARAMS, params or {})
        if context.qfilter is None or context.learning is None:
            raise OptionError("law", "given a Q-filter and a learning filter", self.name)
        self.qfilter, self.learning = context.qfilter, context.learning

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``Q(v + L e_measured)``, K."""
        return self.qfilter.apply(signals["v"] + self.learning.apply(signals["e_measured"]))

    def describe(self) -> dict[str, object]:
        """Name and parameters (Q and L are recorded by the run itself)."""
        return {"name": self.name, "params": {}}
