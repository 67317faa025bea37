"""Solving the design problem: the two backends by name, their solvers, ``build`` and ``solve``."""

from __future__ import annotations

from collections.abc import Mapping

from ..core import defaults
from ..core.errors import OptionError
from .problem import DesignProblem
from .result import DesignResult

__all__ = ["BACKENDS", "build", "installed_solvers", "solve"]

#: The two ways to solve the design problem.
BACKENDS = ("cvxpy", "casadi")


def _backend_module(backend: str):  # noqa: ANN202 - one of two modules
    if backend == "cvxpy":
        from . import cvxpy_backend

        return cvxpy_backend
    if backend == "casadi":
        from . import casadi_backend

        return casadi_backend
    raise OptionError("backend", "one of " + ", ".join(BACKENDS), backend)


def installed_solvers(backend: str) -> list[str]:
    """The installed solvers a backend can use (``cvxpy``: SOCP solvers; ``casadi``: NLP)."""
    return _backend_module(backend).installed_solvers()


def build(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
):  # noqa: ANN201 - CvxpyDesign or CasadiDesign
    """Build a backend's formulation of ``problem``; ``.solve(g=, omega_r=)`` re-solves it.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    backend : str
        ``cvxpy`` (SOCP) or ``casadi`` (NLP).
    solver : str, optional
        A solver of that backend (see :func:`installed_solvers`).
    options : mapping, optional
        Extra options passed to the solver.

    Returns
    -------
    CvxpyDesign or CasadiDesign
    """
    module = _backend_module(backend)
    cls = module.CvxpyDesign if backend == "cvxpy" else module.CasadiDesign
    return cls(problem, solver=solver, options=options)


def solve(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
) -> DesignResult:
    """Solve the design problem with one backend and solver.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    backend : str
        ``cvxpy`` (SOCP, default solver CLARABEL) or ``casadi`` (NLP, default
        solver ipopt).
    solver : str, optional
        A solver of that backend; an unknown or missing one is refused with
        the list of installed ones.
    options : mapping, optional
        Extra options passed to the solver.

    Returns
    -------
    DesignResult
    """
    return build(problem, backend, solver, options).solve()
