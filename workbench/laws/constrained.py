"""Constrained ILC: norm-optimal with the actuator limits as constraints, one QP per trial.

Trial k+1's input change ``delta = v_{k+1} - v_k`` solves

.. math::

    \\min_\\delta\\; w_e \\|e_k - G_y \\delta\\|^2 + w_\\Delta \\|\\delta\\|^2
        + w_v \\|v_k + \\delta\\|^2
    \\quad\\text{s.t.}\\quad u_{lo} + m \\le u_k + G_u \\delta \\le u_{hi} - m,

with ``u_k`` the heat flow the control law demanded in trial k (W), G_y and
G_u the closed loop's lifted maps from w to y and to u, and m a margin (W).
The QP is posed in the sparse state-space form (the closed loop's state of
every sample is a variable, linked by the dynamics as equalities), whose KKT
matrix is banded: Clarabel factors it in O(P n^3) per interior-point
iteration instead of the O(P^3) of the condensed dense QP. The constant part
(dynamics, costs) is assembled once; a trial changes only the vectors.

Convergence, as the QP guarantees it: when trial k's demanded heat flow lies
within the tightened limits, ``delta = 0`` is feasible, so the optimum has
``w_e ||e_{k+1}||^2 + w_v ||v_{k+1}||^2 + w_Delta ||delta||^2 <= w_e ||e_k||^2 +
w_v ||v_k||^2`` on the model: with ``w_v = 0`` the model's error never grows.
On the model a feasible trial's successor is feasible again (its predicted
heat flow is the QP's), so from the first trial inside the limits on, every
step has the guarantee. Checked when the law is built: the weights give a
Hessian ``w_e G^T G + (w_Delta + w_v) I`` whose condition number is at most
1e8 (as for norm-optimal); checked on every trial: whether the step started
feasible (:attr:`ConstrainedLaw.uncertified` lists the trials that did not:
the QP then pulls the demand back inside the limits first).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import scipy.sparse as sp

from ..core.errors import OptionError, RunFailure
from ._convergence import FORCE, Convergence, quadratic_checked
from ._model import TrialModel
from .base import LawContext, Param, check_params

__all__ = ["ConstrainedLaw"]


class ConstrainedLaw:
    """Norm-optimal ILC whose predicted heat flow stays within the actuator limits.

    Parameters
    ----------
    context : LawContext
        The inner loop (its design model), the trial length and the limits
        (at least one finite).
    params : mapping, optional
        ``weight_error`` (1/K^2, in (0, 1e6], default 1), ``weight_change``
        (1/K^2, in (0, 1e6], default 0.1), ``weight_input`` (1/K^2, in
        [0, 1e6], default 0), ``margin`` (W, in [0, 1e3], default 0: the
        limits tightened by it, for model error and noise), ``force`` (0 or
        1, default 0: refuse weights whose Hessian is too ill-conditioned; 1:
        warn and run).

    Attributes
    ----------
    convergence : Convergence
        The check of the weights (see the module notes).
    uncertified : list of int
        The updates (counted from 1, the first after the law was built: trial
        1's in a run from scratch) that started from a demanded heat flow
        outside the tightened limits, so without the monotone guarantee.

    Raises
    ------
    ConvergenceError
        The Hessian's condition number may exceed 1e8 and ``force`` is 0.
    """

    name = "constrained"
    needs = ("v", "e_measured", "u_demand")
    uses: tuple[str, ...] = ()
    PARAMS = {
        "weight_error": Param(1.0, 0.0, 1e6, "1/K^2", "weight w_e on the error", low_open=True),
        "weight_change": Param(
            0.1, 0.0, 1e6, "1/K^2", "weight w_Delta on the input change", low_open=True
        ),
        "weight_input": Param(0.0, 0.0, 1e6, "1/K^2", "weight w_v on the input"),
        "margin": Param(0.0, 0.0, 1e3, "W", "the limits tightened by this much"),
        "force": FORCE,
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        lo, hi = context.limits
        if not (math.isfinite(lo) or math.isfinite(hi)):
            raise OptionError("law", "given actuator limits (--u-min/--u-max)", self.name)
        m = float(self.params["margin"])
        if lo + m >= hi - m:
            raise OptionError("law_param margin", f"less than {(hi - lo) / 2:g} W", m)
        self.lo, self.hi = lo + m, hi - m
        self.model = TrialModel(context.loop, context.samples)
        self.convergence: Convergence = quadratic_checked(self.name, self.params, self.model.g_y)
        self.uncertified: list[int] = []
        self._updates = 0
        self._assemble()

    def _assemble(self) -> None:
        """The constant matrices of the sparse QP (Clarabel's P, A and cones)."""
        mdl, p = self.model, self.model.p
        n = mdl.a.shape[0]
        we = float(self.params["weight_error"])
        wd = float(self.params["weight_change"])
        wv = float(self.params["weight_input"])
        self.we, self.wv = we, wv
        # variables: delta (P m), then x_1 .. x_{P-1} (n each; x_0 = 0), then eta = G_y delta
        # (P m); m channels sample after sample (``v.ravel()`` of a (P, m) v)
        m = mdl.m
        nd, nx = p * m, (p - 1) * n
        self.nd, self.nx = nd, nx
        nvar = nd + nx + nd
        diag = np.r_[np.full(nd, 2.0 * (wd + wv)), np.zeros(nx), np.full(nd, 2.0 * we)]
        self.P = sp.diags(diag).tocsc()
        # dynamics x_{i+1} - A x_i - b delta_i = 0, i = 0 .. P-2
        a, b = sp.csr_matrix(mdl.a), sp.csr_matrix(mdl.b)
        shift = sp.eye(p - 1, k=-1, format="csr")  # x_i from x_{i+1}'s row
        dyn_x = sp.kron(sp.eye(p - 1), sp.eye(n)) - sp.kron(shift, a)
        dyn_d = -sp.kron(sp.eye(p - 1, p), b)
        dyn = sp.hstack([dyn_d, dyn_x, sp.csr_matrix((nx, nd))])
        # outputs: eta_i - c_y x_i - d_y delta_i = 0; u_i = c_u x_i + d_u delta_i
        pick = sp.eye(p, p - 1, k=-1, format="csr")  # sample i -> x_i (none for i = 0)
        if m == 1:
            cy, cu = sp.csr_matrix(mdl.c[[0]]), sp.csr_matrix(mdl.c[[1]])
            out_y = sp.hstack([-mdl.d[0] * sp.eye(p), -sp.kron(pick, cy), sp.eye(p)])
            out_u = sp.hstack([mdl.d[1] * sp.eye(p), sp.kron(pick, cu), sp.csr_matrix((p, p))])
        else:
            cy, cu = sp.csr_matrix(mdl.c[:m]), sp.csr_matrix(mdl.c[m:])
            dy, du = sp.csr_matrix(mdl.d[:m]), sp.csr_matrix(mdl.d[m:])
            out_y = sp.hstack([-sp.kron(sp.eye(p), dy), -sp.kron(pick, cy), sp.eye(nd)])
            out_u = sp.hstack([sp.kron(sp.eye(p), du), sp.kron(pick, cu), sp.csr_matrix((nd, nd))])
        # Clarabel: A x + s = b, s in cones: zero (dynamics, eta), nonnegative (limits)
        rows = [dyn, out_y]
        self._bounded = []
        if math.isfinite(self.hi):
            rows.append(out_u)
            self._bounded.append("hi")
        if math.isfinite(self.lo):
            rows.append(-out_u)
            self._bounded.append("lo")
        self.A = sp.vstack(rows, format="csc")
        self.nvar = nvar
        self.n_eq = nx + nd

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``v + delta`` with delta the QP's solution, K.

        Raises
        ------
        RunFailure
            The QP has no solution (the limits cannot be met with the trial's
            heat flow as the starting point) or the solver failed.
        """
        import clarabel  # type: ignore[import-untyped]

        v = np.asarray(signals["v"], float)
        e = np.asarray(signals["e_measured"], float)
        u = np.asarray(signals["u_demand"], float)
        self._updates += 1
        tol = 1e-6 * max(1.0, float(np.max(np.abs(u))))
        if np.any(u > self.hi + tol) or np.any(u < self.lo - tol):
            self.uncertified.append(self._updates)  # delta = 0 infeasible: no descent guarantee
        q = np.zeros(self.nvar)
        q[: self.nd] = 2.0 * self.wv * v.ravel()
        q[self.nd + self.nx :] = -2.0 * self.we * e.ravel()
        bvec = [np.zeros(self.n_eq)]
        for side in self._bounded:
            bvec.append(self.hi - u.ravel() if side == "hi" else u.ravel() - self.lo)
        b = np.concatenate(bvec)
        # a start beyond the limits is pulled back, not refused: b may be negative
        cones = [clarabel.ZeroConeT(self.n_eq), clarabel.NonnegativeConeT(b.size - self.n_eq)]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        solver = clarabel.DefaultSolver(self.P, q, self.A, b, cones, settings)
        sol = solver.solve()
        if str(sol.status) not in ("Solved", "AlmostSolved"):
            raise RunFailure(f"constrained ILC: the QP of the next trial failed ({sol.status})")
        delta = np.asarray(sol.x[: self.nd], float).reshape(v.shape)
        return v + delta

    def describe(self) -> dict[str, object]:
        """Name, parameters, the limits the QP enforces (W) and the convergence check."""
        return {
            "name": self.name,
            "params": dict(self.params),
            "limits": [self.lo, self.hi],
            "convergence": self.convergence.as_dict(),
        }
