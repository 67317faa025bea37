"""P-type (Arimoto) ILC: ``v_{k+1} = Q(v_k + gamma e_k(. + d))``, a model-free baseline.

For m channels the gain is ``gamma I``, the same on every channel (a
decentralised update: each heater learns from its own sensor's error), and the
condition (29) is ``sup_w sigma_max(Q(I - gamma P_wy e^{j w d})) < 1`` with
the m x m P_wy, checked by the verified bound of
:mod:`workbench.laws._supremum` (0.400 at w = 0 for the defaults on the 4 x 4
design model, where ``P_wy(0) = I``). One channel is the 1 x 1 case.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ._convergence import FORCE, Convergence, enforce, frequency_certificate
from .base import LawContext, Param, check_params

__all__ = ["PTypeLaw"]


class PTypeLaw:
    """Arimoto's P-type update with a forward shift and the designed Q-filter.

    ``v_{k+1}(p) = Q(v_k + gamma e_k(p + d))``; samples past the trial's end
    count as zero. The update needs no model, but its convergence does: it is
    the paper's law (25) with ``L = gamma z^d``, monotonically convergent when
    (29) ``sup_w |Q(1 - gamma P_wy e^{j w d})| < 1`` over all frequencies. That
    asks ``|1 - gamma P_wy e^{j w d}| < 1`` wherever Q is near 1, so the phase of
    ``P_wy e^{j w d}`` within 90 degrees there: P_wy of the rod lags 117 degrees
    at 0.02 rad/sample (Q = 1.00) and 167 at 0.05 (Q = 0.98), so a shift of one
    sample (the relative degree) gives 1.081 at 0.021 rad/sample, whatever the
    gain (Q cuts only above its cutoff, 0.126 rad/sample). The shift has to
    advance the error by about the loop's apparent delay: the defaults
    (``gamma = 1.4``, ``d = 60``) give 0.875 on the design model (0.89, 0.89 and
    0.92 on the exact PDE of the paper's rod and of rods with alpha and lambda
    +20 % and -20 %). The law checks (29) for its model when built
    (:attr:`convergence`) and refuses parameters that fail it.

    With m channels (heater i facing sensor i, as in the 4 x 4 problem) the
    apparent delay is short: the default shift of several channels is 14
    (0.400 on the 4 x 4 design model; 60 there gives 1.73 and is refused).

    Parameters
    ----------
    context : LawContext
        The inner loop (the model the condition is checked on); the Q-filter is
        used if ``context.qfilter`` is given and ``qfilter = 1``.
    params : mapping, optional
        ``gain`` (1, K/K, in (0, 10], default 1.4), ``shift`` (samples, integer
        in [0, 200], default 60; 14 for several channels), ``qfilter`` (0 or 1,
        default 1), ``force`` (0 or 1, default 0: refuse parameters that fail
        (29); 1: warn and run).

    Raises
    ------
    ConvergenceError
        The parameters fail (29) on the model and ``force`` is 0.
    """

    name = "p-type"
    needs = ("v", "e_measured")
    uses = ("qfilter",)
    PARAMS = {
        "gain": Param(1.4, 0.0, 10.0, "1", "learning gain gamma", low_open=True),
        "shift": Param(
            60, 0, 200, "samples", "forward shift d of the error", integer=True, several=14
        ),
        "qfilter": Param(1, 0, 1, "1", "apply the designed Q-filter (1) or not (0)", integer=True),
        "force": FORCE,
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        m = context.loop.m
        self.params = check_params(self.name, self.PARAMS, params or {}, m)
        self.gain = float(self.params["gain"])
        self.shift = int(self.params["shift"])
        self.q = context.qfilter if self.params["qfilter"] else None
        if m == 1:
            # L = gain z^shift = z^-1 (0 z + ... + 0 z^shift + gain z^(shift + 1))
            taps = np.r_[np.zeros(self.shift), self.gain]
            self.convergence: Convergence = frequency_certificate(
                self.name, context.loop, self.q, taps, 1, "sup_w |Q(1 - gain P_wy z^shift)| < 1"
            )
        else:  # L = gain I z^shift, one matrix tap
            self.convergence = frequency_certificate(
                self.name, context.loop, self.q, self.gain * np.eye(m)[None], 0,
                "sup_w sigma_max(Q(I - gain P_wy z^shift)) < 1", (self.shift,), realised=False,
            )  # fmt: skip
        enforce(
            self.convergence,
            bool(self.params["force"]),
            f"gain {self.gain:g}, shift {self.shift}",
            "raise the shift towards the loop's delay (default 60) or lower the gain",
        )

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``Q(v + gamma e(. + d))``, K: (P,) or (P, m), every channel shifted alike."""
        e = np.asarray(signals["e_measured"], float)
        shifted = np.zeros_like(e)
        d = self.shift
        if d < e.shape[0]:
            shifted[: e.shape[0] - d] = e[d:]
        v = signals["v"] + self.gain * shifted
        return self.q.apply(v) if self.q is not None else v

    def describe(self) -> dict[str, object]:
        """Name, parameters and the convergence check."""
        return {
            "name": self.name,
            "params": dict(self.params),
            "convergence": self.convergence.as_dict(),
        }
