"""Choosing a backend's solver: the one check both backends make."""

from __future__ import annotations

from ..core.errors import OptionError

__all__ = ["choose_solver", "SDP_SOLVERS"]

#: cvxpy solvers with semidefinite cones the SDP of several channels offers.
SDP_SOLVERS = ("CLARABEL", "SCS")


def choose_solver(solver: str | None, default: str, available: list[str]) -> str:
    """The solver named (any case) or the default, if installed; else :class:`OptionError`."""
    wanted = (solver or default).lower()
    for name in available:
        if name.lower() == wanted:
            return name
    raise OptionError("solver", "one of the installed " + ", ".join(available), solver)
