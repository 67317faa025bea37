"""The one result type of the design backends, for one channel and for m channels."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.learning import LearningFilter
from ..core import defaults

if TYPE_CHECKING:
    from .hinfnorm import ExactNorm
    from .problem import DesignProblem

__all__ = ["DesignResult", "SolveReport", "Verification", "JSON_KEYS", "MATRIX_KEYS", "verify"]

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
    "verified",
    "hinf_exact",
)
#: Keys :meth:`DesignResult.as_dict` adds for a result in the m-channel form.
MATRIX_KEYS = ("channels", "powers", "spectral_radius", "violation", "grid")


@dataclass(frozen=True)
class Verification:
    """The one success rule of every backend and solver, applied to the taps found.

    The objective and every constraint of (38) are measured again on the
    problem's grid from the taps alone (gamma is the measured H-infinity norm):
    a result is a success only when the largest violation and the distance of
    the objective from the certificate (the rigorous lower bound of
    :meth:`DesignProblem.dual_bound`) are both within ``tolerance``, whatever
    status the solver gave. A solver that stopped early (an iteration cap, an
    inaccurate status) thus fails, and one that reports a failure but returns
    a point that passes is a success (its status is kept).

    Parameters
    ----------
    objective : float or None
        The cost of (38) measured from the taps: ``hinf`` plus, for design
        (iii), ``|Q (1 - P_wy L)|`` at ``omega_r``.
    solver_objective : float or None
        The solver's own optimal value, for comparison.
    dual_bound : float or None
        The certificate (a lower bound on the optimum).
    gap : float or None
        ``objective - dual_bound``.
    violation : float or None
        Largest violation of a constraint of (38) by the taps on the grid:
        ``hinf - gamma_max`` and ``(max |L| - g) / max(g, 1)`` (bounded
        designs), 0 if none is violated.
    tolerance : float
        Largest violation and largest ``|gap| / max(1, objective)`` of a success.
    passed : bool
        Whether both are within the tolerance.
    reason : str
        Why it did not pass (empty if it did).
    """

    objective: float | None
    solver_objective: float | None
    dual_bound: float | None
    gap: float | None
    violation: float | None
    tolerance: float
    passed: bool
    reason: str

    @classmethod
    def failed(cls, reason: str, solver_objective: float | None = None) -> Verification:
        """A result without taps to verify."""
        tol = defaults.DESIGN_VERIFY_TOL
        return cls(None, solver_objective, None, None, None, tol, False, reason)

    def as_dict(self) -> dict[str, object]:
        """The fields as plain values (the ``verified`` object of ``design --json``)."""
        return dict(vars(self))


@dataclass(frozen=True)
class SolveReport:
    """What a backend knows of one solver call, before the solution is measured.

    Parameters
    ----------
    method, backend, solver, status : str
        As in :class:`DesignResult`.
    success : bool
        Whether the solver returned a point (taps) to verify.
    infeasible : bool
        Whether the solver reports an infeasible problem.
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
    """A solved (or failed) design problem (38), the same for every backend and every m.

    Metrics are measured again on the problem's grid from the taps ``l``, not
    taken from the solver. When the solver found no point ``l`` and the metrics
    are None. For m channels every ``|.|`` is the largest singular value.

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
        Whether the taps passed :class:`Verification` (not the solver's word).
    infeasible : bool
        Whether the solver reports the problem infeasible.
    l : numpy.ndarray or None
        Taps of L: ``l_1 .. l_s`` of (27) for a one-channel problem (SOCP form),
        ``(len(powers), m, m)`` matrices otherwise (``l[k]`` that of ``q^powers[k]``).
    hinf : float or None
        ``max sigma_max(Q (I - P_wy L))`` over the grid.
    max_abs_L : float or None
        ``max sigma_max(L)`` over the grid.
    convergence_at_omega_r : float or None
        ``sigma_max(Q (I - P_wy L))`` at ``omega_r``.
    objective : float or None
        The cost of (38) measured from the taps (the solver's own value is in
        ``verified.solver_objective``).
    iterations : int or None
        Solver iterations.
    solve_seconds : float
        Wall time of the solve call, in s (for a re-solve: of that re-solve).
    dual_bound : float or None
        A rigorous lower bound on the optimum (the certificate), or None.
    violation : float or None
        Largest violation of a constraint of (38) on the grid (as in
        :class:`Verification`).
    g, omega_r : float
        The bound on ``|L|`` and the frequency of the convergence term
        (rad/sample) the problem was solved for.
    verified : Verification
        The success rule applied to the taps.
    spectral_radius : float or None
        Largest spectral radius of ``Q (I - P_wy L)`` over the grid (``hinf`` for
        one channel).
    channels : int
        m.
    powers : tuple of int
        The powers of q of the taps.
    grid : int
        Number of grid frequencies.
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
    verified: Verification = field(default_factory=lambda: Verification.failed("not verified"))
    spectral_radius: float | None = None
    channels: int = 1
    powers: tuple[int, ...] = ()
    grid: int = 0
    _problem: DesignProblem | None = field(default=None, repr=False, compare=False)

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
            The taps found, whatever the solver's status (ignored when the
            solver reports the problem infeasible); they are verified here.
        gamma : float, optional
            The solver's gamma (not used: gamma is measured from the taps).
        objective, dual_bound : float, optional
            The solver's optimal value and the certificate.

        Returns
        -------
        DesignResult
        """
        fields: dict[str, Any] = {**vars(report), "g": g, "omega_r": omega_r}
        fields.update(
            channels=problem.m,
            powers=tuple(int(k) for k in problem.powers),
            grid=int(problem.omega.size),
        )
        none: dict[str, Any] = dict.fromkeys(
            ("l", "hinf", "max_abs_L", "convergence_at_omega_r", "objective", "violation")
        )
        if coefficients is None or report.infeasible:
            why = f"the solver reports {report.status!r} and no point"
            verified = Verification.failed(why, objective)
            fields["success"] = False
            return cls(dual_bound=None, verified=verified, **none, **fields)
        taps = np.asarray(coefficients, float)
        if not np.all(np.isfinite(taps)):
            verified = Verification.failed("the solver's taps are not finite", objective)
            fields["success"] = False
            return cls(dual_bound=None, verified=verified, **none, **fields)
        taps = problem.taps_array(taps)
        ev = problem.evaluate(taps, g=g, omega_r=omega_r)
        verified = verify(problem, ev, g, objective, dual_bound)
        fields["success"] = verified.passed
        return cls(
            l=taps,
            hinf=ev.hinf,
            max_abs_L=ev.max_abs_L,
            convergence_at_omega_r=ev.convergence_at_omega_r,
            objective=verified.objective,
            dual_bound=dual_bound,
            violation=verified.violation,
            verified=verified,
            spectral_radius=ev.spectral_radius,
            _problem=problem,
            **fields,
        )

    @cached_property
    def exact(self) -> ExactNorm | None:
        """The H-infinity norm over all frequencies of the taps (computed when first asked).

        None without taps, or for a problem without a state-space P_wy
        (:attr:`DesignProblem.pwy_ss`).
        """
        if self.l is None or self._problem is None:
            return None
        return self._problem.hinf_exact(self.l)

    @property
    def hinf_exact(self) -> float | None:
        """``sup sigma_max(Q (I - P_wy L))`` over all frequencies (>= ``hinf``), or None."""
        exact = self.exact
        return None if exact is None else exact.value

    @property
    def learning_filter(self) -> LearningFilter:
        """The designed L as a :class:`~workbench.control.learning.LearningFilter`."""
        if self.l is None:
            raise ValueError(f"no learning filter: the solver reported {self.status!r}")
        if np.ndim(self.l) == 1:
            return LearningFilter(self.l)
        return LearningFilter(self.l, self.powers)

    @property
    def gap(self) -> float | None:
        """``objective - dual_bound``: how far from the true optimum, at most."""
        if self.objective is None or self.dual_bound is None:
            return None
        return self.objective - self.dual_bound

    def as_dict(self) -> dict[str, object]:
        """The result under :data:`JSON_KEYS`, then :data:`MATRIX_KEYS` for the m-channel
        form (lists and floats, None as null)."""
        matrix = self.channels > 1 or (self.l is not None and np.ndim(self.l) == 3)
        out = {key: getattr(self, key) for key in JSON_KEYS + (MATRIX_KEYS if matrix else ())}
        if self.l is not None:
            out["l"] = np.asarray(self.l).tolist()
        out["verified"] = self.verified.as_dict()
        if matrix:
            out["powers"] = list(self.powers)
        return out


def verify(
    problem: DesignProblem,
    ev: object,
    g: float,
    solver_objective: float | None,
    dual_bound: float | None,
) -> Verification:
    """The success rule (see :class:`Verification`) for taps measured as ``ev``."""
    st = problem.settings
    tol = defaults.DESIGN_VERIFY_TOL
    hinf, max_l = float(ev.hinf), float(ev.max_abs_L)  # type: ignore[attr-defined]
    conv = float(ev.convergence_at_omega_r)  # type: ignore[attr-defined]
    objective = hinf + st.convergence_weight * conv
    parts = [0.0, hinf - st.gamma_max]
    if st.bounded:
        parts.append((max_l - g) / max(g, 1.0))
    violation = max(parts)
    gap = None if dual_bound is None else objective - float(dual_bound)
    reasons = []
    if violation > tol:
        reasons.append(f"a constraint of (38) is violated by {violation:.2e}")
    if gap is None:
        reasons.append("no certificate (dual bound) to check the objective against")
    elif abs(gap) > tol * max(1.0, abs(objective)):
        reasons.append(f"the objective is {gap:.2e} from the certificate")
    return Verification(
        objective=objective,
        solver_objective=None if solver_objective is None else float(solver_objective),
        dual_bound=None if dual_bound is None else float(dual_bound),
        gap=gap,
        violation=violation,
        tolerance=tol,
        passed=not reasons,
        reason="; ".join(reasons) + (f" (tolerance {tol:g})" if reasons else ""),
    )
