"""The lifted trial: a whole trial of a linear plant in closed loop, by superposition.

The closed loop of a linear plant, the observer (20) and the control law (16)
is linear apart from the saturation of the heat flow, so a trial is a
convolution of its impulse responses with the inputs, corrected exactly at the
samples where a limit is hit (:class:`LiftedLoop`). :mod:`workbench.runner.trials`
uses it for every plant that offers its discrete linear model
(:class:`~workbench.plants.LinearModelSource`); it computes the same trial as
the per-sample loop (tested), much faster (``benchmarks/bench_trials.py``).
This module is the engine; the ILC law lives in :mod:`workbench.runner.trials`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..core.protocols import LinearModelSource

if TYPE_CHECKING:
    from .innerloop import InnerLoop

__all__ = ["LiftedLoop", "markov"]


class _Channels(Protocol):
    """Where the controlled input and the measured output are (``trials._Channels``)."""

    n_inputs: int
    u: int
    y: int


#: Natural log of the size below which a power of a mode counts as zero (1e-200).
_LOG_FLOOR = float(np.log(1e-200))


def markov(a: np.ndarray, b: np.ndarray, c: np.ndarray, p: int) -> np.ndarray:
    """Markov parameters ``h(0) = 0``, ``h(k) = c a^(k-1) b`` of a strictly proper model.

    Parameters
    ----------
    a : ndarray, shape (n, n) or (n,)
        State matrix, or its diagonal.
    b : ndarray, shape (n, nb)
        Input matrix.
    c : ndarray, shape (nc, n)
        Output matrix.
    p : int
        Number of samples.

    Returns
    -------
    ndarray, shape (p, nc, nb)
        The impulse responses: for a diagonal ``a`` from the powers of its
        entries, else by doubling (``a^m`` squared ``log2 p`` times).
    """
    b = np.asarray(b, float).reshape(np.shape(b)[0], -1)
    c = np.atleast_2d(np.asarray(c, float))
    a = np.asarray(a, float)
    h = np.zeros((p, c.shape[0], b.shape[1]))
    if p < 2:
        return h
    if a.ndim == 1:  # diagonal: a sum of geometric sequences, one per mode
        # Mode i matters only while |a_i|^k > 1e-200, far below the resolution of a
        # double in any sum: fast modes need few powers, and no subnormal number (whose
        # arithmetic is slow) is ever formed. Modes are taken in groups of like length.
        with np.errstate(divide="ignore", invalid="ignore"):
            log_abs = np.log(np.abs(a))
            need = np.where(log_abs < 0, np.ceil(_LOG_FLOOR / log_abs), p - 1)
        need = np.clip(np.nan_to_num(need, nan=1.0), 1, p - 1).astype(int)
        weights = c[:, :, None] * b[None, :, :]  # (nc, n, nb)
        order = np.argsort(-need, kind="stable")
        for start in range(0, a.size, 16):
            idx = order[start : start + 16]
            length = int(need[idx].max())
            k = np.arange(length, dtype=float)
            with np.errstate(invalid="ignore"):
                log_pow = np.multiply.outer(k, log_abs[idx])
            log_pow[~(log_pow > _LOG_FLOOR)] = -np.inf
            powers = np.exp(log_pow)
            powers[0] = 1.0
            negative = a[idx] < 0
            if np.any(negative):
                powers[:, negative] *= np.where(k % 2 == 1, -1.0, 1.0)[:, None]
            h[1 : length + 1] += np.einsum("ki,rij->krj", powers, weights[:, idx, :])
        return h
    blocks = b[None, :, :]  # a^j b for j = 0 .. len - 1
    power = a
    while blocks.shape[0] < p - 1:
        blocks = np.concatenate([blocks, np.matmul(power[None], blocks)])
        power = power @ power
    h[1:] = np.matmul(c[None], blocks[: p - 1])
    return h


def _series_inverse(f: np.ndarray, p: int) -> np.ndarray:
    """The first ``p`` coefficients of ``1 / f(z)`` for a power series with ``f(0) != 0``.

    Newton's iteration ``g <- g (2 - f g)`` doubles the number of correct
    coefficients at each step; the products are FFT convolutions.
    """
    g = np.array([1.0 / f[0]])
    m = 1
    while m < p:
        m = min(2 * m, p)
        fg = _product(f[:m], g, m)
        fg = -fg
        fg[0] += 2.0
        g = _product(g, fg, m)
    return g


def _product(x: np.ndarray, y: np.ndarray, m: int) -> np.ndarray:
    """The first ``m`` coefficients of the product of two power series."""
    n = 1 << int(np.ceil(np.log2(max(x.size + y.size - 1, 1))))
    return np.fft.irfft(np.fft.rfft(x, n) * np.fft.rfft(y, n), n)[:m]


def _saturate(demand: np.ndarray, h_s: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Resolve the limits in place: the excess ``s = u - demand`` of every sample.

    ``demand`` holds the demand without limits on entry and the demand with the
    limited history on return; ``h_s`` is the response of the demand to a unit
    excess (``h_s(0) = 0``). Blocks of :data:`_BLOCK` samples from the first one
    outside the limits are resolved one sample after another on Python floats;
    their effect on the later samples is one convolution per block.
    """
    p = demand.size
    excess = np.zeros(p)
    head = h_s[:_BLOCK].tolist()
    q = 0
    while q < p:
        out = np.flatnonzero((demand[q:] < lo) | (demand[q:] > hi))
        if out.size == 0:
            break
        b0 = q + int(out[0])
        b1 = min(b0 + _BLOCK, p)
        n = b1 - b0
        d = demand[b0:b1].tolist()
        ex = [0.0] * n
        for i in range(n):
            di = d[i]
            if di < lo:
                e = lo - di
            elif di > hi:
                e = hi - di
            else:
                continue
            ex[i] = e
            for j in range(i + 1, n):
                d[j] += head[j - i] * e
        demand[b0:b1] = d
        block = np.asarray(ex)
        excess[b0:b1] = block
        if b1 < p:
            demand[b1:] += np.convolve(block, h_s[1 : p - b0])[n - 1 : p - b0 - 1]
        q = b1
    return excess


#: Samples resolved together by :func:`_saturate`.
_BLOCK = 32


class LiftedLoop:
    """The whole trial of a linear plant in closed loop, by superposition.

    Plant, observer (20) and control law (16) form one linear system with
    inputs w, the plant's exogenous inputs, the noise and the saturation
    excess ``s = u - u_demand`` (zero unless a limit is hit), and outputs y and
    ``u_demand``. Its impulse responses over P samples are computed once, from
    the Markov parameters of the plant and of the controller and the inverse
    series of the loop's return difference (Newton iteration on power series); a
    trial is then their convolution with the inputs (FFT), followed by a pass
    over the samples at which the demand leaves the limits (:func:`_saturate`):
    each such sample fixes its excess ``s(q)``, which adds ``h_s(. - q) s(q)``
    to the later demand; this is exact because the demand does not depend on
    ``s`` of the same sample. No per-sample Python loop is left when no limit
    is hit.
    """

    def __init__(
        self,
        model: LinearModelSource,
        loop: InnerLoop,
        ch: _Channels,
        limits: tuple[float, float],
        p: int,
    ) -> None:
        dm = model.discrete_model()
        if np.any(dm.x0 != 0):
            raise ValueError("the lifted trial needs a plant that starts from the zero state")
        self.p, self.limits, self.u_col = p, limits, ch.u
        m = ch.n_inputs
        c_y = dm.c[[ch.y]]
        # plant: y = g_u * u + g_e * exogenous (Markov parameters, y(0) = 0)
        g = markov(dm.a, dm.b, c_y, p)[:, 0, :]
        # controller: demand = N w + k_y * y_measured + k_u * u (observer (20), law (16))
        a_obs = loop.Aa - loop.KL @ loop.Ca
        k_full = -np.r_[loop.Ks.ravel(), 1.0][None, :]
        k = markov(a_obs, np.column_stack([loop.KL[:, 0], loop.Ba[:, 0]]), k_full, p)[:, 0, :]
        k_y, k_u = k[:, 0], k[:, 1]
        # u = demand + s  =>  u = t * (N w + k_y * (g_e * exo + noise) + s),
        # t the inverse series of 1 - k_y * g_u - k_u (strictly causal loop, t(0) = 1).
        # Products of up to four sequences of length p: exact linear convolutions
        # with an FFT of length 4 p, cut to p samples at the end.
        nf = 4 * p
        fg = np.fft.rfft(g, nf, axis=0)
        fky = np.fft.rfft(k_y, nf)
        loop_gain = np.fft.irfft(fky * fg[:, ch.u], nf)[:p] + k_u
        t = _series_inverse(np.r_[1.0, -loop_gain[1:]], p)
        ft = np.fft.rfft(t, nf)
        # impulse responses of u and y to the channels [w, exogenous inputs, noise, s]
        fu = np.column_stack([loop.N[0, 0] * ft, (ft * fky)[:, None] * fg, ft * fky, ft])
        fy = fg[:, [ch.u]] * fu
        fy[:, 1 : m + 1] += fg
        h_u = np.fft.irfft(fu, nf, axis=0)[:p]
        h_y = np.fft.irfft(fy, nf, axis=0)[:p]
        h_d = h_u.copy()
        h_d[0, m + 2] -= 1.0  # demand = u - s
        self.n_fft = 2 * p
        self.h_s_demand = h_d[:, m + 2].copy()
        self.fft_y = np.fft.rfft(h_y[:, : m + 2], self.n_fft, axis=0)
        self.fft_d = np.fft.rfft(h_d[:, : m + 2], self.n_fft, axis=0)
        self.fft_s_y = np.fft.rfft(h_y[:, m + 2], self.n_fft)

    def __call__(self, w: np.ndarray, exo: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, ...]:
        p = self.p
        inputs = np.column_stack([w, exo, noise])
        inputs[:, 1 + self.u_col] = 0.0
        spec = np.fft.rfft(inputs, self.n_fft, axis=0)
        y = np.fft.irfft(np.sum(self.fft_y * spec, axis=1), self.n_fft)[:p]
        demand = np.fft.irfft(np.sum(self.fft_d * spec, axis=1), self.n_fft)[:p]
        lo, hi = self.limits
        excess = _saturate(demand, self.h_s_demand, lo, hi) if np.isfinite([lo, hi]).any() else None
        if excess is None or not excess.any():
            return y, demand.copy(), demand
        y = y + np.fft.irfft(self.fft_s_y * np.fft.rfft(excess, self.n_fft), self.n_fft)[:p]
        return y, demand + excess, demand
