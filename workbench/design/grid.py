"""The grid matrices of problem (38) in the well-conditioned coordinates ``y``, both forms.

One channel (the SOCP, :class:`GridData`): the real and imaginary parts of
``Q P phi`` and ``phi`` scaled by one SVD. m channels (the SDP,
:class:`MatrixGridData`): the complex maps from the taps to ``Q P L`` and ``L``,
scaled by one SVD per column of L (see :mod:`workbench.design.problem`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["GridData", "MatrixGridData", "matrix_data", "matrix_maps", "scalar_data", "sigma_max"]


def sigma_max(M: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix of a stack ``(K, p, m)``."""
    if M.shape[-1] == 1:
        return np.abs(M[:, 0, 0])
    return np.sqrt(np.maximum(np.linalg.eigvalsh(np.conj(np.swapaxes(M, -1, -2)) @ M)[:, -1], 0))


@dataclass(frozen=True)
class GridData:
    """The one-channel problem in the well-conditioned coordinates ``y`` (``l = T y``).

    Per grid point i the residual ``b_i - A_i y`` (a real/imaginary pair) is
    ``Q (1 - P L)`` and ``F_i y`` is L.

    Parameters
    ----------
    T : numpy.ndarray
        ``(s, r)`` change of variables, ``l = T y``; r = s unless the grid is
        too coarse to tell all taps apart.
    b : numpy.ndarray
        ``(2, K)``: ``Q(w_i)`` and 0.
    A : numpy.ndarray
        ``(2, K, r)``: real and imaginary parts of ``Q P phi^T T``.
    F : numpy.ndarray
        ``(2, K, r)``: real and imaginary parts of ``phi^T T``.
    """

    T: np.ndarray
    b: np.ndarray
    A: np.ndarray
    F: np.ndarray

    @property
    def n(self) -> int:
        """Number r of free coordinates ``y``."""
        return int(self.T.shape[1])


@dataclass(frozen=True)
class MatrixGridData:
    """The m-channel problem in the coordinates ``y`` (``x = T y``, x the taps as a vector).

    Parameters
    ----------
    T : numpy.ndarray
        ``(n_x, r)``, ``n_x = len(powers) m^2``; ``x.reshape(len(powers), m, m)`` are the L_k.
    A : numpy.ndarray
        ``(K, m, m, r)`` complex: ``Q (I - P L) = Q I - A y`` at each grid frequency.
    F : numpy.ndarray
        ``(K, m, m, r)`` complex: ``L = F y``.
    """

    T: np.ndarray
    A: np.ndarray
    F: np.ndarray

    @property
    def n(self) -> int:
        """Number r of free coordinates."""
        return int(self.T.shape[1])


def scalar_data(
    phi: np.ndarray, Q: np.ndarray, P: np.ndarray, settings: Any, bound: np.ndarray | None = None
) -> GridData:
    """:class:`GridData` of one channel from the basis ``phi`` (K, s), Q and P on the grid.

    ``bound`` (K booleans, default all) marks the rows that carry ``|L| <= g``; ``F`` is
    zero on the others (rows of one frequency stacked for several plants carry it once).
    """
    a = (Q * P)[:, None] * phi
    a_st = np.vstack([a.real, a.imag])
    f_st = np.vstack([phi.real, phi.imag])
    on = np.ones(Q.size, bool) if bound is None else np.asarray(bound, bool)
    f_on = np.vstack([phi.real[on], phi.imag[on]])
    stack = np.vstack([a_st, f_on / settings.g]) if settings.bounded else a_st
    u, sv, vt = np.linalg.svd(stack, full_matrices=False)
    # A coarse grid cannot tell all taps apart: keep the directions it sees (l of least norm).
    keep = sv > sv[0] * 1e-13
    T = vt[keep].T / sv[keep]
    K, r = Q.size, T.shape[1]
    # stack @ T is U, orthonormal to rounding (a_st @ T would lose cond(stack) * eps)
    u = u[:, keep]
    A = u[: 2 * K].reshape(2, K, r)
    if settings.bounded and bound is None:  # every row: the array as it always was (the
        F = (u[2 * K :] * settings.g).reshape(2, K, r)  # BLAS calls after see the same bits)
    elif settings.bounded:
        F = np.zeros((2, K, r))
        F[:, on] = (u[2 * K :] * settings.g).reshape(2, int(on.sum()), r)
    else:
        F = (f_st @ T).reshape(2, K, r)
    b = np.vstack([Q, np.zeros(K)])
    return GridData(T=T, b=b, A=A, F=F)


def matrix_maps(phi: np.ndarray, P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The complex maps from the taps x to ``Q P L`` and ``L``: (K, m, m, n_x) each,
    from the basis ``phi`` (K, len(powers)), P (K, m, m) and Q (K,)."""
    m, K = P.shape[1], Q.size
    eye = np.eye(m)
    # x index (k, a, b) is L_k[a, b]; (P L)[r, c] = sum_a P[r, a] L[a, c]
    a = np.einsum("i,ik,ira,cb->irckab", Q, phi, P, eye).reshape(K, m, m, -1)
    f = np.einsum("ik,ra,cb->irckab", phi, eye, eye).reshape(K, m, m, -1)
    return a, f


def matrix_data(
    a: np.ndarray, f: np.ndarray, settings: Any, bound: np.ndarray | None = None
) -> MatrixGridData:
    """:class:`MatrixGridData` from the maps of :func:`matrix_maps` (module notes);
    ``bound`` as for :func:`scalar_data` (``F`` zero off it)."""
    st, m = settings, a.shape[1]
    K, nx = a.shape[0], a.shape[-1]
    on = np.ones(K, bool) if bound is None else np.asarray(bound, bool)
    kb = int(on.sum())
    # Column c of Q P L and of L depends only on the taps of column c of L: the stacked map
    # is block diagonal, and so is an SVD of it (one per column), which keeps each entry
    # of Q (I - P L) a function of m * len(powers) coordinates, not all (sparse cone programs)
    column = np.arange(nx) % m  # x index (k, a, b) is L_k[a, b]
    parts = []
    for c in range(m):
        cols = column == c
        rows = [a.real[:, :, c][..., cols], a.imag[:, :, c][..., cols]]
        if st.bounded:
            rows += [f.real[on][:, :, c][..., cols] / st.g, f.imag[on][:, :, c][..., cols] / st.g]
        u, sv, vt = np.linalg.svd(np.vstack([x.reshape(-1, cols.sum()) for x in rows]), False)
        parts.append((cols, u, sv, vt))
    top = max(float(sv[0]) for _, _, sv, _ in parts)
    T_cols, A_cols, F_cols = [], [], []
    for c, (cols, u, sv, vt) in enumerate(parts):
        keep = sv > top * 1e-13
        Tc = np.zeros((nx, int(keep.sum())))
        Tc[cols] = vt[keep].T / sv[keep]
        uk = u[:, keep]
        ua = uk[: 2 * K * m].reshape(2, K, m, int(keep.sum()))
        Ac = np.zeros((K, m, m, Tc.shape[1]), complex)
        Ac[:, :, c] = ua[0] + 1j * ua[1]
        if st.bounded:
            uf = uk[2 * K * m :].reshape(2, kb, m, int(keep.sum()))
            Fc = np.zeros_like(Ac)
            Fc[on, :, c] = (uf[0] + 1j * uf[1]) * st.g
        else:
            Fc = (f.reshape(-1, nx) @ Tc).reshape(K, m, m, Tc.shape[1])
        T_cols.append(Tc)
        A_cols.append(Ac)
        F_cols.append(Fc)
    return MatrixGridData(
        T=np.hstack(T_cols), A=np.concatenate(A_cols, -1), F=np.concatenate(F_cols, -1)
    )
