"""Inverse-model ILC: ``v_{k+1} = Q(v_k + gamma L_inv e_k)``, L_inv a stable inversion of P_wy.

P_wy of the rod is non-minimum-phase: its causal inverse is unstable. The
stable inverse is two-sided: causal for the zeros inside the unit circle,
anti-causal (it looks ahead in the error) for those outside. Here it is
regularised (Tikhonov, so the gain stays finite where |P_wy| is small),

.. math:: L_{inv}(e^{j\\omega}) = \\frac{\\overline{P_{wy}}}{|P_{wy}|^2 + \\rho},

its impulse response taken from a dense frequency grid (inverse FFT), and cut
to a finite preview of ``preview`` samples ahead and ``lag`` samples behind:
a non-causal FIR filter that ILC can apply because the whole error of the
last trial is known.

The update is the paper's law (25) with ``L = gamma L_inv``: monotonically
convergent on the model when (29) ``sup_w |Q(1 - gamma P_wy L_inv)| < 1`` over
all frequencies, checked when the law is built on the cut FIR itself (the
cut, not the ideal inverse, is what runs): 0.807 at 0.068 rad/sample for the
defaults on the design model.

**m channels.** P_wy is m x m and the regularised inverse is the matrix

.. math:: L_{inv}(e^{j\\omega}) = (P_{wy}^H P_{wy} + \\rho I)^{-1} P_{wy}^H,

(the 1 x 1 case is the formula above), each of its m^2 entries cut alike to a
finite preview: taps ``L_j`` (m x m), ``j = -lag .. preview``, applied as the
learning filter of several channels
(:class:`~workbench.control.learning.LearningFilter`). Ideally ``P L_inv`` has
the eigenvalues ``sigma_i^2 / (sigma_i^2 + rho)`` of P_wy's singular values, so
``sigma_max(I - gamma P L_inv) < 1`` for ``0 < gamma < 2`` wherever P_wy is
regular; what the law checks is (29) for the cut taps,
``sup_w sigma_max(Q(I - gamma P_wy L_inv)) < 1``, by the verified bound of
:mod:`workbench.laws._supremum` (a realisation of 801 taps on four channels has
3,200 states: out of reach of AB13DD): 0.607 at 0.063 rad/sample for the
defaults of several channels on the 4 x 4 design model. (29) is about an
infinite trial: on a finite one, with Q's default odd padding, the lifted
update ``Q(I - gain L_inv G)`` of the 4 x 4 defaults has an edge mode at the
trial's end of spectral radius 1.086 (0.768 with Gustafsson's padding; 1.0020
for the single-channel defaults), measured densely at 200 to 400 samples.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..control.learning import LearningFilter
from ._convergence import FORCE, Convergence, enforce, frequency_certificate
from .base import LawContext, Param, check_params

__all__ = ["InverseModelLaw", "regularised_inverse"]


def regularised_inverse(p: np.ndarray, rho: float) -> np.ndarray:
    """The impulse response of ``(P^H P + rho I)^{-1} P^H`` from P on the whole circle.

    Parameters
    ----------
    p : numpy.ndarray, shape (n, m, m)
        P_wy at ``2 pi k / n`` rad/sample, k = 0 .. n-1, K/K.
    rho : float
        The Tikhonov regularisation (> 0).

    Returns
    -------
    numpy.ndarray, shape (n, m, m)
        ``c[k]``: the matrix tap of delay k (a forward shift j is delay ``-j mod n``).
    """
    ph = np.conj(np.swapaxes(p, 1, 2))
    eye = np.eye(p.shape[1])
    return np.fft.ifft(np.linalg.solve(ph @ p + rho * eye, ph), axis=0).real


class InverseModelLaw:
    """Finite-preview stable inversion of the design model's P_wy.

    Parameters
    ----------
    context : LawContext
        The inner loop (its P_wy is inverted); its Q-filter is used if given and
        ``qfilter = 1``.
    params : mapping, optional
        ``gain`` (gamma, 1, in (0, 2), default 0.5), ``preview`` (samples ahead,
        integer in [1, 2000], default 400), ``lag`` (samples behind, integer in
        [0, 2000], default 400: the inverse of the slow minimum-phase part has a
        long causal tail), ``regularization`` (rho, 1, in (0, 1], default 1e-2,
        0.1 for several channels: smaller asks for large inputs at the trial's
        end, which no trial corrects; on the 4 x 4 problem (1200 samples, midr:3,
        noise) 1e-2 lets the error grow again after trial 7, 0.037 to 0.059 K by
        trial 10, while 0.1 keeps it falling, to 0.026 K), ``qfilter`` (0 or 1,
        default 1), ``force`` (0 or 1, default 0: refuse parameters that fail
        (29); 1: warn and run).

    Attributes
    ----------
    taps : ndarray, shape (lag + preview + 1,) or (lag + preview + 1, m, m)
        The FIR ``(L_inv e)(p) = sum_j taps[j + lag] e(p + j)``, j = -lag .. preview.
    convergence : Convergence
        The check of (29) on the model.

    Raises
    ------
    ConvergenceError
        The parameters fail (29) on the model and ``force`` is 0.
    """

    name = "inverse-model"
    needs = ("v", "e_measured")
    uses = ("qfilter",)
    PARAMS = {
        "gain": Param(0.5, 0.0, 2.0, "1", "learning gain gamma", low_open=True, high_open=True),
        "preview": Param(400, 1, 2000, "samples", "samples of preview", integer=True),
        "lag": Param(400, 0, 2000, "samples", "samples behind", integer=True),
        "regularization": Param(
            1e-2, 0.0, 1.0, "1", "Tikhonov rho of the inverse", low_open=True, several=0.1
        ),
        "qfilter": Param(1, 0, 1, "1", "apply the designed Q-filter (1) or not (0)", integer=True),
        "force": FORCE,
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {}, context.loop.m)
        self.gain = float(self.params["gain"])
        self.preview = int(self.params["preview"])
        self.lag = int(self.params["lag"])
        rho = float(self.params["regularization"])
        loop = context.loop
        n = 1 << max(14, int(np.ceil(np.log2(8 * (self.preview + self.lag + 1)))))
        omega = 2 * np.pi * np.arange(n) / n  # rad/sample, the whole circle
        # forward shift j (preview) is delay -j: taps for j = -lag .. preview
        idx = np.arange(-self.lag, self.preview + 1)
        self.q = context.qfilter if self.params["qfilter"] else None
        self.fir: LearningFilter | None = None
        if loop.siso:
            p = loop.Pwy(omega / loop.model.sample_time)
            c = np.fft.ifft(np.conj(p) / (np.abs(p) ** 2 + rho)).real  # c[m]: delay m
            self.taps = c[(-idx) % n]
            # L = gain sum_j taps_j z^j = z^-(lag + 1) (gain taps_{-lag} z + ... ), hinf_exact's
            self.convergence: Convergence = frequency_certificate(
                self.name,
                loop,
                self.q,
                self.gain * self.taps,
                self.lag + 1,
                "sup_w |Q(1 - gain P_wy L_inv)| < 1",
            )
        else:
            p = loop.Pwy(omega / loop.model.sample_time, squeeze=False)
            self.taps = regularised_inverse(p, rho)[(-idx) % n]
            self.fir = LearningFilter(self.taps, tuple(int(j) for j in idx))
            self.convergence = frequency_certificate(
                self.name, loop, self.q, self.gain * self.taps, 0,
                "sup_w sigma_max(Q(I - gain P_wy L_inv)) < 1", tuple(int(j) for j in idx),
                realised=False,
            )  # fmt: skip
        enforce(
            self.convergence,
            bool(self.params["force"]),
            f"gain {self.gain:g}, preview {self.preview}, lag {self.lag}, regularization {rho:g}",
            "lower the gain or lengthen the preview and lag",
        )

    def response(self, omega: np.ndarray) -> np.ndarray:
        """Response ``sum_j taps_j e^{j omega j}`` of the cut FIR (omega in rad/sample);
        (K,) for one channel, (K, m, m) for several."""
        if self.fir is not None:
            return self.fir.response(omega)
        j = np.arange(-self.lag, self.preview + 1)
        return np.exp(1j * np.multiply.outer(np.asarray(omega, float), j)) @ self.taps

    def filter(self, e: np.ndarray) -> np.ndarray:
        """``(L_inv e)(p) = sum_j taps_j e(p + j)``, samples outside the trial zero;
        e of shape (P,) or, several channels, (P, m)."""
        e = np.asarray(e, float)
        if self.fir is not None:
            return self.fir.apply(e)
        full = np.convolve(e, self.taps[::-1])  # full[m] = sum_i taps_i e(m - (L+S) + i)
        start = self.preview  # output p at index p + preview
        return full[start : start + e.size]

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """``Q(v + gamma L_inv e)``, K."""
        v = signals["v"] + self.gain * self.filter(signals["e_measured"])
        return self.q.apply(v) if self.q is not None else v

    def describe(self) -> dict[str, object]:
        """Name, parameters and the convergence check."""
        return {
            "name": self.name,
            "params": dict(self.params),
            "convergence": self.convergence.as_dict(),
        }
