"""The learning filter L of the ILC law (25): a non-causal FIR filter (27).

.. math:: L(q) = l_1 q + l_2 q^2 + \\dots + l_s q^s,

with q the forward shift, ``(q e)(p) = e(p + 1)``. On a trial of P samples,

.. math:: (L e)(p) = \\sum_{j=1}^{s} l_j e(p + j),

where samples beyond the end of the trial count as zero (the error of the
next trial is not known). Its frequency response is
``L(e^{j omega}) = sum_j l_j e^{j omega j}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import OptionError

__all__ = ["LearningFilter"]


@dataclass(frozen=True)
class LearningFilter:
    """Non-causal FIR learning filter ``L(q) = sum_{j=1}^s l_j q^j`` (27).

    Parameters
    ----------
    coefficients : array_like
        The taps ``l_1 .. l_s`` (dimensionless, at least one, finite). Stored
        as a read-only float array.

    Examples
    --------
    >>> L = LearningFilter([2.0])
    >>> L.apply([1.0, 2.0, 3.0]).tolist()
    [4.0, 6.0, 0.0]
    """

    coefficients: np.ndarray

    def __post_init__(self) -> None:
        try:
            taps = np.array(self.coefficients, dtype=float).ravel()
        except (TypeError, ValueError):
            raise OptionError(
                "coefficients", "a non-empty list of finite numbers", self.coefficients
            ) from None
        if taps.size < 1 or not np.all(np.isfinite(taps)):
            raise OptionError("coefficients", "a non-empty list of finite numbers", taps.tolist())
        taps.setflags(write=False)
        object.__setattr__(self, "coefficients", taps)

    @property
    def taps(self) -> int:
        """The number s of coefficients (the largest forward shift)."""
        return int(self.coefficients.size)

    def response(self, omega: np.ndarray | float) -> np.ndarray:
        """Frequency response ``L(e^{j omega}) = sum_j l_j e^{j omega j}``.

        Parameters
        ----------
        omega : array_like
            Normalised angular frequencies ``omega_phys * T_s``, in rad/sample.

        Returns
        -------
        numpy.ndarray
            Complex gains, shaped like ``omega``.
        """
        w = np.asarray(omega, float)
        powers = np.arange(1, self.taps + 1)
        basis = np.exp(1j * np.multiply.outer(w, powers))
        return basis @ self.coefficients

    def apply(self, e: np.ndarray) -> np.ndarray:
        """The learning update ``(L e)(p) = sum_j l_j e(p + j)`` on one trial.

        Parameters
        ----------
        e : array_like
            Tracking error of one trial, shape ``(P,)`` or ``(P, m)`` (filtered
            along axis 0), in the output's unit (K).

        Returns
        -------
        numpy.ndarray
            ``L e`` with the same shape as ``e``; samples past the trial's end
            are taken as zero.
        """
        data = np.asarray(e)
        if data.ndim not in (1, 2):
            raise OptionError("e", "a trial of shape (P,) or (P, m)", data.shape)
        dtype = np.result_type(data.dtype, float)
        out = np.zeros(data.shape, dtype=dtype)
        n = data.shape[0]
        for j, lj in enumerate(self.coefficients, start=1):
            if j >= n:
                break
            out[: n - j] += lj * data[j:]
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LearningFilter):
            return NotImplemented
        return bool(np.array_equal(self.coefficients, other.coefficients))

    def __hash__(self) -> int:
        return hash(self.coefficients.tobytes())
