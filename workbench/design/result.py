"""The one result type of the design backends."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..learning import LearningFilter

if TYPE_CHECKING:
    from .problem import DesignProblem

__all__ = ["DesignResult", "SolveReport", "JSON_KEYS"]

#: Keys of :meth:`DesignResult.as_dict` (the ``workbench design --json`` contract).
JSON_KEYS = (
    "method",
    "backend",
    "solver",
    "status",
    "l",
    "hinf",
    "max_abs_L",
    "convergence_at_omega_r",
    "objective",
    "iterations",
    "solve_seconds",
    "dual_bound",
)


@dataclass(frozen=True)
class SolveReport:
    """What a backend knows of one solver call, before the solution is measured.

    Parameters
    ----------
    method, backend, solver, status : str
        As in :class:`DesignResult`.
    success, infeasible : bool
        Whether the solver reports a solution, or an infeasible problem.
    iterations : int or None
        Solver iterations.
    solve_seconds : float
        Wall time of the call, in s.
    """

    method: str
    backend: str
    solver: str
    status: str
    success: bool
    infeasible: bool
    iterations: int | None
    solve_seconds: float


@dataclass(frozen=True)
class DesignResult:
    """A solved (or failed) design problem (38), the same for every backend.

    Metrics are measured again on the problem's grid from the taps ``l``, not
    taken from the solver. When the solver found no solution (``success`` is
    False) ``l`` and the metrics are None.

    Parameters
    ----------
    method : str
        ``hinf``, ``hinf-bounded`` or ``proposed``.
    backend : str
        ``cvxpy`` or ``casadi``.
    solver : str
        The solver as the backend names it (``CLARABEL``, ``ipopt``).
    status : str
        The solver's own status (``optimal``, ``infeasible``, ``Solve_Succeeded``,
        ``Infeasible_Problem_Detected``, ...).
    success : bool
        Whether the solver reports a solution.
    infeasible : bool
        Whether the solver reports the problem infeasible.
    l : numpy.ndarray or None
        Taps ``l_1 .. l_s`` of L (27).
    hinf : float or None
        ``max |Q (1 - P_wy L)|`` over the grid.
    max_abs_L : float or None
        ``max |L|`` over the grid.
    convergence_at_omega_r : float or None
        ``|Q (1 - P_wy L)|`` at ``omega_r``.
    objective : float or None
        The solver's optimal value of the cost of (38).
    iterations : int or None
        Solver iterations.
    solve_seconds : float
        Wall time of the solve call, in s (for a re-solve: of that re-solve).
    dual_bound : float or None
        A rigorous lower bound on the optimum (the certificate), or None.
    violation : float or None
        Largest violation of a constraint of (38) on the grid.
    g, omega_r : float
        The bound on ``|L|`` and the frequency of the convergence term
        (rad/sample) the problem was solved for.
    """

    method: str
    backend: str
    solver: str
    status: str
    success: bool
    infeasible: bool
    l: np.ndarray | None  # noqa: E741 - the paper's name, and the JSON key
    hinf: float | None
    max_abs_L: float | None
    convergence_at_omega_r: float | None
    objective: float | None
    iterations: int | None
    solve_seconds: float
    dual_bound: float | None
    violation: float | None
    g: float
    omega_r: float

    @classmethod
    def assemble(
        cls,
        problem: DesignProblem,
        report: SolveReport,
        g: float,
        omega_r: float,
        coefficients: np.ndarray | None = None,
        gamma: float | None = None,
        objective: float | None = None,
        dual_bound: float | None = None,
    ) -> DesignResult:
        """The result of a solver call, its taps measured on the problem's grid.

        Parameters
        ----------
        problem : DesignProblem
            The problem solved.
        report : SolveReport
            The solver call.
        g, omega_r : float
            The values solved for.
        coefficients : numpy.ndarray, optional
            The taps found (ignored unless ``report.success``).
        gamma, objective, dual_bound : float, optional
            The solver's gamma, optimal value and certificate.

        Returns
        -------
        DesignResult
        """
        fields = {**vars(report), "g": g, "omega_r": omega_r}
        if not report.success or coefficients is None:
            fields["success"] = False
            none = dict.fromkeys(
                ("l", "hinf", "max_abs_L", "convergence_at_omega_r", "objective", "violation")
            )
            return cls(dual_bound=None, **none, **fields)
        ev = problem.evaluate(coefficients, gamma=gamma, g=g, omega_r=omega_r)
        return cls(
            l=np.asarray(coefficients, float),
            hinf=ev.hinf,
            max_abs_L=ev.max_abs_L,
            convergence_at_omega_r=ev.convergence_at_omega_r,
            objective=objective,
            dual_bound=dual_bound,
            violation=ev.violation,
            **fields,
        )

    @property
    def learning_filter(self) -> LearningFilter:
        """The designed L as a :class:`~workbench.learning.LearningFilter`."""
        if self.l is None:
            raise ValueError(f"no learning filter: the solver reported {self.status!r}")
        return LearningFilter(self.l)

    @property
    def gap(self) -> float | None:
        """``objective - dual_bound``: how far from the true optimum, at most."""
        if self.objective is None or self.dual_bound is None:
            return None
        return self.objective - self.dual_bound

    def as_dict(self) -> dict[str, object]:
        """The result under :data:`JSON_KEYS` (lists and floats, None as null)."""
        out = {key: getattr(self, key) for key in JSON_KEYS}
        if self.l is not None:
            out["l"] = np.asarray(self.l).tolist()
        return out
