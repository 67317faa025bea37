"""The H-infinity norm of ``Q (1 - P_wy L)`` over all frequencies, not a grid.

Every grid figure of a design (``hinf``) is a maximum over finitely many
frequencies; between them ``|Q (1 - P_wy L)|`` can be higher. The function is
rational in ``z = e^{j w}`` and its supremum over ``[0, pi]`` is computed here
exactly (to a relative 1e-9, rounded up), in two independent ways:

1. **A causal realisation and its discrete-time H-infinity norm.** With
   ``Q = H(z) H(1/z)`` (the one-way Butterworth filter run forward and
   backward) ``|Q| = |H(z)|^2 = |H(z)^2|`` on the unit circle, and
   ``z^{-(s-1)} (1 - P L)`` is causal for ``L = l_1 z + ... + l_s z^s``. So
   ``G(z) = H(z)^2 z^{-(s-1)} (1 - P(z) L(z))`` is a causal, stable system
   with ``|G(e^{jw})| = |Q (1 - P L)|(w)``; its norm comes from SLICOT's
   ``AB13DD`` (slycot), the method of Bruinsma and Steinbuch.
2. **A verified branch-and-bound on the frequency axis.** ``|Q (1 - P L)|``
   is bounded on each interval of frequencies by a Taylor bound of its
   second derivative (from the poles' distance to the arc) and the
   monotone decrease of the Butterworth ``Q``; intervals whose bound is below
   the best value found are dropped, the others halved, until every bound is
   within a relative 1e-9 of the best value.

A learning filter with powers of z below 1 (a causal part, as in a
finite-preview inverse, or a plain gain) is ``L = z^{-delay} (l_1 z + ... +
l_s z^s)``; since ``|z^{delay}| = 1`` on the unit circle, ``|1 - P L| =
|z^{delay} - P (l_1 z + ... + l_s z^s)|``, the same function with the 1 moved
to the power ``delay`` (argument ``delay`` of :func:`hinf_exact`).

The second is the figure reported: the first alone is not accurate enough for
design (i). Its taps are of order 1e7 and the symplectic pencil of the
realisation then places its unit-circle eigenvalues only to about 2e-7 (the
value ``AB13DD`` returns is off by up to a relative 2e-4), while the verified
bound needs only accurate values of the function. They are made accurate by
writing ``P L`` without the cancellation of the large taps: with
``P(z) = c (zI - A)^{-1} b``,

.. math:: P(z) L(z) = \\sum_{m=0}^{s-1} c_m z^m + c (zI - A)^{-1} b_L,
          \\quad c_m = \\sum_{k>m} l_k c A^{k-1-m} b,
          \\quad b_L = \\sum_k l_k A^k b,

the polynomial part and the causal part computed once in extended precision
(``c_m`` are of order 2e4 for design (i), ``b_L`` of order 10, against taps of
1e7). This is also the realisation handed to ``AB13DD``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ExactNorm", "causal_realisation", "hinf_exact", "RTOL"]

#: Relative accuracy of :func:`hinf_exact` (the bound is within it of a value attained).
RTOL = 1e-9
#: Most halvings of the frequency intervals before the branch-and-bound gives up.
_MAX_LEVELS = 80
#: Intervals of the first level of the branch-and-bound, equally spaced in [0, pi].
_FIRST = 1024
#: Most intervals kept at one level (a bound that does not close stops there).
_MAX_INTERVALS = 200_000
#: Taps above which the polynomial part of ``P L`` is evaluated by Horner's rule in extended
#: precision (s vector steps, whatever the frequencies), not as a matrix of powers (s
#: complex powers per frequency: 1.3 ms per frequency at s = 801). Shorter L, the paper's
#: designs among them, keep the matrix form.
_HORNER = 32
#: Most states of the causal realisation handed to ``AB13DD`` (its cost is cubic in them;
#: a longer L, as a finite-preview inverse or a shifted gain, is left to the verified bound).
_AB13DD_STATES = 40


@dataclass(frozen=True)
class ExactNorm:
    """The supremum of ``|Q (1 - P_wy L)|`` over all frequencies.

    Parameters
    ----------
    value : float
        The supremum, rounded up: no frequency has a higher value (to
        rounding); within ``RTOL`` of ``attained``.
    attained : float
        The largest value found at a frequency (a lower bound).
    frequency : float
        Where ``attained`` is reached, in rad/sample.
    state_space : float or None
        The norm of the causal realisation by ``AB13DD`` (an independent
        estimate; not accurate for design (i)), or None where slycot fails
        or the realisation has more than 40 states (a long L: AB13DD takes
        seconds there, 3 s at 75).
    state_space_frequency : float or None
        Where ``AB13DD`` places the peak, in rad/sample.
    converged : bool
        Whether the bound closed to ``RTOL`` (else ``value`` is the bound reached).
    """

    value: float
    attained: float
    frequency: float
    state_space: float | None
    state_space_frequency: float | None
    converged: bool

    def as_dict(self) -> dict[str, object]:
        """The fields as plain values."""
        return {
            "value": self.value,
            "attained": self.attained,
            "frequency": self.frequency,
            "state_space": self.state_space,
            "state_space_frequency": self.state_space_frequency,
            "converged": self.converged,
        }


def _markov(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, taps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``c_m`` (m = 0 .. s-1) and ``b_L`` of ``P L`` (module notes), in extended precision."""
    ld = np.longdouble
    A, bb, cc, ll = a.astype(ld), b.astype(ld).ravel(), c.astype(ld).ravel(), taps.astype(ld)
    s = ll.size
    powers = [bb]  # A^k b, k = 0 .. s
    for _ in range(s):
        powers.append(A @ powers[-1])
    h = np.array([cc @ p for p in powers[:s]])  # h[j-1] = c A^{j-1} b, Markov parameters
    if s > _HORNER:  # a long L: c_m = sum_{k > m} l_k h_{k-m-1} as s dot products
        cm = np.array([ll[m:] @ h[: s - m] for m in range(s)])
        b_l: object = np.stack(powers[1:], axis=1) @ ll
    else:
        cm = np.array(
            [sum(ll[k - 1] * h[k - m - 1] for k in range(m + 1, s + 1)) for m in range(s)]
        )
        b_l = sum(ll[k - 1] * powers[k] for k in range(1, s + 1))
    return np.asarray(cm, float), np.asarray(b_l, float)


def _horner(c: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``sum_m c_m z^m`` at every z, by Horner's rule (in the precision of ``z``)."""
    acc = np.full(z.shape, c[-1], dtype=z.dtype)
    for ck in c[-2::-1]:
        acc = acc * z + ck
    return acc


def _series(*systems: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """The series connection of SISO systems ``(A, B, C, D)``, the first one acting first."""
    a1, b1, c1, d1 = systems[0]
    for a2, b2, c2, d2 in systems[1:]:
        n1, n2 = a1.shape[0], a2.shape[0]
        a1 = np.block([[a1, np.zeros((n1, n2))], [b2 @ c1, a2]])
        b1 = np.vstack([b1, b2 @ d1])
        c1 = np.hstack([d2 @ c1, c2])
        d1 = d2 @ d1
    return a1, b1, c1, d1


def _sos_system(sos: np.ndarray) -> tuple[np.ndarray, ...]:
    """The one-way filter of second-order sections as one state-space system."""
    import scipy.signal as sig

    parts = [tuple(np.atleast_2d(m) for m in sig.tf2ss(sec[:3], sec[3:])) for sec in sos]
    return _series(*parts)


def _padded(taps: np.ndarray, delay: int) -> np.ndarray:
    """``l_1 .. l_s`` with zeros appended up to ``s = delay + 1`` (so ``delay <= s - 1``)."""
    taps = np.asarray(taps, float).ravel()
    if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay < 0:
        raise ValueError(f"delay: an integer >= 0, not {delay!r}")
    return np.r_[taps, np.zeros(max(0, int(delay) + 1 - taps.size))]


def causal_realisation(
    pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray],
    sos: np.ndarray | None,
    taps: np.ndarray,
    delay: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A causal ``(A, B, C, D)`` with ``|G(e^{jw})| = |Q (1 - P_wy L)|(w)`` for every w.

    Parameters
    ----------
    pwy_ss : tuple of numpy.ndarray
        ``(A, b, c)`` of the strictly proper ``P_wy(z) = c (zI - A)^{-1} b``.
    sos : numpy.ndarray or None
        Second-order sections of the one-way Butterworth filter H (Q = |H|^2);
        None: no Q-filter (Q = 1).
    taps : numpy.ndarray
        ``l_1 .. l_s`` of ``L = z^{-delay} (l_1 z + ... + l_s z^s)``.
    delay : int
        Powers of z the taps are shifted down by (0: the learning filter (27)).

    Returns
    -------
    tuple of numpy.ndarray
        ``G = H^2 z^{-(s-1)} (z^{delay} - P L z^{delay})`` (discrete time, the
        sample time of P; taps padded with zeros to ``s >= delay + 1``).
    """
    a, b, c = (np.atleast_2d(np.asarray(m, float)) for m in pwy_ss)
    b, c = b.reshape(-1, 1), c.reshape(1, -1)
    taps = _padded(taps, delay)
    s, n = taps.size, a.shape[0]
    cm, b_l = _markov(a, b, c, taps)
    if s == 1:
        e = (a, b_l.reshape(-1, 1), -c, np.array([[1.0 - cm[0]]]))
    else:
        shift = np.eye(s - 1, k=-1)
        ae = np.block([[shift, np.zeros((s - 1, n))], [np.outer(b_l, np.eye(s - 1)[-1]), a]])
        be = np.zeros((s - 1 + n, 1))
        be[0, 0] = 1.0
        coef = -cm[s - 2 :: -1].copy()  # delay j = 1 .. s-1 carries -c_{s-1-j}
        d = -cm[s - 1]
        if delay < s - 1:
            coef[s - 2 - delay] += 1.0  # the 1 of 1 - P L, delayed s - 1 - delay samples
        else:
            d += 1.0
        ce = np.hstack([coef[None, :], -c])
        e = (ae, be, ce, np.array([[d]]))
    if sos is None:
        return e
    h = _sos_system(sos)
    return _series(h, h, e)  # type: ignore[return-value]


class _Function:
    """``|Q (1 - P L)|`` from the split form of ``P L``, with bounds on intervals.

    ``E = 1 - P L = 1 - sum_m c_m z^m - sum_i rho_i / (z - lambda_i)`` (the
    modes of P's A, which must be diagonalisable). The polynomial part is
    summed in extended precision: its terms are large (``|c_m|`` to 2e4) and
    cancel.
    """

    def __init__(self, pwy_ss, qfilter, taps, delay: int = 0) -> None:  # noqa: ANN001
        a, b, c = (np.atleast_2d(np.asarray(m, float)) for m in pwy_ss)
        self.cm, b_l = _markov(a, b.reshape(-1, 1), c.reshape(1, -1), np.asarray(taps, float))
        self.delay = int(delay)  # the 1 of 1 - P L at this power of z (module notes)
        self.lam, v = np.linalg.eig(a)
        if np.linalg.cond(v) > 1e10:
            raise np.linalg.LinAlgError("P_wy's A is nearly defective")
        if np.abs(self.lam).max() >= 1.0:
            raise np.linalg.LinAlgError("P_wy is not stable: its H-infinity norm is infinite")
        self.rho = (c.reshape(-1) @ v) * np.linalg.solve(v, b_l.astype(complex))
        self.m = np.arange(self.cm.size)
        self.qfilter = qfilter
        self.tc: float | None = None
        if qfilter is not None:
            self.order = int(qfilter.order)
            self.tc = float(np.tan(qfilter.cutoff_rad_per_sample / 2))
            w = np.linspace(0.0, 3.0, 31)
            formula = 1.0 / (1.0 + (np.tan(w / 2) / self.tc) ** (2 * self.order))
            if np.abs(formula - qfilter.response(w)).max() > 1e-12:  # not a bilinear Butterworth
                self.tc = None
        eps = np.finfo(float).eps
        # rounding of one value of E: the modal sum in double, the polynomial in long double
        self.rounding = 16 * eps * (1.0 + np.abs(self.rho).sum() / (1 - np.abs(self.lam).max()))
        # Horner's rule on s terms: 2 s roundings at most per term (Higham, Sect. 5.1)
        steps = 16 if self.m.size <= _HORNER else 4 * self.m.size
        self.rounding += steps * float(np.finfo(np.longdouble).eps) * float(np.abs(self.cm).sum())

    def q(self, w: np.ndarray) -> np.ndarray:
        if self.qfilter is None:
            return np.ones_like(w)
        if self.tc is None:
            return self.qfilter.response(w)  # type: ignore[no-any-return]
        # the bilinear Butterworth formula (checked against the filter in __init__): the same
        # values as the second-order sections, without their overhead per call
        with np.errstate(over="ignore"):
            return 1.0 / (1.0 + (np.tan(w / 2) / self.tc) ** (2 * self.order))

    def terms(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``E``, ``dE/dw`` and ``d^2E/dw^2`` at ``w`` (rad/sample)."""
        z = np.exp(1j * w)
        zl = np.exp(1j * w.astype(np.longdouble))
        g = 1.0 / (z[:, None] - self.lam[None, :])
        zc = z[:, None]
        if self.m.size > _HORNER:  # a long L (module constants): Horner, extended precision
            cl, ml = self.cm.astype(np.longdouble), self.m.astype(np.longdouble)
            poly = _horner(cl, zl)
            d1 = np.asarray(_horner(ml * cl, zl), complex)
            d2 = np.asarray(_horner(ml * ml * cl, zl), complex)
            de = -1j * d1 + (1j * zc * g**2) @ self.rho
            d2e = d2 - (zc * g**2 - 2 * zc**2 * g**3) @ self.rho
        else:
            poly = np.asarray((zl[:, None] ** self.m[None, :]) @ self.cm.astype(np.longdouble))
            zm = z[:, None] ** self.m[None, :]
            de = -(zm * (1j * self.m)[None, :]) @ self.cm + (1j * zc * g**2) @ self.rho
            d2e = (zm * (self.m**2)[None, :]) @ self.cm - (zc * g**2 - 2 * zc**2 * g**3) @ self.rho
        if not self.delay:
            return (1.0 - poly).astype(complex) - g @ self.rho, de, d2e
        k = self.delay
        unit = zl**k
        e = (unit - poly).astype(complex) - g @ self.rho
        zk = np.asarray(unit, complex)
        return e, de + 1j * k * zk, d2e - k * k * zk

    def value(self, w: np.ndarray) -> np.ndarray:
        return self.q(w) * np.abs(self.terms(w)[0])

    def third_derivative_bound(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """``sup |d^3 E / dw^3|`` over each arc ``[lo, hi]``."""
        theta = np.angle(self.lam)[None, :]
        inside = (theta >= lo[:, None]) & (theta <= hi[:, None])
        d_ends = np.minimum(
            np.abs(np.exp(1j * lo)[:, None] - self.lam[None, :]),
            np.abs(np.exp(1j * hi)[:, None] - self.lam[None, :]),
        )
        d = np.where(inside, 1.0 - np.abs(self.lam)[None, :], d_ends)
        poles = (np.abs(self.rho)[None, :] * (1.0 / d**2 + 6.0 / d**3 + 6.0 / d**4)).sum(axis=1)
        return float(np.abs(self.cm) @ self.m**3) + float(self.delay) ** 3 + poles

    def _q_taylor(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``dQ/dw`` at the midpoints and ``sup |d^2 Q / dw^2|`` on each interval.

        The Butterworth filter of the bilinear transform has
        ``Q = 1 / (1 + x^{2n})``, ``x = tan(w / 2) / tan(w_c / 2)``; ``x``, ``dx/dw``
        and ``d^2x/dw^2`` grow with w, which bounds each factor of the chain rule
        by its value at an end of the interval.
        """
        n2, tc = 2 * self.order, float(self.tc)  # type: ignore[arg-type]  # set when called
        mid = 0.5 * (lo + hi)
        with np.errstate(over="ignore", invalid="ignore"):
            t, t_hi = np.tan(mid / 2), np.tan(hi / 2)
            x, x_hi = t / tc, t_hi / tc
            q = 1.0 / (1.0 + x**n2)
            dq = -n2 * x ** (n2 - 1) * q**2 * (1 + t**2) / (2 * tc)
            q_lo = self.q(lo)
            dx_hi = (1 + t_hi**2) / (2 * tc)
            d2x_hi = t_hi * (1 + t_hi**2) / (2 * tc)
            q1 = n2 * x_hi ** (n2 - 1) * q_lo**2
            q2 = (
                n2 * (n2 - 1) * x_hi ** (n2 - 2) * q_lo**2
                + 2 * n2**2 * x_hi ** (2 * n2 - 2) * q_lo**3
            )
            d2q = q2 * dx_hi**2 + q1 * d2x_hi
        return dq, np.where(np.isfinite(d2q), d2q, np.inf)

    def upper(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A bound of the function on each interval, and its value at the midpoint.

        With ``w = mid + delta``, ``|delta| <= half``, Taylor's theorem gives
        ``|E(w)| <= |E + E1 delta| + |E2| half^2 / 2 + sup|E3| half^3 / 6``
        (``Ek`` the k-th derivative at the midpoint). Two bounds follow, and the
        smaller is taken: ``Q(lo)`` (the Butterworth Q decreases) times the
        largest ``|E + E1 delta|`` (at an end); and the product of the
        first-order Taylor models of Q and ``|E|``, whose first-order term
        vanishes at a peak (so the bound closes there quadratically).
        """
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        e, de, d2e = self.terms(mid)
        abs_e = np.abs(e)
        rest = np.abs(d2e) * half**2 / 2 + self.third_derivative_bound(lo, hi) * half**3 / 6
        rest += self.rounding
        linear = np.maximum(np.abs(e + de * half), np.abs(e - de * half))
        q_mid = self.q(mid)
        bound = self.q(lo) * (linear + rest)
        if self.tc is not None:
            tiny = abs_e < 1e-200
            safe = np.where(tiny, 1.0, abs_e)
            slope = np.real(np.conj(e) * de) / safe
            r = np.abs(de) ** 2 * half**2 / (2 * safe) + rest
            dq, d2q = self._q_taylor(lo, hi)
            rq = d2q * half**2 / 2
            with np.errstate(invalid="ignore", over="ignore"):
                taylor = (
                    q_mid * abs_e
                    + np.abs(dq * abs_e + q_mid * slope) * half
                    + np.abs(dq * slope) * half**2
                    + (q_mid + np.abs(dq) * half) * r
                    + rq * (abs_e + np.abs(slope) * half + r)
                )
            taylor = np.where(tiny | ~np.isfinite(taylor), np.inf, taylor)
            bound = np.minimum(bound, taylor)
        return bound, q_mid * abs_e


def _ab13dd(system: tuple[np.ndarray, ...]) -> tuple[float | None, float | None]:
    """``AB13DD``'s norm and peak frequency of a discrete system, or (None, None)."""
    try:
        from slycot import ab13dd
    except ImportError:  # pragma: no cover - slycot is a dependency
        return None, None
    a, b, c, d = system
    n = a.shape[0]
    try:
        gpeak, fpeak = ab13dd("D", "I", "S", "D", n, 1, 1, a, np.eye(n), b, c, d, tol=1e-12)
    except Exception:  # noqa: BLE001 - any SLICOT failure leaves the verified bound alone
        return None, None
    return float(gpeak), float(fpeak)


def hinf_exact(
    pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray],
    qfilter: object,
    taps: np.ndarray,
    rtol: float = RTOL,
    delay: int = 0,
    max_intervals: int = _MAX_INTERVALS,
) -> ExactNorm:
    """The supremum over all frequencies of ``|Q (1 - P_wy L)|`` (module notes).

    Parameters
    ----------
    pwy_ss : tuple of numpy.ndarray
        ``(A, b, c)`` of ``P_wy(z) = c (zI - A)^{-1} b`` (stable A).
    qfilter : QFilter or None
        The zero-phase Butterworth Q-filter (26); None: no Q-filter (Q = 1).
    taps : array_like
        ``l_1 .. l_s`` of the learning filter L (27).
    rtol : float
        Relative accuracy of the result (default :data:`RTOL`).
    delay : int
        ``L = z^{-delay} (l_1 z + ... + l_s z^s)``: the taps shifted down by
        ``delay`` powers of z (default 0, the learning filter (27); a gain
        ``gamma`` is ``taps = [gamma]``, ``delay = 1``).
    max_intervals : int
        Most intervals the branch-and-bound keeps at a level; beyond them it
        stops with ``converged = False`` and ``value`` the (rigorous) bound
        reached (a budget for a caller that only asks whether it is below 1).

    Returns
    -------
    ExactNorm
    """
    taps = _padded(taps, delay)
    f = _Function(pwy_ss, qfilter, taps, delay)
    sos = None if qfilter is None else qfilter.sos  # type: ignore[attr-defined]
    gain, freq = None, None
    if taps.size - 1 + f.lam.size + 4 * len(sos if sos is not None else ()) <= _AB13DD_STATES:
        gain, freq = _ab13dd(causal_realisation(pwy_ss, sos, taps, delay))
    edges = np.linspace(0.0, np.pi, _FIRST + 1)
    lo, hi = edges[:-1], edges[1:]
    seeds = np.array([0.0, np.pi] + ([freq] if freq is not None and 0 <= freq <= np.pi else []))
    values = f.value(seeds)
    best, at = float(values.max()), float(seeds[values.argmax()])
    converged = False
    for _ in range(_MAX_LEVELS):
        bound, mid_value = f.upper(lo, hi)
        k = int(mid_value.argmax())
        if mid_value[k] > best:
            best, at = float(mid_value[k]), float(0.5 * (lo[k] + hi[k]))
        keep = bound > best * (1.0 + rtol)
        if not keep.any():
            converged = True
            break
        lo, hi = lo[keep], hi[keep]
        mid = 0.5 * (lo + hi)
        if lo.size > max_intervals or np.all(hi - lo < 1e-13):
            break  # the bound of these intervals is what there is
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    top = best * (1.0 + rtol) if converged else float(max(best, f.upper(lo, hi)[0].max()))
    return ExactNorm(
        value=top,
        attained=best,
        frequency=at,
        state_space=gain,
        state_space_frequency=freq,
        converged=converged,
    )
