"""Design of the learning filter L by convex optimisation (Section IV of the paper).

The problem (38) is one object, :class:`DesignProblem`; a cvxpy SOCP
(:class:`CvxpyDesign`) and a CasADi NLP (:class:`CasadiDesign`) are two ways to
solve it, and both return a :class:`DesignResult` with a certificate (a
rigorous lower bound from the multipliers). :func:`certify_dense` certifies a
design on a dense grid (100,000 frequencies) by a working-set method, and
:mod:`workbench.design.export` writes L and Q for a real-time target.

Examples
--------
>>> from workbench.design import DesignProblem, DesignSettings, solve
>>> problem = DesignProblem.paper(DesignSettings(method="hinf-bounded"))  # doctest: +SKIP
>>> round(solve(problem).hinf, 3)  # doctest: +SKIP
0.869
"""

from __future__ import annotations

from .certify import DenseCertificate, certify_dense
from .problem import METHODS, DesignProblem, DesignSettings, Evaluation, GridData
from .result import JSON_KEYS, DesignResult
from .solve import BACKENDS, build, installed_solvers, solve

__all__ = [
    "BACKENDS",
    "METHODS",
    "JSON_KEYS",
    "DesignProblem",
    "DesignSettings",
    "DesignResult",
    "DenseCertificate",
    "Evaluation",
    "GridData",
    "build",
    "certify_dense",
    "installed_solvers",
    "solve",
]
