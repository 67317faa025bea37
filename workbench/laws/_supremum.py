"""A verified upper bound on ``sup_w sigma_max(Q (I - P_wy L))`` for m channels and a long L.

The m-channel form of (29) for the laws whose L is a long FIR (a shifted gain
``gamma I q^d``, a finite-preview inverse of 801 taps):
:func:`workbench.design.hinfnorm.hinf_exact` realises ``z^-s (I - P L)`` with a
delay line of ``m s`` states and hands it to ``AB13DD``, whose cost is cubic in
them (3,200 states for the inverse's 801 taps on four channels: out of reach).
This bound needs no realisation of L, only its taps, and is rigorous (to
rounding) on every interval of frequencies ``[a, b]`` of ``[0, pi]``, centre c,
half-width h:

* ``Q`` (the zero-phase Butterworth ``|H|^2``, the same on every channel) is
  non-increasing on ``[0, pi]``: ``Q(w) <= Q(a)``;
* ``M = I - P L`` is ``M(c) + t M'(c) + R`` at ``w = c + t``, ``||R|| <= h^2 / 2
  sup ||M''||`` (Taylor), and ``sigma_max(M(c) + t M'(c))`` is convex in t, so
  ``sigma_max(M(w)) <= max(sigma_max(M(c) - h M'(c)), sigma_max(M(c) + h M'(c)))
  + h^2 / 2 sup ||M''||`` (the largest singular value is 1-Lipschitz in the
  spectral norm), with ``||M''|| <= ||P''|| ||L|| + 2 ||P'|| ||L'|| + ||P|| ||L''||``;
* ``P(z) = sum_k v_k w_k^T / (z - lambda_k)`` (the modes of P_wy's A), so on
  the arc ``||P|| <= sum_k ||v_k|| ||w_k|| / d_k``, ``||P'|| <= sum_k ||v_k||
  ||w_k|| / d_k^2`` and ``||P''|| <= sum_k 2 ||v_k|| ||w_k|| / d_k^3``, ``d_k`` the
  distance of ``lambda_k`` to the arc of the interval; ``||L^{(r)}|| <= sum_i
  |k_i|^r ||L_i||_2``.

A branch-and-bound halves the intervals whose bound is above the best value
found (``Q(c) sigma_max(M(c))``) by more than :data:`RTOL`, within a budget of
intervals; the value reported is the largest bound left (or the best value
within RTOL), an upper bound of the supremum either way. With one channel it
bounds the same function as ``hinf_exact``'s scalar branch-and-bound (a check
the tests make); that one closes to 1e-9, this one to :data:`RTOL` (its
factor ``Q(a)`` is of first order in h).
"""

from __future__ import annotations

import numpy as np

from ..design.hinfnorm import ExactNorm

__all__ = ["RTOL", "sigma_bound"]

#: Relative accuracy at which the bound is closed (it is an upper bound regardless).
RTOL = 1e-4
#: Intervals of the first level, equally spaced in [0, pi].
_FIRST = 1024
#: Most intervals kept at one level (beyond, the largest bound is the value).
_MAX_INTERVALS = 16384
#: Most halvings.
_MAX_LEVELS = 60
#: Frequencies of one evaluation of L (memory: chunk x taps complex numbers).
_CHUNK = 1024
#: Relative slack for the rounding of an evaluated singular value.
_ROUNDING = 1e-12


class _Function:
    """``Q sigma_max(I - P L)`` and its bounds on intervals of frequencies (rad/sample)."""

    def __init__(self, pwy_ss, qfilter, taps: np.ndarray, powers: np.ndarray) -> None:  # noqa: ANN001
        a, b, c = (np.atleast_2d(np.asarray(x, float)) for x in pwy_ss)
        lam, vecs = np.linalg.eig(a)
        if np.abs(lam).max() >= 1.0 or np.linalg.cond(vecs) > 1e8:
            raise np.linalg.LinAlgError("P_wy is unstable or nearly defective: no modal bound")
        self.lam = lam
        self.cv, self.wb = c @ vecs, np.linalg.solve(vecs, b)
        self.r = np.linalg.norm(self.cv, axis=0) * np.linalg.norm(self.wb, axis=1)
        self.angle = np.angle(lam)
        self.q = qfilter
        self.taps, self.powers = np.asarray(taps, float), np.asarray(powers, int)
        self.m = self.cv.shape[0]
        self.flat = self.taps.reshape(self.taps.shape[0], -1).astype(complex)
        self.dflat = 1j * self.powers[:, None] * self.flat  # the taps of dL/dw
        self._high, self._hi_idx = np.unique(self.powers // 32, return_inverse=True)
        self._low, self._lo_idx = np.unique(self.powers % 32, return_inverse=True)
        norms = np.linalg.norm(self.taps, 2, axis=(1, 2))
        self.l_sup = float(norms.sum())  # sup ||L||, ||L'||, ||L''||
        self.l1_sup = float((np.abs(self.powers) * norms).sum())
        self.l2_sup = float((self.powers.astype(float) ** 2 * norms).sum())

    def _q(self, w: np.ndarray) -> np.ndarray:
        return np.ones_like(w) if self.q is None else np.asarray(self.q.response(w), float)

    def _m(self, w: np.ndarray, slope: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """``M = I - P L`` at ``w`` and, with ``slope``, its derivative ``dM/dw``."""
        z = np.exp(1j * w)
        inv = 1.0 / (z[:, None] - self.lam)
        p = np.einsum("ik,wk,kj->wij", self.cv, inv, self.wb)
        basis = self._basis(w)
        lw = (basis @ self.flat).reshape(-1, self.m, self.m)
        big = np.eye(self.m) - p @ lw
        if not slope:
            return big, None
        dp = np.einsum("ik,wk,kj->wij", self.cv, -1j * z[:, None] * inv**2, self.wb)
        dl = (basis @ self.dflat).reshape(-1, self.m, self.m)
        return big, -(dp @ lw + p @ dl)

    def sigma(self, w: np.ndarray) -> np.ndarray:
        """``sigma_max(I - P L)`` at ``w`` (no Q)."""
        out = np.empty(w.size)
        for i in range(0, w.size, _CHUNK):
            big, _ = self._m(w[i : i + _CHUNK], False)
            out[i : i + _CHUNK] = np.linalg.norm(big, 2, axis=(1, 2))
        return out

    def _basis(self, w: np.ndarray) -> np.ndarray:
        """``exp(j w k_i)`` for every tap: ``k = 32 a + b``, two small tables of exponentials
        and one product per entry (a complex exponential per entry costs ten times more)."""
        high = np.exp(1j * np.multiply.outer(w, 32.0 * self._high))
        low = np.exp(1j * np.multiply.outer(w, self._low))
        return high[:, self._hi_idx] * low[:, self._lo_idx]  # type: ignore[no-any-return]

    def value(self, w: np.ndarray) -> np.ndarray:
        """``Q sigma_max(I - P L)`` at ``w``."""
        return self._q(w) * self.sigma(w)

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(upper bound on each interval, value at its centre).

        On ``[c - h, c + h]`` ``M(w) = M(c) + t M'(c) + R``, ``|t| <= h``, ``||R|| <= h^2 / 2
        sup ||M''||``; ``sigma_max(M(c) + t M'(c))`` is convex in t, so at most its larger
        value at ``t = -h, h``: a bound of second order in h.
        """
        upper, centre = np.empty(lo.size), np.empty(lo.size)
        for i in range(0, lo.size, _CHUNK):
            a, b = lo[i : i + _CHUNK], hi[i : i + _CHUNK]
            mid, half = 0.5 * (a + b), 0.5 * (b - a)
            big, slope = self._m(mid, True)
            assert slope is not None
            step = half[:, None, None] * slope
            ends = np.maximum(
                np.linalg.norm(big - step, 2, axis=(1, 2)),
                np.linalg.norm(big + step, 2, axis=(1, 2)),
            )
            inside = (self.angle[None, :] >= a[:, None]) & (self.angle[None, :] <= b[:, None])
            near = np.minimum(
                np.abs(np.exp(1j * a)[:, None] - self.lam),
                np.abs(np.exp(1j * b)[:, None] - self.lam),
            )
            dist = np.where(inside, 1.0 - np.abs(self.lam)[None, :], near)
            p0 = (self.r / dist).sum(axis=1)
            p1 = (self.r / dist**2).sum(axis=1)
            p2 = (2.0 * self.r / dist**3).sum(axis=1)
            curvature = p2 * self.l_sup + 2.0 * p1 * self.l1_sup + p0 * self.l2_sup
            upper[i : i + _CHUNK] = self._q(a) * (
                ends * (1.0 + _ROUNDING) + 0.5 * half**2 * curvature
            )
            centre[i : i + _CHUNK] = self._q(mid) * np.linalg.norm(big, 2, axis=(1, 2))
        return upper, centre


def sigma_bound(
    pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray],
    qfilter: object,
    taps: np.ndarray,
    powers: np.ndarray,
    rtol: float = RTOL,
    max_intervals: int = _MAX_INTERVALS,
) -> ExactNorm:
    """A rigorous upper bound on ``sup_w sigma_max(Q (I - P_wy L))`` over ``[0, pi]``.

    Parameters
    ----------
    pwy_ss : tuple of numpy.ndarray
        ``(A, B, C)`` of ``P_wy(z) = C (zI - A)^{-1} B`` (stable, diagonalisable A).
    qfilter : QFilter or None
        The zero-phase Butterworth Q-filter (None: Q = 1).
    taps : numpy.ndarray
        The ``(s, m, m)`` matrices ``L_i`` of ``L(q) = sum_i L_i q^{k_i}``.
    powers : numpy.ndarray
        The powers ``k_i`` (any integers).
    rtol : float
        Relative accuracy at which the bound is closed.
    max_intervals : int
        Budget of intervals at a level.

    Returns
    -------
    ExactNorm
        ``value`` the upper bound, ``attained`` the largest value found (a
        lower bound) at ``frequency`` (rad/sample), ``converged`` whether the
        two are within ``rtol``; no state-space figure (None).

    Raises
    ------
    numpy.linalg.LinAlgError
        P_wy is unstable or nearly defective.
    """
    f = _Function(pwy_ss, qfilter, taps, powers)
    edges = np.linspace(0.0, np.pi, _FIRST + 1)
    lo, hi = edges[:-1], edges[1:]
    seeds = np.array([0.0, np.pi])
    values = f.value(seeds)
    best, at = float(values.max()), float(seeds[values.argmax()])
    converged = False
    upper = np.array([np.inf])
    for _ in range(_MAX_LEVELS):
        upper, mid_value = f.bounds(lo, hi)
        k = int(mid_value.argmax())
        if mid_value[k] > best:
            best, at = float(mid_value[k]), float(0.5 * (lo[k] + hi[k]))
        keep = upper > best * (1.0 + rtol)
        if not keep.any():
            converged = True
            break
        lo, hi, upper = lo[keep], hi[keep], upper[keep]
        if 2 * lo.size > max_intervals or np.all(hi - lo < 1e-13):
            break  # the bound of these intervals is what there is
        mid = 0.5 * (lo + hi)
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
    top = best * (1.0 + rtol) if converged else float(max(best, upper.max()))
    return ExactNorm(
        value=top,
        attained=best,
        frequency=at,
        state_space=None,
        state_space_frequency=None,
        converged=converged,
    )
