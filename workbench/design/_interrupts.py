"""Ctrl-C and SIGTERM inside an NLP solve: IPOPT asks every iteration whether to stop.

CasADi's IPOPT interface catches the KeyboardInterrupt that a signal raises in
its callbacks, warns and goes on solving (a large design then runs for minutes
and gigabytes). So the backend solves inside :func:`workbench.core.interrupt.deferred`
(signals are recorded, not raised into C++) and gives IPOPT an iteration
callback that stops the solve as soon as one is recorded; the interrupt is
raised when the solver has returned.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca

from ..core import interrupt

__all__ = ["StopOnInterrupt", "with_stop_on_interrupt"]


class StopOnInterrupt(ca.Callback):
    """An ``iteration_callback`` of ``casadi.nlpsol`` that stops the solve on an interrupt.

    Parameters
    ----------
    name : str
        Name of the callback function.
    nlp : mapping
        The NLP (``x``, ``p``, ``f``, ``g``) whose solver calls it.
    """

    def __init__(self, name: str, nlp: Mapping[str, ca.MX]) -> None:
        ca.Callback.__init__(self)
        self._sizes = {
            "x": nlp["x"].numel(),
            "lam_x": nlp["x"].numel(),
            "g": nlp["g"].numel(),
            "lam_g": nlp["g"].numel(),
            "lam_p": nlp["p"].numel(),
            "f": 1,
        }
        self.construct(name, {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = self._sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(n, 1) if n else ca.Sparsity(0, 0)

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:  # noqa: ARG002 - iterate unused
        return [ca.DM(1.0 if interrupt.requested() else 0.0)]  # non-zero: IPOPT stops


def with_stop_on_interrupt(
    opts: Mapping[str, object], nlp: Mapping[str, ca.MX], name: str
) -> tuple[dict[str, object], StopOnInterrupt]:
    """``opts`` with the iteration callback added; keep the callback alive with the solver."""
    callback = StopOnInterrupt(f"{name}_interrupt", nlp)
    return {**opts, "iteration_callback": callback}, callback
