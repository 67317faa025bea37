"""The design (38) made robust to an additive uncertainty of P_wy, as an SOCP.

Given an estimate ``P_hat`` of P_wy and a bound ``W(w) >= 0`` with
``|P(e^{jw}) - P_hat(e^{jw})| <= W(w)``, the worst case of the ILC
convergence factor over that set is exact and convex in L::

    sup_{|Delta| <= W} |Q (1 - (P_hat + Delta) L)| = |Q (1 - P_hat L)| + |Q| W |L|

(the sup is attained with the phase of Delta aligned against ``1 - P_hat L``).
The robust counterpart of (38) on the grid ``w_i`` is therefore::

    minimize    gamma + |Q(w_r)(1 - P_hat(w_r) L(w_r))| + |Q(w_r)| W(w_r) |L(w_r)|
    subject to  |Q(w_i)(1 - P_hat(w_i) L(w_i))| + |Q(w_i)| W(w_i) t_i <= gamma <= gamma_max,
                |L(w_i)| <= t_i <= g,

a second-order cone program in the taps of L (with the epigraph variables
``t_i``); the design is accepted when ``gamma < gamma_max`` (1: (29) holds
for every plant of the set). With ``W = 0`` it is the nominal design (iii) of
:mod:`workbench.design`. It is posed on the grid matrices of a
:class:`~workbench.design.DesignProblem` built on ``P_hat`` (its
well-conditioned coordinates ``y``, its Q-filter, grid and bound g), so the
two share every convention; only the cone constraints differ.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..control.learning import LearningFilter

__all__ = ["RobustDesign", "robust_design", "worst_case"]


@dataclass(frozen=True)
class RobustDesign:
    """A learning filter robust to ``|P - P_hat| <= W`` and what it guarantees.

    Parameters
    ----------
    learning : LearningFilter
        The taps of L.
    gamma : float
        ``max_i |Q|(|1 - P_hat L| + W |L|)`` on the design grid, measured (1).
    status : str
        The solver's status.
    seconds : float
        Time of the solve, s.
    """

    learning: LearningFilter
    gamma: float
    status: str
    seconds: float


def worst_case(q: np.ndarray, p_hat: np.ndarray, radius: np.ndarray, lw: np.ndarray) -> np.ndarray:
    """``|Q|(|1 - P_hat L| + W |L|)``: the worst convergence factor over the uncertainty set."""
    return np.abs(q) * (np.abs(1.0 - p_hat * lw) + radius * np.abs(lw))


def robust_design(problem, radius: np.ndarray, radius_r: float, solver: str = "CLARABEL"):  # noqa: ANN001, ANN201
    """Solve the robust (38) on ``problem``'s grid for the uncertainty radius ``radius``.

    Parameters
    ----------
    problem : DesignProblem
        The design problem on the estimate ``P_hat`` (its grid, Q, g, taps, gamma_max).
    radius : numpy.ndarray
        ``W(w_i) >= 0`` on ``problem.omega``.
    radius_r : float
        ``W(w_r)`` at the frequency of the convergence term.
    solver : str
        A cvxpy SOCP solver.

    Returns
    -------
    RobustDesign or None
        None when the solver returns no point: with ``gamma_max = 1`` the problem is
        feasible (L = 0), but with a W above ``|P_hat|`` where ``Q = 1`` (at
        ``w = 0``) the feasible set has no interior and a solver may give up.
    """
    import cvxpy as cp

    d = problem.data
    st = problem.settings
    radius = np.asarray(radius, float).reshape(-1)
    if radius.shape != problem.omega.shape or np.any(~np.isfinite(radius)) or radius.min() < 0:
        raise ValueError("radius: W >= 0 (finite) at every grid frequency")
    k = problem.omega.size
    qw = np.abs(problem.Q) * radius
    y = cp.Variable(d.n, name="y")
    gamma = cp.Variable(name="gamma")
    t = cp.Variable(k, name="t")
    resid = cp.vstack([d.b[0] - d.A[0] @ y, d.b[1] - d.A[1] @ y])
    filt = cp.vstack([d.F[0] @ y, d.F[1] @ y])
    constraints = [
        cp.SOC(t, filt, axis=0),  # |L(w_i)| <= t_i
        t <= st.g,
        cp.SOC(gamma - cp.multiply(qw, t), resid, axis=0),
        gamma <= st.gamma_max,
    ]
    cost = gamma
    if st.convergence_term:
        b_r, a_r = problem.convergence_data()
        w_r = st.omega_r
        f_r = problem.basis(np.array([w_r]))[0] @ d.T
        t_r = cp.Variable(name="t_r")
        c_r = cp.Variable(name="c_r")
        qw_r = abs(problem.q_at(w_r)) * float(radius_r)
        constraints += [
            cp.SOC(t_r, cp.hstack([f_r.real @ y, f_r.imag @ y])),
            cp.SOC(c_r - qw_r * t_r, b_r - a_r @ y),
        ]
        cost = cost + c_r
    prob = cp.Problem(cp.Minimize(cost), constraints)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
        status = str(prob.status)
    except cp.error.SolverError as exc:
        status = f"solver_error: {exc}".splitlines()[0]
    seconds = time.perf_counter() - start
    if y.value is None:
        return None
    learning = LearningFilter(d.T @ y.value)
    lw = learning.response(problem.omega)
    measured = float(np.max(worst_case(problem.Q, problem.P, radius, lw)))
    return RobustDesign(learning, measured, status, seconds)
