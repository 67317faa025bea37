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

import numpy as np

from ..innerloop import InnerLoop
from ..lifted import markov

__all__ = ["TrialModel"]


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
    g_y : ndarray, shape (P,)
        Markov parameters of w -> y, K/K (``g_y[0] = 0``: y is strictly proper).
    g_u : ndarray, shape (P,)
        Markov parameters of w -> u, W/K (``g_u[0] = N``).
    """

    def __init__(self, loop: InnerLoop, samples: int) -> None:
        # From rest, w drives plant and observer alike: the estimation error and the
        # disturbance estimate stay zero, so the response to w is that of the n plant
        # states under state feedback, x+ = (A - B K_s) x + B N w, y = C x, u = N w - K_s x
        # (the 2n + 1 states of the closed loop (21) less the n + 1 w cannot reach).
        a, b, c = (np.asarray(m, float) for m in (loop.A, loop.B, loop.C))
        ks = np.asarray(loop.Ks, float).reshape(1, -1)
        self.a = a - b[:, :1] @ ks
        self.b = b[:, :1] * loop.N
        self.c = np.vstack([c[:1], -ks])
        self.d = np.array([0.0, loop.N])
        self.p = int(samples)
        h = markov(self.a, self.b, self.c, self.p)[:, :, 0]  # (P, 2): y and u
        self.g_y = h[:, 0] + 0.0
        self.g_y[0] += self.d[0]
        self.g_u = h[:, 1] + 0.0
        self.g_u[0] += self.d[1]
        self._n = 1 << int(np.ceil(np.log2(2 * self.p)))
        self._fy = np.fft.rfft(self.g_y, self._n)
        self._fu = np.fft.rfft(self.g_u, self._n)

    # -- lifted, by FFT ----------------------------------------------------------
    def apply(self, v: np.ndarray, output: str = "y") -> np.ndarray:
        """``G v``: the response of y (K) or u (W) to the ILC input v (K)."""
        f = self._fy if output == "y" else self._fu
        return np.fft.irfft(f * np.fft.rfft(v, self._n), self._n)[: self.p]

    def adjoint(self, e: np.ndarray, output: str = "y") -> np.ndarray:
        """``G^T e`` (the time-reversed convolution)."""
        return self.apply(np.asarray(e, float)[::-1], output)[::-1].copy()

    def matrix(self, output: str = "y") -> np.ndarray:
        """The dense lower-triangular Toeplitz matrix (P x P), for a one-time factorization."""
        from scipy.linalg import toeplitz

        g = self.g_y if output == "y" else self.g_u
        return toeplitz(g, np.zeros(self.p))

    # -- matrix-free, by simulation ---------------------------------------------
    def simulate(self, v: np.ndarray) -> np.ndarray:
        """y (K) of the closed loop driven by v (K) from rest, sample by sample."""
        a, b, c, d = self.a, self.b[:, 0], self.c[0], self.d[0]
        x = np.zeros(a.shape[0])
        out = np.empty(len(v))
        for i, vi in enumerate(np.asarray(v, float).tolist()):
            out[i] = c @ x + d * vi
            x = a @ x + b * vi
        return out

    def simulate_adjoint(self, e: np.ndarray) -> np.ndarray:
        """``G^T e`` as the closed loop run backwards in time on e, then reversed."""
        return self.simulate(np.asarray(e, float)[::-1])[::-1].copy()

    def gain_bound(self) -> float:
        """A rigorous upper bound on ``||G||_2``: the sum of the absolute Markov parameters, K/K.

        See :func:`workbench.laws._convergence.lifted_gain_bound`.
        """
        from ._convergence import lifted_gain_bound

        return lifted_gain_bound(self.g_y)
