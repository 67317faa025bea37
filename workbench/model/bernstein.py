"""Bernstein polynomials on the unit interval, with exact integrals.

All MIDR integrals are taken in the local coordinate ``zeta in [0, 1]`` of a
segment and computed exactly as rationals (:class:`fractions.Fraction`), so the
model stays accurate for high orders M: nothing is expanded in global
monomials. ``B^M_k(zeta) = C(M, k) zeta^k (1 - zeta)^(M-k)``.
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache
from math import comb

import numpy as np

__all__ = [
    "product_integral",
    "integral",
    "antiderivative_projection",
    "derivative_weights",
    "basis",
]


@cache
def product_integral(a: int, r: int, b: int, m: int) -> Fraction:
    """Exact ``int_0^1 B^a_r(zeta) B^b_m(zeta) dzeta``; zero for an index out of range."""
    if r < 0 or r > a or m < 0 or m > b:
        return Fraction(0)
    return Fraction(comb(a, r) * comb(b, m), (a + b + 1) * comb(a + b, r + m))


def integral(degree: int, k: int) -> Fraction:
    """Exact ``int_0^1 B^degree_k(zeta) dzeta = 1 / (degree + 1)``."""
    return Fraction(1, degree + 1) if 0 <= k <= degree else Fraction(0)


@cache
def antiderivative_projection(M: int, k: int, m: int) -> Fraction:
    """Exact ``int_0^1 (int_0^zeta B^M_k) B^(M-1)_m dzeta``.

    Uses ``int_0^zeta B^M_k = (1/(M+1)) sum_{r=k+1}^{M+1} B^(M+1)_r(zeta)``.
    """
    s = sum((product_integral(M + 1, r, M - 1, m) for r in range(k + 1, M + 2)), Fraction(0))
    return s / (M + 1)


def derivative_weights(M: int, k: int, m: int) -> Fraction:
    """Exact ``int_0^1 (d/dzeta B^M_k) B^(M-1)_m dzeta``.

    Uses ``d/dzeta B^M_k = M (B^(M-1)_(k-1) - B^(M-1)_k)``.
    """
    return M * (product_integral(M - 1, k - 1, M - 1, m) - product_integral(M - 1, k, M - 1, m))


def basis(M: int, zeta: np.ndarray | float) -> np.ndarray:
    """Values of ``B^M_0 .. B^M_M`` at local coordinates ``zeta``; shape ``(len(zeta), M + 1)``."""
    z = np.atleast_1d(np.asarray(zeta, dtype=float))
    k = np.arange(M + 1)
    coef = np.array([comb(M, int(i)) for i in k], dtype=float)
    return coef * z[:, None] ** k * (1.0 - z[:, None]) ** (M - k)
