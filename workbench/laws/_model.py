"""The inner closed loop as a map from the ILC input to y and u over one trial.

On a trial of P samples the closed loop (21)-(22) from w (K) to y (K) and to
the demanded heat flow u (W) is a lower-triangular Toeplitz matrix of its
Markov parameters (the lifted form): ``y = G v + (what does not depend on v)``.
:class:`TrialModel` holds those first columns and applies ``G`` and ``G^T`` by
FFT convolution (O(P log P), no P x P matrix), and also by simulation of the
closed loop forward and time-reversed (the adjoint of a time-invariant
convolution is the time-reversed convolution: ``G^T = J G J``, J the exchange
matrix), for laws that want no lifted matrix at all.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..control.lifted import markov

if TYPE_CHECKING:  # the annotation only: importing the laws does not load python-control
    from ..control.innerloop import InnerLoop

__all__ = ["TrialModel", "simulate_system"]


def simulate_system(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """``y`` of ``x+ = A x + B v, y = C x + D v`` from rest, sample by sample.

    Parameters
    ----------
    a, b, c, d : numpy.ndarray
        The system, (n, n), (n, m), (p, n), (p, m).
    v : numpy.ndarray
        The input, (P, m).

    Returns
    -------
    numpy.ndarray
        The output, (P, p).
    """
    v = np.asarray(v, float)
    x = np.zeros(a.shape[0])
    out = np.empty((v.shape[0], c.shape[0]))
    for i in range(v.shape[0]):
        out[i] = c @ x + d @ v[i]
        x = a @ x + b @ v[i]
    return out


class TrialModel:
    """The closed loop's response to the ILC input over a trial of ``samples`` samples.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop and its (design) model.
    samples : int
        Samples P of a trial.

    Attributes
    ----------
    g_y : ndarray, shape (P,) or (P, m, m)
        Markov parameters of w -> y, K/K (``g_y[0] = 0``: y is strictly proper).
    g_u : ndarray, shape (P,) or (P, m, m)
        Markov parameters of w -> u, W/K (``g_u[0] = N``).
    """

    def __init__(self, loop: InnerLoop, samples: int) -> None:
        # From rest, w drives plant and observer alike: the estimation error and the
        # disturbance estimate stay zero, so the response to w is that of the n plant
        # states under state feedback, x+ = (A - B K_s) x + B N w, y = C x, u = N w - K_s x
        # (the 2n + 1 states of the closed loop (21) less the n + 1 w cannot reach).
        a, b, c = (np.asarray(m, float) for m in (loop.A, loop.B, loop.C))
        self.m = m = int(loop.m)
        self.p = int(samples)
        self._n = 1 << int(np.ceil(np.log2(2 * self.p)))
        if m > 1:  # m channels: (P, m, m) Markov parameters, v and e of shape (P, m)
            ks = np.asarray(loop.Ks, float)
            n_mat = np.asarray(loop.N, float)
            self.a = a - b @ ks
            self.b = b @ n_mat
            self.c = np.vstack([c, -ks])
            self.d = np.vstack([np.zeros((m, m)), n_mat])
            h = markov(self.a, self.b, self.c, self.p)  # (P, 2m, m): y and u
            self.g_y = h[:, :m, :] + 0.0
            self.g_u = h[:, m:, :] + 0.0
            self.g_u[0] += n_mat
            self._fy = np.fft.rfft(self.g_y, self._n, axis=0)
            self._fu = np.fft.rfft(self.g_u, self._n, axis=0)
            return
        ks = np.asarray(loop.Ks, float).reshape(1, -1)
        self.a = a - b[:, :1] @ ks
        self.b = b[:, :1] * loop.N[0, 0]
        self.c = np.vstack([c[:1], -ks])
        self.d = np.array([0.0, loop.N[0, 0]])
        h = markov(self.a, self.b, self.c, self.p)[:, :, 0]  # (P, 2): y and u
        self.g_y = h[:, 0] + 0.0
        self.g_y[0] += self.d[0]
        self.g_u = h[:, 1] + 0.0
        self.g_u[0] += self.d[1]
        self._fy = np.fft.rfft(self.g_y, self._n)
        self._fu = np.fft.rfft(self.g_u, self._n)

    # -- lifted, by FFT ----------------------------------------------------------
    def apply(self, v: np.ndarray, output: str = "y") -> np.ndarray:
        """``G v``: the response of y (K) or u (W) to the ILC input v (K), (P,) or (P, m)."""
        f = self._fy if output == "y" else self._fu
        if self.m == 1:
            return np.fft.irfft(f * np.fft.rfft(v, self._n), self._n)[: self.p]
        spec = np.einsum("fij,fj->fi", f, np.fft.rfft(np.asarray(v, float), self._n, axis=0))
        return np.fft.irfft(spec, self._n, axis=0)[: self.p]

    def adjoint(self, e: np.ndarray, output: str = "y") -> np.ndarray:
        """``G^T e`` (the time-reversed convolution, with the transposed blocks)."""
        e = np.asarray(e, float)
        if self.m == 1:
            return self.apply(e[::-1], output)[::-1].copy()
        f = self._fy if output == "y" else self._fu
        spec = np.einsum("fji,fj->fi", f, np.fft.rfft(e[::-1], self._n, axis=0))
        return np.fft.irfft(spec, self._n, axis=0)[: self.p][::-1].copy()

    def matrix(self, output: str = "y") -> np.ndarray:
        """The dense lower-triangular (block) Toeplitz matrix (P x P, or P m x P m acting on
        ``v.ravel()`` of a (P, m) v), for a one-time factorization."""
        from scipy.linalg import toeplitz

        g = self.g_y if output == "y" else self.g_u
        if self.m == 1:
            return toeplitz(g, np.zeros(self.p))
        p, m = self.p, self.m
        out = np.zeros((p, m, p, m))
        for k in range(p):
            i = np.arange(k, p)
            out[i, :, i - k, :] = g[k]
        return out.reshape(p * m, p * m)

    # -- matrix-free, by simulation ---------------------------------------------
    def simulate(self, v: np.ndarray) -> np.ndarray:
        """y (K) of the closed loop driven by v (K) from rest, sample by sample;
        v of shape (P,) or, m channels, (P, m)."""
        if self.m > 1:
            m = self.m
            return simulate_system(self.a, self.b, self.c[:m], self.d[:m], v)
        a, b, c, d = self.a, self.b[:, 0], self.c[0], self.d[0]
        x = np.zeros(a.shape[0])
        out = np.empty(len(v))
        for i, vi in enumerate(np.asarray(v, float).tolist()):
            out[i] = c @ x + d * vi
            x = a @ x + b * vi
        return out

    def simulate_adjoint(self, e: np.ndarray) -> np.ndarray:
        """``G^T e`` as the closed loop run backwards in time on e, then reversed.

        One channel: the loop itself (its Markov parameters are their own
        transposes); m channels: its dual ``(A^T, C^T, B^T, D^T)``, whose Markov
        parameters are the transposed blocks ``G_k^T``.
        """
        e = np.asarray(e, float)
        if self.m > 1:
            m = self.m
            dual = simulate_system(self.a.T, self.c[:m].T, self.b.T, self.d[:m].T, e[::-1])
            return dual[::-1].copy()
        return self.simulate(e[::-1])[::-1].copy()

    def gain_bound(self) -> float:
        """A rigorous upper bound on ``||G||_2``: the sum of the absolute Markov parameters, K/K.

        See :func:`workbench.laws._convergence.lifted_gain_bound`.
        """
        from ._convergence import lifted_gain_bound

        return lifted_gain_bound(self.g_y)
