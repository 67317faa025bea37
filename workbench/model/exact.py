"""The exact reference: the rod's PDE solved in the Laplace domain, without MIDR.

For zero initial conditions the Laplace transform of the PDE (1)-(5) is the
two-point boundary value problem (Neumann, insulated ends)::

    lambda Theta'' - (kappa1 s + kappa2) Theta = -a_c(z) Qdot(s) - kappa2 Theta_a(s),

whose Green's function is ``cosh(beta z<) cosh(beta (l - z>)) / (lambda beta sinh(beta l))``
with ``beta^2 = (kappa1 s + kappa2) / lambda``. Integrated over a heated segment
it gives the closed form of :func:`transfer`. :func:`transfer_series` is the
same quantity from the cosine modal series of the Neumann problem, an
independent formula for cross-checks. Both hold for any complex s with
``Re(kappa1 s + kappa2) > 0``, including s = 0 (the static solution).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import check_range
from .rod import Rod

__all__ = ["transfer", "transfer_series", "ambient_transfer", "static_gain"]


def _cosh_sinh_over_sinh(beta: np.ndarray, x: float, y: float, length: float) -> np.ndarray:
    """``cosh(beta x) sinh(beta y) / sinh(beta l)`` for ``0 <= x, y`` and ``x + y <= l``.

    Written with decaying exponentials only, so it never overflows.
    """
    e = np.exp
    num = e(beta * (x + y - length)) * (1 + e(-2 * beta * x)) * (1 - e(-2 * beta * y))
    return num / (2 * (1 - e(-2 * beta * length)))


def transfer(rod: Rod, s: np.ndarray | complex, input_segment: int, z: float) -> np.ndarray:
    """Exact transfer function from ``Qdot_i`` (W) to the temperature at ``z`` (K/W).

    Parameters
    ----------
    rod : Rod
        The rod.
    s : complex or array of complex
        Laplace variable, 1/s (``s = 1j * omega`` for a frequency response).
    input_segment : int
        Heated segment, numbered from 1.
    z : float
        Position along the rod, m (``0 <= z <= l``).

    Returns
    -------
    numpy.ndarray
        Complex values, K/W, shaped like ``s``.
    """
    s = np.asarray(s, dtype=complex)
    i = rod.check_segment("input_segment", input_segment)
    length = rod.length
    z = check_range("z", z, 0.0, length, unit="m")
    a, b = rod.edges[i], rod.edges[i + 1]
    k = rod.kappa1 * s + rod.kappa2  # lambda * beta^2, W/(m^3 K)
    beta = np.sqrt(k / rod.conductivity)
    f0 = 1.0 / (rod.width * rod.height * rod.segment_length)  # a_c, 1/m^3
    m = min(max(z, a), b)
    # Theta(z) = f0/(lambda beta^2) * [cosh(b(l-z)) (sinh(b m) - sinh(b a))
    #                                 + cosh(b z) (sinh(b(l-m)) - sinh(b(l-b)))] / sinh(b l)
    # Each pair vanishes exactly when z lies on the far side of the heated segment; it is
    # skipped there, since its terms alone would grow like exp(beta * distance).
    c = _cosh_sinh_over_sinh
    bracket = np.zeros_like(beta)
    if z > a:
        bracket = bracket + c(beta, length - z, m, length) - c(beta, length - z, a, length)
    if z < b:
        bracket = bracket + c(beta, z, length - m, length) - c(beta, z, length - b, length)
    return f0 / k * bracket


def transfer_series(
    rod: Rod, s: np.ndarray | complex, input_segment: int, z: float, terms: int = 20000
) -> np.ndarray:
    """The same as :func:`transfer`, from the cosine modal series (truncated at ``terms``).

    Converges like ``terms**-2``; meant for cross-checking :func:`transfer`.
    """
    s = np.asarray(s, dtype=complex)
    i = rod.check_segment("input_segment", input_segment)
    length = rod.length
    a, b = rod.edges[i], rod.edges[i + 1]
    f0 = 1.0 / (rod.width * rod.height * rod.segment_length)
    n = np.arange(1, terms + 1)
    kn = n * np.pi / length
    # <phi_n, a_c> / ||phi_n||^2 with phi_n = cos(k_n z): ||phi_n||^2 = l/2, ||phi_0||^2 = l
    proj = f0 * (np.sin(kn * b) - np.sin(kn * a)) / kn * (2.0 / length)
    k = rod.kappa1 * s[..., None] + rod.kappa2
    series = np.sum(proj * np.cos(kn * z) / (k + rod.conductivity * kn**2), axis=-1)
    return f0 * (b - a) / length / k[..., 0] + series


def ambient_transfer(rod: Rod, s: np.ndarray | complex) -> np.ndarray:
    """Exact transfer from the ambient temperature to any point: ``kappa2/(kappa1 s + kappa2)``."""
    s = np.asarray(s, dtype=complex)
    return rod.kappa2 / (rod.kappa1 * s + rod.kappa2)


def static_gain(rod: Rod, input_segment: int, output_segment: int) -> float:
    """Exact static gain from ``Qdot_i`` (W) to the midpoint of a segment (K/W)."""
    j = rod.check_segment("output_segment", output_segment)
    return float(transfer(rod, 0.0, input_segment, rod.midpoints[j]).real)
