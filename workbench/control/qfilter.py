"""The Q-filter of the ILC law (25): a zero-phase Butterworth low-pass (26).

A Butterworth low-pass of order n is applied forward and backward in time, so
the filter has zero phase and order 2n. Its frequency response is the squared
magnitude of the one-way filter,

.. math:: Q(e^{j\\omega}) = |H(e^{j\\omega})|^2,

real and non-negative, with ``Q = 1`` at ``omega = 0`` and ``Q = 1/2`` at the
cutoff (the one-way Butterworth filter is -3 dB there, the forward-backward
filter -6 dB).

On a finite trial the forward-backward pass is :func:`scipy.signal.filtfilt`.
How the ends are handled is a setting (``padding``): by default the trial is
extended at both ends by an odd reflection (``2 x(0) - x(k)``), which keeps
the value and slope at the ends, and the one-way filter starts in its steady
state for the first (last) sample, so a constant trial passes unchanged, as
``Q(1) = 1`` says. The padding is as long as the impulse response of the
one-way filter takes to decay to 1e-3 of its peak (78 samples for the paper's
filter), capped at the trial length minus one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive, check_range

__all__ = ["QFilter", "PADDINGS"]

#: How :meth:`QFilter.apply` handles the ends of a finite trial: an odd, even or
#: constant extension of the trial (:func:`scipy.signal.filtfilt` ``padtype``),
#: no extension, or Gustafsson's initial conditions (``method="gust"``).
PADDINGS = defaults.QFILTER_PADDINGS

#: Relative decay of the one-way impulse response that sets the pad length.
_PAD_DECAY = 1e-3


@dataclass(frozen=True)
class QFilter:
    """Zero-phase Butterworth low-pass of order ``2 * order``, as (26).

    Parameters
    ----------
    order : int
        Order n of the one-way Butterworth filter (>= 1); the zero-phase
        filter has order 2n.
    cutoff_hz : float
        Cutoff frequency of the one-way filter, in Hz; below the Nyquist
        frequency ``1 / (2 sample_time)``.
    sample_time : float
        Sampling period T_s, in s.
    padding : str
        End handling of :meth:`apply`, one of :data:`PADDINGS`.

    Examples
    --------
    >>> q = QFilter()
    >>> round(float(q.response([0.0])[0]), 12)
    1.0
    """

    order: int = defaults.QFILTER_ORDER
    cutoff_hz: float = defaults.QFILTER_CUTOFF_HZ
    sample_time: float = defaults.SAMPLE_TIME
    padding: str = defaults.QFILTER_PADDING

    def __post_init__(self) -> None:
        object.__setattr__(self, "order", check_int("order", self.order, 1, 20))
        ts = check_positive("sample_time", self.sample_time, "s")
        object.__setattr__(self, "sample_time", ts)
        nyquist = 0.5 / ts
        # below about 1e-5 of Nyquist the Butterworth design loses its DC gain to rounding
        # (1e-8 of Nyquist: 0.976 instead of 1) and then fails (singular matrices)
        lowest = nyquist * defaults.QFILTER_MIN_CUTOFF_FRACTION
        cutoff = check_range(
            "cutoff_hz", self.cutoff_hz, lowest, nyquist, high_open=True, unit="Hz"
        )
        object.__setattr__(self, "cutoff_hz", cutoff)
        if self.padding not in PADDINGS:
            raise OptionError("padding", "one of " + ", ".join(PADDINGS), self.padding)

    @property
    def nyquist_hz(self) -> float:
        """The Nyquist frequency ``1 / (2 T_s)``, in Hz."""
        return 0.5 / self.sample_time

    @property
    def cutoff_rad_per_sample(self) -> float:
        """The cutoff as a normalised angular frequency ``2 pi f_c T_s``, in rad/sample."""
        return 2.0 * math.pi * self.cutoff_hz * self.sample_time

    @cached_property
    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator ``b`` and denominator ``a`` of the one-way filter (26), ``a[0] = 1``."""
        import scipy.signal as sig  # on first use: ~0.5 s to import

        b, a = sig.butter(self.order, self.cutoff_hz, btype="low", fs=1.0 / self.sample_time)
        return np.asarray(b, float), np.asarray(a, float)

    @cached_property
    def sos(self) -> np.ndarray:
        """The one-way filter as second-order sections, the form that is evaluated.

        The ``(b, a)`` form of a Butterworth filter loses accuracy fast with its
        order at a low cutoff (order 10 at 0.02 Hz: 7e-5 off at DC; order 20:
        unstable); second-order sections stay exact to rounding.
        """
        import scipy.signal as sig  # on first use: ~0.5 s to import

        return sig.butter(
            self.order, self.cutoff_hz, btype="low", fs=1.0 / self.sample_time, output="sos"
        )

    @property
    def b(self) -> np.ndarray:
        """Numerator coefficients b_0..b_n of the one-way filter."""
        return self.coefficients[0].copy()

    @property
    def a(self) -> np.ndarray:
        """Denominator coefficients 1, a_1..a_n of the one-way filter."""
        return self.coefficients[1].copy()

    def response(self, omega: np.ndarray | float) -> np.ndarray:
        """Frequency response of the zero-phase filter, ``|H(e^{j omega})|^2``.

        Parameters
        ----------
        omega : array_like
            Normalised angular frequencies ``omega_phys * T_s``, in rad/sample.

        Returns
        -------
        numpy.ndarray
            Real, non-negative gains (the phase is zero), shaped like ``omega``.
        """
        import scipy.signal as sig  # on first use: ~0.5 s to import

        w = np.asarray(omega, float)
        _, h = sig.sosfreqz(self.sos, worN=np.atleast_1d(w).ravel())
        return (np.abs(h) ** 2).reshape(w.shape)

    @cached_property
    def pad_length(self) -> int:
        """Samples of padding at each end: the one-way impulse response's decay to 1e-3."""
        import scipy.signal as sig  # on first use: ~0.5 s to import

        _, poles, _ = sig.butter(
            self.order, self.cutoff_hz, btype="low", fs=1.0 / self.sample_time, output="zpk"
        )
        radius = float(np.max(np.abs(poles)))
        return max(3 * (self.order + 1), math.ceil(math.log(_PAD_DECAY) / math.log(radius)))

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Zero-phase filtering of a finite trial (forward, then backward).

        Parameters
        ----------
        x : array_like
            Samples of one trial, shape ``(P,)`` or ``(P, m)`` (filtered along
            axis 0); at least 2 samples.

        Returns
        -------
        numpy.ndarray
            The filtered trial, same shape as ``x``.
        """
        import scipy.signal as sig  # on first use: ~0.5 s to import

        data = np.asarray(x, float)
        if data.ndim not in (1, 2) or data.shape[0] < 2:
            raise OptionError(
                "x", "a trial of at least 2 samples, shape (P,) or (P, m)", data.shape
            )
        if self.padding == "gust":  # Gustafsson's method exists for (b, a) only
            b, a = self.coefficients
            return sig.filtfilt(b, a, data, axis=0, method="gust")
        if self.padding == "none":
            return sig.sosfiltfilt(self.sos, data, axis=0, padtype=None)
        padlen = min(self.pad_length, data.shape[0] - 1)
        return sig.sosfiltfilt(self.sos, data, axis=0, padtype=self.padding, padlen=padlen)  # type: ignore[call-overload]
