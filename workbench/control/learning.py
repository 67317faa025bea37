"""The learning filter L of the ILC law (25): a non-causal FIR filter (27), for m channels.

.. math:: L(q) = l_1 q + l_2 q^2 + \\dots + l_s q^s,

with q the forward shift, ``(q e)(p) = e(p + 1)``. On a trial of P samples,

.. math:: (L e)(p) = \\sum_{j=1}^{s} l_j e(p + j),

where samples beyond the end of the trial count as zero (the error of the
next trial is not known). Its frequency response is
``L(e^{j omega}) = sum_j l_j e^{j omega j}``.

For m channels L is an m x m matrix of such filters, ``L(q) = sum_k L_k q^k``
with real m x m taps ``L_k``, and may also have powers ``k <= 0`` (lag taps:
``q^0, q^-1, ...``): ``(L e)(p) = sum_k L_k e(p + k)``, samples outside the
trial taken as zero. One channel with the paper's powers ``1 .. s`` keeps the
scalar arithmetic of (27) (its fast path).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import OptionError

__all__ = ["LearningFilter"]


@dataclass(frozen=True)
class LearningFilter:
    """Non-causal FIR learning filter ``L(q) = sum_k l_k q^k`` (27), scalar or m x m.

    Parameters
    ----------
    coefficients : array_like
        The taps (dimensionless, at least one, finite): ``l_1 .. l_s`` of one
        channel (shape ``(s,)``), or the m x m matrices ``L_k`` (shape
        ``(s, m, m)``). Stored as a read-only float array.
    powers : sequence of int, optional
        The power k of q of each tap, distinct (default ``1 .. s``, as in (27)).

    Examples
    --------
    >>> L = LearningFilter([2.0])
    >>> L.apply([1.0, 2.0, 3.0]).tolist()
    [4.0, 6.0, 0.0]
    """

    coefficients: np.ndarray
    powers: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        try:
            taps = np.array(self.coefficients, dtype=float)
        except (TypeError, ValueError):
            raise OptionError(
                "coefficients", "a non-empty list of finite numbers", self.coefficients
            ) from None
        if taps.ndim != 3:
            taps = taps.ravel()
        if taps.size < 1 or not np.all(np.isfinite(taps)):
            raise OptionError("coefficients", "a non-empty list of finite numbers", taps.tolist())
        if taps.ndim == 3 and (taps.shape[1] != taps.shape[2] or taps.shape[1] < 1):
            raise OptionError("coefficients", "taps of shape (s,) or (s, m, m)", taps.shape)
        try:
            powers = tuple(int(k) for k in self.powers) or tuple(range(1, taps.shape[0] + 1))
        except (TypeError, ValueError):
            raise OptionError("powers", "distinct integers, one per tap", self.powers) from None
        if len(powers) != taps.shape[0] or len(set(powers)) != len(powers):
            raise OptionError("powers", f"{taps.shape[0]} distinct integers", self.powers)
        taps.setflags(write=False)
        object.__setattr__(self, "coefficients", taps)
        object.__setattr__(self, "powers", powers)

    @property
    def taps(self) -> int:
        """The number s of taps (for the paper's powers, the largest forward shift)."""
        return int(self.coefficients.shape[0])

    @property
    def m(self) -> int:
        """Number of channels (1 for a scalar filter)."""
        return 1 if self.coefficients.ndim == 1 else int(self.coefficients.shape[1])

    @property
    def siso(self) -> bool:
        """Whether the filter is scalar (one channel)."""
        return self.coefficients.ndim == 1

    @property
    def matrices(self) -> np.ndarray:
        """The taps as ``(s, m, m)`` matrices (``(s, 1, 1)`` for one channel)."""
        return self.coefficients.reshape(self.taps, self.m, self.m)

    def response(self, omega: np.ndarray | float) -> np.ndarray:
        """Frequency response ``L(e^{j omega}) = sum_k L_k e^{j omega k}``.

        Parameters
        ----------
        omega : array_like
            Normalised angular frequencies ``omega_phys * T_s``, in rad/sample.

        Returns
        -------
        numpy.ndarray
            Complex gains, shaped like ``omega`` for a scalar filter, else
            ``(K, m, m)``.
        """
        w = np.asarray(omega, float)
        basis = np.exp(1j * np.multiply.outer(w, np.asarray(self.powers)))
        if self.siso:
            return basis @ self.coefficients
        return np.einsum("ik,kab->iab", np.atleast_2d(basis), self.coefficients)

    def apply(self, e: np.ndarray | Sequence[float]) -> np.ndarray:
        """The learning update ``(L e)(p) = sum_k L_k e(p + k)`` on one trial.

        Parameters
        ----------
        e : array_like
            Tracking error of one trial, shape ``(P,)`` or ``(P, m)``, in the
            output's unit (K). A scalar filter acts on every column alike.

        Returns
        -------
        numpy.ndarray
            ``L e`` with the same shape as ``e``; samples outside the trial are
            taken as zero.
        """
        data = np.asarray(e)
        if data.ndim not in (1, 2) or (
            not self.siso and (data.ndim, data.shape[-1]) != (2, self.m)
        ):
            raise OptionError("e", f"a trial of shape (P,) or (P, {self.m})", data.shape)
        n = data.shape[0]
        if self.siso:
            out = np.zeros(data.shape, dtype=np.result_type(data.dtype, float))
            for k, lk in zip(self.powers, self.coefficients, strict=True):
                if abs(k) >= n:
                    continue
                if k >= 0:
                    out[: n - k] += lk * data[k:]
                else:
                    out[-k:] += lk * data[: n + k]
            return out
        data = np.asarray(data, float)
        out = np.zeros_like(data)
        for k, Lk in zip(self.powers, self.coefficients, strict=True):
            if abs(k) >= n:
                continue
            if k >= 0:
                out[: n - k] += data[k:] @ Lk.T
            else:
                out[-k:] += data[: n + k] @ Lk.T
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LearningFilter):
            return NotImplemented
        return self.powers == other.powers and bool(
            np.array_equal(self.coefficients, other.coefficients)
        )

    def __hash__(self) -> int:
        return hash((self.coefficients.tobytes(), self.powers))
