"""The certificates of a design: rigorous lower bounds on the optimum of (38) by weak duality.

A solver's multipliers are feasible for the dual problem only to its
tolerance; each function here restores dual feasibility exactly (a least-norm
correction of the multipliers of the residuals, well conditioned in the
coordinates ``y``), so that the dual objective it returns is a lower bound on
the optimum up to rounding, whichever backend and solver produced the
multipliers. :func:`socp_bound` is that of the one-channel SOCP, :func:`sdp_bound`
that of the m-channel SDP; :meth:`workbench.design.problem.DesignProblem.dual_bound`
chooses by the problem's form (``problem`` is that object).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["socp_bound", "sdp_bound", "embed"]


def embed(M: np.ndarray) -> np.ndarray:
    """Real embedding ``[[X, -Y], [Y, X]]`` of complex ``M = X + jY`` along the last two axes.

    A Hermitian matrix is positive semidefinite if and only if its embedding is,
    and the embedding of a product is the product of the embeddings.
    """
    X, Y = M.real, M.imag
    top = np.concatenate([X, -Y], axis=-1)
    bottom = np.concatenate([Y, X], axis=-1)
    return np.concatenate([top, bottom], axis=-2)


def socp_bound(
    problem: Any,
    z: np.ndarray,
    w: np.ndarray | None = None,
    z_r: np.ndarray | None = None,
    g: float | None = None,
    omega_r: float | None = None,
) -> float:
    """A lower bound on the optimum of (38) from approximate multipliers.

    The Lagrangian of the problem in ``y`` with multipliers ``z_i`` of the
    residuals ``b_i - A_i y``, ``w_i`` of ``F_i y`` and ``z_r`` of the
    convergence residual gives, by weak duality, the bound::

        sum_i z_i^T b_i + z_r^T b_r - g sum_i |w_i| - kappa gamma_max,
        kappa = max(0, sum_i |z_i| - 1),

    for every ``z, w, z_r`` with ``|z_r| <= 1`` and
    ``sum_i A_i^T z_i + A_r^T z_r = sum_i F_i^T w_i``. The multipliers a
    solver returns satisfy the last condition only to its tolerance; it is
    restored exactly by the least-norm correction of ``z`` (the columns of
    ``A`` are well conditioned in ``y``), so the bound is rigorous up to
    rounding.

    Parameters
    ----------
    z : numpy.ndarray
        ``(2, K)`` multipliers of the H-infinity constraints.
    w : numpy.ndarray, optional
        ``(2, K)`` multipliers of ``|L| <= g`` (bounded methods), zero on the rows
        that do not carry it (``F_i = 0`` there: zero is their optimal multiplier).
    z_r : numpy.ndarray, optional
        ``(2,)`` multiplier of the convergence term (``proposed``).
    g, omega_r : float, optional
        The values the problem was solved for (default: the settings').

    Returns
    -------
    float
        The lower bound.
    """
    d = problem.scalar_data
    g, omega_r = problem.values(g, omega_r)
    z = np.array(z, dtype=float).reshape(2, -1)
    bounded = problem.settings.bounded and w is not None
    w = np.asarray(w, dtype=float).reshape(2, -1) if bounded else np.zeros_like(z)
    bound = 0.0
    rho = -np.einsum("ck,cks->s", z, d.A) + np.einsum("ck,cks->s", w, d.F)
    if problem.settings.convergence_term and z_r is not None:
        b_r, a_r = problem.convergence_data(omega_r)
        z_r = np.asarray(z_r, dtype=float).reshape(2)
        norm = float(np.linalg.norm(z_r))
        if norm > 1.0:
            z_r = z_r / norm
        rho -= a_r.T @ z_r
        bound += float(z_r @ b_r)
    # least-norm correction of (z, w) with sum_i A_i^T dz_i - F_i^T dw_i = rho; the stack
    # [A; F] is well conditioned in y (A alone is not when |L| <= g is a constraint)
    blocks = [d.A.reshape(-1, d.n)] + ([-d.F.reshape(-1, d.n)] if bounded else [])
    m = np.vstack(blocks)
    delta = m @ np.linalg.lstsq(m.T @ m, rho, rcond=None)[0]
    z = z + delta[: z.size].reshape(2, -1)
    if bounded:
        w = w + delta[z.size :].reshape(2, -1)
        bound -= g * float(np.linalg.norm(w, axis=0).sum())
    kappa = max(0.0, float(np.linalg.norm(z, axis=0).sum()) - 1.0)
    bound += float(np.sum(z * d.b)) - kappa * problem.settings.gamma_max
    return bound


def sdp_bound(
    problem: Any,
    z: np.ndarray,
    w: np.ndarray | None = None,
    z_r: np.ndarray | None = None,
    g: float | None = None,
    omega_r: float | None = None,
) -> float:
    """A rigorous lower bound on the optimum from approximate LMI multipliers.

    The semidefinite form poses, at every grid frequency, ``M_i = [[gamma I,
    E_i], [E_i^T, gamma I]] >= 0`` with ``E_i`` the real embedding of
    ``Q (I - P L)`` (``2m x 2m``), ``[[g I, L_i], [L_i^T, g I]] >= 0`` and
    ``[[t I, E_r], [E_r^T, t I]] >= 0``. For multipliers ``Z_i, W_i, Z_r >= 0``
    whose off-diagonal blocks ``Z_i12`` make the Lagrangian independent of
    y, weak duality gives::

        -2 sum_i <Z_i12, B_i> - 2 <Z_r12, B_r> - g sum_i tr W_i
        - gamma_max max(0, sum_i tr Z_i - 1),

    with ``tr Z_r <= 1`` and ``B_i`` the embedding of ``Q_i I``. A solver's
    multipliers satisfy the y-condition only to its tolerance: it is
    restored exactly by a least-norm correction of the off-diagonal blocks
    (well conditioned in y), and positive semidefiniteness by adding
    ``mu_i I`` (the off-diagonal maps have no trace, so the correction
    stays exact), whose cost the bound pays.

    Parameters
    ----------
    z : numpy.ndarray
        ``(K, 4m, 4m)`` multipliers of the error LMIs.
    w : numpy.ndarray, optional
        ``(K, 4m, 4m)`` multipliers of the bound on L (bounded methods), zero on the
        rows that do not carry it (as for :func:`socp_bound`; the backends pose it
        only on ``problem.bound_index`` and spread their multipliers by
        ``problem.bound_multipliers``).
    z_r : numpy.ndarray, optional
        ``(4m, 4m)`` multiplier of the convergence term (``proposed``).
    g, omega_r : float, optional
        The values solved for.

    Returns
    -------
    float
    """
    st, d, m = problem.settings, problem.matrix_data, problem.m
    g, omega_r = problem.values(g, omega_r)
    Z, W, Z_r = z, w, z_r
    h = 2 * m
    Ae = embed(np.moveaxis(d.A, -1, 1))  # (K, r, 2m, 2m)
    Fe = embed(np.moveaxis(d.F, -1, 1))
    Z = 0.5 * (Z + np.swapaxes(Z, -1, -2))
    z12 = Z[:, :h, h:]
    Wb = W if st.bounded and W is not None else None
    w12 = (0.5 * (Wb + np.swapaxes(Wb, -1, -2)))[:, :h, h:] if Wb is not None else None
    bound = 0.0
    # y-condition: 2 sum <Z12, Ae_r> + 2 <Zr12, Ar_r> - 2 sum <W12, Fe_r> = 0
    rho = -2 * np.einsum("kab,krab->r", z12, Ae)
    if st.convergence_term and Z_r is not None:
        B_r, A_r = problem.convergence_data(omega_r)
        Zr = 0.5 * (Z_r + Z_r.T)
        lo = np.linalg.eigvalsh(Zr)[0]
        if lo < 0:
            Zr = Zr - lo * np.eye(Zr.shape[0])
        tr = float(np.trace(Zr))
        if tr > 1.0:
            Zr = Zr / tr
        zr12 = Zr[:h, h:]
        Are = embed(np.moveaxis(A_r, -1, 0))
        rho -= 2 * np.einsum("ab,rab->r", zr12, Are)
        bound -= 2 * float(np.sum(zr12 * embed(B_r)))
    if w12 is not None:
        rho += 2 * np.einsum("kab,krab->r", w12, Fe)
    # least-norm correction of the off-diagonal blocks (their entries as one vector)
    r = d.n
    cols = [2 * Ae.transpose(1, 0, 2, 3).reshape(r, -1)]
    if Wb is not None:
        cols.append(-2 * Fe.transpose(1, 0, 2, 3).reshape(r, -1))
    mat = np.hstack(cols)  # (r, entries): rho = mat @ delta
    delta = mat.T @ np.linalg.lstsq(mat @ mat.T, rho, rcond=None)[0]
    K = Z.shape[0]
    dz = delta[: K * h * h].reshape(K, h, h)
    Z = Z.copy()
    Z[:, :h, h:] += dz
    Z[:, h:, :h] += np.swapaxes(dz, -1, -2)
    lo = np.minimum(np.linalg.eigvalsh(Z)[:, 0], 0.0)
    trace_z = float(np.trace(Z, axis1=1, axis2=2).sum() - 2 * h * lo.sum())
    B = embed(problem.Q[:, None, None] * np.eye(m))
    bound -= 2 * float(np.sum(Z[:, :h, h:] * B))
    if Wb is not None:
        W = 0.5 * (Wb + np.swapaxes(Wb, -1, -2))
        dw = delta[K * h * h :].reshape(K, h, h)
        W[:, :h, h:] += dw
        W[:, h:, :h] += np.swapaxes(dw, -1, -2)
        low = np.minimum(np.linalg.eigvalsh(W)[:, 0], 0.0)
        trace_w = float(np.trace(W, axis1=1, axis2=2).sum() - 2 * h * low.sum())
        bound -= g * trace_w
    bound -= st.gamma_max * max(0.0, trace_z - 1.0)
    return bound
