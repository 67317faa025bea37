"""P-type (Arimoto) ILC: ``v_{k+1} = Q(v_k + gamma e_k(. + d))``, a model-free baseline."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .base import LawContext, Param, check_params

__all__ = ["PTypeLaw"]


class PTypeLaw:
    """Arimoto's P-type update with a forward shift and the designed Q-filter.

    ``v_{k+1}(p) = Q(v_k + gamma e_k(p + d))``; samples past the trial's end
    count as zero. It needs no model: only the gain and the shift (the relative
    degree of P_wy, one sample here). For a non-minimum-phase P_wy it converges
    only where ``|1 - gamma P_wy e^{j omega d}| < 1``; Q cuts the rest.

    Parameters
    ----------
    context : LawContext
        The Q-filter is used if ``context.qfilter`` is given and ``qfilter = 1``.
    params : mapping, optional
        ``gain`` (1, K/K, in (0, 10], default 0.5), ``shift`` (samples, integer
        in [0, 100], default 1), ``qfilter`` (0 or 1, default 1).
    """

    name = "p-type"
    needs = ("v", "e_measured")
    PARAMS = {
        "gain": Param(0.5, 0.0, 10.0, "1", "learning gain gamma", low_open=True),
        "shift": Param(1, 0, 100, "samples", "forward shift d of the error", integer=True),
        "qfilter": Param(1, 0, 1, "1", "apply the designed Q-filter (1) or not (0)", integer=True),
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.gain = float(self.params["gain"])
        self.shift = int(self.params["shift"])
        self.q = context.qfilter if self.params["qfilter"] else None

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``Q(v + gamma e(. + d))``, K."""
        e = np.asarray(signals["e_measured"], float)
        shifted = np.zeros_like(e)
        d = self.shift
        shifted[: e.size - d] = e[d:] if d else e
        v = signals["v"] + self.gain * shifted
        return self.q.apply(v) if self.q is not None else v

    def describe(self) -> dict[str, object]:
        """Name and parameters."""
        return {"name": self.name, "params": dict(self.params)}
