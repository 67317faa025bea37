"""Solving the design problem: the two backends by name, their solvers, ``build`` and ``solve``.

The form is chosen by the problem's shape (:attr:`DesignProblem.scalar`): one
channel is the SOCP (cvxpy) or the NLP of :mod:`.casadi_backend`; m channels
the SDP (cvxpy; with Clarabel by default handed to it as one cone program,
:class:`~workbench.design.conic.ClarabelSdpDesign`, reported as backend
``clarabel``) or the NLP of :mod:`.casadi_matrix`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError
from .problem import DesignProblem
from .result import DesignResult

__all__ = ["BACKENDS", "build", "installed_solvers", "solve"]

#: The two ways to solve the design problem.
BACKENDS = ("cvxpy", "casadi")


def installed_solvers(backend: str, channels: int = 1) -> list[str]:
    """The installed solvers a backend can use (cvxpy: SOCP solvers, or SDP ones for m > 1;
    casadi: NLP solvers, ipopt alone for m > 1)."""
    if backend == "cvxpy":
        from . import cvxpy_backend

        found = cvxpy_backend.installed_solvers()
        return found if channels == 1 else [s for s in cvxpy_backend.SDP_SOLVERS if s in found]
    if backend == "casadi":
        from . import casadi_backend

        found = casadi_backend.installed_solvers()
        return found if channels == 1 else [s for s in found if s == "ipopt"]
    raise OptionError("backend", "one of " + ", ".join(BACKENDS), backend)


def build(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
    *,
    start: Any = None,
    direct: bool = True,
) -> Any:
    """Build a backend's formulation of ``problem``; ``.solve()`` solves it.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    backend : str
        ``cvxpy`` (SOCP, or SDP for m channels) or ``casadi`` (NLP).
    solver : str, optional
        A solver of that backend (see :func:`installed_solvers`).
    options : mapping, optional
        Extra options passed to the solver.
    start : numpy.ndarray or WarmStart, optional
        Taps to start the m-channel NLP from, or the previous working set's
        solved NLP (:attr:`CasadiMatrixDesign.warm
        <workbench.design.casadi_matrix.CasadiMatrixDesign.warm>`: its point and
        multipliers); ignored by the other forms.
    direct : bool
        Hand the m-channel SDP to Clarabel as one cone program (with Clarabel,
        the default): the same problem, without cvxpy's compilation.

    Returns
    -------
    CvxpyDesign, CasadiDesign, CvxpySdpDesign, ClarabelSdpDesign or CasadiMatrixDesign
        The one-channel formulations also re-solve for another g or omega_r
        (``.solve(g=, omega_r=)``).
    """
    if backend not in BACKENDS:
        raise OptionError("backend", "one of " + ", ".join(BACKENDS), backend)
    if problem.scalar:
        if backend == "cvxpy":
            from .cvxpy_backend import CvxpyDesign

            return CvxpyDesign(problem, solver=solver, options=options)
        from .casadi_backend import CasadiDesign

        return CasadiDesign(problem, solver=solver, options=options)
    if backend == "casadi":
        from .casadi_matrix import CasadiMatrixDesign, WarmStart

        if isinstance(start, WarmStart):
            return CasadiMatrixDesign(problem, solver, options, warm=start)
        y0 = None
        if start is not None:
            y0 = np.linalg.lstsq(problem.data.T, np.asarray(start, float).ravel(), rcond=None)[0]
        return CasadiMatrixDesign(problem, solver, options, y0=y0)
    if direct and (solver or defaults.DESIGN_CVXPY_SOLVER).upper() == "CLARABEL":
        from .conic import ClarabelSdpDesign

        return ClarabelSdpDesign(problem, options)
    from .cvxpy_backend import CvxpySdpDesign

    return CvxpySdpDesign(problem, solver, options)


def solve(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    options: Mapping[str, object] | None = None,
    *,
    start: np.ndarray | None = None,
    direct: bool = True,
) -> DesignResult:
    """Solve the design problem with one backend and solver.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    backend : str
        ``cvxpy`` (SOCP or SDP, default solver CLARABEL) or ``casadi`` (NLP,
        default solver ipopt).
    solver : str, optional
        A solver of that backend; an unknown or missing one is refused with
        the list of installed ones.
    options : mapping, optional
        Extra options passed to the solver.
    start, direct
        See :func:`build`.

    Returns
    -------
    DesignResult
    """
    return build(problem, backend, solver, options, start=start, direct=direct).solve()  # type: ignore[no-any-return]
