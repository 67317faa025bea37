"""Design of the learning filter L by convex optimisation (Section IV of the paper), m channels.

The problem (38) is one object, :class:`DesignProblem`, for one channel (an SOCP,
the paper's case) and for m channels (an SDP on the largest singular value); a
cvxpy conic program (:class:`CvxpyDesign`, or the SDP handed to Clarabel
directly) and a CasADi NLP (:class:`CasadiDesign`) are two ways to solve it, and
both return a :class:`DesignResult` with a certificate (a rigorous lower bound
from the multipliers). :func:`certify_dense` certifies a design on a dense grid
(100,000 frequencies) by a working-set method, :func:`design` runs the whole
pipeline from the model of a channel set, :func:`decentralised` is the
baseline of m one-channel designs, and :mod:`workbench.design.export` writes L,
Q, the model and P_wy for a real-time target and for checking the certificate.

Examples
--------
>>> from workbench.design import DesignProblem, DesignSettings, solve
>>> problem = DesignProblem.paper(DesignSettings(method="hinf-bounded"))  # doctest: +SKIP
>>> round(solve(problem).hinf, 3)  # doctest: +SKIP
0.869
"""

from __future__ import annotations

from .certify import DenseCertificate, ExchangeRules, certify_dense
from .decentralised import Decentralised, DenseFigures, decentralised
from .pipeline import Design, certify, design
from .problem import (
    METHODS,
    DesignProblem,
    DesignSettings,
    Evaluation,
    GridData,
    MatrixGridData,
    sigma_max,
)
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
    "ExchangeRules",
    "Evaluation",
    "GridData",
    "MatrixGridData",
    "Decentralised",
    "DenseFigures",
    "Design",
    "build",
    "certify",
    "certify_dense",
    "decentralised",
    "design",
    "installed_solvers",
    "sigma_max",
    "solve",
]
